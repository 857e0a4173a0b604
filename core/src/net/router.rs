//! [`open_router`]: a zenoh router (the zenoh crate in router mode) for deployments — the one
//! place identities are authenticated and the ACL is enforced (DESIGN §4).

use std::path::Path;

use zenoh::Wait;

use super::NetError;

/// Loads a router configuration, checks that it is one (mode `router`) and that access control
/// is on, applies `listen` overrides, and opens the router.
pub fn open_router(config_path: &Path, listen: &[String]) -> Result<zenoh::Session, NetError> {
    let name = config_path.display();
    let mut config = zenoh::Config::from_file(config_path)
        .map_err(|e| NetError::Config(format!("{name}: {e}")))?;
    let mode = config.get_json("mode").unwrap_or_default();
    if mode.trim_matches('"') != "router" {
        return Err(NetError::Config(format!(
            "{name}: mode is {mode}, expected \"router\""
        )));
    }
    let acl = config
        .get_json("access_control/enabled")
        .unwrap_or_default();
    if acl != "true" {
        return Err(NetError::Config(format!(
            "{name}: access_control.enabled is {acl}; spirit's router refuses to run without its ACL"
        )));
    }
    if !listen.is_empty() {
        let endpoints = serde_json::to_string(listen).unwrap_or_else(|_| "[]".into());
        config
            .insert_json5("listen/endpoints", &endpoints)
            .map_err(|e| NetError::Config(format!("listen {endpoints}: {e}")))?;
    }
    Ok(zenoh::open(config).wait()?)
}
