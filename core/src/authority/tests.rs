#![allow(
    clippy::float_cmp,
    reason = "α takes exactly the values ½ and 1; exact comparison is the test"
)]

use approx::assert_relative_eq;
use nalgebra::{Isometry3, Matrix6, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;
use crate::task_mode::TaskMode;

const MS: i64 = 1_000_000;

fn config() -> AuthorityConfig {
    AuthorityConfig {
        beta: [0.01, 0.02, 0.03, 0.04],
        metric: UncertaintyMetric::Trace,
        staleness_ns: 200 * MS,
        future_tolerance_ns: 10 * MS,
        hysteresis: None,
        rule: AuthorityRule::Paper,
        frame_tolerance_ns: Some(20 * MS),
    }
}

fn estimate(stamp_ms: i64, mode: TaskMode, trace: f64) -> EstimateInput {
    EstimateInput {
        stamp_ns: stamp_ms * MS,
        mode,
        covariance: Matrix6::identity() * (trace / 6.0),
        perception_error: None,
    }
}

fn tick(
    a: &mut Authority,
    now_ms: i64,
    e: Option<&EstimateInput>,
    mode: Option<TaskMode>,
    pedal: PedalRequest,
) -> Decision {
    a.decide(&AuthorityInput {
        now_ns: now_ms * MS,
        estimate: e,
        task_mode: mode,
        pedal,
        interlock: None,
        newest_frame_ns: None,
    })
    .0
}

#[test]
fn rule_table() {
    use PedalRequest::{ForceAssist, ForceTeleop, None as NoPedal};
    use TaskMode::{GraspValve as G, TurnValve as T};
    let mut nan = estimate(1000, G, 0.001);
    nan.covariance[(2, 4)] = f64::NAN;
    let mut indefinite = estimate(1000, G, 0.001);
    indefinite.covariance[(5, 5)] = -1.0;
    let mut flagged = estimate(1000, G, 0.001);
    flagged.perception_error = Some("zero correspondences".into());
    let fresh_low = estimate(1000, G, 0.005);
    let fresh_high = estimate(1000, G, 0.05);
    let stale = estimate(700, G, 0.005);
    let future = estimate(1100, G, 0.005);
    let other_mode = estimate(1000, T, 0.005);
    #[allow(clippy::type_complexity)]
    let table: Vec<(
        &str,
        Option<&EstimateInput>,
        Option<TaskMode>,
        PedalRequest,
        f64,
        Source,
        fn(&Reason) -> bool,
        bool,
    )> = vec![
        (
            "no estimate",
            None,
            Some(G),
            NoPedal,
            1.0,
            Source::Failsafe,
            |r| *r == Reason::NoEstimate,
            false,
        ),
        (
            "low uncertainty",
            Some(&fresh_low),
            Some(G),
            NoPedal,
            0.5,
            Source::Uncertainty,
            |r| matches!(r, Reason::BelowThreshold { .. }),
            false,
        ),
        (
            "high uncertainty",
            Some(&fresh_high),
            Some(G),
            NoPedal,
            1.0,
            Source::Uncertainty,
            |r| matches!(r, Reason::AboveThreshold { .. }),
            false,
        ),
        (
            "stale",
            Some(&stale),
            Some(G),
            NoPedal,
            1.0,
            Source::Failsafe,
            |r| matches!(r, Reason::StaleEstimate { age_ns } if *age_ns == 300 * MS),
            false,
        ),
        (
            "future",
            Some(&future),
            Some(G),
            NoPedal,
            1.0,
            Source::Failsafe,
            |r| matches!(r, Reason::FutureEstimate { .. }),
            false,
        ),
        (
            "unknown mode",
            Some(&fresh_low),
            None,
            NoPedal,
            1.0,
            Source::Failsafe,
            |r| *r == Reason::UnknownMode,
            false,
        ),
        (
            "mode mismatch",
            Some(&other_mode),
            Some(G),
            NoPedal,
            1.0,
            Source::Failsafe,
            |r| matches!(r, Reason::ModeMismatch { .. }),
            false,
        ),
        (
            "NaN covariance",
            Some(&nan),
            Some(G),
            NoPedal,
            1.0,
            Source::Failsafe,
            |r| *r == Reason::NonFiniteCovariance,
            false,
        ),
        (
            "indefinite covariance",
            Some(&indefinite),
            Some(G),
            NoPedal,
            1.0,
            Source::Failsafe,
            |r| *r == Reason::NotPositiveDefinite,
            false,
        ),
        (
            "perception error",
            Some(&flagged),
            Some(G),
            NoPedal,
            1.0,
            Source::Failsafe,
            |r| matches!(r, Reason::PerceptionError { .. }),
            false,
        ),
        (
            "pedal teleop over low uncertainty",
            Some(&fresh_low),
            Some(G),
            ForceTeleop,
            1.0,
            Source::Pedal,
            |r| *r == Reason::PedalForcedTeleop,
            false,
        ),
        (
            "pedal teleop with no estimate",
            None,
            None,
            ForceTeleop,
            1.0,
            Source::Pedal,
            |r| *r == Reason::PedalForcedTeleop,
            false,
        ),
        (
            "pedal assist over high uncertainty",
            Some(&fresh_high),
            Some(G),
            ForceAssist,
            0.5,
            Source::Pedal,
            |r| *r == Reason::PedalForcedAssist,
            false,
        ),
        (
            "pedal assist refused: stale",
            Some(&stale),
            Some(G),
            ForceAssist,
            1.0,
            Source::Failsafe,
            |r| matches!(r, Reason::StaleEstimate { .. }),
            true,
        ),
        (
            "pedal assist refused: NaN",
            Some(&nan),
            Some(G),
            ForceAssist,
            1.0,
            Source::Failsafe,
            |r| *r == Reason::NonFiniteCovariance,
            true,
        ),
        (
            "pedal assist refused: none",
            None,
            Some(G),
            ForceAssist,
            1.0,
            Source::Failsafe,
            |r| *r == Reason::NoEstimate,
            true,
        ),
    ];
    for (name, e, mode, pedal, alpha, source, reason, refused) in table {
        let mut a = Authority::new(config()).expect("valid");
        let d = tick(&mut a, 1000, e, mode, pedal);
        assert_eq!(d.alpha, alpha, "{name}");
        assert_eq!(d.source, source, "{name}");
        assert!(reason(&d.reason), "{name}: {:?}", d.reason);
        assert_eq!(d.refused.is_some(), refused, "{name}");
    }
}

#[test]
fn beta_is_per_mode_and_equality_keeps_assistance() {
    let mut a = Authority::new(config()).expect("valid");
    // tr Σ = 0.025 is above β(grasp) = 0.01 but below β(pick) = 0.03.
    let e = estimate(1000, TaskMode::PickCage, 0.025);
    assert_eq!(
        tick(
            &mut a,
            1000,
            Some(&e),
            Some(TaskMode::PickCage),
            PedalRequest::None
        )
        .alpha,
        ALPHA_ASSIST
    );
    let e = estimate(1000, TaskMode::GraspValve, 0.025);
    assert_eq!(
        tick(
            &mut a,
            1000,
            Some(&e),
            Some(TaskMode::GraspValve),
            PedalRequest::None
        )
        .alpha,
        ALPHA_TELEOP
    );
    // eq. 4 is strict: ‖Σ‖ = β exactly keeps assistance (β taken from the matrix's own trace, since
    // 6 × (0.03/6) rounds above 0.03)
    let e = estimate(1000, TaskMode::PickCage, 0.03);
    let mut at_beta = config();
    at_beta.beta[TaskMode::PickCage.index()] = e.covariance.trace();
    let mut b = Authority::new(at_beta).expect("valid");
    assert_eq!(
        tick(
            &mut b,
            1000,
            Some(&e),
            Some(TaskMode::PickCage),
            PedalRequest::None
        )
        .alpha,
        ALPHA_ASSIST
    );
}

#[test]
fn events_record_every_change_and_refusals_once() {
    let mut a = Authority::new(config()).expect("valid");
    let g = Some(TaskMode::GraspValve);
    let low = estimate(1000, TaskMode::GraspValve, 0.005);
    let run = |a: &mut Authority, now: i64, e: Option<&EstimateInput>, p| {
        a.decide(&AuthorityInput {
            now_ns: now * MS,
            estimate: e,
            task_mode: g,
            pedal: p,
            interlock: None,
            newest_frame_ns: None,
        })
        .1
    };
    assert!(
        run(&mut a, 990, None, PedalRequest::None).is_empty(),
        "starts in teleop: no change"
    );
    let ev = run(&mut a, 1000, Some(&low), PedalRequest::None);
    assert_eq!(ev.len(), 1);
    assert_eq!(
        (ev[0].old_alpha, ev[0].new_alpha, ev[0].source),
        (1.0, 0.5, Source::Uncertainty)
    );
    assert!(
        run(&mut a, 1001, Some(&low), PedalRequest::None).is_empty(),
        "no change, no event"
    );
    let ev = run(&mut a, 1002, Some(&low), PedalRequest::ForceTeleop);
    assert_eq!(
        (ev.len(), ev[0].source, ev[0].new_alpha),
        (1, Source::Pedal, 1.0)
    );
    // The estimate goes stale while the operator asks for assistance: one refusal, then silence.
    let ev = run(&mut a, 1300, Some(&low), PedalRequest::ForceAssist);
    assert_eq!(ev.len(), 1);
    assert!(ev[0].refusal && matches!(ev[0].reason, Reason::StaleEstimate { .. }));
    assert!(run(&mut a, 1301, Some(&low), PedalRequest::ForceAssist).is_empty());
    // A fresh estimate arrives: the request is honoured, with an event.
    let fresh = estimate(1302, TaskMode::GraspValve, 0.005);
    let ev = run(&mut a, 1302, Some(&fresh), PedalRequest::ForceAssist);
    assert_eq!(
        (ev.len(), ev[0].source, ev[0].new_alpha, ev[0].refusal),
        (1, Source::Pedal, 0.5, false)
    );
}

#[test]
fn staleness_orderings_fall_back_and_recover() {
    // estimate → stale → new estimate, in every order of pedal presses in between.
    for pedal_at_stale in [
        PedalRequest::None,
        PedalRequest::ForceTeleop,
        PedalRequest::ForceAssist,
    ] {
        let mut a = Authority::new(config()).expect("valid");
        let g = Some(TaskMode::GraspValve);
        let e1 = estimate(0, TaskMode::GraspValve, 0.005);
        assert_eq!(
            tick(&mut a, 100, Some(&e1), g, PedalRequest::None).alpha,
            0.5
        );
        assert_eq!(
            tick(&mut a, 200, Some(&e1), g, PedalRequest::None).alpha,
            0.5,
            "200 ms old is not yet stale"
        );
        assert_eq!(
            tick(&mut a, 201, Some(&e1), g, pedal_at_stale).alpha,
            1.0,
            "{pedal_at_stale:?}"
        );
        let e2 = estimate(250, TaskMode::GraspValve, 0.005);
        assert_eq!(
            tick(&mut a, 251, Some(&e2), g, PedalRequest::None).alpha,
            0.5,
            "recovers"
        );
    }
}

#[test]
fn hysteresis_needs_the_metric_to_drop_below_the_band() {
    let mut cfg = config();
    cfg.hysteresis = Some(0.2);
    let mut a = Authority::new(cfg).expect("valid");
    let g = Some(TaskMode::GraspValve);
    let at = |tr: f64| estimate(1000, TaskMode::GraspValve, tr);
    assert_eq!(
        tick(&mut a, 1000, Some(&at(0.007)), g, PedalRequest::None).alpha,
        0.5,
        "starts above: needs < 0.8 β"
    );
    assert_eq!(
        tick(&mut a, 1000, Some(&at(0.0099)), g, PedalRequest::None).alpha,
        0.5,
        "below β stays assist"
    );
    assert_eq!(
        tick(&mut a, 1000, Some(&at(0.011)), g, PedalRequest::None).alpha,
        1.0
    );
    assert_eq!(
        tick(&mut a, 1000, Some(&at(0.009)), g, PedalRequest::None).alpha,
        1.0,
        "inside the band: stays teleop"
    );
    assert_eq!(
        tick(&mut a, 1000, Some(&at(0.0079)), g, PedalRequest::None).alpha,
        0.5
    );
    // Without hysteresis the same sequence flips at β.
    let mut b = Authority::new(config()).expect("valid");
    tick(&mut b, 1000, Some(&at(0.011)), g, PedalRequest::None);
    assert_eq!(
        tick(&mut b, 1000, Some(&at(0.009)), g, PedalRequest::None).alpha,
        0.5
    );
}

#[test]
fn hysteresis_remembers_what_sigma_did_under_the_pedal_and_haptic_loss() {
    // Issue #15: the memory was updated only when the uncertainty rule decided, so Σ rising
    // above β while the pedal forced teleoperation was forgotten on release.
    let mut cfg = config();
    cfg.hysteresis = Some(0.2);
    let g = Some(TaskMode::GraspValve);
    let at = |tr: f64| estimate(1000, TaskMode::GraspValve, tr);
    let mut a = Authority::new(cfg.clone()).expect("valid");
    assert_eq!(
        tick(&mut a, 1000, Some(&at(0.007)), g, PedalRequest::None).alpha,
        0.5
    );
    tick(&mut a, 1000, Some(&at(0.011)), g, PedalRequest::ForceTeleop);
    assert_eq!(
        tick(&mut a, 1000, Some(&at(0.009)), g, PedalRequest::None).alpha,
        1.0,
        "Σ went above β under the pedal: inside the band it stays teleop"
    );
    assert_eq!(
        tick(&mut a, 1000, Some(&at(0.0079)), g, PedalRequest::None).alpha,
        0.5
    );
    // The same through a haptic loss.
    let mut b = Authority::new(cfg).expect("valid");
    assert_eq!(
        tick(&mut b, 1000, Some(&at(0.007)), g, PedalRequest::None).alpha,
        0.5
    );
    let (d, _) = b.decide(&AuthorityInput {
        now_ns: 1000 * MS,
        estimate: Some(&at(0.011)),
        task_mode: g,
        pedal: PedalRequest::None,
        interlock: Some(Reason::HapticLost),
        newest_frame_ns: None,
    });
    assert_eq!(
        (d.alpha, d.source, d.reason),
        (1.0, Source::Failsafe, Reason::HapticLost)
    );
    assert_eq!(
        tick(&mut b, 1000, Some(&at(0.009)), g, PedalRequest::None).alpha,
        1.0
    );
}

#[test]
fn a_lost_haptic_device_refuses_force_assist() {
    let mut a = Authority::new(config()).expect("valid");
    let e = estimate(1000, TaskMode::GraspValve, 0.001);
    let (d, events) = a.decide(&AuthorityInput {
        now_ns: 1000 * MS,
        estimate: Some(&e),
        task_mode: Some(TaskMode::GraspValve),
        pedal: PedalRequest::ForceAssist,
        interlock: Some(Reason::HapticLost),
        newest_frame_ns: None,
    });
    assert_eq!(d.alpha, 1.0);
    assert_eq!(d.refused, Some(Reason::HapticLost));
    assert!(
        events
            .iter()
            .any(|e| e.refusal && e.reason == Reason::HapticLost)
    );
}

#[test]
fn every_uncertainty_metric_matches_an_independent_reference() {
    // Σ = Q D Qᵀ with known eigenvalues D and a random rotation Q mixing all six axes: the
    // trace is Σ D; the translation trace is the sum of Σ's first three diagonal entries
    // computed by hand from Q and D; the largest eigenvalue is max D (and what power iteration,
    // a second algorithm, converges to).
    let d = [4e-3, 1e-3, 2e-4, 7e-3, 5e-4, 3e-3];
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    let m = Matrix6::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let q = m.qr().q();
    let sigma = q * Matrix6::from_diagonal(&Vector6::from_column_slice(&d)) * q.transpose();
    assert_relative_eq!(
        UncertaintyMetric::Trace.of(&sigma),
        d.iter().sum::<f64>(),
        epsilon = 1e-15
    );
    let by_hand: f64 = (0..3)
        .map(|i| (0..6).map(|k| q[(i, k)] * q[(i, k)] * d[k]).sum::<f64>())
        .sum();
    assert_relative_eq!(
        UncertaintyMetric::TranslationTrace.of(&sigma),
        by_hand,
        epsilon = 1e-15
    );
    let max = UncertaintyMetric::MaxEigenvalue.of(&sigma);
    assert_relative_eq!(max, 7e-3, epsilon = 1e-15);
    let mut v = Vector6::repeat(1.0);
    for _ in 0..500 {
        v = (sigma * v).normalize();
    }
    assert_relative_eq!((v.transpose() * sigma * v)[(0, 0)], max, epsilon = 1e-12);
    // The metric chooses the switch: β between the translation trace and the trace.
    let mut cfg = config();
    let beta = 0.5 * (by_hand + d.iter().sum::<f64>());
    cfg.beta = [beta; 4];
    for (metric, alpha) in [
        (UncertaintyMetric::Trace, 1.0),
        (UncertaintyMetric::TranslationTrace, 0.5),
    ] {
        cfg.metric = metric;
        let mut a = Authority::new(cfg.clone()).expect("valid");
        let e = EstimateInput {
            stamp_ns: 1000 * MS,
            mode: TaskMode::GraspValve,
            covariance: sigma,
            perception_error: None,
        };
        let got = tick(
            &mut a,
            1000,
            Some(&e),
            Some(TaskMode::GraspValve),
            PedalRequest::None,
        );
        assert_eq!(got.alpha, alpha, "{metric:?}");
    }
}

#[test]
fn invalid_configurations_are_refused() {
    let mut c = config();
    c.beta[2] = f64::NAN;
    assert!(
        Authority::new(c)
            .expect_err("NaN beta")
            .contains("pick_cage")
    );
    let mut c = config();
    c.staleness_ns = 0;
    assert!(Authority::new(c).is_err());
    let mut c = config();
    c.hysteresis = Some(1.0);
    assert!(Authority::new(c).is_err());
}

#[test]
fn properties_over_random_input_sequences() {
    // α ∈ {½, 1}; a non-finite or indefinite Σ never yields ½ unless… never; force-teleop always
    // wins; assistance only with a fresh, finite estimate of the active mode or from the pedal.
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    for _ in 0..200 {
        let mut a = Authority::new(config()).expect("valid");
        let mut now = 0i64;
        for _ in 0..100 {
            now += rng.random_range(0..50) * MS;
            let mode = TaskMode::ALL[rng.random_range(0..4)];
            let task = if rng.random_bool(0.9) {
                Some(mode)
            } else {
                None
            };
            let mut e = estimate(
                now / MS - rng.random_range(-20..300),
                TaskMode::ALL[rng.random_range(0..4)],
                rng.random_range(0.0..0.06),
            );
            let broken = rng.random_bool(0.2);
            if broken {
                let (i, j) = (rng.random_range(0..6), rng.random_range(0..6));
                e.covariance[(i, j)] = [f64::NAN, f64::INFINITY, -1.0][rng.random_range(0..3)];
            }
            let pedal = [
                PedalRequest::None,
                PedalRequest::ForceTeleop,
                PedalRequest::ForceAssist,
            ][rng.random_range(0..3)];
            let present = rng.random_bool(0.9);
            let d = tick(&mut a, now / MS, present.then_some(&e), task, pedal);
            assert!(d.alpha == ALPHA_ASSIST || d.alpha == ALPHA_TELEOP);
            if pedal == PedalRequest::ForceTeleop {
                assert_eq!(d.alpha, ALPHA_TELEOP);
            }
            let symmetric_breakage = broken && !e.covariance.iter().all(|v| v.is_finite());
            if d.alpha == ALPHA_ASSIST {
                assert!(present, "assistance without an estimate");
                assert!(!symmetric_breakage, "assistance with a non-finite Σ");
                assert!(
                    crate::lie::Covariance6::new(e.covariance).is_ok(),
                    "assistance with an invalid Σ"
                );
                assert_eq!(
                    task,
                    Some(e.mode),
                    "assistance from another mode's estimate"
                );
                let age = now - e.stamp_ns;
                assert!(
                    (-10 * MS..=200 * MS).contains(&age),
                    "assistance from a stale or future estimate"
                );
            }
        }
    }
}

#[test]
fn pedal_hold_toggle_and_debounce() {
    let cfg = PedalConfig {
        mode: PedalMode::Hold,
        engaged: PedalRequest::ForceTeleop,
        debounce_ns: 20 * MS,
    };
    let mut p = Pedal::new(cfg);
    assert!(p.sample(true, 0));
    assert_eq!(p.request(), PedalRequest::None, "not yet debounced");
    p.sample(false, 5 * MS); // a bounce
    p.sample(true, 10 * MS);
    p.advance(25 * MS);
    assert_eq!(
        p.request(),
        PedalRequest::None,
        "the bounce restarted the debounce"
    );
    p.advance(30 * MS);
    assert_eq!(p.request(), PedalRequest::ForceTeleop);
    p.sample(false, 40 * MS);
    p.advance(61 * MS);
    assert_eq!(
        p.request(),
        PedalRequest::None,
        "hold: released means no request"
    );
    assert!(
        !p.sample(true, 30 * MS),
        "a sample older than the last (40 ms) is ignored"
    );

    let mut t = Pedal::new(PedalConfig {
        mode: PedalMode::Toggle,
        engaged: PedalRequest::ForceAssist,
        debounce_ns: 0,
    });
    for (k, expected) in [
        PedalRequest::ForceAssist,
        PedalRequest::None,
        PedalRequest::ForceAssist,
    ]
    .into_iter()
    .enumerate()
    {
        let base = k as i64 * 100 * MS;
        t.sample(true, base);
        t.sample(false, base + 10 * MS);
        assert_eq!(t.request(), expected, "press {k}");
    }
}

#[test]
fn a_failed_pedal_input_ends_force_assist_and_holds_force_teleop() {
    // Issue #15: in toggle mode a failed input left `toggled_on` set, so a toggled
    // force-assist outlived the pedal that asked for it.
    for mode in [PedalMode::Toggle, PedalMode::Hold] {
        let mut assist = Pedal::new(PedalConfig {
            mode,
            engaged: PedalRequest::ForceAssist,
            debounce_ns: 20 * MS,
        });
        assist.sample(true, 0);
        assist.advance(25 * MS);
        if mode == PedalMode::Toggle {
            assist.sample(false, 30 * MS);
            assist.advance(55 * MS);
        }
        assert_eq!(assist.request(), PedalRequest::ForceAssist, "{mode:?}");
        assist.input_failed(60 * MS);
        assert_eq!(
            assist.request(),
            PedalRequest::None,
            "{mode:?}: assist ends at once"
        );
        // Recovery reads the level as it is, with no toggle flip.
        assist.sample(false, 70 * MS);
        assist.advance(100 * MS);
        assert_eq!(
            assist.request(),
            PedalRequest::None,
            "{mode:?}: not re-armed"
        );

        let mut teleop = Pedal::new(PedalConfig {
            mode,
            engaged: PedalRequest::ForceTeleop,
            debounce_ns: 20 * MS,
        });
        teleop.sample(true, 0);
        teleop.advance(25 * MS);
        assert_eq!(teleop.request(), PedalRequest::ForceTeleop, "{mode:?}");
        teleop.input_failed(30 * MS);
        assert!(teleop.is_failed());
        assert_eq!(
            teleop.request(),
            PedalRequest::ForceTeleop,
            "{mode:?}: teleop holds while the input is down"
        );
        // The foot is still on it when the input comes back: no gap of a debounce.
        teleop.sample(true, 40 * MS);
        assert_eq!(teleop.request(), PedalRequest::ForceTeleop, "{mode:?}");
        assert!(!teleop.is_failed());
    }
    // A teleop pedal that was not engaged when it failed requests nothing (the screen says
    // the input failed); it does not lock guidance out.
    let mut idle = Pedal::new(PedalConfig::default());
    idle.input_failed(0);
    idle.input_failed(1);
    assert_eq!(idle.request(), PedalRequest::None);
    // Debounce still applies after recovery: a bounce right after does not toggle.
    let mut t = Pedal::new(PedalConfig {
        mode: PedalMode::Toggle,
        engaged: PedalRequest::ForceTeleop,
        debounce_ns: 20 * MS,
    });
    t.input_failed(0);
    t.sample(false, 10 * MS);
    t.sample(true, 12 * MS);
    t.sample(false, 15 * MS);
    t.advance(50 * MS);
    assert_eq!(
        t.request(),
        PedalRequest::None,
        "a 3 ms bounce is not a press"
    );
}

#[test]
fn a_huge_fixture_wrench_is_saturated_and_a_broken_one_dropped_keeping_the_operators() {
    // Issue #15: a finite but huge F_a overflowed the blend (or its norm) and zeroed the whole
    // command, F_h included; a NaN limit disabled saturation.
    let limits = WrenchLimits {
        max_force_n: 40.0,
        max_torque_nm: 5.0,
    };
    let h = Vector6::new(10.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    for huge in [1e160, 1e300, f64::MAX] {
        let a = Vector6::new(0.0, huge, 0.0, 0.0, 0.0, 0.0);
        let f = blend_wrench(0.5, &h, &a, &limits);
        assert!(f.iter().all(|v| v.is_finite()), "{huge}: {f:?}");
        assert_relative_eq!(f.fixed_rows::<3>(0).norm(), 40.0, epsilon = 1e-9);
        assert!(f[1] > 39.0, "{huge}: pulls along F_a's direction: {f:?}");
        assert_relative_eq!(f[5], 0.5, epsilon = 1e-12);
    }
    let single = saturate(&Vector6::new(1e200, 1e200, 0.0, 0.0, 0.0, 0.0), &limits);
    assert_relative_eq!(single[0], 40.0 / 2f64.sqrt(), epsilon = 1e-9);
    // Not finite: dropped, the operator's command kept (saturated).
    for broken in [f64::NAN, f64::INFINITY] {
        let a = Vector6::new(broken, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert_eq!(blend_wrench(0.5, &h, &a, &limits), h, "{broken}");
    }
    // A NaN limit saturates to zero, never "not at all", and validation refuses it by name.
    let nan = WrenchLimits {
        max_force_n: f64::NAN,
        max_torque_nm: 5.0,
    };
    assert_eq!(saturate(&h, &nan).fixed_rows::<3>(0).norm(), 0.0);
    let e = nan.validate().expect_err("NaN limit");
    assert!(e.contains("max_force_n"), "{e}");
    for bad in [0.0, -1.0, f64::INFINITY] {
        let l = WrenchLimits {
            max_force_n: 40.0,
            max_torque_nm: bad,
        };
        assert!(l.validate().expect_err("refused").contains("max_torque_nm"));
    }
    assert!(limits.validate().is_ok());
}

#[test]
fn wrench_laws_blend_and_saturate() {
    let gains = ImpedanceGains::diagonal(500.0, 20.0, 30.0, 2.0);
    let current = Isometry3::new(Vector3::new(1.0, 0.0, 1.5), Vector3::zeros());
    let goal = Isometry3::new(Vector3::new(1.02, -0.01, 1.5), Vector3::new(0.0, 0.0, 0.05));
    let v = Vector6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0);
    let f = impedance_wrench(&gains, &goal, &Vector6::zeros(), &current, &v);
    // K_p (0.02, −0.01, 0, 0, 0, 0.05) − K_d (0.1, 0, 0, …)
    assert_relative_eq!(
        f,
        Vector6::new(500.0 * 0.02 - 3.0, -5.0, 0.0, 0.0, 0.0, 1.0),
        epsilon = 1e-9
    );
    let limits = WrenchLimits {
        max_force_n: 5.0,
        max_torque_nm: 0.5,
    };
    let s = saturate(&Vector6::new(6.0, 8.0, 0.0, 0.0, 0.3, 0.4), &limits);
    assert_relative_eq!(
        s,
        Vector6::new(3.0, 4.0, 0.0, 0.0, 0.3, 0.4),
        epsilon = 1e-12
    );
    assert_eq!(
        saturate(&Vector6::repeat(f64::NAN), &limits),
        Vector6::zeros()
    );
    let h = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let a = Vector6::new(0.0, 2.0, 0.0, 0.0, 0.0, 0.0);
    assert_relative_eq!(
        blend_wrench(0.5, &h, &a, &limits),
        Vector6::new(0.5, 1.0, 0.0, 0.0, 0.0, 0.0)
    );
    // teleop ignores a broken virtual fixture entirely
    assert_eq!(
        blend_wrench(1.0, &h, &Vector6::repeat(f64::NAN), &limits),
        h
    );
    assert_eq!(blend_wrench(f64::NAN, &h, &a, &limits), h);
}

fn smooth(dwell_estimates: u32, dwell_ms: i64, ramp_ms: i64) -> AuthorityConfig {
    AuthorityConfig {
        rule: AuthorityRule::Smooth(SmoothGuidance {
            dwell_estimates,
            dwell_ns: dwell_ms * MS,
            ramp_ns: ramp_ms * MS,
        }),
        ..config()
    }
}

#[test]
fn smooth_rule_dwells_then_ramps_and_goes_off_at_once() {
    // Default-like settings: two estimates and 250 ms of trust, then a 200 ms ramp.
    let mut a = Authority::new(smooth(2, 250, 200)).expect("valid");
    let g = Some(TaskMode::GraspValve);
    let mut events = Vec::new();
    let run = |a: &mut Authority, now: i64, e: &EstimateInput, events: &mut Vec<AuthorityEvent>| {
        let (d, ev) = a.decide(&AuthorityInput {
            now_ns: now * MS,
            estimate: Some(e),
            task_mode: g,
            pedal: PedalRequest::None,
            interlock: None,
            newest_frame_ns: None,
        });
        events.extend(ev);
        d
    };
    // Estimates every 100 ms, each fresh when used; trusted from t = 1000 ms.
    let mut trace = Vec::new();
    for now in 1000..=1700 {
        let stamp = now - (now - 1000) % 100;
        let d = run(
            &mut a,
            now,
            &estimate(stamp, TaskMode::GraspValve, 0.005),
            &mut events,
        );
        trace.push((now, d.alpha, d.phase));
    }
    let at = |t: i64| trace[(t - 1000) as usize];
    assert_eq!(at(1000).1, 1.0, "not at once");
    assert_eq!(at(1000).2, GuidancePhase::Dwelling);
    assert_eq!(at(1249).1, 1.0, "dwell lasts 250 ms");
    // Second estimate at 1100, 250 ms reached at 1250: the ramp starts.
    assert_eq!(at(1250).2, GuidancePhase::Ramping);
    assert_relative_eq!(at(1350).1, 0.75, epsilon = 1e-12);
    assert_eq!(at(1450), (1450, 0.5, GuidancePhase::On));
    // α only falls during the ramp.
    for w in trace.windows(2) {
        assert!(w[1].1 <= w[0].1, "α rose during the return: {w:?}");
    }
    // One event: 1 → ½ when the ramp starts, none per ramp step.
    assert_eq!(events.len(), 1);
    assert_eq!(
        (events[0].stamp_ns, events[0].old_alpha, events[0].new_alpha),
        (1250 * MS, 1.0, 0.5)
    );
    // Above β mid-way: α = 1 on that very tick, and the dwell starts over.
    let high = estimate(1800, TaskMode::GraspValve, 0.02);
    assert_eq!(run(&mut a, 1800, &high, &mut events).alpha, 1.0);
    let d = run(
        &mut a,
        1801,
        &estimate(1801, TaskMode::GraspValve, 0.005),
        &mut events,
    );
    assert_eq!((d.alpha, d.phase), (1.0, GuidancePhase::Dwelling));
    assert!(matches!(
        d.reason,
        Reason::Dwelling {
            estimates: 1,
            trusted_ns: 0,
            ..
        }
    ));
}

#[test]
fn smooth_rule_needs_distinct_estimates_not_only_time() {
    // One estimate reused for 500 ms (the sensor died but it is still fresh): no return.
    let mut a = Authority::new(AuthorityConfig {
        staleness_ns: 1000 * MS,
        ..smooth(2, 250, 0)
    })
    .expect("valid");
    let e = estimate(1000, TaskMode::TurnValve, 0.001);
    for now in 1000..1500 {
        let d = tick(
            &mut a,
            now,
            Some(&e),
            Some(TaskMode::TurnValve),
            PedalRequest::None,
        );
        assert_eq!(d.alpha, 1.0, "at {now} ms with one estimate");
    }
    let e2 = estimate(1500, TaskMode::TurnValve, 0.001);
    let d = tick(
        &mut a,
        1500,
        Some(&e2),
        Some(TaskMode::TurnValve),
        PedalRequest::None,
    );
    assert_eq!(
        (d.alpha, d.phase),
        (0.5, GuidancePhase::On),
        "ramp of 0: a step"
    );
}

#[test]
fn smooth_rule_is_the_papers_with_no_dwell_and_no_ramp() {
    // Same random inputs through both rules: identical α and events.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..100 {
        let mut paper = Authority::new(config()).expect("valid");
        let mut smooth0 = Authority::new(smooth(1, 0, 0)).expect("valid");
        let mut now = 0i64;
        for _ in 0..100 {
            now += rng.random_range(0..60);
            let e = estimate(
                now - rng.random_range(-20..300),
                TaskMode::ALL[rng.random_range(0..2)],
                rng.random_range(0.0..0.03),
            );
            let task = Some(TaskMode::ALL[rng.random_range(0..2)]);
            let pedal = [
                PedalRequest::None,
                PedalRequest::None,
                PedalRequest::ForceTeleop,
                PedalRequest::ForceAssist,
            ][rng.random_range(0..4)];
            let input = AuthorityInput {
                now_ns: now * MS,
                estimate: Some(&e),
                task_mode: task,
                pedal,
                interlock: None,
                newest_frame_ns: None,
            };
            let (dp, ep) = paper.decide(&input);
            let (ds, es) = smooth0.decide(&input);
            assert_eq!(dp.alpha, ds.alpha);
            assert_eq!(ep, es);
        }
    }
}

#[test]
fn smooth_rule_properties_over_random_input_sequences() {
    // Never α < 1 while a fail-safe holds or Σ is above β; α ∈ [½, 1]; α moves toward ½ only
    // by the ramp's slope, and only after the dwell; force-teleop always wins at once.
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let (dwell_ms, ramp_ms) = (250, 200);
    for _ in 0..200 {
        let mut a = Authority::new(smooth(2, dwell_ms, ramp_ms)).expect("valid");
        let mut now = 0i64;
        let mut last_alpha = 1.0;
        let mut trusted_since: Option<i64> = None;
        let mut stamp = 0i64;
        for _ in 0..300 {
            let dt = rng.random_range(1..40);
            now += dt;
            if rng.random_bool(0.3) {
                stamp = now - rng.random_range(0..120);
            }
            let mut e = estimate(stamp, TaskMode::PickCage, rng.random_range(0.0..0.04));
            if rng.random_bool(0.05) {
                e.covariance[(1, 1)] = f64::NAN;
            }
            let pedal = if rng.random_bool(0.05) {
                PedalRequest::ForceTeleop
            } else {
                PedalRequest::None
            };
            let task = rng.random_bool(0.97).then_some(TaskMode::PickCage);
            let d = tick(&mut a, now, Some(&e), task, pedal);
            assert!(
                (ALPHA_ASSIST..=ALPHA_TELEOP).contains(&d.alpha),
                "{}",
                d.alpha
            );
            let trusted = d.source == Source::Uncertainty
                && !matches!(d.reason, Reason::AboveThreshold { .. });
            if trusted {
                let since = *trusted_since.get_or_insert(now);
                if d.alpha < ALPHA_TELEOP {
                    assert!(now - since >= dwell_ms, "α < 1 before the dwell");
                    // The ramp's slope: ½ over ramp_ms.
                    let max_step = 0.5 * dt as f64 / ramp_ms as f64 + 1e-12;
                    assert!(
                        last_alpha - d.alpha <= max_step,
                        "α stepped {last_alpha} → {}",
                        d.alpha
                    );
                }
            } else {
                assert_eq!(d.alpha, ALPHA_TELEOP, "guidance on under {:?}", d.reason);
                assert_eq!(d.phase, GuidancePhase::Off);
                trusted_since = None;
            }
            if pedal == PedalRequest::ForceTeleop {
                assert_eq!(d.alpha, ALPHA_TELEOP);
            }
            last_alpha = d.alpha;
        }
    }
}

#[test]
fn smooth_settings_out_of_range_are_refused() {
    for (n, dwell, ramp) in [
        (0, 250, 200),
        (2, -1, 200),
        (2, 250, 61_000),
        (2, 61_000, 0),
    ] {
        let e = Authority::new(smooth(n, dwell, ramp)).expect_err("out of range");
        assert!(e.contains("dwell") || e.contains("ramp"), "{e}");
    }
}

/// The dead-sensor watchdog through `decide`: frames every 100 ms, estimates 30 ms after each;
/// the sensor stops and α = 1 (`sensor_silent`) comes one period + the tolerance after the last
/// frame, long before the estimate is stale (200 ms here); frames again and guidance returns
/// with the next estimate; a force-assist pedal is refused while the sensor is silent; with the
/// watchdog off only staleness catches it.
#[test]
fn a_silent_sensor_is_caught_one_period_after_its_last_frame() {
    use TaskMode::GraspValve as G;
    let run = |tolerance: Option<i64>, pedal: PedalRequest| {
        let mut a = Authority::new(AuthorityConfig {
            frame_tolerance_ns: tolerance,
            ..config()
        })
        .expect("valid");
        let mut first_teleop = None;
        let mut back_on = None;
        for now_ms in 0..4000i64 {
            // Frames until 2000 ms (the last at 2000; 20 intervals, past the warm-up) and again
            // from 2500 ms.
            let frame_ms = if now_ms <= 2000 || now_ms >= 2500 {
                now_ms / 100 * 100
            } else {
                2000
            };
            // Each frame's estimate arrives 30 ms after it.
            let e_ms = (now_ms - 30).max(0) / 100 * 100;
            let e_ms = if (2100..2500).contains(&e_ms) {
                2000
            } else {
                e_ms
            };
            let e = estimate(e_ms, G, 0.001);
            let d = a
                .decide(&AuthorityInput {
                    now_ns: now_ms * MS,
                    estimate: (now_ms >= 30).then_some(&e),
                    task_mode: Some(G),
                    pedal,
                    interlock: None,
                    newest_frame_ns: Some(frame_ms * MS),
                })
                .0;
            if now_ms > 2000 && d.alpha == 1.0 && first_teleop.is_none() {
                first_teleop = Some((now_ms, d.reason.clone(), d.refused.clone()));
            }
            if now_ms > 2500 && first_teleop.is_some() && d.alpha < 1.0 && back_on.is_none() {
                back_on = Some(now_ms);
            }
        }
        (first_teleop, back_on)
    };
    let (off, on) = run(Some(20 * MS), PedalRequest::None);
    let (at, reason, _) = off.expect("guidance goes off");
    assert_eq!(
        at,
        2000 + 100 + 20 + 1,
        "one period + tolerance after the last frame"
    );
    assert!(
        matches!(reason, Reason::SensorSilent { silent_ns, period_ns }
            if silent_ns == 121 * MS && period_ns == 100 * MS),
        "{reason:?}"
    );
    // Back with the first estimate of a frame after the silence (2500 + 30 ms), not before.
    assert_eq!(on, Some(2530));
    // The pedal cannot force guidance onto a silent sensor.
    let (off, _) = run(Some(20 * MS), PedalRequest::ForceAssist);
    let (at, _, refused) = off.expect("refused");
    assert_eq!(at, 2121);
    assert!(
        matches!(refused, Some(Reason::SensorSilent { .. })),
        "{refused:?}"
    );
    // Without the watchdog: the estimate of the 2000 ms frame goes stale 200 ms after it.
    let (off, _) = run(None, PedalRequest::None);
    let (at, reason, _) = off.expect("stale");
    assert_eq!(at, 2201);
    assert!(matches!(reason, Reason::StaleEstimate { .. }), "{reason:?}");
}
