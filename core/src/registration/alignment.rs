//! One pass over the source cloud at a given pose: correspondences, quality figures and the
//! Gauss–Newton normal equations. ICP iterates it; every other method calls it once at the end.

use nalgebra::{Isometry3, Matrix6, Point3, Vector3, Vector6};
use rayon::prelude::*;

use crate::cloud::SpatialIndex;

/// The residual a correspondence contributes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResidualKind {
    /// `r = T p − q` (3 rows per pair).
    PointToPoint,
    /// `r = n_qᵀ (T p − q)` (1 row per pair; needs target normals).
    PointToPlane,
}

/// Figures and normal equations of an alignment, in DESIGN §2 error coordinates
/// (`T(δ) = (exp(δω^) R, t + δt)`), so `J = ∂r/∂δ` with
///
/// ```text
/// point-to-point: J = [ I₃, −(R p)^ ]        point-to-plane: J = [ nᵀ, ((R p) × n)ᵀ ]
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct AlignmentStats {
    /// Source points in the pass.
    pub source_points: usize,
    /// Pairs within the correspondence distance.
    pub inliers: usize,
    /// `inliers / source_points` (0 for an empty source).
    pub fitness: f64,
    /// RMS point-to-point distance of the inlier pairs (m).
    pub inlier_rmse_m: f64,
    /// `H = Σ JᵀJ` over inliers.
    pub hessian: Matrix6<f64>,
    /// `g = Σ Jᵀ r` over inliers.
    pub gradient: Vector6<f64>,
    /// `Σ ‖r‖²` of the chosen residual (m²).
    pub residual_sq_sum: f64,
    /// Residual rows (1 or 3 per inlier).
    pub residual_rows: usize,
    /// Nearest-neighbour distances² (m²) of every source point in the pass, capped at the
    /// correspondence distance² (points without a neighbour count as the cap).
    pub capped_distances_sq: Vec<f32>,
}

impl AlignmentStats {
    /// `Σ min(dᵢ², τ²)` over all source points (truncated least squares), for τ no larger than
    /// the pass's correspondence distance.
    pub fn truncated_sq_sum(&self, tau_m: f64) -> f64 {
        let tau_sq = tau_m * tau_m;
        self.capped_distances_sq
            .iter()
            .map(|&d| f64::from(d).min(tau_sq))
            .sum()
    }
}

#[derive(Clone)]
struct Partial {
    capped: Vec<f32>,
    inliers: usize,
    dist_sq_sum: f64,
    h: Matrix6<f64>,
    g: Vector6<f64>,
    r_sq: f64,
    rows: usize,
}

impl Partial {
    fn zero() -> Self {
        Self {
            capped: Vec::new(),
            inliers: 0,
            dist_sq_sum: 0.0,
            h: Matrix6::zeros(),
            g: Vector6::zeros(),
            r_sq: 0.0,
            rows: 0,
        }
    }
    fn add(&mut self, o: &Self) {
        self.capped.extend_from_slice(&o.capped);
        self.inliers += o.inliers;
        self.dist_sq_sum += o.dist_sq_sum;
        self.h += o.h;
        self.g += o.g;
        self.r_sq += o.r_sq;
        self.rows += o.rows;
    }
}

/// Fixed chunking: partial sums are added in chunk order, so the result does not depend on the
/// number of threads.
const CHUNK: usize = 256;

/// Adds the robust-weighted point-to-point terms of one pair to `acc` (shared with FGR).
pub(crate) fn add_point_to_point(
    acc_h: &mut Matrix6<f64>,
    acc_g: &mut Vector6<f64>,
    a: &Vector3<f64>,
    r: &Vector3<f64>,
    weight: f64,
) {
    // J = [I, −a^];  JᵀJ = [[I, −a^], [a^, −a^a^]];  Jᵀr = [r; a × r]
    let a_hat = crate::lie::so3_hat(a);
    let mut jtj = Matrix6::identity();
    jtj.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-a_hat));
    jtj.fixed_view_mut::<3, 3>(3, 0).copy_from(&a_hat);
    jtj.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(-(a_hat * a_hat)));
    *acc_h += weight * jtj;
    let ar = a.cross(r);
    *acc_g += weight * Vector6::new(r.x, r.y, r.z, ar.x, ar.y, ar.z);
}

/// What a source point learnt at its last nearest-neighbour query.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CachedNeighbour {
    /// The transformed source point at query time.
    queried_at: Point3<f64>,
    /// Nearest target index and distance d₀ (m) at that time.
    index: usize,
    /// Second nearest target index (`usize::MAX` if none within the search bound).
    second: usize,
    d0: f64,
    /// Distance to the second nearest, d₁ (m); ∞ if there is none.
    d1: f64,
}

/// Per-source-point memory of nearest neighbours across ICP iterations.
///
/// A point that has moved by δ since its last query keeps the same nearest neighbour when
/// `2δ < d₁ − d₀` (triangle inequality: the old neighbour is at most d₀ + δ away, every other
/// point at least d₁ − δ). Such points skip the tree; the answer stays exact. Near convergence
/// δ is far below the point spacing, so most points skip it.
#[derive(Debug, Clone, Default)]
pub(crate) struct NeighbourCache {
    entries: Vec<Option<CachedNeighbour>>,
    /// Tree queries made (for tests and profiling).
    pub(crate) queries: usize,
}

impl NeighbourCache {
    pub(crate) fn new(len: usize) -> Self {
        Self {
            entries: vec![None; len],
            queries: 0,
        }
    }
}

/// Runs one pass at `target_from_source`: each source point is paired with its nearest target
/// point if closer than `max_distance_m`. `PointToPlane` needs `target_normals`; without them
/// the pass falls back to point-to-point.
pub fn evaluate_alignment(
    source: &[Point3<f64>],
    target_points: &[Point3<f64>],
    target_normals: Option<&[Vector3<f64>]>,
    target_index: &SpatialIndex,
    target_from_source: &Isometry3<f64>,
    max_distance_m: f64,
    kind: ResidualKind,
) -> AlignmentStats {
    let mut cache = NeighbourCache::new(source.len());
    evaluate_alignment_cached(
        source,
        target_points,
        target_normals,
        target_index,
        target_from_source,
        max_distance_m,
        kind,
        &mut cache,
    )
}

/// [`evaluate_alignment`] reusing (and updating) `cache`, which must have one entry per source
/// point.
#[allow(clippy::too_many_arguments)]
pub(crate) fn evaluate_alignment_cached(
    source: &[Point3<f64>],
    target_points: &[Point3<f64>],
    target_normals: Option<&[Vector3<f64>]>,
    target_index: &SpatialIndex,
    target_from_source: &Isometry3<f64>,
    max_distance_m: f64,
    kind: ResidualKind,
    cache: &mut NeighbourCache,
) -> AlignmentStats {
    let max_sq = max_distance_m * max_distance_m;
    let rotation = target_from_source.rotation.to_rotation_matrix();
    let t = target_from_source.translation.vector;
    let normals = match kind {
        ResidualKind::PointToPlane => target_normals,
        ResidualKind::PointToPoint => None,
    };
    let partials: Vec<(Partial, usize)> = source
        .par_chunks(CHUNK)
        .zip(cache.entries.par_chunks_mut(CHUNK))
        .map(|(chunk, memo)| {
            let mut acc = Partial::zero();
            acc.capped.reserve(chunk.len());
            // Point-to-plane JᵀJ's upper triangle, row by row: 21 products a pair instead of a
            // full 6 × 6 outer product (the accumulation was an eighth of ICP's time). The
            // mirrored matrix is bit for bit the one the full product summed.
            let mut h_upper = [0.0f64; 21];
            let mut queries = 0;
            for (p, slot) in chunk.iter().zip(memo.iter_mut()) {
                let a = rotation * p.coords;
                let x = Point3::from(a + t);
                let reuse = slot.as_ref().and_then(|c| {
                    let moved = (x - c.queried_at).norm();
                    if c.d0 - moved > max_distance_m {
                        Some(None) // still farther than the correspondence distance
                    } else if c.index == usize::MAX {
                        None
                    } else if 2.0 * moved < c.d1 - c.d0 {
                        Some(Some(c.index))
                    } else {
                        None
                    }
                });
                let nearest = if let Some(found) = reuse {
                    found
                } else {
                    queries += 1;
                    // Beyond twice the correspondence distance exact answers do not matter:
                    // the bound then stands in for d₀ or d₁, a valid lower bound for the test.
                    let far = 2.0 * max_distance_m;
                    // The last query's two neighbours bound where the new two can be: two
                    // points at most b away leave the two nearest at most b away, so the
                    // search prunes from the root at b instead of at `far` (exact all the same).
                    let bound = slot
                        .as_ref()
                        .filter(|c| c.index != usize::MAX && c.second != usize::MAX)
                        .map_or(far, |c| {
                            let b = (x - target_points[c.index])
                                .norm()
                                .max((x - target_points[c.second]).norm());
                            // A hair more: the tree's own rounding must not drop a tie.
                            (b * (1.0 + 1e-9) + 1e-9).min(far)
                        });
                    let [first, second] = target_index.nearest_two_within(&x, bound);
                    let bound = far;
                    let d = |n: Option<crate::cloud::Neighbour>| {
                        n.map_or(bound, |n| n.distance_sq.sqrt())
                    };
                    *slot = Some(CachedNeighbour {
                        queried_at: x,
                        index: first.map_or(usize::MAX, |n| n.index),
                        second: second.map_or(usize::MAX, |n| n.index),
                        d0: d(first),
                        d1: d(second),
                    });
                    first.map(|n| n.index)
                };
                let Some(j) = nearest else {
                    acc.capped.push(max_sq as f32);
                    continue;
                };
                let diff = x - target_points[j];
                let distance_sq = diff.norm_squared();
                acc.capped.push(distance_sq.min(max_sq) as f32);
                if distance_sq > max_sq {
                    continue;
                }
                acc.inliers += 1;
                acc.dist_sq_sum += distance_sq;
                let nb_index = j;
                if let Some(ns) = normals {
                    let n = ns[nb_index];
                    let r = n.dot(&diff);
                    let an = a.cross(&n);
                    let j = [n.x, n.y, n.z, an.x, an.y, an.z];
                    let mut k = 0;
                    for row in 0..6 {
                        for col in row..6 {
                            h_upper[k] += j[row] * j[col];
                            k += 1;
                        }
                    }
                    acc.g += Vector6::from(j) * r;
                    acc.r_sq += r * r;
                    acc.rows += 1;
                } else {
                    add_point_to_point(&mut acc.h, &mut acc.g, &a, &diff, 1.0);
                    acc.r_sq += diff.norm_squared();
                    acc.rows += 3;
                }
            }
            if normals.is_some() {
                let mut k = 0;
                for row in 0..6 {
                    for col in row..6 {
                        acc.h[(row, col)] = h_upper[k];
                        acc.h[(col, row)] = h_upper[k];
                        k += 1;
                    }
                }
            }
            (acc, queries)
        })
        .collect();
    let mut total = Partial::zero();
    for (p, q) in &partials {
        total.add(p);
        cache.queries += q;
    }
    AlignmentStats {
        source_points: source.len(),
        inliers: total.inliers,
        fitness: if source.is_empty() {
            0.0
        } else {
            total.inliers as f64 / source.len() as f64
        },
        inlier_rmse_m: if total.inliers == 0 {
            0.0
        } else {
            (total.dist_sq_sum / total.inliers as f64).sqrt()
        },
        hessian: total.h,
        gradient: total.g,
        residual_sq_sum: total.r_sq,
        residual_rows: total.rows,
        capped_distances_sq: total.capped,
    }
}
