//! One expert of the mixture (paper appendix "Gating function"): the regressor of one task mode
//! with its NTK GP, its calibrated aleatoric noise and the baselines' calibration.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix6, Vector6};
use rayon::prelude::*;

use super::examples::{Examples, TrainParams};
use super::input::{InputNormalizer, InputParams};
use super::network::{HeadActivations, OUTPUT_DIM, Regressor};
use super::ntk::{BayesianLayers, LayerWeights, TangentSummary, ntk_kernel, tangent_features};
use super::refinement::IcpCombination;
use super::{LearnedError, OutputCoding};
use crate::lie::pose_error;
use crate::task_mode::TaskMode;
use crate::uncertainty::conformal::{CP_MISCOVERAGE, conformal_quantile, conformal_std};
use crate::uncertainty::isotropic::fit_isotropic;
use crate::uncertainty::metrics::auroc;
use crate::uncertainty::{AleatoricNoise, GpPosterior, PosteriorForm};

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
    /// Function space only: condition on this many inducing views (evenly spaced over the
    /// training views; DTC) instead of all N — O(M²) per prediction. `None`: the exact GP.
    #[serde(default)]
    pub inducing: Option<usize>,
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
            layer_weights: None,
        }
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
    /// [`CP_MISCOVERAGE`].
    pub conformal_std: [f64; OUTPUT_DIM],
    /// The fixed Σ of RT as a deterministic method: σ_t² (m²) and σ_ω² (rad²).
    pub isotropic: [f64; 2],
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

/// The prior variances σ₀² tried per output when [`GpConfig::prior_variance`] is `None`; the one
/// with the lowest calibration NLL (after its own aleatoric fit) is kept.
pub const PRIOR_VARIANCE_GRID: [f64; 6] = [1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0];

/// The relative prior variances λ₁, λ₂ tried for each Bayesian layer below H3 when
/// [`GpConfig::layer_weights`] is `None`: every combination (25 for the whole head). σ₀² is
/// chosen for each; the one whose tr Σ best separates the validation views from the same views
/// OOD-corrupted (AUROC) is kept — the figure the authority's β relies on. Unit weights are
/// tried first and kept on ties (no corrupted views: no evidence to move away from them).
pub const LAYER_WEIGHT_GRID: [f64; 5] = [1e-2, 1e-1, 1.0, 10.0, 100.0];

/// The training inputs of the closed-form kernel, one row per training view: `H` (N × 352),
/// `A₁` (N × 128), `A₂` (N × 16) and per output `G₁` (N × 128, whole head only) and `G₂`
/// (N × 16, unless last layer only). Then, for output o,
///
/// ```text
/// K_o = (A₂A₂ᵀ + 1) + (G₂G₂ᵀ) ∘ (A₁A₁ᵀ + 1) + (G₁G₁ᵀ) ∘ (HHᵀ + 1)       (∘: elementwise)
/// k_o(x*) = (A₂a₂* + 1) + (G₂g₂*) ∘ (A₁a₁* + 1) + (G₁g₁*) ∘ (Hh* + 1)
/// ```
///
/// — [`ntk_kernel`] for all rows at once, as matrix products.
#[derive(Debug, Clone)]
struct KernelRows {
    h: DMatrix<f64>,
    a1: DMatrix<f64>,
    a2: DMatrix<f64>,
    g1: Vec<DMatrix<f64>>,
    g2: Vec<DMatrix<f64>>,
}

fn stack(rows: &[&DVector<f64>]) -> DMatrix<f64> {
    let cols = rows.first().map_or(0, |r| r.len());
    DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j])
}

impl KernelRows {
    fn new(summaries: &[TangentSummary]) -> Self {
        let per_output =
            |pick: &dyn Fn(&TangentSummary) -> &Vec<DVector<f64>>| -> Vec<DMatrix<f64>> {
                let count = summaries.first().map_or(0, |s| pick(s).len());
                (0..count)
                    .map(|o| stack(&summaries.iter().map(|s| &pick(s)[o]).collect::<Vec<_>>()))
                    .collect()
            };
        Self {
            h: stack(&summaries.iter().map(|s| &s.global).collect::<Vec<_>>()),
            a1: stack(&summaries.iter().map(|s| &s.a1).collect::<Vec<_>>()),
            a2: stack(&summaries.iter().map(|s| &s.a2).collect::<Vec<_>>()),
            g1: per_output(&|s| &s.g1),
            g2: per_output(&|s| &s.g2),
        }
    }

    /// The Gram block between these rows and `other`'s for output o.
    fn cross(&self, other: &Self, o: usize) -> DMatrix<f64> {
        let mut k = (&self.a2 * other.a2.transpose()).add_scalar(1.0);
        if let (Some(g2), Some(g2o)) = (self.g2.get(o), other.g2.get(o)) {
            k += (g2 * g2o.transpose())
                .component_mul(&(&self.a1 * other.a1.transpose()).add_scalar(1.0));
        }
        if let (Some(g1), Some(g1o)) = (self.g1.get(o), other.g1.get(o)) {
            k += (g1 * g1o.transpose())
                .component_mul(&(&self.h * other.h.transpose()).add_scalar(1.0));
        }
        k
    }

    /// Kernel rows of one test input for every output.
    fn row(&self, s: &TangentSummary) -> Vec<DVector<f64>> {
        let base = (&self.a2 * &s.a2).add_scalar(1.0);
        let a1 = (!self.g2.is_empty()).then(|| (&self.a1 * &s.a1).add_scalar(1.0));
        let h = (!self.g1.is_empty()).then(|| (&self.h * &s.global).add_scalar(1.0));
        (0..OUTPUT_DIM)
            .map(|o| {
                let mut k = base.clone();
                if let (Some(g2), Some(a1)) = (self.g2.get(o), &a1) {
                    k += (g2 * &s.g2[o]).component_mul(a1);
                }
                if let (Some(g1), Some(h)) = (self.g1.get(o), &h) {
                    k += (g1 * &s.g1[o]).component_mul(h);
                }
                k
            })
            .collect()
    }
}

/// The GP of all six outputs: weight space on explicit φ, or function space on the closed-form
/// NTK with the training rows kept for the test-time kernel row.
#[derive(Debug, Clone)]
struct Gp {
    posteriors: Vec<GpPosterior>,
    /// `None` in weight space.
    kernel: Option<KernelRows>,
    weights: LayerWeights,
}

fn build_gp(
    net: &Regressor,
    gp: &GpConfig,
    weights: LayerWeights,
    train_global: &[DVector<f64>],
    training_noise: &[f64; OUTPUT_DIM],
    prior_variance: &[f64; OUTPUT_DIM],
) -> Result<Gp, LearnedError> {
    let n = train_global.len();
    let p = gp.layers.parameter_count(net);
    let weight_space = match gp.form {
        PosteriorForm::Auto => n >= p,
        PosteriorForm::WeightSpace => true,
        PosteriorForm::FunctionSpace => false,
    };
    let acts: Vec<HeadActivations> = train_global
        .iter()
        .map(|g| net.head_forward(g.clone()))
        .collect();
    if weight_space {
        let features: Vec<[Vec<f64>; OUTPUT_DIM]> = acts
            .iter()
            .map(|a| tangent_features(net, a, gp.layers, weights))
            .collect();
        let posteriors = (0..OUTPUT_DIM)
            .map(|o| {
                let rows: Vec<Vec<f64>> = features.iter().map(|f| f[o].clone()).collect();
                GpPosterior::fit(
                    &rows,
                    prior_variance[o],
                    training_noise[o],
                    PosteriorForm::WeightSpace,
                )
            })
            .collect::<Result<_, _>>()?;
        return Ok(Gp {
            posteriors,
            kernel: None,
            weights,
        });
    }
    let summaries: Vec<TangentSummary> = acts
        .iter()
        .map(|a| TangentSummary::new(net, a, gp.layers, weights))
        .collect();
    let rows = KernelRows::new(&summaries);
    if let Some(m) = gp.inducing.filter(|&m| m > 0 && m < n) {
        let picked: Vec<TangentSummary> = (0..m).map(|k| summaries[k * n / m].clone()).collect();
        let inducing = KernelRows::new(&picked);
        let posteriors = (0..OUTPUT_DIM)
            .map(|o| {
                let mm = inducing.cross(&inducing, o);
                let mn = inducing.cross(&rows, o);
                GpPosterior::fit_sparse(
                    m,
                    n,
                    |a, b| mm[(a, b)],
                    |a, i| mn[(a, i)],
                    prior_variance[o],
                    training_noise[o],
                    p,
                )
            })
            .collect::<Result<_, _>>()?;
        return Ok(Gp {
            posteriors,
            kernel: Some(inducing),
            weights,
        });
    }
    let posteriors = (0..OUTPUT_DIM)
        .map(|o| {
            let gram = rows.cross(&rows, o);
            GpPosterior::fit_gram(
                n,
                |i, j| gram[(i, j)],
                prior_variance[o],
                training_noise[o],
                p,
            )
        })
        .collect::<Result<_, _>>()?;
    Ok(Gp {
        posteriors,
        kernel: Some(rows),
        weights,
    })
}

/// Epistemic variances and prior self-kernels of one input.
fn gp_variances(
    gp: &Gp,
    net: &Regressor,
    act: &HeadActivations,
    layers: BayesianLayers,
) -> Result<([f64; OUTPUT_DIM], [f64; OUTPUT_DIM]), LearnedError> {
    let mut epistemic = [0.0; OUTPUT_DIM];
    let mut prior_kernel = [0.0; OUTPUT_DIM];
    match &gp.kernel {
        None => {
            let phi = tangent_features(net, act, layers, gp.weights);
            for o in 0..OUTPUT_DIM {
                epistemic[o] = gp.posteriors[o].epistemic_variance(&phi[o])?;
                prior_kernel[o] = gp.posteriors[o].prior_kernel(&phi[o]);
            }
        }
        Some(rows) => {
            let s = TangentSummary::new(net, act, layers, gp.weights);
            for (o, k_star) in rows.row(&s).into_iter().enumerate() {
                let k_ss = ntk_kernel(&s, &s, o);
                epistemic[o] =
                    gp.posteriors[o].epistemic_variance_from_kernel(k_star.as_slice(), k_ss)?;
                prior_kernel[o] = gp.posteriors[o].prior_variance() * k_ss;
            }
        }
    }
    Ok((epistemic, prior_kernel))
}

/// Per output: residuals, epistemic variances and prior self-kernels over a set of views.
type ResidualTerms = (Vec<f64>, Vec<f64>, Vec<f64>);

/// A calibration view through the network once (the hyper-parameter searches reuse it).
struct Forwarded {
    act: HeadActivations,
    target: [f64; OUTPUT_DIM],
}

fn forward_all(net: &Regressor, examples: &Examples) -> Result<Vec<Forwarded>, LearnedError> {
    examples
        .inputs
        .iter()
        .zip(&examples.targets)
        .map(|(x, y)| {
            Ok(Forwarded {
                act: net.forward(x).ok_or(LearnedError::NoCorrespondences)?,
                target: *y,
            })
        })
        .collect()
}

fn residual_terms(
    state: &Gp,
    net: &Regressor,
    layers: BayesianLayers,
    views: &[Forwarded],
) -> Result<Vec<ResidualTerms>, LearnedError> {
    let mut per_output = vec![(Vec::new(), Vec::new(), Vec::new()); OUTPUT_DIM];
    for v in views {
        let (e, k) = gp_variances(state, net, &v.act, layers)?;
        for o in 0..OUTPUT_DIM {
            per_output[o].0.push(v.target[o] - v.act.output[o]);
            per_output[o].1.push(e[o]);
            per_output[o].2.push(k[o]);
        }
    }
    Ok(per_output)
}

fn mean_nll(noise: &AleatoricNoise, (r, e, k): &ResidualTerms) -> f64 {
    if r.is_empty() {
        return 0.0;
    }
    let sum: f64 = (0..r.len())
        .map(|i| {
            let v = noise.total_variance(e[i], k[i]).max(1e-300);
            0.5 * (v.ln() + r[i] * r[i] / v)
        })
        .sum();
    sum / r.len() as f64
}

/// σ₀² per output: the given one, or the grid value that minimises the mean Gaussian NLL on the
/// validation views plus the mean NLL on the same views OOD-corrupted (`stress`, with its own
/// seed; may be empty), the aleatoric noise being fitted on the clean views for each candidate.
/// σ₀² sets how fast the epistemic variance grows away from the training data, which nominal
/// views alone cannot tell; the corrupted validation views are the paper's own stress protocol,
/// drawn apart from the test views.
fn select_prior_variance(
    net: &Regressor,
    gp: &GpConfig,
    weights: LayerWeights,
    train_global: &[DVector<f64>],
    training_noise: &[f64; OUTPUT_DIM],
    validation: &[Forwarded],
    stress: &[Forwarded],
) -> Result<[f64; OUTPUT_DIM], LearnedError> {
    if let Some(v) = gp.prior_variance {
        return Ok([v; OUTPUT_DIM]);
    }
    let mut best = [(f64::INFINITY, PRIOR_VARIANCE_GRID[0]); OUTPUT_DIM];
    for c in PRIOR_VARIANCE_GRID {
        let state = build_gp(
            net,
            gp,
            weights,
            train_global,
            training_noise,
            &[c; OUTPUT_DIM],
        )?;
        let clean = residual_terms(&state, net, gp.layers, validation)?;
        let corrupted = residual_terms(&state, net, gp.layers, stress)?;
        for o in 0..OUTPUT_DIM {
            let (r, e, k) = &clean[o];
            let Some(noise) = AleatoricNoise::fit(r, e, k) else {
                continue;
            };
            let score = mean_nll(&noise, &clean[o]) + mean_nll(&noise, &corrupted[o]);
            if score < best[o].0 {
                best[o] = (score, c);
            }
        }
    }
    Ok(best.map(|b| b.1))
}

fn checked_layer_weights(w: LayerWeights) -> Result<LayerWeights, LearnedError> {
    if w.is_valid() {
        Ok(w)
    } else {
        Err(LearnedError::Calibration(format!(
            "GP layer weights must be positive finite numbers, got λ₁ = {}, λ₂ = {}",
            w.h1, w.h2
        )))
    }
}

/// The candidates of the layer-weight search for `layers`, unit weights first.
pub(super) fn layer_weight_candidates(layers: BayesianLayers) -> Vec<LayerWeights> {
    let grid = |bayesian: bool| -> Vec<f64> {
        if bayesian {
            LAYER_WEIGHT_GRID.to_vec()
        } else {
            vec![1.0]
        }
    };
    let mut all = vec![LayerWeights::UNIT];
    for h1 in grid(layers == BayesianLayers::Head) {
        for h2 in grid(layers != BayesianLayers::Last) {
            let w = LayerWeights { h1, h2 };
            if w != LayerWeights::UNIT {
                all.push(w);
            }
        }
    }
    all
}

/// A layer-weight candidate's validation AUROC and the σ₀² chosen with it.
#[derive(Debug, Clone, Copy)]
struct Scored {
    auroc: f64,
    prior_variance: [f64; OUTPUT_DIM],
}

/// The data the layer-weight search scores a candidate on.
struct WeightSearch<'a> {
    net: &'a Regressor,
    gp: &'a GpConfig,
    coding: &'a OutputCoding,
    train_global: &'a [DVector<f64>],
    training_noise: &'a [f64; OUTPUT_DIM],
    validation: &'a [Forwarded],
    stress: &'a [Forwarded],
}

impl WeightSearch<'_> {
    /// tr Σ (DESIGN §2, the authority's score) of every view under `state` and `noise`.
    fn traces(
        &self,
        state: &Gp,
        noise: &[AleatoricNoise; OUTPUT_DIM],
        views: &[Forwarded],
    ) -> Result<Vec<f64>, LearnedError> {
        views
            .iter()
            .map(|v| {
                let (e, k) = gp_variances(state, self.net, &v.act, self.gp.layers)?;
                let variances = std::array::from_fn(|o| noise[o].total_variance(e[o], k[o]));
                let output: [f64; OUTPUT_DIM] = std::array::from_fn(|o| v.act.output[o]);
                Ok(self.coding.covariance(&output, &variances).trace())
            })
            .collect()
    }

    /// The failure-detection AUROC of tr Σ, corrupted vs clean validation views, with σ₀² and
    /// the aleatoric noise fitted for `weights` as [`Expert::fit`] does; with the σ₀² chosen.
    fn score(&self, weights: LayerWeights) -> Result<Option<Scored>, LearnedError> {
        let prior_variance = select_prior_variance(
            self.net,
            self.gp,
            weights,
            self.train_global,
            self.training_noise,
            self.validation,
            self.stress,
        )?;
        let state = build_gp(
            self.net,
            self.gp,
            weights,
            self.train_global,
            self.training_noise,
            &prior_variance,
        )?;
        let clean = residual_terms(&state, self.net, self.gp.layers, self.validation)?;
        let mut noise = [AleatoricNoise {
            noise_variance: 1.0,
            kernel_scale: 0.0,
        }; OUTPUT_DIM];
        for (n, (r, e, k)) in noise.iter_mut().zip(&clean) {
            let Some(fitted) = AleatoricNoise::fit(r, e, k) else {
                return Ok(None);
            };
            *n = fitted;
        }
        let id = self.traces(&state, &noise, self.validation)?;
        let ood = self.traces(&state, &noise, self.stress)?;
        Ok(auroc(&ood, &id).map(|auroc| Scored {
            auroc,
            prior_variance,
        }))
    }

    /// The candidate with the highest AUROC (the first, unit weights, on ties or without
    /// corrupted views). A candidate whose posterior cannot be formed (a numerically singular
    /// kernel: small λ leave the sparse GP's K_mm nearly of H3's rank 17) is left out; unit
    /// weights' own failure is the error when no candidate can be scored. The σ₀² chosen for the
    /// winner comes with it (`None` when nothing was scored: the caller chooses σ₀² for unit
    /// weights itself).
    fn best(&self) -> Result<(LayerWeights, Option<[f64; OUTPUT_DIM]>), LearnedError> {
        if self.stress.is_empty() {
            return Ok((LayerWeights::UNIT, None));
        }
        let candidates = layer_weight_candidates(self.gp.layers);
        let scores: Vec<Result<Option<Scored>, LearnedError>> =
            candidates.par_iter().map(|&w| self.score(w)).collect();
        let mut best: Option<(LayerWeights, Scored)> = None;
        let mut unit_error = None;
        for (w, score) in candidates.into_iter().zip(scores) {
            match score {
                Ok(Some(scored)) if best.is_none_or(|(_, b)| scored.auroc > b.auroc) => {
                    best = Some((w, scored));
                }
                Ok(_) => {}
                Err(e) => {
                    tracing::debug!(?w, error = %e, "GP layer-weight candidate left out");
                    if w == LayerWeights::UNIT {
                        unit_error = Some(e);
                    }
                }
            }
        }
        match (best, unit_error) {
            (Some((w, scored)), _) => Ok((w, Some(scored.prior_variance))),
            (None, Some(e)) => Err(e),
            (None, None) => Ok((LayerWeights::UNIT, None)),
        }
    }
}

impl Expert {
    /// Fits the GP on the training views and calibrates the noise, the conformal and the
    /// isotropic baselines on the validation views; `stress` (the validation views OOD-corrupted,
    /// may be empty) only helps choose σ₀². All hold *normalised* inputs and standardised
    /// targets.
    #[allow(clippy::too_many_arguments)]
    pub fn fit(
        mode: TaskMode,
        input: InputParams,
        normalizer: InputNormalizer,
        coding: OutputCoding,
        net: Regressor,
        gp: GpConfig,
        train: &Examples,
        validation: &Examples,
        stress: &Examples,
        training: TrainingRecord,
    ) -> Result<Self, LearnedError> {
        if train.inputs.is_empty() || validation.inputs.is_empty() {
            return Err(LearnedError::Calibration(
                "the GP needs training and validation views".into(),
            ));
        }
        let mut train_global = Vec::with_capacity(train.inputs.len());
        let mut sq = [0.0; OUTPUT_DIM];
        for (x, y) in train.inputs.iter().zip(&train.targets) {
            let g = net
                .global_feature(x)
                .ok_or(LearnedError::NoCorrespondences)?;
            let out = net.head_forward(g.clone()).output;
            for o in 0..OUTPUT_DIM {
                sq[o] += (y[o] - out[o]).powi(2);
            }
            train_global.push(g);
        }
        let training_noise = sq.map(|s| (s / train.inputs.len() as f64).max(1e-6));
        let validation_views = forward_all(&net, validation)?;
        let stress_views = forward_all(&net, stress)?;
        let (layer_weights, searched_prior) = match gp.layer_weights {
            Some(w) => (checked_layer_weights(w)?, None),
            None => WeightSearch {
                net: &net,
                gp: &gp,
                coding: &coding,
                train_global: &train_global,
                training_noise: &training_noise,
                validation: &validation_views,
                stress: &stress_views,
            }
            .best()?,
        };
        let prior_variance = match searched_prior {
            Some(p) => p,
            None => select_prior_variance(
                &net,
                &gp,
                layer_weights,
                &train_global,
                &training_noise,
                &validation_views,
                &stress_views,
            )?,
        };
        let gp_state = build_gp(
            &net,
            &gp,
            layer_weights,
            &train_global,
            &training_noise,
            &prior_variance,
        )?;
        let mut expert = Self {
            mode,
            input,
            normalizer,
            coding,
            net,
            gp,
            calibration: Calibration {
                training_noise,
                prior_variance,
                layer_weights,
                aleatoric: [AleatoricNoise {
                    noise_variance: 1.0,
                    kernel_scale: 0.0,
                }; OUTPUT_DIM],
                homoscedastic: [AleatoricNoise {
                    noise_variance: 1.0,
                    kernel_scale: 0.0,
                }; OUTPUT_DIM],
                conformal_std: [1.0; OUTPUT_DIM],
                isotropic: [1.0, 1.0],
            },
            beta: None,
            icp: None,
            training,
            train_global,
            gp_state,
        };
        let mut residuals = vec![Vec::new(); OUTPUT_DIM];
        let mut epistemic = vec![Vec::new(); OUTPUT_DIM];
        let mut kernel = vec![Vec::new(); OUTPUT_DIM];
        let mut errors: Vec<Vector6<f64>> = Vec::new();
        for (x, y) in validation.inputs.iter().zip(&validation.targets) {
            let p = expert.predict_normalised(x)?;
            for o in 0..OUTPUT_DIM {
                residuals[o].push(y[o] - p.output[o]);
                epistemic[o].push(p.epistemic[o]);
                kernel[o].push(p.prior_kernel[o]);
            }
            errors.push(pose_error(
                &p.partition_from_sensor,
                &expert.coding.decode(y),
            ));
        }
        let bad = |what: &str| {
            LearnedError::Calibration(format!("{what} could not be fitted (non-finite residuals)"))
        };
        for o in 0..OUTPUT_DIM {
            expert.calibration.aleatoric[o] =
                AleatoricNoise::fit(&residuals[o], &epistemic[o], &kernel[o])
                    .ok_or_else(|| bad("aleatoric noise"))?;
            expert.calibration.homoscedastic[o] =
                AleatoricNoise::fit_homoscedastic(&residuals[o], &epistemic[o])
                    .ok_or_else(|| bad("homoscedastic noise"))?;
            let q = conformal_quantile(&residuals[o], CP_MISCOVERAGE).ok_or_else(|| {
                LearnedError::Calibration(format!(
                    "the conformal quantile at {:.0} % miscoverage needs at least {} validation views, got {}",
                    100.0 * CP_MISCOVERAGE,
                    (1.0 / CP_MISCOVERAGE).ceil() as usize - 1,
                    residuals[o].len()
                ))
            })?;
            expert.calibration.conformal_std[o] = conformal_std(q, CP_MISCOVERAGE).max(1e-9);
        }
        let iso = fit_isotropic(&errors).ok_or_else(|| bad("the isotropic covariance"))?;
        expert.calibration.isotropic = [iso.matrix()[(0, 0)], iso.matrix()[(3, 3)]];
        Ok(expert)
    }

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
        Ok(Prediction {
            partition_from_sensor: self.coding.decode(&output),
            output,
            epistemic,
            prior_kernel,
        })
    }

    /// Σ (DESIGN §2) of a prediction under one of the uncertainty methods.
    pub fn covariance(&self, p: &Prediction, kind: UncertaintyKind) -> Matrix6<f64> {
        let variances: [f64; OUTPUT_DIM] = match kind {
            UncertaintyKind::Gp => std::array::from_fn(|o| {
                self.calibration.aleatoric[o].total_variance(p.epistemic[o], p.prior_kernel[o])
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
