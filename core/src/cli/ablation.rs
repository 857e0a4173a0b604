//! `spirit eval ablation`: the paper's Fig. 4 on this machine.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context as _;
use spirit_core::eval::ablation::{AblationParams, AblationRecord, ModeSetup, run_mode, summarize};
use spirit_core::eval::registration::TWIN_DENSITY_PER_M2;
use spirit_core::learned::input::prepare_target;
use spirit_core::registration::CloudRole;
use spirit_core::registration::pipeline::{PipelineParams, PreparedCloud, StageTimings};
use spirit_core::twin::{OodParams, TaskMode};

use super::TwinSource;
use super::models::read_expert;
use super::train::read_dataset;

#[derive(Debug, clap::Args)]
pub struct AblationArgs {
    /// Dataset folder written by `spirit dataset`.
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Folder of `<mode>.safetensors` experts.
    #[arg(long, value_name = "DIR", default_value = "assets/models")]
    models: PathBuf,
    /// One mode only (default: all four).
    #[arg(long, value_enum)]
    mode: Option<TaskMode>,
    /// Test views per mode, evenly spaced over the test split (each also run OOD-corrupted);
    /// the default is the whole test split of a default dataset.
    #[arg(long, default_value_t = 240)]
    test_views: usize,
    /// Calibration views per mode for the deterministic methods' fixed Σ.
    #[arg(long, default_value_t = 40)]
    calibration_views: usize,
    /// Seed of the OOD corruption.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object (parameters and summaries) instead of the markdown table.
    #[arg(long)]
    json: bool,
    /// Write every record, one JSON object per line (method, split, mode, error, covariance).
    #[arg(long, value_name = "FILE")]
    dump: Option<PathBuf>,
    /// Render paper Fig. 4 (MSE, NLL, AUROC per method, ID and OOD) to this PNG.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    twin: TwinSource,
}

pub fn run(args: &AblationArgs) -> anyhow::Result<()> {
    let twin = args.twin.load()?;
    let bvh = twin.bvh()?;
    let modes = args
        .mode
        .map_or_else(|| TaskMode::ALL.to_vec(), |m| vec![m]);
    let params = AblationParams {
        test_views: args.test_views,
        calibration_views: args.calibration_views,
        ood: OodParams::default(),
        seed: args.seed,
        inlier: spirit_core::learned::inlier::InlierParams::default(),
    };
    // Per mode: the test views twice, four classical calibrations, the inlier head, the GR and
    // RT+ICP calibration, the evidential head.
    let bar = super::progress_bar((modes.len() * (2 * args.test_views + 7)) as u64, "views");
    let mut records: Vec<AblationRecord> = Vec::new();
    let mut global: Option<(f64, PreparedCloud)> = None;
    for mode in modes {
        let data = read_dataset(&args.data, mode)?;
        let expert = read_expert(&args.models, mode)?;
        // The paper's RP/RG baselines are Open3D's RANSAC: its hypotheses alone.
        let pipeline = PipelineParams {
            consistency: None,
            ..PipelineParams::for_voxel(expert.input.voxel_m)
        };
        bar.set_message(format!("{mode}: preparing targets"));
        // The whole twin is prepared once per voxel size (every committed expert shares one).
        let global_target = match global.take() {
            Some((v, g)) if v.to_bits() == expert.input.voxel_m.to_bits() => g,
            _ => {
                let dense = twin.sample_cloud(TWIN_DENSITY_PER_M2, 1);
                let mut t = StageTimings::default();
                PreparedCloud::prepare(
                    &dense,
                    CloudRole::Target,
                    &pipeline,
                    &nalgebra::Point3::origin(),
                    true,
                    &mut t,
                )
                .context("preparing the whole twin")?
            }
        };
        let partition = prepare_target(&twin.partition_cloud(mode, &bvh)?, &expert.input)?;
        let setup = ModeSetup {
            data: &data,
            expert: &expert,
            partition: &partition,
            global: &global_target,
            world_from_partition: twin.partition(mode).world_from_partition,
        };
        bar.set_message(format!("{mode}"));
        records.extend(run_mode(&setup, &pipeline, &params, &mut || bar.inc(1)));
        global = Some((expert.input.voxel_m, global_target));
    }
    bar.finish_and_clear();
    if let Some(path) = &args.dump {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
        );
        for r in &records {
            serde_json::to_writer(&mut f, r)?;
            f.write_all(b"\n")?;
        }
        f.flush()?;
    }
    let summaries = summarize(&records);
    if let Some(path) = &args.plot {
        super::ablation_plot::write_plot(path, &summaries)?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({ "params": params, "summaries": summaries })
        );
        return Ok(());
    }
    println!(
        "{} test views per mode (ID, and the same views OOD-corrupted: {:.0} % of points, mean ≤ {} m, std ≤ {} m); MSE over views with an estimate",
        args.test_views,
        100.0 * params.ood.fraction,
        params.ood.max_mean_m,
        params.ood.max_std_m
    );
    println!(
        "| method | ID rot MSE (rad²) | ID trans MSE (m²) | ID NLL | OOD rot MSE | OOD trans MSE | OOD NLL | AUROC tr Σ | 1σ cov | 2σ cov | frames/s | failed |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for s in summaries {
        println!(
            "| {} | {:.2e} | {:.2e} | {:.2} | {:.2e} | {:.2e} | {:.2} | {:.3} | {:.2} | {:.2} | {:.1} | {} |",
            s.method,
            s.id_rotation_mse,
            s.id_translation_mse,
            s.id_nll,
            s.ood_rotation_mse,
            s.ood_translation_mse,
            s.ood_nll,
            s.auroc,
            s.id_coverage_1sigma,
            s.id_coverage_2sigma,
            s.fps,
            s.failures
        );
    }
    Ok(())
}
