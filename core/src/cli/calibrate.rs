//! `spirit calibrate`: β per mode from nominal validation views, written as JSON.

use std::path::PathBuf;

use anyhow::Context as _;
use spirit_core::runtime::{CalibrationParams, DEMO_VOXEL_M, DemoSetup, calibrate_beta};

use super::TwinSource;

/// Arguments of `spirit calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Validation views per mode.
    #[arg(long, default_value_t = 40)]
    views: usize,
    /// β = margin × the largest tr Σ of a correct validation estimate.
    #[arg(long, default_value_t = 1.5)]
    margin: f64,
    /// View sampling seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Write the calibration here (JSON, the format `spirit demo --beta` reads).
    #[arg(
        long,
        value_name = "FILE",
        default_value = "assets/authority/beta.json"
    )]
    out: PathBuf,
    #[command(flatten)]
    twin: TwinSource,
}

pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.margin.is_finite() && args.margin >= 1.0,
        "--margin must be a number ≥ 1, got {}",
        args.margin
    );
    anyhow::ensure!(args.views > 0, "--views must be at least 1");
    let setup = DemoSetup::new(args.twin.load()?, [1.0; 4])?;
    let mut estimator = setup.estimator()?;
    let params = CalibrationParams {
        views_per_mode: args.views,
        margin: args.margin,
        seed: args.seed,
        ..CalibrationParams::default()
    };
    let cal = calibrate_beta(
        &setup.twin,
        &setup.bvh,
        &setup.camera,
        &mut estimator,
        &params,
    )?;
    for m in &cal.modes {
        anyhow::ensure!(
            m.correct > 0,
            "no correct estimate among {} {} views: cannot set β",
            m.views,
            m.mode
        );
        eprintln!(
            "{:<12} β = {:.3e}  (correct {}/{}, tr Σ p50 {:.3e} max {:.3e}, voxel {DEMO_VOXEL_M} m)",
            m.mode.name(),
            m.beta,
            m.correct,
            m.views,
            m.metric_p50,
            m.metric_max
        );
    }
    if let Some(dir) = args.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(&args.out, serde_json::to_string_pretty(&cal)? + "\n")
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("{}", args.out.display());
    Ok(())
}
