//! Tests of the runtime as it wires the nodes: the control loop on the demo set-up, and whole
//! lockstep runs.

#![allow(
    clippy::float_cmp,
    reason = "α takes exactly the values ½ and 1; exact comparison is the test"
)]

use std::sync::OnceLock;

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3};

use super::*;
use crate::authority::{ALPHA_ASSIST, ALPHA_TELEOP, EstimateInput, PedalRequest, Reason, Twist6};
use crate::control::{ControlInputs, ControlLoop, ControlParams, StampRefused};
use crate::eval::{BetaCalibration, DemoSummary};
use crate::msg::convert::ReceivedEstimate;
use crate::sim::{FailureKind, Scenario, ScenarioConfig};
use crate::sim::{HapticSnapshot, RobotSnapshot, TaskTolerances, twin_goal};
use crate::task_mode::TaskMode;
use crate::twin::DigitalTwin;

/// The control law's tests look at single ticks: the paper's memoryless rule, so α = ½ on the
/// first trusted tick (the smooth rule's dwell and ramp have tests of their own).
fn paper_rule(mut params: ControlParams) -> ControlParams {
    params.authority.rule = crate::authority::AuthorityRule::Paper;
    params
}

fn setup() -> &'static DemoSetup {
    static SETUP: OnceLock<DemoSetup> = OnceLock::new();
    SETUP.get_or_init(|| {
        let text = include_str!("../../../assets/authority/beta.json");
        let cal: BetaCalibration = serde_json::from_str(text).expect("committed calibration");
        DemoSetup::new(
            DigitalTwin::mockup().expect("twin"),
            cal.betas().expect("betas"),
        )
        .expect("setup")
    })
}

fn robot(now_ns: i64, mode: TaskMode) -> RobotSnapshot {
    RobotSnapshot {
        stamp_ns: now_ns,
        world_from_tool: Isometry3::translation(0.0, 0.0, 1.5),
        twist: Twist6::zeros(),
        base_offset_m: Vector3::zeros(),
        mode: Some(mode),
        valve_angle_rad: 0.3,
        holding: false,
        world_from_sensor: Isometry3::from_parts(
            Translation3::new(0.4, -1.2, 2.0),
            UnitQuaternion::from_euler_angles(2.0, 0.1, -0.4),
        ),
        task_goal: None,
    }
}

fn estimate_for(r: &RobotSnapshot, mode: TaskMode, cov: &Matrix6<f64>) -> ReceivedEstimate {
    let s = setup();
    ReceivedEstimate {
        input: EstimateInput {
            stamp_ns: r.stamp_ns,
            mode,
            covariance: *cov,
            perception_error: None,
        },
        partition_from_sensor: s.world_from_partition[mode.index()].inverse() * r.world_from_sensor,
        method: "test".into(),
        latency_ns: 0,
    }
}

fn inputs<'a>(
    now_ns: i64,
    estimate: Option<&'a ReceivedEstimate>,
    robot: Option<&'a RobotSnapshot>,
) -> ControlInputs<'a> {
    ControlInputs {
        now_ns,
        estimate,
        robot,
        pedal: None,
        fixture_disturbance_m: Vector3::zeros(),
        newest_frame_ns: None,
    }
}

fn hand_at(now_ns: i64, pose: Isometry3<f64>) -> HapticSnapshot {
    HapticSnapshot {
        stamp_ns: now_ns,
        world_from_hand: pose,
        twist: Twist6::zeros(),
    }
}

#[test]
fn a_correct_estimate_puts_the_fixture_on_the_twin_goal() {
    let s = setup();
    let mut control =
        ControlLoop::new(paper_rule(s.control.clone()), s.world_from_partition).expect("loop");
    for mode in TaskMode::ALL {
        let r = robot(1_000, mode);
        let e = estimate_for(&r, mode, &(Matrix6::identity() * 1e-7));
        control
            .haptic(hand_at(1_000, r.world_from_tool), 1_000)
            .expect("in order");
        let out = control.tick(&inputs(1_000, Some(&e), Some(&r)));
        let goal = twin_goal(mode, r.valve_angle_rad, &TaskTolerances::default());
        let target = out.fixture_target.expect("target");
        assert!(
            (target.translation.vector - goal.translation.vector).norm() < 1e-9,
            "{mode}"
        );
        assert!(target.rotation.angle_to(&goal.rotation) < 1e-9, "{mode}");
        assert_eq!(out.decision.alpha, ALPHA_ASSIST, "{mode}");
        // α = ½ and the hand on the tool: the command is half the fixture's pull, and the
        // operator feels that half.
        assert!((out.wrench - out.feedback).norm() < 1e-9);
        assert!(out.wrench.norm() > 0.0);
    }
}

#[test]
fn vanilla_vf_ignores_what_spirit_refuses() {
    let s = setup();
    let r = robot(1_000, TaskMode::GraspValve);
    let good = estimate_for(&r, TaskMode::GraspValve, &(Matrix6::identity() * 1e-7));
    let mut bad = estimate_for(&r, TaskMode::GraspValve, &(Matrix6::identity() * 1e3));
    for variant in [false, true] {
        let mut params = paper_rule(s.control.clone());
        params.ignore_uncertainty = variant;
        let mut control = ControlLoop::new(params, s.world_from_partition).expect("loop");
        control
            .haptic(hand_at(1_000, r.world_from_tool), 1_000)
            .expect("in order");
        assert_eq!(
            control
                .tick(&inputs(1_000, Some(&good), Some(&r)))
                .decision
                .alpha,
            ALPHA_ASSIST
        );
        let huge = control.tick(&inputs(1_001, Some(&bad), Some(&r))).decision;
        bad.input.perception_error = Some("registration failed".into());
        let flagged = control.tick(&inputs(1_002, Some(&bad), Some(&r))).decision;
        if variant {
            assert_eq!((huge.alpha, flagged.alpha), (ALPHA_ASSIST, ALPHA_ASSIST));
        } else {
            assert_eq!(huge.alpha, ALPHA_TELEOP);
            assert!(matches!(huge.reason, Reason::AboveThreshold { .. }));
            assert!(matches!(flagged.reason, Reason::PerceptionError { .. }));
        }
        bad.input.perception_error = None;
        // Force-teleop wins in both.
        let mut i = inputs(1_003, Some(&good), Some(&r));
        i.pedal = Some((1_003, PedalRequest::ForceTeleop));
        assert_eq!(control.tick(&i).decision.alpha, ALPHA_TELEOP);
    }
}

#[test]
fn a_lost_haptic_device_brakes_the_robot_with_guidance_off() {
    let s = setup();
    let mut control =
        ControlLoop::new(paper_rule(s.control.clone()), s.world_from_partition).expect("loop");
    let mut r = robot(0, TaskMode::PickCage);
    r.twist = Twist6::new(0.2, 0.0, 0.0, 0.0, 0.0, 0.0);
    let e = estimate_for(&r, TaskMode::PickCage, &(Matrix6::identity() * 1e-7));
    control
        .haptic(hand_at(0, r.world_from_tool), 0)
        .expect("in order");
    let on = control.tick(&inputs(0, Some(&e), Some(&r)));
    assert_eq!(
        on.decision.alpha, ALPHA_ASSIST,
        "guided while the hand is in the loop"
    );
    let now = 200_000_000; // 200 ms later: the device went silent
    r.stamp_ns = now;
    let mut e2 = e.clone();
    e2.input.stamp_ns = now;
    let out = control.tick(&inputs(now, Some(&e2), Some(&r)));
    assert_eq!(out.braking, Some("no fresh haptic state"));
    // The α published is the α applied, with the reason (issue #15: it said ½ while braking).
    assert_eq!(out.decision.alpha, ALPHA_TELEOP);
    assert_eq!(out.decision.reason, Reason::HapticLost);
    assert!(
        out.events
            .iter()
            .any(|ev| ev.new_alpha == ALPHA_TELEOP && ev.reason == Reason::HapticLost),
        "the switch to teleoperation is an event: {:?}",
        out.events
    );
    // Pure damping against the motion, no fixture term.
    let d = s.control.human_gains[2];
    assert!((out.wrench - Twist6::new(-0.2 * d, 0.0, 0.0, 0.0, 0.0, 0.0)).norm() < 1e-9);
    assert_eq!(out.feedback, Twist6::zeros());
    // No robot state at all: nothing is commanded.
    let none = control.tick(&inputs(now + 1, Some(&e2), None));
    assert_eq!(none.wrench, Twist6::zeros());
    assert_eq!(none.decision.alpha, ALPHA_TELEOP);
}

#[test]
fn a_stale_force_assist_pedal_lapses_but_force_teleop_does_not() {
    let s = setup();
    let mut control =
        ControlLoop::new(paper_rule(s.control.clone()), s.world_from_partition).expect("loop");
    let mut r = robot(0, TaskMode::TurnValve);
    let mut e = estimate_for(&r, TaskMode::TurnValve, &(Matrix6::identity() * 1.0));
    let at =
        |control: &mut ControlLoop, r: &mut RobotSnapshot, e: &mut ReceivedEstimate, now, pedal| {
            r.stamp_ns = now;
            e.input.stamp_ns = now;
            control
                .haptic(hand_at(now, r.world_from_tool), now)
                .expect("in order");
            let mut i = inputs(now, Some(e), Some(r));
            i.pedal = Some(pedal);
            control.tick(&i).decision
        };
    // Above β, the operator forces assistance: honoured while the request is fresh…
    let d = at(
        &mut control,
        &mut r,
        &mut e,
        10,
        (0, PedalRequest::ForceAssist),
    );
    assert_eq!(d.alpha, ALPHA_ASSIST);
    // …and lapses once the console stops repeating it.
    let d = at(
        &mut control,
        &mut r,
        &mut e,
        2_000_000_000,
        (0, PedalRequest::ForceAssist),
    );
    assert_eq!(d.alpha, ALPHA_TELEOP);
    let d = at(
        &mut control,
        &mut r,
        &mut e,
        9_000_000_000,
        (0, PedalRequest::ForceTeleop),
    );
    assert_eq!(
        (d.alpha, d.reason),
        (ALPHA_TELEOP, Reason::PedalForcedTeleop)
    );
}

fn run(scenario: Scenario, seed: u64) -> DemoSummary {
    let s = setup();
    let mut estimator = s.estimator().expect("estimator");
    let config = ScenarioConfig::new(scenario, 45_000_000_000, seed);
    run_lockstep(s, &config, &mut estimator, 1_700_000_000_000_000_000).expect("run")
}

#[test]
fn nominal_run_completes_every_task_with_no_false_teleop_switch_and_repeats_exactly() {
    let a = run(Scenario::Nominal, 0);
    assert!(a.all_tasks_done, "{:#?}", a.tasks);
    assert_eq!(a.false_teleop_switches, 0, "{:#?}", a.false_teleop_details);
    assert_eq!(a.assist_on_wrong_estimate_ticks, 0);
    // The smooth rule waits dwell + ramp (0.45 s) after the start and each task change.
    assert!(a.assist_fraction > 0.85, "{}", a.assist_fraction);
    // Issue #14's figures for a nominal run: no flicker but where the task changes (guidance
    // let go for the old task, taken up for the new one), and (lockstep: perception never
    // overruns its clock) no stale-estimate fail-safe.
    assert_eq!(
        a.unexplained_flicker, 0,
        "{} flicker, {:#?}",
        a.flicker_switches, a.explained_teleop_switches
    );
    assert_eq!(a.stale_estimate_failsafes, 0);
    assert_eq!(
        a.run.messages_published["spirit/demo/cmd/wrench"] as f64,
        (a.duration_s * 1000.0).round() + 1.0
    );
    let b = run(Scenario::Nominal, 0);
    assert_eq!(
        a.tasks, b.tasks,
        "lockstep runs are deterministic for a seed"
    );
    assert_eq!(a.alpha_switches, b.alpha_switches);
}

#[test]
fn every_injected_failure_is_detected_within_its_bound() {
    let s = run(Scenario::Failures, 1);
    assert!(s.failures_injected >= 4, "{s:#?}");
    assert_eq!(
        s.failures_detected, s.failures_injected,
        "{:#?}",
        s.detections
    );
    for d in &s.detections {
        let bound = match d.kind {
            FailureKind::NoiseBurst => s.run.detection_bound_ms,
            FailureKind::DeadSensor => s.run.detection_bound_dead_sensor_ms,
        };
        let latency = d.latency_ms.expect("detected");
        assert!(latency <= bound, "{d:?} exceeds {bound} ms");
    }
    assert_eq!(s.false_teleop_switches, 0, "{:#?}", s.false_teleop_details);
    assert_eq!(
        s.assist_on_wrong_estimate_ticks, 0,
        "guidance never followed a wrong estimate"
    );
    assert!(s.all_tasks_done, "{:#?}", s.tasks);
    // The smooth rule (the default): no flicker but inside the failures (a noise burst leaves
    // some frames good enough to trust again after the dwell) and at task changes; guidance
    // back within one frame (period + the modelled perception latency) + dwell + ramp + a
    // tick after each window ends. A window whose successor starts first has no recovery; the
    // last may be cut by the run.
    assert_eq!(
        s.unexplained_flicker, 0,
        "{:#?} {:#?}",
        s.detections, s.explained_teleop_switches
    );
    let recovered: Vec<f64> = s
        .detections
        .iter()
        .filter_map(|d| d.recovered_after_ms)
        .collect();
    assert!(
        recovered.len() + 1 >= s.failures_detected,
        "{:#?}",
        s.detections
    );
    // One more sensor period of slack: the first clean frame after a window may still be
    // above β.
    let bound = 2.0 * 100.0 + 30.0 + 250.0 + 200.0 + 1.0;
    for r in &recovered {
        assert!(
            *r <= bound,
            "guidance came back {r} ms after a window (bound {bound})"
        );
        assert!(
            *r >= 250.0 + 200.0,
            "guidance came back before dwell + ramp: {r} ms"
        );
    }
    assert!(s.alpha_switches_per_min > 0.0);
}

#[test]
fn the_papers_rule_returns_guidance_at_once_and_the_smooth_rule_waits() {
    let paper = {
        let mut setup = DemoSetup::new(
            DigitalTwin::mockup().expect("twin"),
            setup().control.authority.beta,
        )
        .expect("setup");
        setup.control.authority.rule = crate::authority::AuthorityRule::Paper;
        let mut estimator = setup.estimator().expect("estimator");
        let config = ScenarioConfig::new(Scenario::Failures, 20_000_000_000, 1);
        run_lockstep(&setup, &config, &mut estimator, 1_700_000_000_000_000_000).expect("run")
    };
    let smooth = {
        let s = setup();
        let mut estimator = s.estimator().expect("estimator");
        let config = ScenarioConfig::new(Scenario::Failures, 20_000_000_000, 1);
        run_lockstep(s, &config, &mut estimator, 1_700_000_000_000_000_000).expect("run")
    };
    let first = |s: &DemoSummary| {
        s.detections
            .iter()
            .find_map(|d| d.recovered_after_ms)
            .expect("a recovery")
    };
    assert!(
        first(&paper) < 250.0,
        "paper rule: back on the first trusted estimate, {} ms",
        first(&paper)
    );
    assert!(first(&smooth) >= 450.0, "smooth: {} ms", first(&smooth));
}

#[test]
fn a_future_stamped_haptic_sample_is_refused_and_cannot_freeze_the_hand() {
    // One sample stamped 5 s ahead (the haptic host's clock stepped) used to enter the delay
    // line, which then refused every real sample as older: F_h froze on the last pre-jump
    // sample and `hand_fresh` stayed true for 5 s, with no fail-safe.
    let s = setup();
    let mut control =
        ControlLoop::new(paper_rule(s.control.clone()), s.world_from_partition).expect("loop");
    let mode = TaskMode::GraspValve;
    let mut r = robot(1_000_000_000, mode);
    let first = r.world_from_tool;
    control
        .haptic(hand_at(r.stamp_ns, first), r.stamp_ns)
        .expect("in order");
    let ahead = control.haptic(hand_at(r.stamp_ns + 5_000_000_000, first), r.stamp_ns);
    assert!(
        matches!(
            ahead,
            Err(StampRefused::Future {
                ahead_ns: 5_000_000_000,
                ..
            })
        ),
        "{ahead:?}"
    );
    // The operator moves the hand 10 cm: the command follows, the frozen sample is not used.
    let moved = Translation3::new(0.1, 0.0, 0.0) * first;
    for k in 1..=5 {
        let now = r.stamp_ns + k * 1_000_000;
        control
            .haptic(hand_at(now, moved), now)
            .expect("real samples accepted");
    }
    r.stamp_ns += 5_000_000;
    let e = estimate_for(&r, mode, &(Matrix6::identity() * 1e3));
    let out = control.tick(&inputs(r.stamp_ns, Some(&e), Some(&r)));
    assert_eq!(out.braking, None);
    assert!(
        out.wrench[0] > 1.0,
        "F_h pulls toward the moved hand: {:?}",
        out.wrench
    );
    // Silence afterwards: the hand goes stale after the timeout, as for any lost device.
    r.stamp_ns += 200_000_000;
    let e = estimate_for(&r, mode, &(Matrix6::identity() * 1e3));
    let out = control.tick(&inputs(r.stamp_ns, Some(&e), Some(&r)));
    assert_eq!(out.decision.reason, Reason::HapticLost);
}

#[test]
fn robot_and_pedal_stamps_from_the_future_do_not_keep_them_fresh() {
    let s = setup();
    let mut control =
        ControlLoop::new(paper_rule(s.control.clone()), s.world_from_partition).expect("loop");
    let mode = TaskMode::PickCage;
    let now = 10_000_000_000;
    // A robot state stamped an hour ahead is not fresh: the robot counts as lost.
    let r_future = robot(now + 3_600_000_000_000, mode);
    control
        .haptic(hand_at(now, r_future.world_from_tool), now)
        .expect("in order");
    let e = estimate_for(&robot(now, mode), mode, &(Matrix6::identity() * 1e-7));
    let out = control.tick(&inputs(now, Some(&e), Some(&r_future)));
    assert_eq!(out.braking, Some("no fresh robot state"));
    assert_eq!(out.decision.alpha, ALPHA_TELEOP);
    assert_eq!(out.wrench, Twist6::zeros());
    // A force-assist request stamped in the future never lapsed; now it is ignored, and one
    // stamped i64::MIN (age overflow) neither panics nor holds.
    let r = robot(now, mode);
    let high = estimate_for(&r, mode, &(Matrix6::identity() * 1e3));
    for t in [now + 3_600_000_000_000, i64::MIN, i64::MAX] {
        let mut i = inputs(now, Some(&high), Some(&r));
        i.pedal = Some((t, PedalRequest::ForceAssist));
        let d = control.tick(&i).decision;
        assert_eq!(d.alpha, ALPHA_TELEOP, "pedal stamped {t}");
        assert_ne!(
            d.source,
            crate::authority::Source::Pedal,
            "pedal stamped {t}"
        );
    }
    // Force-teleop holds whatever its stamp says.
    let good = estimate_for(&r, mode, &(Matrix6::identity() * 1e-7));
    let mut i = inputs(now, Some(&good), Some(&r));
    i.pedal = Some((i64::MIN, PedalRequest::ForceTeleop));
    assert_eq!(control.tick(&i).decision.reason, Reason::PedalForcedTeleop);
    // Extreme robot stamps do not overflow the age arithmetic.
    for t in [i64::MIN, i64::MAX] {
        let rr = robot(t, mode);
        let out = control.tick(&inputs(now, Some(&good), Some(&rr)));
        assert_eq!(
            out.braking,
            Some("no fresh robot state"),
            "robot stamped {t}"
        );
    }
}

#[test]
fn a_broken_fixture_switches_guidance_off_and_keeps_the_operators_command() {
    let s = setup();
    let mut control =
        ControlLoop::new(paper_rule(s.control.clone()), s.world_from_partition).expect("loop");
    let mode = TaskMode::TurnValve;
    let r = robot(1_000, mode);
    let hand = Translation3::new(0.05, 0.0, 0.0) * r.world_from_tool;
    control
        .haptic(hand_at(1_000, hand), 1_000)
        .expect("in order");
    let mut e = estimate_for(&r, mode, &(Matrix6::identity() * 1e-7));
    assert_eq!(
        control
            .tick(&inputs(1_000, Some(&e), Some(&r)))
            .decision
            .alpha,
        ALPHA_ASSIST
    );
    // A trusted Σ with a pose that makes F_a NaN (a corrupt estimate that passed Σ's checks).
    e.partition_from_sensor.translation.vector.x = f64::NAN;
    let out = control.tick(&inputs(1_001, Some(&e), Some(&r)));
    assert_eq!(out.decision.alpha, ALPHA_TELEOP);
    assert_eq!(out.decision.reason, Reason::FixtureInvalid);
    assert!(
        out.events
            .iter()
            .any(|ev| ev.reason == Reason::FixtureInvalid)
    );
    assert!(out.wrench.iter().all(|v| v.is_finite()));
    assert!(out.wrench[0] > 1.0, "F_h kept: {:?}", out.wrench);
    assert_eq!(out.feedback, Twist6::zeros());
}

#[test]
fn invalid_wrench_limits_and_gains_are_refused_at_start() {
    let s = setup();
    let mut p = s.control.clone();
    p.limits.max_force_n = f64::NAN;
    let e = ControlLoop::new(p, s.world_from_partition)
        .err()
        .expect("NaN limit");
    assert!(e.contains("max_force_n"), "{e}");
    let mut p = s.control.clone();
    p.fixture_gains[1] = -1.0;
    let e = ControlLoop::new(p, s.world_from_partition)
        .err()
        .expect("negative gain");
    assert!(e.contains("fixture gains"), "{e}");
}
