//! The nodes' zenoh loops: each declares its publishers and subscribers on a [`Node`] and runs
//! until `stop` is set. The embedded demo runs them as threads of one process; `spirit sim`,
//! `spirit haptic`, `spirit perceive` and `spirit authority` run one each (DESIGN §6).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Vector3};

use super::counted::Counters;
use super::lock;
use super::lockstep::TICK_NS;
use super::perceive::{PerceptionOutput, perceive};
use super::ros2_robot::{RosRobotPorts, RosSensorPort};
use super::timing::{Histogram, LoopWake, loop_clock, sleep_until};
use crate::authority::EstimateInput;
use crate::control::{ControlInputs, ControlLoop, ControlOutput};
use crate::msg::Topic;
use crate::msg::cloud::{cloud_from_foxglove, cloud_to_foxglove};
use crate::msg::convert::ReceivedEstimate;
use crate::msg::convert::{
    authority_event_to_wire, authority_state_to_wire, estimate_from_wire, haptic_state_from_wire,
    haptic_state_to_wire, pedal_from_wire, robot_state_from_wire, robot_state_to_wire,
    wrench_from_wire, wrench_to_wire,
};
use crate::msg::image::gray_to_jpeg;
use crate::msg::v1;
use crate::net::{NetError, Node, wall_clock_ns};
use crate::perception::PoseEstimator;
use crate::sim::{HapticSim, RobotSim, SensorSim};
use crate::twin::depth_image;

/// The last frames' capture stamps with the true camera pose (`world_from_sensor`), for scoring.
pub type FrameTruth = Mutex<VecDeque<(i64, Isometry3<f64>)>>;

/// What every loop shares: when to stop, the counters, whether to ask for real-time priority.
#[derive(Clone, Default)]
pub struct LoopContext {
    /// Set to end every loop (any loop may set it: the sim does when the tasks are done).
    pub stop: Arc<AtomicBool>,
    /// Publication counters.
    pub counters: Counters,
    /// Ask for SCHED_FIFO in the 1 kHz loops.
    pub realtime: bool,
    /// How the 1 kHz loops wait without SCHED_FIFO.
    pub wake: LoopWake,
}

impl LoopContext {
    fn running(&self) -> bool {
        !self.stop.load(Ordering::Relaxed)
    }
}

/// The robot at 1 kHz: `cmd/wrench` in, `robot/state` out — or, with `ros`, as a ROS 2 robot
/// (`/tf`, joints, mode out, spirit's WrenchStamped in: [`RosRobotPorts`]); keeps `camera` (the
/// depth camera's pose, for the sensor in the same process) current. Sets `stop` at `end_ns`
/// (wall clock) and when the tasks are done, unless `repeat`: then the sequence starts again.
pub fn sim_loop(
    node: &Node,
    robot: &mut RobotSim,
    camera: &Mutex<Isometry3<f64>>,
    end_ns: Option<i64>,
    repeat: bool,
    ros: Option<&RosRobotPorts>,
    ctx: &LoopContext,
) -> Result<(), NetError> {
    let robot_pub = match ros {
        None => Some(
            ctx.counters
                .publisher::<v1::RobotState>(node, Topic::RobotState)?,
        ),
        Some(_) => None,
    };
    let wrench_sub = node.latest::<v1::Wrench>(Topic::CmdWrench)?;
    let clock = loop_clock("sim", ctx.realtime, ctx.wake);
    let t0 = Instant::now();
    let mut k: u64 = 0;
    let mut last_cmd = 0;
    while ctx.running() {
        k += 1;
        clock.sleep_until(t0 + Duration::from_millis(k));
        let now = wall_clock_ns();
        match ros {
            None => {
                if let Some((m, received)) = wrench_sub.newer_than(last_cmd) {
                    last_cmd = received;
                    if let Ok((_, w)) = wrench_from_wire(&m) {
                        robot.command(received, w);
                    }
                }
            }
            Some(ros) => {
                if let Some((w, received)) = ros.command_newer_than(last_cmd) {
                    last_cmd = received;
                    robot.command(received, w);
                }
            }
        }
        robot.step(now, TICK_NS as f64 * 1e-9);
        *lock(camera) = robot.world_from_sensor();
        match (&robot_pub, ros) {
            (Some(p), _) => p.put(&robot_state_to_wire(&robot.snapshot())),
            (None, Some(ros)) => {
                if let Err(e) = ros.publish(&robot.snapshot()) {
                    tracing::warn!(error = %e, "simulated ROS robot: publish failed");
                }
            }
            (None, None) => {}
        }
        if robot.task().is_complete() && repeat {
            robot.restart_tasks(now);
        } else if robot.task().is_complete() || end_ns.is_some_and(|e| now >= e) {
            ctx.stop.store(true, Ordering::Relaxed);
        }
    }
    Ok(())
}

/// Every this many captured frames, the sensor also publishes its depth image as a JPEG
/// (`camera/depth`): for viewers, not for perception.
pub const CAMERA_PREVIEW_EVERY: u64 = 3;

/// Depth frames every `period_ns` from `camera` on `workers`: `sensor/points` out (with `ros`:
/// `sensor_msgs/PointCloud2` instead, [`RosSensorPort`]), and every `CAMERA_PREVIEW_EVERY`th
/// frame its depth image on `camera/depth`. Each frame's stamp and
/// true camera pose go to `truth` (the last 64), for scoring. Returns each frame's capture time
/// (ms): its stamp → published, the simulated sensor's ray casting (a real sensor's is its own
/// hardware's), which every estimate's age includes.
#[allow(
    clippy::too_many_arguments,
    reason = "two call sites (the demo and `spirit sim`), each argument a different thing"
)]
pub fn sensor_loop(
    node: &Node,
    sensor: &mut SensorSim,
    camera: &Mutex<Isometry3<f64>>,
    period_ns: i64,
    workers: &rayon::ThreadPool,
    truth: Option<&FrameTruth>,
    ros: Option<&RosSensorPort>,
    ctx: &LoopContext,
) -> Result<Vec<f64>, NetError> {
    let cloud_pub = match ros {
        None => Some(
            ctx.counters
                .publisher::<foxglove::messages::PointCloud>(node, Topic::SensorPoints)?,
        ),
        Some(_) => None,
    };
    let camera_pub = ctx
        .counters
        .publisher::<foxglove::messages::CompressedImage>(node, Topic::CameraDepth)?;
    let t0 = Instant::now();
    let mut k: u64 = 0;
    let mut captured: u64 = 0;
    let mut capture_ms = Vec::new();
    while ctx.running() {
        sleep_until(t0 + Duration::from_nanos(k * period_ns.max(1) as u64));
        k += 1;
        let now = wall_clock_ns();
        let pose = *lock(camera);
        match workers.install(|| sensor.capture(now, &pose)) {
            Ok(Some(cloud)) => {
                if let Some(truth) = truth {
                    let mut t = lock(truth);
                    t.push_back((now, pose));
                    if t.len() > 64 {
                        t.pop_front();
                    }
                }
                match (&cloud_pub, ros) {
                    (Some(p), _) => p.put(&cloud_to_foxglove(&cloud)),
                    (None, Some(ros)) => {
                        if let Err(e) = ros.publish(&cloud) {
                            tracing::warn!(error = %e, "simulated ROS camera: publish failed");
                        }
                    }
                    (None, None) => {}
                }
                capture_ms.push(wall_clock_ns().saturating_sub(now) as f64 * 1e-6);
                captured += 1;
                if captured.is_multiple_of(CAMERA_PREVIEW_EVERY) {
                    let c = sensor.camera();
                    let (w, h) = (c.intrinsics.width, c.intrinsics.height);
                    let gray =
                        depth_image(cloud.points(), &c.intrinsics, c.min_depth_m, c.max_depth_m);
                    match gray_to_jpeg(now, cloud.frame_id(), &gray, w, h, 80) {
                        Ok(image) => camera_pub.put(&image),
                        Err(e) => tracing::warn!(error = %e, "depth preview"),
                    }
                }
            }
            Ok(None) => {}
            Err(e) => tracing::warn!(error = %e, "sensor capture failed"),
        }
    }
    Ok(capture_ms)
}

/// The haptic device at 1 kHz: `robot/state` (the goal shown to the operator) and
/// `haptic/feedback` in, `haptic/state` out.
pub fn haptic_loop(node: &Node, haptic: &mut HapticSim, ctx: &LoopContext) -> Result<(), NetError> {
    let haptic_pub = ctx
        .counters
        .publisher::<v1::HapticState>(node, Topic::HapticState)?;
    let robot_sub = node.latest::<v1::RobotState>(Topic::RobotState)?;
    let feedback_sub = node.latest::<v1::Wrench>(Topic::HapticFeedback)?;
    let clock = loop_clock("haptic", ctx.realtime, ctx.wake);
    let t0 = Instant::now();
    let mut k: u64 = 0;
    while ctx.running() {
        k += 1;
        clock.sleep_until(t0 + Duration::from_millis(k));
        let now = wall_clock_ns();
        let goal = robot_sub
            .get()
            .and_then(|(m, _)| robot_state_from_wire(&m).ok())
            .and_then(|r| r.task_goal);
        if let Some((w, _)) = feedback_sub.get()
            && let Ok((_, w)) = wrench_from_wire(&w)
        {
            haptic.feedback(w);
        }
        haptic.step(now, goal.as_ref(), TICK_NS as f64 * 1e-9);
        haptic_pub.put(&haptic_state_to_wire(&haptic.snapshot()));
    }
    Ok(())
}

/// One estimate per new cloud for the robot's current mode: `sensor/points` and `robot/state`
/// in, `perception/estimate` out. `observe` sees every output with its cloud's stamp, and how
/// long the cloud had waited (ms, its stamp → this loop starting on it: capture and delivery).
pub fn perceive_loop(
    node: &Node,
    estimator: &mut dyn PoseEstimator,
    workers: &rayon::ThreadPool,
    ctx: &LoopContext,
    observe: &mut dyn FnMut(&PerceptionOutput, f64),
) -> Result<(), NetError> {
    let estimate_pub = ctx
        .counters
        .publisher::<v1::Estimate>(node, Topic::PerceptionEstimate)?;
    let cloud_sub = node.latest::<foxglove::messages::PointCloud>(Topic::SensorPoints)?;
    let robot_sub = node.latest::<v1::RobotState>(Topic::RobotState)?;
    let mut last = 0;
    while ctx.running() {
        let Some((m, received)) = cloud_sub.newer_than(last) else {
            thread::sleep(Duration::from_micros(500));
            continue;
        };
        last = received;
        let mode = robot_sub
            .get()
            .and_then(|(r, _)| robot_state_from_wire(&r).ok())
            .and_then(|r| r.mode);
        let (Ok(cloud), Some(mode)) = (cloud_from_foxglove(&m), mode) else {
            continue;
        };
        let queued_ms = wall_clock_ns().saturating_sub(cloud.stamp_ns()) as f64 * 1e-6;
        let out = workers.install(|| perceive(estimator, mode, &cloud));
        observe(&out, queued_ms);
        estimate_pub.put(&out.to_wire(estimator.method(), wall_clock_ns()));
    }
    Ok(())
}

/// What the authority loop lets its host measure or inject (the demo's scoring; nothing for a
/// deployed node).
pub struct AuthorityHooks<'a> {
    /// Experiment injection: the fixture-target offset at a time (ns).
    pub disturbance: &'a dyn Fn(i64) -> Vector3<f64>,
    /// Whether an estimate is right (the simulator's truth), when known.
    pub judge: &'a dyn Fn(&EstimateInput, &Isometry3<f64>) -> Option<bool>,
    /// Every tick's output, with the judgement of the estimate in use.
    pub observe: &'a mut dyn FnMut(i64, &ControlOutput, Option<bool>),
}

/// Loop timing figures of the authority node.
#[derive(Default)]
pub struct AuthorityFigures {
    /// Wake-up lateness of each tick (µs).
    pub lateness_us: Histogram,
    /// Estimate published → the authority state that used it published (µs).
    pub estimate_to_state_us: Histogram,
    /// Cloud capture → its estimate received here (ms), one per estimate (a 10 Hz hour is
    /// 36k values; ages reach seconds on an overloaded machine, past the µs histogram).
    pub estimate_age_ms: Vec<f64>,
    /// Haptic samples refused on arrival (stamped in the future or before the newest).
    pub refused_stamps: u64,
    /// How the loop kept time ([`super::timing::LoopClock::describe`]).
    pub loop_timing: &'static str,
}

/// The σ multiple of the glyphs the authority node publishes on `scene` (viewers rescale to
/// their own).
pub const SCENE_K_SIGMA: f64 = 3.0;

/// Ticks between `scene` updates when no new estimate arrives (≈ 30 Hz: the fixture target
/// moves with the robot).
const SCENE_EVERY_TICKS: u64 = 33;

/// The authority node at 1 kHz: `perception/estimate`, `robot/state`, `haptic/state`, `cmd/pedal`
/// in; `cmd/wrench`, `authority/state`, `authority/events`, `haptic/feedback` out, and `scene`
/// (the perceived partition, the applied fixture target and the glyphs, for every viewer) on
/// each new estimate and at ≈ 30 Hz.
pub fn authority_loop(
    node: &Node,
    control: &mut ControlLoop,
    ctx: &LoopContext,
    hooks: &mut AuthorityHooks<'_>,
) -> Result<AuthorityFigures, NetError> {
    let wrench_pub = ctx
        .counters
        .publisher::<v1::Wrench>(node, Topic::CmdWrench)?;
    let state_pub = ctx
        .counters
        .publisher::<v1::AuthorityState>(node, Topic::AuthorityState)?;
    let events_pub = ctx
        .counters
        .publisher::<v1::AuthorityEvent>(node, Topic::AuthorityEvents)?;
    let feedback_pub = ctx
        .counters
        .publisher::<v1::Wrench>(node, Topic::HapticFeedback)?;
    let scene_pub = ctx
        .counters
        .publisher::<foxglove::messages::SceneUpdate>(node, Topic::Scene)?;
    // Camera poses by stamp, to place the partition where the estimate's cloud was taken.
    let mut sensor_history = crate::viewer::SensorPoseHistory::new(4096);
    let mut last_robot_stamp = None;
    let estimate_sub = node.latest::<v1::Estimate>(Topic::PerceptionEstimate)?;
    let robot_sub = node.latest::<v1::RobotState>(Topic::RobotState)?;
    let hand_sub = node.latest::<v1::HapticState>(Topic::HapticState)?;
    let pedal_sub = node.latest::<v1::Pedal>(Topic::CmdPedal)?;
    // The dead-sensor watchdog hears the sensor itself, not perception: a frame overdue is known
    // a period after the last one, without waiting for an estimate to age past staleness.
    let frames = node.latest::<foxglove::messages::PointCloud>(Topic::SensorPoints)?;
    let clock = loop_clock("authority", ctx.realtime, ctx.wake);
    let mut figures = AuthorityFigures {
        loop_timing: clock.describe(),
        ..AuthorityFigures::default()
    };
    let mut estimate: Option<ReceivedEstimate> = None;
    let mut estimate_correct = None;
    let (mut last_est, mut last_hand) = (0, 0);
    let t0 = Instant::now();
    let mut k: u64 = 0;
    while ctx.running() {
        k += 1;
        figures
            .lateness_us
            .add(clock.sleep_until(t0 + Duration::from_millis(k)));
        let now = wall_clock_ns();
        let mut published_ns = None;
        if let Some((m, received)) = estimate_sub.newer_than(last_est) {
            last_est = received;
            if let Ok(received) = estimate_from_wire(&m) {
                let input = &received.input;
                published_ns = Some(
                    input
                        .stamp_ns
                        .saturating_add(i64::try_from(received.latency_ns).unwrap_or(i64::MAX)),
                );
                figures
                    .estimate_age_ms
                    .push(now.saturating_sub(input.stamp_ns) as f64 * 1e-6);
                estimate_correct = if input.perception_error.is_none() {
                    (hooks.judge)(input, &received.partition_from_sensor)
                } else {
                    None
                };
                estimate = Some(received);
            }
        }
        if let Some((m, received)) = hand_sub.newer_than(last_hand) {
            last_hand = received;
            if let Ok(h) = haptic_state_from_wire(&m)
                && let Err(why) = control.haptic(h, now)
            {
                figures.refused_stamps += 1;
                // The first, then one in a thousand: a host whose clock is off sends 1 kHz.
                if figures.refused_stamps % 1000 == 1 {
                    tracing::warn!(refused = figures.refused_stamps, "{why}");
                }
            }
        }
        let robot = robot_sub
            .get()
            .and_then(|(m, _)| robot_state_from_wire(&m).ok());
        if let Some(r) = &robot
            && last_robot_stamp != Some(r.stamp_ns)
        {
            last_robot_stamp = Some(r.stamp_ns);
            sensor_history.insert(r.stamp_ns, r.world_from_sensor);
        }
        let pedal = pedal_sub.get().and_then(|(m, _)| pedal_from_wire(&m).ok());
        let out = control.tick(&ControlInputs {
            now_ns: now,
            estimate: estimate.as_ref(),
            robot: robot.as_ref(),
            pedal,
            fixture_disturbance_m: (hooks.disturbance)(now),
            newest_frame_ns: frames.received_ns(),
        });
        wrench_pub.put(&wrench_to_wire(now, "world", &out.wrench));
        state_pub.put(&authority_state_to_wire(now, &out.decision, out.mode));
        if let Some(p) = published_ns {
            figures
                .estimate_to_state_us
                .add(wall_clock_ns().saturating_sub(p) as f64 * 1e-3);
        }
        for e in &out.events {
            events_pub.put(&authority_event_to_wire(e));
        }
        feedback_pub.put(&wrench_to_wire(now, "world", &out.feedback));
        if published_ns.is_some() || k.is_multiple_of(SCENE_EVERY_TICKS) {
            let scene = estimate.as_ref().and_then(|e| {
                let world_from_sensor = sensor_history.world_from_sensor_at(e.input.stamp_ns)?;
                Some(crate::viewer::SceneContent::of(
                    now,
                    e.input.stamp_ns,
                    world_from_sensor * e.partition_from_sensor.inverse(),
                    out.fixture_target?,
                    e.input
                        .perception_error
                        .is_none()
                        .then_some(&e.input.covariance),
                    SCENE_K_SIGMA,
                ))
            });
            if let Some(scene) = scene {
                scene_pub.put(&scene.to_scene_update());
            }
        }
        (hooks.observe)(now, &out, estimate_correct);
    }
    Ok(figures)
}

/// A one-line status of a tick, for consoles that have no GUI.
pub fn status_line(elapsed_ns: i64, out: &ControlOutput) -> String {
    format!(
        "t {:5.1} s  mode {:<11}  α {}  tr Σ {:9.2e} / β {:9.2e}  {}",
        elapsed_ns as f64 * 1e-9,
        out.mode.map_or("done", |m| m.name()),
        if out.decision.alpha < 1.0 {
            "½ assist"
        } else {
            "1 teleop"
        },
        out.decision.metric.unwrap_or(f64::NAN),
        out.decision.beta.unwrap_or(f64::NAN),
        crate::msg::convert::reason_text(&out.decision.reason).0,
    )
}
