//! `spirit router`: the deployment router (authentication + default-deny ACL).

use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `spirit router`.
#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// Router configuration (JSON5), e.g. config/zenoh/router.json5.
    #[arg(long, value_name = "FILE")]
    config: PathBuf,
    /// Listen here instead of the file's endpoints (repeatable).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Stop after this many seconds (default: run until killed).
    #[arg(long)]
    duration: Option<f64>,
}

pub fn run(args: &RouterArgs) -> anyhow::Result<()> {
    let session = spirit_core::net::open_router(&args.config, &args.listen)?;
    eprintln!(
        "spirit router {} running with {} (ACL on, default deny)",
        session.zid(),
        args.config.display()
    );
    match args.duration {
        Some(s) if s.is_finite() && s >= 0.0 => std::thread::sleep(Duration::from_secs_f64(s)),
        Some(s) => anyhow::bail!("--duration must be a non-negative number of seconds, got {s}"),
        None => loop {
            std::thread::park();
        },
    }
    drop(session);
    Ok(())
}
