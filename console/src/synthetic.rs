//! Deterministic synthetic sessions — the messages a running system would publish, made with
//! core's own conversions and its real authority rule — for the console's tests, benchmarks
//! and screenshots. Nothing here runs in a deployment.
//!
//! The robot's camera sits at the active mode's key view; the cloud is the twin partition seen
//! from there (subsampled); the estimate is the true `partition_from_sensor` with a small Σ,
//! or, inside the failure window, a large one, so [`Authority::decide`] switches to teleop.

use std::ops::Range;

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};
use spirit_core::authority::{
    Authority, AuthorityConfig, AuthorityInput, EstimateInput, PedalRequest,
};
use spirit_core::cloud::PointCloud;
use spirit_core::msg::RawSample;
use spirit_core::msg::cloud::cloud_to_foxglove;
use spirit_core::msg::convert::{
    EstimateFields, authority_event_to_wire, authority_state_to_wire, estimate_to_wire,
    robot_state_to_wire, wrench_to_wire,
};
use spirit_core::msg::schema::WireMessage;
use spirit_core::sim::RobotSnapshot;
use spirit_core::task_mode::TaskMode;

use crate::model::TwinView;

/// What to synthesise.
#[derive(Debug, Clone)]
pub struct SyntheticSession {
    /// Robot name in the keys.
    pub robot: String,
    /// First stamp (ns).
    pub start_ns: i64,
    /// Length (s).
    pub duration_s: f64,
    /// Control ticks per second (robot state, authority state, wrench).
    pub tick_hz: f64,
    /// Clouds (and estimates) per second.
    pub cloud_hz: f64,
    /// Points per cloud (at most the partition's).
    pub cloud_points: usize,
    /// Seconds (from the start) with a failed perception (large Σ → teleop).
    pub failure_s: Option<Range<f64>>,
    /// The task mode.
    pub mode: TaskMode,
}

impl Default for SyntheticSession {
    fn default() -> Self {
        Self {
            robot: "demo".into(),
            start_ns: 1_700_000_000_000_000_000,
            duration_s: 10.0,
            tick_hz: 1000.0,
            cloud_hz: 10.0,
            cloud_points: 3000,
            failure_s: None,
            mode: TaskMode::PickCage,
        }
    }
}

/// `n` points of `surface`: every k-th point when there are more, else the points repeated with
/// deterministic millimetre offsets (large clouds for benchmarks).
fn sample_points(surface: &[Point3<f64>], n: usize) -> Vec<Point3<f64>> {
    if surface.is_empty() || n == 0 {
        return Vec::new();
    }
    if n <= surface.len() {
        let step = surface.len() / n;
        return surface.iter().step_by(step).take(n).copied().collect();
    }
    (0..n)
        .map(|i| {
            let p = surface[i % surface.len()];
            let k = (i / surface.len()) as f64;
            let jitter = |phi: f64| ((k * phi).fract() - 0.5) * 0.004;
            p + Vector3::new(jitter(0.618_034), jitter(0.754_877), jitter(0.569_840))
        })
        .collect()
}

fn sample<M: WireMessage>(robot: &str, suffix: &str, m: &M, stamp_ns: i64) -> RawSample {
    RawSample {
        key: format!("spirit/{robot}/{suffix}"),
        schema: Some(M::SCHEMA_NAME.to_string()),
        payload: m.encode_to_vec(),
        received_ns: stamp_ns + 1_000_000,
    }
}

impl SyntheticSession {
    /// The messages in stamp order.
    pub fn messages(&self, twin: &TwinView) -> Result<Vec<RawSample>, String> {
        let beta = [2e-4; 4];
        // The paper's memoryless rule: α follows the failure window exactly, so the images
        // show its start and end where the session puts them.
        let mut authority = Authority::new(AuthorityConfig {
            beta,
            rule: spirit_core::authority::AuthorityRule::Paper,
            ..spirit_core::control::ControlParams::default().authority
        })?;
        let m = self.mode.index();
        let world_from_sensor = twin.key_views[m];
        let partition_from_sensor = twin.world_from_partition[m].inverse() * world_from_sensor;
        let partition = &twin.partition_in_world[m];
        let points_in_sensor = sample_points(partition, self.cloud_points)
            .into_iter()
            .map(|p| world_from_sensor.inverse() * p)
            .collect::<Vec<_>>();
        let tick_ns = (1e9 / self.tick_hz) as i64;
        let cloud_every = (self.tick_hz / self.cloud_hz).round().max(1.0) as i64;
        let ticks = (self.duration_s * self.tick_hz) as i64;
        let target = twin.world_from_partition[m];
        let start_tool = Isometry3::from_parts(
            Translation3::from(target.translation.vector + Vector3::new(-0.8, 0.3, 0.6)),
            UnitQuaternion::identity(),
        );
        let mut out = Vec::new();
        let mut estimate: Option<EstimateInput> = None;
        let robot = &self.robot;
        for k in 0..ticks {
            let t_ns = self.start_ns + k * tick_ns;
            let t_s = k as f64 / self.tick_hz;
            let failing = self.failure_s.as_ref().is_some_and(|w| w.contains(&t_s));
            if k % cloud_every == 0 {
                let cloud = PointCloud::new("sensor", points_in_sensor.clone()).with_stamp_ns(t_ns);
                out.push(sample(
                    robot,
                    "sensor/points",
                    &cloud_to_foxglove(&cloud),
                    t_ns,
                ));
                let sigma = if failing { 4e-3 } else { 2e-6 };
                let mut covariance = Matrix6::from_diagonal(&Vector6::repeat(sigma));
                covariance[(0, 1)] = sigma * 0.3;
                covariance[(1, 0)] = sigma * 0.3;
                let fields = EstimateFields {
                    stamp_ns: t_ns,
                    frame_id: "partition",
                    mode: self.mode,
                    target_from_sensor: partition_from_sensor,
                    covariance,
                    method: "synthetic",
                    latency_ns: 30_000_000,
                    error: None,
                };
                out.push(sample(
                    robot,
                    "perception/estimate",
                    &estimate_to_wire(&fields),
                    t_ns,
                ));
                estimate = Some(EstimateInput {
                    stamp_ns: t_ns,
                    mode: self.mode,
                    covariance,
                    perception_error: None,
                });
            }
            // The tool eases toward the target over the session.
            let f = (t_s / self.duration_s.max(1e-9)).clamp(0.0, 1.0);
            let ease = 0.5 - 0.5 * (std::f64::consts::PI * f).cos();
            let tool = start_tool.lerp_slerp(&target, ease);
            let snapshot = RobotSnapshot {
                stamp_ns: t_ns,
                world_from_tool: tool,
                twist: Vector6::zeros(),
                base_offset_m: Vector3::new(
                    0.02 * (t_s * 1.3).sin(),
                    0.02 * (t_s * 0.7).cos(),
                    0.0,
                ),
                mode: Some(self.mode),
                valve_angle_rad: 0.0,
                holding: false,
                world_from_sensor,
                task_goal: None,
            };
            out.push(sample(
                robot,
                "robot/state",
                &robot_state_to_wire(&snapshot),
                t_ns,
            ));
            let (decision, events) = authority.decide(&AuthorityInput {
                now_ns: t_ns,
                estimate: estimate.as_ref(),
                task_mode: Some(self.mode),
                pedal: PedalRequest::None,
                interlock: None,
                newest_frame_ns: None,
            });
            out.push(sample(
                robot,
                "authority/state",
                &authority_state_to_wire(t_ns, &decision, Some(self.mode)),
                t_ns,
            ));
            for e in &events {
                out.push(sample(
                    robot,
                    "authority/events",
                    &authority_event_to_wire(e),
                    t_ns,
                ));
            }
            let force = Vector6::new(8.0 * (t_s * 2.0).sin(), 3.0, -2.0 + f, 0.1, 0.0, 0.0);
            out.push(sample(
                robot,
                "cmd/wrench",
                &wrench_to_wire(t_ns, "world", &force),
                t_ns,
            ));
        }
        Ok(out)
    }
}

/// Writes `samples` to an in-memory MCAP file with core's recorder (log time = receive time),
/// as `spirit record` would have.
pub fn to_mcap(samples: &[RawSample]) -> Result<Vec<u8>, String> {
    use spirit_core::record::{Recorder, RecorderOptions};
    use std::collections::BTreeMap;
    let mut recorder = Recorder::new(std::io::Cursor::new(Vec::new()), RecorderOptions::default())
        .map_err(|e| e.to_string())?;
    let mut channels = BTreeMap::new();
    for s in samples {
        let schema = s.schema.as_deref().unwrap_or_default();
        let channel = if let Some(c) = channels.get(&s.key) {
            *c
        } else {
            let descriptor = spirit_core::msg::schema::descriptor_for(schema)
                .ok_or_else(|| format!("no descriptor for schema {schema}"))?;
            let c = recorder
                .channel(&s.key, schema, descriptor)
                .map_err(|e| e.to_string())?;
            channels.insert(s.key.clone(), c);
            c
        };
        recorder
            .write(
                channel,
                s.received_ns,
                s.received_ns - 1_000_000,
                &s.payload,
            )
            .map_err(|e| e.to_string())?;
    }
    recorder
        .finish()
        .map(std::io::Cursor::into_inner)
        .map_err(|e| e.to_string())
}
