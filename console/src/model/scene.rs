//! [`SceneState`]: the latest cloud, robot, estimate and authority state, and the world-frame
//! poses derived from them for the 3D view.
//!
//! Frames (DESIGN §2): the cloud arrives in the sensor frame; the robot reports
//! `world_from_sensor`; the estimate is `partition_from_sensor` (`target_from_sensor` on the
//! wire). The perceived partition is `world_from_sensor · partition_from_sensor⁻¹` and the
//! perceived fixture target `s_a = world_from_sensor · partition_from_sensor⁻¹ ·
//! partition_from_goal`, exactly as the authority node builds it (`sim::fixture_target`, through
//! core's `viewer::Perceived`, as the bridge does).

use std::collections::VecDeque;
use std::sync::Arc;

use nalgebra::{Isometry3, Matrix3};
use spirit_core::authority::{EstimateInput, PedalRequest};
use spirit_core::cloud::PointCloud;
use spirit_core::msg::convert::ReceivedEstimate;
use spirit_core::sim::{HapticSnapshot, RobotSnapshot, TaskTolerances};
use spirit_core::task_mode::TaskMode;
use spirit_core::viewer::{AuthorityView, Perceived, SceneContent, SceneGlyphs, SensorPoseHistory};

use super::twin_view::TwinView;
use spirit_core::lie::covariance_glyph::GlyphError;

/// One estimate as the console shows it.
#[derive(Debug, Clone)]
pub struct EstimateView {
    /// Stamp, mode, Σ and perception's error flag.
    pub input: EstimateInput,
    /// `partition_from_sensor`.
    pub partition_from_sensor: Isometry3<f64>,
    /// Method label (`ransac+icp`, `gp`, …).
    pub method: String,
    /// Cloud stamp → estimate published (ms).
    pub latency_ms: f64,
    /// tr Σ.
    pub trace: f64,
    /// Why Σ cannot be drawn (non-finite, not positive definite), if so.
    pub glyph_error: Option<GlyphError>,
}

impl EstimateView {
    /// Wraps a decoded estimate and checks its Σ.
    pub fn new(estimate: ReceivedEstimate) -> Self {
        let ReceivedEstimate {
            input,
            partition_from_sensor,
            method,
            latency_ns,
        } = estimate;
        let s = &input.covariance;
        let glyph_error = if s.iter().any(|v| !v.is_finite()) {
            Some(GlyphError::NonFinite)
        } else if ((s + s.transpose()) * 0.5).cholesky().is_none() {
            let min = nalgebra::SymmetricEigen::new((s + s.transpose()) * 0.5)
                .eigenvalues
                .min();
            Some(GlyphError::NotPositive(min))
        } else {
            None
        };
        Self {
            trace: s.trace(),
            input,
            partition_from_sensor,
            method,
            latency_ms: latency_ns as f64 * 1e-6,
            glyph_error,
        }
    }

    /// Σ_tt (translation block).
    pub fn sigma_tt(&self) -> Matrix3<f64> {
        self.input.covariance.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Σ_ωω (rotation block).
    pub fn sigma_ww(&self) -> Matrix3<f64> {
        self.input.covariance.fixed_view::<3, 3>(3, 3).into_owned()
    }
}

/// Robot states kept to place each cloud with the camera pose of its own instant.
const ROBOT_HISTORY: usize = 2000;
/// Clouds kept so that an estimate, which arrives after its cloud (often after a newer one),
/// registers the cloud it was computed from.
const CLOUD_HISTORY: usize = 8;

/// The latest of everything the 3D view and panels show.
pub struct SceneState {
    twin: Arc<TwinView>,
    /// Latest sensor cloud (sensor frame).
    pub cloud: Option<Arc<PointCloud>>,
    recent_clouds: VecDeque<Arc<PointCloud>>,
    /// The cloud the latest estimate was computed from (matched by stamp), `None` when that
    /// cloud never arrived or has been dropped from the history: then nothing is drawn
    /// registered rather than a newer cloud with an older estimate.
    pub registered_cloud: Option<Arc<PointCloud>>,
    /// Where the cloud sits: `world_from_sensor` at its stamp (nearest robot state), or the
    /// identity for a cloud already in `world` (core's `SensorPoseHistory::world_from_cloud`).
    pub cloud_world_from_sensor: Option<Isometry3<f64>>,
    /// Latest robot state.
    pub robot: Option<RobotSnapshot>,
    robot_history: SensorPoseHistory,
    /// Latest estimate.
    pub estimate: Option<EstimateView>,
    /// Latest authority state.
    pub authority: Option<AuthorityView>,
    /// Latest haptic state.
    pub haptic: Option<HapticSnapshot>,
    /// Latest pedal message seen on the link (request, pressed, stamp).
    pub pedal_seen: Option<(PedalRequest, bool, i64)>,
    /// Latest commanded force norm (N).
    pub wrench_n: Option<f64>,
    /// Bumped when the cloud or the estimate changes (the 3D view re-uploads its cloud layer).
    pub cloud_generation: u64,
    /// The newest `scene` from the authority side (absent from recordings made before it).
    pub published_scene: Option<SceneContent>,
}

/// A `scene` message is used while it draws an estimate no more than this older than the
/// newest estimate (ns); beyond, the console derives the scene itself (as without the topic).
const SCENE_CURRENT_NS: i64 = 1_000_000_000;

impl SceneState {
    /// Empty, over `twin`.
    pub fn new(twin: Arc<TwinView>) -> Self {
        Self {
            twin,
            cloud: None,
            recent_clouds: VecDeque::new(),
            registered_cloud: None,
            cloud_world_from_sensor: None,
            robot: None,
            robot_history: SensorPoseHistory::new(ROBOT_HISTORY),
            estimate: None,
            authority: None,
            haptic: None,
            pedal_seen: None,
            wrench_n: None,
            cloud_generation: 0,
            published_scene: None,
        }
    }

    /// The twin.
    pub fn twin(&self) -> &TwinView {
        &self.twin
    }

    /// A new cloud.
    pub fn set_cloud(&mut self, cloud: PointCloud) {
        self.cloud_world_from_sensor = self
            .robot_history
            .world_from_cloud(cloud.frame_id(), cloud.stamp_ns());
        let cloud = Arc::new(cloud);
        if self.recent_clouds.len() == CLOUD_HISTORY {
            self.recent_clouds.pop_front();
        }
        self.recent_clouds.push_back(Arc::clone(&cloud));
        // An estimate that arrived before its cloud (reordered links) finds it now.
        if self.registered_cloud.is_none()
            && let Some(e) = &self.estimate
            && e.input.stamp_ns == cloud.stamp_ns()
        {
            self.registered_cloud = Some(Arc::clone(&cloud));
        }
        self.cloud = Some(cloud);
        self.cloud_generation += 1;
    }

    /// A new robot state.
    pub fn set_robot(&mut self, r: RobotSnapshot) {
        self.robot_history.insert(r.stamp_ns, r.world_from_sensor);
        if self.cloud_world_from_sensor.is_none()
            && let Some(c) = &self.cloud
        {
            self.cloud_world_from_sensor = self
                .robot_history
                .world_from_cloud(c.frame_id(), c.stamp_ns());
            self.cloud_generation += 1;
        }
        self.robot = Some(r);
    }

    /// A new estimate; the registered cloud becomes the cloud of the same stamp.
    pub fn set_estimate(&mut self, e: EstimateView) {
        self.registered_cloud = self
            .recent_clouds
            .iter()
            .rev()
            .find(|c| c.stamp_ns() == e.input.stamp_ns)
            .cloned();
        self.estimate = Some(e);
        self.cloud_generation += 1;
    }

    /// `world_from_sensor` of the robot state nearest to `stamp_ns` (the newest for an
    /// unstamped sample: core's [`SensorPoseHistory`], the bridge's too).
    pub fn world_from_sensor_at(&self, stamp_ns: i64) -> Option<Isometry3<f64>> {
        self.robot_history.world_from_sensor_at(stamp_ns)
    }

    /// The active mode: the estimate's, else the authority's, else the robot's.
    pub fn mode(&self) -> Option<TaskMode> {
        self.authority
            .as_ref()
            .and_then(|a| a.mode)
            .or_else(|| self.robot.as_ref().and_then(|r| r.mode))
            .or_else(|| self.estimate.as_ref().map(|e| e.input.mode))
    }

    /// The authority side's `scene` while it draws the newest estimate (the bridge's rule).
    pub fn current_scene(&self) -> Option<&SceneContent> {
        let scene = self.published_scene.as_ref()?;
        let newest = self
            .estimate
            .as_ref()
            .map_or(i64::MIN, |e| e.input.stamp_ns);
        (scene.estimate_stamp_ns >= newest.saturating_sub(SCENE_CURRENT_NS)).then_some(scene)
    }

    /// The `scene` topic's glyphs at `k` σ while it is current; `None` without it (derive them
    /// from the estimate) — `Some(None)`: the topic says Σ is not valid.
    pub fn published_glyphs(&self, k: f64) -> Option<Option<SceneGlyphs>> {
        self.current_scene()
            .map(|s| s.glyphs.as_ref().map(|g| g.at_k(s.k_sigma, k)))
    }

    /// The perceived partition and fixture target: the `scene` topic's while it is current,
    /// else derived from the latest estimate (core's [`Perceived`], the bridge's too).
    pub fn perceived(&self) -> Option<Perceived> {
        if let Some(s) = self.current_scene() {
            return Some(Perceived {
                world_from_partition: s.world_from_partition,
                fixture_target: s.fixture_target,
            });
        }
        let e = self.estimate.as_ref()?;
        Perceived::of(
            &self.twin.world_from_partition,
            &TaskTolerances::default(),
            &e.partition_from_sensor,
            e.input.mode,
            e.input.stamp_ns,
            &self.robot_history,
            self.robot.as_ref()?,
        )
    }

    /// The perceived partition `world_from_partition` of the latest estimate, placed with the
    /// camera pose of the estimate's cloud.
    pub fn perceived_world_from_partition(&self) -> Option<Isometry3<f64>> {
        self.perceived().map(|p| p.world_from_partition)
    }

    /// The perceived fixture target `s_a` (world), as the authority node applies it.
    pub fn fixture_target(&self) -> Option<Isometry3<f64>> {
        self.perceived().map(|p| p.fixture_target)
    }

    /// Tool → fixture target: (translation m, rotation angle rad).
    pub fn tool_to_fixture(&self) -> Option<(f64, f64)> {
        let tool = self.robot.as_ref()?.world_from_tool;
        let target = self.fixture_target()?;
        let d = tool.inverse() * target;
        Some((d.translation.vector.norm(), d.rotation.angle()))
    }

    /// The cloud and `world_from_sensor` from the robot's kinematics: the cloud in the world is
    /// `world_from_sensor · p` (transformed point by point by the caller: no copy of a 1 M-point
    /// cloud).
    pub fn sensor_placement(&self) -> Option<(&PointCloud, Isometry3<f64>)> {
        Some((self.cloud.as_deref()?, self.cloud_world_from_sensor?))
    }

    /// The estimate's own cloud and the transform that registers it onto the twin:
    /// `world_from_partition · partition_from_sensor · p`, with the estimate's mode's true
    /// partition pose — where the cloud lands if the estimate is right (on the twin) or wrong
    /// (off it). `None` until the cloud the estimate was computed from is known.
    pub fn aligned_placement(&self) -> Option<(&PointCloud, Isometry3<f64>)> {
        let c = self.registered_cloud.as_deref()?;
        // A failed registration has no pose to draw the cloud with.
        let e = self
            .estimate
            .as_ref()
            .filter(|e| e.input.perception_error.is_none())?;
        Some((
            c,
            self.twin.world_from_partition[e.input.mode.index()] * e.partition_from_sensor,
        ))
    }
}
