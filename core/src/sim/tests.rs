use approx::assert_relative_eq;
use nalgebra::{Isometry3, Point3, Vector3};

use super::*;
use crate::authority::Twist6;
use crate::cloud::PointCloud;
use crate::lie::{rotation_angle_between, translation_between};

const MS: i64 = 1_000_000;

#[test]
fn delay_line_returns_what_was_sent_t_ago() {
    let mut d = DelayLine::new(100 * MS, 1000);
    assert_eq!(d.delayed(0), None);
    for k in 0..500 {
        assert!(d.push(k * MS, k));
    }
    // At 350 ms with T = 100 ms the newest sample sent at or before 250 ms is 250.
    assert_eq!(d.delayed(350 * MS), Some(250));
    assert_eq!(
        d.delayed(350 * MS + MS / 2),
        Some(250),
        "zero-order hold between samples"
    );
    assert!(!d.push(10 * MS, 7), "out-of-order samples are refused");
    assert_eq!(DelayLine::<u8>::new(0, 4).delay_ns(), 0);
    // Bounded: capacity 4 keeps only the last four.
    let mut small = DelayLine::new(0, 4);
    for k in 0..10 {
        small.push(k, k);
    }
    assert_eq!(small.delayed(5), None, "older samples were dropped");
    assert_eq!(small.delayed(9), Some(9));
}

#[test]
fn floating_base_sways_like_a_damped_oscillator() {
    // Released from 5 cm, x(t) ≈ x0 e^{−ζω t} cos(ω_d t): compare peaks with the closed form.
    let params = FloatingBaseParams::default();
    let omega = (params.stiffness_n_per_m / params.mass_kg).sqrt();
    let zeta =
        params.damping_n_s_per_m / (2.0 * (params.stiffness_n_per_m * params.mass_kg).sqrt());
    let omega_d = omega * (1.0 - zeta * zeta).sqrt();
    let mut base = FloatingBase::new(params);
    base.offset_m.x = 0.05;
    let dt = 1e-3;
    let period = std::f64::consts::TAU / omega_d;
    let mut t = 0.0;
    for cycle in 1..=3 {
        while t < f64::from(cycle) * period - 0.5 * dt {
            base.step(&Vector3::zeros(), dt);
            t += dt;
        }
        let expected = 0.05 * (-zeta * omega * t).exp() * (omega_d * t).cos();
        assert_relative_eq!(base.offset_m.x, expected, epsilon = 1e-3);
    }
    // A constant arm force settles at x = F / k.
    let mut base = FloatingBase::new(params);
    for _ in 0..60_000 {
        base.step(&Vector3::new(0.0, 0.0, 30.0), dt);
    }
    assert_relative_eq!(
        base.offset_m.z,
        30.0 / params.stiffness_n_per_m,
        epsilon = 1e-6
    );
    base.step(&Vector3::repeat(f64::NAN), dt);
    assert!(base.offset_m.iter().all(|v| v.is_finite()));
}

#[test]
fn end_effector_reaches_terminal_velocity_and_integrates_rotation() {
    let params = EndEffectorParams::default();
    let mut ee = EndEffector::new(params, Isometry3::identity());
    let dt = 1e-3;
    // Constant force: v → F / c.
    for _ in 0..10_000 {
        ee.step(
            &Twist6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            &Vector3::zeros(),
            dt,
        );
    }
    assert_relative_eq!(ee.twist[0], 5.0 / params.damping_n_s_per_m, epsilon = 1e-6);
    // Constant torque about z: ω → τ / c_r, and the rotation angle grows as ω t.
    let mut ee = EndEffector::new(params, Isometry3::identity());
    for _ in 0..10_000 {
        ee.step(
            &Twist6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.05),
            &Vector3::zeros(),
            dt,
        );
    }
    assert_relative_eq!(ee.twist[5], 0.1, epsilon = 1e-6);
    let mut before = ee.clone();
    for _ in 0..1000 {
        before.step(
            &Twist6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.05),
            &Vector3::zeros(),
            dt,
        );
    }
    assert_relative_eq!(
        rotation_angle_between(&before.world_from_tool, &ee.world_from_tool),
        0.1,
        epsilon = 1e-4
    );
    // The platform carries the arm.
    let mut carried = EndEffector::new(params, Isometry3::identity());
    carried.step(&Twist6::zeros(), &Vector3::new(0.0, 1.0, 0.0), 0.01);
    assert_relative_eq!(carried.world_from_tool.translation.y, 0.01, epsilon = 1e-12);
    carried.step(&Twist6::repeat(f64::NAN), &Vector3::zeros(), dt);
    assert!(carried.twist.iter().all(|v| v.is_finite()));
}

#[test]
fn scripted_operator_reacts_late_moves_at_bounded_speed_and_arrives() {
    let params = OperatorParams {
        tremor_m_s: 0.0,
        ..OperatorParams::default()
    };
    let mut op = ScriptedOperator::new(params, Isometry3::identity());
    let goal = Isometry3::new(Vector3::new(0.5, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.3));
    let dt = 1e-3;
    let mut now = 0i64;
    for _ in 0..200 {
        op.step(now, &goal, dt);
        now += MS;
    }
    assert!(
        translation_between(&op.world_from_hand, &Isometry3::identity()) < 1e-12,
        "still within the reaction time"
    );
    let mut max_speed: f64 = 0.0;
    for _ in 0..10_000 {
        op.step(now, &goal, dt);
        max_speed = max_speed.max(op.twist.fixed_rows::<3>(0).norm());
        now += MS;
    }
    assert!(max_speed <= params.max_speed_m_s + 1e-12, "{max_speed}");
    assert!(translation_between(&op.world_from_hand, &goal) < 1e-3);
    assert!(rotation_angle_between(&op.world_from_hand, &goal) < 1e-3);
    // Tremor is seeded: two operators with one seed move identically.
    let noisy = OperatorParams {
        tremor_m_s: 0.01,
        ..OperatorParams::default()
    };
    let (mut a, mut b) = (
        ScriptedOperator::new(noisy, Isometry3::identity()),
        ScriptedOperator::new(noisy, Isometry3::identity()),
    );
    for k in 0..1000 {
        a.step(k * MS, &goal, dt);
        b.step(k * MS, &goal, dt);
    }
    assert_eq!(a.world_from_hand, b.world_from_hand);
}

#[test]
fn task_sequence_completes_in_order_when_the_tool_reaches_each_goal() {
    use crate::task_mode::TaskMode::{GraspValve, PickCage, PlaceCage, TurnValve};
    let tol = TaskTolerances::default();
    let mut seq = TaskSequence::new(tol, 0);
    let mut now = 0i64;
    let mut order = Vec::new();
    while let Some(mode) = seq.mode() {
        if order.last() != Some(&mode) {
            order.push(mode);
        }
        let tool = if mode == TurnValve {
            // Sweep the held knob around the stem in 1° steps.
            valve_knob_pose(
                (seq.valve_angle_rad + 1f64.to_radians()).min(std::f64::consts::FRAC_PI_2),
            )
        } else {
            // Grasps: the tool on the goal; placing: the held cage's handle on the goal.
            seq.goal().expect("active")
        };
        seq.update(&tool, now);
        now += 10 * MS;
        assert!(now < 60_000 * MS, "scenario did not finish");
    }
    assert_eq!(order, vec![PickCage, PlaceCage, GraspValve, TurnValve]);
    assert_eq!(seq.results().len(), 4);
    assert!(seq.results().iter().all(|r| r.completed_ns.is_some()));
    assert!((seq.valve_angle_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
    assert!(
        translation_between(
            &seq.world_from_cage,
            &cage_handle_pose(crate::twin::mockup::CAGE_PLACE_X_M)
        ) < 1e-12
    );
    assert!(!seq.holding());
}

#[test]
fn grasping_needs_the_dwell_and_the_tolerance() {
    let tol = TaskTolerances::default();
    let mut seq = TaskSequence::new(tol, 0);
    let goal = seq.goal().expect("pick");
    // 3 cm off: never grasps.
    let off = Isometry3::from_parts(
        (goal.translation.vector + Vector3::new(0.03, 0.0, 0.0)).into(),
        goal.rotation,
    );
    for k in 0..100 {
        seq.update(&off, k * 10 * MS);
    }
    assert!(!seq.holding());
    // On the goal for 290 ms: not yet; at 300 ms: grasped.
    let start = 2000 * MS;
    for k in 0..=29 {
        seq.update(&goal, start + k * 10 * MS);
    }
    assert!(!seq.holding());
    seq.update(&goal, start + 300 * MS);
    assert!(seq.holding());
    assert_eq!(seq.mode(), Some(crate::task_mode::TaskMode::PlaceCage));
    // The held cage follows the tool.
    let moved = Isometry3::new(Vector3::new(0.1, 0.2, 0.3), Vector3::zeros()) * goal;
    seq.update(&moved, start + 310 * MS);
    assert!(translation_between(&seq.world_from_cage, &moved) < 1e-12);
}

#[test]
fn periodic_and_random_schedules_are_disjoint_sorted_and_seeded() {
    let p = FailureSchedule::periodic(1_000, 10_000, 3_000, 50_000, FailureKind::NoiseBurst);
    assert_eq!(p.windows.len(), 5);
    assert!(p.active(999).is_none());
    assert_eq!(p.active(1_000).map(|w| w.onset_ns), Some(1_000));
    assert!(p.active(4_000).is_none(), "end is exclusive");
    let a = FailureSchedule::random(3, 2_000_000_000, 1_000_000_000, 60_000_000_000);
    let b = FailureSchedule::random(3, 2_000_000_000, 1_000_000_000, 60_000_000_000);
    assert_eq!(a, b);
    assert_ne!(
        a,
        FailureSchedule::random(4, 2_000_000_000, 1_000_000_000, 60_000_000_000)
    );
    for pair in a.windows.windows(2) {
        assert!(pair[0].end_ns() <= pair[1].onset_ns, "{pair:?}");
    }
    assert!(a.windows.iter().any(|w| w.kind == FailureKind::DeadSensor));
}

#[test]
fn fixture_disturbance_is_the_user_study_sinusoid_only_inside_failures() {
    let mut s =
        FailureSchedule::periodic(0, 10_000_000_000, 1_000_000_000, 0, FailureKind::NoiseBurst);
    assert_eq!(
        s.fixture_offset_m(25_000_000),
        Vector3::zeros(),
        "no emulation configured"
    );
    s.fixture = Some(FixtureDisturbance::USER_STUDY);
    // A quarter period of 10 Hz (25 ms) is the crest: 0.1 m.
    assert!((s.fixture_offset_m(25_000_000).norm() - 0.1).abs() < 1e-12);
    assert!(s.fixture_offset_m(50_000_000).norm() < 1e-12);
    assert_eq!(
        s.fixture_offset_m(1_500_000_000),
        Vector3::zeros(),
        "after the window"
    );
}

#[test]
fn noise_moves_exactly_the_requested_fraction_of_points() {
    let points: Vec<Point3<f64>> = (0..1000)
        .map(|i| Point3::new(f64::from(i), 0.0, 1.0))
        .collect();
    let cloud = PointCloud::new("sensor", points).with_stamp_ns(42);
    let noisy = add_noise(
        &cloud,
        &NoiseParams {
            fraction: 0.3,
            std_m: 0.1,
        },
        9,
    );
    let moved = cloud
        .points()
        .iter()
        .zip(noisy.points())
        .filter(|(a, b)| (*a - *b).norm() > 0.0)
        .count();
    assert_eq!(moved, 300);
    assert_eq!(noisy.stamp_ns(), 42);
    assert_eq!(
        noisy,
        add_noise(
            &cloud,
            &NoiseParams {
                fraction: 0.3,
                std_m: 0.1
            },
            9
        )
    );
}
