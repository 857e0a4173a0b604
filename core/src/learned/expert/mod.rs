//! One expert of the mixture (paper appendix "Gating function"): the regressor of one task mode
//! with its NTK GP, its calibrated aleatoric noise and the baselines' calibration.
//!
//! This file holds the expert and its inference; `gp.rs` builds its GP (shared by inference and
//! fitting), `fit.rs` fits and calibrates it from training data.

mod fit;
mod gp;

#[cfg(test)]
pub(super) use fit::layer_weight_candidates;
pub use fit::{LAYER_WEIGHT_GRID, PRIOR_VARIANCE_GRID};
use gp::{Gp, build_gp, checked_layer_weights, gp_variances};

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Vector6};

use super::examples::TrainParams;
use super::input::{InputNormalizer, InputParams};
use super::network::{HeadActivations, OUTPUT_DIM, Regressor};
use super::ntk::{BayesianLayers, LayerWeights};
use super::refinement::IcpCombination;
use super::{LearnedError, OutputCoding};
use crate::task_mode::TaskMode;
use crate::uncertainty::{AleatoricNoise, GpPosterior, LogLinearNoise, PosteriorForm};

/// The GP's configuration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GpConfig {
    /// Which head layers are Bayesian.
    pub layers: BayesianLayers,
    /// Prior variance σ₀² of the Bayesian parameters (standardised output units); `None`: chosen
    /// per output from [`PRIOR_VARIANCE_GRID`] by calibration NLL.
    pub prior_variance: Option<f64>,
    /// Posterior form (auto: weight space when N ≥ P).
    pub form: PosteriorForm,
    /// Function space only: condition on this many inducing views (DTC) instead of all N —
    /// O(M²) per prediction. `None`: the exact GP.
    #[serde(default)]
    pub inducing: Option<usize>,
    /// How the inducing views are chosen among the training views (files written before the
    /// choice existed used an evenly spaced subsample).
    #[serde(default = "InducingSelection::stride")]
    pub inducing_selection: InducingSelection,
    /// Prior variances of H1's and H2's parameters relative to H3's; `None`: chosen from
    /// [`LAYER_WEIGHT_GRID`] by failure detection on the validation views (the value in use is
    /// [`Calibration::layer_weights`]).
    #[serde(default)]
    pub layer_weights: Option<LayerWeights>,
}

impl Default for GpConfig {
    fn default() -> Self {
        Self {
            layers: BayesianLayers::Head,
            prior_variance: None,
            form: PosteriorForm::Auto,
            inducing: None,
            inducing_selection: InducingSelection::Greedy,
            layer_weights: None,
        }
    }
}

/// How a sparse GP picks its inducing views among the N training views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum InducingSelection {
    /// Every (N/M)-th view in dataset order.
    Stride,
    /// Greedy variance selection (pivoted Cholesky of the kernel): each next view is the one
    /// the views already picked explain least.
    Greedy,
}

impl InducingSelection {
    fn stride() -> Self {
        Self::Stride
    }
}

/// What was fitted on the training and calibration views besides the weights.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// σ² of each output in the GP posterior: the mean squared training residual.
    pub training_noise: [f64; OUTPUT_DIM],
    /// σ₀² of each output's GP (given, or chosen on the calibration views).
    pub prior_variance: [f64; OUTPUT_DIM],
    /// The layers' relative prior variances in use (given, or chosen on the calibration views;
    /// unit in files written before they were stored, which is the kernel those files used).
    #[serde(default)]
    pub layer_weights: LayerWeights,
    /// σ_n² and γ per output, fitted on the calibration slice.
    pub aleatoric: [AleatoricNoise; OUTPUT_DIM],
    /// σ_n² per output fitted with γ = 0 (the homoscedastic ablation).
    pub homoscedastic: [AleatoricNoise; OUTPUT_DIM],
    /// The CP baseline's per-output standard deviation (standardised units) at
    /// [`crate::uncertainty::conformal::CP_MISCOVERAGE`].
    pub conformal_std: [f64; OUTPUT_DIM],
    /// The fixed Σ of RT as a deterministic method: σ_t² (m²) and σ_ω² (rad²).
    pub isotropic: [f64; 2],
    /// κ, the scale of the GP's pose covariance (`Σ = κ J diag(v) Jᵀ`, [`UncertaintyKind::Gp`]):
    /// the maximum-likelihood scale on the validation views' pose errors, `κ = mean(δᵀΣ⁻¹δ) / 6`.
    /// The per-output aleatoric fit leaves the 6-D pose Σ mis-scaled where the epistemic term
    /// alone already exceeds the residuals (σ₀² is chosen for the OOD views too); κ corrects
    /// that without moving the ranking within a mode, so β and the per-mode AUROC are unchanged.
    /// 1 in files written before it existed.
    #[serde(default = "unit_scale")]
    pub gp_scale: f64,
    /// The GP's noise when calibrated on a dataset of its own (`spirit train --calibration-data`):
    /// per output, a scaled epistemic term plus noise log-linear in the view's features
    /// ([`LogLinearNoise`], features [`Prediction::noise_features`]). Replaces `aleatoric` in
    /// [`UncertaintyKind::Gp`]'s Σ; `None` in files without it (they keep σ_n² + γ k(x, x)).
    #[serde(default)]
    pub noise: Option<Vec<LogLinearNoise>>,
}

fn unit_scale() -> f64 {
    1.0
}

/// The uncertainty an expert attaches to its pose, for the ablation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum UncertaintyKind {
    /// NTK GP: epistemic + σ_n² + c(x, x) (the paper's method, "GP").
    Gp,
    /// Epistemic and homoscedastic σ_n² only (ablation of c).
    GpHomoscedastic,
    /// Split conformal (CP).
    Conformal,
    /// Fixed isotropic Σ (RT as a deterministic method).
    Isotropic,
}

/// One prediction with everything the covariances are made from.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The estimate.
    pub partition_from_sensor: Isometry3<f64>,
    /// Standardised outputs.
    pub output: [f64; OUTPUT_DIM],
    /// Epistemic variance per output (standardised units²).
    pub epistemic: [f64; OUTPUT_DIM],
    /// Prior self-kernel k(x, x) per output.
    pub prior_kernel: [f64; OUTPUT_DIM],
    /// The network's last hidden layer (ReLU of H2): a feature of the noise model.
    pub hidden: [f64; HIDDEN_DIM],
}

/// Width of the network's last hidden layer (H2).
pub const HIDDEN_DIM: usize = crate::learned::network::HEAD_WIDTHS[1];

/// How many features the log-linear noise reads ([`Prediction::noise_features`]).
pub const NOISE_FEATURES: usize = HIDDEN_DIM + 2;

impl Prediction {
    /// The features `f(x)` the log-linear noise of output `o` reads
    /// ([`crate::uncertainty::LogLinearNoise`]): the last hidden layer, ln k(x, x) and
    /// ln var_epistemic(x) (floored at 10⁻¹², where a view sits on a training view).
    pub fn noise_features(&self, o: usize) -> [f64; NOISE_FEATURES] {
        std::array::from_fn(|j| match j {
            j if j < HIDDEN_DIM => self.hidden[j],
            j if j == HIDDEN_DIM => self.prior_kernel[o].max(1e-12).ln(),
            _ => self.epistemic[o].max(1e-12).ln(),
        })
    }
}

/// What the frozen encoder makes of one view's correspondences ([`Expert::encoder_features`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderFeatures {
    /// The normalised input rows (K × 7).
    pub normalised: DMatrix<f64>,
    /// The last encoder layer per row (K × 80).
    pub local: DMatrix<f64>,
    /// The pooled global feature (352).
    pub global: DVector<f64>,
}

/// How an expert was trained (kept in its file so a result can be traced to its command).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainingRecord {
    /// Optimiser settings.
    pub params: TrainParams,
    /// The command line that produced the file.
    pub command: String,
    /// Training views.
    pub train_views: usize,
    /// Validation (calibration) views.
    pub validation_views: usize,
    /// Training loss of the last epoch.
    pub final_train_loss: f64,
    /// Validation loss after the last epoch.
    pub final_validation_loss: f64,
}

/// Everything that describes an expert but its weights and the GP's training features: what
/// [`Expert::from_config`] rebuilds the GP posterior from, and what a model file's JSON header
/// stores (`model_file::ExpertHeader` flattens it beside the format and version).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExpertConfig {
    /// The expert's task mode.
    pub mode: TaskMode,
    /// Correspondence construction.
    pub input: InputParams,
    /// Input standardisation.
    pub normalizer: InputNormalizer,
    /// Output coding.
    pub coding: OutputCoding,
    /// GP configuration.
    pub gp: GpConfig,
    /// Calibrated noise and baselines.
    pub calibration: Calibration,
    /// β for tr Σ (m² + rad²), when calibrated.
    pub beta: Option<f64>,
    /// Σ weights and β of the ICP-refined estimate, when calibrated (absent in files written
    /// before the refinement existed: they read as uncalibrated).
    #[serde(default)]
    pub icp: Option<IcpCombination>,
    /// Provenance.
    pub training: TrainingRecord,
}

/// An expert: network, coding, GP and calibration of one mode.
#[derive(Debug, Clone)]
pub struct Expert {
    /// Its task mode.
    pub mode: TaskMode,
    /// Correspondence construction.
    pub input: InputParams,
    /// Input standardisation.
    pub normalizer: InputNormalizer,
    /// Output coding.
    pub coding: OutputCoding,
    /// The network.
    pub net: Regressor,
    /// GP configuration.
    pub gp: GpConfig,
    /// Calibration.
    pub calibration: Calibration,
    /// β, when calibrated.
    pub beta: Option<f64>,
    /// Σ and β of the ICP-refined estimate, when calibrated.
    pub icp: Option<IcpCombination>,
    /// Provenance.
    pub training: TrainingRecord,
    train_global: Vec<DVector<f64>>,
    gp_state: Gp,
}

/// NaN would pass through the ReLUs as 0 (`f64::max` ignores NaN) and come out as a finite,
/// confident-looking estimate: refuse it at the door.
fn check_finite(raw: &DMatrix<f64>) -> Result<(), LearnedError> {
    match raw
        .row_iter()
        .position(|r| r.iter().any(|v| !v.is_finite()))
    {
        Some(row) => Err(LearnedError::NonFiniteInput { row }),
        None => Ok(()),
    }
}

fn activations(
    net: &Regressor,
    normalizer: &InputNormalizer,
    raw: &DMatrix<f64>,
) -> Result<HeadActivations, LearnedError> {
    check_finite(raw)?;
    let act = net
        .forward(&normalizer.apply(raw))
        .ok_or(LearnedError::NoCorrespondences)?;
    if act.output.iter().any(|v| !v.is_finite()) {
        return Err(LearnedError::NonFiniteOutput);
    }
    Ok(act)
}

impl Expert {
    /// Reassembles an expert from its description, network and the GP's training features
    /// (rebuilds the GP posterior; a model file is read this way).
    pub fn from_config(
        config: ExpertConfig,
        net: Regressor,
        train_global: Vec<DVector<f64>>,
    ) -> Result<Self, LearnedError> {
        checked_layer_weights(config.calibration.layer_weights)?;
        let gp_state = build_gp(
            &net,
            &config.gp,
            config.calibration.layer_weights,
            &train_global,
            &config.calibration.training_noise,
            &config.calibration.prior_variance,
        )?;
        Ok(Self {
            mode: config.mode,
            input: config.input,
            normalizer: config.normalizer,
            coding: config.coding,
            net,
            gp: config.gp,
            calibration: config.calibration,
            beta: config.beta,
            icp: config.icp,
            training: config.training,
            train_global,
            gp_state,
        })
    }

    /// The description [`Expert::from_config`] takes back.
    pub fn config(&self) -> ExpertConfig {
        ExpertConfig {
            mode: self.mode,
            input: self.input,
            normalizer: self.normalizer.clone(),
            coding: self.coding.clone(),
            gp: self.gp,
            calibration: self.calibration.clone(),
            beta: self.beta,
            icp: self.icp,
            training: self.training.clone(),
        }
    }

    /// The GP's training global features (stored in the file).
    pub fn gp_train_global(&self) -> &[DVector<f64>] {
        &self.train_global
    }

    /// The posterior form in use per output.
    pub fn posterior_form(&self) -> PosteriorForm {
        self.gp_state
            .posteriors
            .first()
            .map_or(PosteriorForm::Auto, GpPosterior::form)
    }

    /// Network only: the pose from raw correspondences (the RT estimate without Σ).
    pub fn regress(
        &self,
        raw: &DMatrix<f64>,
    ) -> Result<(Isometry3<f64>, [f64; OUTPUT_DIM]), LearnedError> {
        let act = activations(&self.net, &self.normalizer, raw)?;
        let y: [f64; OUTPUT_DIM] = std::array::from_fn(|o| act.output[o]);
        Ok((self.coding.decode(&y), y))
    }

    /// The network's last hidden layer (ReLU of H2, 16 values) for raw correspondences: the
    /// frozen backbone feature the evidential baseline's head reads.
    pub fn hidden_feature(&self, raw: &DMatrix<f64>) -> Result<DVector<f64>, LearnedError> {
        Ok(activations(&self.net, &self.normalizer, raw)?.a2)
    }

    /// β of the Σ this expert reports: the GP's, or with `icp_refine` the refined estimate's;
    /// `None` when not calibrated for it.
    pub fn beta_for(&self, icp_refine: bool) -> Option<f64> {
        if icp_refine {
            self.icp.map(|c| c.beta)
        } else {
            self.beta
        }
    }

    /// The frozen encoder's view of raw correspondences, for the GR baseline's inlier head.
    pub fn encoder_features(&self, raw: &DMatrix<f64>) -> Result<EncoderFeatures, LearnedError> {
        check_finite(raw)?;
        let normalised = self.normalizer.apply(raw);
        let (local, global) = self
            .net
            .encode(&normalised)
            .ok_or(LearnedError::NoCorrespondences)?;
        Ok(EncoderFeatures {
            normalised,
            local,
            global,
        })
    }

    /// Network and GP on raw (un-normalised) correspondences.
    pub fn predict(&self, raw: &DMatrix<f64>) -> Result<Prediction, LearnedError> {
        check_finite(raw)?;
        self.predict_normalised(&self.normalizer.apply(raw))
    }

    fn predict_normalised(&self, x: &DMatrix<f64>) -> Result<Prediction, LearnedError> {
        let act = self.net.forward(x).ok_or(LearnedError::NoCorrespondences)?;
        if act.output.iter().any(|v| !v.is_finite()) {
            return Err(LearnedError::NonFiniteOutput);
        }
        let (epistemic, prior_kernel) =
            gp_variances(&self.gp_state, &self.net, &act, self.gp.layers)?;
        let output: [f64; OUTPUT_DIM] = std::array::from_fn(|o| act.output[o]);
        let hidden: [f64; HIDDEN_DIM] =
            std::array::from_fn(|j| act.a2.get(j).copied().unwrap_or(0.0));
        Ok(Prediction {
            partition_from_sensor: self.coding.decode(&output),
            output,
            epistemic,
            prior_kernel,
            hidden,
        })
    }

    /// Σ (DESIGN §2) of a prediction under one of the uncertainty methods.
    pub fn covariance(&self, p: &Prediction, kind: UncertaintyKind) -> Matrix6<f64> {
        let variances: [f64; OUTPUT_DIM] = match kind {
            UncertaintyKind::Gp => std::array::from_fn(|o| {
                let total = match &self.calibration.noise {
                    // Features it cannot read (non-finite) give an infinite variance, so a
                    // non-finite Σ, which the authority refuses (guidance off, logged).
                    Some(noise) => noise
                        .get(o)
                        .and_then(|n| n.total_variance(p.epistemic[o], &p.noise_features(o)))
                        .unwrap_or(f64::INFINITY),
                    None => self.calibration.aleatoric[o]
                        .total_variance(p.epistemic[o], p.prior_kernel[o]),
                };
                self.calibration.gp_scale * total
            }),
            UncertaintyKind::GpHomoscedastic => std::array::from_fn(|o| {
                p.epistemic[o] + self.calibration.homoscedastic[o].noise_variance
            }),
            UncertaintyKind::Conformal => self.calibration.conformal_std.map(|s| s * s),
            UncertaintyKind::Isotropic => {
                let [t, r] = self.calibration.isotropic;
                return Matrix6::from_diagonal(&Vector6::new(t, t, t, r, r, r));
            }
        };
        self.coding.covariance(&p.output, &variances)
    }
}
