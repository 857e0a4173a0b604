//! The per-deployment access tokens: read from `--token-file` (one per line; `#` comments), or
//! one generated there (128 random bits, hex, owner-only permissions) on first run. Clients
//! present one as `?token=` on the WebSocket URL (browsers cannot set headers there) or as
//! `Authorization: Bearer`.
//!
//! Rotation and revocation without a restart ([`TokenSet`]): the bridge re-reads the file on
//! `SIGHUP`. Rotating is adding the new token as a second line, handing it out, then deleting the
//! old line; a session opened with a token the file no longer holds is closed at the reload
//! ("token revoked", WebSocket close 1008). A file that no longer reads (missing, empty, a bad
//! line) keeps the tokens in force and the reload is refused with the reason.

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

    /// Reads the tokens in `path` ([`parse_tokens`]), or generates one and writes it there
    /// (0600). Returns them and whether one was generated.
    pub fn load_or_generate(path: &Path) -> Result<(Vec<Self>, bool), String> {
        match std::fs::read_to_string(path) {
            Ok(text) => parse_tokens(path, &text).map(|t| (t, false)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
                }
                let t = Self::generate();
                write_private(path, format!("{}\n", t.0).as_bytes())
                    .map_err(|e: TlsError| e.to_string())?;
                Ok((vec![t], true))
            }
            Err(e) => Err(format!("{}: {e}", path.display())),
        }
    }
}

/// Reads the tokens of a token file: one per line, blank lines and `#` comments skipped; at
/// least one; each as [`Token::new`] requires. Errors name the file and the line.
pub fn parse_tokens(path: &Path, text: &str) -> Result<Vec<Token>, String> {
    let mut tokens = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        tokens
            .push(Token::new(line).map_err(|e| format!("{} line {}: {e}", path.display(), i + 1))?);
    }
    if tokens.is_empty() {
        return Err(format!("{}: no token in the file", path.display()));
    }
    Ok(tokens)
}

/// The tokens in force, shared by every request handler and session; a reload that drops a token
/// revokes the sessions opened with it.
#[derive(Clone)]
pub struct TokenSet {
    tokens: std::sync::Arc<std::sync::RwLock<Vec<Token>>>,
    generation: tokio::sync::watch::Sender<u64>,
}

impl std::fmt::Debug for TokenSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "TokenSet({} tokens)", self.len())
    }
}

impl TokenSet {
    /// A set holding `tokens`.
    pub fn new(tokens: Vec<Token>) -> Self {
        Self {
            tokens: std::sync::Arc::new(std::sync::RwLock::new(tokens)),
            generation: tokio::sync::watch::channel(0).0,
        }
    }

    fn read(&self) -> std::sync::RwLockReadGuard<'_, Vec<Token>> {
        self.tokens
            .read()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// How many tokens are in force.
    pub fn len(&self) -> usize {
        self.read().len()
    }

    /// Whether none is (never, for a set made from a file).
    pub fn is_empty(&self) -> bool {
        self.read().is_empty()
    }

    /// The first token (the one the bridge prints in its URL).
    pub fn first(&self) -> Option<Token> {
        self.read().first().cloned()
    }

    /// The token in force that `candidate` is, if any (every token compared in constant time).
    pub fn matching(&self, candidate: &str) -> Option<Token> {
        let tokens = self.read();
        let mut found = None;
        for t in tokens.iter() {
            if t.matches(candidate) {
                found = Some(t.clone());
            }
        }
        found
    }

    /// Whether `token` is still in force.
    pub fn holds(&self, token: &Token) -> bool {
        self.matching(token.as_str()).is_some()
    }

    /// Replaces the tokens; sessions are told to check theirs.
    pub fn replace(&self, tokens: Vec<Token>) {
        *self
            .tokens
            .write()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = tokens;
        self.generation.send_modify(|g| *g += 1);
    }

    /// Re-reads `path`; on any error the tokens in force stay. Returns how many are now in force.
    pub fn reload(&self, path: &Path) -> Result<usize, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let tokens = parse_tokens(path, &text)?;
        let n = tokens.len();
        self.replace(tokens);
        Ok(n)
    }

    /// Changes whenever the tokens are replaced (a session watches it to learn of revocation).
    pub fn changes(&self) -> tokio::sync::watch::Receiver<u64> {
        self.generation.subscribe()
    }
}
