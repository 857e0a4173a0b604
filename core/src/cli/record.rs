//! `spirit record`: every topic of a robot to MCAP.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use spirit_core::net::{NetArgs, Node};
use spirit_core::record::RecorderOptions;
use spirit_core::runtime::RecorderNode;

/// Arguments of `spirit record`.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    /// Output MCAP file.
    #[arg(long, value_name = "FILE.mcap")]
    out: PathBuf,
    /// Robot name in the key expressions `spirit/<robot>/…` (the demo's is `demo`).
    #[arg(long, default_value = "demo")]
    robot: String,
    /// Stop after this many seconds (default: until killed; the file is flushed every second,
    /// and `spirit recover` completes a file cut short).
    #[arg(long)]
    duration: Option<f64>,
    /// Flush interval (ms): the most a crash loses.
    #[arg(long, default_value_t = 1000)]
    flush_ms: u64,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    net: NetArgs,
}

pub fn run(args: &RecordArgs) -> anyhow::Result<()> {
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds, got {d}"
        );
    }
    anyhow::ensure!(args.flush_ms > 0, "--flush-ms must be at least 1");
    let node = Node::open(&args.net, &args.robot, "recorder")?;
    let options = RecorderOptions {
        flush_interval_ns: i64::try_from(args.flush_ms).unwrap_or(i64::MAX / 1_000_000) * 1_000_000,
        ..RecorderOptions::default()
    };
    let recorder = RecorderNode::start(&node, &args.out, options)?;
    eprintln!(
        "recording spirit/{}/** to {}",
        args.robot,
        args.out.display()
    );
    let started = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(200));
        if args
            .duration
            .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
        {
            break;
        }
    }
    let stats = recorder.stop()?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&stats)?);
    } else {
        println!(
            "{} messages, {:.1} MB payload, {} dropped, {} skipped (unknown schema) → {}",
            stats.messages,
            stats.bytes as f64 / 1e6,
            stats.dropped_queue_full,
            stats.skipped_unknown_schema.values().sum::<u64>(),
            stats.path.display()
        );
    }
    Ok(())
}
