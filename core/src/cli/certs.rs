//! `spirit certs`: a deployment's CA, the router's TLS certificate and one client certificate per
//! identity, for `spirit router` over mutual TLS (`config/zenoh/router-tls.json5`).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use spirit_core::net::{AccessControl, Certificates, Identity, IssuedCert};

/// Arguments of `spirit certs`.
#[derive(Debug, clap::Args)]
pub struct CertsArgs {
    /// Directory to write into (created; existing certificates there are never overwritten).
    #[arg(long, value_name = "DIR", default_value = "config/zenoh/tls")]
    out: PathBuf,
    /// A name or address clients reach the router by (repeatable).
    #[arg(long = "host", value_name = "NAME", default_values = ["localhost", "127.0.0.1"])]
    hosts: Vec<String>,
    /// A robot of the deployment (repeatable): certificates for robot-NAME, authority-NAME and
    /// operator-NAME (supervisor and xr always).
    #[arg(long = "robot", value_name = "NAME", default_value = "demo")]
    robots: Vec<String>,
    /// A further identity, as for `spirit router --bind`.
    #[arg(long = "bind", value_name = "USER=ROLE[:ROBOT,…]", value_parser = Identity::parse)]
    binds: Vec<Identity>,
}

pub fn run(args: &CertsArgs) -> anyhow::Result<()> {
    let acl = AccessControl::for_robots(&args.robots, &args.binds).map_err(anyhow::Error::msg)?;
    let users: Vec<String> = acl.identities().iter().map(|i| i.user.clone()).collect();
    let certs = Certificates::issue(&args.hosts, &users).map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let all: Vec<&IssuedCert> = [&certs.ca, &certs.router]
        .into_iter()
        .chain(&certs.clients)
        .collect();
    // Nothing is written if any file exists: a half-replaced deployment trusts nobody.
    for c in &all {
        for ext in ["pem", "key"] {
            let path = args.out.join(format!("{}.{ext}", c.name));
            anyhow::ensure!(
                !path.exists(),
                "{} exists; remove the old certificates first (they would stop matching)",
                path.display()
            );
        }
    }
    for c in &all {
        write(
            &args.out.join(format!("{}.pem", c.name)),
            &c.cert_pem,
            false,
        )?;
        write(&args.out.join(format!("{}.key", c.name)), &c.key_pem, true)?;
    }
    println!(
        "wrote {} (CA), router.pem for {}, and client certificates for {} into {}; give each \
         process its NAME.pem/NAME.key and ca.pem, keep ca.key offline",
        args.out.join("ca.pem").display(),
        args.hosts.join(", "),
        users.join(", "),
        args.out.display()
    );
    Ok(())
}

fn write(path: &Path, text: &str, secret: bool) -> anyhow::Result<()> {
    use std::io::Write as _;
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    if secret {
        use std::os::unix::fs::OpenOptionsExt as _;
        options.mode(0o600);
    }
    #[cfg(not(unix))]
    let _ = secret;
    let mut f = options
        .open(path)
        .with_context(|| format!("creating {}", path.display()))?;
    f.write_all(text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}
