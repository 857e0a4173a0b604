//! Just enough of the Chrome DevTools Protocol to drive headless Chromium from a test: open a
//! page, evaluate JavaScript, take a screenshot.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use base64::Engine;
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio::net::TcpStream;
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::Message;

pub struct Chromium {
    child: Child,
    socket: WebSocketStream<TcpStream>,
    session: String,
    next_id: u64,
    profile: PathBuf,
}

impl Drop for Chromium {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // Killed, Chromium cannot remove its scoped temporary directories; they are in the
        // profile (its `TMPDIR`), which goes with them.
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

/// The Chromium binary, if installed (`scripts/setup-headless.sh` installs Debian's).
pub fn binary() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .find_map(|name| {
            std::env::var_os("PATH")?
                .to_str()?
                .split(':')
                .map(|d| Path::new(d).join(name))
                .find(|p| p.exists())
        })
}

impl Chromium {
    /// Starts headless Chromium (software WebGL, the bridge's self-signed certificate accepted)
    /// and opens `url` in a new page.
    pub async fn open(binary: &Path, url: &str, profile: PathBuf) -> Self {
        Self::open_with_script(binary, url, profile, None).await
    }

    /// [`Self::open`], with `script` evaluated in the page before any of its own scripts (an
    /// emulated WebXR runtime, say).
    pub async fn open_with_script(
        binary: &Path,
        url: &str,
        profile: PathBuf,
        script: Option<&str>,
    ) -> Self {
        let _ = std::fs::remove_dir_all(&profile);
        let tmp = profile.join("tmp");
        std::fs::create_dir_all(&tmp).expect("profile dir");
        let child = Command::new(binary)
            .env("TMPDIR", &tmp)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--ignore-certificate-errors",
                "--no-first-run",
                "--disable-dev-shm-usage",
                "--window-size=1280,800",
                "--remote-debugging-port=0",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("about:blank")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("chromium starts");
        let port_file = profile.join("DevToolsActivePort");
        let start = Instant::now();
        let text = loop {
            if let Ok(t) = std::fs::read_to_string(&port_file)
                && t.lines().count() >= 2
            {
                break t;
            }
            assert!(
                start.elapsed() < Duration::from_secs(30),
                "chromium did not start"
            );
            tokio::time::sleep(Duration::from_millis(100)).await;
        };
        let mut lines = text.lines();
        let port = lines.next().expect("port").trim().to_string();
        let path = lines.next().expect("path").trim().to_string();
        let tcp = TcpStream::connect(format!("127.0.0.1:{port}"))
            .await
            .expect("devtools tcp");
        let (socket, _) =
            tokio_tungstenite::client_async(format!("ws://127.0.0.1:{port}{path}"), tcp)
                .await
                .expect("devtools websocket");
        let mut c = Self {
            child,
            socket,
            session: String::new(),
            next_id: 0,
            profile,
        };
        let first = if script.is_some() { "about:blank" } else { url };
        let target = c.call("Target.createTarget", json!({ "url": first })).await;
        let target_id = target["targetId"].as_str().expect("targetId").to_string();
        let attached = c
            .call(
                "Target.attachToTarget",
                json!({ "targetId": target_id, "flatten": true }),
            )
            .await;
        c.session = attached["sessionId"]
            .as_str()
            .expect("sessionId")
            .to_string();
        if let Some(source) = script {
            c.call("Page.enable", json!({})).await;
            c.call(
                "Page.addScriptToEvaluateOnNewDocument",
                json!({ "source": source }),
            )
            .await;
            c.call("Page.navigate", json!({ "url": url })).await;
        }
        c
    }

    /// Evaluates `expression` as if from a user's click (user activation: what
    /// `requestSession` and audio want).
    pub async fn eval_as_user(&mut self, expression: &str) -> Value {
        let r = self
            .call(
                "Runtime.evaluate",
                json!({ "expression": expression, "returnByValue": true, "userGesture": true,
                        "awaitPromise": true }),
            )
            .await;
        r["result"]["value"].clone()
    }

    async fn call(&mut self, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({ "id": id, "method": method, "params": params });
        if !self.session.is_empty() {
            msg["sessionId"] = json!(self.session);
        }
        self.socket
            .send(Message::Text(msg.to_string().into()))
            .await
            .expect("devtools send");
        loop {
            let m = tokio::time::timeout(Duration::from_secs(30), self.socket.next())
                .await
                .expect("devtools answers")
                .expect("devtools open")
                .expect("devtools message");
            if let Message::Text(t) = m {
                let v: Value = serde_json::from_str(&t).expect("devtools json");
                if v["id"].as_u64() == Some(id) {
                    assert!(v.get("error").is_none(), "{method}: {}", v["error"]);
                    return v["result"].clone();
                }
            }
        }
    }

    /// Evaluates `expression` in the page and returns its JSON value.
    pub async fn eval(&mut self, expression: &str) -> Value {
        let r = self
            .call(
                "Runtime.evaluate",
                json!({ "expression": expression, "returnByValue": true }),
            )
            .await;
        r["result"]["value"].clone()
    }

    /// A PNG screenshot of the page.
    pub async fn screenshot(&mut self) -> Vec<u8> {
        let r = self
            .call("Page.captureScreenshot", json!({ "format": "png" }))
            .await;
        base64::engine::general_purpose::STANDARD
            .decode(r["data"].as_str().expect("screenshot data"))
            .expect("base64")
    }
}
