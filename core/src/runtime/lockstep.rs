//! [`run_lockstep`]: every node stepped in one thread on a simulated clock — deterministic for a
//! seed and faster than real time. The same node logic as the zenoh demo, without transport: the
//! estimate still goes through its wire form and reaches the authority a fixed modelled latency
//! after its cloud was captured (`ScenarioConfig::perception_latency_ns`, above the measured
//! compute time, which is reported; a measured delay would make runs irreproducible).

use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

use super::perceive::{PerceptionOutput, perceive};
use super::setup::{DemoSetup, RunNodes};
use crate::control::ControlInputs;
use crate::eval::{DemoSummary, Monitor, PerceptionFigures, Quantiles, RunFigures};
use crate::msg::Topic;
use crate::msg::convert::ReceivedEstimate;
use crate::msg::convert::estimate_from_wire;
use crate::perception::PoseEstimator;
use crate::sim::{FailureKind, ScenarioConfig};

/// Control period (ns): 1 kHz.
pub const TICK_NS: i64 = 1_000_000;

/// Counts what each topic would carry.
#[derive(Default)]
pub(crate) struct Published(pub BTreeMap<String, u64>);

impl Published {
    pub(crate) fn add(&mut self, topic: Topic, n: u64) {
        *self.0.entry(topic.key("demo")).or_insert(0) += n;
    }
}

/// Collects perception figures.
#[derive(Default)]
pub(crate) struct PerceptionLog {
    pub frames: u64,
    pub failed: u64,
    pub compute_ms: Vec<f64>,
    pub trace_nominal: Vec<f64>,
    pub trace_failure: Vec<f64>,
    /// Zenoh runs only (a lockstep run's clock does not move while it computes).
    pub queued_ms: Vec<f64>,
    pub capture_ms: Vec<f64>,
}

impl PerceptionLog {
    pub(crate) fn add(&mut self, out: &PerceptionOutput, noisy: bool) {
        self.frames += 1;
        self.compute_ms.push(out.compute_ns as f64 * 1e-6);
        match &out.estimate {
            Ok(e) => {
                let tr = e.covariance.trace();
                if noisy {
                    self.trace_failure.push(tr);
                } else {
                    self.trace_nominal.push(tr);
                }
            }
            Err(_) => self.failed += 1,
        }
    }

    pub(crate) fn compute_max_ms(&self) -> f64 {
        self.compute_ms.iter().copied().fold(0.0, f64::max)
    }

    pub(crate) fn figures(&self) -> PerceptionFigures {
        PerceptionFigures {
            frames: self.frames,
            failed: self.failed,
            compute_ms: Quantiles::of_unsorted(self.compute_ms.clone()),
            capture_ms: Quantiles::of_unsorted(self.capture_ms.clone()),
            queued_ms: Quantiles::of_unsorted(self.queued_ms.clone()),
            trace_nominal: Quantiles::of_unsorted(self.trace_nominal.clone()),
            trace_failure: Quantiles::of_unsorted(self.trace_failure.clone()),
        }
    }
}

/// Whether an estimate is within the evaluation's success thresholds (5°, 0.1 m) of the truth.
pub(crate) fn is_correct(
    estimate: &nalgebra::Isometry3<f64>,
    truth: &nalgebra::Isometry3<f64>,
) -> bool {
    use crate::eval::registration::{SUCCESS_ROTATION_DEG, SUCCESS_TRANSLATION_M};
    crate::lie::rotation_angle_between(estimate, truth).to_degrees() < SUCCESS_ROTATION_DEG
        && crate::lie::translation_between(estimate, truth) < SUCCESS_TRANSLATION_M
}

/// Runs `config` to completion (all tasks done or the duration reached) from `start_ns`.
pub fn run_lockstep(
    setup: &DemoSetup,
    config: &ScenarioConfig,
    estimator: &mut dyn PoseEstimator,
    start_ns: i64,
) -> Result<DemoSummary, String> {
    let RunNodes {
        mut robot,
        mut sensor,
        mut haptic,
        mut control,
        schedule,
    } = setup.nodes(config, start_ns)?;
    let period = config.sensor_period_ns();
    let mut monitor = Monitor::new(start_ns, Arc::clone(&schedule), period + 200_000_000);
    let mut pending: VecDeque<(i64, PerceptionOutput, Option<bool>)> = VecDeque::new();
    let mut estimate_correct = None;
    let mut estimate: Option<ReceivedEstimate> = None;
    let mut log = PerceptionLog::default();
    let mut published = Published::default();
    let mut next_capture = start_ns;
    let mut last_mode = None;
    let mut last_frame = None;
    let dt = TICK_NS as f64 * 1e-9;
    let mut now = start_ns;
    loop {
        robot.step(now, dt);
        let snapshot = robot.snapshot();
        published.add(Topic::RobotState, 1);
        if snapshot.mode != last_mode {
            last_mode = snapshot.mode;
            published.add(Topic::TaskMode, 1);
        }
        if now >= next_capture {
            next_capture += period;
            let cloud = sensor
                .capture(now, &snapshot.world_from_sensor)
                .map_err(|e| e.to_string())?;
            if cloud.is_some() {
                // A frame reaches the authority's watchdog the moment it is captured here.
                last_frame = Some(now);
            }
            if let (Some(cloud), Some(mode)) = (cloud, snapshot.mode) {
                published.add(Topic::SensorPoints, 1);
                let out = perceive(estimator, mode, &cloud);
                let noisy = schedule.active(now - start_ns).map(|w| w.kind)
                    == Some(FailureKind::NoiseBurst);
                log.add(&out, noisy);
                let truth =
                    setup.world_from_partition[mode.index()].inverse() * snapshot.world_from_sensor;
                let correct = out
                    .estimate
                    .as_ref()
                    .ok()
                    .map(|e| is_correct(&e.partition_from_sensor, &truth));
                pending.push_back((now + config.perception_latency_ns, out, correct));
            }
        }
        while pending.front().is_some_and(|(t, _, _)| *t <= now) {
            if let Some((_, out, correct)) = pending.pop_front() {
                estimate_correct = correct;
                published.add(Topic::PerceptionEstimate, 1);
                let wire = out.to_wire(estimator.method(), now);
                // The same validation the authority node applies to what arrives over zenoh.
                if let Ok(received) = estimate_from_wire(&wire) {
                    estimate = Some(received);
                }
            }
        }
        haptic.step(now, snapshot.task_goal.as_ref(), dt);
        published.add(Topic::HapticState, 1);
        // The simulated device shares the loop's clock: a refusal here is a bug in the simulator.
        if let Err(why) = control.haptic(haptic.snapshot(), now) {
            return Err(format!("lockstep haptic sample: {why}"));
        }
        let out = control.tick(&ControlInputs {
            now_ns: now,
            estimate: estimate.as_ref(),
            robot: Some(&snapshot),
            pedal: None,
            fixture_disturbance_m: schedule.fixture_offset_m(now - start_ns),
            newest_frame_ns: last_frame,
        });
        robot.command(now, out.wrench);
        haptic.feedback(out.feedback);
        published.add(Topic::CmdWrench, 1);
        published.add(Topic::AuthorityState, 1);
        published.add(Topic::HapticFeedback, 1);
        published.add(Topic::AuthorityEvents, out.events.len() as u64);
        monitor.observe(now, &out, estimate_correct);
        if robot.task().is_complete() || now - start_ns >= config.duration_ns {
            break;
        }
        now += TICK_NS;
    }
    let figures = RunFigures {
        detection_bound_ms: (period + config.perception_latency_ns + TICK_NS) as f64 * 1e-6,
        detection_bound_dead_sensor_ms: crate::eval::dead_sensor_bound_ms(
            control.params().authority.staleness_ns,
            control.params().authority.frame_tolerance_ns,
            period,
            0.0,
            TICK_NS,
        ),
        perception: Some(log.figures()),
        loop_jitter_us: None,
        loop_timing: None,
        estimate_to_state_ms: None,
        estimate_age_ms: None,
        messages_published: published.0,
        transport: "lockstep",
        ros2: None,
        recording: None,
    };
    Ok(monitor.finish(config, now, robot.task().results(), figures))
}
