//! [`Monitor`] and [`DemoSummary`]: what a demo run measured (the `spirit demo` summary and its
//! `--json` object) — tasks, false switches to teleoperation, detection of injected failures,
//! flicker, latencies.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use crate::authority::{ALPHA_ASSIST, ALPHA_TELEOP, Reason, Source};
use crate::control::ControlOutput;
use crate::sim::TaskResult;
use crate::sim::{FailureKind, FailureSchedule, Scenario, ScenarioConfig, Variant};
use crate::task_mode::TaskMode;

/// A switch to teleoperation nobody asked for and no failure explains.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FalseSwitch {
    /// Seconds after the start.
    pub at_s: f64,
    /// Why α went to 1.
    pub reason: Reason,
}

/// A switch of guidance less than this (ns) after the previous one is flicker: the operator
/// feels guidance come and go within a second.
pub const FLICKER_WINDOW_NS: i64 = 1_000_000_000;

/// Observes every control tick of a run and keeps the figures of the summary.
pub struct Monitor {
    start_ns: i64,
    schedule: Arc<FailureSchedule>,
    grace_ns: i64,
    alpha: f64,
    mode: Option<TaskMode>,
    mode_changed_ns: i64,
    alpha_switches: u64,
    last_switch_ns: Option<i64>,
    flicker_switches: u64,
    flicker_by_cause: BTreeMap<&'static str, u64>,
    /// Why guidance last went off, when a real failure explained it (see `classify_teleop_switch`).
    last_off_cause: Option<&'static str>,
    stale_outside_failures: u64,
    recoveries: Vec<Option<i64>>,
    /// Per window: what kept guidance off between the window's end and its recovery, as time
    /// (ns) per reason kind — the dwell and the ramp themselves not counted.
    held_after: Vec<BTreeMap<&'static str, i64>>,
    false_switches: Vec<FalseSwitch>,
    explained_switches: BTreeMap<String, u64>,
    detections: Vec<Option<i64>>,
    peak_force_n: f64,
    peak_torque_nm: f64,
    force_sum: f64,
    ticks: u64,
    assist_ticks: u64,
    braking_ticks: u64,
    wrong_estimate_ticks: u64,
    assist_on_wrong_ticks: u64,
    end_ns: i64,
}

impl Monitor {
    /// A monitor for a run starting at `start_ns`. A switch within `grace_ns` after a failure
    /// ends or the task mode changes is explained by it (the next frame has not been seen yet).
    pub fn new(start_ns: i64, schedule: Arc<FailureSchedule>, grace_ns: i64) -> Self {
        let n = schedule.windows.len();
        Self {
            start_ns,
            schedule,
            grace_ns,
            alpha: ALPHA_TELEOP,
            mode: None,
            mode_changed_ns: start_ns,
            alpha_switches: 0,
            last_switch_ns: None,
            flicker_switches: 0,
            flicker_by_cause: BTreeMap::new(),
            last_off_cause: None,
            stale_outside_failures: 0,
            recoveries: vec![None; n],
            held_after: vec![BTreeMap::new(); n],
            false_switches: Vec::new(),
            explained_switches: BTreeMap::new(),
            detections: vec![None; n],
            peak_force_n: 0.0,
            peak_torque_nm: 0.0,
            force_sum: 0.0,
            ticks: 0,
            assist_ticks: 0,
            braking_ticks: 0,
            wrong_estimate_ticks: 0,
            assist_on_wrong_ticks: 0,
            end_ns: start_ns,
        }
    }

    /// Takes one tick's output at `now_ns`; `estimate_correct` says whether the estimate in use
    /// is within 5°/0.1 m of the truth (the simulator knows it; `None` without an estimate).
    pub fn observe(&mut self, now_ns: i64, out: &ControlOutput, estimate_correct: Option<bool>) {
        let dt_ns = now_ns.saturating_sub(self.end_ns).max(0);
        self.end_ns = now_ns;
        let t = now_ns - self.start_ns;
        let alpha = out.decision.alpha;
        if out.mode != self.mode {
            self.mode = out.mode;
            self.mode_changed_ns = now_ns;
        }
        for (i, w) in self.schedule.windows.iter().enumerate() {
            if self.detections[i].is_none()
                && t >= w.onset_ns
                && t <= w.end_ns() + self.grace_ns
                && alpha >= 1.0
            {
                self.detections[i] = Some(t - w.onset_ns);
            }
            // Guidance fully back (α = ½) after the window, before the next one starts.
            let next_onset = self
                .schedule
                .windows
                .get(i + 1)
                .map_or(i64::MAX, |n| n.onset_ns);
            let pending = self.recoveries[i].is_none()
                && self.detections[i].is_some()
                && t >= w.end_ns()
                && t < next_onset;
            if pending && alpha <= ALPHA_ASSIST {
                self.recoveries[i] = Some(t - w.end_ns());
            } else if pending {
                // Not back yet: why. Dwelling and ramping are the rule's own time; anything else
                // (a wrong registration Σ caught, a stale estimate, a task-mode change) is what
                // made this recovery slower than dwell + ramp + one frame.
                let kind = crate::msg::convert::reason_text(&out.decision.reason).0;
                let kind = match (kind, estimate_correct) {
                    ("dwelling" | "below_threshold", _) => None,
                    ("above_threshold", Some(false)) => Some("wrong_estimate_caught"),
                    (k, _) => Some(k),
                };
                if let Some(kind) = kind {
                    *self.held_after[i].entry(kind).or_insert(0) += dt_ns;
                }
            }
        }
        // A switch is guidance turning off (α reaches 1) or on (α leaves 1: the ramp starts);
        // the ramp's intermediate values are not switches.
        let (was_on, on) = (self.alpha < ALPHA_TELEOP, alpha < ALPHA_TELEOP);
        if was_on != on {
            self.alpha_switches += 1;
            // A switch off is filed first: a flicker that is itself a switch off has that
            // switch's cause.
            if !on {
                self.last_off_cause = self.classify_teleop_switch(now_ns, t, out, estimate_correct);
            }
            if self
                .last_switch_ns
                .is_some_and(|last| now_ns.saturating_sub(last) < FLICKER_WINDOW_NS)
            {
                self.flicker_switches += 1;
                // Inside an injected failure, or within a flicker window after it ends, the
                // switches answer the failure (a noise burst leaves some frames good enough to
                // trust); within one after a task-mode change, guidance was let go for the old
                // task and taken up for the new one; after a registration the simulator's truth
                // calls wrong (Σ or the fail-safe caught it), guidance went off for a real
                // perception failure and came back when perception did — a flicker the operator
                // feels, counted apart because only a better estimator removes it. Anything
                // else is what the operator must never feel.
                let failure =
                    self.schedule.windows.iter().any(|w| {
                        t >= w.onset_ns && t <= w.end_ns().saturating_add(FLICKER_WINDOW_NS)
                    });
                let task_change = now_ns.saturating_sub(self.mode_changed_ns) <= FLICKER_WINDOW_NS;
                let cause = if failure {
                    "injected_failure"
                } else if task_change {
                    "task_mode_change"
                } else {
                    self.last_off_cause.unwrap_or("unexplained")
                };
                *self.flicker_by_cause.entry(cause).or_insert(0) += 1;
            }
            self.last_switch_ns = Some(now_ns);
        }
        if estimate_correct == Some(false) {
            self.wrong_estimate_ticks += 1;
            if alpha < 1.0 {
                self.assist_on_wrong_ticks += 1;
            }
        }
        self.alpha = alpha;
        let f = out.wrench.fixed_rows::<3>(0).norm();
        self.peak_force_n = self.peak_force_n.max(f);
        self.peak_torque_nm = self
            .peak_torque_nm
            .max(out.wrench.fixed_rows::<3>(3).norm());
        self.force_sum += f;
        self.ticks += 1;
        if alpha < 1.0 {
            self.assist_ticks += 1;
        }
        if out.braking.is_some() {
            self.braking_ticks += 1;
        }
    }

    /// Files a switch to teleoperation under its cause; returns the cause when it was a real
    /// perception failure outside the injected ones (a wrong registration caught, or none).
    fn classify_teleop_switch(
        &mut self,
        now_ns: i64,
        t: i64,
        out: &ControlOutput,
        estimate_correct: Option<bool>,
    ) -> Option<&'static str> {
        let reason = &out.decision.reason;
        let kind = crate::msg::convert::reason_text(reason).0;
        let explained = if out.decision.source == Source::Pedal {
            Some("pedal")
        } else if self
            .schedule
            .windows
            .iter()
            .any(|w| t >= w.onset_ns && t <= w.end_ns() + self.grace_ns)
        {
            Some("injected_failure")
        } else if out.decision.source == Source::Uncertainty && estimate_correct == Some(false) {
            // A real registration failure (e.g. a flipped alignment) that Σ caught.
            Some("wrong_estimate_caught")
        } else if matches!(reason, Reason::PerceptionError { .. }) {
            // Registration itself failed (no pose at all): a real failure, caught by the
            // fail-safe rather than by Σ.
            Some("perception_error")
        } else if matches!(reason, Reason::StaleEstimate { .. }) {
            // Perception fell behind the staleness limit (an overloaded machine): the fail-safe
            // is right, the input really was old. Counted apart, never hidden.
            self.stale_outside_failures += 1;
            Some("perception_overrun")
        } else if now_ns - self.mode_changed_ns <= self.grace_ns
            && matches!(
                reason,
                Reason::ModeMismatch { .. } | Reason::NoEstimate | Reason::UnknownMode
            )
        {
            Some("task_mode_change")
        } else {
            None
        };
        match explained {
            Some(why) => {
                *self
                    .explained_switches
                    .entry(format!("{why}:{kind}"))
                    .or_insert(0) += 1;
            }
            None => self.false_switches.push(FalseSwitch {
                at_s: t as f64 * 1e-9,
                reason: reason.clone(),
            }),
        }
        explained.filter(|why| matches!(*why, "wrong_estimate_caught" | "perception_error"))
    }

    /// The summary, given the task results and what else the runner measured.
    pub fn finish(
        &self,
        config: &ScenarioConfig,
        end_ns: i64,
        task_results: &[TaskResult],
        run: RunFigures,
    ) -> DemoSummary {
        let tasks = task_results
            .iter()
            .map(|r| TaskOutcome::from_result(r, end_ns))
            .collect::<Vec<_>>();
        let last_t = self.end_ns - self.start_ns;
        let injected = self
            .schedule
            .windows
            .iter()
            .filter(|w| w.onset_ns <= last_t)
            .count();
        let mut latencies: Vec<f64> = self
            .detections
            .iter()
            .flatten()
            .map(|&ns| ns as f64 * 1e-6)
            .collect();
        latencies.sort_by(f64::total_cmp);
        let detections = self
            .schedule
            .windows
            .iter()
            .zip(&self.detections)
            .filter(|(w, _)| w.onset_ns <= last_t)
            .zip(&self.recoveries)
            .zip(&self.held_after)
            .map(|(((w, d), r), held)| Detection {
                kind: w.kind,
                onset_s: w.onset_ns as f64 * 1e-9,
                latency_ms: d.map(|ns| ns as f64 * 1e-6),
                recovered_after_ms: r.map(|ns| ns as f64 * 1e-6),
                held_after_ms: held
                    .iter()
                    .map(|(k, ns)| ((*k).to_string(), *ns as f64 * 1e-6))
                    .collect(),
            })
            .collect::<Vec<_>>();
        let recovery_ms = Quantiles::of_unsorted(
            detections
                .iter()
                .filter_map(|d: &Detection| d.recovered_after_ms)
                .collect(),
        );
        let duration_s = (end_ns - self.start_ns) as f64 * 1e-9;
        let sensor_frames = run
            .messages_published
            .iter()
            .find(|(k, _)| k.ends_with("/sensor/points"))
            .map(|(_, n)| *n);
        DemoSummary {
            scenario: config.scenario,
            variant: config.variant,
            seed: config.seed,
            duration_s,
            all_tasks_done: tasks.len() == 4 && tasks.iter().all(|t| t.success),
            tasks,
            failures_injected: injected,
            failures_detected: latencies.len(),
            detection_latency_ms: Quantiles::of(&latencies),
            detections,
            false_teleop_switches: self.false_switches.len(),
            false_teleop_details: self.false_switches.clone(),
            explained_teleop_switches: self.explained_switches.clone(),
            alpha_switches: self.alpha_switches,
            alpha_switches_per_min: self.alpha_switches as f64 * 60.0 / duration_s.max(1e-9),
            flicker_switches: self.flicker_switches,
            unexplained_flicker: self
                .flicker_by_cause
                .get("unexplained")
                .copied()
                .unwrap_or(0),
            flicker_by_cause: self
                .flicker_by_cause
                .iter()
                .map(|(k, v)| ((*k).to_string(), *v))
                .collect(),
            stale_estimate_failsafes: self.stale_outside_failures,
            recovery_ms,
            sensor_rate_hz: sensor_frames.map(|n| n as f64 / duration_s.max(1e-9)),
            assist_fraction: self.assist_ticks as f64 / self.ticks.max(1) as f64,
            braking_ticks: self.braking_ticks,
            wrong_estimate_ticks: self.wrong_estimate_ticks,
            assist_on_wrong_estimate_ticks: self.assist_on_wrong_ticks,
            peak_force_n: self.peak_force_n,
            mean_force_n: self.force_sum / self.ticks.max(1) as f64,
            peak_torque_nm: self.peak_torque_nm,
            run,
        }
    }
}

/// p50 and max of a sample (NaN when empty).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Quantiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

impl Quantiles {
    /// Of an ascending-sorted sample.
    pub fn of(sorted: &[f64]) -> Self {
        let q = |f: f64| {
            if sorted.is_empty() {
                f64::NAN
            } else {
                sorted[((sorted.len() - 1) as f64 * f).round() as usize]
            }
        };
        Self {
            p50: q(0.5),
            p99: q(0.99),
            max: q(1.0),
        }
    }

    /// Every figure times `factor` (unit changes).
    #[must_use]
    pub fn scaled(self, factor: f64) -> Self {
        Self {
            p50: self.p50 * factor,
            p99: self.p99 * factor,
            max: self.max * factor,
        }
    }

    /// Sorts `values` and takes its quantiles.
    pub fn of_unsorted(mut values: Vec<f64>) -> Self {
        values.sort_by(f64::total_cmp);
        Self::of(&values)
    }
}

/// One injected failure and its detection.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Detection {
    /// What failed.
    pub kind: FailureKind,
    /// Onset (s after the start).
    pub onset_s: f64,
    /// Onset → α = 1 (ms), `None` if never detected.
    pub latency_ms: Option<f64>,
    /// End of the window → α back at ½ (ms; dwell and ramp included), `None` if guidance did
    /// not come back before the next window (or the run's end).
    pub recovered_after_ms: Option<f64>,
    /// After the window's end, before guidance was back: how long (ms) each reason kept it off
    /// (`reason_text` kinds; `wrong_estimate_caught` for a Σ above β on a registration the
    /// simulator's truth calls wrong). Dwell and ramp are not in it: an empty map is a recovery
    /// the rule alone timed.
    pub held_after_ms: BTreeMap<String, f64>,
}

/// One task's outcome.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TaskOutcome {
    /// Task name.
    pub name: &'static str,
    /// Completed.
    pub success: bool,
    /// Time from its start to completion, or to the end of the run if it did not complete (s).
    pub time_s: f64,
}

impl TaskOutcome {
    fn from_result(r: &TaskResult, end_ns: i64) -> Self {
        Self {
            name: r.mode.name(),
            success: r.completed_ns.is_some(),
            time_s: (r.completed_ns.unwrap_or(end_ns) - r.started_ns) as f64 * 1e-9,
        }
    }
}

/// Perception figures of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PerceptionFigures {
    /// Clouds processed.
    pub frames: u64,
    /// Of which perception returned no estimate.
    pub failed: u64,
    /// Compute time per frame (ms).
    pub compute_ms: Quantiles,
    /// The simulated sensor's capture per frame: stamp → cloud published (ms), zenoh runs (NaN
    /// in lockstep, whose clock stands still while it computes).
    pub capture_ms: Quantiles,
    /// Cloud stamp → perception starting on it (ms): capture, delivery and waiting for the
    /// worker; zenoh runs (NaN in lockstep).
    pub queued_ms: Quantiles,
    /// tr Σ on frames outside failures, and inside (the separation β relies on).
    pub trace_nominal: Quantiles,
    /// tr Σ on frames captured during a noise burst.
    pub trace_failure: Quantiles,
}

/// What the runner measured besides the control ticks: the part of [`DemoSummary`] that is the
/// runner's, flattened into it (the JSON keeps one level).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RunFigures {
    /// The bound a noise-burst detection must meet (ms): one sensor period + the perception
    /// latency + one control tick.
    pub detection_bound_ms: f64,
    /// The bound a dead-sensor detection must meet (ms): [`dead_sensor_bound_ms`].
    pub detection_bound_dead_sensor_ms: f64,
    /// Perception figures.
    pub perception: Option<PerceptionFigures>,
    /// 1 kHz loop wake-up lateness (µs), zenoh runs only.
    pub loop_jitter_us: Option<Quantiles>,
    /// How the authority's 1 kHz loop kept time (`sched_fifo`, `short_slice`, `sleep`, …;
    /// `runtime::LoopClock::describe`), zenoh runs only.
    pub loop_timing: Option<&'static str>,
    /// Estimate published → authority state reflecting it (ms), zenoh runs only.
    pub estimate_to_state_ms: Option<Quantiles>,
    /// Cloud capture → its estimate at the authority node (ms), zenoh runs only.
    pub estimate_age_ms: Option<Quantiles>,
    /// Messages published per key expression.
    pub messages_published: BTreeMap<String, u64>,
    /// "lockstep" (one thread, sim clock), "zenoh" (every node a session, wall clock) or
    /// "zenoh+ros2" (the robot a ROS 2 robot, `--ros2`).
    pub transport: &'static str,
    /// With `--ros2`: what the ROS 2 link received, refused, made and published.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ros2: Option<crate::ros2::link::Ros2LinkStats>,
    /// What was recorded (`--record`).
    pub recording: Option<RecordingStats>,
}

/// What a recording holds when it stops (`runtime::RecorderNode::stop`; part of [`RunFigures`]).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RecordingStats {
    /// The file.
    pub path: PathBuf,
    /// Messages written.
    pub messages: u64,
    /// Payload bytes written.
    pub bytes: u64,
    /// Samples dropped because the queue was full (the writer fell behind).
    pub dropped_queue_full: u64,
    /// Samples skipped because their encoding named no schema spirit knows, by key.
    pub skipped_unknown_schema: BTreeMap<String, u64>,
}

/// The result of one demo run (`spirit demo --json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DemoSummary {
    /// Scenario.
    pub scenario: Scenario,
    /// SPIRIT or vanilla-VF.
    pub variant: Variant,
    /// Seed.
    pub seed: u64,
    /// Length of the run (s).
    pub duration_s: f64,
    /// Per task, in order; tasks never reached are absent.
    pub tasks: Vec<TaskOutcome>,
    /// All four tasks completed.
    pub all_tasks_done: bool,
    /// Failure windows injected.
    pub failures_injected: usize,
    /// Windows during which α reached 1.
    pub failures_detected: usize,
    /// Onset → α = 1 (ms).
    pub detection_latency_ms: Quantiles,
    /// Every injected failure and when it was detected.
    pub detections: Vec<Detection>,
    /// Switches to teleoperation by the uncertainty rule or a fail-safe that no injected failure,
    /// pedal, task-mode change, actually wrong estimate, failed registration or perception
    /// overrun (stale estimate) explains; those are listed in `explained_teleop_switches`.
    pub false_teleop_switches: usize,
    /// When and why each happened.
    pub false_teleop_details: Vec<FalseSwitch>,
    /// Switches to teleoperation by cause (`cause:reason`).
    pub explained_teleop_switches: BTreeMap<String, u64>,
    /// Switches of guidance (off: α reaches 1; on: α leaves 1).
    pub alpha_switches: u64,
    /// The same per minute of the run.
    pub alpha_switches_per_min: f64,
    /// Switches less than a second after the previous one ([`FLICKER_WINDOW_NS`]).
    pub flicker_switches: u64,
    /// Of those, the ones neither inside an injected failure (or the second after it), nor within
    /// a second of a task-mode change, nor after a real registration failure (the truth says the
    /// estimate was wrong) that took guidance off: the flicker an operator must never feel.
    pub unexplained_flicker: u64,
    /// Every flicker switch by cause: `injected_failure`, `task_mode_change`,
    /// `wrong_estimate_caught`, `perception_error`, `unexplained`.
    pub flicker_by_cause: BTreeMap<String, u64>,
    /// Stale-estimate fail-safes outside the injected failures (perception overruns).
    pub stale_estimate_failsafes: u64,
    /// End of each detected failure → α back at ½ (ms).
    pub recovery_ms: Quantiles,
    /// Clouds published per second, zenoh runs (`sensor/points`).
    pub sensor_rate_hz: Option<f64>,
    /// Fraction of ticks with guidance on.
    pub assist_fraction: f64,
    /// Ticks the robot was braked for lack of input.
    pub braking_ticks: u64,
    /// Ticks whose estimate was wrong (beyond 5°/0.1 m of the truth).
    pub wrong_estimate_ticks: u64,
    /// Of those, ticks with guidance on: the fixture pulled toward a wrong target.
    pub assist_on_wrong_estimate_ticks: u64,
    /// Largest commanded force (N).
    pub peak_force_n: f64,
    /// Mean commanded force (N).
    pub mean_force_n: f64,
    /// Largest commanded torque (N·m).
    pub peak_torque_nm: f64,
    /// What the runner measured.
    #[serde(flatten)]
    pub run: RunFigures,
}

/// The bound a dead-sensor detection must meet (ms), from the failure's onset: with the
/// watchdog (`frame_tolerance_ns`), the last frame arrives at most one capture time after its
/// stamp (which precedes the onset) and is known missing one period plus the tolerance in
/// force later (`authority::FrameCadence::tolerance_ns`: at most the larger of the configured
/// one and half a period);
/// the staleness limit bounds it either way. One control tick (`tick_ns`) more for the
/// decision.
pub fn dead_sensor_bound_ms(
    staleness_ns: i64,
    frame_tolerance_ns: Option<i64>,
    period_ns: i64,
    capture_max_ms: f64,
    tick_ns: i64,
) -> f64 {
    let staleness_ms = staleness_ns as f64 * 1e-6;
    // The tolerance in force may grow with the sensor's lateness, up to half a period.
    let watchdog_ms = frame_tolerance_ns.map_or(f64::INFINITY, |t| {
        (period_ns.saturating_add(t.max(period_ns / 2))) as f64 * 1e-6 + capture_max_ms
    });
    staleness_ms.min(watchdog_ms) + tick_ns as f64 * 1e-6
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::authority::Twist6;
    use crate::authority::{Decision, GuidancePhase};

    fn tick(alpha: f64, above: bool) -> ControlOutput {
        let (metric, beta) = (if above { 2.0 } else { 0.5 }, 1.0);
        ControlOutput {
            wrench: Twist6::zeros(),
            decision: Decision {
                alpha,
                phase: if alpha >= ALPHA_TELEOP {
                    GuidancePhase::Off
                } else {
                    GuidancePhase::On
                },
                source: Source::Uncertainty,
                reason: if above {
                    Reason::AboveThreshold { metric, beta }
                } else {
                    Reason::BelowThreshold { metric, beta }
                },
                metric: Some(metric),
                beta: Some(beta),
                refused: None,
            },
            events: Vec::new(),
            feedback: Twist6::zeros(),
            fixture_target: None,
            mode: Some(TaskMode::GraspValve),
            braking: None,
        }
    }

    /// Guidance on from 2 s, off for 0.4 s at 5 s (Σ above β), on again: one flicker, filed
    /// under what the truth says the estimate was during the blip.
    fn flicker_cause(estimate_wrong_in_blip: bool) -> (u64, BTreeMap<String, u64>, u64) {
        let ms = 1_000_000;
        let mut m = Monitor::new(0, Arc::new(FailureSchedule::none()), 300 * ms);
        for i in 0..8_000_i64 {
            let blip = (5_000..5_400).contains(&i);
            let alpha = if i < 2_000 || blip {
                ALPHA_TELEOP
            } else {
                ALPHA_ASSIST
            };
            let correct = !(blip && estimate_wrong_in_blip);
            m.observe(i * ms, &tick(alpha, blip || i < 2_000), Some(correct));
        }
        (
            m.flicker_switches,
            m.flicker_by_cause
                .iter()
                .map(|(k, v)| ((*k).to_string(), *v))
                .collect(),
            m.flicker_by_cause.get("unexplained").copied().unwrap_or(0),
        )
    }

    #[test]
    fn flicker_after_a_caught_wrong_estimate_is_counted_apart_from_a_false_alarm() {
        let (flicker, by_cause, unexplained) = flicker_cause(true);
        assert_eq!(flicker, 1);
        assert_eq!(unexplained, 0);
        assert_eq!(
            by_cause,
            BTreeMap::from([("wrong_estimate_caught".to_string(), 1)])
        );
        // Σ above β on an estimate the truth calls right: a false alarm the operator felt.
        let (flicker, by_cause, unexplained) = flicker_cause(false);
        assert_eq!((flicker, unexplained), (1, 1));
        assert_eq!(by_cause, BTreeMap::from([("unexplained".to_string(), 1)]));
    }
}
