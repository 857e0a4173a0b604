//! Input-dependent aleatoric noise, log-linear in features of the view: multiplicative
//! heteroscedasticity (Harvey 1976, "Estimating regression models with multiplicative
//! heteroscedasticity", Econometrica 44(3)), added to a scaled epistemic variance:
//!
//! ```text
//! var(x) = s · var_epistemic(x) + m · exp(b + wᵀ z(x)),   z = (f(x) − μ_f) / σ_f
//! ```
//!
//! `f(x)` are features of the view (for the GP: the network's last hidden layer, ln k(x, x) and
//! ln var_epistemic(x)), standardised on the fitting views; `m` is their mean squared residual,
//! so `b = 0, w = 0` is the homoscedastic start. It is the paper's σ̂²_ε(x) = σ_n² + c(x, x) with
//! a learned c (appendix "Input-dependent aleatoric uncertainty"), and `s` rescales the
//! epistemic term per output, which a single σ₀² grid value and one pose-level scale cannot.
//!
//! Fitted by maximum likelihood of residuals with a ridge penalty on `w`, by Fisher scoring
//! (Harvey's own method): the expected Hessian of `½ (ln v + r²/v)` in `v` is `½ / v²`, so the
//! step solves `(F + μ diag F) Δ = −∇J`, `F = Σ ½ gᵢgᵢᵀ / vᵢ² / n + 2λ P_w`, `gᵢ = ∂vᵢ/∂θ`, with
//! Levenberg–Marquardt damping μ (s may go to 0, where its column of F vanishes). Written by hand: an 18-feature GLM fit per output is the
//! product's own numerics and needs no optimisation framework.

use nalgebra::{DMatrix, DVector};

/// A fitted noise model of one output.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LogLinearNoise {
    /// s, the factor on the epistemic variance.
    pub epistemic_scale: f64,
    /// m, the mean squared residual of the fitting views (output units²).
    pub variance_scale: f64,
    /// b.
    pub bias: f64,
    /// w, one per feature.
    pub weights: Vec<f64>,
    /// μ_f of the fitting views.
    pub feature_mean: Vec<f64>,
    /// σ_f of the fitting views (1 where a feature was constant).
    pub feature_std: Vec<f64>,
    /// The least `b + wᵀz` over the fitting views: the noise never falls below what the
    /// fitting views showed, however far a new view's features lie outside theirs.
    pub min_log_factor: f64,
}

/// Fit settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogLinearParams {
    /// λ, the ridge weight on ‖w‖² added to the mean NLL (features are standardised).
    pub ridge: f64,
    /// Fisher-scoring iterations at most.
    pub max_iterations: usize,
}

impl Default for LogLinearParams {
    fn default() -> Self {
        Self {
            ridge: 1e-2,
            max_iterations: 500,
        }
    }
}

/// exp() of the log factor is capped here: e²⁰ ≈ 5·10⁸ times the calibration residual is far
/// past any view still worth guiding on, and keeps every variance finite.
const MAX_LOG_FACTOR: f64 = 20.0;

impl LogLinearNoise {
    /// `b + wᵀz(f)` clamped to `[min_log_factor, 20]`; `None` when `features` has the wrong
    /// length or is not finite.
    fn log_factor(&self, features: &[f64]) -> Option<f64> {
        if features.len() != self.weights.len() || features.iter().any(|f| !f.is_finite()) {
            return None;
        }
        let eta = self.bias
            + features
                .iter()
                .zip(&self.weights)
                .zip(self.feature_mean.iter().zip(&self.feature_std))
                .map(|((f, w), (m, s))| w * (f - m) / s)
                .sum::<f64>();
        // max then min, not clamp: a fitted floor above the cap must not panic.
        Some(eta.max(self.min_log_factor).min(MAX_LOG_FACTOR))
    }

    /// The aleatoric part `m · exp(b + wᵀz)` (output units²); `None` for features of the wrong
    /// length or non-finite ones (a caller in the control path then treats Σ as unknown).
    pub fn aleatoric_variance(&self, features: &[f64]) -> Option<f64> {
        Some(self.variance_scale * self.log_factor(features)?.exp())
    }

    /// The total predictive variance `s · epistemic + m · exp(b + wᵀz)`.
    pub fn total_variance(&self, epistemic: f64, features: &[f64]) -> Option<f64> {
        Some(self.epistemic_scale * epistemic.max(0.0) + self.aleatoric_variance(features)?)
    }

    /// Whether this model reads `features` features and its numbers can give a variance:
    /// matching lengths, s ≥ 0, m > 0, σ_f > 0, all finite (what a file must hold).
    pub fn is_well_formed(&self, features: usize) -> bool {
        let finite = [
            self.epistemic_scale,
            self.variance_scale,
            self.bias,
            self.min_log_factor,
        ]
        .iter()
        .chain(&self.weights)
        .chain(&self.feature_mean)
        .chain(&self.feature_std)
        .all(|v| v.is_finite());
        finite
            && self.weights.len() == features
            && self.feature_mean.len() == features
            && self.feature_std.len() == features
            && self.epistemic_scale >= 0.0
            && self.variance_scale > 0.0
            && self.feature_std.iter().all(|s| *s > 0.0)
    }

    /// The mean Gaussian NLL `½ (ln v + r²/v)` (without ½ ln 2π) of residuals under this model;
    /// `None` for mismatched lengths or features this model cannot read.
    pub fn mean_nll(
        &self,
        residuals: &[f64],
        epistemic: &[f64],
        features: &[Vec<f64>],
    ) -> Option<f64> {
        if residuals.is_empty()
            || epistemic.len() != residuals.len()
            || features.len() != residuals.len()
        {
            return None;
        }
        let mut sum = 0.0;
        for ((r, e), f) in residuals.iter().zip(epistemic).zip(features) {
            let v = self.total_variance(*e, f)?;
            sum += 0.5 * (v.ln() + r * r / v);
        }
        Some(sum / residuals.len() as f64)
    }

    /// Maximum-likelihood fit on residuals `r_i` with their epistemic variances and features
    /// (one row per view). `None` when the inputs are empty, of different lengths or
    /// non-finite, or the fit does not converge to finite values.
    pub fn fit(
        residuals: &[f64],
        epistemic: &[f64],
        features: &[Vec<f64>],
        params: &LogLinearParams,
    ) -> Option<Self> {
        let n = residuals.len();
        let d = features.first().map_or(0, Vec::len);
        if n == 0
            || epistemic.len() != n
            || features.len() != n
            || features.iter().any(|f| f.len() != d)
        {
            return None;
        }
        if residuals
            .iter()
            .chain(epistemic)
            .chain(features.iter().flatten())
            .any(|v| !v.is_finite())
        {
            return None;
        }
        let nf = n as f64;
        let feature_mean: Vec<f64> = (0..d)
            .map(|j| features.iter().map(|f| f[j]).sum::<f64>() / nf)
            .collect();
        let feature_std: Vec<f64> = (0..d)
            .map(|j| {
                let var = features
                    .iter()
                    .map(|f| (f[j] - feature_mean[j]).powi(2))
                    .sum::<f64>()
                    / nf;
                if var > 1e-24 { var.sqrt() } else { 1.0 }
            })
            .collect();
        let z = DMatrix::from_fn(n, d, |i, j| {
            (features[i][j] - feature_mean[j]) / feature_std[j]
        });
        let m = (residuals.iter().map(|r| r * r).sum::<f64>() / nf).max(1e-300);
        let e: Vec<f64> = epistemic.iter().map(|v| v.max(0.0)).collect();
        let r2: Vec<f64> = residuals.iter().map(|r| r * r).collect();
        // θ = (ln s, b, w).
        let p = 2 + d;
        let etas =
            |theta: &DVector<f64>| -> DVector<f64> { (&z * theta.rows(2, d)).add_scalar(theta[1]) };
        let objective = |theta: &DVector<f64>| -> f64 {
            let s = theta[0].exp();
            let eta = etas(theta);
            let nll: f64 = (0..n)
                .map(|i| {
                    let v = s * e[i] + m * eta[i].min(700.0).exp();
                    0.5 * (v.ln() + r2[i] / v)
                })
                .sum::<f64>()
                / nf;
            nll + params.ridge * theta.rows(2, d).norm_squared()
        };
        // The likelihood is not convex: s·e and a power of e (through the ln e feature) can
        // explain the same residuals, and a start at s = 1 can stop at w = 0. Two starts, the
        // homoscedastic one and one without the epistemic term (s = e⁻³⁰), keep the better.
        let descend = |start: DVector<f64>| -> (DVector<f64>, f64) {
            let mut theta = start;
            let mut value = objective(&theta);
            let mut damping = 1e-3;
            for _ in 0..params.max_iterations {
                let s = theta[0].exp();
                let eta = etas(&theta);
                let mut grad = DVector::zeros(p);
                let mut fisher = DMatrix::zeros(p, p);
                let mut g = DVector::zeros(p);
                for i in 0..n {
                    let a = m * eta[i].min(700.0).exp();
                    let v = s * e[i] + a;
                    g[0] = s * e[i];
                    g[1] = a;
                    for j in 0..d {
                        g[2 + j] = a * z[(i, j)];
                    }
                    let dv = 0.5 * (1.0 / v - r2[i] / (v * v)) / nf;
                    grad.axpy(dv, &g, 1.0);
                    fisher.ger(0.5 / (v * v) / nf, &g, &g, 1.0);
                }
                for j in 0..d {
                    grad[2 + j] += 2.0 * params.ridge * theta[2 + j];
                    fisher[(2 + j, 2 + j)] += 2.0 * params.ridge;
                }
                // Levenberg–Marquardt damping of the scoring step: where s → 0 its column of the
                // Fisher matrix vanishes and an undamped step in ln s would be unbounded, and a step
                // that overshoots is retried shorter and more like gradient descent.
                let floor = 1e-9 * (fisher.trace() / p as f64).max(1e-300);
                let mut accepted = None;
                while damping < 1e12 {
                    let mut a = fisher.clone();
                    for k in 0..p {
                        a[(k, k)] += damping * (fisher[(k, k)] + floor);
                    }
                    if let Some(step) = a.cholesky().map(|c| -c.solve(&grad)) {
                        let candidate = &theta + &step;
                        let v = objective(&candidate);
                        if v.is_finite() && v < value {
                            accepted = Some(value - v);
                            theta = candidate;
                            value = v;
                            damping = (damping / 3.0).max(1e-9);
                            break;
                        }
                    }
                    damping *= 10.0;
                }
                let converged = grad.amax() < 1e-10;
                match accepted {
                    Some(decrease) if !(converged && decrease < 1e-15 * (1.0 + value.abs())) => {}
                    _ => break,
                }
            }
            (theta, value)
        };
        let mut without_epistemic = DVector::zeros(p);
        without_epistemic[0] = -30.0;
        let (a, va) = descend(DVector::zeros(p));
        let (b, vb) = descend(without_epistemic);
        let theta = if vb < va { b } else { a };
        if !theta.iter().all(|v| v.is_finite()) {
            return None;
        }
        let min_log_factor = etas(&theta).min();
        Some(Self {
            epistemic_scale: theta[0].exp(),
            variance_scale: m,
            bias: theta[1],
            weights: theta.rows(2, d).iter().copied().collect(),
            feature_mean,
            feature_std,
            min_log_factor,
        })
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal, Uniform};

    use super::*;

    /// Views drawn from `v = s e + exp(c + wᵀf)` with standard-normal features.
    fn sample(
        n: usize,
        s: f64,
        c: f64,
        w: &[f64],
        seed: u64,
    ) -> (Vec<f64>, Vec<f64>, Vec<Vec<f64>>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, 1.0).expect("unit normal");
        let uniform = Uniform::new(0.1, 1.0).expect("range");
        let mut r = Vec::new();
        let mut e = Vec::new();
        let mut f = Vec::new();
        for _ in 0..n {
            let fi: Vec<f64> = (0..w.len()).map(|_| normal.sample(&mut rng)).collect();
            let ei = uniform.sample(&mut rng);
            let v = s * ei + (c + fi.iter().zip(w).map(|(a, b)| a * b).sum::<f64>()).exp();
            r.push(v.sqrt() * normal.sample(&mut rng));
            e.push(ei);
            f.push(fi);
        }
        (r, e, f)
    }

    #[test]
    fn the_fit_recovers_the_noise_it_was_drawn_from() {
        let (r, e, f) = sample(8000, 2.0, -0.4, &[0.8, -0.5, 0.0], 7);
        let params = LogLinearParams {
            ridge: 0.0,
            ..Default::default()
        };
        let fit = LogLinearNoise::fit(&r, &e, &f, &params).expect("fit");
        assert!(
            (fit.epistemic_scale - 2.0).abs() < 0.3,
            "s = {}",
            fit.epistemic_scale
        );
        // Weights are per standardised feature; the features are already close to standard.
        for (got, want) in fit.weights.iter().zip([0.8, -0.5, 0.0]) {
            assert!((got - want).abs() < 0.08, "w = {:?}", fit.weights);
        }
        // The noise at f = 0 (≈ the features' mean): exp(c).
        let at_zero = fit.aleatoric_variance(&[0.0, 0.0, 0.0]).expect("features");
        assert!((at_zero.ln() - -0.4).abs() < 0.15, "exp(c) = {at_zero}");
    }

    #[test]
    fn the_fit_is_a_minimum_of_the_likelihood() {
        let (r, e, f) = sample(3000, 0.5, 0.2, &[0.6, 0.3], 11);
        let params = LogLinearParams {
            ridge: 0.0,
            ..Default::default()
        };
        let fit = LogLinearNoise::fit(&r, &e, &f, &params).expect("fit");
        let best = fit.mean_nll(&r, &e, &f).expect("nll");
        // Each parameter moved either way (finite differences of the objective) does worse.
        for k in 0..4 {
            for h in [-1e-3, 1e-3] {
                let mut moved = fit.clone();
                match k {
                    0 => moved.epistemic_scale *= 1.0 + h,
                    1 => moved.bias += h,
                    _ => moved.weights[k - 2] += h,
                }
                moved.min_log_factor = f64::NEG_INFINITY;
                let nll = moved.mean_nll(&r, &e, &f).expect("nll");
                assert!(
                    nll >= best - 1e-12,
                    "parameter {k} moved by {h}: {nll} < {best}"
                );
            }
        }
        // And it beats the homoscedastic model (w = 0) it started from.
        let mut flat = fit.clone();
        flat.weights.iter_mut().for_each(|w| *w = 0.0);
        flat.min_log_factor = f64::NEG_INFINITY;
        assert!(best < flat.mean_nll(&r, &e, &f).expect("nll") - 0.01);
    }

    #[test]
    fn constant_noise_gets_no_weights() {
        let (r, e, f) = sample(6000, 1.0, 0.0, &[0.0, 0.0], 3);
        let fit = LogLinearNoise::fit(&r, &e, &f, &LogLinearParams::default()).expect("fit");
        assert!(
            fit.weights.iter().all(|w| w.abs() < 0.05),
            "w = {:?}",
            fit.weights
        );
    }

    #[test]
    fn bad_input_is_refused_not_fitted() {
        let p = LogLinearParams::default();
        assert!(LogLinearNoise::fit(&[], &[], &[], &p).is_none());
        assert!(LogLinearNoise::fit(&[1.0], &[0.1, 0.2], &[vec![0.0]], &p).is_none());
        assert!(LogLinearNoise::fit(&[f64::NAN], &[0.1], &[vec![0.0]], &p).is_none());
        assert!(LogLinearNoise::fit(&[1.0, 2.0], &[0.1, 0.2], &[vec![0.0], vec![]], &p).is_none());
        let (r, e, f) = sample(100, 1.0, 0.0, &[0.5], 5);
        let fit = LogLinearNoise::fit(&r, &e, &f, &p).expect("fit");
        assert!(
            fit.total_variance(0.1, &[0.0, 1.0]).is_none(),
            "wrong feature count"
        );
        assert!(
            fit.total_variance(0.1, &[f64::NAN]).is_none(),
            "NaN feature"
        );
        // Features far outside the fitting views' never shrink the noise below its floor.
        let floor = fit.variance_scale * fit.min_log_factor.exp();
        let far = if fit.weights[0] > 0.0 { -1e6 } else { 1e6 };
        let v = fit.aleatoric_variance(&[far]).expect("finite");
        assert!((v - floor).abs() <= 1e-12 * floor, "{v} vs floor {floor}");
    }
}
