//! The authority node over real zenoh sessions, fed bad input on purpose: garbage bytes, another
//! schema version, an estimate from the future, a NaN haptic pose, a dead sensor. Each time the
//! control path falls back to teleoperation (or brakes), and recovers when good input returns.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Matrix6, Vector3};
use prost::Message as _;
use spirit_core::authority::{ALPHA_ASSIST, ALPHA_TELEOP, AuthorityRule, Twist6};
use spirit_core::eval::BetaCalibration;
use spirit_core::msg::Topic;
use spirit_core::msg::convert::{
    EstimateFields, estimate_to_wire, haptic_state_to_wire, reason_text, robot_state_to_wire,
};
use spirit_core::msg::v1;
use spirit_core::net::{NetArgs, Node, wall_clock_ns};
use spirit_core::runtime::{
    AuthorityHooks, DemoSetup, LoopContext, authority_loop, free_loopback_port,
};
use spirit_core::sim::{HapticSnapshot, RobotSnapshot};
use spirit_core::task_mode::TaskMode;
use spirit_core::twin::DigitalTwin;
use zenoh::bytes::Encoding;

/// What one tick decided: α, reason kind, braking.
type Tick = (f64, &'static str, Option<&'static str>);

fn wait_until(ticks: &Mutex<Vec<Tick>>, what: &str, f: impl Fn(&Tick) -> bool) {
    let start = Instant::now();
    loop {
        if ticks.lock().expect("ticks").last().is_some_and(&f) {
            return;
        }
        let last = ticks.lock().expect("ticks").last().copied();
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "never {what}; last {last:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn bad_input_on_every_control_topic_falls_back_to_teleop_and_recovers() {
    let cal: BetaCalibration =
        serde_json::from_str(include_str!("../../assets/authority/beta.json")).expect("β");
    let setup = DemoSetup::new(
        DigitalTwin::mockup().expect("twin"),
        cal.betas().expect("β"),
    )
    .expect("setup");
    // The paper's memoryless rule: this test is about inputs, so α is ½ or 1 on every tick and
    // guidance is back on the first good estimate (the smooth rule has tests of its own).
    let mut params = setup.control.clone();
    params.authority.rule = AuthorityRule::Paper;
    let mut control =
        spirit_core::control::ControlLoop::new(params, setup.world_from_partition).expect("loop");
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let authority = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "bad",
        "authority",
    )
    .expect("a");
    let feeder = Node::open(&NetArgs::loopback(None, Some(endpoint)), "bad", "feeder").expect("f");
    let ctx = LoopContext::default();
    let ticks: Arc<Mutex<Vec<Tick>>> = Arc::default();
    let sink = Arc::clone(&ticks);
    let loop_ctx = ctx.clone();
    let handle = std::thread::Builder::new()
        .name("authority".into())
        .spawn(move || {
            authority_loop(
                &authority,
                &mut control,
                &loop_ctx,
                &mut AuthorityHooks {
                    disturbance: &|_| Vector3::zeros(),
                    judge: &|_, _| None,
                    observe: &mut |_, out, _| {
                        sink.lock().expect("ticks").push((
                            out.decision.alpha,
                            reason_text(&out.decision.reason).0,
                            out.braking,
                        ));
                    },
                },
            )
        })
        .expect("thread");

    let mode = TaskMode::GraspValve;
    let world_from_sensor = Isometry3::translation(0.5, -1.5, 2.0);
    let robot_pub = feeder
        .publisher::<v1::RobotState>(Topic::RobotState)
        .expect("pub");
    let hand_pub = feeder
        .publisher::<v1::HapticState>(Topic::HapticState)
        .expect("pub");
    let estimate_pub = feeder
        .publisher::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("pub");
    let tool = Isometry3::translation(0.0, 0.0, 1.5);
    let estimate = |stamp_ns: i64| {
        estimate_to_wire(&EstimateFields {
            stamp_ns,
            frame_id: mode.name(),
            mode,
            target_from_sensor: setup.world_from_partition[mode.index()].inverse()
                * world_from_sensor,
            covariance: Matrix6::identity() * 1e-7,
            method: "test",
            latency_ns: 0,
            error: None,
        })
    };
    // Feeds the good inputs for `ms` milliseconds, with `estimate_ok` deciding the estimate.
    let feed = |ms: u64, hand_ok: bool, estimate_at: &dyn Fn(i64) -> Option<v1::Estimate>| {
        for _ in 0..ms / 5 {
            let now = wall_clock_ns();
            robot_pub
                .put(&robot_state_to_wire(&RobotSnapshot {
                    stamp_ns: now,
                    world_from_tool: tool,
                    twist: Twist6::zeros(),
                    base_offset_m: Vector3::zeros(),
                    mode: Some(mode),
                    valve_angle_rad: 0.0,
                    holding: false,
                    world_from_sensor,
                    task_goal: None,
                }))
                .expect("put");
            let mut hand = haptic_state_to_wire(&HapticSnapshot {
                stamp_ns: now,
                world_from_hand: tool,
                twist: Twist6::zeros(),
            });
            if !hand_ok
                && let Some(p) = hand
                    .world_from_hand
                    .as_mut()
                    .and_then(|p| p.position.as_mut())
            {
                p.x = f64::NAN;
            }
            hand_pub.put(&hand).expect("put");
            if let Some(e) = estimate_at(now) {
                estimate_pub.put(&e).expect("put");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    let good = |now: i64| Some(estimate(now));
    let none = |_: i64| None;

    feed(300, true, &good);
    wait_until(&ticks, "assists on good input", |t| {
        t.0 == ALPHA_ASSIST && t.2.is_none()
    });

    // Garbage bytes and another schema version on perception/estimate: rejected, the last good
    // estimate goes stale, teleop; the subscriber counts both causes.
    for _ in 0..20 {
        feeder
            .put_raw(
                Topic::PerceptionEstimate,
                vec![0xff, 0x13, 0x37],
                Encoding::APPLICATION_PROTOBUF.with_schema("spirit.v1.Estimate"),
            )
            .expect("garbage");
        feeder
            .put_raw(
                Topic::PerceptionEstimate,
                estimate(wall_clock_ns()).encode_to_vec(),
                Encoding::APPLICATION_PROTOBUF.with_schema("spirit.v2.Estimate"),
            )
            .expect("other version");
    }
    feed(600, true, &none);
    wait_until(&ticks, "falls back on a stale estimate", |t| {
        t.0 == ALPHA_TELEOP && t.1 == "stale_estimate"
    });
    feed(300, true, &good);
    wait_until(&ticks, "recovers", |t| t.0 == ALPHA_ASSIST);

    // An estimate from the future (a clock 1 s ahead): refused.
    feed(300, true, &|now| Some(estimate(now + 1_000_000_000)));
    wait_until(&ticks, "refuses a future estimate", |t| {
        t.0 == ALPHA_TELEOP && t.1 == "future_estimate"
    });
    feed(300, true, &good);
    wait_until(&ticks, "recovers", |t| t.0 == ALPHA_ASSIST);

    // NaN poses from the haptic device: rejected at the edge; the device counts as lost and the
    // robot is braked with guidance off.
    feed(400, false, &good);
    wait_until(&ticks, "brakes without the operator", |t| {
        t.2 == Some("no fresh haptic state")
    });
    feed(300, true, &good);
    wait_until(&ticks, "recovers", |t| t.0 == ALPHA_ASSIST && t.2.is_none());

    // A dead sensor (no estimates at all): stale → teleop.
    feed(600, true, &none);
    wait_until(&ticks, "falls back when the sensor dies", |t| {
        t.1 == "stale_estimate"
    });
    feed(300, true, &good);
    wait_until(&ticks, "recovers", |t| t.0 == ALPHA_ASSIST);

    ctx.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    handle.join().expect("joins").expect("loop ran");
    // α only ever took its two values.
    assert!(
        ticks
            .lock()
            .expect("ticks")
            .iter()
            .all(|t| t.0 == ALPHA_ASSIST || t.0 == ALPHA_TELEOP)
    );
}
