//! Client sessions against the real server (TLS, token, WebSocket) fed with synthetic samples:
//! the snapshot and its decimation, authentication, malformed frames, a stalled and a slow
//! client.

mod support;

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use futures_util::SinkExt;
use nalgebra::Point3;
use spirit_core::net::wall_clock_ns;
use spirit_xr_bridge::client::{self, ClientError};
use spirit_xr_bridge::protocol::{ClientMessage, CloudCoding, PoseId, ServerMessage};
use spirit_xr_bridge::session::SessionLimits;
use spirit_xr_bridge::synthetic;
use support::{TestBridge, until};
use tokio_tungstenite::tungstenite::Message;

const SECOND: Duration = Duration::from_secs(1);

fn hello(point_budget: u32, rate: f32) -> ClientMessage {
    ClientMessage::Hello {
        point_budget,
        max_cloud_rate_hz: rate,
        camera_rate_hz: 0.0,
        name: "test".into(),
        cloud_codings: vec![CloudCoding::Box16],
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_gets_the_snapshot_decimated_to_its_budget() {
    let bridge = TestBridge::start("snapshot", SessionLimits::default()).await;
    let t0 = wall_clock_ns();
    bridge.hub.push(synthetic::robot_sample("demo", t0));
    bridge
        .hub
        .push(synthetic::authority_sample("demo", t0, 0.5, 0.01, 0.05));
    bridge
        .hub
        .push(synthetic::cloud_sample("demo", 20_000, t0, 7));
    tokio::time::sleep(Duration::from_millis(200)).await;

    let mut c = bridge.client().await;
    client::send(&mut c, &hello(5_000, 30.0))
        .await
        .expect("hello");
    let (_, first, _) = client::recv(&mut c).await.expect("hello");
    let ServerMessage::Hello(h) = first else {
        panic!("first message is {first:?}")
    };
    assert_eq!((h.robot.as_str(), h.point_budget), ("demo", 5_000));
    let (_, second, _) = client::recv(&mut c).await.expect("mesh");
    assert!(
        matches!(&second, ServerMessage::Mesh(m) if m.name == "twin" && !m.triangles.is_empty())
    );

    let (mut cloud, mut telemetry, mut poses) = (None, None, None);
    tokio::time::timeout(10 * SECOND, async {
        while cloud.is_none() || telemetry.is_none() || poses.is_none() {
            let (_, m, _) = client::recv(&mut c).await.expect("message");
            match m {
                ServerMessage::Cloud(x) => cloud = Some(x),
                ServerMessage::Telemetry(x) => telemetry = Some(x),
                ServerMessage::Poses(x) => poses = Some(x),
                _ => {}
            }
        }
    })
    .await
    .expect("cloud, telemetry and poses");
    let (cloud, telemetry, poses) = (
        cloud.unwrap_or_else(|| unreachable!()),
        telemetry.unwrap_or_else(|| unreachable!()),
        poses.unwrap_or_else(|| unreachable!()),
    );
    assert_eq!(
        (telemetry.alpha, telemetry.beta, telemetry.mode),
        (0.5, 0.05, 1)
    );
    assert_eq!(telemetry.reason, "uncertainty_low");
    let robot = synthetic::robot_snapshot(t0);
    let tool = poses
        .iter()
        .find(|(id, _)| *id == PoseId::Tool)
        .expect("tool pose")
        .1;
    assert!((tool.translation.vector - robot.world_from_tool.translation.vector).norm() < 1e-6);

    // Decimated to the budget, placed with the robot's camera pose, within quantisation.
    assert_eq!((cloud.total_points, cloud.cloud.len()), (20_000, 5_000));
    assert!(cloud.cloud.colours.is_some());
    let source = synthetic::cloud(20_000, t0, 7);
    let stride = source.point_stride as usize;
    let step = cloud.cloud.extent.iter().fold(0.0f32, |a, e| a.max(*e)) / 65_535.0;
    for k in (0..5_000).step_by(97) {
        let src_index = k * 20_000 / 5_000;
        let p = &source.data[src_index * stride..];
        let f = |o: usize| f64::from(f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]));
        let expected = robot.world_from_sensor * Point3::new(f(0), f(4), f(8));
        let got = cloud.world_from_cloud * cloud.cloud.point(k).cast::<f64>();
        assert!(
            (got - expected).norm() < f64::from(step) * 2.0 + 1e-5,
            "point {k}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_wrong_or_missing_token_is_refused() {
    let bridge = TestBridge::start("token", SessionLimits::default()).await;
    for token in ["", "0123456789abcdef0123456789abcdef"] {
        let e = client::connect(bridge.addr, "localhost", &bridge.cert_pem, token)
            .await
            .expect_err("refused");
        assert!(
            matches!(&e, ClientError::Handshake(s) if s.contains("401")),
            "{e}"
        );
    }
    // A client that does not trust the certificate fails the TLS handshake; the bridge
    // keeps serving.
    let other = rcgen::generate_simple_self_signed(vec!["localhost".into()]).expect("cert");
    let e = client::connect(
        bridge.addr,
        "localhost",
        other.cert.pem().as_bytes(),
        &bridge.token,
    )
    .await
    .expect_err("untrusted");
    assert!(e.to_string().contains("TLS"), "{e}");
    let _ok = bridge.client().await;
}

/// Rotation and revocation without a restart: the token file gains a second line (both work),
/// then loses the first (its open session is closed with 1008 "token revoked", new connections
/// with it are refused); a file that no longer reads keeps the tokens in force.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_rotate_and_revoke_on_reload() {
    use spirit_xr_bridge::token::Token;
    let bridge = TestBridge::start("rotate", SessionLimits::default()).await;
    let file = bridge.dir.join("tokens");
    let (old, new) = (bridge.token.clone(), Token::generate().as_str().to_string());
    std::fs::write(&file, format!("{old}\n# rotating: the new one\n{new}\n")).expect("file");
    assert_eq!(bridge.tokens.reload(&file), Ok(2));
    let mut with_old = bridge.client().await;
    client::send(&mut with_old, &hello(1000, 10.0))
        .await
        .expect("send");
    let mut with_new = client::connect(bridge.addr, "localhost", &bridge.cert_pem, &new)
        .await
        .expect("the new token works beside the old");
    client::send(&mut with_new, &hello(1000, 10.0))
        .await
        .expect("send");
    for c in [&mut with_old, &mut with_new] {
        until(c, 5 * SECOND, "hello", |_, m| {
            matches!(m, ServerMessage::Hello(_)).then_some(())
        })
        .await;
    }
    // A broken file is refused and changes nothing.
    std::fs::write(&file, "short\n").expect("file");
    let e = bridge.tokens.reload(&file).expect_err("a bad line");
    assert!(e.contains("line 1"), "{e}");
    std::fs::write(&file, "# nothing\n").expect("file");
    assert!(bridge.tokens.reload(&file).is_err(), "an empty file");
    assert_eq!(bridge.tokens.len(), 2);
    // Revoke the old one.
    std::fs::write(&file, format!("{new}\n")).expect("file");
    assert_eq!(bridge.tokens.reload(&file), Ok(1));
    let closed = tokio::time::timeout(5 * SECOND, async {
        loop {
            if let Err(e) = client::recv(&mut with_old).await {
                return e;
            }
        }
    })
    .await
    .expect("the revoked session is closed");
    assert!(
        matches!(&closed, ClientError::Closed { code: 1008, reason } if reason.contains("revoked")),
        "{closed}"
    );
    assert_eq!(bridge.stats.revoked.load(Ordering::Relaxed), 1);
    let e = client::connect(bridge.addr, "localhost", &bridge.cert_pem, &old)
        .await
        .expect_err("the revoked token is refused");
    assert!(
        matches!(&e, ClientError::Handshake(s) if s.contains("401")),
        "{e}"
    );
    // The session with the new token goes on.
    bridge.hub.push(synthetic::authority_sample(
        "demo",
        wall_clock_ns(),
        0.5,
        0.01,
        0.05,
    ));
    until(
        &mut with_new,
        5 * SECOND,
        "telemetry after the revocation",
        |_, m| matches!(m, ServerMessage::Telemetry(_)).then_some(()),
    )
    .await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_client_frames_close_the_connection_with_a_reason() {
    let bridge = TestBridge::start("malformed", SessionLimits::default()).await;
    let closed = |e: ClientError| match e {
        ClientError::Closed { code, reason } => (code, reason),
        other => panic!("expected a close, got {other}"),
    };
    let read_to_close = async |c: &mut client::ClientSocket| loop {
        match client::recv(c).await {
            Ok(_) => {}
            Err(e) => return closed(e),
        }
    };
    let mut c = bridge.client().await;
    client::send(&mut c, &hello(0, 30.0)).await.expect("send");
    let (code, reason) = read_to_close(&mut c).await;
    assert_eq!(code, 1007);
    assert!(reason.contains("point_budget"), "{reason}");

    let mut c = bridge.client().await;
    c.send(Message::Text("hello".into())).await.expect("send");
    assert_eq!(read_to_close(&mut c).await.0, 1003);

    let mut c = bridge.client().await;
    c.send(Message::Binary(vec![1u8; 4096].into()))
        .await
        .expect("send");
    let (code, reason) = read_to_close(&mut c).await;
    assert_eq!(code, 1009, "{reason}");

    assert_eq!(bridge.stats.refused_frames.load(Ordering::Relaxed), 3);
    // Still serving.
    let mut c = bridge.client().await;
    client::send(&mut c, &hello(1000, 10.0))
        .await
        .expect("send");
    until(&mut c, 5 * SECOND, "hello", |_, m| {
        matches!(m, ServerMessage::Hello(_)).then_some(())
    })
    .await;
}

/// A bandwidth cap per client (`--max-mbps`): 50k-point clouds at 30 Hz would be 96 Mbit/s; under
/// an 8 Mbit/s cap every second the client receives stays within it (measured at the client's
/// socket), clouds keep coming at the rate with fewer points, and `/status`'s figure agrees.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_client_stays_within_its_bandwidth_cap() {
    let cap_bits_per_s = 8e6;
    let limits = SessionLimits {
        max_bits_per_s: cap_bits_per_s,
        ..SessionLimits::default()
    };
    let bridge = TestBridge::start("cap", limits).await;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let feeder = {
        let clouds: Vec<_> = (0..4)
            .map(|s| synthetic::cloud_sample("demo", 50_000, 0, s))
            .collect();
        let (stop, channels) = (std::sync::Arc::clone(&stop), bridge.hub.sender());
        std::thread::Builder::new()
            .name("feeder".into())
            .spawn(move || {
                let mut i = 0;
                while !stop.load(Ordering::Relaxed) {
                    let now = wall_clock_ns();
                    channels.push(synthetic::robot_sample("demo", now));
                    channels.push(synthetic::authority_sample("demo", now, 0.5, 0.01, 0.05));
                    let mut c = clouds[i % clouds.len()].clone();
                    c.received_ns = now;
                    channels.push(c);
                    i += 1;
                    std::thread::sleep(Duration::from_millis(33));
                }
            })
            .expect("feeder thread")
    };
    let mut c = bridge.client().await;
    client::send(&mut c, &hello(100_000, 30.0))
        .await
        .expect("hello");
    // The snapshot (hello, twin mesh) first; then four whole seconds, each counted apart.
    until(&mut c, 5 * SECOND, "a first cloud", |_, m| {
        matches!(m, ServerMessage::Cloud(_)).then_some(())
    })
    .await;
    let mut seconds = Vec::new();
    for _ in 0..4 {
        let start = Instant::now();
        let (mut bytes, mut clouds, mut points) = (0usize, 0u32, 0usize);
        while start.elapsed() < SECOND {
            let Ok(Ok((_, m, n))) =
                tokio::time::timeout(Duration::from_millis(200), client::recv(&mut c)).await
            else {
                continue;
            };
            bytes += n;
            if let ServerMessage::Cloud(cloud) = m {
                clouds += 1;
                points = cloud.cloud.len();
            }
        }
        seconds.push((bytes as f64 * 8.0, clouds, points));
    }
    stop.store(true, Ordering::Relaxed);
    feeder.join().expect("feeder");
    for (bits, clouds, points) in &seconds {
        // Within the cap (one message's framing of slack for where the second's edge falls).
        assert!(*bits <= cap_bits_per_s * 1.05, "{seconds:?}");
        assert!(*clouds >= 20, "clouds keep their rate: {seconds:?}");
        assert!(
            *points > 1_000 && *points < 50_000,
            "fewer points: {seconds:?}"
        );
    }
    let achieved = bridge.stats.max_session_bits_per_s.load(Ordering::Relaxed) as f64;
    assert!(
        achieved <= cap_bits_per_s && achieved > 0.5 * cap_bits_per_s,
        "the bridge's own account: {achieved} bit/s; {seconds:?}"
    );
}

/// 50k-point clouds at 30 Hz: a client that never reads is closed once a send blocks for the
/// timeout, a slow reader is degraded, and a normal client keeps its rate throughout.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stalled_and_slow_clients_never_slow_the_others() {
    let limits = SessionLimits {
        send_timeout: SECOND,
        // Whole 50k-point clouds at 30 Hz (96 Mbit/s): this test is about slow readers, not the
        // bandwidth cap (`every_client_stays_within_its_bandwidth_cap`).
        max_bits_per_s: 1e12,
        ..SessionLimits::default()
    };
    let bridge = TestBridge::start("stall", limits).await;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    // The feeder runs on its own thread at 30 Hz, as a sensor would.
    let hub_push = {
        let clouds: Vec<_> = (0..4)
            .map(|s| synthetic::cloud_sample("demo", 50_000, 0, s))
            .collect();
        let stop = std::sync::Arc::clone(&stop);
        let channels = bridge.hub.sender();
        std::thread::Builder::new()
            .name("feeder".into())
            .spawn(move || {
                let mut i = 0;
                while !stop.load(Ordering::Relaxed) {
                    let now = wall_clock_ns();
                    channels.push(synthetic::robot_sample("demo", now));
                    let mut c = clouds[i % clouds.len()].clone();
                    c.received_ns = now;
                    channels.push(c);
                    i += 1;
                    std::thread::sleep(Duration::from_millis(33));
                }
            })
            .expect("feeder thread")
    };

    let mut stalled = bridge.client().await;
    client::send(&mut stalled, &hello(50_000, 30.0))
        .await
        .expect("hello");
    let mut slow = bridge.client().await;
    client::send(&mut slow, &hello(50_000, 30.0))
        .await
        .expect("hello");
    let slow_reader = tokio::spawn(async move {
        let start = Instant::now();
        while start.elapsed() < 20 * SECOND {
            match client::recv(&mut slow).await {
                Ok((_, ServerMessage::Degraded(d), _)) => return Some(d),
                Ok(_) => tokio::time::sleep(Duration::from_millis(150)).await,
                Err(_) => return None,
            }
        }
        None
    });
    let mut good = bridge.client().await;
    client::send(&mut good, &hello(50_000, 30.0))
        .await
        .expect("hello");
    let mut arrivals = Vec::new();
    let start = Instant::now();
    while start.elapsed() < 8 * SECOND {
        let (_, m, _) = tokio::time::timeout(5 * SECOND, client::recv(&mut good))
            .await
            .expect("the good client keeps receiving")
            .expect("message");
        if let ServerMessage::Cloud(c) = m {
            assert_eq!(c.cloud.len(), 50_000);
            arrivals.push(start.elapsed());
        }
    }
    let last_4s = arrivals.iter().filter(|t| **t > 4 * SECOND).count();
    assert!(
        last_4s >= 60,
        "good client got {last_4s} clouds in 4 s (30 Hz feed)"
    );

    let degraded = slow_reader
        .await
        .expect("slow reader")
        .expect("the slow client is degraded");
    assert!(
        degraded.point_budget < 50_000 || degraded.cloud_rate_hz < 30.0,
        "{degraded:?}"
    );
    let deadline = Instant::now() + 20 * SECOND;
    while bridge.stats.stalled.load(Ordering::Relaxed) == 0 {
        assert!(
            Instant::now() < deadline,
            "the stalled client was never closed"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    stop.store(true, Ordering::Relaxed);
    hub_push.join().expect("feeder");
    drop(stalled);
}

/// The robot side going silent (a zenoh peer that disappears) is announced to clients; the
/// bridge keeps serving and says so again when data returns.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silence_from_the_robot_is_announced() {
    let bridge = TestBridge::start("silence", SessionLimits::default()).await;
    let mut c = bridge.client().await;
    client::send(&mut c, &hello(1000, 10.0))
        .await
        .expect("hello");
    bridge
        .hub
        .push(synthetic::robot_sample("demo", wall_clock_ns()));
    let text = until(&mut c, 10 * SECOND, "a silence warning", |_, m| match m {
        ServerMessage::Notice(n) if n.level == spirit_xr_bridge::protocol::NoticeLevel::Warning => {
            Some(n.text.clone())
        }
        _ => None,
    })
    .await;
    assert!(text.contains("no data from the robot"), "{text}");
    bridge
        .hub
        .push(synthetic::robot_sample("demo", wall_clock_ns()));
    let text = until(&mut c, 10 * SECOND, "data again", |_, m| match m {
        ServerMessage::Notice(n) if n.level == spirit_xr_bridge::protocol::NoticeLevel::Info => {
            Some(n.text.clone())
        }
        _ => None,
    })
    .await;
    assert!(text.contains("receiving data"), "{text}");
}

/// Like [`until`], with each message owned and its size in bytes.
async fn recv_until<T>(
    socket: &mut client::ClientSocket,
    timeout: Duration,
    what: &str,
    mut pick: impl FnMut(usize, ServerMessage) -> Option<T>,
) -> T {
    tokio::time::timeout(timeout, async {
        loop {
            let (_, m, n) = client::recv(socket).await.expect("message");
            if let Some(t) = pick(n, m) {
                return t;
            }
        }
    })
    .await
    .unwrap_or_else(|_| panic!("timed out waiting for {what}"))
}

/// A head at `at` (world) looking along world +x, level (WebXR viewer axes: −z forward, y up).
fn head_looking_along_x(at: [f64; 3]) -> nalgebra::Isometry3<f64> {
    let r = nalgebra::Matrix3::new(0.0, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(at[0], at[1], at[2]),
        nalgebra::UnitQuaternion::from_matrix(&r),
    )
}

/// Coding 2 end to end: the client asks for it, gets whole 50k-point clouds at under 3 bytes a
/// point within half a millimetre of the source, then — once it reports a head pose — a small
/// budget filled only with points its head sees; a head pose off in the kilometres is refused
/// by name and the session goes on by stride.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn compact_clouds_carry_every_point_and_follow_the_head() {
    use spirit_xr_bridge::view_decimation::HeadView;
    let bridge = TestBridge::start("compact", SessionLimits::default()).await;
    let source_points = synthetic::cloud_points(50_000, 0, 3);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let feeder = {
        let (stop, channels) = (std::sync::Arc::clone(&stop), bridge.hub.sender());
        std::thread::Builder::new()
            .name("feeder".into())
            .spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let now = wall_clock_ns();
                    channels.push(synthetic::robot_sample("demo", now));
                    channels.push(synthetic::cloud_sample("demo", 50_000, now, 3));
                    std::thread::sleep(Duration::from_millis(100));
                }
            })
            .expect("feeder thread")
    };
    let mut c = bridge.client().await;
    let compact_hello = |budget| ClientMessage::Hello {
        point_budget: budget,
        max_cloud_rate_hz: 10.0,
        camera_rate_hz: 0.0,
        name: "compact".into(),
        cloud_codings: vec![CloudCoding::GridDelta, CloudCoding::Box16],
    };
    client::send(&mut c, &compact_hello(100_000))
        .await
        .expect("hello");
    let coding = recv_until(&mut c, 5 * SECOND, "the bridge's hello", |_, m| match m {
        ServerMessage::Hello(h) => Some(h.cloud_coding),
        _ => None,
    })
    .await;
    assert_eq!(coding, CloudCoding::GridDelta);
    let (cloud, bytes) = recv_until(&mut c, 5 * SECOND, "a compact cloud", |n, m| match m {
        ServerMessage::CompactCloud(x) => Some((x, n)),
        ServerMessage::Cloud(_) => panic!("coding 1 after asking for 2"),
        _ => None,
    })
    .await;
    assert_eq!((cloud.total_points, cloud.cloud.len()), (50_000, 50_000));
    let per_point = (bytes - 64) as f64 / 50_000.0;
    assert!(per_point < 3.0, "{per_point:.2} B/pt");
    for (i, p) in source_points.iter().enumerate() {
        let q = cloud.cloud.point(i).expect("point");
        // Half a grid step, plus coding 1's box step it was made from (extent / 131070).
        assert!(
            (p - q).amax() <= 0.5e-3 + 2.0 / 131_070.0 + 1e-6,
            "point {i}: {p} vs {q}"
        );
    }

    // A small budget, no head pose yet: an even stride, partly outside where the head will be.
    client::send(&mut c, &compact_hello(5_000))
        .await
        .expect("hello");
    let head = head_looking_along_x([-0.3, -0.8, 1.2]);
    let out_of_view = |m: &spirit_xr_bridge::protocol::CompactCloudMessage| {
        let view = HeadView::new(&head, &m.world_from_cloud);
        (0..m.cloud.len())
            .filter(|&i| !view.sees(&m.cloud.point(i).expect("point")))
            .count()
    };
    let strided = recv_until(&mut c, 5 * SECOND, "a 5k stride", |_, m| match m {
        ServerMessage::CompactCloud(x) if x.cloud.len() == 5_000 => Some(x),
        _ => None,
    })
    .await;
    assert!(out_of_view(&strided) > 1_000, "{}", out_of_view(&strided));

    // The head pose: every point of the next clouds is one the head sees.
    client::send(
        &mut c,
        &ClientMessage::View {
            world_from_head: head,
        },
    )
    .await
    .expect("view");
    let by_view = recv_until(
        &mut c,
        5 * SECOND,
        "a cloud chosen by the view",
        |_, m| match m {
            ServerMessage::CompactCloud(x)
                if bridge.stats.clouds_by_view.load(Ordering::Relaxed) > 0
                    && x.cloud.len() == 5_000 =>
            {
                Some(x)
            }
            _ => None,
        },
    )
    .await;
    let by_view = if out_of_view(&by_view) == 0 {
        by_view
    } else {
        // The first may have been chosen before the view arrived.
        recv_until(&mut c, 5 * SECOND, "the next cloud", |_, m| match m {
            ServerMessage::CompactCloud(x) => Some(x),
            _ => None,
        })
        .await
    };
    assert_eq!(out_of_view(&by_view), 0);
    // Nearest first: the points sent are nearer the head than the stride's were, on average.
    let mean_distance = |m: &spirit_xr_bridge::protocol::CompactCloudMessage| {
        let head_from_cloud = head.inverse() * m.world_from_cloud;
        (0..m.cloud.len())
            .map(|i| {
                (head_from_cloud * m.cloud.point(i).expect("point").cast::<f64>())
                    .coords
                    .norm()
            })
            .sum::<f64>()
            / m.cloud.len() as f64
    };
    assert!(mean_distance(&by_view) < mean_distance(&strided));

    // A head off in the kilometres (lost tracking): refused by name, the session goes on.
    client::send(
        &mut c,
        &ClientMessage::View {
            world_from_head: head_looking_along_x([5.0e6, 0.0, 0.0]),
        },
    )
    .await
    .expect("view");
    let strided_again = recv_until(&mut c, 5 * SECOND, "a stride again", |_, m| match m {
        ServerMessage::CompactCloud(x)
            if bridge.stats.views_refused.load(Ordering::Relaxed) == 1 && out_of_view(&x) > 0 =>
        {
            Some(x)
        }
        _ => None,
    })
    .await;
    assert_eq!(strided_again.cloud.len(), 5_000);
    stop.store(true, Ordering::Relaxed);
    feeder.join().expect("feeder");
}
