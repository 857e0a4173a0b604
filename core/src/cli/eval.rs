//! `spirit eval registration` (and the dispatch to `spirit eval ablation`).

use anyhow::Context as _;
use spirit_core::eval::registration::{EvalSetup, all_runs, evaluate_scene, summarize};
use spirit_core::registration::pipeline::PipelineParams;
use spirit_core::twin::OodParams;

use super::TwinSource;
use super::twin::CameraArgs;

#[derive(Debug, clap::Subcommand)]
pub enum EvalCommand {
    /// Every classical method, against the whole twin and against the mode's partition, on
    /// seeded test views: median/p90 time, median errors and success rate.
    Registration(RegistrationArgs),
    /// The paper's ablation (Fig. 4): RG, FG, RP, FP, RP+ICP-geo, RT, CP, GP-homo, GP on ID and
    /// OOD test views: rotation/translation MSE, NLL, AUROC of tr Σ, 1σ/2σ coverage, frames/s.
    Ablation(super::ablation::AblationArgs),
}

#[derive(Debug, clap::Args)]
pub struct RegistrationArgs {
    /// Number of scenes (modes in turn).
    #[arg(long, default_value_t = 40)]
    scenes: usize,
    /// Corrupt the source clouds (paper §V-A OOD protocol).
    #[arg(long)]
    ood: bool,
    /// Voxel size (m).
    #[arg(long, default_value_t = 0.05)]
    voxel: f64,
    /// ICP correspondence distance for the ICP-only methods, which start 10°/0.15 m off (m).
    #[arg(long, default_value_t = 0.3)]
    icp_distance: f64,
    /// RANSAC runner-up hypotheses refined by ICP in ransac+icp.
    #[arg(long, default_value_t = 4)]
    ransac_alternatives: usize,
    /// Disable FGR's cross-check of feature matches.
    #[arg(long)]
    fgr_no_crosscheck: bool,
    /// FGR's tuple test also accepts edges whose lengths agree to this many metres, and needs
    /// edges at least this long (m) [default: 1 × voxel; 0 is Open3D's ratio-only test].
    #[arg(long)]
    fgr_tuple_tolerance: Option<f64>,
    /// Seed for views, noise and sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object (summaries and every record) instead of a table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    twin: TwinSource,
}

pub fn run(cmd: EvalCommand) -> anyhow::Result<()> {
    match cmd {
        EvalCommand::Ablation(a) => super::ablation::run(&a),
        EvalCommand::Registration(a) => run_registration(a),
    }
}

fn run_registration(args: RegistrationArgs) -> anyhow::Result<()> {
    let RegistrationArgs {
        scenes,
        ood,
        voxel,
        icp_distance,
        ransac_alternatives,
        fgr_no_crosscheck,
        fgr_tuple_tolerance,
        seed,
        json,
        camera,
        twin,
    } = args;
    anyhow::ensure!(
        voxel.is_finite() && voxel > 0.0,
        "--voxel must be a positive number of metres, got {voxel}"
    );
    let mut params = PipelineParams::for_voxel(voxel);
    params.ransac.seed = seed;
    params.fgr.seed = seed;
    params.fgr.crosscheck = !fgr_no_crosscheck;
    if let Some(t) = fgr_tuple_tolerance {
        params.fgr.tuple_tolerance_m = t;
    }
    params.ransac.alternatives = ransac_alternatives;
    // The paper's baselines (RG, RP, FG, FP) are Open3D's methods: RANSAC's hypotheses alone.
    // FGR keeps spirit's tuple tolerance (Open3D's with `--fgr-tuple-tolerance 0`).
    params.consistency = None;
    let setup = EvalSetup::new(twin.load()?, params, camera.camera())
        .context("preparing the twin's reference clouds")?;
    let ood_params = ood.then(OodParams::default);
    let scene_list = setup.scenes(scenes, ood_params.as_ref(), seed)?;
    let runs = all_runs();
    let bar = super::progress_bar(scene_list.len() as u64, "scenes");
    let mut records = Vec::new();
    for (k, scene) in scene_list.iter().enumerate() {
        bar.set_message(format!("{} view {}", scene.mode, scene.view_index));
        records.extend(evaluate_scene(
            &setup,
            scene,
            &runs,
            icp_distance,
            seed.wrapping_add(k as u64),
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summaries = summarize(&records, &runs);
    if json {
        let out = serde_json::json!({
            "scenes": scenes,
            "ood": ood,
            "voxel_m": voxel,
            "seed": seed,
            "target_prepare_ms": setup.target_prepare_ms,
            "global_target_points": setup.global_target.cloud.len(),
            "summaries": summaries,
            "records": records,
        });
        println!("{out}");
        return Ok(());
    }
    println!(
        "{} scenes{}, voxel {voxel} m; success = rotation < 5° and translation < 0.1 m; time per frame excludes target preparation ({:.0} ms once)",
        scenes,
        if ood { " (OOD)" } else { "" },
        setup.target_prepare_ms
    );
    println!(
        "| method | success | median ms | p90 ms | median rot (deg) | median trans (m) | errors |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for s in summaries {
        println!(
            "| {} | {:.0} % | {:.1} | {:.1} | {:.2} | {:.3} | {} |",
            s.label,
            100.0 * s.success_rate,
            s.median_time_ms,
            s.p90_time_ms,
            s.median_rotation_deg,
            s.median_translation_m,
            s.errors
        );
    }
    Ok(())
}
