//! The `--foxglove` endpoint with a real Foxglove client from npm (`@foxglove/ws-protocol` +
//! `ws`, decoding with the advertised protobuf schemas): it sees the point cloud and the
//! authority state the bridge forwards, bytes unchanged.

use std::net::SocketAddr;
use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use spirit_core::net::wall_clock_ns;
use spirit_core::twin::DigitalTwin;
use spirit_xr_bridge::foxglove_endpoint::FoxgloveEndpoint;
use spirit_xr_bridge::hub::Hub;
use spirit_xr_bridge::scene::BridgeScene;
use spirit_xr_bridge::synthetic;

/// Installs the client's npm packages once (the registry is reachable from CI).
fn npm_client() -> std::path::PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/foxglove-client");
    if !dir.join("node_modules/@foxglove/ws-protocol").exists() {
        let status = Command::new("npm")
            .args(["ci", "--no-audit", "--no-fund", "--loglevel=error"])
            .current_dir(&dir)
            .status()
            .expect("npm is installed (Node.js 18+)");
        assert!(status.success(), "npm ci in {} failed", dir.display());
    }
    dir
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_foxglove_client_decodes_the_cloud_and_the_authority_state() {
    let dir = npm_client();
    let addr: SocketAddr = "127.0.0.1:0".parse().expect("addr");
    let endpoint = FoxgloveEndpoint::start(addr, "demo")
        .await
        .expect("foxglove endpoint");
    let port = endpoint.port();
    let twin = DigitalTwin::mockup().expect("twin");
    let hub = Hub::start(
        "demo",
        BridgeScene::new(&twin, 3.0).expect("scene"),
        Some(endpoint),
    )
    .expect("hub");
    let stop = Arc::new(AtomicBool::new(false));
    let feeder = {
        let (sender, stop) = (hub.sender(), Arc::clone(&stop));
        std::thread::Builder::new()
            .name("feeder".into())
            .spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    let now = wall_clock_ns();
                    sender.push(synthetic::robot_sample("demo", now));
                    sender.push(synthetic::authority_sample("demo", now, 0.5, 0.01, 0.05));
                    sender.push(synthetic::cloud_sample("demo", 1234, now, 1));
                    std::thread::sleep(Duration::from_millis(50));
                }
            })
            .expect("feeder")
    };
    let url = format!("ws://127.0.0.1:{port}");
    let output = tokio::task::spawn_blocking(move || {
        Command::new("node")
            .arg(dir.join("client.mjs"))
            .args([url.as_str(), "demo"])
            .output()
            .expect("node runs")
    })
    .await
    .expect("client task");
    stop.store(true, Ordering::Relaxed);
    feeder.join().expect("feeder");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "client failed: {stderr}");
    let seen: serde_json::Value =
        serde_json::from_slice(&output.stdout).expect("one JSON line from the client");
    assert_eq!(seen["cloud"]["schema"], "foxglove.PointCloud", "{seen}");
    assert_eq!(seen["cloud"]["points"], 1234, "{seen}");
    assert_eq!(seen["cloud"]["frameId"], "sensor", "{seen}");
    assert_eq!(
        seen["authority"]["schema"], "spirit.v1.AuthorityState",
        "{seen}"
    );
    assert_eq!(seen["authority"]["alpha"], 0.5, "{seen}");
    assert_eq!(seen["authority"]["beta"], 0.05, "{seen}");
    assert_eq!(seen["authority"]["reason"], "uncertainty_low", "{seen}");
}
