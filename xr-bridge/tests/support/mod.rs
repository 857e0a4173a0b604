//! A bridge on loopback for the tests: generated certificate, random token, the real server.

#![allow(dead_code)]

pub mod cdp;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use spirit_core::twin::DigitalTwin;
use spirit_xr_bridge::client::{self, ClientSocket};
use spirit_xr_bridge::hub::Hub;
use spirit_xr_bridge::protocol::{Header, ServerMessage};
use spirit_xr_bridge::scene::BridgeScene;
use spirit_xr_bridge::server::{ServerState, serve};
use spirit_xr_bridge::session::{SessionLimits, SessionStats};
use spirit_xr_bridge::tls;
use spirit_xr_bridge::token::{Token, TokenSet};
use tokio::sync::watch;

pub struct TestBridge {
    pub addr: SocketAddr,
    pub cert_pem: Vec<u8>,
    pub cert_path: PathBuf,
    pub token: String,
    /// The tokens in force (a test may rotate or revoke them).
    pub tokens: TokenSet,
    pub hub: Hub,
    pub stats: Arc<SessionStats>,
    pub dir: PathBuf,
    _stop: watch::Sender<bool>,
}

impl TestBridge {
    pub async fn start(name: &str, limits: SessionLimits) -> Self {
        let _ = tracing_subscriber::fmt()
            .with_env_filter(tracing_subscriber::EnvFilter::from_default_env())
            .with_test_writer()
            .try_init();
        let dir = std::env::temp_dir().join(format!("spirit-xr-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let (tls_config, cert_path, created) =
            tls::load_or_generate(&dir, &["localhost".into(), "127.0.0.1".into()]).expect("tls");
        assert!(created);
        let cert_pem = std::fs::read(&cert_path).expect("cert");
        let token = Token::generate();
        let tokens = TokenSet::new(vec![token.clone()]);
        let twin = DigitalTwin::mockup().expect("twin");
        let hub =
            Hub::start("demo", BridgeScene::new(&twin, 3.0).expect("scene"), None).expect("hub");
        let stats = Arc::new(SessionStats::default());
        let state = ServerState {
            others: Arc::default(),
            channels: hub.channels(),
            tokens: tokens.clone(),
            limits,
            stats: Arc::clone(&stats),
            max_clients: 64,
        };
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0")
            .await
            .expect("bind");
        let addr = listener.local_addr().expect("addr");
        let (stop, stop_rx) = watch::channel(false);
        tokio::spawn(serve(listener, tls_config, state, stop_rx));
        Self {
            addr,
            cert_pem,
            cert_path,
            token: token.as_str().to_string(),
            tokens,
            hub,
            stats,
            dir,
            _stop: stop,
        }
    }

    pub async fn client(&self) -> ClientSocket {
        client::connect(self.addr, "localhost", &self.cert_pem, &self.token)
            .await
            .expect("client connects")
    }
}

/// Reads messages until `pick` returns something, within `timeout`.
pub async fn until<T>(
    socket: &mut ClientSocket,
    timeout: Duration,
    what: &str,
    mut pick: impl FnMut(&Header, &ServerMessage) -> Option<T>,
) -> T {
    tokio::time::timeout(timeout, async {
        loop {
            let (h, m, _) = client::recv(socket).await.expect("message");
            if let Some(t) = pick(&h, &m) {
                return t;
            }
        }
    })
    .await
    .unwrap_or_else(|_| panic!("timed out waiting for {what}"))
}

/// The emulator's npm package, installed once per test binary (the registry is reachable from
/// CI): two `npm ci` at once in one folder delete each other's files.
pub fn iwer_bundle() -> String {
    static INSTALLED: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    let bundle = INSTALLED.get_or_init(|| {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/xr-emulator");
        let bundle = dir.join("node_modules/iwer/build/iwer.min.js");
        if !bundle.exists() {
            let status = std::process::Command::new("npm")
                .args(["ci", "--no-audit", "--no-fund"])
                .current_dir(&dir)
                .status()
                .expect("npm is installed (Node.js 18+)");
            assert!(status.success(), "npm ci in {} failed", dir.display());
        }
        bundle
    });
    std::fs::read_to_string(bundle).expect("iwer's UMD bundle")
}

/// Waits until `expression` (JavaScript) is true in the page.
pub async fn wait_for(page: &mut cdp::Chromium, expression: &str, what: &str, timeout: Duration) {
    let deadline = Instant::now() + timeout;
    loop {
        if page.eval(expression).await == serde_json::Value::Bool(true) {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "{what}: {}",
            page.eval("JSON.stringify({xr: window.spirit && window.spirit.xr, err: window.spirit && window.spirit.lastError})")
                .await
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// The bridge's page in headless Chromium with an emulated Quest 3 (Meta's `iwer`, installed
/// over Chromium's own `navigator.xr`; the device is `window.__xrDevice`), asking for
/// `point_budget` points at 10 Hz.
pub async fn open_emulated_page(
    chromium: &std::path::Path,
    bridge: &TestBridge,
    point_budget: u32,
) -> cdp::Chromium {
    let emulator = iwer_bundle();
    let script = format!(
        "{emulator}\n;(() => {{ const d = new IWER.XRDevice(IWER.metaQuest3); \
         d.installRuntime({{ forceInstall: true }}); window.__xrDevice = d; }})();"
    );
    let url = format!(
        "https://127.0.0.1:{}/#token={}&budget={point_budget}&rate=10",
        bridge.addr.port(),
        bridge.token
    );
    cdp::Chromium::open_with_script(chromium, &url, bridge.dir.join("chromium"), Some(&script))
        .await
}
