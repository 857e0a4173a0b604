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
    /// Deterministic training conditional on M inducing inputs: factors of K_mm and of
    /// K_mm + σ⁻² K_mn K_nm.
    Sparse {
        l_m: Mat<f64>,
        l_b: Mat<f64>,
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
        check_hyper_parameters(prior_variance, noise_variance)?;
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

    /// The function-space posterior from the unscaled Gram matrix `gram(i, j) = φ(x_i)ᵀφ(x_j)`
    /// (N × N, symmetric), for kernels evaluated in closed form without forming Φ. `features` is
    /// P, for the record only.
    pub fn fit_gram(
        n: usize,
        gram: impl Fn(usize, usize) -> f64,
        prior_variance: f64,
        noise_variance: f64,
        features: usize,
    ) -> Result<Self, GpError> {
        if n == 0 {
            return Err(GpError::Empty { rows: 0, features });
        }
        check_hyper_parameters(prior_variance, noise_variance)?;
        let mut k = Mat::from_fn(n, n, |i, j| prior_variance * gram(i, j));
        for i in 0..n {
            if (0..n).any(|j| !k[(i, j)].is_finite()) {
                return Err(GpError::NonFinite { row: i });
            }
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

    /// The sparse (DTC, Quiñonero-Candela & Rasmussen 2005, eq. 20) posterior on M inducing
    /// inputs chosen among the N training inputs, from the unscaled Gram blocks `gram_mm(a, b)`
    /// (M × M) and `gram_mn(a, i)` (M × N):
    ///
    /// ```text
    /// var*(x) = k** − k*ᵀ K_mm⁻¹ k* + k*ᵀ (K_mm + σ⁻² K_mn K_nm)⁻¹ k*      (k* over the M inputs)
    /// ```
    ///
    /// O(M²) per prediction instead of O(N²), all N training views still informing the posterior;
    /// equal to the exact GP when the inducing inputs are all the training inputs (tested). A
    /// jitter of 1e-10 × the mean diagonal keeps K_mm numerically positive definite.
    pub fn fit_sparse(
        m: usize,
        n: usize,
        gram_mm: impl Fn(usize, usize) -> f64,
        gram_mn: impl Fn(usize, usize) -> f64,
        prior_variance: f64,
        noise_variance: f64,
        features: usize,
    ) -> Result<Self, GpError> {
        if m == 0 || n == 0 {
            return Err(GpError::Empty { rows: n, features });
        }
        check_hyper_parameters(prior_variance, noise_variance)?;
        let mut k_mm = Mat::from_fn(m, m, |a, b| prior_variance * gram_mm(a, b));
        let k_mn = Mat::from_fn(m, n, |a, i| prior_variance * gram_mn(a, i));
        for a in 0..m {
            if (0..n).any(|i| !k_mn[(a, i)].is_finite())
                || (0..m).any(|b| !k_mm[(a, b)].is_finite())
            {
                return Err(GpError::NonFinite { row: a });
            }
        }
        let jitter = 1e-10 * (0..m).map(|a| k_mm[(a, a)]).sum::<f64>() / m as f64;
        for a in 0..m {
            k_mm[(a, a)] += jitter;
        }
        let mut b = &k_mn * k_mn.transpose();
        for a in 0..m {
            for c in 0..m {
                b[(a, c)] = k_mm[(a, c)] + b[(a, c)] / noise_variance;
            }
        }
        let bad = || GpError::NotPositiveDefinite {
            form: PosteriorForm::FunctionSpace,
        };
        let l_m = k_mm.llt(Side::Lower).map_err(|_| bad())?.L().to_owned();
        let l_b = b.llt(Side::Lower).map_err(|_| bad())?.L().to_owned();
        Ok(Self {
            prior_variance,
            noise_variance,
            features,
            factor: Factor::Sparse { l_m, l_b },
        })
    }

    /// For a posterior from [`GpPosterior::fit_gram`] or [`GpPosterior::fit_sparse`]: the
    /// epistemic variance from the unscaled kernel values `k(x*, x_i)` (over the N training resp.
    /// the M inducing inputs) and `k(x*, x*)`.
    pub fn epistemic_variance_from_kernel(
        &self,
        k_star: &[f64],
        k_star_star: f64,
    ) -> Result<f64, GpError> {
        if let Factor::Sparse { l_m, l_b } = &self.factor {
            if k_star.len() != l_m.nrows() {
                return Err(GpError::WrongLength {
                    expected: l_m.nrows(),
                    got: k_star.len(),
                });
            }
            let k = Mat::from_fn(k_star.len(), 1, |i, _| self.prior_variance * k_star[i]);
            let mut u = k.clone();
            solve_lower_triangular_in_place(l_m.as_ref(), u.as_mut(), Par::Seq);
            let mut v = k;
            solve_lower_triangular_in_place(l_b.as_ref(), v.as_mut(), Par::Seq);
            return Ok((self.prior_variance * k_star_star - column_norm_sq(&u)
                + column_norm_sq(&v))
            .max(0.0));
        }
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
            Factor::Function { .. } | Factor::Kernel { .. } | Factor::Sparse { .. } => {
                PosteriorForm::FunctionSpace
            }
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
            Factor::Kernel { .. } | Factor::Sparse { .. } => {
                // Without Φ the caller must supply kernel values; φ*ᵀφ* alone cannot give them.
                Err(GpError::WrongLength {
                    expected: 0,
                    got: phi_star.len(),
                })
            }
        }
    }
}

fn check_hyper_parameters(prior_variance: f64, noise_variance: f64) -> Result<(), GpError> {
    for (name, value) in [
        ("prior variance", prior_variance),
        ("noise variance", noise_variance),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(GpError::BadHyperParameter { name, value });
        }
    }
    Ok(())
}

fn column_norm_sq(v: &Mat<f64>) -> f64 {
    (0..v.nrows()).map(|i| v[(i, 0)] * v[(i, 0)]).sum()
}
