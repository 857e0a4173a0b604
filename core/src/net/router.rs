//! [`open_router`]: a zenoh router (the zenoh crate in router mode) for deployments — the one
//! place identities are authenticated and the ACL is enforced (DESIGN §4). The ACL is generated
//! per robot ([`AccessControl`]), never hand-written in the file.

use std::path::Path;

use zenoh::Wait;

use super::NetError;
use super::acl::{AccessControl, Identify};

/// Loads a router configuration, checks that it is one (mode `router`) and holds no ACL rules
/// of its own, installs `acl` (default deny; identities by client certificate when the file
/// turns on mTLS, by user name otherwise), applies `listen` overrides, and opens the router.
/// Returns the session and how identities are told apart.
pub fn open_router(
    config_path: &Path,
    listen: &[String],
    acl: &AccessControl,
) -> Result<(zenoh::Session, Identify), NetError> {
    let name = config_path.display();
    let mut config = zenoh::Config::from_file(config_path)
        .map_err(|e| NetError::Config(format!("{name}: {e}")))?;
    let mode = config.get_json("mode").unwrap_or_default();
    if mode.trim_matches('"') != "router" {
        return Err(NetError::Config(format!(
            "{name}: mode is {mode}, expected \"router\""
        )));
    }
    // One source of truth for who may publish what: a rule in the file beside the generated
    // ones would widen them unseen.
    let rules = config.get_json("access_control/rules").unwrap_or_default();
    if !matches!(rules.trim(), "" | "[]" | "null") {
        return Err(NetError::Config(format!(
            "{name}: access_control has rules of its own; spirit's router generates them per \
             robot (--robot, --bind; --print-acl shows them): remove the file's access_control"
        )));
    }
    let mtls = config
        .get_json("transport/link/tls/enable_mtls")
        .unwrap_or_default();
    let identify = if mtls.trim() == "true" {
        Identify::Certificate
    } else {
        Identify::Password
    };
    config
        .insert_json5("access_control", &acl.to_json(identify).to_string())
        .map_err(|e| NetError::Config(format!("{name}: generated access_control: {e}")))?;
    if !listen.is_empty() {
        let endpoints = serde_json::to_string(listen).unwrap_or_else(|_| "[]".into());
        config
            .insert_json5("listen/endpoints", &endpoints)
            .map_err(|e| NetError::Config(format!("listen {endpoints}: {e}")))?;
    }
    Ok((zenoh::open(config).wait()?, identify))
}
