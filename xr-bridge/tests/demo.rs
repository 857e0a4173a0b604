//! The whole path on a real system: `spirit demo`'s nodes over zenoh → the bridge (read-only
//! zenoh subscriber) → TLS WebSocket → a Rust client and the WebXR page in headless Chromium.
//! What the clients show is compared with what an independent zenoh subscriber saw published.

mod support;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use foxglove::messages::PointCloud as FoxgloveCloud;
use prost::Message as _;
use spirit_core::eval::BetaCalibration;
use spirit_core::msg::cloud::cloud_from_foxglove;
use spirit_core::msg::convert::stamp_ns;
use spirit_core::msg::v1;
use spirit_core::net::{NetArgs, Node};
use spirit_core::runtime::{DemoSetup, LiveOptions, free_loopback_port, run_zenoh};
use spirit_core::sim::{Scenario, ScenarioConfig};
use spirit_core::twin::DigitalTwin;
use spirit_xr_bridge::client;
use spirit_xr_bridge::hub::open_node;
use spirit_xr_bridge::protocol::{ClientMessage, CloudCoding, ServerMessage};
use spirit_xr_bridge::session::SessionLimits;
use support::TestBridge;
use support::cdp::{self, Chromium};

/// What the independent subscriber saw, by stamp.
#[derive(Default)]
struct Published {
    authority: BTreeMap<i64, v1::AuthorityState>,
    clouds: BTreeMap<i64, FoxgloveCloud>,
}

fn mode_name(mode: i32) -> &'static str {
    [
        "none",
        "grasp_valve",
        "turn_valve",
        "pick_cage",
        "place_cage",
    ]
    .get(usize::try_from(mode).unwrap_or(0))
    .copied()
    .unwrap_or("none")
}

fn source_name(source: i32) -> &'static str {
    ["unspecified", "uncertainty", "pedal", "failsafe"]
        .get(usize::try_from(source).unwrap_or(0))
        .copied()
        .unwrap_or("unspecified")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_bridge_serves_the_running_demo_to_a_client_and_the_webxr_page() {
    // The demo: five nodes on zenoh, listening on an endpoint the bridge joins.
    let twin = DigitalTwin::mockup().expect("twin");
    let beta_path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/authority/beta.json");
    let beta: BetaCalibration =
        serde_json::from_str(&std::fs::read_to_string(beta_path).expect("beta"))
            .expect("beta json");
    let setup = DemoSetup::new(twin, beta.betas().expect("betas")).expect("setup");
    let estimator = setup.estimator().expect("estimator");
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let stop = Arc::new(AtomicBool::new(false));
    let options = LiveOptions {
        listen: vec![endpoint.clone()],
        status_every_s: None,
        perception_threads: 1,
        realtime: false,
        wake: spirit_core::runtime::LoopWake::default(),
        record: None,
        repeat: true,
        stop: Some(Arc::clone(&stop)),
        ros2: None,
    };
    let config = ScenarioConfig::new(Scenario::Nominal, 180_000_000_000, 3);
    let demo = std::thread::Builder::new()
        .name("demo".into())
        .spawn(move || run_zenoh(&setup, &config, Box::new(estimator), &options))
        .expect("demo thread");

    // The bridge joins it; an independent subscriber records what was published.
    let bridge = TestBridge::start("demo", SessionLimits::default()).await;
    let args = NetArgs::loopback(None, Some(endpoint.clone()));
    let node = open_node(&args, "demo").expect("bridge node");
    let _sub = bridge.hub.subscribe(&node).expect("subscribe");
    let published = Arc::new(Mutex::new(Published::default()));
    let watcher = Node::open(&args, "demo", "test-watcher").expect("watcher");
    let sink = Arc::clone(&published);
    let _watch = watcher
        .raw_subscriber(move |s| {
            let mut p = sink
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            if s.key.ends_with("authority/state")
                && let Ok(m) = v1::AuthorityState::decode(&s.payload[..])
                && let Ok(t) = stamp_ns(m.timestamp.as_ref(), "AuthorityState")
            {
                p.authority.insert(t, m);
                while p.authority.len() > 50_000 {
                    p.authority.pop_first();
                }
            } else if s.key.ends_with("sensor/points")
                && let Ok(m) = FoxgloveCloud::decode(&s.payload[..])
            {
                let t = m.timestamp.as_ref().map_or(0, |t| {
                    i64::from(t.sec()) * 1_000_000_000 + i64::from(t.nsec())
                });
                p.clouds.insert(t, m);
                while p.clouds.len() > 30 {
                    p.clouds.pop_first();
                }
            }
        })
        .expect("watcher subscription");

    // A Rust client: telemetry and a cloud equal to what was published with the same stamp.
    let mut c = bridge.client().await;
    client::send(
        &mut c,
        &ClientMessage::Hello {
            point_budget: 100_000,
            max_cloud_rate_hz: 30.0,
            camera_rate_hz: 0.0,
            name: "demo-test".into(),
            cloud_codings: vec![CloudCoding::Box16],
        },
    )
    .await
    .expect("hello");
    let (mut telemetry_ok, mut cloud_ok) = (false, false);
    let deadline = Instant::now() + Duration::from_mins(2);
    while !(telemetry_ok && cloud_ok) {
        assert!(
            Instant::now() < deadline,
            "telemetry {telemetry_ok}, cloud {cloud_ok}"
        );
        let (h, m, _) = tokio::time::timeout(Duration::from_mins(1), client::recv(&mut c))
            .await
            .expect("messages keep coming")
            .expect("message");
        tokio::time::sleep(Duration::from_millis(20)).await;
        let p = published
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        match m {
            ServerMessage::Telemetry(t) => {
                if let Some(a) = p.authority.get(&h.stamp_ns) {
                    // Exact: the bridge converts f64 → f32 once, as here.
                    assert_eq!(t.alpha.to_bits(), (a.alpha as f32).to_bits());
                    // Unknown values (NaN on zenoh) travel as −1 (PROTOCOL.md).
                    let beta = if a.beta.is_finite() {
                        a.beta as f32
                    } else {
                        -1.0
                    };
                    assert_eq!(t.beta.to_bits(), beta.to_bits());
                    assert_eq!(t.reason, a.reason);
                    assert_eq!(t.reason_detail, a.reason_detail);
                    assert_eq!(i32::from(t.mode), a.mode);
                    telemetry_ok = true;
                }
            }
            ServerMessage::Cloud(cloud) => {
                if let Some(src) = p.clouds.get(&h.stamp_ns) {
                    let src = cloud_from_foxglove(src).expect("published cloud");
                    assert_eq!(cloud.cloud.len(), src.len());
                    let step = cloud.cloud.extent.iter().fold(0.0f32, |a, e| a.max(*e)) / 65_535.0;
                    for (i, p) in src.points().iter().enumerate() {
                        let q = cloud.cloud.point(i).cast::<f64>();
                        assert!((q - p).norm() <= f64::from(step), "point {i}");
                    }
                    cloud_ok = true;
                }
            }
            _ => {}
        }
    }

    // The WebXR page in headless Chromium: it connects, draws the cloud, and its telemetry
    // text equals the published authority state with the stamp it shows.
    let chromium = cdp::binary().expect(
        "chromium is not installed: run `bash scripts/setup-headless.sh` (installs Debian's chromium)",
    );
    let url = format!(
        "https://127.0.0.1:{}/#token={}&budget=20000&rate=10",
        bridge.addr.port(),
        bridge.token
    );
    let mut page = Chromium::open(&chromium, &url, bridge.dir.join("chromium")).await;
    let deadline = Instant::now() + Duration::from_mins(1);
    loop {
        let ready = page
            .eval("!!(window.spirit && window.spirit.clouds > 2 && window.spirit.cameraFrames > 0 && window.spirit.telemetry && window.spirit.telemetry.beta >= 0)")
            .await;
        if ready == serde_json::Value::Bool(true) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the page never showed a cloud and telemetry: {}",
            page.eval("JSON.stringify({err: window.spirit && window.spirit.lastError, close: window.spirit && window.spirit.close, link: document.getElementById('link').textContent})").await
        );
        tokio::time::sleep(Duration::from_millis(250)).await;
    }
    let shown = page
        .eval(
            "(() => { const t = window.spirit.telemetry, $ = (i) => document.getElementById(i).textContent;
              return { stamp: String(t.stampNs), alpha: $('alpha'), beta: $('beta'), mode: $('mode'),
                       source: $('source'), reason: $('reason'), points: window.spirit.cloudPoints,
                       camera: window.spirit.camera, error: window.spirit.lastError,
                       total: window.spirit.cloudTotal, coding: window.spirit.cloudCoding,
                       codings: [...new Set(window.spirit.cloudTimes.map((t) => t[3]))] }; })()",
        )
        .await;
    let stamp: i64 = shown["stamp"]
        .as_str()
        .expect("stamp")
        .parse()
        .expect("stamp");
    let a = published
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .authority
        .get(&stamp)
        .cloned()
        .expect("the page's telemetry was published");
    assert_eq!(shown["alpha"], format!("{:.2}", a.alpha), "{shown}");
    let beta: f64 = shown["beta"]
        .as_str()
        .expect("beta")
        .parse()
        .expect("beta number");
    assert!(
        (beta - a.beta).abs() <= 1e-3 * a.beta.abs(),
        "{shown} vs β {}",
        a.beta
    );
    assert_eq!(shown["mode"], mode_name(a.mode), "{shown}");
    assert_eq!(shown["source"], source_name(a.source), "{shown}");
    let reason = if a.reason_detail.is_empty() {
        &a.reason
    } else {
        &a.reason_detail
    };
    assert_eq!(shown["reason"], reason.as_str(), "{shown}");
    assert!(shown["points"].as_u64().unwrap_or(0) > 100, "{shown}");
    assert!(shown["error"].is_null(), "{shown}");
    // The page asked for the compact coding, got it, and decoded every point of the demo's
    // clouds with it (they fit its budget).
    assert_eq!(shown["coding"], 2, "{shown}");
    assert_eq!(shown["codings"], serde_json::json!([2]), "{shown}");
    assert_eq!(shown["points"], shown["total"], "{shown}");
    // The depth camera's JPEG frames reach the camera panel at the sensor's resolution.
    assert_eq!(shown["camera"]["name"], "depth", "{shown}");
    assert_eq!(
        (
            shown["camera"]["width"].as_u64(),
            shown["camera"]["height"].as_u64()
        ),
        (Some(160), Some(120)),
        "{shown}"
    );

    // The authority can switch between the telemetry read above and the screenshot (the demo
    // runs on), and a screenshot can show the frame painted just before a switch the page has
    // already made: the panel's state is read on both sides of the screenshot, and a screenshot
    // whose panel does not show that state is taken again (a few times, then it fails).
    let panel_class = "document.getElementById('authority').className";
    // The α panel has the authority colour (assist green / teleop amber, style.css) of a state
    // the page was in around the screenshot.
    let (assist, teleop) = ([0x1f, 0x6f, 0x45], [0x9a, 0x5a, 0x16]);
    let near = |p: &image::Rgb<u8>, c: [u8; 3]| p.0.iter().zip(c).all(|(x, y)| x.abs_diff(y) < 12);
    let count = |img: &image::RgbImage, c: [u8; 3]| img.pixels().filter(|p| near(p, c)).count();
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("xr-page.png");
    let (img, classes, panel_pixels) = {
        let mut attempt = 0;
        loop {
            let before = page.eval(panel_class).await;
            let png = page.screenshot().await;
            let after = page.eval(panel_class).await;
            attempt += 1;
            std::fs::write(&out, &png).expect("screenshot file");
            let img = image::load_from_memory(&png).expect("png").to_rgb8();
            let classes = [before, after];
            let panel_pixels = classes
                .iter()
                .map(|class| match class.as_str() {
                    Some("teleop") => count(&img, teleop),
                    Some("assist") => count(&img, assist),
                    other => panic!("the α panel has no authority class: {other:?}"),
                })
                .max()
                .unwrap_or(0);
            if panel_pixels > 1000 || attempt == 5 {
                break (img, classes, panel_pixels);
            }
            tokio::time::sleep(Duration::from_millis(300)).await;
        }
    };
    assert!(
        panel_pixels > 1000,
        "α panel ({classes:?}) not visible ({panel_pixels} pixels; assist {}, teleop {}), see {}",
        count(&img, assist),
        count(&img, teleop),
        out.display()
    );
    // The cloud: saturated (height-coloured) pixels right of the panel, where the twin is grey.
    let cloud_pixels = img
        .enumerate_pixels()
        .filter(|(x, _, p)| {
            *x > 340 && {
                let [r, g, b] = p.0.map(i32::from);
                (b - r) > 60 || (r - b) > 60 && g > 80
            }
        })
        .count();
    assert!(
        cloud_pixels > 300,
        "cloud not visible ({cloud_pixels} pixels), see {}",
        out.display()
    );

    // The authority node's `scene` reached the bridge and was used (none refused).
    {
        let decode = bridge
            .hub
            .channels()
            .stats
            .decode
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .get("scene")
            .cloned()
            .unwrap_or_default();
        assert!(decode.accepted > 10, "scene accepted {}", decode.accepted);
        assert_eq!(decode.rejected, 0, "{:?}", decode.by_cause);
    }

    drop(page);
    stop.store(true, Ordering::Relaxed);
    let summary = demo.join().expect("demo thread");
    assert!(summary.is_ok(), "{summary:?}");
}
