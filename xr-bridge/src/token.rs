//! The per-deployment access token: read from `--token-file`, or generated there (128 random
//! bits, hex, owner-only permissions) on first run. Clients present it as `?token=` on the
//! WebSocket URL (browsers cannot set headers there) or as `Authorization: Bearer`.

use std::path::Path;

use rand::RngCore;

use crate::tls::{TlsError, write_private};

/// Shortest token accepted from a file.
pub const MIN_TOKEN_LEN: usize = 16;

/// An access token.
#[derive(Clone)]
pub struct Token(String);

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(…)")
    }
}

impl Token {
    /// A token from text (trimmed); refused when shorter than [`MIN_TOKEN_LEN`] or when it holds
    /// characters that do not survive a URL unescaped.
    pub fn new(text: &str) -> Result<Self, String> {
        let t = text.trim();
        if t.len() < MIN_TOKEN_LEN {
            return Err(format!(
                "token of {} characters: at least {MIN_TOKEN_LEN} are needed",
                t.len()
            ));
        }
        if !t
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.')
        {
            return Err("token must be letters, digits, '-', '_' or '.'".into());
        }
        Ok(Self(t.to_string()))
    }

    /// 128 random bits as 32 hex digits.
    pub fn generate() -> Self {
        let mut bytes = [0u8; 16];
        rand::rng().fill_bytes(&mut bytes);
        Self(bytes.iter().fold(String::with_capacity(32), |mut s, b| {
            use std::fmt::Write;
            let _ = write!(s, "{b:02x}");
            s
        }))
    }

    /// The text (for the URL the bridge prints).
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// Compares in time independent of where the texts differ.
    pub fn matches(&self, candidate: &str) -> bool {
        let (a, b) = (self.0.as_bytes(), candidate.as_bytes());
        let mut diff = u8::from(a.len() != b.len());
        for (i, x) in a.iter().enumerate() {
            diff |= x ^ b.get(i).copied().unwrap_or(0);
        }
        diff == 0
    }

    /// Reads the token in `path`, or generates one and writes it there (0600). Returns it and
    /// whether it was generated.
    pub fn load_or_generate(path: &Path) -> Result<(Self, bool), String> {
        match std::fs::read_to_string(path) {
            Ok(text) => Self::new(&text)
                .map(|t| (t, false))
                .map_err(|e| format!("{}: {e}", path.display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                }
                let t = Self::generate();
                write_private(path, format!("{}\n", t.0).as_bytes())
                    .map_err(|e: TlsError| e.to_string())?;
                Ok((t, true))
            }
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    }
}
