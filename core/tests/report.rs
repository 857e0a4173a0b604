//! `spirit report` as a researcher meets it: a real `spirit demo --record` session (zenoh on
//! loopback), its report's detections checked against the demo's own monitor (which watched the
//! control ticks, not the recording), the page opened in headless Chromium (its text and the
//! figure it draws), a cut copy of the recording named as cut, and both compared on one page.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn run(program: &str, args: &[&str]) -> Output {
    // From the workspace root, where `spirit demo` finds assets/authority/beta.json.
    Command::new(program)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args(args)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap_or_else(|e| panic!("{program} runs: {e}"))
}

fn spirit_ok(args: &[&str]) -> Value {
    let out = run(env!("CARGO_BIN_EXE_spirit"), args);
    assert!(
        out.status.success(),
        "spirit {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "spirit {args:?}: stdout is not JSON ({e}):\n{}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn chromium() -> PathBuf {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find_map(|name| {
            std::env::var_os("PATH").and_then(|paths| {
                std::env::split_paths(&paths)
                    .map(|d| d.join(name))
                    .find(|p| p.is_file())
            })
        })
        .expect("chromium is not installed: run `bash scripts/setup-headless.sh`")
}

/// Chromium's DOM of `page` after load, and a screenshot of it (`shot`).
fn open_in_chromium(page: &Path, shot: &Path, profile: &Path) -> String {
    let url = format!("file://{}", page.display());
    let common = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
    ];
    let profile = format!("--user-data-dir={}", profile.display());
    let mut dom_args: Vec<&str> = common.to_vec();
    dom_args.extend([profile.as_str(), "--dump-dom", url.as_str()]);
    let dom = run(s(&chromium()), &dom_args);
    assert!(
        dom.status.success(),
        "chromium --dump-dom: {}",
        String::from_utf8_lossy(&dom.stderr)
    );
    let screenshot = format!("--screenshot={}", shot.display());
    let mut shot_args: Vec<&str> = common.to_vec();
    shot_args.extend([
        profile.as_str(),
        "--window-size=1500,1600",
        screenshot.as_str(),
        url.as_str(),
    ]);
    let out = run(s(&chromium()), &shot_args);
    assert!(
        out.status.success(),
        "chromium --screenshot: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&dom.stdout).into_owned()
}

#[test]
fn a_recorded_demo_reports_its_detections_as_the_demo_saw_them_and_the_page_shows_them() {
    let dir = std::env::temp_dir().join(format!("spirit-report-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("mkdir");
    let run_file = dir.join("run.mcap");
    // 24 s of the failures scenario: noise bursts at 4, 10 and 16 s, the dead sensor at 22 s.
    let demo = spirit_ok(&[
        "demo",
        "--scenario",
        "failures",
        "--duration",
        "24",
        "--record",
        s(&run_file),
        "--json",
    ]);
    let out = dir.join("report");
    let report = spirit_ok(&["report", s(&run_file), "--out", s(&out), "--json"]);

    // The detections, window by window, as the demo's monitor timed them on the control ticks.
    let demo_windows = demo["detections"].as_array().expect("demo detections");
    let failures = &report["failures"];
    let windows = failures["windows"].as_array().expect("report windows");
    assert_eq!(windows.len(), demo_windows.len(), "{failures}");
    assert!(windows.len() >= 4, "{failures}");
    assert!(windows.iter().any(|w| w["kind"] == "dead_sensor"));
    for (w, d) in windows.iter().zip(demo_windows) {
        assert_eq!(w["kind"], d["kind"]);
        match (w["latency_ms"].as_f64(), d["latency_ms"].as_f64()) {
            (Some(r), Some(m)) => assert!((r - m).abs() <= 1.0, "report {r} ms, demo {m} ms"),
            (None, None) => {}
            (r, m) => panic!("report {r:?}, demo {m:?}: {w}"),
        }
    }
    assert_eq!(failures["detected"], demo["failures_detected"]);
    let demo_assist = demo["assist_fraction"].as_f64().expect("assist");
    let assist = report["authority"]["assist_fraction"]
        .as_f64()
        .expect("assist");
    assert!(
        (assist - demo_assist).abs() < 0.01,
        "{assist} vs {demo_assist}"
    );
    let peak = report["commanded"]["peak_force_n"].as_f64().expect("peak");
    let demo_peak = demo["peak_force_n"].as_f64().expect("peak");
    assert!((peak - demo_peak).abs() < 1e-6, "{peak} vs {demo_peak}");
    // The tasks the demo ran, in its order.
    let tasks: Vec<&str> = report["tasks"]
        .as_array()
        .expect("tasks")
        .iter()
        .map(|t| t["mode"].as_str().expect("mode"))
        .collect();
    let demo_tasks: Vec<&str> = demo["tasks"]
        .as_array()
        .expect("demo tasks")
        .iter()
        .map(|t| t["name"].as_str().expect("name"))
        .collect();
    assert_eq!(tasks, demo_tasks);
    // The dead sensor is a gap on sensor/points.
    let points = report["link"]
        .as_array()
        .expect("link")
        .iter()
        .find(|l| l["topic"] == "sensor/points")
        .expect("sensor/points");
    assert!(
        !points["gaps"].as_array().expect("gaps").is_empty(),
        "{points}"
    );

    // The page, as Chromium loads it: self-contained, its tables and its figure.
    let page = out.join("index.html");
    assert!(out.join("timeline.png").is_file());
    let html = std::fs::read_to_string(&page).expect("page");
    assert!(
        !html.contains("src=\"http") && !html.contains("<script"),
        "self-contained, no script"
    );
    let shot = dir.join("page.png");
    let dom = open_in_chromium(&page, &shot, &dir.join("chromium"));
    for text in [
        "Summary (paper Table II for this session)",
        "Failure windows (declared by the recording)",
        "tr Σ against β per mode",
        "DeadSensor",
        "id=\"timeline-1\"",
    ] {
        assert!(dom.contains(text), "the page lacks {text:?}");
    }
    let detected = format!(
        "<th>failures detected / injected</th><td class=\"n\">{} / {}</td>",
        failures["detected"], failures["injected"]
    );
    assert!(dom.contains(&detected), "the page lacks {detected:?}");
    // The figure is drawn: the shading of the failure windows (red over white at 18 %) is on
    // the screen Chromium rendered, which it is only if the embedded PNG decoded.
    let screen = image::open(&shot).expect("screenshot").to_rgb8();
    let shaded = screen
        .pixels()
        .filter(|p| {
            let [r, g, b] = p.0;
            r >= 245 && (222..=232).contains(&g) && (218..=230).contains(&b)
        })
        .count();
    assert!(
        shaded > 2_000,
        "{shaded} shaded pixels: the figure did not render"
    );

    // A cut copy: reported on, the cut named; both compared on one page.
    let bytes = std::fs::read(&run_file).expect("read");
    let cut_file = dir.join("cut.mcap");
    std::fs::write(&cut_file, &bytes[..bytes.len() * 3 / 5]).expect("write");
    let both = dir.join("both");
    let reports = spirit_ok(&[
        "report",
        s(&run_file),
        s(&cut_file),
        "--out",
        s(&both),
        "--json",
    ]);
    let reports = reports.as_array().expect("two reports");
    assert_eq!(reports.len(), 2);
    assert!(reports[0]["cut"].is_null());
    assert!(reports[1]["cut"].is_string(), "{}", reports[1]["problems"]);
    let problems = reports[1]["problems"].to_string();
    assert!(
        problems.contains("the recording ends early after"),
        "{problems}"
    );
    let html = std::fs::read_to_string(both.join("index.html")).expect("page");
    assert!(
        html.contains("Recordings compared") && html.contains("the recording ends early after")
    );
    assert!(both.join("timeline-1.png").is_file() && both.join("timeline-2.png").is_file());

    // Not a recording: a clear error naming the file.
    let bogus = dir.join("bogus.mcap");
    std::fs::write(&bogus, b"not an mcap file at all").expect("write");
    let r = spirit_ok(&[
        "report",
        s(&bogus),
        "--out",
        s(&dir.join("bogus")),
        "--json",
    ]);
    assert!(
        r["problems"].to_string().contains("holds no messages"),
        "{}",
        r["problems"]
    );
    let missing = run(
        env!("CARGO_BIN_EXE_spirit"),
        &["report", s(&dir.join("absent.mcap"))],
    );
    assert!(!missing.status.success());
    let err = String::from_utf8_lossy(&missing.stderr);
    assert!(err.contains("absent.mcap"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
