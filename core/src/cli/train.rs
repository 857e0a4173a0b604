//! `spirit train`: one expert per task mode from a `spirit dataset` folder, written as
//! `<mode>.safetensors` (format: `spirit_core::learned::model_file`).

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use spirit_core::dataset::{ModeDataset, format};
use spirit_core::learned::fit::{calibrate_on_dataset, fit_expert, refit_gp};
use spirit_core::learned::input::prepare_target;
use spirit_core::learned::model_file;
use spirit_core::learned::train::TrainParams;
use spirit_core::learned::{
    BayesianLayers, GpConfig, InducingSelection, InputParams, LayerWeights,
};
use spirit_core::twin::TaskMode;
use spirit_core::uncertainty::LogLinearParams;
use spirit_core::uncertainty::PosteriorForm;

use super::TwinSource;

#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Dataset folder written by `spirit dataset` (`<mode>.spds`).
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Output folder for `<mode>.safetensors` (default: assets/models).
    #[arg(long, value_name = "DIR", default_value = "assets/models")]
    out: PathBuf,
    /// Train this mode only.
    #[arg(long, value_enum, conflicts_with = "all")]
    mode: Option<TaskMode>,
    /// Train all four modes (the default when --mode is not given).
    #[arg(long)]
    all: bool,
    /// Passes over the training views.
    #[arg(long, default_value_t = TrainParams::default().epochs)]
    epochs: usize,
    /// Views per optimiser step.
    #[arg(long, default_value_t = TrainParams::default().batch_size)]
    batch_size: usize,
    /// Initial learning rate.
    #[arg(long, default_value_t = TrainParams::default().learning_rate)]
    learning_rate: f64,
    /// Seed of the initial weights and the batch order.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Correspondences per view fed to the network.
    #[arg(long, default_value_t = InputParams::default().correspondences)]
    correspondences: usize,
    /// Voxel size of the features (m).
    #[arg(long, default_value_t = InputParams::default().voxel_m)]
    voxel: f64,
    /// Bayesian layers of the NTK GP.
    #[arg(long, value_enum, default_value_t = GpConfig::default().layers)]
    bayesian_layers: BayesianLayers,
    /// Prior variance σ₀² of the Bayesian parameters (default: chosen per output on the
    /// validation views from 1e-3 … 1e2).
    #[arg(long)]
    prior_variance: Option<f64>,
    /// Sparse GP: condition on this many inducing training views (DTC, O(M²) per frame)
    /// instead of all of them.
    #[arg(long, value_name = "M")]
    inducing: Option<usize>,
    /// How the inducing views are chosen: greedy variance selection (pivoted Cholesky of the
    /// kernel) or every (N/M)-th view.
    #[arg(long, value_enum, default_value = "greedy")]
    inducing_selection: InducingSelection,
    /// Keep the networks of the experts in this folder and fit only their GP and calibration
    /// again (with the GP flags given here) on `--data` — which must be the dataset they were
    /// trained on. Minutes instead of the networks' training; run `spirit calibrate` after. The
    /// network and input flags (`--epochs`, `--voxel`, `--correspondences`, …) are then unused:
    /// the experts keep their own.
    #[arg(long, value_name = "DIR")]
    refit_gp: Option<PathBuf>,
    /// Prior variances of H1's and H2's parameters relative to H3's, `λ1,λ2` (default: chosen
    /// per mode from 1e-2 … 1e2 by failure-detection AUROC on the validation views).
    #[arg(long, value_name = "L1,L2", value_delimiter = ',')]
    layer_weights: Option<Vec<f64>>,
    /// Calibrate the noise on every view of this dataset folder (`spirit dataset` with a seed
    /// of its own, not the training seed and not one you evaluate on): the GP's Σ then uses
    /// the log-linear noise (a scaled epistemic term plus noise log-linear in the view's
    /// features), which the 96 validation views per mode are too few to fit. κ, σ_n², γ, CP
    /// and the isotropic Σ are fitted on it too. Run `spirit calibrate` after.
    #[arg(long, value_name = "DIR")]
    calibration_data: Option<PathBuf>,
    /// λ, the ridge weight on the log-linear noise's feature weights (with
    /// `--calibration-data`).
    #[arg(long, default_value_t = LogLinearParams::default().ridge)]
    noise_ridge: f64,
    #[command(flatten)]
    twin: TwinSource,
}

pub fn read_dataset(dir: &Path, mode: TaskMode) -> anyhow::Result<ModeDataset> {
    let path = dir.join(format!("{mode}.spds"));
    let bytes = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    let data = format::decode(&bytes).with_context(|| format!("decoding {}", path.display()))?;
    anyhow::ensure!(
        data.header.mode == mode,
        "{} holds mode {}, expected {mode}",
        path.display(),
        data.header.mode
    );
    Ok(data)
}

pub fn run(args: &TrainArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.voxel.is_finite() && args.voxel > 0.0,
        "--voxel must be a positive number of metres, got {}",
        args.voxel
    );
    anyhow::ensure!(
        args.correspondences > 0,
        "--correspondences must be at least 1"
    );
    if let Some(v) = args.prior_variance {
        anyhow::ensure!(
            v.is_finite() && v > 0.0,
            "--prior-variance must be a positive number, got {v}"
        );
    }
    let layer_weights = match args.layer_weights.as_deref() {
        None => None,
        Some(&[h1, h2]) if LayerWeights { h1, h2 }.is_valid() => Some(LayerWeights { h1, h2 }),
        Some(other) => anyhow::bail!(
            "--layer-weights takes two positive numbers λ1,λ2, got {}",
            other
                .iter()
                .map(f64::to_string)
                .collect::<Vec<_>>()
                .join(",")
        ),
    };
    anyhow::ensure!(
        args.noise_ridge.is_finite() && args.noise_ridge >= 0.0,
        "--noise-ridge must be a non-negative number, got {}",
        args.noise_ridge
    );
    let noise_params = LogLinearParams {
        ridge: args.noise_ridge,
        ..LogLinearParams::default()
    };
    let twin = args.twin.load()?;
    let bvh = twin.bvh()?;
    let modes = args
        .mode
        .map_or_else(|| TaskMode::ALL.to_vec(), |m| vec![m]);
    let params = TrainParams {
        epochs: args.epochs,
        batch_size: args.batch_size,
        learning_rate: args.learning_rate,
        seed: args.seed,
        ..TrainParams::default()
    };
    let input = InputParams {
        voxel_m: args.voxel,
        correspondences: args.correspondences,
    };
    let gp = GpConfig {
        layers: args.bayesian_layers,
        prior_variance: args.prior_variance,
        form: PosteriorForm::Auto,
        inducing: args.inducing,
        inducing_selection: args.inducing_selection,
        layer_weights,
    };
    let command = std::env::args().collect::<Vec<_>>().join(" ");
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let bar = super::progress_bar((modes.len() * params.epochs) as u64, "epochs");
    let mut summary = Vec::new();
    for mode in modes {
        let data = read_dataset(&args.data, mode)?;
        bar.set_message(format!("{mode}: features"));
        let q = twin.partition_cloud(mode, &bvh)?;
        let mut expert = if let Some(from) = &args.refit_gp {
            let old = super::models::read_expert(from, mode)?;
            let target = prepare_target(&q, &old.input)?;
            bar.set_message(format!("{mode}: refitting the GP"));
            let e = refit_gp(&old, &data, &target, gp, &command)
                .with_context(|| format!("refitting the {mode} expert's GP"))?;
            bar.inc(params.epochs as u64);
            e
        } else {
            let target = prepare_target(&q, &input)?;
            fit_expert(
                &data,
                &target,
                input,
                &params,
                gp,
                command.clone(),
                &mut |r| {
                    bar.set_message(format!(
                        "{mode}: loss {:.4} (validation {:.4})",
                        r.train_loss, r.validation_loss
                    ));
                    bar.inc(1);
                },
            )
            .with_context(|| format!("training the {mode} expert"))?
        };
        let mut calibration_views = None;
        if let Some(dir) = &args.calibration_data {
            let cal = read_dataset(dir, mode)?;
            bar.set_message(format!(
                "{mode}: calibrating the noise on {}",
                dir.display()
            ));
            let target = prepare_target(&q, &expert.input)?;
            calibration_views = Some(
                calibrate_on_dataset(&mut expert, &cal, &target, &noise_params).with_context(
                    || format!("calibrating the {mode} expert on {}", dir.display()),
                )?,
            );
        }
        let bytes = model_file::encode(&expert)?;
        let path = args.out.join(format!("{mode}.safetensors"));
        std::fs::write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
        summary.push(serde_json::json!({
            "mode": mode,
            "file": path.display().to_string(),
            "bytes": bytes.len(),
            "train_views": expert.training.train_views,
            "validation_views": expert.training.validation_views,
            "calibration_views": calibration_views,
            "final_train_loss": expert.training.final_train_loss,
            "final_validation_loss": expert.training.final_validation_loss,
            "posterior": expert.posterior_form(),
            "calibration": expert.calibration,
        }));
    }
    bar.finish_and_clear();
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({ "experts": summary }))?
    );
    Ok(())
}
