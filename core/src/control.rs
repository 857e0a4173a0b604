//! The control loop (DESIGN §1 layer 6): [`ControlLoop`] is one tick of the authority node (what
//! `spirit authority` runs at 1 kHz): α from the estimate's covariance (paper eq. 4, DESIGN
//! §3.3), the human command through the delay T (eq. 2), the virtual fixture toward the
//! perceived target (eq. 3), their blend (eq. 1). Pure: the runtime's loops give it the samples
//! and the time.
//!
//! It is not in [`crate::authority`] because it consumes the received estimate
//! ([`crate::msg::convert::ReceivedEstimate`]) and the simulator's snapshots and delay line,
//! while `sim` itself uses `authority`'s wrench types: here, above both, there is no cycle.

use nalgebra::{Isometry3, Translation3, Vector3};

use crate::authority::{
    Authority, AuthorityConfig, AuthorityEvent, AuthorityInput, Decision, EstimateInput,
    ImpedanceGains, PedalRequest, Reason, Twist6, WrenchLimits, blend_wrench, impedance_wrench,
    saturate,
};
use crate::msg::convert::ReceivedEstimate;
use crate::sim::{DelayLine, HapticSnapshot, RobotSnapshot, TaskTolerances, fixture_target};
use crate::task_mode::TaskMode;

/// Settings of the control loop.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ControlParams {
    /// The authority rule (β per mode, metric, staleness).
    pub authority: AuthorityConfig,
    /// Gains of the human command `F_h` (paper eq. 2).
    pub human_gains: [f64; 4],
    /// Gains of the virtual fixture `F_a` (paper eq. 3).
    pub fixture_gains: [f64; 4],
    /// Wrench saturation.
    pub limits: WrenchLimits,
    /// Communication delay T between the haptic device and the robot (ns).
    pub delay_ns: i64,
    /// Haptic or robot state older than this (ns, beyond T) counts as lost: the robot is braked.
    pub input_timeout_ns: i64,
    /// A force-assist pedal request older than this (ns) lapses: forcing guidance needs a live
    /// operator console. Force-teleop never lapses.
    pub pedal_assist_timeout_ns: i64,
    /// Task tolerances (for the fixture's goal, the valve's turn angle).
    pub tolerances: TaskTolerances,
    /// The paper's vanilla-VF baseline: α = ½ whenever a pose has ever been estimated for the
    /// active mode; Σ, perception's error flag and staleness are ignored and the fixture follows
    /// the last pose perception produced. Only for the set-2 comparison; never deployed.
    pub ignore_uncertainty: bool,
}

impl ControlParams {
    /// `[k_trans, k_rot, d_trans, d_rot]` → gains.
    fn gains(g: [f64; 4]) -> ImpedanceGains {
        ImpedanceGains::diagonal(g[0], g[1], g[2], g[3])
    }
}

impl Default for ControlParams {
    fn default() -> Self {
        Self {
            authority: AuthorityConfig {
                beta: [1.0; 4],
                metric: crate::authority::UncertaintyMetric::Trace,
                staleness_ns: 300_000_000,
                future_tolerance_ns: 50_000_000,
                hysteresis: None,
                rule: crate::authority::AuthorityRule::default(),
                frame_tolerance_ns: Some(crate::authority::DEFAULT_FRAME_TOLERANCE_NS),
            },
            // 400 N/m and 20 N·m/rad with near-critical damping for the 3 kg / 0.05 kg·m² tool.
            human_gains: [400.0, 20.0, 45.0, 1.5],
            fixture_gains: [400.0, 20.0, 45.0, 1.5],
            limits: WrenchLimits {
                max_force_n: 40.0,
                max_torque_nm: 5.0,
            },
            delay_ns: 0,
            input_timeout_ns: 100_000_000,
            pedal_assist_timeout_ns: 1_000_000_000,
            tolerances: TaskTolerances::default(),
            ignore_uncertainty: false,
        }
    }
}

/// Why an input's sample was refused on arrival.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum StampRefused {
    /// Stamped further ahead of this clock than the future tolerance.
    #[error("{input}: stamped {ahead_ns} ns in the future (beyond the tolerance): clocks disagree")]
    Future {
        /// The topic.
        input: &'static str,
        /// How far ahead (ns).
        ahead_ns: i64,
    },
    /// Stamped before the newest sample already received.
    #[error("{input}: stamped {behind_ns} ns before the newest sample")]
    Older {
        /// The topic.
        input: &'static str,
        /// How far behind (ns).
        behind_ns: i64,
    },
}

/// Everything one tick reads.
#[derive(Debug, Clone, Copy)]
pub struct ControlInputs<'a> {
    /// Tick time (ns).
    pub now_ns: i64,
    /// Newest estimate.
    pub estimate: Option<&'a ReceivedEstimate>,
    /// Newest robot state.
    pub robot: Option<&'a RobotSnapshot>,
    /// Newest pedal request and its stamp.
    pub pedal: Option<(i64, PedalRequest)>,
    /// Experiment injection only (paper §VI, set 2): an offset added to the fixture's target (m).
    pub fixture_disturbance_m: Vector3<f64>,
    /// When the newest sensor frame arrived (ns), for the dead-sensor watchdog
    /// ([`crate::authority::FrameCadence`]); `None` where the node does not watch the sensor.
    pub newest_frame_ns: Option<i64>,
}

/// What one tick produces.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlOutput {
    /// The command `F` (world axes, saturated): `cmd/wrench`.
    pub wrench: Twist6,
    /// α and why: `authority/state`.
    pub decision: Decision,
    /// Changes of α and refusals: `authority/events`.
    pub events: Vec<AuthorityEvent>,
    /// Force rendered to the operator, `(1 − α) F_a` (the guidance they feel): `haptic/feedback`.
    pub feedback: Twist6,
    /// The fixture's target `s_a` (world), when an estimate exists.
    pub fixture_target: Option<Isometry3<f64>>,
    /// The task mode the tick used.
    pub mode: Option<TaskMode>,
    /// Why the robot is braked instead of commanded, if it is.
    pub braking: Option<&'static str>,
}

/// The authority node's state across ticks.
pub struct ControlLoop {
    params: ControlParams,
    authority: Authority,
    human: ImpedanceGains,
    fixture: ImpedanceGains,
    world_from_partition: [Isometry3<f64>; 4],
    hand: DelayLine<HapticSnapshot>,
    newest_hand_ns: Option<i64>,
    last_pose: Option<(TaskMode, Isometry3<f64>)>,
}

impl ControlLoop {
    /// A loop for a twin whose partitions sit at `world_from_partition` (per mode).
    pub fn new(
        params: ControlParams,
        world_from_partition: [Isometry3<f64>; 4],
    ) -> Result<Self, String> {
        let authority = Authority::new(params.authority.clone())?;
        params.limits.validate()?;
        for (name, g) in [
            ("human", params.human_gains),
            ("fixture", params.fixture_gains),
        ] {
            if !g.iter().all(|v| v.is_finite() && *v >= 0.0) {
                return Err(format!(
                    "{name} gains must be finite and non-negative, got {g:?}"
                ));
            }
        }
        Ok(Self {
            human: ControlParams::gains(params.human_gains),
            fixture: ControlParams::gains(params.fixture_gains),
            hand: DelayLine::new(params.delay_ns, 8192),
            newest_hand_ns: None,
            last_pose: None,
            authority,
            world_from_partition,
            params,
        })
    }

    /// The settings.
    pub fn params(&self) -> &ControlParams {
        &self.params
    }

    /// Records a haptic state arriving at `now_ns`; it reaches the robot T later. A sample
    /// stamped beyond the future tolerance is refused (its clock disagrees with ours): let in, it
    /// would make the delay line refuse every real sample until then and keep a frozen hand
    /// "fresh". An older sample than the newest is refused too (time never runs backwards on
    /// one link); with no newer one the hand goes stale and the robot is braked.
    pub fn haptic(&mut self, h: HapticSnapshot, now_ns: i64) -> Result<(), StampRefused> {
        let ahead_ns = h.stamp_ns.saturating_sub(now_ns);
        if ahead_ns > self.params.authority.future_tolerance_ns {
            return Err(StampRefused::Future {
                input: "haptic/state",
                ahead_ns,
            });
        }
        if !self.hand.push(h.stamp_ns, h) {
            return Err(StampRefused::Older {
                input: "haptic/state",
                behind_ns: self
                    .newest_hand_ns
                    .map_or(0, |t| t.saturating_sub(h.stamp_ns)),
            });
        }
        self.newest_hand_ns = Some(h.stamp_ns);
        Ok(())
    }

    /// True when a stamp is fresh at `now_ns`: at most `timeout_ns` old and at most the future
    /// tolerance ahead (saturating: any i64 stamp is safe here).
    fn fresh(&self, now_ns: i64, stamp_ns: i64, timeout_ns: i64) -> bool {
        let age_ns = now_ns.saturating_sub(stamp_ns);
        (-self.params.authority.future_tolerance_ns..=timeout_ns).contains(&age_ns)
    }

    fn fixture_target(
        &self,
        partition_from_sensor: &Isometry3<f64>,
        robot: &RobotSnapshot,
        mode: TaskMode,
    ) -> Isometry3<f64> {
        fixture_target(
            &self.world_from_partition,
            partition_from_sensor,
            robot,
            mode,
            &self.params.tolerances,
        )
    }

    /// One tick.
    pub fn tick(&mut self, input: &ControlInputs<'_>) -> ControlOutput {
        let now = input.now_ns;
        let robot = input
            .robot
            .filter(|r| self.fresh(now, r.stamp_ns, self.params.input_timeout_ns));
        let mode = robot.and_then(|r| r.mode);
        let pedal = match input.pedal {
            // Force-teleop holds whatever its stamp says: doubt resolves toward α = 1.
            Some((_, PedalRequest::ForceTeleop)) => PedalRequest::ForceTeleop,
            Some((t, PedalRequest::ForceAssist))
                if self.fresh(now, t, self.params.pedal_assist_timeout_ns) =>
            {
                PedalRequest::ForceAssist
            }
            _ => PedalRequest::None,
        };
        let hand_fresh = self
            .newest_hand_ns
            .is_some_and(|t| self.fresh(now, t, self.params.input_timeout_ns));
        // The operator's command as it reaches the robot (T late); none before T has elapsed.
        let hand = self.hand.delayed(now).filter(|_| hand_fresh);
        if let Some(e) = input.estimate
            && e.input.perception_error.is_none()
        {
            self.last_pose = Some((e.input.mode, e.partition_from_sensor));
        }
        let pose = self
            .last_pose
            .filter(|(m, _)| Some(*m) == mode)
            .map(|(_, p)| p);
        // vanilla-VF: a made-up, always-trusted estimate stands in for the real one.
        let blind = match (self.params.ignore_uncertainty, pose, mode) {
            (true, Some(_), Some(m)) => Some(EstimateInput {
                stamp_ns: now,
                mode: m,
                covariance: nalgebra::Matrix6::identity() * 1e-12,
                perception_error: None,
            }),
            _ => None,
        };
        let estimate = if self.params.ignore_uncertainty {
            blind.as_ref()
        } else {
            input.estimate.map(|e| &e.input)
        };
        let fixture_target = match (pose, robot, mode) {
            (Some(p), Some(r), Some(m)) => Some(
                Translation3::from(input.fixture_disturbance_m) * self.fixture_target(&p, r, m),
            ),
            _ => None,
        };
        // F_a, when there is a robot to pull: computed before α, because an unusable one (not
        // finite: a broken target or gains) forbids guidance, and that is the decision's to say.
        let autonomy = match (fixture_target, robot) {
            (Some(s_a), Some(r)) => impedance_wrench(
                &self.fixture,
                &s_a,
                &Twist6::zeros(),
                &r.world_from_tool,
                &r.twist,
            ),
            _ => Twist6::zeros(),
        };
        let autonomy_finite = autonomy.iter().all(|v| v.is_finite());
        // Without the operator's hand in the loop the fixture must not drive the robot alone:
        // the decision itself says so (α = 1, `haptic_lost`), so the α published is the α
        // applied.
        let interlock = if hand.is_none() {
            Some(Reason::HapticLost)
        } else if !autonomy_finite {
            Some(Reason::FixtureInvalid)
        } else {
            None
        };
        let (decision, events) = self.authority.decide(&AuthorityInput {
            now_ns: now,
            estimate,
            task_mode: mode,
            pedal,
            interlock,
            // The vanilla-VF baseline ignores perception's health altogether.
            newest_frame_ns: input
                .newest_frame_ns
                .filter(|_| !self.params.ignore_uncertainty),
        });
        let Some(r) = robot else {
            return ControlOutput {
                wrench: Twist6::zeros(),
                decision,
                events,
                feedback: Twist6::zeros(),
                fixture_target,
                mode,
                braking: Some("no fresh robot state"),
            };
        };
        let (human, braking) = match hand {
            Some(h) => (
                impedance_wrench(
                    &self.human,
                    &h.world_from_hand,
                    &h.twist,
                    &r.world_from_tool,
                    &r.twist,
                ),
                None,
            ),
            _ => (
                self.human.damping * (-r.twist),
                Some("no fresh haptic state"),
            ),
        };
        // α < 1 only with a finite F_a (the interlock above), so a broken F_a reaches neither the
        // blend nor the feedback.
        let alpha = decision.alpha;
        let wrench = blend_wrench(alpha, &human, &autonomy, &self.params.limits);
        let feedback = if alpha < 1.0 {
            saturate(&(autonomy * (1.0 - alpha)), &self.params.limits)
        } else {
            Twist6::zeros()
        };
        ControlOutput {
            wrench,
            decision,
            events,
            feedback,
            fixture_target,
            mode,
            braking,
        }
    }
}
