//! [`Authority`]: the per-tick decision of α (paper eq. 4 with DESIGN §3.3's fail-safes), with
//! the paper's memoryless rule or guidance that does not flicker ([`AuthorityRule`]).

use nalgebra::Matrix6;

use super::PedalRequest;
use super::cadence::{DEFAULT_FRAME_TOLERANCE_NS, FrameCadence};
use crate::task_mode::TaskMode;

/// α with virtual fixtures on: `F = ½ F_h + ½ F_a`.
pub const ALPHA_ASSIST: f64 = 0.5;
/// α for pure haptic teleoperation: `F = F_h`.
pub const ALPHA_TELEOP: f64 = 1.0;

/// The scalar `‖Σ‖` compared with β.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UncertaintyMetric {
    /// tr Σ, the total variance (the paper's choice, after Balachandran et al. 2020).
    #[default]
    Trace,
    /// tr Σ_tt, translation only (m²).
    TranslationTrace,
    /// The largest eigenvalue: the worst single direction.
    MaxEigenvalue,
}

impl UncertaintyMetric {
    /// The metric of a (validated, symmetric) covariance.
    pub fn of(self, sigma: &Matrix6<f64>) -> f64 {
        match self {
            Self::Trace => sigma.trace(),
            Self::TranslationTrace => sigma.fixed_view::<3, 3>(0, 0).trace(),
            Self::MaxEigenvalue => sigma.symmetric_eigenvalues().max(),
        }
    }
}

/// How guidance comes back once it went off (DESIGN §3.3, "Guidance without flicker").
///
/// Guidance always goes off at once (α → 1 on any fail-safe, a pedal forcing teleoperation or
/// ‖Σ‖ > β). The paper's rule (eq. 4) is memoryless: α = ½ on the first tick the estimate is
/// trusted again. On a machine whose perception latency nears the staleness limit that rule
/// switches guidance on and off at the sensor's rate, which an operator feels as a force step
/// each time; [`AuthorityRule::Smooth`] waits until the estimate has been trusted continuously
/// for a dwell, then ramps α from 1 to ½ so F has no step.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "rule")]
pub enum AuthorityRule {
    /// The paper's memoryless eq. 4.
    Paper,
    /// Dwell, then ramp (beyond the paper; the default).
    Smooth(SmoothGuidance),
}

impl Default for AuthorityRule {
    fn default() -> Self {
        Self::Smooth(SmoothGuidance::default())
    }
}

/// The dwell and ramp of [`AuthorityRule::Smooth`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SmoothGuidance {
    /// Distinct fresh estimates (by stamp) that must be trusted in a row before guidance
    /// returns; the one that starts the dwell counts. At least 1.
    pub dwell_estimates: u32,
    /// The least time (ns) the estimate must have been trusted continuously.
    pub dwell_ns: i64,
    /// Time (ns) over which α goes linearly from 1 to ½ once the dwell is over (0: a step).
    pub ramp_ns: i64,
}

impl Default for SmoothGuidance {
    fn default() -> Self {
        Self {
            dwell_estimates: 2,
            dwell_ns: 250_000_000,
            ramp_ns: 200_000_000,
        }
    }
}

/// The longest dwell or ramp accepted (ns): a minute. Longer is a configuration mistake (the
/// operator would wait minutes for guidance), not a preference.
pub const MAX_DWELL_OR_RAMP_NS: i64 = 60_000_000_000;

impl SmoothGuidance {
    /// Checks the settings; errors name the setting.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=1000).contains(&self.dwell_estimates) {
            return Err(format!(
                "dwell estimates must lie in 1–1000, got {}",
                self.dwell_estimates
            ));
        }
        for (name, v) in [("dwell", self.dwell_ns), ("ramp", self.ramp_ns)] {
            if !(0..=MAX_DWELL_OR_RAMP_NS).contains(&v) {
                return Err(format!(
                    "{name} must lie in 0–60000 ms, got {} ms",
                    v as f64 * 1e-6
                ));
            }
        }
        Ok(())
    }
}

/// Where guidance is on its way back (what `authority/state` reports as `guidance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GuidancePhase {
    /// Guidance off: α = 1.
    Off,
    /// The estimate is trusted but the dwell is not over: α = 1 still.
    Dwelling,
    /// α on its way from 1 to ½.
    Ramping,
    /// Guidance on: α = ½.
    On,
}

/// Settings of the authority rule.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AuthorityConfig {
    /// β per task mode, in [`TaskMode::ALL`] order (units of the metric).
    pub beta: [f64; 4],
    /// Which `‖Σ‖`.
    pub metric: UncertaintyMetric,
    /// Estimates older than this (ns) are stale: fail-safe.
    pub staleness_ns: i64,
    /// Estimates stamped more than this (ns) after `now` are rejected: clocks disagree.
    pub future_tolerance_ns: i64,
    /// Optional hysteresis as a fraction h ∈ [0, 1): once above β, return to assistance only
    /// below (1 − h)·β. `None` (the default) is the paper's memoryless rule.
    pub hysteresis: Option<f64>,
    /// How guidance returns: dwell and ramp (the default), or the paper's rule.
    #[serde(default)]
    pub rule: AuthorityRule,
    /// The dead-sensor watchdog ([`FrameCadence`]): a sensor frame later than one learned period
    /// plus this (ns) is a fail-safe ([`Reason::SensorSilent`]). `None` turns the watchdog off
    /// (the staleness limit alone then catches a dead sensor).
    #[serde(default = "default_frame_tolerance")]
    pub frame_tolerance_ns: Option<i64>,
}

#[allow(
    clippy::unnecessary_wraps,
    reason = "serde's `default` must return the field's type"
)]
fn default_frame_tolerance() -> Option<i64> {
    Some(DEFAULT_FRAME_TOLERANCE_NS)
}

impl AuthorityConfig {
    /// Checks that every β is positive and finite and the times and hysteresis are sane.
    pub fn validate(&self) -> Result<(), String> {
        for (mode, b) in TaskMode::ALL.iter().zip(self.beta) {
            if !(b.is_finite() && b > 0.0) {
                return Err(format!(
                    "beta for {mode} must be a positive finite number, got {b}"
                ));
            }
        }
        if self.staleness_ns <= 0 || self.future_tolerance_ns < 0 {
            return Err(format!(
                "staleness ({} ns) must be positive and future tolerance ({} ns) non-negative",
                self.staleness_ns, self.future_tolerance_ns
            ));
        }
        if let Some(h) = self.hysteresis
            && !(0.0..1.0).contains(&h)
        {
            return Err(format!("hysteresis must lie in [0, 1), got {h}"));
        }
        if let AuthorityRule::Smooth(s) = &self.rule {
            s.validate()?;
        }
        if let Some(t) = self.frame_tolerance_ns
            && !(0..=self.staleness_ns).contains(&t)
        {
            return Err(format!(
                "frame tolerance must lie in 0 ms – the staleness limit ({} ms), got {} ms",
                self.staleness_ns as f64 * 1e-6,
                t as f64 * 1e-6
            ));
        }
        Ok(())
    }

    fn beta_for(&self, mode: TaskMode) -> f64 {
        self.beta[mode.index()]
    }
}

/// The newest perception estimate, as received (its covariance is *not* trusted yet).
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateInput {
    /// Acquisition time of the cloud it came from (ns since the epoch).
    pub stamp_ns: i64,
    /// The task mode (expert) that produced it.
    pub mode: TaskMode,
    /// Σ over DESIGN §2 error coordinates, possibly NaN or indefinite.
    pub covariance: Matrix6<f64>,
    /// False when perception itself flagged the estimate invalid (with its reason).
    pub perception_error: Option<String>,
}

/// Everything one control tick decides on.
#[derive(Debug, Clone)]
pub struct AuthorityInput<'a> {
    /// The tick's time (ns since the epoch, injected clock).
    pub now_ns: i64,
    /// The newest estimate, if any ever arrived.
    pub estimate: Option<&'a EstimateInput>,
    /// The task mode the robot is in, if known.
    pub task_mode: Option<TaskMode>,
    /// The operator's pedal request.
    pub pedal: PedalRequest,
    /// A fault of the control loop that forbids guidance whatever Σ says: no fresh haptic
    /// state ([`Reason::HapticLost`]: without the operator's hand in the loop the fixture must
    /// not drive the robot alone) or an unusable fixture wrench ([`Reason::FixtureInvalid`]).
    /// α = 1 with this reason, as a fail-safe. `None` when the loop is sound.
    pub interlock: Option<Reason>,
    /// When the newest sensor frame arrived (ns, this host's clock), for the dead-sensor
    /// watchdog; `None` where frames are not watched (the watchdog then stays unarmed).
    pub newest_frame_ns: Option<i64>,
}

/// Who set α.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The uncertainty rule (eq. 4).
    Uncertainty,
    /// The operator's pedal.
    Pedal,
    /// A fail-safe rule.
    Failsafe,
}

/// Why α is what it is.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Reason {
    /// No estimate has arrived yet.
    NoEstimate,
    /// The estimate is older than the staleness limit.
    StaleEstimate {
        /// Its age (ns).
        age_ns: i64,
    },
    /// No sensor frame for longer than its learned period plus the tolerance: the sensor is
    /// silent (dead, unplugged, its link down), whatever the last estimate said.
    SensorSilent {
        /// Time since the last frame arrived (ns).
        silent_ns: i64,
        /// The sensor's learned period (ns).
        period_ns: i64,
    },
    /// The estimate is stamped in the future.
    FutureEstimate {
        /// How far ahead (ns).
        ahead_ns: i64,
    },
    /// The task mode is unknown.
    UnknownMode,
    /// The estimate came from another mode's expert.
    ModeMismatch {
        /// The estimate's mode.
        estimate: TaskMode,
        /// The robot's mode.
        task: TaskMode,
    },
    /// Σ has a NaN or infinite entry.
    NonFiniteCovariance,
    /// Σ is not symmetric positive definite.
    NotPositiveDefinite,
    /// Perception flagged the estimate invalid.
    PerceptionError {
        /// Its message.
        message: String,
    },
    /// ‖Σ‖ > β: guidance off.
    AboveThreshold {
        /// ‖Σ‖.
        metric: f64,
        /// β.
        beta: f64,
    },
    /// ‖Σ‖ ≤ β, but guidance waits for the dwell ([`AuthorityRule::Smooth`]): α = 1 still.
    Dwelling {
        /// ‖Σ‖.
        metric: f64,
        /// β.
        beta: f64,
        /// How long the estimate has been trusted (ns).
        trusted_ns: i64,
        /// Distinct estimates trusted so far in this dwell.
        estimates: u32,
    },
    /// ‖Σ‖ ≤ β (or below the hysteresis band): guidance on (or ramping on).
    BelowThreshold {
        /// ‖Σ‖.
        metric: f64,
        /// β.
        beta: f64,
    },
    /// No fresh haptic state: the robot is braked, and the fixture may not drive it alone.
    HapticLost,
    /// The virtual fixture's wrench is not finite (a broken target or gains): it is dropped.
    FixtureInvalid,
    /// The operator forced teleoperation.
    PedalForcedTeleop,
    /// The operator forced assistance, with a fresh finite estimate.
    PedalForcedAssist,
}

/// The outcome of one tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// α ∈ [½, 1]: ½ or 1, or between them while ramping toward ½.
    pub alpha: f64,
    /// Where guidance is: off, dwelling, ramping or on.
    pub phase: GuidancePhase,
    /// Who decided.
    pub source: Source,
    /// Why.
    pub reason: Reason,
    /// ‖Σ‖ when a valid estimate was available.
    pub metric: Option<f64>,
    /// β of the active mode when known.
    pub beta: Option<f64>,
    /// A force-assist request being refused right now, and why (shown on screen).
    pub refused: Option<Reason>,
}

/// A change worth logging: guidance switched off or on (α toward 1 or toward ½), or a pedal
/// request was refused.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AuthorityEvent {
    /// When (ns).
    pub stamp_ns: i64,
    /// α applied before.
    pub old_alpha: f64,
    /// α it goes to: 1, or ½ (reached at the end of the ramp under the smooth rule).
    pub new_alpha: f64,
    /// Who.
    pub source: Source,
    /// Why.
    pub reason: Reason,
    /// True for "the operator asked for assistance and was refused" (α unchanged).
    pub refusal: bool,
}

/// The return of guidance under [`AuthorityRule::Smooth`], across ticks.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Return {
    Off,
    Dwelling {
        since_ns: i64,
        estimates: u32,
        last_stamp_ns: i64,
    },
    Ramping {
        since_ns: i64,
    },
    On,
}

/// The authority state machine. Starts in teleoperation (α = 1, no estimate).
#[derive(Debug, Clone)]
pub struct Authority {
    config: AuthorityConfig,
    alpha: f64,
    /// The α guidance is heading to (1 or ½): events fire when it changes.
    target: f64,
    above: bool,
    refusing: bool,
    back: Return,
    cadence: FrameCadence,
}

impl Authority {
    /// A new state machine; fails if the configuration is invalid.
    pub fn new(config: AuthorityConfig) -> Result<Self, String> {
        config.validate()?;
        Ok(Self {
            config,
            alpha: ALPHA_TELEOP,
            target: ALPHA_TELEOP,
            above: true,
            refusing: false,
            back: Return::Off,
            cadence: FrameCadence::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &AuthorityConfig {
        &self.config
    }

    /// α as last decided.
    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// Why an estimate cannot be trusted at `now_ns` in `task_mode`, or `None` if it can.
    fn distrust(&self, input: &AuthorityInput<'_>) -> Option<Reason> {
        let Some(e) = input.estimate else {
            return Some(Reason::NoEstimate);
        };
        if let Some(tolerance) = self.config.frame_tolerance_ns
            && let Some(s) = self.cadence.silence(input.now_ns, tolerance)
        {
            return Some(Reason::SensorSilent {
                silent_ns: s.silent_ns,
                period_ns: s.period_ns,
            });
        }
        if let Some(message) = &e.perception_error {
            return Some(Reason::PerceptionError {
                message: message.clone(),
            });
        }
        let age = input.now_ns.saturating_sub(e.stamp_ns);
        if age < -self.config.future_tolerance_ns {
            return Some(Reason::FutureEstimate { ahead_ns: -age });
        }
        if age > self.config.staleness_ns {
            return Some(Reason::StaleEstimate { age_ns: age });
        }
        let Some(task) = input.task_mode else {
            return Some(Reason::UnknownMode);
        };
        if e.mode != task {
            return Some(Reason::ModeMismatch {
                estimate: e.mode,
                task,
            });
        }
        if !e.covariance.iter().all(|v| v.is_finite()) {
            return Some(Reason::NonFiniteCovariance);
        }
        if crate::lie::Covariance6::new(e.covariance).is_err() {
            return Some(Reason::NotPositiveDefinite);
        }
        None
    }

    /// Applies the rule's return of guidance to the memoryless decision `(alpha, source,
    /// reason)` of eq. 4: returns the α applied, the α it heads to, the phase and the reason.
    /// Teleoperation (α = 1 for any cause) is never delayed; only the return to ½ under the
    /// uncertainty rule is, and a pedal forcing assistance is the operator's own choice, so it
    /// applies at once.
    fn smooth(
        &mut self,
        input: &AuthorityInput<'_>,
        alpha: f64,
        source: Source,
        reason: Reason,
        metric_beta: Option<(f64, f64)>,
    ) -> (f64, f64, GuidancePhase, Reason) {
        let AuthorityRule::Smooth(s) = self.config.rule else {
            self.back = if alpha < ALPHA_TELEOP {
                Return::On
            } else {
                Return::Off
            };
            let phase = if alpha < ALPHA_TELEOP {
                GuidancePhase::On
            } else {
                GuidancePhase::Off
            };
            return (alpha, alpha, phase, reason);
        };
        let now = input.now_ns;
        let (Some((metric, beta)), Some(e), Source::Uncertainty, true) =
            (metric_beta, input.estimate, source, alpha < ALPHA_TELEOP)
        else {
            // Teleoperation (at once), or assistance forced by the pedal (at once).
            let on = alpha < ALPHA_TELEOP;
            self.back = if on { Return::On } else { Return::Off };
            let phase = if on {
                GuidancePhase::On
            } else {
                GuidancePhase::Off
            };
            return (alpha, alpha, phase, reason);
        };
        self.back = match self.back {
            Return::Off => Return::Dwelling {
                since_ns: now,
                estimates: 1,
                last_stamp_ns: e.stamp_ns,
            },
            Return::Dwelling {
                since_ns,
                estimates,
                last_stamp_ns,
            } if e.stamp_ns != last_stamp_ns => Return::Dwelling {
                since_ns,
                estimates: estimates.saturating_add(1),
                last_stamp_ns: e.stamp_ns,
            },
            other => other,
        };
        if let Return::Dwelling {
            since_ns,
            estimates,
            ..
        } = self.back
            && estimates >= s.dwell_estimates
            && now.saturating_sub(since_ns) >= s.dwell_ns
        {
            self.back = Return::Ramping { since_ns: now };
        }
        if let Return::Ramping { since_ns } = self.back
            && now.saturating_sub(since_ns) >= s.ramp_ns
        {
            self.back = Return::On;
        }
        match self.back {
            Return::Dwelling {
                since_ns,
                estimates,
                ..
            } => (
                ALPHA_TELEOP,
                ALPHA_TELEOP,
                GuidancePhase::Dwelling,
                Reason::Dwelling {
                    metric,
                    beta,
                    trusted_ns: now.saturating_sub(since_ns),
                    estimates,
                },
            ),
            Return::Ramping { since_ns } => {
                let progress = now.saturating_sub(since_ns) as f64 / s.ramp_ns.max(1) as f64;
                let a = ALPHA_TELEOP - (ALPHA_TELEOP - ALPHA_ASSIST) * progress.clamp(0.0, 1.0);
                // The ramp only runs toward assistance: never below ½, never above where it was.
                (
                    a.clamp(ALPHA_ASSIST, ALPHA_TELEOP),
                    ALPHA_ASSIST,
                    GuidancePhase::Ramping,
                    reason,
                )
            }
            Return::On => (ALPHA_ASSIST, ALPHA_ASSIST, GuidancePhase::On, reason),
            // Not reached (the dwell starts above); doubt means teleoperation.
            Return::Off => (ALPHA_TELEOP, ALPHA_TELEOP, GuidancePhase::Off, reason),
        }
    }

    /// Decides α for one tick and returns the decision with the events it caused.
    pub fn decide(&mut self, input: &AuthorityInput<'_>) -> (Decision, Vec<AuthorityEvent>) {
        let beta = input.task_mode.map(|m| self.config.beta_for(m));
        if let Some(t) = input.newest_frame_ns {
            self.cadence.observe(t);
        }
        let distrust = self.distrust(input);
        let metric = match (&distrust, input.estimate) {
            (None, Some(e)) => Some(self.config.metric.of(&e.covariance)),
            _ => None,
        };
        // The hysteresis memory follows Σ on every tick, whoever sets α: after the pedal or a
        // haptic loss releases, the band applies to what Σ did meanwhile.
        match (&distrust, metric, beta) {
            (None, Some(m), Some(b)) => {
                let threshold = if self.above {
                    b * (1.0 - self.config.hysteresis.unwrap_or(0.0))
                } else {
                    b
                };
                self.above = m > threshold;
            }
            _ => self.above = true,
        }
        let mut refused = None;
        let (alpha, source, reason) = if input.pedal == PedalRequest::ForceTeleop {
            (ALPHA_TELEOP, Source::Pedal, Reason::PedalForcedTeleop)
        } else if let Some(why) = input.interlock.clone().or(distrust) {
            if input.pedal == PedalRequest::ForceAssist {
                refused = Some(why.clone());
            }
            (ALPHA_TELEOP, Source::Failsafe, why)
        } else if let (Some(m), Some(b)) = (metric, beta) {
            if input.pedal == PedalRequest::ForceAssist {
                (ALPHA_ASSIST, Source::Pedal, Reason::PedalForcedAssist)
            } else if self.above {
                (
                    ALPHA_TELEOP,
                    Source::Uncertainty,
                    Reason::AboveThreshold { metric: m, beta: b },
                )
            } else {
                (
                    ALPHA_ASSIST,
                    Source::Uncertainty,
                    Reason::BelowThreshold { metric: m, beta: b },
                )
            }
        } else {
            // Unreachable (a trusted estimate implies a known mode), but doubt means teleop.
            (ALPHA_TELEOP, Source::Failsafe, Reason::UnknownMode)
        };
        let (alpha, target, phase, reason) =
            self.smooth(input, alpha, source, reason, metric.zip(beta));
        let mut events = Vec::new();
        if (target - self.target).abs() > 0.0 {
            events.push(AuthorityEvent {
                stamp_ns: input.now_ns,
                old_alpha: self.alpha,
                new_alpha: target,
                source,
                reason: reason.clone(),
                refusal: false,
            });
        }
        match &refused {
            Some(why) if !self.refusing => events.push(AuthorityEvent {
                stamp_ns: input.now_ns,
                old_alpha: self.alpha,
                new_alpha: alpha,
                source: Source::Pedal,
                reason: why.clone(),
                refusal: true,
            }),
            _ => {}
        }
        self.refusing = refused.is_some();
        self.alpha = alpha;
        self.target = target;
        (
            Decision {
                alpha,
                phase,
                source,
                reason,
                metric,
                beta,
                refused,
            },
            events,
        )
    }
}
