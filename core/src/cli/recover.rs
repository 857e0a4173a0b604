//! `spirit recover`.

use std::path::PathBuf;

use anyhow::Context as _;
use spirit_core::record::recover;

/// Rewrite a truncated MCAP recording (after a crash or `kill -9`) into a complete file holding
/// every message of its intact prefix.
#[derive(Debug, clap::Args)]
pub struct RecoverArgs {
    /// The damaged recording.
    input: PathBuf,
    /// Where to write the repaired recording [default: INPUT with `.recovered.mcap`].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs `spirit recover`.
pub fn run(args: &RecoverArgs) -> anyhow::Result<()> {
    let bytes =
        std::fs::read(&args.input).with_context(|| format!("reading {}", args.input.display()))?;
    let (fixed, report) =
        recover(&bytes).with_context(|| format!("recovering {}", args.input.display()))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.input.with_extension("recovered.mcap"));
    if out == args.input {
        anyhow::bail!("--out {} would overwrite the input", out.display());
    }
    std::fs::write(&out, fixed).with_context(|| format!("writing {}", out.display()))?;
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "input": args.input,
                "output": out,
                "messages": report.messages,
                "channels": report.channels,
                "last_log_time_ns": report.last_log_time_ns,
                "stopped_by": report.stopped_by,
            })
        );
    } else {
        println!(
            "{}: {} messages on {} channels recovered into {}{}",
            args.input.display(),
            report.messages,
            report.channels,
            out.display(),
            report
                .stopped_by
                .map(|e| format!(" (input ended early: {e})"))
                .unwrap_or_default()
        );
    }
    Ok(())
}
