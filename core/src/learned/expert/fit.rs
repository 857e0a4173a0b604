//! [`Expert::fit`]: the GP fitted on the training views, its prior searched (σ₀² per output and the
//! per-layer weights λ, scored on the validation views and the same views OOD-corrupted), the
//! aleatoric noise and the conformal and isotropic baselines calibrated. Training-time only: an
//! expert read from a file is rebuilt by [`Expert::from_config`] without any of this.

use nalgebra::{DVector, Vector6};
use rayon::prelude::*;

use super::gp::{Gp, build_gp, checked_layer_weights, gp_variances};
use super::{Calibration, Expert, GpConfig, TrainingRecord};
use crate::learned::examples::Examples;
use crate::learned::input::{InputNormalizer, InputParams};
use crate::learned::network::{HeadActivations, OUTPUT_DIM, Regressor};
use crate::learned::ntk::{BayesianLayers, LayerWeights};
use crate::learned::{LearnedError, OutputCoding};
use crate::lie::pose_error;
use crate::task_mode::TaskMode;
use crate::uncertainty::conformal::{CP_MISCOVERAGE, conformal_quantile, conformal_std};
use crate::uncertainty::isotropic::fit_isotropic;
use crate::uncertainty::metrics::auroc;
use crate::uncertainty::{AleatoricNoise, LogLinearNoise, LogLinearParams};

/// The prior variances σ₀² tried per output when [`GpConfig::prior_variance`] is `None`; the one
/// with the lowest calibration NLL (after its own aleatoric fit) is kept.
pub const PRIOR_VARIANCE_GRID: [f64; 6] = [1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0];

/// The relative prior variances λ₁, λ₂ tried for each Bayesian layer below H3 when
/// [`GpConfig::layer_weights`] is `None`: every combination (25 for the whole head). σ₀² is
/// chosen for each; the one whose tr Σ best separates the validation views from the same views
/// OOD-corrupted (AUROC) is kept — the figure the authority's β relies on. Unit weights are
/// tried first and kept on ties (no corrupted views: no evidence to move away from them).
pub const LAYER_WEIGHT_GRID: [f64; 5] = [1e-2, 1e-1, 1.0, 10.0, 100.0];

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

/// The candidates of the layer-weight search for `layers`, unit weights first.
pub(in crate::learned) fn layer_weight_candidates(layers: BayesianLayers) -> Vec<LayerWeights> {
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

/// The maximum-likelihood scale κ of the GP's pose covariances on the validation views: for
/// `Σ_i(κ) = κ Σ_i` the Gaussian NLL `½ Σ (6 ln κ + δᵢᵀΣᵢ⁻¹δᵢ / κ) + const` is least at
/// `κ = mean(δᵢᵀΣᵢ⁻¹δᵢ) / 6`. Clamped to [10⁻³, 10³]; `None` when no view has a finite distance.
fn pose_scale(
    expert: &Expert,
    predictions: &[super::Prediction],
    errors: &[Vector6<f64>],
) -> Option<f64> {
    let distances: Vec<f64> = predictions
        .iter()
        .zip(errors)
        .filter_map(|(p, e)| {
            let sigma =
                crate::lie::Covariance6::new(expert.covariance(p, super::UncertaintyKind::Gp))
                    .ok()?;
            Some(sigma.mahalanobis_sq(e)).filter(|d| d.is_finite())
        })
        .collect();
    if distances.is_empty() {
        return None;
    }
    let kappa = distances.iter().sum::<f64>() / (6.0 * distances.len() as f64);
    Some(kappa.clamp(1e-3, 1e3))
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
                gp_scale: 1.0,
                noise: None,
            },
            beta: None,
            icp: None,
            training,
            train_global,
            gp_state,
        };
        expert.calibrate(validation, None)?;
        Ok(expert)
    }

    /// Fits the noise and the baselines' fixed Σ on `views` (normalised inputs, standardised
    /// targets): σ_n² and γ, the homoscedastic σ_n², the conformal quantile, the isotropic Σ,
    /// with `log_linear` the GP's [`LogLinearNoise`] (else it is cleared), and last κ. β and the
    /// ICP combination are cleared: they were set for the Σ this replaces (`spirit calibrate`).
    /// [`Expert::fit`] calibrates on the training dataset's validation views; a larger
    /// calibration set of its own (another dataset seed) is what the log-linear noise needs —
    /// on 96 views per mode its 20 parameters follow the sample, not the noise.
    pub fn calibrate(
        &mut self,
        views: &Examples,
        log_linear: Option<&LogLinearParams>,
    ) -> Result<(), LearnedError> {
        if views.inputs.is_empty() {
            return Err(LearnedError::Calibration("no calibration views".into()));
        }
        let mut residuals = vec![Vec::new(); OUTPUT_DIM];
        let mut epistemic = vec![Vec::new(); OUTPUT_DIM];
        let mut kernel = vec![Vec::new(); OUTPUT_DIM];
        let mut errors: Vec<Vector6<f64>> = Vec::new();
        let mut predictions = Vec::with_capacity(views.inputs.len());
        let mut features = vec![Vec::new(); OUTPUT_DIM];
        for (x, y) in views.inputs.iter().zip(&views.targets) {
            let p = self.predict_normalised(x)?;
            for o in 0..OUTPUT_DIM {
                residuals[o].push(y[o] - p.output[o]);
                epistemic[o].push(p.epistemic[o]);
                kernel[o].push(p.prior_kernel[o]);
                if log_linear.is_some() {
                    features[o].push(p.noise_features(o).to_vec());
                }
            }
            errors.push(pose_error(&p.partition_from_sensor, &self.coding.decode(y)));
            predictions.push(p);
        }
        let bad = |what: &str| {
            LearnedError::Calibration(format!("{what} could not be fitted (non-finite residuals)"))
        };
        for o in 0..OUTPUT_DIM {
            self.calibration.aleatoric[o] =
                AleatoricNoise::fit(&residuals[o], &epistemic[o], &kernel[o])
                    .ok_or_else(|| bad("aleatoric noise"))?;
            self.calibration.homoscedastic[o] =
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
            self.calibration.conformal_std[o] = conformal_std(q, CP_MISCOVERAGE).max(1e-9);
        }
        self.calibration.noise = match log_linear {
            Some(params) => Some(
                (0..OUTPUT_DIM)
                    .map(|o| {
                        LogLinearNoise::fit(&residuals[o], &epistemic[o], &features[o], params)
                            .ok_or_else(|| bad("the log-linear noise"))
                    })
                    .collect::<Result<_, _>>()?,
            ),
            None => None,
        };
        let iso = fit_isotropic(&errors).ok_or_else(|| bad("the isotropic covariance"))?;
        self.calibration.isotropic = [iso.matrix()[(0, 0)], iso.matrix()[(3, 3)]];
        // κ is the scale of the Σ just fitted, not of one scaled before.
        self.calibration.gp_scale = 1.0;
        self.calibration.gp_scale = pose_scale(self, &predictions, &errors)
            .ok_or_else(|| bad("the GP's pose covariance scale"))?;
        // β and the ICP combination were set for the Σ this replaces.
        self.beta = None;
        self.icp = None;
        Ok(())
    }
}
