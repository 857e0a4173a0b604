//! The bridge's TLS identity: a certificate the user supplies (`--cert`, `--key`), or a
//! self-signed one generated on first run into the state folder and reused afterwards, so a
//! headset that was told to trust it once keeps trusting it.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rustls::ServerConfig;
use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, PrivateKeyDer};

/// Why no TLS configuration could be made.
#[derive(Debug, thiserror::Error)]
pub enum TlsError {
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        cause: std::io::Error,
    },
    /// A file is not what it should be.
    #[error("{path}: {why}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// Generating the self-signed certificate failed.
    #[error("generating a self-signed certificate: {0}")]
    Generate(String),
}

fn read(path: &Path) -> Result<Vec<u8>, TlsError> {
    std::fs::read(path).map_err(|source| TlsError::Io {
        path: path.to_path_buf(),
        cause: source,
    })
}

/// The server configuration for PEM files `cert` (a chain, leaf first) and `key` (PKCS#8,
/// PKCS#1 or SEC1).
pub fn load(cert: &Path, key: &Path) -> Result<Arc<ServerConfig>, TlsError> {
    let invalid = |path: &Path, why: String| TlsError::Invalid {
        path: path.to_path_buf(),
        why,
    };
    let chain = CertificateDer::pem_slice_iter(&read(cert)?)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| invalid(cert, format!("not a PEM certificate chain: {e}")))?;
    if chain.is_empty() {
        return Err(invalid(cert, "holds no certificate".into()));
    }
    let key_der = PrivateKeyDer::from_pem_slice(&read(key)?)
        .map_err(|e| invalid(key, format!("not a PEM private key: {e}")))?;
    // ring, not aws-lc-rs: it builds without a C/CMake toolchain on the 2-core CI machine.
    // rustls 0.23.48 deprecates it for lacking post-quantum key exchange; X25519 + TLS 1.3
    // is what HoloLens 2's Edge negotiates anyway. Revisit when aws-lc-rs is in the tree.
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| invalid(cert, e.to_string()))?
        .with_no_client_auth()
        .with_single_cert(chain, key_der)
        .map_err(|e| invalid(key, format!("does not match the certificate: {e}")))?;
    Ok(Arc::new(config))
}

/// Where the generated certificate lives in `state_dir`.
pub fn generated_paths(state_dir: &Path) -> (PathBuf, PathBuf) {
    (state_dir.join("cert.pem"), state_dir.join("key.pem"))
}

/// Loads the self-signed certificate in `state_dir`, generating it first (valid for `hosts`:
/// names and IP addresses) if it does not exist. Returns the config, the certificate's path
/// and whether it was generated now.
pub fn load_or_generate(
    state_dir: &Path,
    hosts: &[String],
) -> Result<(Arc<ServerConfig>, PathBuf, bool), TlsError> {
    let (cert, key) = generated_paths(state_dir);
    let created = !cert.exists() || !key.exists();
    if created {
        std::fs::create_dir_all(state_dir).map_err(|source| TlsError::Io {
            path: state_dir.to_path_buf(),
            cause: source,
        })?;
        let generated = rcgen::generate_simple_self_signed(hosts.to_vec())
            .map_err(|e| TlsError::Generate(e.to_string()))?;
        write_private(&key, generated.signing_key.serialize_pem().as_bytes())?;
        std::fs::write(&cert, generated.cert.pem()).map_err(|source| TlsError::Io {
            path: cert.clone(),
            cause: source,
        })?;
    }
    Ok((load(&cert, &key)?, cert, created))
}

/// Writes a secret readable by its owner only.
pub(crate) fn write_private(path: &Path, bytes: &[u8]) -> Result<(), TlsError> {
    use std::io::Write;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.mode(0o600);
    }
    let io = |source| TlsError::Io {
        path: path.to_path_buf(),
        cause: source,
    };
    let mut f = options.open(path).map_err(io)?;
    f.write_all(bytes).map_err(io)
}
