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
