//! [`NetArgs`]: the connection flags every spirit process takes (after zenoh's examples).

use std::path::PathBuf;

use super::NetError;

/// zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum ZenohMode {
    /// Talks to other peers directly (the embedded demo on loopback).
    Peer,
    /// Talks only through a router (deployments: the router enforces the ACL).
    Client,
}

/// Connection flags, flattened into every binary's arguments.
#[derive(Debug, Clone, Default)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct NetArgs {
    /// Session mode [default: client, or the --zenoh-config file's]. A client reaches others
    /// only through a router (which enforces the ACL); peer mode talks to peers directly and is
    /// for loopback systems and labs without a router: ask for it explicitly.
    #[cfg_attr(feature = "clap", arg(long, value_enum))]
    pub mode: Option<ZenohMode>,
    /// Endpoints to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[cfg_attr(feature = "clap", arg(long, value_name = "ENDPOINT"))]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[cfg_attr(feature = "clap", arg(long, value_name = "ENDPOINT"))]
    pub listen: Vec<String>,
    /// Disable multicast scouting (tests and loopback demos always do).
    #[cfg_attr(feature = "clap", arg(long))]
    pub no_multicast_scouting: bool,
    /// A zenoh JSON5 configuration file; the flags above override it.
    #[cfg_attr(feature = "clap", arg(long, value_name = "FILE"))]
    pub zenoh_config: Option<PathBuf>,
    /// User name to authenticate to a router with (the role: robot, authority, operator,
    /// supervisor, xr); needs --password-file.
    #[cfg_attr(feature = "clap", arg(long, requires = "password_file"))]
    pub user: Option<String>,
    /// File whose first line is the password for --user (kept off the command line).
    #[cfg_attr(feature = "clap", arg(long, value_name = "FILE", requires = "user"))]
    pub password_file: Option<PathBuf>,
    /// TLS to the router (`tls/HOST:PORT` endpoints).
    #[cfg_attr(feature = "clap", command(flatten))]
    pub tls: TlsArgs,
}

/// TLS flags for a client of a TLS router (zenoh's `transport.link.tls`; `spirit certs` makes
/// the files).
#[derive(Debug, Clone, Default)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct TlsArgs {
    /// The deployment's CA certificate (PEM) the router's certificate must chain to.
    #[cfg_attr(feature = "clap", arg(long, value_name = "FILE"))]
    pub tls_ca: Option<PathBuf>,
    /// This identity's client certificate (PEM; its common name is the identity the router's
    /// ACL knows): mutual TLS. Needs --tls-key and --tls-ca.
    #[cfg_attr(feature = "clap", arg(long, value_name = "FILE", requires_all = ["tls_key", "tls_ca"]))]
    pub tls_cert: Option<PathBuf>,
    /// The client certificate's private key (PEM).
    #[cfg_attr(
        feature = "clap",
        arg(long, value_name = "FILE", requires = "tls_cert")
    )]
    pub tls_key: Option<PathBuf>,
}

impl NetArgs {
    /// Loopback peer settings for tests and the embedded demo.
    pub fn loopback(listen: Option<String>, connect: Option<String>) -> Self {
        Self {
            mode: Some(ZenohMode::Peer),
            connect: connect.into_iter().collect(),
            listen: listen.into_iter().collect(),
            no_multicast_scouting: true,
            zenoh_config: None,
            user: None,
            password_file: None,
            tls: TlsArgs::default(),
        }
    }

    /// The mode these flags ask for: the flag, else the file's (`None`), else client — so a
    /// process never bypasses the router by default (issue #15, item 14).
    pub fn effective_mode(&self) -> Option<ZenohMode> {
        match (self.mode, &self.zenoh_config) {
            (Some(m), _) => Some(m),
            (None, Some(_)) => None,
            (None, None) => Some(ZenohMode::Client),
        }
    }

    /// The zenoh configuration these flags describe. A client that could find no router (no
    /// `--connect` and scouting off) or that is asked to `--listen` is refused with the flags
    /// to change.
    pub fn to_config(&self) -> Result<zenoh::Config, NetError> {
        if self.effective_mode() == Some(ZenohMode::Client) {
            let why = if self.mode.is_some() {
                "--mode client"
            } else {
                "client mode (the default)"
            };
            if !self.listen.is_empty() {
                return Err(NetError::Config(format!(
                    "--listen {}: {why} only connects to a router; listen with --mode peer",
                    self.listen.join(" ")
                )));
            }
            if self.connect.is_empty() && self.no_multicast_scouting && self.zenoh_config.is_none()
            {
                return Err(NetError::Config(format!(
                    "{why} needs a router to connect to: --connect ENDPOINT (e.g. \
                     tcp/127.0.0.1:7447), or --mode peer to talk to peers directly"
                )));
            }
        }
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| NetError::Config(format!("{}: {e}", path.display())))?,
            None => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| NetError::Config(format!("{key} = {value}: {e}")))
        };
        if let Some(mode) = self.effective_mode() {
            set(
                &mut config,
                "mode",
                format!(
                    "{:?}",
                    if mode == ZenohMode::Peer {
                        "peer"
                    } else {
                        "client"
                    }
                ),
            )?;
        }
        let list = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
        if !self.connect.is_empty() {
            set(&mut config, "connect/endpoints", list(&self.connect))?;
        }
        if !self.listen.is_empty() {
            set(&mut config, "listen/endpoints", list(&self.listen))?;
        }
        if self.no_multicast_scouting {
            set(&mut config, "scouting/multicast/enabled", "false".into())?;
        }
        if let (Some(user), Some(path)) = (&self.user, &self.password_file) {
            let text = std::fs::read_to_string(path)
                .map_err(|e| NetError::Config(format!("password file {}: {e}", path.display())))?;
            let password = text.lines().next().unwrap_or_default().trim();
            if password.is_empty() {
                return Err(NetError::Config(format!(
                    "password file {} is empty",
                    path.display()
                )));
            }
            let usrpwd = serde_json::json!({ "user": user, "password": password });
            set(&mut config, "transport/auth/usrpwd", usrpwd.to_string())?;
        }
        let tls = [
            ("root_ca_certificate", &self.tls.tls_ca, "--tls-ca"),
            ("connect_certificate", &self.tls.tls_cert, "--tls-cert"),
            ("connect_private_key", &self.tls.tls_key, "--tls-key"),
        ];
        for (key, path, flag) in tls {
            if let Some(path) = path {
                // zenoh reads the files only when it connects; a wrong path is named now.
                if !path.is_file() {
                    return Err(NetError::Config(format!(
                        "{flag} {}: no such file",
                        path.display()
                    )));
                }
                let value = serde_json::to_string(&path.display().to_string())
                    .unwrap_or_else(|_| "\"\"".into());
                set(&mut config, &format!("transport/link/tls/{key}"), value)?;
            }
        }
        if self.tls.tls_cert.is_some() {
            set(&mut config, "transport/link/tls/enable_mtls", "true".into())?;
        }
        Ok(config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args() -> NetArgs {
        NetArgs {
            connect: vec!["tcp/127.0.0.1:7447".into()],
            no_multicast_scouting: true,
            ..NetArgs::default()
        }
    }

    #[test]
    fn the_default_is_a_client_of_a_router() {
        let config = args().to_config().expect("valid");
        assert_eq!(config.get_json("mode").expect("mode"), "\"client\"");
        // Peer only when asked.
        let peer = NetArgs {
            mode: Some(ZenohMode::Peer),
            listen: vec!["tcp/127.0.0.1:0".into()],
            ..args()
        };
        assert_eq!(
            peer.to_config()
                .expect("valid")
                .get_json("mode")
                .expect("mode"),
            "\"peer\""
        );
        assert_eq!(
            NetArgs::loopback(None, None).effective_mode(),
            Some(ZenohMode::Peer)
        );
    }

    #[test]
    fn a_client_that_cannot_reach_a_router_is_refused_with_the_flags() {
        let listen = NetArgs {
            listen: vec!["tcp/0.0.0.0:7447".into()],
            ..args()
        };
        let e = listen
            .to_config()
            .expect_err("a client cannot listen")
            .to_string();
        assert!(e.contains("--listen") && e.contains("--mode peer"), "{e}");
        let nowhere = NetArgs {
            connect: Vec::new(),
            ..args()
        };
        let e = nowhere.to_config().expect_err("no router").to_string();
        assert!(e.contains("--connect") && e.contains("--mode peer"), "{e}");
        // Scouting on: the client looks for a router itself.
        let scouting = NetArgs {
            connect: Vec::new(),
            no_multicast_scouting: false,
            ..args()
        };
        assert!(scouting.to_config().is_ok());
    }
}
