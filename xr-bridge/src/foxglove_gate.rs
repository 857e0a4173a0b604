//! The gate in front of the Foxglove endpoint when it binds beyond loopback: the `foxglove`
//! crate's WebSocket server has no hook to check a token, so the bridge listens on the public
//! address itself — TLS with the bridge's certificate, the bridge's token (`?token=T` on the
//! URL or `Authorization: Bearer T`, the XR page's rules) — and passes each authenticated
//! connection's bytes to the Foxglove server on a loopback port. A wrong or missing token gets
//! HTTP 401 before anything reaches Foxglove; a connection whose token is revoked by a reload
//! is closed.
//!
//! The edge: sockets only; the token rules are [`TokenSet`]'s.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio_rustls::TlsAcceptor;

use crate::token::TokenSet;

/// The longest request head the gate reads (bytes).
const MAX_HEAD: usize = 8 * 1024;

/// How long a client may take for the TLS handshake and its request head.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// What the gate counted.
#[derive(Debug, Default)]
pub struct GateStats {
    /// Connections passed to the Foxglove server.
    pub admitted: AtomicU64,
    /// Requests refused (401: no or wrong token; 400: not an HTTP request).
    pub refused: AtomicU64,
    /// Connections closed because their token was revoked.
    pub revoked: AtomicU64,
}

/// Why a request head is refused, with the HTTP status it gets.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// 400: not a complete HTTP/1.1 request head within [`MAX_HEAD`] bytes.
    BadRequest(String),
    /// 401: no token, or not one in force.
    Unauthorized,
}

/// Checks a request head (everything up to and including its blank line): returns the token it
/// presents if that token is in force, and the head to forward with the token taken out of
/// the target (Foxglove's server and its logs never see it).
pub fn admit(head: &[u8], tokens: &TokenSet) -> Result<(crate::token::Token, Vec<u8>), Refusal> {
    let mut headers = [httparse::EMPTY_HEADER; 64];
    let mut request = httparse::Request::new(&mut headers);
    let parsed = request
        .parse(head)
        .map_err(|e| Refusal::BadRequest(format!("not an HTTP request: {e}")))?;
    let httparse::Status::Complete(end) = parsed else {
        return Err(Refusal::BadRequest("the request head is incomplete".into()));
    };
    let target = request.path.unwrap_or("/");
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    let from_query = form_urlencoded::parse(query.as_bytes())
        .find(|(k, _)| k == "token")
        .map(|(_, v)| v.into_owned());
    let from_header = request
        .headers
        .iter()
        .find(|h| h.name.eq_ignore_ascii_case("authorization"))
        .and_then(|h| std::str::from_utf8(h.value).ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::to_string);
    let token = from_query
        .or(from_header)
        .and_then(|t| tokens.matching(&t))
        .ok_or(Refusal::Unauthorized)?;
    // The same head with the query (the token) dropped from the request line.
    let line_end = head
        .windows(2)
        .position(|w| w == b"\r\n")
        .ok_or_else(|| Refusal::BadRequest("no request line".into()))?;
    let mut forwarded = format!(
        "{} {} HTTP/1.1",
        request.method.unwrap_or("GET"),
        if path.is_empty() { "/" } else { path }
    )
    .into_bytes();
    forwarded.extend_from_slice(head.get(line_end..end).unwrap_or_default());
    Ok((token, forwarded))
}

/// Accepts TLS connections on `listener` until `shutdown` turns true and passes each one that
/// presents a token in force to the Foxglove server at `upstream` (loopback).
pub async fn serve(
    listener: TcpListener,
    tls: Arc<rustls::ServerConfig>,
    tokens: TokenSet,
    upstream: SocketAddr,
    stats: Arc<GateStats>,
    mut shutdown: watch::Receiver<bool>,
) {
    let acceptor = TlsAcceptor::from(tls);
    loop {
        let (tcp, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    tracing::warn!(error = %e, "Foxglove gate: accept failed");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                    continue;
                }
            },
            _ = shutdown.changed() => return,
        };
        let _ = tcp.set_nodelay(true);
        let (acceptor, tokens, stats) = (acceptor.clone(), tokens.clone(), Arc::clone(&stats));
        tokio::spawn(async move {
            if let Err(why) = pass(tcp, acceptor, tokens, upstream, &stats).await {
                tracing::info!(%peer, %why, "Foxglove gate: connection ended");
            }
        });
    }
}

async fn pass(
    tcp: TcpStream,
    acceptor: TlsAcceptor,
    tokens: TokenSet,
    upstream: SocketAddr,
    stats: &GateStats,
) -> Result<(), String> {
    let (mut client, head) = tokio::time::timeout(HANDSHAKE_TIMEOUT, async {
        let mut client = acceptor
            .accept(tcp)
            .await
            .map_err(|e| format!("TLS handshake failed: {e}"))?;
        let head = read_head(&mut client).await?;
        Ok::<_, String>((client, head))
    })
    .await
    .map_err(|_| "the TLS handshake or request head took too long".to_string())??;
    let (token, forwarded) = match admit(&head.0, &tokens) {
        Ok(admitted) => admitted,
        Err(refusal) => {
            stats.refused.fetch_add(1, Ordering::Relaxed);
            let (status, text) = match &refusal {
                Refusal::Unauthorized => ("401 Unauthorized", "missing or wrong token".to_string()),
                Refusal::BadRequest(why) => ("400 Bad Request", why.clone()),
            };
            let response = format!(
                "HTTP/1.1 {status}\r\ncontent-type: text/plain\r\ncontent-length: {}\r\nconnection: close\r\n\r\n{text}",
                text.len()
            );
            let _ = client.write_all(response.as_bytes()).await;
            let _ = client.shutdown().await;
            return Err(format!("refused: {text}"));
        }
    };
    let mut server = TcpStream::connect(upstream)
        .await
        .map_err(|e| format!("the Foxglove server at {upstream}: {e}"))?;
    let _ = server.set_nodelay(true);
    server
        .write_all(&forwarded)
        .await
        .map_err(|e| format!("to the Foxglove server: {e}"))?;
    // Bytes the client sent after its head (a WebSocket frame already) go on too.
    server
        .write_all(&head.1)
        .await
        .map_err(|e| format!("to the Foxglove server: {e}"))?;
    stats.admitted.fetch_add(1, Ordering::Relaxed);
    let mut changes = tokens.changes();
    let revoked = async {
        while changes.changed().await.is_ok() {
            if !tokens.holds(&token) {
                return;
            }
        }
        std::future::pending::<()>().await;
    };
    tokio::select! {
        copied = tokio::io::copy_bidirectional(&mut client, &mut server) => {
            copied.map(|_| ()).map_err(|e| format!("connection closed: {e}"))
        }
        () = revoked => {
            stats.revoked.fetch_add(1, Ordering::Relaxed);
            let _ = client.shutdown().await;
            Err("token revoked".into())
        }
    }
}

/// Reads up to the end of the request head; returns the head and any bytes read past it.
async fn read_head<S: AsyncReadExt + Unpin>(stream: &mut S) -> Result<(Vec<u8>, Vec<u8>), String> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0_u8; 1024];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            return Ok((buf, rest));
        }
        if buf.len() > MAX_HEAD {
            return Err(format!("a request head over {MAX_HEAD} bytes"));
        }
        let n = stream
            .read(&mut chunk)
            .await
            .map_err(|e| format!("reading the request: {e}"))?;
        if n == 0 {
            return Err("the client closed before its request ended".into());
        }
        buf.extend_from_slice(chunk.get(..n).unwrap_or_default());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::token::Token;

    fn tokens() -> (TokenSet, Token) {
        let t = Token::generate();
        (TokenSet::new(vec![t.clone()]), t)
    }

    #[test]
    fn a_token_in_the_query_or_the_header_is_admitted_and_taken_out() {
        let (set, t) = tokens();
        let head = format!(
            "GET /?token={} HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n",
            t.as_str()
        );
        let (admitted, forwarded) = admit(head.as_bytes(), &set).expect("admitted");
        assert!(admitted.matches(t.as_str()));
        let forwarded = String::from_utf8(forwarded).expect("utf-8");
        assert!(
            forwarded.starts_with("GET / HTTP/1.1\r\nHost: x\r\n"),
            "{forwarded}"
        );
        assert!(
            !forwarded.contains(t.as_str()),
            "the token is not forwarded"
        );
        assert!(
            forwarded.ends_with("foxglove.sdk.v1\r\n\r\n"),
            "{forwarded}"
        );
        let bearer = format!(
            "GET /path HTTP/1.1\r\nAuthorization: Bearer {}\r\n\r\n",
            t.as_str()
        );
        let (_, forwarded) = admit(bearer.as_bytes(), &set).expect("admitted by header");
        assert!(forwarded.starts_with(b"GET /path HTTP/1.1\r\n"));
    }

    #[test]
    fn wrong_missing_or_malformed_requests_are_refused() {
        let (set, _) = tokens();
        assert_eq!(
            admit(b"GET /?token=nope HTTP/1.1\r\nHost: x\r\n\r\n", &set).err(),
            Some(Refusal::Unauthorized)
        );
        assert_eq!(
            admit(b"GET / HTTP/1.1\r\nHost: x\r\n\r\n", &set).err(),
            Some(Refusal::Unauthorized)
        );
        assert!(matches!(
            admit(b"\x16\x03\x01 not http\r\n\r\n", &set),
            Err(Refusal::BadRequest(_))
        ));
        assert!(matches!(
            admit(b"GET / HTTP/1.1\r\nHost: x\r\n", &set),
            Err(Refusal::BadRequest(_))
        ));
    }
}
