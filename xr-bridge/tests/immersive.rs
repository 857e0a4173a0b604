//! The XR page's immersive path, executed (issue #18): headless Chromium with Meta's Immersive
//! Web Emulation Runtime (npm `iwer`, an emulated Quest 3 injected before the page's scripts)
//! enters `immersive-ar` and `immersive-vr` from the page's buttons, renders ≥ 100 XR frames with
//! the scene anchored 2 m ahead of the head at 1:1, sends head poses that follow the emulated
//! headset, re-anchors on a controller's select, and ends cleanly back to the inline view.
//!
//! Not emulated (README lists them as untested): the HoloLens 2 browser itself, its certificate
//! trust, see-through optics, hand tracking's own gestures.

mod support;

use std::time::{Duration, Instant};

use spirit_core::net::wall_clock_ns;
use spirit_xr_bridge::session::SessionLimits;
use spirit_xr_bridge::synthetic;
use support::cdp;
use support::{TestBridge, open_emulated_page, wait_for};

fn xyz(v: &serde_json::Value) -> [f64; 3] {
    let f = |i: usize| v[i].as_f64().unwrap_or(f64::NAN);
    [f(0), f(1), f(2)]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_immersive_sessions_run_in_an_emulated_headset() {
    let Some(chromium) = cdp::binary() else {
        panic!("chromium is not installed: run `bash scripts/setup-headless.sh`");
    };
    let bridge = TestBridge::start("immersive", SessionLimits::default()).await;
    let feed = {
        let channels = bridge.hub.sender();
        tokio::spawn(async move {
            for k in 0u64.. {
                let now = wall_clock_ns();
                channels.push(synthetic::robot_sample("demo", now));
                channels.push(synthetic::authority_sample("demo", now, 0.5, 0.01, 0.05));
                if k % 3 == 0 {
                    channels.push(synthetic::cloud_sample("demo", 20_000, now, k));
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
    };
    // An emulated Quest 3 (it offers immersive-ar and immersive-vr), reachable by the test.
    let mut page = open_emulated_page(&chromium, &bridge, 20_000).await;
    wait_for(
        &mut page,
        "!!(window.spirit && window.spirit.clouds > 0 && window.spirit.xr \
         && !document.getElementById('enter-ar').hidden && !document.getElementById('enter-vr').hidden)",
        "the page offers neither AR nor VR with the emulator installed",
        Duration::from_mins(1),
    )
    .await;

    for (mode, button) in [("immersive-ar", "enter-ar"), ("immersive-vr", "enter-vr")] {
        let sessions_before = page.eval("window.spirit.xr.sessions").await;
        let views_before = bridge
            .stats
            .views
            .load(std::sync::atomic::Ordering::Relaxed);
        // The emulated head at 1.6 m, looking ahead (−z), as the session starts.
        page.eval(
            "__xrDevice.position.set(0, 1.6, 0); __xrDevice.quaternion.set(0, 0, 0, 1); true",
        )
        .await;
        page.eval_as_user(&format!(
            "document.getElementById('{button}').click(); true"
        ))
        .await;
        wait_for(
            &mut page,
            &format!(
                "window.spirit.xr.mode === '{mode}' && window.spirit.xr.frames >= 100 \
                 && window.spirit.xr.sessions === {sessions_before} + 1"
            ),
            &format!("{mode}: fewer than 100 XR frames"),
            Duration::from_mins(1),
        )
        .await;
        // Anchored 2 m ahead of the head and 1 m below it, at 1:1: the robot's world origin in
        // the session's reference space.
        let xr = page.eval("window.spirit.xr").await;
        let (anchor, head_in_xr) = (xyz(&xr["anchorInXr"]), xyz(&xr["headInXr"]));
        assert!(
            (anchor[0] - head_in_xr[0]).abs() < 1e-3
                && (anchor[1] - (head_in_xr[1] - 1.0)).abs() < 1e-3
                && (anchor[2] - (head_in_xr[2] - 2.0)).abs() < 1e-3,
            "{mode}: anchor {anchor:?}, head {head_in_xr:?}"
        );
        // The head in the robot's world (z-up): the origin is 2 m ahead, so the head sits at
        // y = −2 and 1 m above the origin.
        let head = xyz(&xr["headInWorld"]);
        assert!(
            head[0].abs() < 1e-3 && (head[1] + 2.0).abs() < 1e-3 && (head[2] - 1.0).abs() < 1e-3,
            "{mode}: head {head:?}"
        );

        // The wearer steps 0.5 m to the right: the head pose the bridge receives follows.
        page.eval("__xrDevice.position.set(0.5, 1.6, 0); true")
            .await;
        let deadline = Instant::now() + Duration::from_secs(20);
        loop {
            let last = *bridge
                .stats
                .last_view
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let views = bridge
                .stats
                .views
                .load(std::sync::atomic::Ordering::Relaxed);
            if let Some(p) = last
                && views > views_before
                && (p.translation.x - 0.5).abs() < 1e-3
            {
                assert!(
                    (p.translation.y + 2.0).abs() < 1e-3 && (p.translation.z - 1.0).abs() < 1e-3,
                    "{mode}: view {p:?}"
                );
                break;
            }
            assert!(
                Instant::now() < deadline,
                "{mode}: the bridge never saw the moved head ({views} views, last {last:?})"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        }

        // A controller's select re-anchors the scene ahead of where the wearer now stands.
        let anchors = page.eval("window.spirit.xr.anchors").await;
        // Pressed and released, each held for a few XR frames (the emulator applies a button's
        // value on the next frame; a slow machine renders few per second).
        for value in [1, 0] {
            let frames = page.eval("window.spirit.xr.frames").await;
            page.eval(&format!(
                "__xrDevice.controllers.right.updateButtonValue('trigger', {value}); true"
            ))
            .await;
            wait_for(
                &mut page,
                &format!("window.spirit.xr.frames >= {frames} + 3"),
                &format!("{mode}: frames while the trigger is {value}"),
                Duration::from_secs(20),
            )
            .await;
        }
        wait_for(
            &mut page,
            &format!("window.spirit.xr.anchors > {anchors}"),
            &format!("{mode}: select did not re-anchor"),
            Duration::from_secs(10),
        )
        .await;
        let xr = page.eval("window.spirit.xr").await;
        let (anchor, moved) = (xyz(&xr["anchorInXr"]), xyz(&xr["headInXr"]));
        assert!(
            (anchor[0] - moved[0]).abs() < 1e-3
                && (moved[0] - head_in_xr[0] - 0.5).abs() < 1e-3
                && (anchor[2] - (moved[2] - 2.0)).abs() < 1e-3,
            "{mode}: re-anchored at {anchor:?}, head {moved:?}"
        );

        // One XR frame, as the emulator shows it: the twin and the cloud drawn, not an empty view.
        let png = page.screenshot().await;
        let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("xr-{}.png", mode.trim_start_matches("immersive-")));
        std::fs::write(&out, &png).expect("screenshot file");
        let img = image::load_from_memory(&png).expect("png").to_rgb8();
        let lit = img
            .pixels()
            .filter(|p| p.0.iter().map(|&c| u32::from(c)).sum::<u32>() > 150)
            .count();
        // The cloud's colours (saturated blue to magenta) exist only in the XR render: in AR the
        // page's own panel shows through, but no part of it is that saturated.
        let saturated = img
            .pixels()
            .filter(|p| p.0.iter().max().unwrap_or(&0) - p.0.iter().min().unwrap_or(&0) > 120)
            .count();
        assert!(
            lit * 50 > img.pixels().count() && saturated * 500 > img.pixels().count(),
            "{mode}: the XR frame lacks the scene ({lit} lit, {saturated} cloud-coloured pixels; {})",
            out.display()
        );

        // The session ends cleanly and the inline view takes over again.
        let inline = page.eval("window.spirit.xr.inlineFrames").await;
        page.eval("__xrDevice.activeSession.end(); true").await;
        wait_for(
            &mut page,
            &format!(
                "window.spirit.xr.mode === null && window.spirit.xr.inlineFrames > {inline} + 5"
            ),
            &format!("{mode}: did not end back to the inline view"),
            Duration::from_secs(20),
        )
        .await;
        assert!(
            page.eval("window.spirit.lastError").await.is_null(),
            "{mode}: {}",
            page.eval("window.spirit.lastError").await
        );
    }

    // A session that ends in the middle of a frame (from a callback of the frame loop, with
    // the page's next frame already requested), three times: each ends cleanly back to the
    // inline view, no error, and the bridge keeps serving the page's one connection.
    for round in 0..3 {
        let ended = page
            .eval("window.spirit.xr.ended")
            .await
            .as_u64()
            .unwrap_or(0);
        page.eval_as_user("document.getElementById('enter-vr').click(); true")
            .await;
        wait_for(
            &mut page,
            "window.spirit.xr.mode === 'immersive-vr' && window.spirit.xr.frames > 3",
            "a session to end mid-frame",
            Duration::from_mins(1),
        )
        .await;
        page.eval(
            "(() => { const s = __xrDevice.activeSession; \
               s.requestAnimationFrame(() => s.end()); return true; })()",
        )
        .await;
        let inline = page.eval("window.spirit.xr.inlineFrames").await;
        wait_for(
            &mut page,
            &format!(
                "window.spirit.xr.mode === null && window.spirit.xr.ended === {ended} + 1 \
                 && window.spirit.xr.inlineFrames > {inline} + 3"
            ),
            &format!("round {round}: the session ended mid-frame did not end cleanly"),
            Duration::from_secs(30),
        )
        .await;
        assert!(
            page.eval("window.spirit.lastError").await.is_null(),
            "round {round}: {}",
            page.eval("window.spirit.lastError").await
        );
    }
    assert_eq!(
        bridge.stats.open.load(std::sync::atomic::Ordering::Relaxed),
        1,
        "the page's connection stays open"
    );
    feed.abort();
}
