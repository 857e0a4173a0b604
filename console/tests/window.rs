//! The README's main command as a user meets it: the real `spirit-console --demo` binary in a
//! real X window (Xvfb), on Vulkan (lavapipe) and on GL (llvmpipe), up to a minute each. A screenshot
//! of the X screen (ImageMagick's `import`, not the console's own rendering) must show the
//! authority panel's badge and a 3D view with content; the console must not panic, must report
//! no wgpu error, and its embedded system must have run (clouds, estimates, guidance on).
//!
//! Needs `Xvfb` and `import` (Debian `xvfb`, `imagemagick`: `scripts/setup-headless.sh`
//! installs them). Both runs are in one test so they do not share the two cores.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Seconds each window stays open at most (a debug build's embedded system takes a while to
/// start; the screenshot is taken once it is up).
const RUN_S: f64 = 60.0;

struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    /// Starts Xvfb on a display number it picks itself (`-displayfd`: the first free one, stale
    /// lock files of dead servers taken over), and waits until it accepts connections — the
    /// number is written to our pipe only then. A fixed range of numbers ran out on a CI machine
    /// once earlier runs had left their lock files behind.
    fn start() -> Self {
        use std::io::BufRead as _;
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1600x900x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb (Debian xvfb; scripts/setup-headless.sh installs it)");
        let stdout = child.stdout.take().expect("Xvfb's stdout");
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        std::thread::Builder::new()
            .name("xvfb-displayfd".into())
            .spawn(move || {
                let mut line = String::new();
                let _ = std::io::BufReader::new(stdout).read_line(&mut line);
                let _ = tx.send(line);
            })
            .expect("thread");
        let line = rx.recv_timeout(Duration::from_secs(20)).unwrap_or_default();
        let Ok(n) = line.trim().parse::<u32>() else {
            let _ = child.kill();
            panic!("Xvfb did not report a display within 20 s (got {line:?})");
        };
        Self {
            child,
            display: format!(":{n}"),
        }
    }
}

impl Drop for Xvfb {
    /// SIGTERM first, so Xvfb removes its lock file and socket (a SIGKILL leaves both behind),
    /// then SIGKILL if it has not gone within 5 s.
    fn drop(&mut self) {
        let _ = rustix::process::kill_process(
            rustix::process::Pid::from_child(&self.child),
            rustix::process::Signal::TERM,
        );
        let asked = Instant::now();
        while asked.elapsed() < Duration::from_secs(5) {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!(
        "spirit-console-window-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Pixels of `img` inside `rect` (x0, y0, x1, y1) within `tol` of `color` per channel.
fn count_near(
    img: &image::RgbaImage,
    rect: (u32, u32, u32, u32),
    color: [u8; 3],
    tol: u8,
) -> usize {
    let mut n = 0;
    for y in rect.1..rect.3.min(img.height()) {
        for x in rect.0..rect.2.min(img.width()) {
            let p = img.get_pixel(x, y).0;
            if (0..3).all(|i| p[i].abs_diff(color[i]) <= tol) {
                n += 1;
            }
        }
    }
    n
}

/// Distinct colours (6 bits a channel) inside `rect`.
fn distinct(img: &image::RgbaImage, rect: (u32, u32, u32, u32)) -> usize {
    let mut seen = std::collections::HashSet::new();
    for y in rect.1..rect.3.min(img.height()) {
        for x in rect.0..rect.2.min(img.width()) {
            let p = img.get_pixel(x, y).0;
            seen.insert((p[0] >> 2, p[1] >> 2, p[2] >> 2));
        }
    }
    seen.len()
}

fn run_window(backend: &str) {
    let x = Xvfb::start();
    let dir = temp(backend);
    let report = dir.join("report.json");
    let shot = dir.join("screen.png");
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let mut console = Command::new(env!("CARGO_BIN_EXE_spirit-console"))
        .current_dir(root)
        .env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("RUST_LOG", "warn,spirit_console=info")
        // A fresh eframe state folder: no view saved by an earlier run.
        .env("XDG_DATA_HOME", dir.join("data"))
        .env("HOME", &dir)
        .args(["--demo", "--backend", backend, "--quit-after"])
        .arg(RUN_S.to_string())
        .arg("--report")
        .arg(&report)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spirit-console");
    // Collect stderr as it comes; the window is up when the console logs its 3D view's device.
    let stderr_pipe = console.stderr.take().expect("stderr");
    // Bounded, and never blocking: once nobody waits on a line it is only kept in `all`, so
    // the console never stalls on a full stderr pipe.
    let (tx, rx) = std::sync::mpsc::sync_channel::<String>(4096);
    let reader = std::thread::Builder::new()
        .name("console-stderr".into())
        .spawn(move || {
            use std::io::BufRead as _;
            let mut all = String::new();
            for line in std::io::BufReader::new(stderr_pipe)
                .lines()
                .map_while(Result::ok)
            {
                let _ = tx.try_send(line.clone());
                all.push_str(&line);
                all.push('\n');
            }
            all
        })
        .expect("stderr reader thread");
    let wait_for = |needle: &str, within: Duration| {
        let t = Instant::now();
        loop {
            match rx.recv_timeout(Duration::from_secs(1)) {
                Ok(line) if line.contains(needle) => return,
                Ok(_) | Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    panic!("{backend}: the console exited before logging {needle:?}")
                }
            }
            assert!(
                t.elapsed() < within,
                "{backend}: no {needle:?} within {within:?}"
            );
        }
    };
    // The window is up when the console logs its 3D view's device; the system when the
    // authority node's liveliness token reaches the console.
    wait_for("3D view", Duration::from_mins(2));
    wait_for(
        "node authority is alive",
        Duration::from_secs_f64(RUN_S - 15.0),
    );
    // Let the panels show the system (a few frames even at GL's rate under Xvfb).
    std::thread::sleep(Duration::from_secs(10));
    let imported = Command::new("import")
        .args(["-display", &x.display, "-window", "root"])
        .arg(&shot)
        .status()
        .expect("import (Debian imagemagick; scripts/setup-headless.sh installs it)");
    assert!(imported.success(), "import failed");
    let started = Instant::now();
    loop {
        if console.try_wait().expect("wait").is_some() {
            break;
        }
        if started.elapsed() > Duration::from_mins(1) {
            let _ = console.kill();
            panic!("{backend}: the console did not close after --quit-after");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = console.wait_with_output().expect("output");
    let stderr = reader.join().expect("stderr reader");
    assert!(
        out.status.success(),
        "{backend}: exit {:?}\n{stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "{backend}: a panic\n{stderr}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report).expect("the report")).expect("JSON");
    let console_report = &report["console"];
    assert_eq!(
        console_report["wgpu_errors"], 0,
        "{backend}: wgpu errors\n{stderr}"
    );
    let adapter = console_report["adapter"].as_str().unwrap_or_default();
    let expected = if backend == "gl" { "Gl" } else { "Vulkan" };
    assert!(adapter.contains(expected), "{backend}: adapter {adapter}");
    let point_path = console_report["point_path"].as_str().unwrap_or_default();
    if backend == "gl" {
        assert_eq!(point_path, "instance buffer", "GL has no vertex storage");
    }
    // A debug build on two busy cores, and on GL under Xvfb the release build drew only 6
    // frames in 20 s (BENCHMARKS.md): frames at all, not a rate.
    assert!(
        console_report["frames"].as_u64().unwrap_or(0) >= 2,
        "{backend}: too few frames: {console_report}"
    );
    let demo = &report["demo"];
    let clouds = demo["messages_published"]["spirit/demo/sensor/points"]
        .as_u64()
        .unwrap_or(0);
    let estimates = demo["messages_published"]["spirit/demo/perception/estimate"]
        .as_u64()
        .unwrap_or(0);
    assert!(
        clouds >= 20 && estimates >= 10,
        "{backend}: the embedded system ran: {demo}"
    );
    // The console counted the switches from the authority events (its link panel's figure).
    assert!(
        console_report["flicker_switches"].is_u64(),
        "{console_report}"
    );

    let img = image::open(&shot).expect("the screenshot").to_rgba8();
    assert_eq!(img.dimensions(), (1600, 900));
    // The authority panel (left, 330 px wide, under the title bar): its badge and α text in
    // the assist or the teleop colour.
    let panel = (0, 30, 330, 200);
    let assist = count_near(&img, panel, [46, 160, 90], 12);
    let teleop = count_near(&img, panel, [230, 120, 20], 12);
    assert!(
        assist + teleop > 400,
        "{backend}: authority badge not visible (assist {assist}, teleop {teleop} px); {}",
        shot.display()
    );
    // The 3D view (centre): its background and many other colours (twin, clouds, glyphs).
    let view = (360, 120, 1200, 700);
    let background = count_near(&img, view, [24, 26, 30], 2);
    let colours = distinct(&img, view);
    assert!(
        background > 10_000,
        "{backend}: no 3D view background ({background} px)"
    );
    assert!(
        colours > 40,
        "{backend}: an empty 3D view ({colours} colours)"
    );
    eprintln!(
        "{backend}: {adapter}, {point_path}, {} frames, CPU {:.2} cores; screenshot {}",
        console_report["frames"],
        console_report["cpu_cores"].as_f64().unwrap_or(f64::NAN),
        shot.display()
    );
}

#[test]
fn the_console_demo_runs_in_a_real_window_on_vulkan_and_on_gl() {
    run_window("vulkan");
    run_window("gl");
}
