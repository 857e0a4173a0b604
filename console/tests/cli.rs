//! `spirit-console` end to end: headless frames from a replay (PNG files a viewer opens), and
//! clear errors for bad flags and bad files.

mod support;

use std::path::PathBuf;
use std::process::Command;

use spirit_console::synthetic::{SyntheticSession, to_mcap};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spirit-console"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    c.env("RUST_LOG", "error");
    c
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("spirit-console-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

#[test]
fn headless_replay_writes_frames() {
    let dir = temp("frames");
    let file = dir.join("session.mcap");
    let samples = support::messages(&SyntheticSession {
        duration_s: 3.0,
        failure_s: Some(2.0..3.0),
        ..SyntheticSession::default()
    });
    std::fs::write(&file, to_mcap(&samples).expect("mcap")).expect("write");
    let out = dir.join("png");
    let o = bin()
        .args(["--headless", "--replay"])
        .arg(&file)
        .args([
            "--frames",
            "3",
            "--size",
            "640x360",
            "--frame-interval-ms",
            "1000",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value =
        serde_json::from_slice(&o.stdout).expect("one JSON line on stdout");
    assert_eq!(report["frames"], 3);
    for i in 0..3 {
        let img = image::open(out.join(format!("frame_{i:04}.png")))
            .expect("a PNG")
            .to_rgba8();
        assert_eq!(img.dimensions(), (640, 360));
        let first = *img.get_pixel(0, 0);
        assert!(img.pixels().any(|p| *p != first), "frame {i} is blank");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_flags_and_files_are_named() {
    let o = bin()
        .args(["--headless", "--replay", "/nonexistent/session.mcap"])
        .output()
        .expect("run");
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("/nonexistent/session.mcap"), "{e}");

    let dir = temp("bad");
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"definitely not mcap").expect("write");
    let o = bin().arg("--replay").arg(&junk).output().expect("run");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("not an MCAP file"), "{e}");

    let o = bin()
        .args(["--headless", "--replay"])
        .arg(&junk)
        .args(["--size", "0x0"])
        .output()
        .expect("run");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{e}");

    let o = bin().output().expect("run");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("--demo, --connect ENDPOINT or --replay"),
        "{e}"
    );

    let o = bin()
        .args(["--replay"])
        .arg(&junk)
        .args(["--pedal-key", "NoSuchKey"])
        .output()
        .expect("run");
    assert!(!o.status.success());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_backend_pacing_and_authority_rule_flags_are_refused_with_their_names() {
    let refused = |args: &[&str], needle: &str| {
        let o = bin().args(args).output().expect("run");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(e.contains(needle), "{args:?}: {e}");
    };
    // An unknown backend lists the choices.
    refused(&["--demo", "--backend", "opengl"], "vulkan, gl");
    refused(&["--demo", "--dwell-ms", "NaN"], "--dwell-ms");
    refused(&["--demo", "--dwell-ms=-5"], "--dwell-ms");
    refused(&["--demo", "--ramp-ms", "61000"], "--ramp-ms");
    refused(&["--demo", "--dwell-estimates", "0"], "--dwell-estimates");
    refused(&["--demo", "--max-fps=-3"], "--max-fps");
    refused(&["--demo", "--cpu-budget", "0"], "--cpu-budget");
    refused(&["--demo", "--gui-nice", "25"], "--gui-nice");
    refused(&["--demo", "--quit-after", "0"], "--quit-after");
    refused(&["--demo", "--render-scale", "2"], "--render-scale");
    refused(&["--demo", "--render-scale", "NaN"], "--render-scale");
    refused(&["--demo", "--antialias", "maybe"], "auto, on, off");
}

#[test]
fn the_embedded_system_child_refuses_a_request_that_is_not_the_consoles() {
    let o = bin()
        .args([spirit_console::source::CHILD_FLAG, "{not json"])
        .output()
        .expect("run");
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("not a request from the console"),
        "{e}"
    );
}
