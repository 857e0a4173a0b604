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

/// Installs the client's npm packages once (the registry is reachable from CI). Once per test
/// binary, whichever test asks first: two `npm ci` at once in one folder delete each other's
/// files (`ENOENT … node_modules/ws`).
fn npm_client() -> std::path::PathBuf {
    static INSTALLED: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    INSTALLED
        .get_or_init(|| {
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
        })
        .clone()
}

/// Robot and authority states and 1234-point clouds at 20 Hz into `hub` until the flag is set.
fn feed(hub: &Hub) -> (Arc<AtomicBool>, std::thread::JoinHandle<()>) {
    let stop = Arc::new(AtomicBool::new(false));
    let (sender, flag) = (hub.sender(), Arc::clone(&stop));
    let feeder = std::thread::Builder::new()
        .name("feeder".into())
        .spawn(move || {
            while !flag.load(Ordering::Relaxed) {
                let now = wall_clock_ns();
                sender.push(synthetic::robot_sample("demo", now));
                sender.push(synthetic::authority_sample("demo", now, 0.5, 0.01, 0.05));
                sender.push(synthetic::cloud_sample("demo", 1234, now, 1));
                std::thread::sleep(Duration::from_millis(50));
            }
        })
        .expect("feeder");
    (stop, feeder)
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
    let (stop, feeder) = feed(&hub);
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

/// Beyond loopback the endpoint sits behind the gate (TLS, the bridge's token): the real
/// Foxglove client with the token over `wss://` sees the same topics; a wrong token gets 401
/// before Foxglove's server hears of it; a connection whose token is revoked is closed.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn behind_the_gate_the_foxglove_client_needs_the_token() {
    use spirit_xr_bridge::foxglove_gate::{self, GateStats};
    use spirit_xr_bridge::token::{Token, TokenSet};
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    let dir = npm_client();
    let state = std::env::temp_dir().join(format!("spirit-xr-gate-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&state);
    let (tls, cert_path, _) =
        spirit_xr_bridge::tls::load_or_generate(&state, &["localhost".into(), "127.0.0.1".into()])
            .expect("tls");
    let cert_pem = std::fs::read(&cert_path).expect("cert");
    let token = Token::generate();
    let tokens = TokenSet::new(vec![token.clone()]);
    let endpoint = FoxgloveEndpoint::start("127.0.0.1:0".parse().expect("addr"), "demo")
        .await
        .expect("foxglove endpoint");
    let upstream: SocketAddr = format!("127.0.0.1:{}", endpoint.port())
        .parse()
        .expect("addr");
    let twin = DigitalTwin::mockup().expect("twin");
    let hub = Hub::start(
        "demo",
        BridgeScene::new(&twin, 3.0).expect("scene"),
        Some(endpoint),
    )
    .expect("hub");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
        .await
        .expect("bind");
    let gate_addr = listener.local_addr().expect("addr");
    let stats = Arc::new(GateStats::default());
    let (_stop, stop_rx) = tokio::sync::watch::channel(false);
    tokio::spawn(foxglove_gate::serve(
        listener,
        tls,
        tokens.clone(),
        upstream,
        Arc::clone(&stats),
        stop_rx,
    ));
    let (stop, feeder) = feed(&hub);
    let run_client = |url: String| {
        let (dir, cert_path) = (dir.clone(), cert_path.clone());
        tokio::task::spawn_blocking(move || {
            Command::new("node")
                .arg(dir.join("client.mjs"))
                .args([url.as_str(), "demo"])
                // Node trusts the bridge's self-signed certificate as a headset would once told.
                .env("NODE_EXTRA_CA_CERTS", &cert_path)
                .output()
                .expect("node runs")
        })
    };
    let port = gate_addr.port();
    let good = run_client(format!("wss://localhost:{port}/?token={}", token.as_str()))
        .await
        .expect("client task");
    let stderr = String::from_utf8_lossy(&good.stderr);
    assert!(good.status.success(), "client failed: {stderr}");
    let seen: serde_json::Value =
        serde_json::from_slice(&good.stdout).expect("one JSON line from the client");
    assert_eq!(seen["cloud"]["points"], 1234, "{seen}");
    assert_eq!(seen["authority"]["alpha"], 0.5, "{seen}");

    let wrong = run_client(format!("wss://localhost:{port}/?token=not-the-token"))
        .await
        .expect("client task");
    let stderr = String::from_utf8_lossy(&wrong.stderr);
    assert!(!wrong.status.success(), "a wrong token was let in");
    assert!(stderr.contains("401"), "{stderr}");
    assert_eq!(stats.refused.load(Ordering::Relaxed), 1);
    assert_eq!(stats.admitted.load(Ordering::Relaxed), 1);

    // Revocation: an open WebSocket through the gate is closed once its token goes.
    let mut tls_stream = spirit_xr_bridge::client::connect_tls(gate_addr, "localhost", &cert_pem)
        .await
        .expect("tls");
    let upgrade = format!(
        "GET /?token={} HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n",
        token.as_str()
    );
    tls_stream
        .write_all(upgrade.as_bytes())
        .await
        .expect("upgrade sent");
    let mut buf = vec![0_u8; 4096];
    let n = tokio::time::timeout(Duration::from_secs(5), tls_stream.read(&mut buf))
        .await
        .expect("an answer")
        .expect("read");
    let answer = String::from_utf8_lossy(&buf[..n]);
    assert!(answer.starts_with("HTTP/1.1 101"), "{answer}");
    tokens.replace(vec![Token::generate()]);
    let closed = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            match tls_stream.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(_) => {} // Foxglove's own messages until the gate closes it
            }
        }
    })
    .await;
    assert!(closed.is_ok(), "the revoked connection stayed open");
    assert_eq!(stats.revoked.load(Ordering::Relaxed), 1);
    stop.store(true, Ordering::Relaxed);
    feeder.join().expect("feeder");
}
