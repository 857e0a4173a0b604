//! The `spirit-xr-bridge` binary itself: first run generates the certificate and token in the
//! state folder and prints the URL; a second run reuses both; `/status` needs the token; SIGHUP
//! rotates the token file in; bad flags and bad files are errors that name them.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, ServerName};
use spirit_core::net::{NetArgs, Node};
use spirit_core::runtime::free_loopback_port;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

const BIN: &str = env!("CARGO_BIN_EXE_spirit-xr-bridge");

struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts the bridge and returns it with the URL it printed.
fn start(args: &[&str]) -> (Running, String) {
    let mut child = Command::new(BIN)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("the binary starts");
    let stdout = child.stdout.take().expect("stdout");
    let (tx, rx) = std::sync::mpsc::sync_channel(4);
    std::thread::Builder::new()
        .name("bridge-stdout".into())
        .spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if line.starts_with("serving ") {
                    let _ = tx.send(line);
                }
            }
        })
        .expect("reader thread");
    let line = rx
        .recv_timeout(Duration::from_mins(1))
        .expect("the bridge prints the URL it serves");
    (
        Running(child),
        line.trim_start_matches("serving ").to_string(),
    )
}

/// GET `path` over TLS, trusting `cert_pem`: (status line, body).
async fn get(port: u16, cert_pem: &[u8], path: &str) -> (String, String) {
    let mut roots = rustls::RootCertStore::empty();
    for c in CertificateDer::pem_slice_iter(cert_pem) {
        roots.add(c.expect("cert")).expect("root");
    }
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .expect("tls versions")
        .with_root_certificates(roots)
        .with_no_client_auth();
    let tcp = tokio::net::TcpStream::connect(("127.0.0.1", port))
        .await
        .expect("tcp");
    let mut tls = tokio_rustls::TlsConnector::from(Arc::new(config))
        .connect(ServerName::try_from("localhost").expect("name"), tcp)
        .await
        .expect("TLS with the generated certificate");
    let request = format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
    tls.write_all(request.as_bytes()).await.expect("request");
    let mut response = Vec::new();
    let _ = tls.read_to_end(&mut response).await;
    let text = String::from_utf8_lossy(&response).to_string();
    let status = text.lines().next().unwrap_or_default().to_string();
    let body = text
        .split("\r\n\r\n")
        .nth(1)
        .unwrap_or_default()
        .to_string();
    (status, body)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn first_run_generates_identity_and_a_second_run_reuses_it() {
    // Something to join: a zenoh peer listening on loopback.
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let _peer = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "demo",
        "sim",
    )
    .expect("peer");
    let state = std::env::temp_dir().join(format!("spirit-xr-bin-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&state);
    let port = free_loopback_port().expect("port").to_string();
    let listen = format!("127.0.0.1:{port}");
    let args = [
        "--connect",
        endpoint.as_str(),
        "--listen",
        listen.as_str(),
        "--state-dir",
        state.to_str().expect("utf-8 path"),
    ];
    let (bridge, url) = start(&args);
    let token = url
        .split("#token=")
        .nth(1)
        .expect("token in the URL")
        .to_string();
    assert!(
        url.starts_with(&format!("https://127.0.0.1:{port}/")),
        "{url}"
    );
    let cert = std::fs::read(state.join("cert.pem")).expect("generated certificate");
    assert_eq!(
        std::fs::read_to_string(state.join("token"))
            .expect("token file")
            .trim(),
        token
    );
    let port: u16 = port.parse().expect("port");
    let (status, body) = get(port, &cert, "/").await;
    assert!(status.contains("200"), "{status}");
    assert!(body.contains("spirit XR"), "the page");
    let (status, _) = get(port, &cert, "/status").await;
    assert!(status.contains("401"), "status without the token: {status}");
    let (status, body) = get(port, &cert, &format!("/status?token={token}")).await;
    assert!(status.contains("200"), "{status}");
    let status_json: serde_json::Value = serde_json::from_str(&body).expect("status JSON");
    assert_eq!(status_json["robot"], "demo");
    drop(bridge);

    // Second run: the same certificate and token.
    let (bridge, url2) = start(&args);
    assert_eq!(url2, url);
    assert_eq!(std::fs::read(state.join("cert.pem")).expect("cert"), cert);
    // SIGHUP re-reads the token file: the old token revoked, the new one in force, no restart.
    let rotated = "0123456789abcdef-rotated";
    std::fs::write(state.join("token"), format!("{rotated}\n")).expect("token file");
    let hup = Command::new("kill")
        .args(["-HUP", &bridge.0.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(hup.success());
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    loop {
        let (status, body) = get(port, &cert, &format!("/status?token={rotated}")).await;
        if status.contains("200") {
            let s: serde_json::Value = serde_json::from_str(&body).expect("status JSON");
            assert_eq!(s["tokens_in_force"], 1, "{body}");
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "SIGHUP did not reload: {status}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let (status, _) = get(port, &cert, &format!("/status?token={token}")).await;
    assert!(
        status.contains("401"),
        "the revoked token still works: {status}"
    );
    drop(bridge);
    std::fs::write(state.join("token"), format!("{token}\n")).expect("token file");

    // Bad input: named errors, non-zero exit.
    let fails = |extra: &[&str]| {
        let out = Command::new(BIN)
            .args(args)
            .args(extra)
            .output()
            .expect("runs");
        assert!(!out.status.success(), "{extra:?} must fail");
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let e = fails(&["--max-points", "0"]);
    assert!(e.contains("--max-points"), "{e}");
    for cap in ["0", "1000000000", "NaN"] {
        let e = fails(&["--max-mbps", cap]);
        assert!(e.contains("--max-mbps"), "{cap}: {e}");
    }
    let bogus = state.join("bogus.pem");
    std::fs::write(&bogus, "not a certificate").expect("write");
    let b = bogus.to_str().expect("utf-8");
    let e = fails(&["--cert", b, "--key", b]);
    assert!(e.contains("bogus.pem"), "{e}");
    std::fs::write(state.join("short-token"), "abc").expect("write");
    let t = state.join("short-token");
    let e = fails(&["--token-file", t.to_str().expect("utf-8")]);
    assert!(
        e.contains("short-token") && e.contains("at least 16"),
        "{e}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_bridge_serves_several_robots_each_at_its_own_path() {
    use spirit_core::msg::Topic;
    use spirit_core::msg::v1;
    use spirit_xr_bridge::client;
    use spirit_xr_bridge::protocol::ServerMessage;
    // Two robots' authority nodes on one network, each with its own α; one bridge serves both.
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let r1 = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "r1",
        "authority",
    )
    .expect("peer");
    let r2 = Node::open(
        &NetArgs::loopback(None, Some(endpoint.clone())),
        "r2",
        "authority",
    )
    .expect("peer");
    let state = std::env::temp_dir().join(format!("spirit-xr-robots-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&state);
    let port = free_loopback_port().expect("port");
    let listen = format!("127.0.0.1:{port}");
    let (_bridge, url) = start(&[
        "--connect",
        endpoint.as_str(),
        "--listen",
        listen.as_str(),
        "--state-dir",
        state.to_str().expect("utf-8 path"),
        "--robot",
        "r1",
        "--also-robot",
        "r2",
    ]);
    let token = url.split("#token=").nth(1).expect("token").to_string();
    let cert = std::fs::read(state.join("cert.pem")).expect("generated certificate");
    let publish = {
        let p1 = r1
            .publisher::<v1::AuthorityState>(Topic::AuthorityState)
            .expect("declares");
        let p2 = r2
            .publisher::<v1::AuthorityState>(Topic::AuthorityState)
            .expect("declares");
        move || {
            let state = |alpha: f64, reason: &str| v1::AuthorityState {
                timestamp: Some(spirit_core::msg::convert::timestamp(
                    spirit_core::net::wall_clock_ns(),
                )),
                alpha,
                source: v1::AuthoritySource::Failsafe as i32,
                reason: reason.into(),
                ..Default::default()
            };
            p1.put(&state(0.5, "uncertainty_low")).expect("put");
            p2.put(&state(1.0, "sensor_silent")).expect("put");
        }
    };
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    // Each client gets its robot: the hello names it, the telemetry is that robot's α.
    for (robot, by_path, reason) in [
        ("r2", true, "sensor_silent"),
        ("r1", false, "uncertainty_low"),
    ] {
        let mut socket = if by_path {
            client::connect_robot(addr, "localhost", &cert, &token, robot).await
        } else {
            client::connect(addr, "localhost", &cert, &format!("{token}&robot={robot}")).await
        }
        .expect("connects");
        client::send(
            &mut socket,
            &spirit_xr_bridge::protocol::ClientMessage::Hello {
                point_budget: 1000,
                max_cloud_rate_hz: 10.0,
                camera_rate_hz: 0.0,
                name: "test".into(),
                cloud_codings: vec![spirit_xr_bridge::protocol::CloudCoding::Box16],
            },
        )
        .await
        .expect("hello");
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        let mut hello = None;
        loop {
            publish();
            let next = tokio::time::timeout(Duration::from_millis(200), client::recv(&mut socket));
            if let Ok(m) = next.await {
                match m.expect("message").1 {
                    ServerMessage::Hello(h) => hello = Some(h.robot),
                    ServerMessage::Telemetry(t) if t.reason == reason => break,
                    ServerMessage::Telemetry(t) => {
                        panic!("{robot}'s client got another robot's telemetry: {t:?}")
                    }
                    _ => {}
                }
            }
            assert!(
                std::time::Instant::now() < deadline,
                "no telemetry of {robot}"
            );
        }
        assert_eq!(hello.as_deref(), Some(robot));
    }
    // Each robot's counters, and a robot not served named with those that are.
    let (status, body) = get(port, &cert, &format!("/status?token={token}&robot=r2")).await;
    assert!(status.contains("200"), "{status}");
    let s: serde_json::Value = serde_json::from_str(&body).expect("status JSON");
    assert_eq!(s["robot"], "r2");
    assert_eq!(s["robots"], serde_json::json!(["r1", "r2"]));
    assert!(s["samples_received"].as_u64() > Some(0), "{body}");
    let (status, body) = get(port, &cert, &format!("/robots/r9/ws?token={token}")).await;
    assert!(status.contains("404"), "{status}");
    assert!(body.contains("\"r9\"") && body.contains("r1, r2"), "{body}");
    let refused = client::connect_robot(addr, "localhost", &cert, &token, "r9").await;
    assert!(
        matches!(&refused, Err(client::ClientError::Handshake(e)) if e.contains("404")),
        "{:?}",
        refused.err()
    );
    // Without the token, nothing about the robots served.
    let (status, body) = get(port, &cert, "/robots/r9/ws").await;
    assert!(
        status.contains("401") && !body.contains("r1"),
        "{status} {body}"
    );
}
