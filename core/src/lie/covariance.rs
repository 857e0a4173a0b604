//! [`Covariance6`]: a 6×6 pose covariance over the error coordinates of DESIGN §2.

use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector6};

/// Why a matrix is not a usable pose covariance.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CovarianceError {
    /// An entry is NaN or infinite.
    #[error("covariance has a non-finite entry at ({row}, {col})")]
    NonFinite {
        /// Row of the first offending entry.
        row: usize,
        /// Column of the first offending entry.
        col: usize,
    },
    /// The matrix is not symmetric within tolerance.
    #[error("covariance is not symmetric: |Σ − Σᵀ| reaches {asymmetry:e}")]
    NotSymmetric {
        /// Largest absolute difference between Σ and Σᵀ.
        asymmetry: f64,
    },
    /// The smallest eigenvalue is not positive.
    #[error("covariance is not positive definite: smallest eigenvalue {min_eigenvalue:e}")]
    NotPositiveDefinite {
        /// The smallest eigenvalue found.
        min_eigenvalue: f64,
    },
}

/// A symmetric positive-definite 6×6 covariance of a pose estimate.
///
/// ```text
/// Σ = Cov[δ],  δ = [δt (m); δω (rad)],  T_true = (exp(δω^) R̂, t̂ + δt)   (DESIGN §2)
///       ┌ Σ_tt (m²)    Σ_tω ┐
/// Σ  =  └ Σ_ωt   Σ_ωω (rad²) ┘
/// ```
///
/// Constructed only through [`Covariance6::new`], which checks finiteness, symmetry and positive
/// definiteness, so holders of a `Covariance6` never see NaN or an indefinite matrix.
/// The authority metric of paper eq. 4 is [`Covariance6::trace`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "Matrix6<f64>", into = "Matrix6<f64>")]
pub struct Covariance6(Matrix6<f64>);

impl Covariance6 {
    /// Validates and wraps `matrix`; it is symmetrised exactly (½(Σ+Σᵀ)) after the check so
    /// round-off asymmetry does not accumulate.
    pub fn new(matrix: Matrix6<f64>) -> Result<Self, CovarianceError> {
        for col in 0..6 {
            for row in 0..6 {
                if !matrix[(row, col)].is_finite() {
                    return Err(CovarianceError::NonFinite { row, col });
                }
            }
        }
        let scale = matrix.abs().max().max(f64::MIN_POSITIVE);
        let asymmetry = (matrix - matrix.transpose()).abs().max();
        if asymmetry > 1e-9 * scale {
            return Err(CovarianceError::NotSymmetric { asymmetry });
        }
        let sym = (matrix + matrix.transpose()) * 0.5;
        let min_eigenvalue = sym.symmetric_eigenvalues().min();
        if min_eigenvalue.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(CovarianceError::NotPositiveDefinite { min_eigenvalue });
        }
        Ok(Self(sym))
    }

    /// A diagonal covariance from per-axis standard deviations
    /// `[σx, σy, σz (m), σωx, σωy, σωz (rad)]`.
    pub fn from_std_devs(std_devs: &Vector6<f64>) -> Result<Self, CovarianceError> {
        Self::new(Matrix6::from_diagonal(&std_devs.component_mul(std_devs)))
    }

    /// An isotropic covariance: `σ_t² I₃ ⊕ σ_ω² I₃`.
    pub fn isotropic(
        translation_var_m2: f64,
        rotation_var_rad2: f64,
    ) -> Result<Self, CovarianceError> {
        let d = Vector6::new(
            translation_var_m2,
            translation_var_m2,
            translation_var_m2,
            rotation_var_rad2,
            rotation_var_rad2,
            rotation_var_rad2,
        );
        Self::new(Matrix6::from_diagonal(&d))
    }

    /// The matrix itself.
    pub fn matrix(&self) -> &Matrix6<f64> {
        &self.0
    }

    /// tr Σ (m² + rad², the sum paper eq. 4 compares with β).
    pub fn trace(&self) -> f64 {
        self.0.trace()
    }

    /// The 3×3 translation block Σ_tt (m²).
    pub fn translation_block(&self) -> Matrix3<f64> {
        self.0.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// The 3×3 rotation block Σ_ωω (rad²).
    pub fn rotation_block(&self) -> Matrix3<f64> {
        self.0.fixed_view::<3, 3>(3, 3).into_owned()
    }

    /// Eigen-decomposition of the translation block: the principal axes (columns) and variances
    /// (m²) of the translation ellipsoid.
    pub fn translation_ellipsoid(&self) -> SymmetricEigen<f64, nalgebra::U3> {
        self.translation_block().symmetric_eigen()
    }

    /// The squared Mahalanobis distance δᵀ Σ⁻¹ δ of an error vector, via Cholesky.
    pub fn mahalanobis_sq(&self, delta: &Vector6<f64>) -> f64 {
        match self.0.cholesky() {
            Some(chol) => delta.dot(&chol.solve(delta)),
            None => f64::INFINITY,
        }
    }

    /// The Gaussian negative log-likelihood of an error vector:
    /// `½ (δᵀΣ⁻¹δ + ln det Σ + 6 ln 2π)`.
    pub fn negative_log_likelihood(&self, delta: &Vector6<f64>) -> f64 {
        let Some(chol) = self.0.cholesky() else {
            return f64::INFINITY;
        };
        let log_det = 2.0 * chol.l().diagonal().iter().map(|d| d.ln()).sum::<f64>();
        0.5 * (delta.dot(&chol.solve(delta)) + log_det + 6.0 * (2.0 * std::f64::consts::PI).ln())
    }

    /// The 36 entries in row-major order (as ROS `PoseWithCovariance.covariance`).
    pub fn to_row_major(&self) -> [f64; 36] {
        let mut out = [0.0; 36];
        for (i, v) in out.iter_mut().enumerate() {
            *v = self.0[(i / 6, i % 6)];
        }
        out
    }
}

impl TryFrom<Matrix6<f64>> for Covariance6 {
    type Error = CovarianceError;
    fn try_from(m: Matrix6<f64>) -> Result<Self, Self::Error> {
        Self::new(m)
    }
}

impl From<Covariance6> for Matrix6<f64> {
    fn from(c: Covariance6) -> Self {
        c.0
    }
}
