//! The registration pipeline: down-sample → normals → FPFH → global estimate → ICP refinement,
//! with the parameters of the paper's Open3D baselines and a timing per stage.
//!
//! Stage timings are wall-clock profiling figures (`std::time::Instant`), not time stamps; they
//! never feed back into the estimate, so the pipeline stays deterministic for a seed.

use std::time::Instant;

use nalgebra::{Isometry3, Point3};

use super::consistency::{
    ConsistencyParams, MatchedClouds, clique_hypotheses, even_sample, overlap_score,
};
use super::fgr::{FgrParams, fgr};
use super::icp::{IcpParams, IcpVariant, icp};
use super::ransac::{RansacParams, ransac};
use super::{
    CloudRole, RegistrationError, RegistrationResult, ResidualKind, Termination,
    evaluate_alignment, geometric_covariance,
};
use crate::cloud::{
    NormalsParams, OccupancyGrid, PointCloud, SpatialIndex, estimate_normals, voxel_downsample,
};
use crate::features::{
    FeatureIndex, Fpfh, FpfhParams, compute_fpfh, cross_checked_matches, match_features_indexed,
};
use crate::lie::{rotation_angle_between, translation_between};

/// A registration method of `spirit register` (and the paper's ablation names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum Method {
    /// Point-to-point ICP from the initial pose.
    #[cfg_attr(feature = "clap", value(name = "icp-point"))]
    #[serde(rename = "icp-point")]
    IcpPoint,
    /// Point-to-plane ICP from the initial pose.
    #[cfg_attr(feature = "clap", value(name = "icp-plane"))]
    #[serde(rename = "icp-plane")]
    IcpPlane,
    /// RANSAC over FPFH correspondences (RG; RP on a partition).
    #[cfg_attr(feature = "clap", value(name = "ransac"))]
    #[serde(rename = "ransac")]
    Ransac,
    /// Fast Global Registration (FG; FP on a partition).
    #[cfg_attr(feature = "clap", value(name = "fgr"))]
    #[serde(rename = "fgr")]
    Fgr,
    /// RANSAC, then point-to-plane ICP.
    #[cfg_attr(feature = "clap", value(name = "ransac+icp"))]
    #[serde(rename = "ransac+icp")]
    RansacIcp,
    /// FGR, then point-to-plane ICP.
    #[cfg_attr(feature = "clap", value(name = "fgr+icp"))]
    #[serde(rename = "fgr+icp")]
    FgrIcp,
}

impl Method {
    /// Every method, in the order tables list them.
    pub const ALL: [Self; 6] = [
        Self::IcpPoint,
        Self::IcpPlane,
        Self::Ransac,
        Self::Fgr,
        Self::RansacIcp,
        Self::FgrIcp,
    ];

    /// The name the CLI uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::IcpPoint => "icp-point",
            Self::IcpPlane => "icp-plane",
            Self::Ransac => "ransac",
            Self::Fgr => "fgr",
            Self::RansacIcp => "ransac+icp",
            Self::FgrIcp => "fgr+icp",
        }
    }

    /// True for methods that start from a given pose rather than search globally.
    pub fn is_local(self) -> bool {
        matches!(self, Self::IcpPoint | Self::IcpPlane)
    }

    fn needs_features(self) -> bool {
        !self.is_local()
    }
}

/// Every parameter of the pipeline. [`PipelineParams::for_voxel`] gives Open3D-like defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineParams {
    /// Voxel edge for down-sampling (m).
    pub voxel_m: f64,
    /// Normal estimation neighbourhood (2 × voxel, 30).
    pub normals: NormalsParams,
    /// FPFH neighbourhood (5 × voxel, 100).
    pub fpfh: FpfhParams,
    /// Mutual filter on feature matches for RANSAC (FGR has its own `crosscheck`).
    pub mutual_filter: bool,
    /// RANSAC settings.
    pub ransac: RansacParams,
    /// Hypotheses from cliques of mutually consistent matches, refined beside RANSAC's by
    /// `ransac+icp` (None: RANSAC's alone). On whole scenes RANSAC rarely draws three right
    /// matches at once; the cliques find them (BENCHMARKS.md, issue #19).
    pub consistency: Option<ConsistencyParams>,
    /// FGR settings.
    pub fgr: FgrParams,
    /// ICP correspondence distance (2 × voxel, the paper's refinement threshold 2ν).
    pub icp_max_correspondence_m: f64,
    /// ICP iteration budget.
    pub icp_max_iterations: usize,
}

impl PipelineParams {
    /// Defaults scaled by the voxel size (m).
    pub fn for_voxel(voxel_m: f64) -> Self {
        Self {
            voxel_m,
            normals: NormalsParams {
                radius_m: 2.0 * voxel_m,
                max_nn: 30,
            },
            fpfh: FpfhParams {
                radius_m: 5.0 * voxel_m,
                max_nn: 100,
            },
            mutual_filter: false,
            ransac: RansacParams::for_voxel(voxel_m),
            consistency: Some(ConsistencyParams::for_voxel(voxel_m)),
            fgr: FgrParams::for_voxel(voxel_m),
            icp_max_correspondence_m: 2.0 * voxel_m,
            icp_max_iterations: 30,
        }
    }
}

/// Wall-clock time per stage (ms). Stages that did not run stay 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimings {
    /// Voxel down-sampling of both clouds.
    pub downsample: f64,
    /// Normal estimation (and k-d tree builds).
    pub normals: f64,
    /// FPFH of both clouds and feature matching.
    pub features: f64,
    /// RANSAC or FGR.
    pub global: f64,
    /// ICP.
    pub refine: f64,
    /// Everything.
    pub total: f64,
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// A cloud ready for registration: down-sampled, with normals, a k-d tree and (optionally) FPFH.
/// Preparing the twin's partitions once and reusing them is what makes the partitioned
/// variants cheap per frame.
pub struct PreparedCloud {
    /// The down-sampled cloud, with normals.
    pub cloud: PointCloud,
    /// k-d tree over its points.
    pub index: SpatialIndex,
    /// FPFH per point, when requested.
    pub features: Option<Vec<Fpfh>>,
    /// The nearest-descriptor index over `features`, built once for a target (the twin's
    /// partitions are prepared once and matched every frame); None for a source, which is
    /// matched from, never into.
    pub feature_index: Option<FeatureIndex>,
    /// Which cells lie near the cloud (at 2 × voxel, the overlap score's truncation), built once
    /// for a target with features: global registration screens thousands of poses with it.
    pub occupancy: Option<OccupancyGrid>,
}

/// ICP iterations each RANSAC runner-up gets before it must beat the best refinement's score to
/// get the rest of the budget.
pub const ALTERNATIVE_SCREEN_ITERATIONS: usize = 6;

/// A screened runner-up this close to the best refinement (rad, m) is the same solution, and is
/// not refined further: a fifth of RANSAC's own distinctness bound (5°, 5 cm), well above ICP's
/// jitter on noisy clouds, where every runner-up tends to slide into the winner's basin.
const SAME_SOLUTION_RAD: f64 = 0.0175;
const SAME_SOLUTION_M: f64 = 0.01;

/// Minimum points a cloud must keep after down-sampling.
pub const MIN_POINTS: usize = 10;

impl PreparedCloud {
    /// Down-samples `raw`, estimates normals facing `viewpoint` (in `raw`'s frame: the sensor
    /// origin for a sensor cloud) unless `raw` already has normals, and computes FPFH if asked.
    pub fn prepare(
        raw: &PointCloud,
        role: CloudRole,
        params: &PipelineParams,
        viewpoint: &Point3<f64>,
        with_features: bool,
        timings: &mut StageTimings,
    ) -> Result<Self, RegistrationError> {
        let cloud_err = |cause| RegistrationError::Cloud { role, cause };
        let too_few = |got: usize| RegistrationError::TooFewPoints {
            role,
            method: "registration",
            needed: MIN_POINTS,
            got,
            dropped: raw.non_finite_dropped(),
        };
        if raw.len() < MIN_POINTS {
            return Err(too_few(raw.len()));
        }
        let t = Instant::now();
        let down = voxel_downsample(raw, params.voxel_m).map_err(cloud_err)?;
        timings.downsample += ms_since(t);
        if down.len() < MIN_POINTS {
            return Err(too_few(down.len()));
        }
        let t = Instant::now();
        let index = SpatialIndex::build(down.points());
        let cloud = if down.normals().is_some() {
            down
        } else {
            let normals =
                estimate_normals(&down, &index, params.normals, viewpoint).map_err(cloud_err)?;
            down.with_normals(normals).map_err(cloud_err)?
        };
        timings.normals += ms_since(t);
        let features = if with_features {
            let t = Instant::now();
            let f = compute_fpfh(&cloud, &index, params.fpfh).map_err(cloud_err)?;
            timings.features += ms_since(t);
            Some(f)
        } else {
            None
        };
        let feature_index = match (&features, role) {
            (Some(f), CloudRole::Target) => {
                let t = Instant::now();
                let index = FeatureIndex::build(f);
                timings.features += ms_since(t);
                Some(index)
            }
            _ => None,
        };
        let occupancy = match (&feature_index, &params.consistency) {
            (Some(_), Some(c)) => {
                let t = Instant::now();
                let grid = OccupancyGrid::build(cloud.points(), c.score_truncation_m);
                timings.features += ms_since(t);
                grid
            }
            _ => None,
        };
        Ok(Self {
            cloud,
            index,
            features,
            feature_index,
            occupancy,
        })
    }
}

/// What a pipeline run produced.
#[derive(Debug, Clone)]
pub struct PipelineOutput {
    /// The estimate.
    pub result: RegistrationResult,
    /// Time per stage (ms).
    pub timings: StageTimings,
    /// Feature correspondences fed to the global method (0 for ICP).
    pub correspondences: usize,
    /// Source points after down-sampling.
    pub source_points: usize,
    /// Target points after down-sampling.
    pub target_points: usize,
    /// Source points dropped on input because a coordinate was NaN or infinite.
    pub source_non_finite_dropped: usize,
    /// Target points dropped likewise.
    pub target_non_finite_dropped: usize,
}

/// Runs `method` on raw clouds. `init` seeds the local (ICP) methods; global methods ignore it.
/// The source is assumed to be a sensor cloud (normals face its frame's origin); the target's
/// normals are kept if it has them, else they face the target frame's origin.
pub fn register(
    source: &PointCloud,
    target: &PointCloud,
    init: &Isometry3<f64>,
    method: Method,
    params: &PipelineParams,
) -> Result<PipelineOutput, RegistrationError> {
    let t0 = Instant::now();
    let mut timings = StageTimings::default();
    let features = method.needs_features();
    let src = PreparedCloud::prepare(
        source,
        CloudRole::Source,
        params,
        &Point3::origin(),
        features,
        &mut timings,
    )?;
    // Only ransac+icp screens poses with the target's occupancy grid; a one-shot target for
    // another method is prepared without it.
    let target_params = PipelineParams {
        consistency: params.consistency.filter(|_| method == Method::RansacIcp),
        ..*params
    };
    let dst = PreparedCloud::prepare(
        target,
        CloudRole::Target,
        &target_params,
        &Point3::origin(),
        features,
        &mut timings,
    )?;
    let mut out = register_prepared(&src, &dst, init, method, params)?;
    out.timings.downsample = timings.downsample;
    out.timings.normals = timings.normals;
    out.timings.features += timings.features;
    out.timings.total = ms_since(t0);
    out.source_non_finite_dropped = source.non_finite_dropped();
    out.target_non_finite_dropped = target.non_finite_dropped();
    Ok(out)
}

/// Runs `method` on prepared clouds (features must be present for global methods). Timings
/// cover only the stages run here (matching, global, refine).
pub fn register_prepared(
    source: &PreparedCloud,
    target: &PreparedCloud,
    init: &Isometry3<f64>,
    method: Method,
    params: &PipelineParams,
) -> Result<PipelineOutput, RegistrationError> {
    let t0 = Instant::now();
    let mut timings = StageTimings::default();
    let src_pts = source.cloud.points();
    let dst_pts = target.cloud.points();
    let dst_normals = target.cloud.normals();
    let mut correspondences = 0;

    let mut alternatives = Vec::new();
    let (global_pose, global_iterations, global_termination) = if method.needs_features() {
        let (Some(fs), Some(ft)) = (&source.features, &target.features) else {
            return Err(RegistrationError::InvalidParameter {
                name: "features",
                value: 0.0,
                reason: "global methods need FPFH on both prepared clouds",
            });
        };
        let t = Instant::now();
        let is_fgr = matches!(method, Method::Fgr | Method::FgrIcp);
        let built;
        let index = if let Some(index) = &target.feature_index {
            index
        } else {
            built = FeatureIndex::build(ft);
            &built
        };
        // FGR keeps the set it did not pick, for when its tuple test finds nothing (below).
        let (corr, other) = if is_fgr && params.fgr.crosscheck {
            cross_checked_matches(fs, ft, index).split_preferred()
        } else {
            let mutual = !is_fgr && params.mutual_filter;
            (match_features_indexed(fs, ft, index, mutual), Vec::new())
        };
        timings.features += ms_since(t);
        correspondences = corr.len();
        let t = Instant::now();
        let out = match (method, &params.consistency) {
            (Method::RansacIcp, Some(consistency)) => {
                let found = ransac(src_pts, dst_pts, &corr, &params.ransac);
                let clouds = MatchedClouds {
                    source: src_pts,
                    source_normals: source.cloud.normals(),
                    target: dst_pts,
                    target_normals: dst_normals,
                    target_index: &target.index,
                    target_occupancy: target.occupancy.as_ref(),
                };
                let (cliques, _) = clique_hypotheses(&clouds, &corr, consistency);
                // Every candidate, RANSAC's and the cliques', is ranked by the same overlap
                // score; the best is refined fully and the rest are screened (below).
                let (iterations, termination, mut candidates) = match found {
                    Ok(o) => {
                        let mut c = vec![o.target_from_source];
                        c.extend(o.alternatives);
                        (o.iterations, o.termination, c)
                    }
                    Err(e) if cliques.is_empty() => return Err(e),
                    Err(_) => (0, Termination::Completed, Vec::new()),
                };
                let scored = even_sample(src_pts, consistency.score_points);
                let mut ranked: Vec<(f64, Isometry3<f64>)> = candidates
                    .drain(..)
                    .map(|pose| {
                        let score = overlap_score(
                            &pose,
                            &scored,
                            &target.index,
                            consistency.score_truncation_m,
                        );
                        (score, pose)
                    })
                    .chain(cliques.iter().map(|h| (h.score, h.target_from_source)))
                    .collect();
                ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
                let mut poses = ranked.into_iter().map(|(_, pose)| pose);
                let Some(best) = poses.next() else {
                    return Err(RegistrationError::TooFewCorrespondences {
                        stage: "RANSAC and consistency cliques",
                        found: corr.len(),
                        needed: 3,
                    });
                };
                alternatives = poses.collect();
                (best, iterations, termination)
            }
            (Method::Ransac | Method::RansacIcp, _) => {
                let o = ransac(src_pts, dst_pts, &corr, &params.ransac)?;
                alternatives = o.alternatives;
                (o.target_from_source, o.iterations, o.termination)
            }
            _ => {
                let o = match fgr(src_pts, dst_pts, &corr, &params.fgr) {
                    // On sparse or small clouds the chosen matches can hold no three that agree
                    // in shape (issue #19: 12 of 200 partitioned views at 5 cm); FGR then tries
                    // the other set (the mutual matches when it had fallen back to the forward
                    // ones, and the reverse).
                    Err(RegistrationError::TooFewCorrespondences { found, .. })
                        if other.len() >= 3 =>
                    {
                        tracing::debug!(
                            matches = corr.len(),
                            tuples = found,
                            other = other.len(),
                            "no consistent FGR tuple among the chosen feature matches, \
                             trying the other set"
                        );
                        correspondences = other.len();
                        fgr(src_pts, dst_pts, &other, &params.fgr)?
                    }
                    result => result?,
                };
                (o.target_from_source, o.iterations, Termination::Completed)
            }
        };
        timings.global = ms_since(t);
        out
    } else {
        (*init, 0, Termination::Completed)
    };

    let result = match method {
        Method::Ransac | Method::Fgr => {
            let t = Instant::now();
            let stats = evaluate_alignment(
                src_pts,
                dst_pts,
                dst_normals,
                &target.index,
                &global_pose,
                params.ransac.max_distance_m,
                ResidualKind::PointToPlane,
            );
            timings.refine = ms_since(t);
            RegistrationResult {
                target_from_source: global_pose,
                fitness: stats.fitness,
                inlier_rmse_m: stats.inlier_rmse_m,
                iterations: global_iterations,
                termination: global_termination,
                covariance: geometric_covariance(&stats),
            }
        }
        _ => {
            let variant = if method == Method::IcpPoint {
                IcpVariant::PointToPoint
            } else {
                IcpVariant::PointToPlane
            };
            let mut icp_params = IcpParams::new(params.icp_max_correspondence_m, variant);
            icp_params.max_iterations = params.icp_max_iterations;
            let t = Instant::now();
            // Refine the winner and RANSAC's distinct runners-up; keep the refinement with the
            // lowest truncated least squares Σ min(dᵢ², voxel²) over all source points, which
            // rewards overlap and precision together. Fitness alone cannot tell a solution slid
            // along a pipe from the right one (it chose wrongly on 3.5 % of partitioned views).
            // Only the winner's failure is fatal.
            let first = icp(
                src_pts,
                dst_pts,
                dst_normals,
                &target.index,
                &global_pose,
                &icp_params,
            )?;
            let mut best_score = first.stats.truncated_sq_sum(params.voxel_m);
            let mut best = first.result;
            // A runner-up gets a few iterations first, and the rest of the budget only if it
            // already beats the best; one that slid into the best's basin is dropped. On a noise
            // burst's clouds registration fails outright (0 of 40 views within 5°/10 cm, `cargo
            // bench --bench perception -- noisy`), ICP never converges, and refining every
            // runner-up to the full budget was half the frame — work still in flight when the
            // burst ends delays guidance's return (issue #14). Partitioned success on nominal views
            // is unchanged (100 %, `spirit eval registration --seed 7`; OOD 13 → 12 %, all
            // failures either way); whole-twin RANSAC+ICP, which no product path uses, drops from
            // 12 to 8 %: a runner-up that needs more than the screen to overtake is lost (a
            // margin of 1.3 keeps 12 % but saves nothing on noisy frames). BENCHMARKS.md.
            let screen_params = IcpParams {
                max_iterations: ALTERNATIVE_SCREEN_ITERATIONS.min(icp_params.max_iterations),
                ..icp_params
            };
            for alt in &alternatives {
                let Ok(screened) = icp(
                    src_pts,
                    dst_pts,
                    dst_normals,
                    &target.index,
                    alt,
                    &screen_params,
                ) else {
                    continue;
                };
                let screened_score = screened.stats.truncated_sq_sum(params.voxel_m);
                let pose = &screened.result.target_from_source;
                let same_as_best = rotation_angle_between(pose, &best.target_from_source)
                    < SAME_SOLUTION_RAD
                    && translation_between(pose, &best.target_from_source) < SAME_SOLUTION_M;
                if same_as_best {
                    // It fell into the best's basin: refining it further would only redo that.
                    continue;
                }
                let outcome = if screened.result.termination == Termination::MaxIterations
                    && screened_score < best_score
                {
                    let rest = IcpParams {
                        max_iterations: icp_params
                            .max_iterations
                            .saturating_sub(screen_params.max_iterations)
                            .max(1),
                        ..icp_params
                    };
                    icp(
                        src_pts,
                        dst_pts,
                        dst_normals,
                        &target.index,
                        &screened.result.target_from_source,
                        &rest,
                    )
                    .ok()
                    .map(|mut o| {
                        o.result.iterations += screened.result.iterations;
                        o
                    })
                } else {
                    Some(screened)
                };
                if let Some(o) = outcome {
                    let score = o.stats.truncated_sq_sum(params.voxel_m);
                    if score < best_score {
                        best_score = score;
                        best = o.result;
                    }
                }
            }
            timings.refine = ms_since(t);
            best
        }
    };
    timings.total = ms_since(t0);
    Ok(PipelineOutput {
        result,
        timings,
        correspondences,
        source_points: source.cloud.len(),
        target_points: target.cloud.len(),
        source_non_finite_dropped: source.cloud.non_finite_dropped(),
        target_non_finite_dropped: target.cloud.non_finite_dropped(),
    })
}
