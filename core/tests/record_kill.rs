//! `spirit record` as a real process, killed with SIGKILL mid-recording: `spirit recover` restores
//! every message published up to the last flush.

use std::process::Command;
use std::time::{Duration, Instant};

use spirit_core::msg::Topic;
use spirit_core::msg::v1;
use spirit_core::net::{NetArgs, Node};
use spirit_core::runtime::free_loopback_port;

#[test]
fn a_killed_recorder_loses_at_most_its_last_flush_interval() {
    let dir = std::env::temp_dir().join(format!("spirit-kill-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let out = dir.join("cut.mcap");
    let port = free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let publisher = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "k",
        "publisher",
    )
    .expect("publisher");
    let wrench = publisher
        .publisher::<v1::Wrench>(Topic::CmdWrench)
        .expect("pub");
    let mut child = Command::new(env!("CARGO_BIN_EXE_spirit"))
        .args([
            "record",
            "--robot",
            "k",
            "--flush-ms",
            "200",
            "--connect",
            &endpoint,
        ])
        .args(["--no-multicast-scouting", "--out"])
        .arg(&out)
        .spawn()
        .expect("spirit record starts");
    // Wait until the recorder has joined (its liveliness token appears).
    let alive = publisher.alive_nodes().expect("liveliness");
    let start = Instant::now();
    while !alive.names().iter().any(|n| n == "recorder") {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "recorder never joined"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(300));
    // 1.5 s of messages at 1 kHz, then quiet for 1 s (five flush intervals), then SIGKILL.
    let sent: i64 = 1500;
    for k in 0..sent {
        let m = spirit_core::msg::convert::wrench_to_wire(k, "world", &nalgebra::Vector6::zeros());
        wrench.put(&m).expect("put");
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_secs(1));
    child.kill().expect("SIGKILL");
    let _ = child.wait();

    let cut = std::fs::read(&out).expect("the partial file exists");
    let repaired = Command::new(env!("CARGO_BIN_EXE_spirit"))
        .args(["recover", "--json"])
        .arg(&out)
        .output()
        .expect("recover runs");
    assert!(
        repaired.status.success(),
        "{}",
        String::from_utf8_lossy(&repaired.stderr)
    );
    let fixed = std::fs::read(dir.join("cut.recovered.mcap")).expect("recovered file");
    let mut stamps = Vec::new();
    for m in mcap::MessageStream::new(&fixed).expect("valid") {
        let m = m.expect("intact after recovery");
        let w: v1::Wrench = prost::Message::decode(&*m.data).expect("a wrench");
        stamps.push(w.timestamp.map_or(-1, |t| i64::from(t.nanos)));
    }
    assert!(
        !cut.ends_with(mcap::MAGIC),
        "the kill left the file without its footer"
    );
    assert_eq!(
        stamps,
        (0..sent).collect::<Vec<_>>(),
        "every message before the last flush"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
