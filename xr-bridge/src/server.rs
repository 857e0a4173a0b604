//! The HTTPS + WebSocket server: rustls in front of an axum router that serves the WebXR page
//! (same origin, so the page's WebSocket needs no CORS), `/ws` for the XR protocol behind the
//! token, and `/status` (token too). TLS or HTTP errors close that one connection and are
//! logged; the server keeps accepting.
//!
//! One bridge may serve several robots, one hub each: `/ws` is the first robot's,
//! `/robots/<name>/ws` or `/ws?robot=<name>` another's (the page passes its own `robot=` on),
//! and `/status?robot=<name>` its counters.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::Router;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::{ConnectInfo, Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use hyper_util::rt::TokioIo;
use tokio::net::TcpListener;
use tokio::sync::watch;
use tokio_rustls::TlsAcceptor;
use tower_service::Service;

use crate::hub::Channels;
use crate::protocol::MAX_CLIENT_FRAME;
use crate::session::{self, SessionLimits, SessionStats};
use crate::token::TokenSet;

/// How long a client may take for the TLS handshake.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// Kernel send buffer per client connection (bytes; Linux doubles it).
const SEND_BUFFER_BYTES: usize = 256 * 1024;

/// What every request handler shares.
#[derive(Clone)]
pub struct ServerState {
    /// The first robot's hub channels (`/ws`).
    pub channels: Arc<Channels>,
    /// The other robots served, by name, each with its own hub (`/robots/<name>/ws`,
    /// `?robot=<name>`).
    pub others: Arc<std::collections::BTreeMap<String, Arc<Channels>>>,
    /// The access tokens in force (reloaded on SIGHUP by the binary).
    pub tokens: TokenSet,
    /// Per-client limits.
    pub limits: SessionLimits,
    /// Counters over all sessions.
    pub stats: Arc<SessionStats>,
    /// Most clients at once; more are refused with 503.
    pub max_clients: u64,
}

/// The static WebXR client, compiled in (no build step, no files to deploy).
const PAGES: &[(&str, &str, &str)] = &[
    (
        "/",
        "text/html; charset=utf-8",
        include_str!("../web/index.html"),
    ),
    (
        "/index.html",
        "text/html; charset=utf-8",
        include_str!("../web/index.html"),
    ),
    (
        "/app.js",
        "text/javascript; charset=utf-8",
        include_str!("../web/app.js"),
    ),
    (
        "/protocol.js",
        "text/javascript; charset=utf-8",
        include_str!("../web/protocol.js"),
    ),
    (
        "/vendor/fflate.js",
        "text/javascript; charset=utf-8",
        include_str!("../web/vendor/fflate.js"),
    ),
    (
        "/render.js",
        "text/javascript; charset=utf-8",
        include_str!("../web/render.js"),
    ),
    (
        "/style.css",
        "text/css; charset=utf-8",
        include_str!("../web/style.css"),
    ),
];

/// The router (also used by tests without TLS).
pub fn router(state: ServerState) -> Router {
    let mut r = Router::new()
        .route("/ws", get(ws_handler))
        .route("/robots/{robot}/ws", get(robot_ws_handler))
        .route("/status", get(status_handler));
    for &(path, mime, body) in PAGES {
        r = r.route(
            path,
            get(move || async move {
                (
                    [
                        (header::CONTENT_TYPE, mime),
                        (header::CACHE_CONTROL, "no-cache"),
                    ],
                    body,
                )
            }),
        );
    }
    r.fallback(|| async { (StatusCode::NOT_FOUND, "not found") })
        .with_state(state)
}

fn presented_token<'a>(
    query: &'a HashMap<String, String>,
    headers: &'a HeaderMap,
) -> Option<&'a str> {
    query.get("token").map(String::as_str).or_else(|| {
        headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
    })
}

impl ServerState {
    /// Every robot served, the first one's first.
    pub fn robot_names(&self) -> Vec<String> {
        std::iter::once(self.channels.robot.clone())
            .chain(self.others.keys().cloned())
            .collect()
    }

    /// The channels of `robot` (None: the first robot's), or a 404 naming the robots served.
    #[allow(clippy::result_large_err)] // the error is the response itself
    fn channels_of(&self, robot: Option<&str>) -> Result<Arc<Channels>, Response> {
        match robot {
            None => Ok(Arc::clone(&self.channels)),
            Some(r) if r == self.channels.robot => Ok(Arc::clone(&self.channels)),
            Some(r) => self.others.get(r).cloned().ok_or_else(|| {
                (
                    StatusCode::NOT_FOUND,
                    format!(
                        "robot {r:?} is not served by this bridge (served: {})",
                        self.robot_names().join(", ")
                    ),
                )
                    .into_response()
            }),
        }
    }
}

async fn robot_ws_handler(
    State(state): State<ServerState>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    axum::extract::Path(robot): axum::extract::Path<String>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    upgrade(state, Some(&robot), peer, &query, &headers, ws)
}

async fn ws_handler(
    State(state): State<ServerState>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let robot = query.get("robot").cloned();
    upgrade(state, robot.as_deref(), peer, &query, &headers, ws)
}

/// The WebSocket of one client on `robot`'s hub (None: the first robot's), behind the token
/// (checked first: the robots served are named to a client with the token only) and the
/// client limit.
fn upgrade(
    state: ServerState,
    robot: Option<&str>,
    peer: SocketAddr,
    query: &HashMap<String, String>,
    headers: &HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Response {
    let Some(token) = presented_token(query, headers).and_then(|t| state.tokens.matching(t)) else {
        tracing::warn!(%peer, "refused a WebSocket without the right token");
        return (StatusCode::UNAUTHORIZED, "missing or wrong token").into_response();
    };
    let channels = match state.channels_of(robot) {
        Ok(c) => c,
        Err(refused) => return refused,
    };
    let ws = match ws {
        Ok(ws) => ws,
        Err(rejection) => return rejection.into_response(),
    };
    if state.stats.open.load(Ordering::Relaxed) >= state.max_clients {
        tracing::warn!(%peer, max = state.max_clients, "refused a client: too many");
        return (StatusCode::SERVICE_UNAVAILABLE, "too many clients").into_response();
    }
    ws.max_message_size(MAX_CLIENT_FRAME)
        .max_frame_size(MAX_CLIENT_FRAME)
        // Sends complete into this buffer; past it they wait on the socket (back-pressure that
        // the session measures and degrades on).
        .write_buffer_size(256 * 1024)
        .max_write_buffer_size(8 * 1024 * 1024)
        .on_upgrade(move |socket| {
            session::run(
                socket,
                peer.to_string(),
                channels,
                state.limits,
                state.stats,
                (state.tokens, token),
            )
        })
}

async fn status_handler(
    State(state): State<ServerState>,
    Query(query): Query<HashMap<String, String>>,
    headers: HeaderMap,
) -> Response {
    if presented_token(&query, &headers)
        .and_then(|t| state.tokens.matching(t))
        .is_none()
    {
        return (StatusCode::UNAUTHORIZED, "missing or wrong token").into_response();
    }
    let channels = match state.channels_of(query.get("robot").map(String::as_str)) {
        Ok(c) => c,
        Err(refused) => return refused,
    };
    let s = &state.stats;
    let h = &channels.stats;
    let load = |a: &std::sync::atomic::AtomicU64| a.load(Ordering::Relaxed);
    let body = serde_json::json!({
        "robot": channels.robot,
        "robots": state.robot_names(),
        "clients_open": load(&s.open),
        "clients_opened": load(&s.opened),
        "messages_sent": load(&s.messages),
        "bytes_sent": load(&s.bytes),
        "clouds_sent": load(&s.clouds),
        "degradations": load(&s.degraded),
        "stalled_clients_closed": load(&s.stalled),
        "malformed_client_frames": load(&s.refused_frames),
        "samples_received": load(&h.received),
        "samples_dropped": load(&h.dropped),
        "views_received": load(&s.views),
        "tokens_in_force": state.tokens.len(),
        "max_mbps_per_client": state.limits.max_bits_per_s * 1e-6,
        "max_session_mbps_achieved": load(&s.max_session_bits_per_s) as f64 * 1e-6,
        "clouds_over_cap": load(&s.clouds_over_cap),
        "sessions_revoked": load(&s.revoked),
        "points_sent": load(&s.points),
        "cloud_bytes_sent": load(&s.cloud_bytes),
        "cloud_bytes_per_point": load(&s.cloud_bytes) as f64 / load(&s.points).max(1) as f64,
        "compact_clouds_sent": load(&s.compact_clouds),
        "clouds_chosen_by_view": load(&s.clouds_by_view),
        "views_refused": load(&s.views_refused),
        "last_view_xyz_qxyzw": s
            .last_view
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .map(|p| {
                let (t, q) = (p.translation.vector, p.rotation.quaternion());
                [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
            }),
    });
    (
        [(header::CONTENT_TYPE, "application/json")],
        body.to_string(),
    )
        .into_response()
}

/// Accepts TLS connections on `listener` until `shutdown` turns true.
pub async fn serve(
    listener: TcpListener,
    tls: Arc<rustls::ServerConfig>,
    state: ServerState,
    mut shutdown: watch::Receiver<bool>,
) {
    let acceptor = TlsAcceptor::from(tls);
    let app = router(state);
    loop {
        let (tcp, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // Out of file descriptors and the like: back off, keep serving.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
            _ = shutdown.changed() => return,
        };
        let _ = tcp.set_nodelay(true);
        // A small kernel send buffer makes a slow client's back-pressure show up in the time a
        // send takes (what the session degrades on) instead of hiding behind megabytes of
        // auto-tuned buffer; a fast client on a LAN still keeps 30 Hz of 50k points.
        let _ = socket2::SockRef::from(&tcp).set_send_buffer_size(SEND_BUFFER_BYTES);
        let acceptor = acceptor.clone();
        let app = app.clone();
        tokio::spawn(async move {
            let stream = match tokio::time::timeout(HANDSHAKE_TIMEOUT, acceptor.accept(tcp)).await {
                Ok(Ok(s)) => s,
                Ok(Err(e)) => {
                    tracing::info!(%peer, error = %e, "TLS handshake failed");
                    return;
                }
                Err(_) => {
                    tracing::info!(%peer, "TLS handshake timed out");
                    return;
                }
            };
            let service =
                hyper::service::service_fn(move |mut request: Request<hyper::body::Incoming>| {
                    request.extensions_mut().insert(ConnectInfo(peer));
                    app.clone().call(request)
                });
            let connection = hyper::server::conn::http1::Builder::new()
                .timer(hyper_util::rt::TokioTimer::new())
                .header_read_timeout(Duration::from_secs(10))
                .serve_connection(TokioIo::new(stream), service)
                .with_upgrades();
            if let Err(e) = connection.await {
                tracing::debug!(%peer, error = %e, "connection ended with an error");
            }
        });
    }
}
