//! `spirit router`: the deployment router (authentication + a default-deny ACL generated per
//! robot).

use std::path::PathBuf;
use std::time::Duration;

use spirit_core::net::{AccessControl, Identify, Identity};

/// Arguments of `spirit router`.
#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// Router configuration (JSON5), e.g. config/zenoh/router.json5: listen endpoints and the
    /// credentials; its ACL is generated from --robot and --bind.
    #[arg(long, value_name = "FILE", required_unless_present = "print_acl")]
    config: Option<PathBuf>,
    /// Listen here instead of the file's endpoints (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// A robot of this deployment (repeatable): its identities robot-NAME, authority-NAME and
    /// operator-NAME may act on spirit/NAME/… only.
    #[arg(long = "robot", value_name = "NAME", default_value = "demo")]
    robots: Vec<String>,
    /// A further identity, USER=ROLE[:ROBOT,…] (repeatable), e.g. alice=operator:r1,r2;
    /// replaces a default identity of the same name. Roles: robot, authority, operator,
    /// supervisor, xr (the last two watch every robot unless given some).
    #[arg(long = "bind", value_name = "USER=ROLE[:ROBOT,…]", value_parser = Identity::parse)]
    binds: Vec<Identity>,
    /// Print the generated access_control section (JSON, for zenoh's config) and exit.
    #[arg(long)]
    print_acl: bool,
    /// With --print-acl: subjects by client-certificate common name (an mTLS router) instead
    /// of user name.
    #[arg(long = "certificates", requires = "print_acl")]
    print_acl_for_certificates: bool,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    duration: Option<f64>,
}

pub fn run(args: &RouterArgs) -> anyhow::Result<()> {
    let acl = AccessControl::for_robots(&args.robots, &args.binds).map_err(anyhow::Error::msg)?;
    if args.print_acl {
        let identify = if args.print_acl_for_certificates {
            Identify::Certificate
        } else {
            Identify::Password
        };
        println!("{}", serde_json::to_string_pretty(&acl.to_json(identify))?);
        return Ok(());
    }
    if let Some(s) = args.duration
        && !(s.is_finite() && s >= 0.0)
    {
        anyhow::bail!("--duration must be a non-negative number of seconds, got {s}");
    }
    let Some(config) = &args.config else {
        anyhow::bail!("--config FILE is required to run the router");
    };
    let (session, identify) = spirit_core::net::open_router(config, &args.listen, &acl)?;
    let users = acl
        .identities()
        .iter()
        .map(|i| i.user.as_str())
        .collect::<Vec<_>>()
        .join(", ");
    eprintln!(
        "spirit router {} running with {} (ACL default deny; identities by {}: {users})",
        session.zid(),
        config.display(),
        match identify {
            Identify::Password => "user name",
            Identify::Certificate => "client certificate (mTLS)",
        }
    );
    match args.duration {
        Some(s) => std::thread::sleep(Duration::from_secs_f64(s)),
        None => loop {
            std::thread::park();
        },
    }
    drop(session);
    Ok(())
}
