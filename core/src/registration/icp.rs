//! Iterative closest point, point-to-point and point-to-plane (Besl & McKay 1992; Chen &
//! Medioni 1992), solved by Gauss–Newton on SE(3).

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use super::alignment::{AlignmentStats, NeighbourCache, ResidualKind, evaluate_alignment_cached};
use super::error::require_positive;
use super::{RegistrationError, RegistrationResult, Termination, geometric_covariance};
use crate::cloud::SpatialIndex;
use crate::lie::so3_exp;

/// Which ICP cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IcpVariant {
    /// Σ ‖T p − q‖².
    PointToPoint,
    /// Σ (n_qᵀ (T p − q))²; needs target normals.
    PointToPlane,
}

/// ICP settings; defaults are Open3D's `ICPConvergenceCriteria`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpParams {
    /// Pairs farther apart than this (m) are ignored.
    pub max_correspondence_m: f64,
    /// Iteration budget (30).
    pub max_iterations: usize,
    /// Stop when fitness changes by less than this between iterations (1e-6).
    pub relative_fitness: f64,
    /// … and the inlier RMSE by less than this (m, 1e-6). Open3D calls both "relative" but
    /// compares absolute differences; so do we, so that noise-free data, whose RMSE shrinks
    /// geometrically toward 0, still converges.
    pub relative_rmse: f64,
    /// … or when one Gauss–Newton step moves less than this (m) and [`Self::min_step_rad`]: the
    /// step criterion of small_gicp, far tighter here (0.1 mm) than its default (1 mm).
    pub min_step_m: f64,
    /// Rotation part of the step criterion (rad; 1e-4 ≈ 0.006°).
    pub min_step_rad: f64,
    /// The cost.
    pub variant: IcpVariant,
}

impl IcpParams {
    /// Open3D's defaults with the given correspondence distance and cost.
    pub fn new(max_correspondence_m: f64, variant: IcpVariant) -> Self {
        Self {
            max_correspondence_m,
            max_iterations: 30,
            relative_fitness: 1e-6,
            relative_rmse: 1e-6,
            min_step_m: 1e-4,
            min_step_rad: 1e-4,
            variant,
        }
    }
}

/// The ICP result together with the statistics of its final pass (for reuse by callers).
#[derive(Debug, Clone)]
pub struct IcpOutcome {
    /// The estimate.
    pub result: RegistrationResult,
    /// The last alignment pass, at `result.target_from_source`.
    pub stats: AlignmentStats,
    /// k-d tree queries made; the rest were answered exactly by the neighbour cache.
    pub tree_queries: usize,
}

/// Refines `init` by ICP. `target_normals` are required for point-to-plane.
///
/// Each iteration pairs every source point with its nearest target point (a k-d tree query,
/// skipped when the point provably kept its neighbour, see `NeighbourCache`),
/// solves `H δ = −g` (DESIGN §2 coordinates) and applies `R ← exp(δω^) R, t ← t + δt`. It stops
/// when fitness and RMSE change by less than their thresholds (as Open3D does), when a step is
/// below `min_step_m`/`min_step_rad` (as small_gicp does), or after `max_iterations`. The covariance comes from the final pass (see
/// [`geometric_covariance`]).
///
/// Sources of 2,000 points or more start coarse: every second to fourth point (1,000 at least),
/// for at most half the budget, until a step moves less than 1 cm and 0.3° (the early steps, far from the surface,
/// cost the most per query); the fine stage then runs on every point with the criteria above,
/// so the result is the full cloud's minimum (`max_iterations` counts both stages).
pub fn icp(
    source: &[Point3<f64>],
    target_points: &[Point3<f64>],
    target_normals: Option<&[Vector3<f64>]>,
    target_index: &SpatialIndex,
    init: &Isometry3<f64>,
    params: &IcpParams,
) -> Result<IcpOutcome, RegistrationError> {
    require_positive("max correspondence distance", params.max_correspondence_m)?;
    let kind = match params.variant {
        IcpVariant::PointToPoint => ResidualKind::PointToPoint,
        IcpVariant::PointToPlane => {
            if target_normals.is_none() {
                return Err(RegistrationError::Cloud {
                    role: super::CloudRole::Target,
                    cause: crate::cloud::CloudError::MissingNormals,
                });
            }
            ResidualKind::PointToPlane
        }
    };
    let mut pose = *init;
    let mut iterations = 0;
    let mut queries = 0;
    // Coarse to fine: the first steps, far from the surface, where each correspondence query
    // is dearest and the cache helps least, run on every stride-th point (at least
    // COARSE_MIN_POINTS of them: fewer lose the basin); the rest of the budget on all of them,
    // from where the coarse steps got to. The fine stage's own criteria decide convergence, so
    // the minimum is the full cloud's.
    let stride = (source.len() / COARSE_MIN_POINTS).min(COARSE_MAX_STRIDE);
    if stride >= 2 {
        let coarse: Vec<Point3<f64>> = source.iter().step_by(stride).copied().collect();
        let mut cache = NeighbourCache::new(coarse.len());
        let mut previous: Option<(f64, f64)> = None;
        while iterations < params.max_iterations / 2 {
            let stats = evaluate_alignment_cached(
                &coarse,
                target_points,
                target_normals,
                target_index,
                &pose,
                params.max_correspondence_m,
                kind,
                &mut cache,
            );
            if stats.inliers < 6 {
                break; // the fine stage says what is wrong
            }
            if let Some((fit, rmse)) = previous
                && (stats.fitness - fit).abs() < params.relative_fitness
                && (stats.inlier_rmse_m - rmse).abs() < params.relative_rmse
            {
                break;
            }
            previous = Some((stats.fitness, stats.inlier_rmse_m));
            let Some(step) = solve_step(&stats) else {
                break;
            };
            let step = bounded_step(step, params.max_correspondence_m);
            pose = apply_step(&pose, &step);
            iterations += 1;
            if step.fixed_rows::<3>(0).norm() < COARSE_STEP_M
                && step.fixed_rows::<3>(3).norm() < COARSE_STEP_RAD
            {
                break;
            }
        }
        queries += cache.queries;
    }
    let mut previous: Option<(f64, f64)> = None;
    let mut cache = NeighbourCache::new(source.len());
    let mut step_converged = false;
    let (stats, termination) = loop {
        let stats = evaluate_alignment_cached(
            source,
            target_points,
            target_normals,
            target_index,
            &pose,
            params.max_correspondence_m,
            kind,
            &mut cache,
        );
        if stats.inliers < 6 {
            return Err(RegistrationError::TooFewCorrespondences {
                stage: "ICP",
                found: stats.inliers,
                needed: 6,
            });
        }
        if step_converged {
            break (stats, Termination::Converged);
        }
        if let Some((fit, rmse)) = previous
            && (stats.fitness - fit).abs() < params.relative_fitness
            && (stats.inlier_rmse_m - rmse).abs() < params.relative_rmse
        {
            break (stats, Termination::Converged);
        }
        if iterations == params.max_iterations {
            break (stats, Termination::MaxIterations);
        }
        previous = Some((stats.fitness, stats.inlier_rmse_m));
        let Some(step) = solve_step(&stats) else {
            return Err(RegistrationError::Degenerate {
                stage: "ICP",
                detail: "normal equations are singular".into(),
            });
        };
        let step = bounded_step(step, params.max_correspondence_m);
        pose = apply_step(&pose, &step);
        iterations += 1;
        // Converged on the step: one more pass gives the statistics at the final pose.
        step_converged = step.fixed_rows::<3>(0).norm() < params.min_step_m
            && step.fixed_rows::<3>(3).norm() < params.min_step_rad;
    };
    let queries = queries + cache.queries;
    tracing::trace!(iterations, queries, points = source.len(), "ICP done");
    Ok(IcpOutcome {
        tree_queries: queries,
        result: RegistrationResult {
            target_from_source: pose,
            fitness: stats.fitness,
            inlier_rmse_m: stats.inlier_rmse_m,
            iterations,
            termination,
            covariance: geometric_covariance(&stats),
        },
        stats,
    })
}

/// Solves `(H + εI) δ = −g`; the tiny ridge keeps unobservable directions (a plane's in-plane
/// motion) from blowing up the step while leaving observable ones untouched.
pub(crate) fn solve_step(stats: &AlignmentStats) -> Option<Vector6<f64>> {
    let ridge = 1e-12 * stats.hessian.trace().max(f64::MIN_POSITIVE);
    let h = stats.hessian + nalgebra::Matrix6::identity() * ridge;
    let step = h.cholesky()?.solve(&(-stats.gradient));
    step.iter().all(|v| v.is_finite()).then_some(step)
}

/// The coarse stage keeps at least this many source points ([`icp`]).
const COARSE_MIN_POINTS: usize = 1000;

/// The coarse stage uses at most every this-many-th source point.
const COARSE_MAX_STRIDE: usize = 4;

/// The coarse stage ends once a step moves less than this (m) and [`COARSE_STEP_RAD`]: near
/// there, the full cloud's queries are cheap (close to the surface) and mostly cached.
const COARSE_STEP_M: f64 = 0.01;

/// Rotation part of the coarse stage's end (rad, ≈ 0.3°).
const COARSE_STEP_RAD: f64 = 0.005;

/// Largest rotation of one ICP step (rad).
const MAX_STEP_ROTATION_RAD: f64 = 0.2;

/// Scales `step` so that its translation is at most `max_translation_m` and its rotation at most
/// [`MAX_STEP_ROTATION_RAD`]. Pairs farther apart than the correspondence distance are not
/// pairs, so a longer step is extrapolation; near-degenerate geometry (a pipe, free along its
/// axis) otherwise produces steps that throw the source out of reach in one iteration.
fn bounded_step(step: Vector6<f64>, max_translation_m: f64) -> Vector6<f64> {
    let t = step.fixed_rows::<3>(0).norm();
    let w = step.fixed_rows::<3>(3).norm();
    let scale = (max_translation_m / t)
        .min(MAX_STEP_ROTATION_RAD / w)
        .min(1.0);
    if scale.is_finite() {
        step * scale
    } else {
        step
    }
}

/// `(exp(δω^) R, t + δt)`.
pub(crate) fn apply_step(pose: &Isometry3<f64>, step: &Vector6<f64>) -> Isometry3<f64> {
    let dr =
        UnitQuaternion::from_rotation_matrix(&so3_exp(&Vector3::new(step[3], step[4], step[5])));
    let mut rotation = dr * pose.rotation;
    rotation.renormalize();
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(step[0], step[1], step[2])),
        rotation,
    )
}
