//! Surface normals by principal component analysis of each point's neighbourhood.

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

use super::{CloudError, PointCloud, SpatialIndex};

/// Neighbourhood of the normal estimate: hybrid search, at most `max_nn` points within
/// `radius_m` (Open3D's `KDTreeSearchParamHybrid`; spirit's default is 2×voxel and 30).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalsParams {
    /// Search radius (m).
    pub radius_m: f64,
    /// Maximum neighbours.
    pub max_nn: usize,
}

/// Estimates a unit normal per point as the eigenvector of the smallest eigenvalue of the
/// neighbourhood covariance `C = 1/k Σ (pᵢ − p̄)(pᵢ − p̄)ᵀ`, flipped to face `viewpoint` (the
/// sensor origin, in the cloud's frame): `n · (viewpoint − p) ≥ 0`.
///
/// A point with fewer than three neighbours has no defined plane; it gets the unit vector
/// toward the viewpoint, the best guess a sensor gives. Runs on rayon's pool.
pub fn estimate_normals(
    cloud: &PointCloud,
    index: &SpatialIndex,
    params: NormalsParams,
    viewpoint: &Point3<f64>,
) -> Result<Vec<Vector3<f64>>, CloudError> {
    if !(params.radius_m.is_finite() && params.radius_m > 0.0) {
        return Err(CloudError::InvalidParameter {
            name: "normal radius",
            value: params.radius_m,
        });
    }
    if params.max_nn < 3 {
        return Err(CloudError::InvalidParameter {
            name: "normal max neighbours",
            value: params.max_nn as f64,
        });
    }
    let points = cloud.points();
    Ok(points
        .par_iter()
        .map_init(Vec::new, |neighbours, p| {
            let towards_view = (viewpoint - p)
                .try_normalize(1e-12)
                .unwrap_or_else(Vector3::z);
            index.knn_within_unsorted(p, params.radius_m, params.max_nn, neighbours);
            if neighbours.len() < 3 {
                return towards_view;
            }
            let normal =
                plane_normal(neighbours.iter().map(|nb| &points[nb.index])).unwrap_or(towards_view);
            if normal.dot(&towards_view) < 0.0 {
                -normal
            } else {
                normal
            }
        })
        .collect())
}

/// The least-variance direction of a point set (unit), or `None` if it is degenerate.
fn plane_normal<'a>(pts: impl Iterator<Item = &'a Point3<f64>> + Clone) -> Option<Vector3<f64>> {
    let mut count = 0.0;
    let mut sum = Vector3::zeros();
    for p in pts.clone() {
        sum += p.coords;
        count += 1.0;
    }
    let mean = sum / count;
    let mut cov = Matrix3::zeros();
    for p in pts {
        let d = p.coords - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let (k, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    eig.eigenvectors.column(k).into_owned().try_normalize(1e-12)
}
