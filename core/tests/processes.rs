//! The system as separate processes — `spirit sim`, `spirit haptic`, `spirit perceive`,
//! `spirit authority` — talking only over zenoh on loopback, completing the four tasks.

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use spirit_core::runtime::free_loopback_port;

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn four_node_processes_complete_the_task_sequence_over_zenoh() {
    let beta = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/authority/beta.json");
    let ports: Vec<u16> = (0..4)
        .map(|_| free_loopback_port().expect("port"))
        .collect();
    let node = |role: &str, i: usize, extra: &[&str]| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_spirit"));
        c.arg(role)
            .args([
                "--robot",
                "procs",
                "--mode",
                "peer",
                "--no-multicast-scouting",
                "--no-realtime",
                "--beta",
            ])
            .arg(&beta)
            .args(["--listen", &format!("tcp/127.0.0.1:{}", ports[i])])
            .args(extra);
        for p in &ports[..i] {
            c.args(["--connect", &format!("tcp/127.0.0.1:{p}")]);
        }
        c
    };
    let sim = node("sim", 0, &["--duration", "90", "--json"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("spirit sim");
    let _haptic = Killed(node("haptic", 1, &[]).spawn().expect("spirit haptic"));
    let _perceive = Killed(node("perceive", 2, &[]).spawn().expect("spirit perceive"));
    let _authority = Killed(
        node("authority", 3, &["--json"])
            .spawn()
            .expect("spirit authority"),
    );
    let started = Instant::now();
    let out = sim.wait_with_output().expect("sim exits");
    assert!(out.status.success());
    assert!(started.elapsed() < Duration::from_secs(95));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("sim JSON");
    let tasks = report["tasks"].as_array().expect("tasks");
    assert_eq!(tasks.len(), 4, "{report:#}");
    for t in tasks {
        assert_eq!(t["success"], true, "{report:#}");
    }
    assert!(report["messages_published"]["spirit/procs/sensor/points"].as_u64() > Some(100));
}
