//! FPFH descriptors (Rusu, Blodow, Beetz, "Fast Point Feature Histograms (FPFH) for 3D
//! Registration", ICRA 2009), following Open3D's `ComputeFPFHFeature` bin for bin.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::cloud::{CloudError, PointCloud, SpatialIndex};

/// Number of histogram bins: 11 for each of the three angular features.
pub const FPFH_BINS: usize = 33;

/// One descriptor. `f32` halves the memory of large clouds; the values are percentages in
/// [0, 200] (SPFH 100 + weighted neighbour SPFH 100 per feature), where `f32` is exact enough.
pub type Fpfh = [f32; FPFH_BINS];

/// The neighbourhood of the descriptor: hybrid search, at most `max_nn` points within
/// `radius_m`. Open3D's usual choice, and spirit's default, is 5×voxel and 100.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FpfhParams {
    /// Search radius (m).
    pub radius_m: f64,
    /// Maximum neighbours.
    pub max_nn: usize,
}

/// The Darboux-frame pair features `(θ, α, φ)` of Rusu 2009 between `(p1, n1)` and `(p2, n2)`, as
/// Open3D's `ComputePairFeatures` defines them: the source of the frame is the point whose normal
/// makes the smaller angle with the connecting line, `u = n_s`, `v = d × u / ‖d × u‖`, `w = u × v`,
/// `θ = atan2(w·n_t, u·n_t)`, `α = v·n_t`, `φ = u·d/‖d‖`. Returns `None` for coincident points or
/// a normal parallel to the connecting line.
pub fn pair_features(p1: &Point3<f64>, n1: &Vector3<f64>, p2: &Point3<f64>, n2: &Vector3<f64>) -> Option<[f64; 3]> {
    let mut d = p2 - p1;
    let len = d.norm();
    if len == 0.0 {
        return None;
    }
    let angle1 = n1.dot(&d) / len;
    let angle2 = n2.dot(&d) / len;
    let (u, nt, phi) = if angle1.abs().acos() > angle2.abs().acos() {
        d = -d;
        (n2, n1, -angle2)
    } else {
        (n1, n2, angle1)
    };
    let v = d.cross(u);
    let v_norm = v.norm();
    if v_norm == 0.0 {
        return None;
    }
    let v = v / v_norm;
    let w = u.cross(&v);
    let alpha = v.dot(nt);
    let theta = w.dot(nt).atan2(u.dot(nt));
    Some([theta, alpha, phi])
}

/// Bin of a value in `[lo, lo + span]` among 11, clamped like Open3D's.
fn bin(value: f64, lo: f64, span: f64) -> usize {
    let b = (11.0 * (value - lo) / span).floor();
    b.clamp(0.0, 10.0) as usize
}

/// Simplified Point Feature Histogram of point `i` over its neighbours (excluding itself).
fn spfh(i: usize, points: &[Point3<f64>], normals: &[Vector3<f64>], neighbours: &[usize]) -> Fpfh {
    let mut h = [0f32; FPFH_BINS];
    let others = neighbours.iter().filter(|&&j| j != i).count();
    if others == 0 {
        return h;
    }
    let incr = 100.0 / others as f32;
    for &j in neighbours {
        if j == i {
            continue;
        }
        let Some([theta, alpha, phi]) = pair_features(&points[i], &normals[i], &points[j], &normals[j]) else {
            continue;
        };
        h[bin(theta, -std::f64::consts::PI, 2.0 * std::f64::consts::PI)] += incr;
        h[11 + bin(alpha, -1.0, 2.0)] += incr;
        h[22 + bin(phi, -1.0, 2.0)] += incr;
    }
    h
}

/// FPFH of every point of `cloud` (which must have normals), searched in `index` (built over
/// the same points):
///
/// ```text
/// FPFH(p) = SPFH(p) + renorm_100( Σ_k SPFH(p_k) / ‖p − p_k‖² )   (per 11-bin block)
/// ```
///
/// Open3D weights neighbours by the inverse *squared* distance (Rusu's paper writes ω_k as a
/// distance); we follow Open3D so descriptors and thresholds are comparable. Runs on rayon's pool.
pub fn compute_fpfh(cloud: &PointCloud, index: &SpatialIndex, params: FpfhParams) -> Result<Vec<Fpfh>, CloudError> {
    if !(params.radius_m.is_finite() && params.radius_m > 0.0) {
        return Err(CloudError::InvalidParameter { name: "FPFH radius", value: params.radius_m });
    }
    if params.max_nn < 2 {
        return Err(CloudError::InvalidParameter { name: "FPFH max neighbours", value: params.max_nn as f64 });
    }
    let normals = cloud.require_normals()?;
    let points = cloud.points();
    let search = |p: &Point3<f64>| index.knn_within(p, params.radius_m, params.max_nn);
    let spfhs: Vec<Fpfh> = (0..points.len())
        .into_par_iter()
        .map(|i| {
            let nb: Vec<usize> = search(&points[i]).iter().map(|n| n.index).collect();
            spfh(i, points, normals, &nb)
        })
        .collect();
    Ok((0..points.len())
        .into_par_iter()
        .map(|i| {
            let mut f = [0f32; FPFH_BINS];
            let mut sums = [0f64; 3];
            let mut acc = [0f64; FPFH_BINS];
            for nb in search(&points[i]) {
                if nb.index == i || nb.distance_sq == 0.0 {
                    continue;
                }
                let w = 1.0 / nb.distance_sq;
                for (b, &v) in spfhs[nb.index].iter().enumerate() {
                    let val = f64::from(v) * w;
                    acc[b] += val;
                    sums[b / 11] += val;
                }
            }
            for b in 0..FPFH_BINS {
                let s = sums[b / 11];
                let weighted = if s == 0.0 { 0.0 } else { acc[b] * 100.0 / s };
                f[b] = (weighted + f64::from(spfhs[i][b])) as f32;
            }
            f
        })
        .collect())
}
