//! The bridge's fan-out (issue #6 figures): 50k-point coloured clouds published on zenoh at
//! 30 Hz → the bridge (its own zenoh session, hub, TLS WebSocket server) → N clients on
//! loopback, plus one client that never reads, while a 1 kHz loop in the same process measures
//! its wake-up lateness (first alone, then under the load).
//!
//! `cargo bench -p spirit-xr-bridge --bench fanout -- [SECONDS] [--clients N] [--points N]
//! [--max-mbps N (0: uncapped; default 40, the bridge's)]`
//!
//! Latency is publish → client receive of a whole cloud message, both on the wall clock (the
//! header carries the publish stamp). CPU is that of the bridge's threads (`xr-hub`,
//! `xr-server*`), from /proc; memory is the process's RSS every 10 s.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use prost::Message as _;
use spirit_core::net::{NetArgs, Node, wall_clock_ns};
use spirit_core::runtime::{Histogram, free_loopback_port, lateness_probe};
use spirit_core::twin::DigitalTwin;
use spirit_xr_bridge::client;
use spirit_xr_bridge::hub::{Hub, open_node};
use spirit_xr_bridge::protocol::{ClientMessage, CloudCoding, Header, Reader};
use spirit_xr_bridge::scene::BridgeScene;
use spirit_xr_bridge::server::{ServerState, serve};
use spirit_xr_bridge::session::{SessionLimits, SessionStats};
use spirit_xr_bridge::token::{Token, TokenSet};
use spirit_xr_bridge::{synthetic, tls};
use tokio_tungstenite::tungstenite::Message;

fn arg(name: &str) -> Option<usize> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
}

/// CPU seconds of this process's threads whose name starts with one of `prefixes`.
fn thread_cpu_s(prefixes: &[&str]) -> f64 {
    let ticks = 100.0; // USER_HZ on Linux
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return f64::NAN;
    };
    let mut total = 0.0;
    for t in tasks.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !prefixes.iter().any(|p| comm.trim().starts_with(p)) {
            continue;
        }
        let stat = std::fs::read_to_string(t.path().join("stat")).unwrap_or_default();
        // Fields after the ")" that closes the name: utime is the 12th, stime the 13th.
        let fields: Vec<&str> = stat
            .rsplit_once(')')
            .map_or("", |(_, rest)| rest)
            .split_whitespace()
            .collect();
        let field = |i: usize| {
            fields
                .get(i)
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(0.0)
        };
        total += (field(11) + field(12)) / ticks;
    }
    total
}

fn rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// A client that asked for 100k points at 30 Hz.
async fn connect(
    addr: std::net::SocketAddr,
    cert: &[u8],
    token: &str,
    name: String,
    coding: CloudCoding,
) -> client::ClientSocket {
    let mut c = client::connect(addr, "localhost", cert, token)
        .await
        .expect("client");
    let hello = ClientMessage::Hello {
        point_budget: 100_000,
        max_cloud_rate_hz: 30.0,
        camera_rate_hz: 0.0,
        name,
        cloud_codings: vec![coding],
    };
    client::send(&mut c, &hello).await.expect("hello");
    c
}

fn main() {
    let seconds = std::env::args()
        .skip(1)
        .take_while(|a| !a.starts_with("--") || a == "--bench")
        .find_map(|a| a.parse::<f64>().ok())
        .unwrap_or(20.0);
    let clients = arg("--clients").unwrap_or(16);
    let points = arg("--points").unwrap_or(50_000);
    // Each client's cap (Mbit/s); 0: uncapped (the figures before the cap existed).
    let max_mbps = arg("--max-mbps").unwrap_or(40);
    // The clients' cloud coding (1 box16, 2 grid-delta-deflate; default 2, the page's).
    let coding = arg("--coding")
        .and_then(|c| CloudCoding::from_u8(c as u8))
        .unwrap_or(CloudCoding::GridDelta);

    // 1 kHz loops alone first.
    let stop = Arc::new(AtomicBool::new(false));
    let (t, t_fifo) = (
        lateness_probe(
            Arc::clone(&stop),
            false,
            spirit_core::runtime::LoopWake::Sleep,
        )
        .expect("probe"),
        lateness_probe(
            Arc::clone(&stop),
            true,
            spirit_core::runtime::LoopWake::Sleep,
        )
        .expect("probe"),
    );
    std::thread::sleep(Duration::from_secs(3));
    stop.store(true, Ordering::Relaxed);
    let idle = t.join().expect("ticker").quantiles();
    let idle_fifo = t_fifo.join().expect("ticker").quantiles();

    // The robot side: a zenoh session publishing clouds and robot states.
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let robot = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "demo",
        "sensor",
    )
    .expect("robot node");

    // The bridge, as `spirit-xr-bridge` runs it.
    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("xr-server")
        .build()
        .expect("runtime");
    let dir = std::env::temp_dir().join(format!("spirit-xr-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (tls_config, cert_path, _) =
        tls::load_or_generate(&dir, &["localhost".into()]).expect("tls");
    let cert_pem = std::fs::read(cert_path).expect("cert");
    let token = Token::generate();
    let twin = DigitalTwin::mockup().expect("twin");
    let hub = Hub::start("demo", BridgeScene::new(&twin, 3.0).expect("scene"), None).expect("hub");
    let bridge_node = open_node(&NetArgs::loopback(None, Some(endpoint)), "demo").expect("node");
    let _sub = hub.subscribe(&bridge_node).expect("subscribe");
    let stats = Arc::new(SessionStats::default());
    let state = ServerState {
        others: Arc::default(),
        channels: hub.channels(),
        tokens: TokenSet::new(vec![token.clone()]),
        limits: SessionLimits {
            max_bits_per_s: if max_mbps == 0 {
                1e12
            } else {
                max_mbps as f64 * 1e6
            },
            ..SessionLimits::default()
        },
        stats: Arc::clone(&stats),
        max_clients: 64,
    };
    let listener = server_rt
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .expect("bind");
    let addr = listener.local_addr().expect("addr");
    let (_stop_server, stop_rx) = tokio::sync::watch::channel(false);
    server_rt.spawn(serve(listener, tls_config, state, stop_rx));

    // The clients, in their own runtime.
    let client_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("bench-client")
        .build()
        .expect("client runtime");
    let latencies: Arc<Mutex<Vec<Histogram>>> = Arc::new(Mutex::new(
        (0..clients).map(|_| Histogram::default()).collect(),
    ));
    let counts: Arc<Vec<AtomicU64>> = Arc::new((0..clients).map(|_| AtomicU64::new(0)).collect());
    // Bytes each client received while measuring (every message, at its socket).
    let received: Arc<Vec<AtomicU64>> = Arc::new((0..clients).map(|_| AtomicU64::new(0)).collect());
    let bytes_per_point = Arc::new(Mutex::new(f64::NAN));
    let measuring = Arc::new(AtomicBool::new(false));
    for i in 0..clients {
        let (cert, token) = (cert_pem.clone(), token.as_str().to_string());
        let (lat, counts, bpp, measuring, received) = (
            Arc::clone(&latencies),
            Arc::clone(&counts),
            Arc::clone(&bytes_per_point),
            Arc::clone(&measuring),
            Arc::clone(&received),
        );
        client_rt.spawn(async move {
            let mut c = connect(addr, &cert, &token, format!("bench-{i}"), coding).await;
            while let Some(Ok(m)) = c.next().await {
                let Message::Binary(b) = m else { continue };
                let now = wall_clock_ns();
                let Ok(h) = Header::read(&mut Reader::new(&b)) else {
                    continue;
                };
                if measuring.load(Ordering::Relaxed) {
                    received[i].fetch_add(b.len() as u64, Ordering::Relaxed);
                }
                if !matches!(h.kind, 0x03 | 0x0b) || !measuring.load(Ordering::Relaxed) {
                    continue;
                }
                // The count and the header's length: PROTOCOL.md, per coding.
                let (at, header) = if h.kind == 0x03 { (76, 80) } else { (56, 64) };
                let count = b
                    .get(at..at + 4)
                    .map_or(0, |c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as usize);
                if count > 0 {
                    *bpp.lock().expect("bpp") = (b.len() - header) as f64 / count as f64;
                }
                lat.lock().expect("lat")[i].add((now - h.stamp_ns) as f64 * 1e-3);
                counts[i].fetch_add(1, Ordering::Relaxed);
            }
        });
    }
    // One client that reads nothing after connecting.
    let stalled = {
        let (cert, token) = (cert_pem.clone(), token.as_str().to_string());
        client_rt.spawn(async move {
            let c = connect(addr, &cert, &token, "stalled".into(), coding).await;
            tokio::time::sleep(Duration::from_hours(1)).await;
            drop(c);
        })
    };

    // Eight distinct clouds encoded once; each publish re-stamps one.
    let mut clouds: Vec<_> = (0..8).map(|s| synthetic::cloud(points, 0, s)).collect();
    let stop = Arc::new(AtomicBool::new(false));
    let (tick, tick_fifo) = (
        lateness_probe(
            Arc::clone(&stop),
            false,
            spirit_core::runtime::LoopWake::Sleep,
        )
        .expect("probe"),
        lateness_probe(
            Arc::clone(&stop),
            true,
            spirit_core::runtime::LoopWake::Sleep,
        )
        .expect("probe"),
    );
    std::thread::sleep(Duration::from_secs(1));
    measuring.store(true, Ordering::Relaxed);
    let cpu0 = thread_cpu_s(&["xr-hub", "xr-server"]);
    let mut rss = Vec::new();
    let n = (seconds * 30.0) as u64;
    let t0 = Instant::now();
    for k in 0..n {
        let due = t0 + Duration::from_secs_f64(k as f64 / 30.0);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        let now = wall_clock_ns();
        let robot_state = synthetic::robot_sample("demo", now);
        robot
            .put_suffix("robot/state", robot_state.payload, "spirit.v1.RobotState")
            .expect("robot state");
        let c = &mut clouds[(k % 8) as usize];
        c.timestamp = Some(foxglove::messages::Timestamp::new(
            (now / 1_000_000_000) as u32,
            (now % 1_000_000_000) as u32,
        ));
        robot
            .put_suffix("sensor/points", c.encode_to_vec(), "foxglove.PointCloud")
            .expect("cloud");
        if k % 300 == 0 {
            rss.push(rss_mb());
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    let cpu = thread_cpu_s(&["xr-hub", "xr-server"]) - cpu0;
    measuring.store(false, Ordering::Relaxed);
    stop.store(true, Ordering::Relaxed);
    let loaded = tick.join().expect("ticker").quantiles();
    let loaded_fifo = tick_fifo.join().expect("ticker").quantiles();
    rss.push(rss_mb());

    let lat = latencies.lock().expect("lat");
    let mut all = Histogram::default();
    let mut worst_p99 = 0.0f64;
    let mut rates = Vec::new();
    for (i, h) in lat.iter().enumerate() {
        let q = h.quantiles();
        worst_p99 = worst_p99.max(q.p99);
        rates.push(counts[i].load(Ordering::Relaxed) as f64 / seconds);
        all.merge(h);
    }
    let q = all.quantiles();
    let min_rate = rates.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "fanout: {clients} clients + 1 stalled, {points}-point clouds at 30 Hz for {seconds} s on loopback (TLS), coding {} ({})",
        coding as u8,
        coding.name()
    );
    println!(
        "  publish → client receive: p50 {:.1} ms, p99 {:.1} ms (worst client p99 {:.1} ms), max {:.1} ms",
        q.p50 / 1e3,
        q.p99 / 1e3,
        worst_p99 / 1e3,
        q.max / 1e3
    );
    println!(
        "  cloud rate per client: min {min_rate:.1} Hz; bytes per point on the wire {:.2} (with colour; the last cloud's)",
        *bytes_per_point.lock().expect("bpp")
    );
    let mbps: Vec<f64> = received
        .iter()
        .map(|r| r.load(Ordering::Relaxed) as f64 * 8.0 / seconds / 1e6)
        .collect();
    println!(
        "  per client: cap {} Mbit/s; received max {:.1}, min {:.1} Mbit/s (averaged over the run, at the client's socket); clouds over the cap skipped: {}",
        if max_mbps == 0 {
            "none".to_string()
        } else {
            max_mbps.to_string()
        },
        mbps.iter().copied().fold(0.0, f64::max),
        mbps.iter().copied().fold(f64::INFINITY, f64::min),
        stats.clouds_over_cap.load(Ordering::Relaxed)
    );
    let load = |a: &AtomicU64| a.load(Ordering::Relaxed) as f64;
    println!(
        "  points per cloud sent {:.0} (of {points}); cloud bytes per point over the run {:.2}",
        load(&stats.points) / load(&stats.clouds).max(1.0),
        load(&stats.cloud_bytes) / load(&stats.points).max(1.0)
    );
    println!(
        "  stalled client closed: {} (sessions closed for stalling: {}); degradations: {}",
        stats.stalled.load(Ordering::Relaxed) > 0,
        stats.stalled.load(Ordering::Relaxed),
        stats.degraded.load(Ordering::Relaxed)
    );
    println!(
        "  bridge CPU (xr-hub + xr-server threads): {:.1} % of one core in all, {:.2} % per client",
        cpu / seconds * 100.0,
        cpu / seconds * 100.0 / clients as f64
    );
    println!(
        "  1 kHz loop lateness, normal priority: alone p99 {:.0} µs (max {:.0}); under the load p99 {:.0} µs (max {:.0})",
        idle.p99, idle.max, loaded.p99, loaded.max
    );
    println!(
        "  1 kHz loop lateness, SCHED_FIFO (as the demo's loops): alone p99 {:.0} µs (max {:.0}); under the load p99 {:.0} µs (max {:.0})",
        idle_fifo.p99, idle_fifo.max, loaded_fifo.p99, loaded_fifo.max
    );
    println!("  RSS every 10 s (MB): {rss:.0?}");
    stalled.abort();
    drop(client_rt);
}
