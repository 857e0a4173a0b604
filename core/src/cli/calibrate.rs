//! `spirit calibrate`: β per mode from nominal validation views, written as JSON.

use std::path::PathBuf;

use anyhow::Context as _;
use spirit_core::eval::{CalibrationParams, calibrate_beta};
use spirit_core::runtime::{DEMO_VOXEL_M, DemoSetup};

use super::TwinSource;

/// Arguments of `spirit calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Validation views per mode.
    #[arg(long, default_value_t = 40)]
    views: usize,
    /// β = margin × the largest tr Σ of a correct validation estimate (classical; default 1.5),
    /// or × the `--quantile` of the validation tr Σ (learned; default 1).
    #[arg(long)]
    margin: Option<f64>,
    /// Calibrate the learned experts in this folder instead (β stored in each expert file and
    /// in `DIR/calibration.json`); needs `--data`.
    #[arg(long, value_name = "DIR", requires = "data")]
    models: Option<PathBuf>,
    /// The `spirit dataset` folder whose validation views set β and whose test views score it.
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
    /// Learned: the quantile of the validation tr Σ (1: the largest, the paper's upper bound;
    /// 0.95 trades ≈ 5 % false teleoperation for catching most corrupted views, BENCHMARKS.md).
    #[arg(long, default_value_t = 0.95)]
    quantile: f64,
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
    if let (Some(models), Some(data)) = (&args.models, &args.data) {
        return run_learned(args, models, data);
    }
    let margin = args.margin.unwrap_or(1.5);
    anyhow::ensure!(
        margin.is_finite() && margin >= 1.0,
        "--margin must be a number ≥ 1, got {margin}"
    );
    anyhow::ensure!(args.views > 0, "--views must be at least 1");
    let setup = DemoSetup::new(args.twin.load()?, [1.0; 4])?;
    let mut estimator = setup.estimator()?;
    let params = CalibrationParams {
        views_per_mode: args.views,
        margin,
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

fn run_learned(
    args: &CalibrateArgs,
    models: &std::path::Path,
    data: &std::path::Path,
) -> anyhow::Result<()> {
    use spirit_core::eval::learned_beta::{BetaParams, calibrate_expert, calibrate_icp};
    use spirit_core::learned::input::prepare_target;
    use spirit_core::learned::model_file;
    use spirit_core::twin::TaskMode;

    let margin = args.margin.unwrap_or(1.0);
    anyhow::ensure!(
        margin.is_finite() && margin > 0.0,
        "--margin must be positive, got {margin}"
    );
    anyhow::ensure!(
        args.quantile > 0.0 && args.quantile <= 1.0,
        "--quantile must be in (0, 1], got {}",
        args.quantile
    );
    let twin = args.twin.load()?;
    let bvh = twin.bvh()?;
    let params = BetaParams {
        quantile: args.quantile,
        margin,
        seed: args.seed,
        ..BetaParams::default()
    };
    let mut out = Vec::new();
    let mut out_icp = Vec::new();
    for mode in TaskMode::ALL {
        let mut expert = super::models::read_expert(models, mode)?;
        let dataset = super::train::read_dataset(data, mode)?;
        let target = prepare_target(&twin.partition_cloud(mode, &bvh)?, &expert.input)?;
        let b = calibrate_expert(&expert, &dataset, &target, &params)
            .with_context(|| format!("calibrating {mode}"))?;
        eprintln!(
            "{:<12} β = {:.3e}  ({} validation views; ID test false-teleop {:.1} %, OOD detected {:.1} %)",
            mode.name(),
            b.beta,
            b.validation_views,
            100.0 * b.false_teleop_rate,
            100.0 * b.ood_detection_rate
        );
        let (icp, refined) = calibrate_icp(&expert, &dataset, &target, &params)
            .with_context(|| format!("calibrating {mode}'s ICP-refined estimate"))?;
        eprintln!(
            "{:<12} with ICP refinement: Σ = {:.0e} Σ_GP + {:.0e} Σ_ICP, β = {:.3e}  (false-teleop {:.1} %, OOD detected {:.1} %)",
            "",
            icp.gp_scale,
            icp.icp_scale,
            icp.beta,
            100.0 * refined.false_teleop_rate,
            100.0 * refined.ood_detection_rate
        );
        expert.beta = Some(b.beta);
        expert.icp = Some(icp);
        let path = models.join(format!("{mode}.safetensors"));
        std::fs::write(&path, model_file::encode(&expert)?)
            .with_context(|| format!("writing {}", path.display()))?;
        out.push(b);
        out_icp.push(serde_json::json!({ "combination": icp, "beta": refined }));
    }
    let path = models.join("calibration.json");
    let json = serde_json::json!({
        "version": 2,
        "method": "rt+gp",
        "params": params,
        "modes": out,
        "icp_refined": { "method": "rt+icp+gp", "modes": out_icp },
    });
    std::fs::write(&path, serde_json::to_string_pretty(&json)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    println!("{}", path.display());
    Ok(())
}
