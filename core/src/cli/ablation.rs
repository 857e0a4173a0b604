//! `spirit eval ablation`: the paper's Fig. 4 on this machine.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context as _;
use spirit_core::eval::ablation::{
    AblationParams, AblationRecord, AblationSummary, ModeSetup, run_mode, summarize,
};
use spirit_core::eval::registration::TWIN_DENSITY_PER_M2;
use spirit_core::learned::input::prepare_target;
use spirit_core::registration::CloudRole;
use spirit_core::registration::pipeline::{PipelineParams, PreparedCloud, StageTimings};
use spirit_core::twin::{OodParams, TaskMode};
use spirit_core::uncertainty::metrics::mean_with_ci95;

use super::TwinSource;
use super::models::read_expert;
use super::train::read_dataset;

#[derive(Debug, clap::Args)]
pub struct AblationArgs {
    /// Dataset folder written by `spirit dataset`. Give several (`--data A --data B`, e.g. one
    /// per dataset seed the experts never saw) to get each one's table and, per method, the
    /// mean over them with a 95 % Student-t confidence interval.
    #[arg(long, value_name = "DIR", required = true)]
    data: Vec<PathBuf>,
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
    /// Render paper Fig. 4 (MSE, NLL, AUROC per method, ID and OOD) to this PNG (of the first
    /// `--data`).
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// Only the methods that share the regressor's estimate (RT, RT+ICP, EL, CP, GP-homo, GP,
    /// GP+ICP): the uncertainty comparison, without the registration baselines (about 4× faster).
    #[arg(long)]
    uncertainty_only: bool,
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
        uncertainty_only: args.uncertainty_only,
    };
    // Per mode: the test views twice, four classical calibrations, the inlier head, the GR and
    // RT+ICP calibration, the evidential head.
    let bar = super::progress_bar(
        (args.data.len() * modes.len() * (2 * args.test_views + 7)) as u64,
        "views",
    );
    // Per dataset folder, its records.
    let mut per_data: Vec<Vec<AblationRecord>> = Vec::new();
    let mut global: Option<(f64, PreparedCloud)> = None;
    for dir in &args.data {
        let mut records: Vec<AblationRecord> = Vec::new();
        for &mode in &modes {
            let data = read_dataset(dir, mode)?;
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
            bar.set_message(format!("{}: {mode}", dir.display()));
            records.extend(run_mode(&setup, &pipeline, &params, &mut || bar.inc(1)));
            global = Some((expert.input.voxel_m, global_target));
        }
        per_data.push(records);
    }
    bar.finish_and_clear();
    if let Some(path) = &args.dump {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
        );
        for (dir, records) in args.data.iter().zip(&per_data) {
            for r in records {
                let mut v = serde_json::to_value(r)?;
                if args.data.len() > 1 {
                    v["data"] = serde_json::Value::from(dir.display().to_string());
                }
                serde_json::to_writer(&mut f, &v)?;
                f.write_all(b"\n")?;
            }
        }
        f.flush()?;
    }
    let tables: Vec<DataTable> = args
        .data
        .iter()
        .zip(&per_data)
        .map(|(dir, records)| DataTable::new(dir, records, &modes))
        .collect();
    if let (Some(path), Some(first)) = (&args.plot, tables.first()) {
        super::ablation_plot::write_plot(path, &first.summaries)?;
    }
    let held_out = (tables.len() > 1).then(|| held_out_rows(&tables));
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "params": params,
                "summaries": tables.first().map(|t| &t.summaries),
                "datasets": tables,
                "held_out": held_out,
            })
        );
        return Ok(());
    }
    for table in &tables {
        print_table(args, &params, table);
    }
    if let Some(rows) = held_out {
        print_held_out(&tables, &rows);
    }
    Ok(())
}

/// One dataset folder's table, and each method's AUROC per mode (the authority thresholds per
/// mode, so the per-mode figure is the operational one).
#[derive(Debug, serde::Serialize)]
struct DataTable {
    data: String,
    summaries: Vec<AblationSummary>,
    /// Per method (table order), the AUROC of each mode run.
    per_mode_auroc: Vec<(String, Vec<(TaskMode, f64)>)>,
}

impl DataTable {
    fn new(dir: &std::path::Path, records: &[AblationRecord], modes: &[TaskMode]) -> Self {
        let summaries = summarize(records);
        let by_mode: Vec<(TaskMode, Vec<AblationSummary>)> = modes
            .iter()
            .map(|&m| {
                let of_mode: Vec<AblationRecord> =
                    records.iter().filter(|r| r.mode == m).cloned().collect();
                (m, summarize(&of_mode))
            })
            .collect();
        let per_mode_auroc = summaries
            .iter()
            .map(|s| {
                let aurocs = by_mode
                    .iter()
                    .filter_map(|(m, rows)| {
                        Some((*m, rows.iter().find(|r| r.method == s.method)?.auroc))
                    })
                    .collect();
                (s.method.to_owned(), aurocs)
            })
            .collect();
        Self {
            data: dir.display().to_string(),
            summaries,
            per_mode_auroc,
        }
    }

    fn mean_mode_auroc(&self, method: &str) -> f64 {
        self.per_mode_auroc
            .iter()
            .find(|(m, _)| m == method)
            .map_or(f64::NAN, |(_, v)| {
                v.iter().map(|(_, a)| a).sum::<f64>() / v.len() as f64
            })
    }
}

/// One method over several dataset folders: each figure's mean and 95 % CI half-width.
#[derive(Debug, serde::Serialize)]
struct HeldOutRow {
    method: &'static str,
    auroc: Option<(f64, f64)>,
    auroc_per_mode_mean: Option<(f64, f64)>,
    id_nll: Option<(f64, f64)>,
    id_nll_median: Option<(f64, f64)>,
    ood_nll: Option<(f64, f64)>,
    ood_nll_median: Option<(f64, f64)>,
    id_coverage_1sigma: Option<(f64, f64)>,
}

fn held_out_rows(tables: &[DataTable]) -> Vec<HeldOutRow> {
    let Some(first) = tables.first() else {
        return Vec::new();
    };
    first
        .summaries
        .iter()
        .map(|s| {
            let rows: Vec<&AblationSummary> = tables
                .iter()
                .filter_map(|t| t.summaries.iter().find(|r| r.method == s.method))
                .collect();
            let ci = |f: &dyn Fn(&AblationSummary) -> f64| {
                mean_with_ci95(&rows.iter().map(|r| f(r)).collect::<Vec<_>>())
            };
            HeldOutRow {
                method: s.method,
                auroc: ci(&|r| r.auroc),
                auroc_per_mode_mean: mean_with_ci95(
                    &tables
                        .iter()
                        .map(|t| t.mean_mode_auroc(s.method))
                        .collect::<Vec<_>>(),
                ),
                id_nll: ci(&|r| r.id_nll),
                id_nll_median: ci(&|r| r.id_nll_median),
                ood_nll: ci(&|r| r.ood_nll),
                ood_nll_median: ci(&|r| r.ood_nll_median),
                id_coverage_1sigma: ci(&|r| r.id_coverage_1sigma),
            }
        })
        .collect()
}

fn print_table(args: &AblationArgs, params: &AblationParams, table: &DataTable) {
    println!(
        "{}: {} test views per mode (ID, and the same views OOD-corrupted: {:.0} % of points, mean ≤ {} m, std ≤ {} m); MSE over views with an estimate",
        table.data,
        args.test_views,
        100.0 * params.ood.fraction,
        params.ood.max_mean_m,
        params.ood.max_std_m
    );
    println!(
        "| method | ID rot MSE (rad²) | ID trans MSE (m²) | ID NLL | ID NLL median | OOD rot MSE | OOD trans MSE | OOD NLL | OOD NLL median | AUROC tr Σ | AUROC per mode | 1σ cov | 2σ cov | frames/s | failed |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|");
    for s in &table.summaries {
        let per_mode = table
            .per_mode_auroc
            .iter()
            .find(|(m, _)| m == s.method)
            .map(|(_, v)| {
                v.iter()
                    .map(|(_, a)| format!("{a:.3}"))
                    .collect::<Vec<_>>()
                    .join(" / ")
            })
            .unwrap_or_default();
        println!(
            "| {} | {:.2e} | {:.2e} | {:.2} | {:.2} | {:.2e} | {:.2e} | {:.2} | {:.2} | {:.3} | {per_mode} | {:.2} | {:.2} | {:.1} | {} |",
            s.method,
            s.id_rotation_mse,
            s.id_translation_mse,
            s.id_nll,
            s.id_nll_median,
            s.ood_rotation_mse,
            s.ood_translation_mse,
            s.ood_nll,
            s.ood_nll_median,
            s.auroc,
            s.id_coverage_1sigma,
            s.id_coverage_2sigma,
            s.fps,
            s.failures
        );
    }
    println!();
}

fn print_held_out(tables: &[DataTable], rows: &[HeldOutRow]) {
    println!(
        "Over the {} dataset folders: mean ± the 95 % Student-t half-width",
        tables.len()
    );
    println!(
        "| method | AUROC tr Σ | AUROC per mode (mean of modes) | ID NLL | ID NLL median | OOD NLL | OOD NLL median | ID 1σ cov |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    let f = |v: Option<(f64, f64)>, digits: usize| {
        v.map_or_else(
            || "—".to_owned(),
            |(m, h)| format!("{m:.digits$} ± {h:.digits$}"),
        )
    };
    for r in rows {
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            r.method,
            f(r.auroc, 3),
            f(r.auroc_per_mode_mean, 3),
            f(r.id_nll, 2),
            f(r.id_nll_median, 2),
            f(r.ood_nll, 2),
            f(r.ood_nll_median, 2),
            f(r.id_coverage_1sigma, 2)
        );
    }
}
