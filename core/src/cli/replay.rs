//! `spirit replay`: a recording back onto zenoh.

use std::path::PathBuf;

use anyhow::Context as _;
use spirit_core::net::{NetArgs, Node};
use spirit_core::runtime::{ReplayOptions, replay};

/// Arguments of `spirit replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// The MCAP recording.
    input: PathBuf,
    /// Speed: 1 real time, 4 four times faster, 0 as fast as possible (else 0.001–1000).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Publish under `spirit/<robot>/…` (whatever robot the file was recorded from).
    #[arg(long, default_value = "replay")]
    robot: String,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    net: NetArgs,
}

pub fn run(args: &ReplayArgs) -> anyhow::Result<()> {
    let bytes =
        std::fs::read(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    let node = Node::open(&args.net, &args.robot, "replay")?;
    let stats = replay(&node, &bytes, ReplayOptions { speed: args.speed })
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.input.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&stats)?);
    } else {
        println!(
            "replayed {} messages ({:.1} s recorded in {:.1} s) as spirit/{}/…",
            stats.messages, stats.recorded_span_s, stats.wall_s, args.robot
        );
        if stats.gaps_shortened > 0 {
            println!(
                "{} silences longer than {} s were shortened to it",
                stats.gaps_shortened,
                spirit_core::runtime::MAX_REPLAY_GAP_SECS
            );
        }
        if let Some(t) = &stats.truncated {
            println!("the file ends early ({t}); run `spirit recover` to repair it");
        }
    }
    Ok(())
}
