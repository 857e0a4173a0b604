//! `report::ReportBuilder` through real MCAP bytes (written by the recorder, read back by
//! `record::read_records`): the report against a session written here with known figures: detections, time shares,
//! forces, tasks, the pedal and a link gap computed by hand; and the bad recordings (cut short,
//! without authority topics, with garbage) named, never a panic.

use std::io::Cursor;

use nalgebra::{Isometry3, Vector3};
use prost::Message as _;

use spirit_core::authority::{PedalRequest, Twist6};
use spirit_core::msg::convert::{pedal_to_wire, robot_state_to_wire, timestamp, wrench_to_wire};
use spirit_core::msg::v1;
use spirit_core::record::{Recorder, RecorderOptions, feed_report, read_records};
use spirit_core::report::{
    BOUNDS_METADATA, ReportBuilder, SESSION_METADATA, SessionBounds, SessionInfo, SessionReport,
};
use spirit_core::sim::{FailureKind, FailureWindow, RobotSnapshot, Scenario, Variant};
use spirit_core::task_mode::TaskMode;

const T0: i64 = 1_700_000_000_000_000_000;
const MS: i64 = 1_000_000;

fn state(stamp_ns: i64, alpha: f64, reason: &str, mode: v1::TaskMode, metric: f64) -> Vec<u8> {
    v1::AuthorityState {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: "world".into(),
        alpha,
        source: v1::AuthoritySource::Uncertainty as i32,
        reason: reason.into(),
        metric,
        beta: 0.01,
        mode: mode as i32,
        ..Default::default()
    }
    .encode_to_vec()
}

fn robot(stamp_ns: i64, mode: TaskMode) -> Vec<u8> {
    robot_state_to_wire(&RobotSnapshot {
        stamp_ns,
        world_from_tool: Isometry3::identity(),
        twist: Twist6::zeros(),
        base_offset_m: Vector3::zeros(),
        mode: Some(mode),
        valve_angle_rad: 0.0,
        holding: false,
        world_from_sensor: Isometry3::identity(),
        task_goal: None,
    })
    .encode_to_vec()
}

/// 3 s of a session: authority states at 1 kHz (α ½, then 1 from 1.2 s to 1.7 s for
/// `above_threshold`), a noise-burst window declared at 1.0–1.5 s (detected after 200 ms) and a
/// dead-sensor one at 2.5–2.8 s (not detected), a 3-4-0 N commanded force, grasp_valve until
/// 2.0 s then turn_valve, the pedal held 0.5 s, robot/state silent from 2.2 to 2.7 s.
fn session_recording(with_session: bool) -> Vec<u8> {
    let mut r = Recorder::new(Cursor::new(Vec::new()), RecorderOptions::default()).expect("rec");
    if with_session {
        let info = SessionInfo {
            robot: "demo".into(),
            start_ns: T0,
            scenario: Scenario::Failures,
            variant: Variant::Spirit,
            seed: 4,
            failure_windows: vec![
                FailureWindow {
                    onset_ns: 1000 * MS,
                    duration_ns: 500 * MS,
                    kind: FailureKind::NoiseBurst,
                },
                FailureWindow {
                    onset_ns: 2500 * MS,
                    duration_ns: 300 * MS,
                    kind: FailureKind::DeadSensor,
                },
            ],
            grace_ns: 100 * MS,
        };
        r.write_metadata(SESSION_METADATA, info.to_metadata())
            .expect("meta");
    }
    let st = r
        .spirit_channel::<v1::AuthorityState>("spirit/demo/authority/state")
        .expect("c");
    let ev = r
        .spirit_channel::<v1::AuthorityEvent>("spirit/demo/authority/events")
        .expect("c");
    let wr = r
        .spirit_channel::<v1::Wrench>("spirit/demo/cmd/wrench")
        .expect("c");
    let rs = r
        .spirit_channel::<v1::RobotState>("spirit/demo/robot/state")
        .expect("c");
    let pd = r
        .spirit_channel::<v1::Pedal>("spirit/demo/cmd/pedal")
        .expect("c");
    let other = r
        .spirit_channel::<v1::Wrench>("spirit/r2/cmd/wrench")
        .expect("c");
    for k in 0..3000i64 {
        let now = T0 + k * MS;
        let teleop = (1200..1700).contains(&k);
        let mode = if k < 2000 {
            v1::TaskMode::GraspValve
        } else {
            v1::TaskMode::TurnValve
        };
        let (alpha, reason, metric) = if teleop {
            (1.0, "above_threshold", 0.5)
        } else {
            (0.5, "below_threshold", 0.001)
        };
        r.write(st, now, now, &state(now, alpha, reason, mode, metric))
            .expect("w");
        let w = Twist6::new(3.0, 4.0, 0.0, 0.0, 0.0, if k % 2 == 0 { 1.0 } else { 3.0 });
        r.write(
            wr,
            now,
            now,
            &wrench_to_wire(now, "world", &w).encode_to_vec(),
        )
        .expect("w");
        if k % 10 == 0 && !(2200..2700).contains(&k) {
            let m = if k < 2000 {
                TaskMode::GraspValve
            } else {
                TaskMode::TurnValve
            };
            r.write(rs, now, now, &robot(now, m)).expect("w");
        }
        if k % 20 == 0 {
            let pressed = (500..1000).contains(&k);
            let req = if pressed {
                PedalRequest::ForceTeleop
            } else {
                PedalRequest::None
            };
            r.write(
                pd,
                now,
                now,
                &pedal_to_wire(now, req, pressed).encode_to_vec(),
            )
            .expect("w");
        }
        if k == 1200 || k == 1700 {
            let e = v1::AuthorityEvent {
                timestamp: Some(timestamp(now)),
                old_alpha: if k == 1200 { 0.5 } else { 1.0 },
                new_alpha: if k == 1200 { 1.0 } else { 0.5 },
                source: v1::AuthoritySource::Uncertainty as i32,
                reason: reason.into(),
                ..Default::default()
            };
            r.write(ev, now, now, &e.encode_to_vec()).expect("w");
        }
    }
    r.write(
        other,
        T0,
        T0,
        &wrench_to_wire(T0, "world", &Twist6::zeros()).encode_to_vec(),
    )
    .expect("w");
    if with_session {
        let bounds = SessionBounds {
            noise_burst_ms: 216.0,
            dead_sensor_ms: 130.0,
        };
        r.write_metadata(BOUNDS_METADATA, bounds.to_metadata())
            .expect("meta");
    }
    r.finish().expect("finish").into_inner()
}

fn report_of(bytes: &[u8]) -> SessionReport {
    let mut b = ReportBuilder::new("test.mcap");
    for record in read_records(Cursor::new(bytes), false) {
        feed_report(&mut b, &record);
    }
    b.finish()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn a_known_session_gives_its_figures() {
    let r = report_of(&session_recording(true));
    assert_eq!(r.robot.as_deref(), Some("demo"));
    assert_eq!(r.other_robots.get("r2"), Some(&1));
    assert_eq!(r.scenario, Some(Scenario::Failures));
    assert_eq!(r.seed, Some(4));
    assert!(r.cut.is_none());
    assert!(close(r.duration_s, 2.999, 1e-9), "{}", r.duration_s);
    // Detections: 1.2 s − 1.0 s; the dead sensor window saw no α = 1 before 2.9 s.
    let f = r.failures.as_ref().expect("failures declared");
    assert_eq!((f.injected, f.detected, f.within_bound), (2, 1, Some(1)));
    assert_eq!(f.windows[0].latency_ms, Some(200.0));
    assert_eq!(f.windows[0].bound_ms, Some(216.0));
    assert_eq!(f.windows[1].latency_ms, None);
    assert_eq!(f.windows[1].bound_ms, Some(130.0));
    // α: 500 of 2999 counted milliseconds off; one switch off, inside the first window.
    let a = r.authority.as_ref().expect("authority");
    assert_eq!(a.states, 3000);
    assert!(
        close(a.assist_fraction, 2499.0 / 2999.0, 1e-12),
        "{}",
        a.assist_fraction
    );
    assert!(close(a.teleop_s_by_reason["above_threshold"], 0.5, 1e-9));
    assert_eq!(a.switches_off, 1);
    assert!(a.switches_off_outside_failures.is_empty());
    assert_eq!(a.switches.len(), 2);
    // On at 1.2 s inside the window; back at 1.7 s, past its end and grace (1.6 s).
    assert!(a.switches[0].in_failure && !a.switches[1].in_failure);
    // tr Σ per mode: grasp_valve has the 500 high samples of 2000.
    let g = &r.uncertainty[0];
    assert_eq!((g.mode.as_str(), g.samples), ("grasp_valve", 2000));
    assert!(close(g.above_beta_fraction, 0.25, 1e-12));
    assert!(close(r.uncertainty[1].above_beta_fraction, 0.0, 0.0));
    // Forces: ‖F‖ = 5 N always; ‖τ‖ alternates 1 and 3 N·m (mean 2, std 1).
    let c = r.commanded.as_ref().expect("commanded");
    assert_eq!(c.samples, 3000);
    assert!(close(c.mean_force_n, 5.0, 1e-12) && close(c.std_force_n, 0.0, 1e-9));
    assert!(close(c.mean_torque_nm, 2.0, 1e-12) && close(c.std_torque_nm, 1.0, 1e-12));
    assert!(close(c.peak_torque_nm, 3.0, 0.0));
    assert!(r.felt.is_none());
    // Tasks: grasp_valve 0–2.0 s (ended), turn_valve 2.0–2.99 s (the last).
    assert_eq!(r.tasks.len(), 2);
    assert!(close(r.tasks[0].duration_s, 2.0, 1e-9) && r.tasks[0].ended);
    assert!(close(r.tasks[0].assist_fraction, 1500.0 / 2000.0, 1e-12));
    assert!(!r.tasks[1].ended && close(r.tasks[1].duration_s, 0.99, 1e-9));
    // The pedal: one press held from 0.5 s to 1.0 s, 25 force-teleop messages.
    let p = r.pedal.as_ref().expect("pedal");
    assert_eq!(p.presses, 1);
    assert!(close(p.held_s, 0.5, 1e-9));
    assert_eq!(p.requests.get("force_teleop"), Some(&25));
    // The link: robot/state at 100 Hz with one 510 ms silence (> 3·10 ms + 250 ms).
    let rs = r
        .link
        .iter()
        .find(|l| l.topic == "robot/state")
        .expect("robot/state");
    assert_eq!(rs.gaps.len(), 1);
    assert!(close(rs.gaps[0].at_s, 2.19, 1e-9) && close(rs.gaps[0].length_ms, 510.0, 1e-6));
    assert!(close(rs.median_interval_ms, 10.0, 1e-9));
    let ev = r
        .link
        .iter()
        .find(|l| l.topic == "authority/events")
        .expect("events");
    assert!(ev.gaps.is_empty(), "an event stream's silence is not a gap");
    // Only the other robot is a problem here.
    assert_eq!(
        r.problems,
        ["also recorded: r2 (1 messages); this report covers demo"],
    );
    // The plotted series hold every sample.
    assert_eq!(r.series.alpha.points.len(), 3000);
    assert_eq!(r.series.commanded_force_n.max(), Some(5.0));
}

#[test]
fn a_recording_without_a_session_reports_no_detections_and_says_why_not() {
    let r = report_of(&session_recording(false));
    assert!(r.failures.is_none());
    assert!(r.scenario.is_none());
    // Without declared windows, every switch off is outside them.
    let a = r.authority.as_ref().expect("authority");
    assert_eq!(
        a.switches_off_outside_failures
            .get("uncertainty:above_threshold"),
        Some(&1)
    );
}

#[test]
fn a_cut_recording_reports_what_it_holds_and_names_the_cut() {
    let full = session_recording(true);
    let cut = &full[..full.len() / 2];
    let r = report_of(cut);
    let why = r.cut.as_ref().expect("cut");
    assert!(!why.is_empty());
    assert!(
        r.problems
            .iter()
            .any(|p| p.starts_with("the recording ends early after")),
        "{:?}",
        r.problems
    );
    assert!(r.messages > 0 && r.authority.is_some());
    // Nothing at all: named, no panic.
    let r = report_of(&full[..4]);
    assert!(
        r.problems
            .iter()
            .any(|p| p == "the recording holds no messages"),
        "{:?}",
        r.problems
    );
}

#[test]
fn missing_topics_and_garbage_are_named() {
    let mut rec = Recorder::new(Cursor::new(Vec::new()), RecorderOptions::default()).expect("rec");
    let wr = rec
        .spirit_channel::<v1::Wrench>("spirit/demo/cmd/wrench")
        .expect("c");
    rec.write(wr, T0, T0, &[0xff, 0xff, 0xff]).expect("w");
    rec.write(
        wr,
        T0 + MS,
        T0 + MS,
        &wrench_to_wire(T0, "world", &Twist6::zeros()).encode_to_vec(),
    )
    .expect("w");
    rec.write_metadata(
        SESSION_METADATA,
        [("robot".to_string(), "\"demo\"".to_string())].into(),
    )
    .expect("meta");
    let bytes = rec.finish().expect("finish").into_inner();
    let r = report_of(&bytes);
    assert!(r.authority.is_none() && r.failures.is_none());
    let text = r.problems.join("\n");
    assert!(
        text.contains("no authority/state messages: the α timeline"),
        "{text}"
    );
    assert!(text.contains("no robot/state messages"), "{text}");
    assert!(
        text.contains("metadata record spirit.session: start_ns: missing"),
        "{text}"
    );
    assert!(
        text.contains("1 messages on cmd/wrench could not be used, the first because: spirit.v1.Wrench: cannot decode"),
        "{text}"
    );
    assert_eq!(r.decode_problems["cmd/wrench"].count, 1);
    assert_eq!(r.commanded.as_ref().map(|c| c.samples), Some(1));
}

#[test]
fn a_robot_that_goes_silent_mid_session_is_named() {
    // demo: wrenches for 1 s, nothing for 3 s, 1 s more, then nothing while r2 goes on 2 s.
    let mut rec = Recorder::new(Cursor::new(Vec::new()), RecorderOptions::default()).expect("rec");
    let wr = rec
        .spirit_channel::<v1::Wrench>("spirit/demo/cmd/wrench")
        .expect("c");
    let other = rec
        .spirit_channel::<v1::Wrench>("spirit/r2/cmd/wrench")
        .expect("c");
    let w = wrench_to_wire(T0, "world", &Twist6::zeros()).encode_to_vec();
    for k in (0..1000i64).chain(4000..5000) {
        rec.write(wr, T0 + k * MS, T0 + k * MS, &w).expect("w");
    }
    for k in 0..7000i64 {
        if k % 10 == 0 {
            rec.write(other, T0 + k * MS, T0 + k * MS, &w).expect("w");
        }
    }
    let bytes = rec.finish().expect("finish").into_inner();
    let r = report_of(&bytes);
    assert_eq!(r.robot.as_deref(), Some("demo"));
    let text = r.problems.join("\n");
    assert!(
        text.contains("demo sent nothing on any topic for 3.0 s from 1.0 s"),
        "{text}"
    );
    assert!(
        text.contains("demo's last message is 2.0 s before the recording's end (at 5.0 s)"),
        "{text}"
    );
}
