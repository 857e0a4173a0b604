//! Deep evidential regression (Amini, Schwarting, Soleimany & Rus, NeurIPS 2020): a
//! Normal-Inverse-Gamma head `(γ, ν, α, β)` per output, trained with the evidential loss
//!
//! ```text
//! NLL = ½ ln(π/ν) − α ln Ω + (α + ½) ln(ν (y − γ)² + Ω) + ln Γ(α) − ln Γ(α + ½),  Ω = 2β(1 + ν)
//! L   = NLL + λ |y − γ| (2ν + α)
//! ```
//!
//! with the Student-t predictive variance `β (1 + ν) / (ν (α − 1))`. Here the head is linear on
//! a fixed feature (the regressor's last hidden layer: "the same backbone", frozen), so it is
//! fitted by full-batch Adam with the closed-form gradient below (checked against finite
//! differences) — pure numerics, no tensor library.
//!
//! Positivity: `ν = softplus(o_ν) + ε`, `α = softplus(o_α) + 1 + ε` (so the variance exists),
//! `β = softplus(o_β) + ε`.

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const EPS: f64 = 1e-6;

/// Training settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvidentialParams {
    /// Weight of the evidence regulariser λ (Amini et al. use 0.01–0.1).
    pub lambda: f64,
    /// Full-batch Adam steps.
    pub steps: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Seed of the weight initialisation.
    pub seed: u64,
}

impl Default for EvidentialParams {
    fn default() -> Self {
        Self {
            lambda: 0.01,
            steps: 3000,
            learning_rate: 0.01,
            seed: 0,
        }
    }
}

/// A fitted linear NIG head for `outputs` targets on `inputs` features (standardised inside).
#[derive(Debug, Clone, PartialEq)]
pub struct EvidentialHead {
    mean: DVector<f64>,
    scale: DVector<f64>,
    /// `4·outputs × inputs`: rows `[γ; o_ν; o_α; o_β]` per output block.
    weight: DMatrix<f64>,
    bias: DVector<f64>,
    outputs: usize,
}

/// The NIG parameters of one output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nig {
    /// Mean γ.
    pub gamma: f64,
    /// Virtual observations ν > 0.
    pub nu: f64,
    /// Shape α > 1.
    pub alpha: f64,
    /// Scale β > 0.
    pub beta: f64,
}

impl Nig {
    /// Student-t predictive variance `β (1 + ν) / (ν (α − 1))`.
    pub fn predictive_variance(&self) -> f64 {
        self.beta * (1.0 + self.nu) / (self.nu * (self.alpha - 1.0))
    }

    /// Epistemic part `β / (ν (α − 1))` (the variance of the mean).
    pub fn epistemic_variance(&self) -> f64 {
        self.beta / (self.nu * (self.alpha - 1.0))
    }
}

fn softplus(x: f64) -> f64 {
    if x > 30.0 { x } else { x.exp().ln_1p() }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn softplus_inverse(y: f64) -> f64 {
    y.exp_m1().ln()
}

/// ln Γ(x) for x > 0: recurrence up to x ≥ 10, then Stirling's series to z⁻⁷ (error there
/// below 1e-12).
pub fn ln_gamma(x: f64) -> f64 {
    let mut shift = 0.0;
    let mut z = x;
    while z < 10.0 {
        shift -= z.ln();
        z += 1.0;
    }
    let z2 = z * z;
    shift + (z - 0.5) * z.ln() - z + 0.5 * std::f64::consts::TAU.ln() + 1.0 / (12.0 * z)
        - 1.0 / (360.0 * z * z2)
        + 1.0 / (1260.0 * z2 * z2 * z)
        - 1.0 / (1680.0 * z2 * z2 * z2 * z)
}

/// ψ(x) = d ln Γ / dx for x > 0: recurrence up to x ≥ 10, then the asymptotic series to z⁻⁸.
pub fn digamma(x: f64) -> f64 {
    let mut shift = 0.0;
    let mut z = x;
    while z < 10.0 {
        shift -= 1.0 / z;
        z += 1.0;
    }
    let z2 = 1.0 / (z * z);
    shift + z.ln()
        - 0.5 / z
        - z2 * (1.0 / 12.0 - z2 * (1.0 / 120.0 - z2 * (1.0 / 252.0 - z2 / 240.0)))
}

/// The NIG parameters from raw head outputs `[o_γ, o_ν, o_α, o_β]`.
pub fn nig_from_raw(o: [f64; 4]) -> Nig {
    Nig {
        gamma: o[0],
        nu: softplus(o[1]) + EPS,
        alpha: softplus(o[2]) + 1.0 + EPS,
        beta: softplus(o[3]) + EPS,
    }
}

/// The evidential loss of one target `y` and its gradient with respect to the raw outputs.
pub fn loss_and_gradient(o: [f64; 4], y: f64, lambda: f64) -> (f64, [f64; 4]) {
    let Nig {
        gamma,
        nu,
        alpha,
        beta,
    } = nig_from_raw(o);
    let e = y - gamma;
    let omega = 2.0 * beta * (1.0 + nu);
    let s = nu * e * e + omega;
    let nll = 0.5 * (std::f64::consts::PI / nu).ln() - alpha * omega.ln()
        + (alpha + 0.5) * s.ln()
        + ln_gamma(alpha)
        - ln_gamma(alpha + 0.5);
    let reg = lambda * e.abs() * (2.0 * nu + alpha);
    let d_gamma = (alpha + 0.5) * (-2.0 * nu * e) / s - lambda * e.signum() * (2.0 * nu + alpha);
    let d_nu = -0.5 / nu - alpha * 2.0 * beta / omega
        + (alpha + 0.5) * (e * e + 2.0 * beta) / s
        + 2.0 * lambda * e.abs();
    let d_alpha = -omega.ln() + s.ln() + digamma(alpha) - digamma(alpha + 0.5) + lambda * e.abs();
    let d_beta = -alpha * 2.0 * (1.0 + nu) / omega + (alpha + 0.5) * 2.0 * (1.0 + nu) / s;
    (
        nll + reg,
        [
            d_gamma,
            d_nu * sigmoid(o[1]),
            d_alpha * sigmoid(o[2]),
            d_beta * sigmoid(o[3]),
        ],
    )
}

impl EvidentialHead {
    /// Fits the head on `features` (one per view) and `targets` (`outputs` values per view) by
    /// full-batch Adam on the mean evidential loss. `None` without data or with non-finite input.
    pub fn fit(
        features: &[DVector<f64>],
        targets: &[Vec<f64>],
        params: &EvidentialParams,
    ) -> Option<Self> {
        let n = features.len();
        let d = features.first()?.len();
        let outputs = targets.first()?.len();
        if n != targets.len()
            || features
                .iter()
                .any(|f| f.len() != d || f.iter().any(|v| !v.is_finite()))
            || targets
                .iter()
                .any(|t| t.len() != outputs || t.iter().any(|v| !v.is_finite()))
        {
            return None;
        }
        let mean = features.iter().fold(DVector::zeros(d), |a, f| a + f) / n as f64;
        let scale = features
            .iter()
            .fold(DVector::zeros(d), |a: DVector<f64>, f| {
                a + (f - &mean).map(|v| v * v)
            })
            .map(|v| (v / n as f64).sqrt().max(1e-6));
        let x: Vec<DVector<f64>> = features
            .iter()
            .map(|f| (f - &mean).component_div(&scale))
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let init = Normal::new(0.0, 0.01).ok()?;
        let rows = 4 * outputs;
        let mut weight = DMatrix::from_fn(rows, d, |_, _| init.sample(&mut rng));
        let mut bias = DVector::zeros(rows);
        for k in 0..outputs {
            let t_mean = targets.iter().map(|t| t[k]).sum::<f64>() / n as f64;
            bias[4 * k] = t_mean;
            bias[4 * k + 1] = softplus_inverse(1.0);
            bias[4 * k + 2] = softplus_inverse(1.0);
            bias[4 * k + 3] = softplus_inverse(1.0);
        }
        let (mut mw, mut vw) = (DMatrix::zeros(rows, d), DMatrix::zeros(rows, d));
        let (mut mb, mut vb) = (DVector::zeros(rows), DVector::zeros(rows));
        let (b1, b2) = (0.9f64, 0.999f64);
        for step in 1..=params.steps {
            let mut gw = DMatrix::<f64>::zeros(rows, d);
            let mut gb = DVector::<f64>::zeros(rows);
            for (xi, ti) in x.iter().zip(targets) {
                let o = &weight * xi + &bias;
                for k in 0..outputs {
                    let raw = [o[4 * k], o[4 * k + 1], o[4 * k + 2], o[4 * k + 3]];
                    let (_, g) = loss_and_gradient(raw, ti[k], params.lambda);
                    for (j, gj) in g.iter().enumerate() {
                        let r = 4 * k + j;
                        gb[r] += gj;
                        for c in 0..d {
                            gw[(r, c)] += gj * xi[c];
                        }
                    }
                }
            }
            gw /= n as f64;
            gb /= n as f64;
            mw = &mw * b1 + &gw * (1.0 - b1);
            vw = &vw * b2 + gw.map(|g| g * g) * (1.0 - b2);
            mb = &mb * b1 + &gb * (1.0 - b1);
            vb = &vb * b2 + gb.map(|g| g * g) * (1.0 - b2);
            let (c1, c2) = (1.0 - b1.powi(step as i32), 1.0 - b2.powi(step as i32));
            let lr = params.learning_rate;
            weight -= mw.zip_map(&vw, |m, v| lr * (m / c1) / ((v / c2).sqrt() + 1e-8));
            bias -= mb.zip_map(&vb, |m, v| lr * (m / c1) / ((v / c2).sqrt() + 1e-8));
        }
        Some(Self {
            mean,
            scale,
            weight,
            bias,
            outputs,
        })
    }

    /// The NIG parameters of every output for one feature vector (`None` if it is malformed).
    pub fn predict(&self, feature: &DVector<f64>) -> Option<Vec<Nig>> {
        if feature.len() != self.mean.len() || feature.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let x = (feature - &self.mean).component_div(&self.scale);
        let o = &self.weight * x + &self.bias;
        Some(
            (0..self.outputs)
                .map(|k| nig_from_raw([o[4 * k], o[4 * k + 1], o[4 * k + 2], o[4 * k + 3]]))
                .collect(),
        )
    }

    /// The mean evidential loss on a data set (for tests and diagnostics).
    pub fn mean_loss(&self, features: &[DVector<f64>], targets: &[Vec<f64>], lambda: f64) -> f64 {
        let mut total = 0.0;
        let mut count = 0usize;
        for (f, t) in features.iter().zip(targets) {
            let x = (f - &self.mean).component_div(&self.scale);
            let o = &self.weight * x + &self.bias;
            for (k, y) in t.iter().enumerate() {
                let raw = [o[4 * k], o[4 * k + 1], o[4 * k + 2], o[4 * k + 3]];
                total += loss_and_gradient(raw, *y, lambda).0;
                count += 1;
            }
        }
        total / count.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn ln_gamma_and_digamma_match_published_values() {
        // Γ(1) = 1, Γ(½) = √π, Γ(5) = 24; ψ(1) = −γ_E, ψ(½) = −γ_E − 2 ln 2.
        let euler = 0.577_215_664_901_532_9;
        assert!((ln_gamma(1.0)).abs() < 1e-10);
        assert!((ln_gamma(0.5) - std::f64::consts::PI.sqrt().ln()).abs() < 1e-10);
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-10);
        assert!((digamma(1.0) + euler).abs() < 1e-10);
        assert!((digamma(0.5) + euler + 2.0 * 2f64.ln()).abs() < 1e-10);
        // ψ is the derivative of ln Γ.
        for x in [0.7, 1.3, 2.5, 9.0] {
            // ln Γ is good to ~1e-12, so a wider step keeps rounding out of the difference.
            let h = 1e-4;
            let fd = (ln_gamma(x + h) - ln_gamma(x - h)) / (2.0 * h);
            assert!(
                (fd - digamma(x)).abs() < 1e-6,
                "ψ({x}): {fd} vs {}",
                digamma(x)
            );
        }
    }

    #[test]
    fn the_gradient_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let o: [f64; 4] = std::array::from_fn(|_| rng.random_range(-2.0..2.0));
            let y = rng.random_range(-3.0..3.0);
            let (_, g) = loss_and_gradient(o, y, 0.05);
            for j in 0..4 {
                let h = 1e-6;
                let (mut up, mut down) = (o, o);
                up[j] += h;
                down[j] -= h;
                let fd = (loss_and_gradient(up, y, 0.05).0 - loss_and_gradient(down, y, 0.05).0)
                    / (2.0 * h);
                assert!(
                    (fd - g[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "∂/∂o{j}: {fd} vs {}",
                    g[j]
                );
            }
        }
    }

    /// Data with known heteroscedastic noise: the fitted head's mean follows the trend and its
    /// predictive variance grows where the noise does.
    #[test]
    fn the_fitted_head_tracks_mean_and_noise() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let normal = Normal::new(0.0, 1.0).expect("normal");
        let (mut features, mut targets) = (Vec::new(), Vec::new());
        for _ in 0..600 {
            let u: f64 = rng.random_range(0.0..1.0);
            let sigma = 0.05 + 0.5 * u;
            features.push(DVector::from_vec(vec![u, u * u]));
            targets.push(vec![2.0 * u - 1.0 + sigma * normal.sample(&mut rng)]);
        }
        let params = EvidentialParams::default();
        let head = EvidentialHead::fit(&features, &targets, &params).expect("fit");
        let at = |u: f64| {
            head.predict(&DVector::from_vec(vec![u, u * u]))
                .expect("predict")[0]
        };
        let (lo, hi) = (at(0.1), at(0.9));
        assert!(
            (lo.gamma - (-0.8)).abs() < 0.15,
            "mean at 0.1: {}",
            lo.gamma
        );
        assert!((hi.gamma - 0.8).abs() < 0.2, "mean at 0.9: {}", hi.gamma);
        assert!(
            hi.predictive_variance() > 3.0 * lo.predictive_variance(),
            "variance grows with the noise: {} vs {}",
            lo.predictive_variance(),
            hi.predictive_variance()
        );
        // Training lowered the loss from the initial head's.
        let untrained = EvidentialHead::fit(
            &features,
            &targets,
            &EvidentialParams { steps: 0, ..params },
        )
        .expect("initial");
        assert!(
            head.mean_loss(&features, &targets, 0.01)
                < untrained.mean_loss(&features, &targets, 0.01)
        );
        assert!(EvidentialHead::fit(&[], &[], &params).is_none());
        let nan = vec![DVector::from_vec(vec![f64::NAN, 0.0])];
        assert!(EvidentialHead::fit(&nan, &[vec![0.0]], &params).is_none());
    }
}
