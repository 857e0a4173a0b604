//! `spirit export --ros2`: a spirit recording as a rosbag2 bag (MCAP storage) for ROS tools.

use std::path::PathBuf;

use anyhow::Context as _;
use spirit_core::record::export_ros2;

/// Arguments of `spirit export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The spirit MCAP recording.
    input: PathBuf,
    /// The bag folder to write (created; must not exist): `metadata.yaml` and `<name>_0.mcap`.
    out: PathBuf,
    /// Write a ROS 2 bag (rosbag2's MCAP storage: profile ros2, ros2msg schemas, cdr messages).
    /// The only format so far, and required so that the command says what it writes.
    #[arg(long)]
    ros2: bool,
    /// Topic names and frames as `spirit ros2` would publish them (defaults without it).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: &ExportArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.ros2,
        "say which format to write: --ros2 (the only one so far)"
    );
    let config = super::ros2::load_config(args.config.as_deref())?;
    let input =
        std::fs::read(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    anyhow::ensure!(
        !args.out.exists(),
        "{} exists: a bag is a new folder",
        args.out.display()
    );
    let name = args
        .out
        .file_name()
        .and_then(|n| n.to_str())
        .filter(|n| !n.is_empty())
        .context("the bag folder needs a UTF-8 name")?;
    let file_name = format!("{name}_0.mcap");
    let bag = export_ros2(&input, &config, &file_name)
        .with_context(|| format!("exporting {}", args.input.display()))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    std::fs::write(args.out.join(&file_name), &bag.mcap)?;
    std::fs::write(args.out.join("metadata.yaml"), &bag.metadata_yaml)?;
    if let Some(e) = &bag.input_error {
        eprintln!(
            "the recording ends early ({e}); everything before it was exported (`spirit recover` repairs the file)"
        );
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({"written": bag.written, "skipped": bag.skipped, "input_error": bag.input_error})
        );
    } else {
        for (topic, n) in &bag.written {
            println!("{topic}: {n}");
        }
        println!(
            "{} input messages without a ROS counterpart → {}",
            bag.skipped.values().sum::<u64>(),
            args.out.display()
        );
    }
    Ok(())
}
