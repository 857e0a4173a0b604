//! Bayesian linear regression on fixed features — the GP of the NTK once the network is
//! linearised (paper appendix "Efficient computations", Lee et al. 2022) — in both of its forms:
//!
//! ```text
//! z = φ(x)ᵀ w + ε,   w ~ N(0, σ₀² I),   ε ~ N(0, σ²),   Φ = [φ(x₁)ᵀ; …; φ(x_N)ᵀ]   (N × P)
//!
//! weight space   (N ≥ P):  A = I/σ₀² + ΦᵀΦ/σ²,            var*(x) = φ*ᵀ A⁻¹ φ*
//! function space (N < P):  K = σ₀² ΦΦᵀ,  k* = σ₀² Φ φ*,   var*(x) = σ₀² φ*ᵀφ* − k*ᵀ (K + σ² I)⁻¹ k*
//! ```
//!
//! The two are equal by the Woodbury identity; the cheaper one is chosen from N and P. Both use a
//! Cholesky factor (faer) and triangular solves: `var* = ‖L⁻¹ φ*‖²` resp. `σ₀²‖φ*‖² − ‖L⁻¹k*‖²`, no
//! explicit inverse. The predictive *mean* is the network's own output (the linearisation point),
//! so only the variance is computed here.

use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, Par, Side};

/// Which form of the posterior to build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PosteriorForm {
    /// Weight space when N ≥ P, function space otherwise (the paper's rule).
    Auto,
    /// P × P factor.
    WeightSpace,
    /// N × N factor.
    FunctionSpace,
}

/// Why a posterior could not be formed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpError {
    /// No training rows or no features.
    #[error("the GP needs at least one training row and one feature, got {rows} × {features}")]
    Empty {
        /// N.
        rows: usize,
        /// P.
        features: usize,
    },
    /// A hyper-parameter is not a positive finite number.
    #[error("GP {name} must be a positive finite number, got {value}")]
    BadHyperParameter {
        /// Which one.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A training feature is NaN or infinite.
    #[error("GP training features are non-finite at row {row}")]
    NonFinite {
        /// First offending row.
        row: usize,
    },
    /// Cholesky failed (the matrix is not numerically positive definite).
    #[error("the GP's {form:?} matrix is not positive definite")]
    NotPositiveDefinite {
        /// The form that failed.
        form: PosteriorForm,
    },
    /// A test feature vector of the wrong length.
    #[error("GP test features have length {got}, expected {expected}")]
    WrongLength {
        /// P.
        expected: usize,
        /// What was given.
        got: usize,
    },
}

#[derive(Debug, Clone)]
enum Factor {
    Weight {
        l: Mat<f64>,
    },
    Function {
        phi: Mat<f64>,
        l: Mat<f64>,
    },
    /// Function space from a Gram matrix the caller computed (a closed-form kernel): no Φ.
    Kernel {
        l: Mat<f64>,
    },
}

/// The posterior of one scalar output.
#[derive(Debug, Clone)]
pub struct GpPosterior {
    prior_variance: f64,
    noise_variance: f64,
    features: usize,
    factor: Factor,
}

impl GpPosterior {
    /// Builds the posterior from the N × P training features `phi` (row-major: `phi[i][j]`),
    /// prior variance σ₀² and noise variance σ².
    pub fn fit(
        phi: &[Vec<f64>],
        prior_variance: f64,
        noise_variance: f64,
        form: PosteriorForm,
    ) -> Result<Self, GpError> {
        let n = phi.len();
        let p = phi.first().map_or(0, Vec::len);
        if n == 0 || p == 0 {
            return Err(GpError::Empty {
                rows: n,
                features: p,
            });
        }
        for (name, value) in [
            ("prior variance", prior_variance),
            ("noise variance", noise_variance),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(GpError::BadHyperParameter { name, value });
            }
        }
        for (i, row) in phi.iter().enumerate() {
            if row.len() != p {
                return Err(GpError::WrongLength {
                    expected: p,
                    got: row.len(),
                });
            }
            if row.iter().any(|v| !v.is_finite()) {
                return Err(GpError::NonFinite { row: i });
            }
        }
        let form = match form {
            PosteriorForm::Auto if n >= p => PosteriorForm::WeightSpace,
            PosteriorForm::Auto => PosteriorForm::FunctionSpace,
            f => f,
        };
        let phi_mat = Mat::from_fn(n, p, |i, j| phi[i][j]);
        let factor = if form == PosteriorForm::WeightSpace {
            let mut a = phi_mat.transpose() * &phi_mat;
            for i in 0..p {
                for j in 0..p {
                    a[(i, j)] /= noise_variance;
                }
                a[(i, i)] += 1.0 / prior_variance;
            }
            let llt = a
                .llt(Side::Lower)
                .map_err(|_| GpError::NotPositiveDefinite { form })?;
            Factor::Weight {
                l: llt.L().to_owned(),
            }
        } else {
            let mut k = &phi_mat * phi_mat.transpose();
            for i in 0..n {
                for j in 0..n {
                    k[(i, j)] *= prior_variance;
                }
                k[(i, i)] += noise_variance;
            }
            let llt = k
                .llt(Side::Lower)
                .map_err(|_| GpError::NotPositiveDefinite { form })?;
            Factor::Function {
                phi: phi_mat,
                l: llt.L().to_owned(),
            }
        };
        Ok(Self {
            prior_variance,
            noise_variance,
            features: p,
            factor,
        })
    }

    /// The function-space posterior from the unscaled Gram matrix `gram[i][j] = φ(x_i)ᵀφ(x_j)`
    /// (N × N, symmetric), for kernels evaluated in closed form without forming Φ. `features` is
    /// P, for the record only.
    pub fn fit_gram(
        gram: &[Vec<f64>],
        prior_variance: f64,
        noise_variance: f64,
        features: usize,
    ) -> Result<Self, GpError> {
        let n = gram.len();
        if n == 0 {
            return Err(GpError::Empty { rows: 0, features });
        }
        for (name, value) in [
            ("prior variance", prior_variance),
            ("noise variance", noise_variance),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(GpError::BadHyperParameter { name, value });
            }
        }
        for (i, row) in gram.iter().enumerate() {
            if row.len() != n {
                return Err(GpError::WrongLength {
                    expected: n,
                    got: row.len(),
                });
            }
            if row.iter().any(|v| !v.is_finite()) {
                return Err(GpError::NonFinite { row: i });
            }
        }
        let mut k = Mat::from_fn(n, n, |i, j| prior_variance * gram[i][j]);
        for i in 0..n {
            k[(i, i)] += noise_variance;
        }
        let llt = k
            .llt(Side::Lower)
            .map_err(|_| GpError::NotPositiveDefinite {
                form: PosteriorForm::FunctionSpace,
            })?;
        Ok(Self {
            prior_variance,
            noise_variance,
            features,
            factor: Factor::Kernel {
                l: llt.L().to_owned(),
            },
        })
    }

    /// For a posterior from [`GpPosterior::fit_gram`]: the epistemic variance from the unscaled
    /// kernel values `k(x*, x_i)` (N) and `k(x*, x*)`.
    pub fn epistemic_variance_from_kernel(
        &self,
        k_star: &[f64],
        k_star_star: f64,
    ) -> Result<f64, GpError> {
        let Factor::Kernel { l } = &self.factor else {
            return Err(GpError::WrongLength {
                expected: self.features,
                got: k_star.len(),
            });
        };
        if k_star.len() != l.nrows() {
            return Err(GpError::WrongLength {
                expected: l.nrows(),
                got: k_star.len(),
            });
        }
        let mut v = Mat::from_fn(k_star.len(), 1, |i, _| self.prior_variance * k_star[i]);
        solve_lower_triangular_in_place(l.as_ref(), v.as_mut(), Par::Seq);
        Ok((self.prior_variance * k_star_star - column_norm_sq(&v)).max(0.0))
    }

    /// The form actually built.
    pub fn form(&self) -> PosteriorForm {
        match self.factor {
            Factor::Weight { .. } => PosteriorForm::WeightSpace,
            Factor::Function { .. } | Factor::Kernel { .. } => PosteriorForm::FunctionSpace,
        }
    }

    /// P, the feature length.
    pub fn features(&self) -> usize {
        self.features
    }

    /// σ₀².
    pub fn prior_variance(&self) -> f64 {
        self.prior_variance
    }

    /// σ² used in the posterior.
    pub fn noise_variance(&self) -> f64 {
        self.noise_variance
    }

    /// The prior self-kernel k(x, x) = σ₀² φᵀφ.
    pub fn prior_kernel(&self, phi_star: &[f64]) -> f64 {
        self.prior_variance * phi_star.iter().map(|v| v * v).sum::<f64>()
    }

    /// The epistemic predictive variance var*(x) of the module docs (≥ 0), single-threaded.
    pub fn epistemic_variance(&self, phi_star: &[f64]) -> Result<f64, GpError> {
        if phi_star.len() != self.features {
            return Err(GpError::WrongLength {
                expected: self.features,
                got: phi_star.len(),
            });
        }
        match &self.factor {
            Factor::Weight { l } => {
                let mut v = Mat::from_fn(self.features, 1, |i, _| phi_star[i]);
                solve_lower_triangular_in_place(l.as_ref(), v.as_mut(), Par::Seq);
                Ok(column_norm_sq(&v))
            }
            Factor::Function { phi, l } => {
                let x = Mat::from_fn(self.features, 1, |i, _| phi_star[i]);
                let mut k = phi * &x;
                for i in 0..k.nrows() {
                    k[(i, 0)] *= self.prior_variance;
                }
                solve_lower_triangular_in_place(l.as_ref(), k.as_mut(), Par::Seq);
                Ok((self.prior_kernel(phi_star) - column_norm_sq(&k)).max(0.0))
            }
            Factor::Kernel { .. } => {
                // Without Φ the caller must supply kernel values; φ*ᵀφ* alone cannot give them.
                Err(GpError::WrongLength {
                    expected: 0,
                    got: phi_star.len(),
                })
            }
        }
    }
}

fn column_norm_sq(v: &Mat<f64>) -> f64 {
    (0..v.nrows()).map(|i| v[(i, 0)] * v[(i, 0)]).sum()
}
