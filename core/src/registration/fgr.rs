//! Fast Global Registration (Zhou, Park, Koltun, "Fast Global Registration", ECCV 2016), as in
//! Open3D's `FastGlobalRegistrationBasedOnFeatureMatching`: the paper's FG and FP baselines.

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::RegistrationError;
use super::alignment::add_point_to_point;
use super::error::require_positive;
use super::icp::apply_step;
use crate::features::Correspondence;

/// FGR settings; defaults are Open3D's `FastGlobalRegistrationOption`, except that the final
/// correspondence distance is in metres (Open3D scales it with the normalised clouds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FgrParams {
    /// Final scale of the Geman–McClure kernel (m); 0.5 × voxel by default.
    pub max_correspondence_m: f64,
    /// μ is divided by this every four iterations (1.4).
    pub division_factor: f64,
    /// Gauss–Newton iterations (64).
    pub iterations: usize,
    /// Tuple test: edge lengths must agree to this ratio (0.95)…
    pub tuple_scale: f64,
    /// …or to this many metres, and both edges must be at least this long (m; 0 is Open3D's
    /// ratio-only test). A voxel by default: down-sampled points sit anywhere in their voxel, so
    /// a 20 cm edge between 5 cm voxels is ±5 cm long, and the 5 % ratio alone rejected every
    /// triple of right matches on sparse single views (issue #19).
    pub tuple_tolerance_m: f64,
    /// Tuples kept by the tuple test (1000).
    pub max_tuples: usize,
    /// Seed of the tuple sampler.
    pub seed: u64,
    /// Keep only mutual nearest feature matches before the tuple test (FGR's `crosscheck`, on
    /// in Open3D). On sparse single-view clouds it can leave too few matches; then turn it off.
    pub crosscheck: bool,
}

impl FgrParams {
    /// Defaults for a voxel size (m).
    pub fn for_voxel(voxel_m: f64) -> Self {
        Self {
            max_correspondence_m: 0.5 * voxel_m,
            division_factor: 1.4,
            iterations: 64,
            tuple_scale: 0.95,
            tuple_tolerance_m: voxel_m,
            max_tuples: 1000,
            seed: 0,
            crosscheck: true,
        }
    }
}

/// FGR's estimate before refinement.
#[derive(Debug, Clone, PartialEq)]
pub struct FgrOutcome {
    /// The estimate.
    pub target_from_source: Isometry3<f64>,
    /// Correspondences left after the tuple test (with repetitions, as FGR keeps them).
    pub tuple_correspondences: usize,
    /// Gauss–Newton steps taken.
    pub iterations: usize,
}

/// Keeps correspondences that take part in random triples whose three edge lengths agree
/// between source and target to `tuple_scale` (FGR §3.1, the "tuple constraint").
fn tuple_test(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    corr: &[Correspondence],
    params: &FgrParams,
) -> Vec<Correspondence> {
    let n = corr.len();
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut out = Vec::with_capacity(params.max_tuples * 3);
    let mut accepted = 0;
    let (lo, hi) = (params.tuple_scale, 1.0 / params.tuple_scale);
    let tolerance = params.tuple_tolerance_m;
    for _ in 0..n.saturating_mul(100) {
        let idx = [
            rng.random_range(0..n),
            rng.random_range(0..n),
            rng.random_range(0..n),
        ];
        let ok = [(0, 1), (1, 2), (2, 0)].iter().all(|&(a, b)| {
            let (ca, cb) = (corr[idx[a]], corr[idx[b]]);
            let ls = (source[ca.source] - source[cb.source]).norm();
            let lt = (target[ca.target] - target[cb.target]).norm();
            lt > 0.0
                && ls >= tolerance
                && lt >= tolerance
                && ((lo..=hi).contains(&(ls / lt)) || (ls - lt).abs() <= tolerance)
        });
        if ok {
            out.extend(idx.iter().map(|&i| corr[i]));
            accepted += 1;
            if accepted >= params.max_tuples {
                break;
            }
        }
    }
    out
}

/// Estimates `target_from_source` from putative correspondences (best given mutual ones).
///
/// After the tuple test both clouds are centred and scaled by their largest radius (so μ is
/// scale-free), then FGR minimises `Σ ρ_μ(‖T p − q‖)` with the Geman–McClure penalty
/// `ρ_μ(x) = μx²/(μ + x²)` through its line process `l = (μ/(μ + x²))²`, one weighted
/// Gauss–Newton step per iteration, starting at μ = 1 and dividing it by `division_factor` every
/// four iterations until it reaches the final correspondence distance squared (graduated
/// non-convexity).
pub fn fgr(
    source: &[Point3<f64>],
    target: &[Point3<f64>],
    correspondences: &[Correspondence],
    params: &FgrParams,
) -> Result<FgrOutcome, RegistrationError> {
    require_positive(
        "FGR max correspondence distance",
        params.max_correspondence_m,
    )?;
    require_positive("FGR division factor", params.division_factor - 1.0)?;
    if !(params.tuple_tolerance_m.is_finite() && params.tuple_tolerance_m >= 0.0) {
        return Err(RegistrationError::InvalidParameter {
            name: "FGR tuple tolerance",
            value: params.tuple_tolerance_m,
            reason: "must be a finite number of metres, 0 or more",
        });
    }
    let corr = tuple_test(source, target, correspondences, params);
    if corr.len() < 3 {
        return Err(RegistrationError::TooFewCorrespondences {
            stage: "FGR tuple test",
            found: corr.len(),
            needed: 3,
        });
    }
    let mean = |pts: &mut dyn Iterator<Item = Vector3<f64>>| {
        let (s, c) = pts.fold((Vector3::zeros(), 0.0), |(s, c), p| (s + p, c + 1.0));
        s / c
    };
    let mu_s = mean(&mut corr.iter().map(|c| source[c.source].coords));
    let mu_t = mean(&mut corr.iter().map(|c| target[c.target].coords));
    let scale = corr
        .iter()
        .map(|c| {
            (source[c.source].coords - mu_s)
                .norm()
                .max((target[c.target].coords - mu_t).norm())
        })
        .fold(0.0, f64::max);
    if scale <= 0.0 {
        return Err(RegistrationError::Degenerate {
            stage: "FGR",
            detail: "all correspondences coincide".into(),
        });
    }
    let src: Vec<Point3<f64>> = corr
        .iter()
        .map(|c| Point3::from((source[c.source].coords - mu_s) / scale))
        .collect();
    let dst: Vec<Point3<f64>> = corr
        .iter()
        .map(|c| Point3::from((target[c.target].coords - mu_t) / scale))
        .collect();
    let mu_final = (params.max_correspondence_m / scale).powi(2);
    let mut mu = 1.0;
    let mut pose = Isometry3::identity();
    let mut steps = 0;
    for iteration in 0..params.iterations {
        if iteration % 4 == 0 && mu > mu_final {
            mu /= params.division_factor;
        }
        let rotation = pose.rotation.to_rotation_matrix();
        let mut h = Matrix6::zeros();
        let mut g = Vector6::zeros();
        for (p, q) in src.iter().zip(&dst) {
            let a = rotation * p.coords;
            let r = a + pose.translation.vector - q.coords;
            let l = mu / (mu + r.norm_squared());
            add_point_to_point(&mut h, &mut g, &a, &r, l * l);
        }
        let Some(step) = h.cholesky().map(|c| c.solve(&(-g))) else {
            break;
        };
        if !step.iter().all(|v| v.is_finite()) {
            break;
        }
        pose = apply_step(&pose, &step);
        steps += 1;
    }
    // Undo the normalisation: q = s·(R (p − μ_s)/s + t') + μ_t.
    let t = -(pose.rotation * mu_s) + pose.translation.vector * scale + mu_t;
    Ok(FgrOutcome {
        target_from_source: Isometry3::from_parts(Translation3::from(t), pose.rotation),
        tuple_correspondences: corr.len(),
        iterations: steps,
    })
}
