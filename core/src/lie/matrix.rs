//! Converting outside 4×4 matrices into rigid transforms, with checks.

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion};

/// Why a 4×4 matrix is not a rigid transform.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidMatrixError {
    /// An entry is NaN or infinite.
    #[error("matrix entry ({row}, {col}) is not finite")]
    NonFinite {
        /// Row.
        row: usize,
        /// Column.
        col: usize,
    },
    /// The last row is not `[0 0 0 1]`.
    #[error("the last row must be [0 0 0 1], got {0:?}")]
    NotHomogeneous([f64; 4]),
    /// The rotation block is not orthonormal with determinant +1.
    #[error(
        "the rotation block is not a rotation: |RᵀR − I| = {orthonormality_error:.2e}, det R = {determinant:.6}"
    )]
    NotRotation {
        /// Largest entry of |RᵀR − I|.
        orthonormality_error: f64,
        /// det R.
        determinant: f64,
    },
}

/// Tolerance on |RᵀR − I| for a matrix read from outside (text files carry ~6–9 digits).
pub const RIGID_TOLERANCE: f64 = 1e-5;

/// Reads a homogeneous rigid transform `[[R, t], [0, 1]]`, checking finiteness, the last row
/// and that R is a proper rotation within [`RIGID_TOLERANCE`]; R is then re-orthonormalised.
pub fn isometry_from_matrix(m: &Matrix4<f64>) -> Result<Isometry3<f64>, RigidMatrixError> {
    for row in 0..4 {
        for col in 0..4 {
            if !m[(row, col)].is_finite() {
                return Err(RigidMatrixError::NonFinite { row, col });
            }
        }
    }
    let last = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
    if last[0].abs() > RIGID_TOLERANCE
        || last[1].abs() > RIGID_TOLERANCE
        || last[2].abs() > RIGID_TOLERANCE
        || (last[3] - 1.0).abs() > RIGID_TOLERANCE
    {
        return Err(RigidMatrixError::NotHomogeneous(last));
    }
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let orthonormality_error = (r.transpose() * r - Matrix3::identity()).abs().max();
    let determinant = r.determinant();
    if orthonormality_error > RIGID_TOLERANCE || (determinant - 1.0).abs() > RIGID_TOLERANCE {
        return Err(RigidMatrixError::NotRotation {
            orthonormality_error,
            determinant,
        });
    }
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
    Ok(Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        rotation,
    ))
}
