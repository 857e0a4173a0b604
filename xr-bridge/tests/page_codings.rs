//! The page's cloud codings in real Chromium: it asks for coding 2, inflates it (fflate's raw
//! DEFLATE, vendored) and draws every point as published; a page that claims the coding but
//! cannot decode it (a broken inflater, injected) says so, asks for coding 1 and goes on — the
//! bridge keeps serving it; `#coding=1` asks for coding 1 from the start.

mod support;

use std::sync::atomic::Ordering;
use std::time::Duration;

use spirit_core::net::wall_clock_ns;
use spirit_xr_bridge::session::SessionLimits;
use spirit_xr_bridge::synthetic;
use support::cdp;
use support::{TestBridge, wait_for};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_page_decodes_compact_clouds_and_falls_back_when_it_cannot() {
    let Some(chromium) = cdp::binary() else {
        panic!("chromium is not installed: run `bash scripts/setup-headless.sh`");
    };
    let bridge = TestBridge::start("page-codings", SessionLimits::default()).await;
    let feed = {
        let channels = bridge.hub.sender();
        tokio::spawn(async move {
            for k in 0u64.. {
                let now = wall_clock_ns();
                channels.push(synthetic::robot_sample("demo", now));
                channels.push(synthetic::authority_sample("demo", now, 0.5, 0.01, 0.05));
                channels.push(synthetic::cloud_sample("demo", 30_000, now, 3));
                let _ = k;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
    };
    let url = |extra: &str| {
        format!(
            "https://127.0.0.1:{}/#token={}&budget=50000&rate=10{extra}",
            bridge.addr.port(),
            bridge.token
        )
    };

    // A browser that inflates: coding 2, every point, no error.
    let mut page = cdp::Chromium::open(&chromium, &url(""), bridge.dir.join("chromium-2")).await;
    wait_for(
        &mut page,
        "!!(window.spirit && window.spirit.cloudTimes.length >= 5)",
        "five clouds drawn",
        Duration::from_mins(1),
    )
    .await;
    let s = page
        .eval(
            "({ coding: window.spirit.cloudCoding, points: window.spirit.cloudPoints, \
               codings: [...new Set(window.spirit.cloudTimes.map((t) => t[3]))], \
               error: window.spirit.lastError, link: document.getElementById('link').textContent })",
        )
        .await;
    assert_eq!(s["coding"], 2, "{s}");
    assert_eq!(s["codings"], serde_json::json!([2]), "{s}");
    assert_eq!(s["points"], 30_000, "{s}");
    assert!(s["error"].is_null(), "{s}");
    // The points the page decoded (every 97th, cloud frame) are the published ones, to half
    // a millimetre plus coding 1's box step: the browser's inflate and the ray prediction in
    // JavaScript agree with the Rust encoder.
    page.eval("window.spirit.keepCloud = true").await;
    let seq = page
        .eval("window.spirit.clouds")
        .await
        .as_u64()
        .unwrap_or(0);
    wait_for(
        &mut page,
        &format!("window.spirit.clouds > {seq} + 1 && !!window.spirit.lastCloud"),
        "a kept cloud",
        Duration::from_mins(1),
    )
    .await;
    let sampled = page
        .eval(
            "Array.from(window.spirit.lastCloud.points.filter((_, k) => Math.floor(k / 3) % 97 === 0))",
        )
        .await;
    let sampled: Vec<f64> = sampled
        .as_array()
        .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
        .unwrap_or_default();
    let source = synthetic::cloud_points(30_000, 0, 3);
    let mut compared = 0;
    for (k, p) in sampled.chunks_exact(3).enumerate() {
        let i = k * 97;
        for a in 0..3 {
            let published = f64::from(source[i][a]);
            assert!(
                (p[a] - published).abs() <= 0.5e-3 + 2.0 / 131_070.0 + 1e-6,
                "point {i} axis {a}: page {} vs published {published}",
                p[a]
            );
        }
        compared += 1;
    }
    assert_eq!(compared, 30_000_usize.div_ceil(97));
    let compact = bridge.stats.compact_clouds.load(Ordering::Relaxed);
    assert!(compact >= 5, "{compact}");
    drop(page);

    // A page whose inflater fails: it names it, falls back to coding 1, keeps drawing.
    let mut page =
        cdp::Chromium::open(&chromium, &url(""), bridge.dir.join("chromium-broken")).await;
    wait_for(
        &mut page,
        "!!window.spirit",
        "the page",
        Duration::from_mins(1),
    )
    .await;
    page.eval(
        "window.spirit.inflateRaw = () => { throw new Error('inflate is broken here'); }; true",
    )
    .await;
    wait_for(
        &mut page,
        "!!(window.spirit && window.spirit.codingFallbacks >= 1 && window.spirit.cloudCoding === 1 \
           && window.spirit.cloudTimes.filter((t) => t[3] === 1).length >= 3)",
        "the fallback to coding 1",
        Duration::from_mins(1),
    )
    .await;
    let s = page
        .eval("({ error: window.spirit.lastError, points: window.spirit.cloudPoints, log: document.getElementById('events').textContent })")
        .await;
    assert!(
        s["error"]
            .as_str()
            .is_some_and(|e| e.contains("inflate is broken here")),
        "{s}"
    );
    assert!(
        s["log"]
            .as_str()
            .is_some_and(|l| l.contains("asking for the 16-bit coding")),
        "{s}"
    );
    assert!(s["points"].as_u64().unwrap_or(0) > 1000, "{s}");
    drop(page);

    // `#coding=1` asks for coding 1 from the start.
    let mut page =
        cdp::Chromium::open(&chromium, &url("&coding=1"), bridge.dir.join("chromium-1")).await;
    wait_for(
        &mut page,
        "!!(window.spirit && window.spirit.cloudTimes.length >= 3)",
        "three clouds drawn",
        Duration::from_mins(1),
    )
    .await;
    let s = page
        .eval("({ coding: window.spirit.cloudCoding, fallbacks: window.spirit.codingFallbacks, codings: [...new Set(window.spirit.cloudTimes.map((t) => t[3]))] })")
        .await;
    assert_eq!(s["coding"], 1, "{s}");
    assert_eq!(s["fallbacks"], 0, "{s}");
    assert_eq!(s["codings"], serde_json::json!([1]), "{s}");
    feed.abort();
}
