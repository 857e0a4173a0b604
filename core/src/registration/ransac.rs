//! RANSAC over feature correspondences (Fischler & Bolles 1981), with the pruning checkers of
//! Open3D's `RegistrationRANSACBasedOnFeatureMatching`: the paper's RG (whole twin) and RP
//! (partition) baselines.

use nalgebra::{Isometry3, Point3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::error::require_positive;
use super::{RegistrationError, Termination, weighted_procrustes};
use crate::features::Correspondence;

/// RANSAC settings; defaults follow Open3D's tutorial pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Inlier threshold and distance-checker bound (m); 1.5 × voxel by default.
    pub max_distance_m: f64,
    /// Sample budget (100 000).
    pub max_iterations: usize,
    /// Stop once P(an all-inlier sample was drawn) reaches this (0.999).
    pub confidence: f64,
    /// Edge-length checker: each edge of the sampled triangle must agree to this ratio (0.9).
    pub edge_length_ratio: f64,
    /// Seed of the sampler; results are identical for a seed whatever the thread count.
    pub seed: u64,
    /// Distinct runner-up hypotheses to return besides the best (for verification by ICP).
    pub alternatives: usize,
}

impl RansacParams {
    /// Defaults for a voxel size (m).
    pub fn for_voxel(voxel_m: f64) -> Self {
        Self {
            max_distance_m: 1.5 * voxel_m,
            max_iterations: 100_000,
            confidence: 0.999,
            edge_length_ratio: 0.9,
            seed: 0,
            alternatives: 4,
        }
    }
}

/// RANSAC's estimate before any refinement.
#[derive(Debug, Clone, PartialEq)]
pub struct RansacOutcome {
    /// Best hypothesis, refitted on its inliers.
    pub target_from_source: Isometry3<f64>,
    /// Correspondences within `max_distance_m` at that pose.
    pub inlier_correspondences: usize,
    /// Samples drawn.
    pub iterations: usize,
    /// Confidence reached or budget exhausted.
    pub termination: Termination,
    /// Up to `alternatives` runner-up hypotheses, best first, each at least 5° or 5 cm from the
    /// winner and from each other (refitted like the winner). A pipe's symmetric or sliding
    /// solution often has almost as many inliers as the right one; ICP decides between them.
    pub alternatives: Vec<Isometry3<f64>>,
}

/// Hypotheses closer than this are the same solution.
const DISTINCT_ROTATION_RAD: f64 = 0.087;
const DISTINCT_TRANSLATION_M: f64 = 0.05;

fn distinct(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
    crate::lie::rotation_angle_between(a, b) > DISTINCT_ROTATION_RAD
        || crate::lie::translation_between(a, b) > DISTINCT_TRANSLATION_M
}

/// Inserts `h` into a best-first list of at most `keep` mutually distinct hypotheses.
fn insert_ranked(list: &mut Vec<Hypothesis>, h: Hypothesis, keep: usize) {
    if let Some(pos) = list.iter().position(|o| !distinct(&o.pose, &h.pose)) {
        if h.better_than(Some(&list[pos])) {
            list.remove(pos);
        } else {
            return;
        }
    }
    let at = list
        .iter()
        .position(|o| h.better_than(Some(o)))
        .unwrap_or(list.len());
    list.insert(at, h);
    list.truncate(keep);
}

/// Samples per parallel task, and tasks per round. Both are fixed (not tied to the thread count)
/// so that a seed gives the same answer on any machine.
const SAMPLES_PER_TASK: usize = 500;
const TASKS_PER_ROUND: usize = 8;

#[derive(Clone, Copy)]
struct Hypothesis {
    pose: Isometry3<f64>,
    inliers: usize,
    sse: f64,
}

impl Hypothesis {
    fn better_than(&self, other: Option<&Hypothesis>) -> bool {
        other.is_none_or(|o| {
            self.inliers > o.inliers || (self.inliers == o.inliers && self.sse < o.sse)
        })
    }
}

fn count_inliers(
    pose: &Isometry3<f64>,
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    max_sq: f64,
) -> (usize, f64) {
    let mut n = 0;
    let mut sse = 0.0;
    for (p, q) in src.iter().zip(dst) {
        let d = (pose * p - q).norm_squared();
        if d < max_sq {
            n += 1;
            sse += d;
        }
    }
    (n, sse)
}

/// Estimates `target_from_source` from putative correspondences.
///
/// Each sample takes three correspondences and is pruned unless every edge of the source triangle
/// and the target triangle agree to `edge_length_ratio`; the survivors' Procrustes pose must put
/// all three within `max_distance_m`; it is then scored by its inlier count among all
/// correspondences. The sample budget shrinks to `log(1−p)/log(1−w³)` as the best inlier ratio w
/// grows. The winner is refitted on its inliers by least squares.
pub fn ransac(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    correspondences: &[Correspondence],
    params: &RansacParams,
) -> Result<RansacOutcome, RegistrationError> {
    require_positive("RANSAC distance", params.max_distance_m)?;
    if !(params.confidence > 0.0 && params.confidence < 1.0) {
        return Err(RegistrationError::InvalidParameter {
            name: "RANSAC confidence",
            value: params.confidence,
            reason: "must lie strictly between 0 and 1",
        });
    }
    let n = correspondences.len();
    if n < 3 {
        return Err(RegistrationError::TooFewCorrespondences {
            stage: "RANSAC",
            found: n,
            needed: 3,
        });
    }
    let src: Vec<Point3<f64>> = correspondences.iter().map(|c| source[c.source]).collect();
    let dst: Vec<Point3<f64>> = correspondences.iter().map(|c| target[c.target]).collect();
    let max_sq = params.max_distance_m * params.max_distance_m;
    let ratio = params.edge_length_ratio;

    let keep = params.alternatives + 1;
    let run_task = |task: u64, samples: usize| -> Vec<Hypothesis> {
        let mut rng = ChaCha8Rng::seed_from_u64(crate::seed::for_index(params.seed, task));
        let mut best: Vec<Hypothesis> = Vec::new();
        for _ in 0..samples {
            let i = rng.random_range(0..n);
            let j = rng.random_range(0..n);
            let k = rng.random_range(0..n);
            if i == j || j == k || i == k {
                continue;
            }
            let s = [src[i], src[j], src[k]];
            let d = [dst[i], dst[j], dst[k]];
            let consistent = [(0, 1), (1, 2), (2, 0)].iter().all(|&(a, b)| {
                let ls = (s[a] - s[b]).norm();
                let ld = (d[a] - d[b]).norm();
                ls >= ratio * ld && ld >= ratio * ls
            });
            if !consistent {
                continue;
            }
            let Ok(pose) = weighted_procrustes(&s, &d, None) else {
                continue;
            };
            if s.iter()
                .zip(&d)
                .any(|(p, q)| (pose * p - q).norm_squared() > max_sq)
            {
                continue;
            }
            let (inliers, sse) = count_inliers(&pose, &src, &dst, max_sq);
            // Cheap rejection: a sample far below the task's worst kept hypothesis cannot enter.
            if best.len() == keep && best.last().is_some_and(|w| inliers < w.inliers) {
                continue;
            }
            insert_ranked(&mut best, Hypothesis { pose, inliers, sse }, keep);
        }
        best
    };

    let mut ranked: Vec<Hypothesis> = Vec::new();
    let mut drawn = 0usize;
    let mut budget = params.max_iterations;
    let mut next_task = 0u64;
    while drawn < budget {
        let tasks: Vec<(u64, usize)> = (0..TASKS_PER_ROUND)
            .map_while(|t| {
                let start = drawn + t * SAMPLES_PER_TASK;
                (start < budget)
                    .then(|| (next_task + t as u64, SAMPLES_PER_TASK.min(budget - start)))
            })
            .collect();
        next_task += tasks.len() as u64;
        drawn += tasks.iter().map(|t| t.1).sum::<usize>();
        let found: Vec<Vec<Hypothesis>> = tasks
            .par_iter()
            .map(|&(task, samples)| run_task(task, samples))
            .collect();
        for h in found.into_iter().flatten() {
            insert_ranked(&mut ranked, h, keep);
        }
        if let Some(b) = ranked.first() {
            let w = b.inliers as f64 / n as f64;
            let needed = ((1.0 - params.confidence).ln() / (1.0 - w.powi(3)).ln()).ceil();
            if needed.is_finite() && needed >= 0.0 {
                budget = budget.min(needed as usize);
            }
        }
    }
    if ranked.is_empty() {
        return Err(RegistrationError::TooFewCorrespondences {
            stage: "RANSAC (no consistent sample)",
            found: 0,
            needed: 3,
        });
    }
    let termination = if drawn < params.max_iterations {
        Termination::Confidence
    } else {
        Termination::MaxIterations
    };
    let mut refined = ranked.iter().map(|h| refit(h, &src, &dst, max_sq));
    let Some((pose, inliers)) = refined.next() else {
        return Err(RegistrationError::TooFewCorrespondences {
            stage: "RANSAC (no consistent sample)",
            found: 0,
            needed: 3,
        });
    };
    let alternatives = refined.map(|(p, _)| p).collect();
    Ok(RansacOutcome {
        target_from_source: pose,
        inlier_correspondences: inliers,
        iterations: drawn,
        termination,
        alternatives,
    })
}

/// Least-squares refit of a hypothesis on its inliers, twice (the inlier set can grow after the
/// first refit); keeps the sample's pose if a refit loses inliers.
fn refit(
    h: &Hypothesis,
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    max_sq: f64,
) -> (Isometry3<f64>, usize) {
    let mut pose = h.pose;
    let mut inliers = h.inliers;
    for _ in 0..2 {
        let keep: Vec<usize> = (0..src.len())
            .filter(|&c| (pose * src[c] - dst[c]).norm_squared() < max_sq)
            .collect();
        let s: Vec<_> = keep.iter().map(|&c| src[c]).collect();
        let d: Vec<_> = keep.iter().map(|&c| dst[c]).collect();
        let Ok(candidate) = weighted_procrustes(&s, &d, None) else {
            break;
        };
        let (count, _) = count_inliers(&candidate, src, dst, max_sq);
        if count < inliers {
            break;
        }
        pose = candidate;
        inliers = count;
    }
    (pose, inliers)
}
