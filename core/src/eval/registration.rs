//! `spirit eval registration`: every classical method, global and partitioned, on seeded views.

use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::cloud::{PointCloud, SpatialIndex};
use crate::lie::{apply_pose_error, rotation_angle_between, translation_between};
use crate::registration::pipeline::{
    Method, PipelineParams, PreparedCloud, StageTimings, register_prepared,
};
use crate::registration::{CloudRole, RegistrationError};
use crate::twin::{
    Bvh, DepthCamera, DigitalTwin, OodParams, TaskMode, TwinError, ViewSamplingParams, ViewSplit,
    corrupt_ood, sample_views,
};

/// Success thresholds of the evaluation (issue #2): rotation error below 5°, translation below 0.1 m.
pub const SUCCESS_ROTATION_DEG: f64 = 5.0;
/// See [`SUCCESS_ROTATION_DEG`].
pub const SUCCESS_TRANSLATION_M: f64 = 0.1;

/// Density (points/m²) at which the twin is sampled into reference clouds: ~1.6 cm spacing,
/// well below any voxel size used for registration.
pub const TWIN_DENSITY_PER_M2: f64 = 4000.0;

/// Registering against the whole twin or against the active mode's partition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Scope {
    /// The whole twin is the target (the paper's RG, FG).
    Global,
    /// The mode's partition `Q_m` is the target (RP, FP).
    Partitioned,
}

/// One evaluation frame: a sensor cloud and its ground truth.
#[derive(Debug, Clone)]
pub struct RegistrationScene {
    /// Task mode (selects the partition).
    pub mode: TaskMode,
    /// Index of the view in that mode's view set.
    pub view_index: usize,
    /// The measured cloud, sensor frame.
    pub source: PointCloud,
    /// Ground truth camera pose.
    pub world_from_sensor: Isometry3<f64>,
    /// Whether the OOD corruption was applied.
    pub ood: bool,
}

/// Everything fixed across scenes: the twin, its prepared reference clouds and the parameters.
pub struct EvalSetup {
    /// The twin.
    pub twin: DigitalTwin,
    /// Its BVH (for rendering scenes).
    pub bvh: Bvh,
    /// The whole twin, prepared (down-sampled, normals, FPFH).
    pub global_target: PreparedCloud,
    /// One prepared partition per mode, in the partition frame.
    pub partition_targets: Vec<PreparedCloud>,
    /// A k-d tree over the dense twin cloud (view clearance checks).
    pub twin_index: SpatialIndex,
    /// Pipeline parameters.
    pub params: PipelineParams,
    /// The depth camera.
    pub camera: DepthCamera,
    /// Milliseconds spent preparing the targets (amortised: the twin is static).
    pub target_prepare_ms: f64,
}

impl EvalSetup {
    /// Builds the twin, samples it and prepares every target once.
    pub fn new(
        twin: DigitalTwin,
        params: PipelineParams,
        camera: DepthCamera,
    ) -> Result<Self, EvalError> {
        let t = Instant::now();
        let bvh = twin.bvh()?;
        let dense = twin.sample_cloud(TWIN_DENSITY_PER_M2, 1);
        let mut timings = StageTimings::default();
        let origin = Point3::origin();
        let global_target = PreparedCloud::prepare(
            &dense,
            CloudRole::Target,
            &params,
            &origin,
            true,
            &mut timings,
        )?;
        let partition_targets = TaskMode::ALL
            .iter()
            .map(|&m| {
                let q = twin.partition_cloud(m, &bvh)?;
                Ok(PreparedCloud::prepare(
                    &q,
                    CloudRole::Target,
                    &params,
                    &origin,
                    true,
                    &mut timings,
                )?)
            })
            .collect::<Result<Vec<_>, EvalError>>()?;
        let twin_index = SpatialIndex::build(dense.points());
        Ok(Self {
            twin,
            bvh,
            global_target,
            partition_targets,
            twin_index,
            params,
            camera,
            target_prepare_ms: t.elapsed().as_secs_f64() * 1e3,
        })
    }

    /// `n` scenes from the test split, modes in turn, each rendered with its own seed; with `ood`
    /// the corruption of paper §V-A is applied.
    pub fn scenes(
        &self,
        n: usize,
        ood: Option<&OodParams>,
        seed: u64,
    ) -> Result<Vec<RegistrationScene>, EvalError> {
        let view_params = ViewSamplingParams {
            seed,
            ..ViewSamplingParams::default()
        };
        let test_views: Vec<(TaskMode, Vec<Isometry3<f64>>, Vec<usize>)> = TaskMode::ALL
            .iter()
            .map(|&m| {
                let set = sample_views(self.twin.partition(m), &self.twin_index, &view_params)?;
                let idx = set.indices(ViewSplit::Test);
                Ok((m, set.views, idx))
            })
            .collect::<Result<_, TwinError>>()?;
        (0..n)
            .map(|k| {
                let (mode, views, test) = &test_views[k % 4];
                let view_index = test[(k / 4) % test.len()];
                let world_from_sensor = views[view_index];
                let frame_seed = seed
                    .wrapping_add(k as u64)
                    .wrapping_mul(0x2545_F491_4F6C_DD1D);
                let clean = self
                    .camera
                    .capture(&self.bvh, &world_from_sensor, frame_seed)?;
                let source = match ood {
                    Some(p) => corrupt_ood(&clean, p, frame_seed ^ 0x55),
                    None => clean,
                };
                Ok(RegistrationScene {
                    mode: *mode,
                    view_index,
                    source,
                    world_from_sensor,
                    ood: ood.is_some(),
                })
            })
            .collect()
    }

    /// The reference and the true `target_from_source` of a scene for a scope.
    pub fn target_and_truth(
        &self,
        scene: &RegistrationScene,
        scope: Scope,
    ) -> (&PreparedCloud, Isometry3<f64>) {
        match scope {
            Scope::Global => (&self.global_target, scene.world_from_sensor),
            Scope::Partitioned => (
                &self.partition_targets[scene.mode.index()],
                self.twin
                    .partition(scene.mode)
                    .world_from_partition
                    .inverse()
                    * scene.world_from_sensor,
            ),
        }
    }
}

/// Why the evaluation could not run (errors of single methods are recorded, not raised).
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Building or rendering the twin failed.
    #[error(transparent)]
    Twin(#[from] TwinError),
    /// Preparing a reference cloud failed.
    #[error(transparent)]
    Registration(#[from] RegistrationError),
}

/// One method on one scene.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CaseRecord {
    /// The method.
    pub method: Method,
    /// Global or partitioned.
    pub scope: Scope,
    /// Task mode of the scene.
    pub mode: TaskMode,
    /// Per-frame time (ms): source preparation plus registration; target preparation excluded.
    pub time_ms: f64,
    /// Rotation error (deg); NaN when the method failed to return a pose.
    pub rotation_error_deg: f64,
    /// Translation error (m); NaN when it failed.
    pub translation_error_m: f64,
    /// Within the success thresholds.
    pub success: bool,
    /// The error, if the method returned none.
    pub error: Option<String>,
    /// Fraction of the (down-sampled) source within two voxels of the target at the true pose:
    /// how much of what the sensor saw is in the reference at all.
    pub overlap: f64,
}

/// The initial pose given to the local (ICP) methods: the truth perturbed by `rotation_deg` about
/// a random axis and `translation_m` along a random direction (seeded).
pub fn perturbed_init(
    truth: &Isometry3<f64>,
    rotation_deg: f64,
    translation_m: f64,
    rng: &mut impl Rng,
) -> Isometry3<f64> {
    let mut unit = || {
        Vector3::new(
            StandardNormal.sample(&mut *rng),
            StandardNormal.sample(&mut *rng),
            StandardNormal.sample(&mut *rng),
        )
        .try_normalize(1e-12)
        .unwrap_or_else(Vector3::x)
    };
    let dt = unit() * translation_m;
    let dw = unit() * rotation_deg.to_radians();
    apply_pose_error(
        truth,
        &nalgebra::Vector6::new(dt.x, dt.y, dt.z, dw.x, dw.y, dw.z),
    )
}

/// Runs every `(method, scope)` on a scene. ICP methods start from the truth perturbed by
/// 10°/0.15 m (seeded by `seed`). Source preparation is timed once per scene and charged to
/// every method that needs it.
pub fn evaluate_scene(
    setup: &EvalSetup,
    scene: &RegistrationScene,
    runs: &[(Method, Scope)],
    icp_max_correspondence_m: f64,
    seed: u64,
) -> Vec<CaseRecord> {
    let origin = Point3::origin();
    let t = Instant::now();
    let mut timings = StageTimings::default();
    let with_features = PreparedCloud::prepare(
        &scene.source,
        CloudRole::Source,
        &setup.params,
        &origin,
        true,
        &mut timings,
    );
    let features_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let without = PreparedCloud::prepare(
        &scene.source,
        CloudRole::Source,
        &setup.params,
        &origin,
        false,
        &mut timings,
    );
    let plain_ms = t.elapsed().as_secs_f64() * 1e3;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    runs.iter()
        .map(|&(method, scope)| {
            let (target, truth) = setup.target_and_truth(scene, scope);
            let init = perturbed_init(&truth, 10.0, 0.15, &mut rng);
            let (prepared, prep_ms) = if method.is_local() {
                (&without, plain_ms)
            } else {
                (&with_features, features_ms)
            };
            let mut params = setup.params;
            if method.is_local() {
                params.icp_max_correspondence_m = icp_max_correspondence_m;
            }
            let overlap = with_features.as_ref().map_or(0.0, |src| {
                crate::registration::evaluate_alignment(
                    src.cloud.points(),
                    target.cloud.points(),
                    None,
                    &target.index,
                    &truth,
                    2.0 * setup.params.voxel_m,
                    crate::registration::ResidualKind::PointToPoint,
                )
                .fitness
            });
            let outcome = match prepared {
                Ok(src) => register_prepared(src, target, &init, method, &params)
                    .map(|o| (o.result.target_from_source, o.timings.total)),
                Err(e) => Err(e.clone()),
            };
            match outcome {
                Ok((pose, ms)) => {
                    let rot = rotation_angle_between(&pose, &truth).to_degrees();
                    let trans = translation_between(&pose, &truth);
                    CaseRecord {
                        method,
                        scope,
                        mode: scene.mode,
                        time_ms: prep_ms + ms,
                        rotation_error_deg: rot,
                        translation_error_m: trans,
                        success: rot < SUCCESS_ROTATION_DEG && trans < SUCCESS_TRANSLATION_M,
                        error: None,
                        overlap,
                    }
                }
                Err(e) => CaseRecord {
                    method,
                    scope,
                    mode: scene.mode,
                    time_ms: prep_ms,
                    rotation_error_deg: f64::NAN,
                    translation_error_m: f64::NAN,
                    success: false,
                    error: Some(e.to_string()),
                    overlap,
                },
            }
        })
        .collect()
}

/// Aggregates of one `(method, scope)` over all scenes.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MethodSummary {
    /// The paper's label where it has one (RG, FG, RP, FP), else method/scope.
    pub label: String,
    /// The method.
    pub method: Method,
    /// Global or partitioned.
    pub scope: Scope,
    /// Scenes run.
    pub runs: usize,
    /// Fraction within the success thresholds.
    pub success_rate: f64,
    /// Median per-frame time (ms).
    pub median_time_ms: f64,
    /// 90th-percentile per-frame time (ms).
    pub p90_time_ms: f64,
    /// Median rotation error (deg) over runs that returned a pose.
    pub median_rotation_deg: f64,
    /// Median translation error (m) over runs that returned a pose.
    pub median_translation_m: f64,
    /// Runs that returned an error instead of a pose.
    pub errors: usize,
}

/// The paper's name for a combination (Fig. 4), or a descriptive one.
pub fn label(method: Method, scope: Scope) -> String {
    match (method, scope) {
        (Method::Ransac, Scope::Global) => "RG".into(),
        (Method::Fgr, Scope::Global) => "FG".into(),
        (Method::Ransac, Scope::Partitioned) => "RP".into(),
        (Method::Fgr, Scope::Partitioned) => "FP".into(),
        (m, Scope::Global) => format!("{} (global)", m.name()),
        (m, Scope::Partitioned) => format!("{} (partition)", m.name()),
    }
}

/// The q-quantile (0..1) of `v` by nearest rank; NaN for an empty slice.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let rank = ((q * s.len() as f64).ceil() as usize).clamp(1, s.len());
    s[rank - 1]
}

/// Summaries in the order of `runs`.
pub fn summarize(records: &[CaseRecord], runs: &[(Method, Scope)]) -> Vec<MethodSummary> {
    runs.iter()
        .map(|&(method, scope)| {
            let rs: Vec<&CaseRecord> = records
                .iter()
                .filter(|r| r.method == method && r.scope == scope)
                .collect();
            let times: Vec<f64> = rs.iter().map(|r| r.time_ms).collect();
            let rot: Vec<f64> = rs.iter().map(|r| r.rotation_error_deg).collect();
            let trans: Vec<f64> = rs.iter().map(|r| r.translation_error_m).collect();
            MethodSummary {
                label: label(method, scope),
                method,
                scope,
                runs: rs.len(),
                success_rate: if rs.is_empty() {
                    0.0
                } else {
                    rs.iter().filter(|r| r.success).count() as f64 / rs.len() as f64
                },
                median_time_ms: quantile(&times, 0.5),
                p90_time_ms: quantile(&times, 0.9),
                median_rotation_deg: quantile(&rot, 0.5),
                median_translation_m: quantile(&trans, 0.5),
                errors: rs.iter().filter(|r| r.error.is_some()).count(),
            }
        })
        .collect()
}

/// Every method in both scopes, the default evaluation set.
pub fn all_runs() -> Vec<(Method, Scope)> {
    [Scope::Global, Scope::Partitioned]
        .iter()
        .flat_map(|&s| Method::ALL.iter().map(move |&m| (m, s)))
        .collect()
}
