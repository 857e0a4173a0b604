//! `spirit report RUN.mcap [MORE.mcap …] [--out DIR] [--json]`: reads each recording once,
//! streaming (`record::read_records`: one chunk in memory at a time, whatever the file's size),
//! into `report::SessionReport`, and writes one self-contained HTML page (`DIR/index.html`, the
//! figures inside as data: URIs) with the same PNGs beside it; `--json` prints the figures.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use spirit_core::record::{feed_report, read_records};
use spirit_core::report::{ReportBuilder, SessionReport};

use super::report_html::page;
use super::report_plot::timeline_png;

/// `spirit report` flags.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// The recordings (MCAP, as `spirit record` / `spirit demo --record` write them); more than
    /// one adds a table comparing them.
    #[arg(required = true, value_name = "RUN.mcap")]
    recordings: Vec<PathBuf>,
    /// Where the page and its PNGs go (created); default: `<first recording>-report` beside it.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Also print the figures as JSON on stdout (one object per recording, in an array when
    /// there are several).
    #[arg(long)]
    json: bool,
}

/// Reads `path` into a report: a file that cannot be opened is an error; one cut short or with
/// bad messages is reported on, its problems named in the report.
pub fn read_report(path: &Path) -> anyhow::Result<SessionReport> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut builder = ReportBuilder::new(&path.display().to_string());
    for record in read_records(BufReader::with_capacity(1 << 20, file), false) {
        feed_report(&mut builder, &record);
    }
    Ok(builder.finish())
}

/// Runs `spirit report`.
pub fn run(args: &ReportArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut reports = Vec::new();
    for path in &args.recordings {
        let report = read_report(path)?;
        eprintln!(
            "{}: {} messages, {:.1} s of session, read in {:.2} s{}",
            path.display(),
            report.messages,
            report.duration_s,
            started.elapsed().as_secs_f64(),
            if report.problems.is_empty() {
                String::new()
            } else {
                format!("; {} problem(s) named in the report", report.problems.len())
            }
        );
        reports.push(report);
    }
    let out = args.out.clone().unwrap_or_else(|| {
        let first = &args.recordings[0];
        let stem = first.file_stem().unwrap_or_default().to_string_lossy();
        first.with_file_name(format!("{stem}-report"))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut figures = Vec::new();
    for (i, report) in reports.iter().enumerate() {
        let png = timeline_png(report)?;
        let name = if reports.len() == 1 {
            "timeline.png".to_string()
        } else {
            format!("timeline-{}.png", i + 1)
        };
        let path = out.join(&name);
        std::fs::write(&path, &png).with_context(|| format!("writing {}", path.display()))?;
        figures.push((name, png));
    }
    let html = page(&reports, &figures);
    let index = out.join("index.html");
    std::fs::write(&index, html).with_context(|| format!("writing {}", index.display()))?;
    eprintln!(
        "wrote {} ({} recording(s)) in {:.2} s",
        index.display(),
        reports.len(),
        started.elapsed().as_secs_f64()
    );
    if args.json {
        let text = if reports.len() == 1 {
            serde_json::to_string_pretty(&reports[0])
        } else {
            serde_json::to_string_pretty(&reports)
        }
        .context("writing the figures as JSON")?;
        println!("{text}");
    }
    Ok(())
}
