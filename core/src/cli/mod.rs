//! Argument definitions and dispatch.

mod ablation;
mod ablation_plot;
mod calibrate;
mod certs;
mod dataset;
mod demo;
mod eval;
mod export;
mod matrix_file;
mod models;
mod node;
mod record;
mod recover;
mod register;
mod replay;
mod report;
mod report_html;
mod report_plot;
mod ros2;
mod router;
pub mod settings;
mod train;
mod twin;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// spirit: perception for perceptive shared autonomy (registration, twin, evaluation).
#[derive(Debug, Parser)]
#[command(name = "spirit", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Digital twin: export meshes, sample viewpoints, render sensor clouds.
    #[command(subcommand)]
    Twin(twin::TwinCommand),
    /// Register a source cloud to a target cloud (PLY files).
    Register(register::RegisterArgs),
    /// Evaluate methods on twin views.
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Repair a truncated MCAP recording.
    Recover(recover::RecoverArgs),
    /// Write the learned registration's data: views, synthetic clouds, ground truth per mode.
    Dataset(dataset::DatasetArgs),
    /// Train the learned regressor's experts (one per mode) with their NTK GP.
    Train(train::TrainArgs),
    /// Calibrate β (the uncertainty threshold) per task mode on nominal views.
    Calibrate(calibrate::CalibrateArgs),
    /// Run the whole simulated system: robot, sensor, operator, perception, authority.
    Demo(demo::DemoArgs),
    /// The simulated robot and its depth sensor, as a zenoh node.
    Sim(node::NodeArgs),
    /// The simulated haptic device with its scripted operator, as a zenoh node.
    Haptic(node::NodeArgs),
    /// Perception (points + task mode in, estimate out), as a zenoh node.
    Perceive(node::NodeArgs),
    /// The 1 kHz authority loop (estimate, robot, haptic, pedal in; wrench, α out), as a zenoh node.
    Authority(node::NodeArgs),
    /// Record every topic of a robot to MCAP.
    Record(record::RecordArgs),
    /// Show a robot's estimate, authority state and wrenches to a ROS 2 graph (rmw_zenoh).
    Ros2(ros2::Ros2Args),
    /// Convert a recording for other tools (`--ros2`: a rosbag2 bag).
    Export(export::ExportArgs),
    /// Publish a recording back onto zenoh.
    Replay(replay::ReplayArgs),
    /// A session report from recordings: one HTML page (α, tr Σ against β, detections, forces,
    /// tasks, pedal, link gaps), `--json` for the figures.
    Report(report::ReportArgs),
    /// Run the deployment zenoh router (user/password or mTLS identities, default-deny ACL).
    Router(router::RouterArgs),
    /// Make a deployment's CA, router and client certificates (mutual TLS).
    Certs(certs::CertsArgs),
}

/// Where the twin comes from: the built-in mock-up, or a directory written by `twin export`.
#[derive(Debug, Clone, clap::Args)]
pub struct TwinSource {
    /// Load the twin from this directory (meshes + twin.json) instead of the built-in mock-up.
    #[arg(long, value_name = "DIR")]
    twin: Option<PathBuf>,
}

impl TwinSource {
    fn load(&self) -> anyhow::Result<spirit_core::twin::DigitalTwin> {
        use anyhow::Context as _;
        match &self.twin {
            Some(dir) => spirit_core::twin::mesh_io::load_twin(dir)
                .with_context(|| format!("loading twin from {}", dir.display())),
            None => Ok(spirit_core::twin::DigitalTwin::mockup()?),
        }
    }
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Twin(c) => twin::run(c),
        Command::Register(a) => register::run(&a),
        Command::Eval(c) => eval::run(c),
        Command::Recover(a) => recover::run(&a),
        Command::Calibrate(a) => calibrate::run(&a),
        Command::Dataset(a) => dataset::run(&a),
        Command::Train(a) => train::run(&a),
        Command::Demo(a) => demo::run(&a),
        Command::Router(a) => router::run(&a),
        Command::Certs(a) => certs::run(&a),
        Command::Record(a) => record::run(&a),
        Command::Ros2(a) => ros2::run(&a),
        Command::Export(a) => export::run(&a),
        Command::Sim(a) => node::run(node::Role::Sim, &a),
        Command::Haptic(a) => node::run(node::Role::Haptic, &a),
        Command::Perceive(a) => node::run(node::Role::Perceive, &a),
        Command::Authority(a) => node::run(node::Role::Authority, &a),
        Command::Replay(a) => replay::run(&a),
        Command::Report(a) => report::run(&a),
    }
}

/// The progress bar every long command shows: `<unit> pos/len [elapsed < ETA] message`.
pub fn progress_bar(len: u64, unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{spinner}} {unit} {{pos}}/{{len}} [{{elapsed_precise}} < {{eta_precise}}] {{msg}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// A 4×4 pose as 16 numbers, row-major (the JSON form every command prints).
pub fn row_major(pose: &nalgebra::Isometry3<f64>) -> [f64; 16] {
    let m = pose.to_homogeneous();
    std::array::from_fn(|i| m[(i / 4, i % 4)])
}
