//! [`NetArgs`]: the connection flags every spirit process takes (after zenoh's examples).

use std::path::PathBuf;

use super::NetError;

/// zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ZenohMode {
    /// Talks to other peers directly (the embedded demo on loopback).
    Peer,
    /// Talks only through a router (deployments: the router enforces the ACL).
    Client,
}

/// Connection flags, flattened into every binary's arguments.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct NetArgs {
    /// Session mode [default: peer].
    #[arg(long, value_enum)]
    pub mode: Option<ZenohMode>,
    /// Endpoints to connect to, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. tcp/127.0.0.1:7447 (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Disable multicast scouting (tests and loopback demos always do).
    #[arg(long)]
    pub no_multicast_scouting: bool,
    /// A zenoh JSON5 configuration file; the flags above override it.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// User name to authenticate to a router with (the role: robot, authority, operator,
    /// supervisor, xr); needs --password-file.
    #[arg(long, requires = "password_file")]
    pub user: Option<String>,
    /// File whose first line is the password for --user (kept off the command line).
    #[arg(long, value_name = "FILE", requires = "user")]
    pub password_file: Option<PathBuf>,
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
        }
    }

    /// The zenoh configuration these flags describe.
    pub fn to_config(&self) -> Result<zenoh::Config, NetError> {
        let mut config = match &self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|e| NetError::Config(format!("{}: {e}", path.display())))?,
            None => zenoh::Config::default(),
        };
        let set = |c: &mut zenoh::Config, key: &str, value: String| {
            c.insert_json5(key, &value)
                .map_err(|e| NetError::Config(format!("{key} = {value}: {e}")))
        };
        if let Some(mode) = self.mode {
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
        Ok(config)
    }
}
