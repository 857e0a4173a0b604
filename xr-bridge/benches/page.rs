//! The WebXR page's own costs, measured in headless Chromium (issue #18's page benchmark):
//! decoding a cloud message and uploading it (per 50k points, in each coding), and the whole
//! XR frame (draw + `gl.finish`, SwiftShader's software GPU included) with 100k points in an
//! emulated `immersive-vr` session (Meta's `iwer`, an emulated Quest 3).
//!
//! `cargo bench -p spirit-xr-bridge --bench page` (needs chromium: `scripts/setup-headless.sh`,
//! and npm for the emulator). Figures: BENCHMARKS.md, issue #18.

#[path = "../tests/support/mod.rs"]
mod support;

use std::time::Duration;

use spirit_core::net::wall_clock_ns;
use spirit_xr_bridge::session::SessionLimits;
use spirit_xr_bridge::synthetic;
use support::cdp::{self, Chromium};
use support::{TestBridge, open_emulated_page, wait_for};

/// (p50, p99, max) of `v`.
fn quantiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| {
        v.get(((v.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    (at(0.5), at(0.99), at(1.0))
}

fn numbers(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(serde_json::Value::as_f64).collect())
        .unwrap_or_default()
}

/// How fast the page counter `counter` (a JavaScript expression) grows, per second over 3 s of
/// the page's own clock.
async fn frames_per_s(page: &mut Chromium, counter: &str) -> f64 {
    let read = async |page: &mut Chromium| {
        let v = page.eval(&format!("[{counter}, performance.now()]")).await;
        (v[0].as_f64().unwrap_or(0.0), v[1].as_f64().unwrap_or(0.0))
    };
    let (n0, t0) = read(page).await;
    tokio::time::sleep(Duration::from_secs(3)).await;
    let (n1, t1) = read(page).await;
    (n1 - n0) / ((t1 - t0) * 1e-3).max(1e-9)
}

/// Feeds robot, authority and `points`-point clouds at 10 Hz until aborted.
fn feed(bridge: &TestBridge, points: usize) -> tokio::task::JoinHandle<()> {
    let channels = bridge.hub.sender();
    tokio::spawn(async move {
        for k in 0u64.. {
            let now = wall_clock_ns();
            channels.push(synthetic::robot_sample("demo", now));
            channels.push(synthetic::authority_sample("demo", now, 0.5, 0.01, 0.05));
            channels.push(synthetic::cloud_sample("demo", points, now, k));
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
}

/// Waits for 40 clouds in `page` and prints what decoding and uploading them cost.
async fn cloud_costs(page: &mut Chromium, coding: &str) {
    wait_for(
        page,
        "window.spirit && window.spirit.cloudTimes.length >= 40",
        "40 clouds",
        Duration::from_mins(2),
    )
    .await;
    let times = page.eval("window.spirit.cloudTimes").await;
    let rate = page.eval("window.spirit.receivedMbps").await;
    let rows: Vec<Vec<f64>> = times
        .as_array()
        .map(|a| a.iter().map(numbers).collect())
        .unwrap_or_default();
    let shown = quantiles(rows.iter().filter_map(|r| r.first().copied()).collect());
    let decode = quantiles(rows.iter().filter_map(|r| r.get(1).copied()).collect());
    let upload = quantiles(rows.iter().filter_map(|r| r.get(2).copied()).collect());
    let total = quantiles(
        rows.iter()
            .filter_map(|r| Some(r.get(1)? + r.get(2)?))
            .collect(),
    );
    let codings: Vec<f64> = rows.iter().filter_map(|r| r.get(3).copied()).collect();
    println!(
        "cloud message ({}–{} points; {coding}; codings seen {:?}; {rate} Mbit/s received) in the page: \
         decode p50 {:.2} / p99 {:.2} ms; dequantise + upload p50 {:.2} / p99 {:.2} ms; together \
         p50 {:.2} / p99 {:.2} / max {:.2} ms ({} clouds)",
        shown.0.min(shown.2),
        shown.2,
        {
            let mut c = codings.clone();
            c.dedup();
            c
        },
        decode.0,
        decode.1,
        upload.0,
        upload.1,
        total.0,
        total.1,
        total.2,
        rows.len()
    );
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let chromium = cdp::binary().expect("chromium is not installed: run scripts/setup-headless.sh");
    // No degradation: the page must get every point, slow or not (the figure is its cost).
    let limits = SessionLimits {
        min_point_budget: 100_000,
        min_cloud_rate_hz: 10.0,
        // Nor the bandwidth cap (it would decimate a 100k-point cloud to 50k at 10 Hz).
        max_bits_per_s: 1e12,
        ..SessionLimits::default()
    };
    let bridge = TestBridge::start("page-bench", limits).await;
    let mut page = open_emulated_page(&chromium, &bridge, 100_000).await;

    // Decode + upload of 50k-point clouds (40 of them), in the page's default coding (2) and,
    // from a second page that asks for it, coding 1.
    let feeding = feed(&bridge, 50_000);
    cloud_costs(
        &mut page,
        "coding 2 (grid-delta-deflate, the page's default)",
    )
    .await;
    // The same decode alone: one kept message decoded 50 times in one task (no frame drawn in
    // between, so the software GPU is not competing for this machine's two cores).
    page.eval("window.spirit.keepCloud = true").await;
    wait_for(
        &mut page,
        "!!window.spirit.lastCompact",
        "a kept compact cloud",
        Duration::from_mins(1),
    )
    .await;
    let alone = numbers(
        &page
            .eval_as_user(
                "(async () => { const { inflateCompactCloud } = await import('/protocol.js'); \
                 const m = window.spirit.lastCompact, t = []; \
                 for (let i = 0; i < 50; i++) { const t0 = performance.now(); inflateCompactCloud(m); t.push(performance.now() - t0); } \
                 return t; })()",
            )
            .await,
    );
    let a = quantiles(alone);
    println!(
        "coding 2 decode alone (50k points, inflate + planes, 50 runs): p50 {:.2} / p99 {:.2} / max {:.2} ms",
        a.0, a.1, a.2
    );
    let url = format!(
        "https://127.0.0.1:{}/#token={}&budget=100000&rate=10&coding=1",
        bridge.addr.port(),
        bridge.token
    );
    let mut box16 = Chromium::open(&chromium, &url, bridge.dir.join("chromium-box16")).await;
    cloud_costs(&mut box16, "coding 1 (box16)").await;
    drop(box16);
    feeding.abort();

    // The XR frame with 100k points, immersive-vr on the emulated Quest 3 (mono view).
    let feeding = feed(&bridge, 100_000);
    wait_for(
        &mut page,
        "window.spirit.cloudTotal === 100000 && !document.getElementById('enter-vr').hidden",
        "a 100k-point cloud shown",
        Duration::from_mins(2),
    )
    .await;
    // The inline view's frame rate with the same cloud, for comparison.
    let inline_fps = frames_per_s(&mut page, "window.spirit.xr.inlineFrames").await;
    page.eval_as_user(
        "window.spirit.xr.measure = true; document.getElementById('enter-vr').click(); true",
    )
    .await;
    wait_for(
        &mut page,
        "window.spirit.xr.frameMs.length >= 300",
        "300 measured XR frames",
        Duration::from_mins(3),
    )
    .await;
    let fps = frames_per_s(&mut page, "window.spirit.xr.frames").await;
    let frames = numbers(&page.eval("window.spirit.xr.frameMs").await);
    let points = page.eval("window.spirit.cloudPoints").await;
    feeding.abort();
    let f = quantiles(frames.clone());
    println!(
        "XR frame (immersive-vr, emulated Quest 3, {points} points, draw + gl.finish): p50 {:.1} / p99 {:.1} / max {:.1} ms over {} frames; {fps:.0} XR frames/s (inline view: {inline_fps:.0} frames/s) (target ≤ 11 ms at 90 Hz on a desktop GPU/CPU)",
        f.0,
        f.1,
        f.2,
        frames.len()
    );
}
