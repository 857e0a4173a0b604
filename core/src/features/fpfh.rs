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
pub fn pair_features(
    p1: &Point3<f64>,
    n1: &Vector3<f64>,
    p2: &Point3<f64>,
    n2: &Vector3<f64>,
) -> Option<[f64; 3]> {
    let mut d = p2 - p1;
    let len = d.norm();
    if len == 0.0 {
        return None;
    }
    let angle1 = n1.dot(&d) / len;
    let angle2 = n2.dot(&d) / len;
    // Open3D tests acos|a₁| > acos|a₂|; acos is decreasing on [0, 1], so this is |a₁| < |a₂|
    // without two transcendental calls.
    let (u, nt, phi) = if angle1.abs() < angle2.abs() {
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

/// Bin of a value in `[lo, lo + span]` among 11, clamped like Open3D's `floor` then clamp
/// (truncation equals floor once negatives are clamped to 0).
fn bin(value: f64, lo: f64, span: f64) -> usize {
    let b = 11.0 * (value - lo) / span;
    if b > 0.0 { (b as usize).min(10) } else { 0 }
}

/// Per-thread buffers for neighbourhoods that are searched again rather than kept.
#[derive(Default)]
struct Scratch {
    found: Vec<crate::cloud::Neighbour>,
    indices: Vec<u32>,
    distance_sq: Vec<f32>,
}

/// Simplified Point Feature Histogram of point `i` over its neighbours (which exclude `i`).
fn spfh(i: usize, points: &[Point3<f64>], normals: &[Vector3<f64>], neighbours: &[u32]) -> Fpfh {
    let mut h = [0f32; FPFH_BINS];
    if neighbours.is_empty() {
        return h;
    }
    let incr = 100.0 / neighbours.len() as f32;
    for &j in neighbours {
        let j = j as usize;
        let Some([theta, alpha, phi]) =
            pair_features(&points[i], &normals[i], &points[j], &normals[j])
        else {
            continue;
        };
        h[bin(theta, -std::f64::consts::PI, 2.0 * std::f64::consts::PI)] += incr;
        h[11 + bin(alpha, -1.0, 2.0)] += incr;
        h[22 + bin(phi, -1.0, 2.0)] += incr;
    }
    h
}

/// Neighbour lists are kept between the SPFH and FPFH passes while they fit in this many bytes
/// (8 per neighbour); larger clouds search twice instead, so a 1 M-point cloud stays in memory
/// budget.
const NEIGHBOUR_CACHE_BYTES: usize = 256 << 20;

/// Neighbours of every point, excluding the point itself, in CSR form.
struct NeighbourLists {
    offsets: Vec<usize>,
    indices: Vec<u32>,
    distance_sq: Vec<f32>,
}

/// FPFH of every point of `cloud` (which must have normals), searched in `index` (built over
/// the same points):
///
/// ```text
/// FPFH(p) = SPFH(p) + renorm_100( Σ_k SPFH(p_k) / ‖p − p_k‖² )   (per 11-bin block)
/// ```
///
/// Open3D weights neighbours by the inverse *squared* distance (Rusu's paper writes ω_k as a
/// distance); we follow Open3D so descriptors and thresholds are comparable. Neighbourhoods are
/// Open3D's hybrid search (the `max_nn` nearest strictly inside `radius_m`). Runs on rayon's pool.
pub fn compute_fpfh(
    cloud: &PointCloud,
    index: &SpatialIndex,
    params: FpfhParams,
) -> Result<Vec<Fpfh>, CloudError> {
    compute_fpfh_keeping(cloud, index, params, NEIGHBOUR_CACHE_BYTES)
}

/// [`compute_fpfh`] keeping neighbour lists only below `cache_bytes` (tests force both paths).
pub(crate) fn compute_fpfh_keeping(
    cloud: &PointCloud,
    index: &SpatialIndex,
    params: FpfhParams,
    cache_bytes: usize,
) -> Result<Vec<Fpfh>, CloudError> {
    if !(params.radius_m.is_finite() && params.radius_m > 0.0) {
        return Err(CloudError::InvalidParameter {
            name: "FPFH radius",
            value: params.radius_m,
        });
    }
    if params.max_nn < 2 {
        return Err(CloudError::InvalidParameter {
            name: "FPFH max neighbours",
            value: params.max_nn as f64,
        });
    }
    let normals = cloud.require_normals()?;
    let points = cloud.points();
    let n = points.len();
    let search = |i: usize, buf: &mut Vec<crate::cloud::Neighbour>| {
        index.knn_within_unsorted(&points[i], params.radius_m, params.max_nn, buf);
        buf.retain(|nb| nb.index != i);
    };
    let lists = (n.saturating_mul(params.max_nn).saturating_mul(8) <= cache_bytes).then(|| {
        let per_point: Vec<Vec<(u32, f32)>> = (0..n)
            .into_par_iter()
            .map_init(Vec::new, |buf, i| {
                search(i, buf);
                buf.iter()
                    .map(|nb| (nb.index as u32, nb.distance_sq as f32))
                    .collect()
            })
            .collect();
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        let total: usize = per_point.iter().map(Vec::len).sum();
        let mut indices = Vec::with_capacity(total);
        let mut distance_sq = Vec::with_capacity(total);
        for l in per_point {
            indices.extend(l.iter().map(|e| e.0));
            distance_sq.extend(l.iter().map(|e| e.1));
            offsets.push(indices.len());
        }
        NeighbourLists {
            offsets,
            indices,
            distance_sq,
        }
    });
    // The neighbours of `i` (not `i` itself) as index and distance² slices: from the lists when
    // kept, else searched again into the per-thread buffers.
    let neighbours_of = |i: usize, scratch: &'_ mut Scratch| -> (usize, usize) {
        if let Some(l) = &lists {
            return (l.offsets[i], l.offsets[i + 1]);
        }
        search(i, &mut scratch.found);
        scratch.indices.clear();
        scratch.distance_sq.clear();
        scratch
            .indices
            .extend(scratch.found.iter().map(|nb| nb.index as u32));
        scratch
            .distance_sq
            .extend(scratch.found.iter().map(|nb| nb.distance_sq as f32));
        (0, scratch.indices.len())
    };
    let spfhs: Vec<Fpfh> = (0..n)
        .into_par_iter()
        .map_init(Scratch::default, |scratch, i| {
            let (a, b) = neighbours_of(i, scratch);
            let idx: &[u32] = match &lists {
                Some(l) => &l.indices[a..b],
                None => &scratch.indices[a..b],
            };
            spfh(i, points, normals, idx)
        })
        .collect();
    Ok((0..n)
        .into_par_iter()
        .map_init(Scratch::default, |scratch, i| {
            // Σ_k SPFH_k / d_k² in f32, a loop the compiler vectorises; each block's sum follows
            // from the accumulated bins, so the inner loop carries no per-block bookkeeping.
            let (a, b) = neighbours_of(i, scratch);
            let (idx, d2s): (&[u32], &[f32]) = match &lists {
                Some(l) => (&l.indices[a..b], &l.distance_sq[a..b]),
                None => (&scratch.indices[a..b], &scratch.distance_sq[a..b]),
            };
            let mut acc = [0f32; FPFH_BINS];
            for (&j, &d2) in idx.iter().zip(d2s) {
                if d2 > 0.0 {
                    let w = 1.0 / d2;
                    for (a, &v) in acc.iter_mut().zip(&spfhs[j as usize]) {
                        *a += v * w;
                    }
                }
            }
            let own = &spfhs[i];
            let mut f = [0f32; FPFH_BINS];
            for block in 0..3 {
                let range = block * 11..block * 11 + 11;
                let sum: f32 = acc[range.clone()].iter().sum();
                let scale = if sum == 0.0 { 0.0 } else { 100.0 / sum };
                for b in range {
                    f[b] = acc[b] * scale + own[b];
                }
            }
            f
        })
        .collect())
}
