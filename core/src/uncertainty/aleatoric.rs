//! Aleatoric noise per output (paper appendix "Input-dependent aleatoric uncertainty"):
//!
//! ```text
//! var(x) = var_epistemic(x) + σ̂²_ε(x),   σ̂²_ε(x) = σ_n² + c(x, x),   c(x, x) = γ · k(x, x)
//! ```
//!
//! The paper leaves the correction c open (it follows Zhu et al. 2025); spirit's choice is the
//! prior NTK self-kernel k(x, x) = σ₀² φ(x)ᵀφ(x) scaled by γ ≥ 0: it grows with the size of the
//! tangent features, which is where occlusion, partial overlap and corrupted correspondences put
//! an input, and γ = 0 recovers the homoscedastic model. (σ_n², γ) are fitted by maximum
//! likelihood of the calibration residuals on a logarithmic grid (61 × 62 points, a decade every
//! 10 steps): deterministic, and the likelihood is one-dimensional enough per axis that a grid
//! at 26 % steps is within the calibration slice's own sampling error.

/// Fitted noise of one output.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AleatoricNoise {
    /// σ_n² (output units²).
    pub noise_variance: f64,
    /// γ, the weight of the prior self-kernel in c(x, x).
    pub kernel_scale: f64,
}

impl AleatoricNoise {
    /// σ̂²_ε(x) + the epistemic part: the total predictive variance.
    pub fn total_variance(&self, epistemic: f64, prior_kernel: f64) -> f64 {
        epistemic + self.noise_variance + self.kernel_scale * prior_kernel
    }

    /// Maximum-likelihood fit on calibration residuals `r_i` with their epistemic variances and
    /// prior self-kernels. `None` when the inputs are empty, of different lengths, or non-finite.
    pub fn fit(residuals: &[f64], epistemic: &[f64], prior_kernel: &[f64]) -> Option<Self> {
        Self::fit_with(residuals, epistemic, prior_kernel, true)
    }

    /// The homoscedastic fit: γ = 0, σ_n² by maximum likelihood alone.
    pub fn fit_homoscedastic(residuals: &[f64], epistemic: &[f64]) -> Option<Self> {
        let zeros = vec![0.0; residuals.len()];
        Self::fit_with(residuals, epistemic, &zeros, false)
    }

    fn fit_with(
        residuals: &[f64],
        epistemic: &[f64],
        prior_kernel: &[f64],
        with_kernel: bool,
    ) -> Option<Self> {
        let n = residuals.len();
        if n == 0 || epistemic.len() != n || prior_kernel.len() != n {
            return None;
        }
        if residuals
            .iter()
            .chain(epistemic)
            .chain(prior_kernel)
            .any(|v| !v.is_finite())
        {
            return None;
        }
        let mean_sq = (residuals.iter().map(|r| r * r).sum::<f64>() / n as f64).max(1e-300);
        let mean_k = (prior_kernel.iter().sum::<f64>() / n as f64).max(1e-300);
        let step = |k: i32| 10f64.powf(f64::from(k) / 10.0);
        let nll = |noise: f64, gamma: f64| -> f64 {
            residuals
                .iter()
                .zip(epistemic)
                .zip(prior_kernel)
                .map(|((r, e), k)| {
                    let v = (e + noise + gamma * k).max(1e-300);
                    0.5 * (v.ln() + r * r / v)
                })
                .sum()
        };
        let gammas = std::iter::once(0.0).chain(
            (-40..=20)
                .map(|k| mean_sq / mean_k * step(k))
                .filter(|_| with_kernel),
        );
        let mut best = (f64::INFINITY, 0.0, 0.0);
        for gamma in gammas {
            for k in -40..=20 {
                let noise = mean_sq * step(k);
                let value = nll(noise, gamma);
                // Strictly better only: ties keep the earlier, smaller γ and σ_n².
                if value < best.0 {
                    best = (value, noise, gamma);
                }
            }
        }
        Some(Self {
            noise_variance: best.1,
            kernel_scale: best.2,
        })
    }
}
