//! A Rust reference client of the XR protocol: TLS (trusting the bridge's certificate), the
//! token, the hello, and decoded server messages. Tests and the benchmark use it; a native
//! client (Unity, StereoKit) does the same in its own language, following PROTOCOL.md.

use std::net::SocketAddr;
use std::sync::Arc;

use futures_util::{SinkExt, StreamExt};
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, ServerName};
use tokio::net::TcpStream;
use tokio_rustls::TlsConnector;
use tokio_rustls::client::TlsStream;
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite::{self, Message};

use crate::protocol::{ClientMessage, DecodeError, Header, ServerMessage, decode_server};

/// A connected client.
pub type ClientSocket = WebSocketStream<TlsStream<TcpStream>>;

/// Why a client could not connect or read.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// TCP or TLS failed.
    #[error("connecting to {addr}: {why}")]
    Connect {
        /// Server.
        addr: SocketAddr,
        /// Why.
        why: String,
    },
    /// The WebSocket handshake was refused (HTTP status) or failed.
    #[error("WebSocket handshake: {0}")]
    Handshake(String),
    /// The server closed the connection.
    #[error("closed by the server: {code} {reason}")]
    Closed {
        /// Close code.
        code: u16,
        /// Close reason.
        reason: String,
    },
    /// A message did not decode.
    #[error("server message: {0}")]
    Decode(DecodeError),
    /// The socket failed.
    #[error("socket: {0}")]
    Socket(String),
}

// Not `#[from]`: that would also make the inner error the `source()`, and a chain printed with
// `{:#}` would say its message twice.
impl From<DecodeError> for ClientError {
    fn from(e: DecodeError) -> Self {
        Self::Decode(e)
    }
}

/// Connects to the bridge at `addr` (TLS name `server_name`, trusting the PEM certificate
/// `trusted_pem`), presents `token`, and returns the socket before any message was read.
pub async fn connect(
    addr: SocketAddr,
    server_name: &str,
    trusted_pem: &[u8],
    token: &str,
) -> Result<ClientSocket, ClientError> {
    connect_path(
        addr,
        server_name,
        trusted_pem,
        &format!("/ws?token={token}"),
    )
    .await
}

/// [`connect`] to one of the robots a bridge serves, by its path `/robots/<robot>/ws`.
pub async fn connect_robot(
    addr: SocketAddr,
    server_name: &str,
    trusted_pem: &[u8],
    token: &str,
    robot: &str,
) -> Result<ClientSocket, ClientError> {
    let path = format!("/robots/{robot}/ws?token={token}");
    connect_path(addr, server_name, trusted_pem, &path).await
}

async fn connect_path(
    addr: SocketAddr,
    server_name: &str,
    trusted_pem: &[u8],
    path_and_query: &str,
) -> Result<ClientSocket, ClientError> {
    let tls = connect_tls(addr, server_name, trusted_pem).await?;
    let url = format!("wss://{server_name}:{}{path_and_query}", addr.port());
    let (socket, _) = tokio_tungstenite::client_async(url, tls)
        .await
        .map_err(|e| match e {
            tungstenite::Error::Http(r) => ClientError::Handshake(format!("HTTP {}", r.status())),
            e => ClientError::Handshake(e.to_string()),
        })?;
    Ok(socket)
}

/// A TLS connection to `addr` (name `server_name`, trusting the PEM certificate `trusted_pem`)
/// with nothing sent yet (the Foxglove gate's tests speak their own HTTP on it).
pub async fn connect_tls(
    addr: SocketAddr,
    server_name: &str,
    trusted_pem: &[u8],
) -> Result<TlsStream<TcpStream>, ClientError> {
    let fail = |why: String| ClientError::Connect { addr, why };
    let mut roots = rustls::RootCertStore::empty();
    for cert in CertificateDer::pem_slice_iter(trusted_pem) {
        let cert = cert.map_err(|e| fail(format!("trusted certificate: {e}")))?;
        roots
            .add(cert)
            .map_err(|e| fail(format!("trusted certificate: {e}")))?;
    }
    #[allow(deprecated)] // ring, as on the server (tls.rs says why).
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| fail(e.to_string()))?
        .with_root_certificates(roots)
        .with_no_client_auth();
    let name = ServerName::try_from(server_name.to_string())
        .map_err(|e| fail(format!("server name {server_name:?}: {e}")))?;
    let tcp = TcpStream::connect(addr)
        .await
        .map_err(|e| fail(e.to_string()))?;
    let _ = tcp.set_nodelay(true);
    TlsConnector::from(Arc::new(config))
        .connect(name, tcp)
        .await
        .map_err(|e| fail(format!("TLS: {e}")))
}

/// Sends a client message.
pub async fn send(socket: &mut ClientSocket, message: &ClientMessage) -> Result<(), ClientError> {
    socket
        .send(Message::Binary(message.encode(0, 0).into()))
        .await
        .map_err(|e| ClientError::Socket(e.to_string()))
}

/// The next server message with its header and wire size (pings are skipped).
pub async fn recv(
    socket: &mut ClientSocket,
) -> Result<(Header, ServerMessage, usize), ClientError> {
    loop {
        match socket.next().await {
            None => {
                return Err(ClientError::Closed {
                    code: 1006,
                    reason: "connection ended without a close frame".into(),
                });
            }
            Some(Err(e)) => return Err(ClientError::Socket(e.to_string())),
            Some(Ok(Message::Binary(b))) => {
                let (h, m) = decode_server(&b)?;
                return Ok((h, m, b.len()));
            }
            Some(Ok(Message::Close(frame))) => {
                let (code, reason) = frame.map_or((1005, String::new()), |f| {
                    (u16::from(f.code), f.reason.to_string())
                });
                return Err(ClientError::Closed { code, reason });
            }
            Some(Ok(_)) => {}
        }
    }
}
