//! [`ReportBuilder`]: a recording's records in, [`SessionReport`] out.

use std::collections::BTreeMap;

use super::session::{BOUNDS_METADATA, SESSION_METADATA, SessionBounds, SessionInfo};
use crate::authority::PedalRequest;
use crate::eval::Quantiles;
use crate::msg::Topic;
use crate::sim::FailureKind;
use crate::task_mode::TaskMode;
use crate::viewer::{Decoded, decode, rhythm};

use super::SessionSeries;
use super::figures::{
    AuthorityFigures, DecodeProblem, FailureFigures, LinkGap, ModeUncertainty, PedalFigures,
    SessionReport, Switch, TaskSegment, TopicLink, WindowDetection, WrenchFigures,
};

/// The longest stretch between two authority states that counts as control time (ns): a longer
/// silence is a gap in the recording, not time spent in the last state.
const MAX_STATE_DT_NS: i64 = 100_000_000;

/// Reads one recording's records in file order. Feed it with [`Self::message`] and
/// [`Self::metadata`], say where the file ended early with [`Self::cut`], then
/// [`Self::finish`].
#[derive(Debug)]
pub struct ReportBuilder {
    source: String,
    robots: BTreeMap<String, RobotLog>,
    foreign: BTreeMap<String, u64>,
    first_ns: Option<i64>,
    last_ns: i64,
    messages: u64,
    session: Option<SessionInfo>,
    bounds: Option<SessionBounds>,
    problems: Vec<String>,
    cut: Option<String>,
}

/// A robot that sends nothing at all on any topic for longer than this (ns) was gone: its
/// nodes, or the link to them, stopped — named in the report (the demo's slowest periodic topic
/// is the 10 Hz cloud; 1 s is ten of its periods).
const ROBOT_SILENCE_NS: i64 = 1_000_000_000;

/// What one robot's topics left, kept small (no clouds, no images).
#[derive(Debug, Default)]
struct RobotLog {
    messages: u64,
    /// Log time of its newest message, any topic.
    last_log_ns: Option<i64>,
    /// Stretches with no message from it at all: (start, length) ns.
    silences: Vec<(i64, i64)>,
    topics: BTreeMap<String, TopicLog>,
    decode_problems: BTreeMap<String, DecodeProblem>,
    /// (stamp ns, α, source, reason, mode, metric, β) per authority state.
    states: Vec<StateSample>,
    /// (stamp ns, log time ns, event).
    events: Vec<(i64, i64, crate::msg::v1::AuthorityEvent)>,
    /// (stamp ns, ‖F‖, ‖τ‖).
    commanded: Vec<(i64, f64, f64)>,
    felt: Vec<(i64, f64, f64)>,
    /// (stamp ns, mode) at every change of `robot/state`'s mode, and the last stamp.
    modes: Vec<(i64, Option<TaskMode>)>,
    last_robot_ns: Option<i64>,
    pedal: Option<PedalLog>,
    estimators: BTreeMap<String, u64>,
}

#[derive(Debug, Clone)]
struct StateSample {
    stamp_ns: i64,
    alpha: f64,
    source: &'static str,
    /// Shared with the previous state's when equal (it nearly always is: one allocation per
    /// change of reason, not per 1 kHz state).
    reason: std::sync::Arc<str>,
    mode: Option<TaskMode>,
    metric: f64,
    beta: f64,
}

#[derive(Debug, Default)]
struct TopicLog {
    messages: u64,
    last_ns: Option<i64>,
    intervals_ns: Vec<i64>,
    /// Intervals longer than the lateness grace (the only ones that can be gaps): (start, length).
    long: Vec<(i64, i64)>,
}

#[derive(Debug, Default)]
struct PedalLog {
    pressed_since: Option<i64>,
    presses: u64,
    held_ns: i64,
    requests: BTreeMap<String, u64>,
    last_ns: i64,
}

impl ReportBuilder {
    /// A report on the recording named `source`.
    pub fn new(source: &str) -> Self {
        Self {
            source: source.to_string(),
            robots: BTreeMap::new(),
            foreign: BTreeMap::new(),
            first_ns: None,
            last_ns: 0,
            messages: 0,
            session: None,
            bounds: None,
            problems: Vec::new(),
            cut: None,
        }
    }

    /// A metadata record: `spirit.session` and its bounds are read, others ignored.
    pub fn metadata(&mut self, name: &str, map: &BTreeMap<String, String>) {
        match name {
            SESSION_METADATA => match SessionInfo::from_metadata(map) {
                Ok(s) => self.session = Some(s),
                Err(e) => self.problems.push(format!("{e}: failure windows unknown")),
            },
            BOUNDS_METADATA => match SessionBounds::from_metadata(map) {
                Ok(b) => self.bounds = Some(b),
                Err(e) => self.problems.push(format!("{e}: detection bounds unknown")),
            },
            _ => {}
        }
    }

    /// The recording ended early: `error` is the reader's, after the last intact message.
    pub fn cut(&mut self, error: String) {
        self.cut = Some(error);
    }

    /// One message on `key` (the channel's topic) with its channel's `schema` name, received at
    /// `log_time_ns`.
    pub fn message(&mut self, key: &str, schema: Option<&str>, log_time_ns: u64, payload: &[u8]) {
        let log_ns = i64::try_from(log_time_ns).unwrap_or(i64::MAX);
        self.messages += 1;
        self.first_ns = Some(self.first_ns.map_or(log_ns, |f| f.min(log_ns)));
        self.last_ns = self.last_ns.max(log_ns);
        let Some((robot, suffix)) = crate::msg::split_key(key) else {
            *self.foreign.entry(key.to_string()).or_default() += 1;
            return;
        };
        let log = self.robots.entry(robot.to_string()).or_default();
        log.messages += 1;
        if let Some(last) = log.last_log_ns
            && log_ns - last > ROBOT_SILENCE_NS
        {
            log.silences.push((last, log_ns - last));
        }
        log.last_log_ns = Some(log.last_log_ns.map_or(log_ns, |l| l.max(log_ns)));
        log.topics
            .entry(suffix.to_string())
            .or_default()
            .observe(log_ns);
        let Some(topic) = Topic::from_suffix(suffix) else {
            return;
        };
        // Clouds, images and the scene are counted, not decoded: nothing here is drawn from them.
        if matches!(
            topic,
            Topic::SensorPoints | Topic::CameraDepth | Topic::Scene | Topic::TaskMode
        ) {
            return;
        }
        match decode(topic, schema, payload) {
            Ok(decoded) => log.take(decoded, log_ns),
            Err(e) => {
                log.decode_problems
                    .entry(suffix.to_string())
                    .and_modify(|p| p.count += 1)
                    .or_insert_with(|| DecodeProblem {
                        count: 1,
                        first: e.detail(),
                    });
            }
        }
    }

    /// The figures.
    pub fn finish(mut self) -> SessionReport {
        let start_ns = self.first_ns.unwrap_or(0);
        let duration_s = (self.last_ns - start_ns).max(0) as f64 * 1e-9;
        let t = |ns: i64| (ns - start_ns) as f64 * 1e-9;
        // The session's own robot, else the busiest.
        let robot = self
            .session
            .as_ref()
            .map(|s| s.robot.clone())
            .filter(|r| self.robots.contains_key(r))
            .or_else(|| {
                self.robots
                    .iter()
                    .max_by_key(|(_, l)| l.messages)
                    .map(|(r, _)| r.clone())
            });
        let mut problems = std::mem::take(&mut self.problems);
        if self.messages == 0 {
            problems.push("the recording holds no messages".into());
        } else if robot.is_none() {
            problems.push(format!(
                "no spirit topics (spirit/<robot>/…): {} messages on {} other topics",
                self.messages,
                self.foreign.len()
            ));
        }
        if let Some(cut) = &self.cut {
            problems.push(format!(
                "the recording ends early after {} messages ({cut}): the figures cover what was read",
                self.messages
            ));
        }
        let log = robot
            .as_ref()
            .and_then(|r| self.robots.remove(r))
            .unwrap_or_default();
        let other_robots: BTreeMap<String, u64> = self
            .robots
            .iter()
            .map(|(r, l)| (r.clone(), l.messages))
            .collect();
        if let Some(r) = &robot
            && !other_robots.is_empty()
        {
            let others: Vec<String> = other_robots
                .iter()
                .map(|(o, n)| format!("{o} ({n} messages)"))
                .collect();
            problems.push(format!(
                "also recorded: {}; this report covers {r}",
                others.join(", ")
            ));
        }
        for (topic, p) in &log.decode_problems {
            problems.push(format!(
                "{} messages on {topic} could not be used, the first because: {}",
                p.count, p.first
            ));
        }
        if let Some(r) = &robot {
            for &(at, length) in log.silences.iter().take(5) {
                problems.push(format!(
                    "{r} sent nothing on any topic for {:.1} s from {:.1} s: its nodes or the link \
                     to them were gone",
                    length as f64 * 1e-9,
                    t(at)
                ));
            }
            if log.silences.len() > 5 {
                problems.push(format!(
                    "{r} went silent {} more times (the link table has every topic's gaps)",
                    log.silences.len() - 5
                ));
            }
            // The file goes on (another robot, a recorder still running) after this one stopped.
            if let Some(last) = log.last_log_ns
                && self.last_ns - last > ROBOT_SILENCE_NS
            {
                problems.push(format!(
                    "{r}'s last message is {:.1} s before the recording's end (at {:.1} s)",
                    (self.last_ns - last) as f64 * 1e-9,
                    t(last)
                ));
            }
        }
        let has = |topic: Topic| log.topics.contains_key(topic.suffix());
        if robot.is_some() {
            for (topic, what) in [
                (
                    Topic::AuthorityState,
                    "the α timeline, tr Σ against β and the detections cannot be reported",
                ),
                (
                    Topic::AuthorityEvents,
                    "switch reasons and refusals are not known",
                ),
                (Topic::CmdWrench, "the commanded force is not known"),
                (Topic::RobotState, "the tasks are not known"),
            ] {
                if !has(topic) {
                    problems.push(format!("no {} messages: {what}", topic.suffix()));
                }
            }
        }
        let session = self
            .session
            .as_ref()
            .filter(|s| Some(&s.robot) == robot.as_ref());
        // A window (and its grace) containing `stamp`, from the session's own clock.
        let in_failure = |stamp_ns: i64| {
            session.is_some_and(|s| {
                let rel = stamp_ns - s.start_ns;
                s.failure_windows
                    .iter()
                    .any(|w| rel >= w.onset_ns && rel <= w.end_ns() + s.grace_ns)
            })
        };

        let mut series = SessionSeries::default();
        for s in &log.states {
            series.alpha.push(t(s.stamp_ns), s.alpha);
            series.beta.push(t(s.stamp_ns), s.beta);
            if let Some(m) = s.mode
                && s.metric.is_finite()
            {
                series.metric_by_mode[m.index()].push(t(s.stamp_ns), s.metric);
            }
        }
        for (stamp, f, _) in &log.commanded {
            series.commanded_force_n.push(t(*stamp), *f);
        }
        for (stamp, f, _) in &log.felt {
            series.felt_force_n.push(t(*stamp), *f);
        }

        let authority =
            (!log.states.is_empty()).then(|| authority_figures(&log, duration_s, &t, &in_failure));
        let uncertainty = uncertainty_figures(&log.states);
        let failures = session.map(|s| failure_figures(s, self.bounds, &log.states, &t));
        let tasks = task_segments(&log, &t);
        let pedal = log.pedal.as_ref().map(|p| PedalFigures {
            presses: p.presses,
            held_s: (p.held_ns
                + p.pressed_since
                    .map_or(0, |since| (p.last_ns - since).max(0))) as f64
                * 1e-9,
            requests: p.requests.clone(),
        });
        let link = log
            .topics
            .iter()
            .map(|(suffix, topic)| {
                let periodic = Topic::from_suffix(suffix).is_none_or(Topic::is_periodic);
                topic.figures(suffix, periodic, &t)
            })
            .collect();
        SessionReport {
            source: self.source,
            robot,
            other_robots,
            start_ns,
            duration_s,
            messages: self.messages,
            scenario: session.map(|s| s.scenario),
            variant: session.map(|s| s.variant),
            seed: session.map(|s| s.seed),
            estimators: log.estimators.clone(),
            problems,
            cut: self.cut,
            decode_problems: log.decode_problems.clone(),
            authority,
            uncertainty,
            failures,
            commanded: wrench_figures(&log.commanded),
            felt: wrench_figures(&log.felt),
            tasks,
            pedal,
            link,
            series,
        }
    }
}

impl TopicLog {
    fn observe(&mut self, log_ns: i64) {
        self.messages += 1;
        if let Some(last) = self.last_ns {
            let dt = log_ns - last;
            self.intervals_ns.push(dt);
            if dt > rhythm::LATE_GRACE_NS {
                self.long.push((last, dt));
            }
        }
        self.last_ns = Some(self.last_ns.map_or(log_ns, |l| l.max(log_ns)));
    }

    fn figures(&self, suffix: &str, periodic: bool, t: &impl Fn(i64) -> f64) -> TopicLink {
        let mut intervals = self.intervals_ns.clone();
        let median = if intervals.is_empty() {
            None
        } else {
            let mid = intervals.len() / 2;
            Some(*intervals.select_nth_unstable(mid).1)
        };
        let span_ns: i64 = self.intervals_ns.iter().sum();
        let gaps = match median.filter(|_| periodic) {
            Some(m) => self
                .long
                .iter()
                .filter(|(_, dt)| rhythm::is_late(*dt, m))
                .map(|&(at, dt)| LinkGap {
                    at_s: t(at),
                    length_ms: dt as f64 * 1e-6,
                })
                .collect(),
            None => Vec::new(),
        };
        TopicLink {
            topic: suffix.to_string(),
            messages: self.messages,
            rate_hz: if span_ns > 0 {
                self.intervals_ns.len() as f64 / (span_ns as f64 * 1e-9)
            } else {
                f64::NAN
            },
            median_interval_ms: median.map_or(f64::NAN, |m| m as f64 * 1e-6),
            longest_interval_ms: self
                .intervals_ns
                .iter()
                .max()
                .map_or(f64::NAN, |m| *m as f64 * 1e-6),
            gaps,
        }
    }
}

impl RobotLog {
    fn take(&mut self, decoded: Decoded, log_ns: i64) {
        match decoded {
            Decoded::Authority(a) => self.states.push(StateSample {
                stamp_ns: a.stamp_ns,
                alpha: a.alpha,
                source: a.source.label(),
                reason: match self.states.last() {
                    Some(last) if *last.reason == *a.reason => std::sync::Arc::clone(&last.reason),
                    _ => a.reason.as_str().into(),
                },
                mode: a.mode,
                metric: a.metric,
                beta: a.beta,
            }),
            Decoded::AuthorityEvent { stamp_ns, event } => {
                self.events.push((stamp_ns, log_ns, event));
            }
            Decoded::Wrench { stamp_ns, wrench } => self.commanded.push((
                stamp_ns,
                wrench.fixed_rows::<3>(0).norm(),
                wrench.fixed_rows::<3>(3).norm(),
            )),
            Decoded::HapticFeedback { stamp_ns, wrench } => self.felt.push((
                stamp_ns,
                wrench.fixed_rows::<3>(0).norm(),
                wrench.fixed_rows::<3>(3).norm(),
            )),
            Decoded::Robot(r) => {
                if self.modes.last().is_none_or(|(_, m)| *m != r.mode) {
                    self.modes.push((r.stamp_ns, r.mode));
                }
                self.last_robot_ns =
                    Some(self.last_robot_ns.map_or(r.stamp_ns, |l| l.max(r.stamp_ns)));
            }
            Decoded::Estimate(e) => *self.estimators.entry(e.method).or_default() += 1,
            Decoded::Pedal {
                stamp_ns,
                request,
                pressed,
            } => {
                let p = self.pedal.get_or_insert_with(PedalLog::default);
                match (p.pressed_since, pressed) {
                    (None, true) => {
                        p.presses += 1;
                        p.pressed_since = Some(stamp_ns);
                    }
                    (Some(since), false) => {
                        p.held_ns += (stamp_ns - since).max(0);
                        p.pressed_since = None;
                    }
                    _ => {}
                }
                let kind = match request {
                    PedalRequest::None => None,
                    PedalRequest::ForceTeleop => Some("force_teleop"),
                    PedalRequest::ForceAssist => Some("force_assist"),
                };
                if let Some(kind) = kind {
                    *p.requests.entry(kind.to_string()).or_default() += 1;
                }
                p.last_ns = p.last_ns.max(stamp_ns);
            }
            _ => {}
        }
    }
}

/// Control time of each state: until the next one, at most [`MAX_STATE_DT_NS`].
fn state_dt_ns(states: &[StateSample]) -> impl Iterator<Item = (&StateSample, i64)> {
    states.iter().enumerate().map(|(i, s)| {
        let dt = states
            .get(i + 1)
            .map_or(0, |n| (n.stamp_ns - s.stamp_ns).clamp(0, MAX_STATE_DT_NS));
        (s, dt)
    })
}

fn authority_figures(
    log: &RobotLog,
    duration_s: f64,
    t: &impl Fn(i64) -> f64,
    in_failure: &impl Fn(i64) -> bool,
) -> AuthorityFigures {
    let mut teleop_s_by_reason: BTreeMap<String, f64> = BTreeMap::new();
    let mut time_s_by_source: BTreeMap<String, f64> = BTreeMap::new();
    let (mut assist_ns, mut total_ns) = (0i64, 0i64);
    for (s, dt) in state_dt_ns(&log.states) {
        total_ns += dt;
        if s.alpha < crate::authority::ALPHA_TELEOP {
            assist_ns += dt;
        }
        if s.alpha >= crate::authority::ALPHA_TELEOP {
            let dt_s = dt as f64 * 1e-9;
            match teleop_s_by_reason.get_mut(&*s.reason) {
                Some(total) => *total += dt_s,
                None => {
                    teleop_s_by_reason.insert(s.reason.to_string(), dt_s);
                }
            }
        }
        *time_s_by_source.entry(s.source.to_string()).or_default() += dt as f64 * 1e-9;
    }
    let mut switches_off = 0;
    let mut outside: BTreeMap<String, u64> = BTreeMap::new();
    for pair in log.states.windows(2) {
        let [a, b] = pair else { continue };
        if a.alpha < crate::authority::ALPHA_TELEOP && b.alpha >= crate::authority::ALPHA_TELEOP {
            switches_off += 1;
            if !in_failure(b.stamp_ns) {
                *outside
                    .entry(format!("{}:{}", b.source, b.reason))
                    .or_default() += 1;
            }
        }
    }
    let mut switches = Vec::new();
    let mut refusals = Vec::new();
    for (stamp, logged, e) in &log.events {
        let s = Switch {
            at_s: t(*stamp),
            received_at_s: t(*logged),
            old_alpha: e.old_alpha,
            new_alpha: e.new_alpha,
            source: crate::viewer::SourceView::from_wire(e.source)
                .label()
                .to_string(),
            reason: e.reason.clone(),
            detail: e.reason_detail.clone(),
            in_failure: in_failure(*stamp),
        };
        if e.refusal {
            refusals.push(s);
        } else {
            switches.push(s);
        }
    }
    AuthorityFigures {
        states: log.states.len() as u64,
        assist_fraction: if total_ns > 0 {
            assist_ns as f64 / total_ns as f64
        } else {
            f64::NAN
        },
        teleop_s_by_reason,
        time_s_by_source,
        switches_off,
        switches_off_per_min: if duration_s > 0.0 {
            switches_off as f64 / (duration_s / 60.0)
        } else {
            f64::NAN
        },
        switches_off_outside_failures: outside,
        switches,
        refusals,
    }
}

fn uncertainty_figures(states: &[StateSample]) -> Vec<ModeUncertainty> {
    TaskMode::ALL
        .iter()
        .filter_map(|&mode| {
            let in_mode: Vec<&StateSample> =
                states.iter().filter(|s| s.mode == Some(mode)).collect();
            if in_mode.is_empty() {
                return None;
            }
            let metrics: Vec<f64> = in_mode
                .iter()
                .map(|s| s.metric)
                .filter(|m| m.is_finite())
                .collect();
            let beta = in_mode
                .iter()
                .rev()
                .map(|s| s.beta)
                .find(|b| b.is_finite())
                .unwrap_or(f64::NAN);
            let above = metrics.iter().filter(|&&m| m > beta).count();
            Some(ModeUncertainty {
                mode: mode.name().to_string(),
                samples: metrics.len() as u64,
                without_estimate: (in_mode.len() - metrics.len()) as u64,
                above_beta_fraction: if metrics.is_empty() {
                    f64::NAN
                } else {
                    above as f64 / metrics.len() as f64
                },
                metric: Quantiles::of_unsorted(metrics),
                beta,
            })
        })
        .collect()
}

/// Per declared window, the first authority state with α = 1 from its onset to its end plus
/// the grace — the rule of the demo's monitor (`eval::Monitor`), on the recorded states.
fn failure_figures(
    session: &SessionInfo,
    bounds: Option<SessionBounds>,
    states: &[StateSample],
    t: &impl Fn(i64) -> f64,
) -> FailureFigures {
    let windows: Vec<WindowDetection> = session
        .failure_windows
        .iter()
        .map(|w| {
            let onset = session.start_ns + w.onset_ns;
            let last = session.start_ns + w.end_ns() + session.grace_ns;
            let from = states.partition_point(|s| s.stamp_ns < onset);
            let latency_ms = states
                .get(from..)
                .unwrap_or_default()
                .iter()
                .take_while(|s| s.stamp_ns <= last)
                .find(|s| s.alpha >= crate::authority::ALPHA_TELEOP)
                .map(|s| (s.stamp_ns - onset) as f64 * 1e-6);
            WindowDetection {
                kind: w.kind,
                onset_s: t(onset),
                duration_s: w.duration_ns as f64 * 1e-9,
                latency_ms,
                bound_ms: bounds.map(|b| match w.kind {
                    FailureKind::NoiseBurst => b.noise_burst_ms,
                    FailureKind::DeadSensor => b.dead_sensor_ms,
                }),
            }
        })
        .collect();
    let latencies: Vec<f64> = windows.iter().filter_map(|w| w.latency_ms).collect();
    FailureFigures {
        injected: windows.len(),
        detected: latencies.len(),
        within_bound: bounds.map(|_| {
            windows
                .iter()
                .filter(|w| matches!((w.latency_ms, w.bound_ms), (Some(l), Some(b)) if l <= b))
                .count()
        }),
        latency_ms: Quantiles::of_unsorted(latencies),
        windows,
    }
}

fn task_segments(log: &RobotLog, t: &impl Fn(i64) -> f64) -> Vec<TaskSegment> {
    let end_ns = log.last_robot_ns.unwrap_or(0);
    let n = log.modes.len();
    log.modes
        .iter()
        .enumerate()
        .filter_map(|(i, &(start, mode))| {
            let mode = mode?;
            let end = log.modes.get(i + 1).map_or(end_ns, |(next, _)| *next);
            let (mut assist, mut total) = (0i64, 0i64);
            let from = log.states.partition_point(|s| s.stamp_ns < start);
            let to = log.states.partition_point(|s| s.stamp_ns < end);
            // Each state's time runs to the next state, also the segment's last.
            for (s, dt) in state_dt_ns(&log.states).skip(from).take(to - from) {
                total += dt;
                if s.alpha < crate::authority::ALPHA_TELEOP {
                    assist += dt;
                }
            }
            Some(TaskSegment {
                mode: mode.name().to_string(),
                start_s: t(start),
                duration_s: (end - start).max(0) as f64 * 1e-9,
                ended: i + 1 < n,
                assist_fraction: if total > 0 {
                    assist as f64 / total as f64
                } else {
                    f64::NAN
                },
            })
        })
        .collect()
}

fn wrench_figures(samples: &[(i64, f64, f64)]) -> Option<WrenchFigures> {
    if samples.is_empty() {
        return None;
    }
    let n = samples.len() as f64;
    let mean = |f: &dyn Fn(&(i64, f64, f64)) -> f64| samples.iter().map(f).sum::<f64>() / n;
    let (mf, mt) = (mean(&|s| s.1), mean(&|s| s.2));
    let std = |f: &dyn Fn(&(i64, f64, f64)) -> f64, m: f64| {
        (samples.iter().map(|s| (f(s) - m).powi(2)).sum::<f64>() / n).sqrt()
    };
    Some(WrenchFigures {
        samples: samples.len() as u64,
        mean_force_n: mf,
        std_force_n: std(&|s| s.1, mf),
        peak_force_n: samples.iter().map(|s| s.1).fold(0.0, f64::max),
        mean_torque_nm: mt,
        std_torque_nm: std(&|s| s.2, mt),
        peak_torque_nm: samples.iter().map(|s| s.2).fold(0.0, f64::max),
    })
}
