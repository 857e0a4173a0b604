//! The embedded demo over real zenoh sessions on loopback: every node its own session, the whole
//! loop closed through the network, an outside session joining through `--listen`.

use std::time::Duration;

use spirit_core::authority::AuthorityRule;
use spirit_core::eval::BetaCalibration;
use spirit_core::msg::Topic;
use spirit_core::msg::v1;
use spirit_core::net::{NetArgs, Node};
use spirit_core::runtime::{DEMO_ROBOT, DemoSetup, LiveOptions, free_loopback_port, run_zenoh};
use spirit_core::sim::{Scenario, ScenarioConfig};
use spirit_core::twin::DigitalTwin;

/// The demos here run one at a time: each needs the machine's two cores for its real-time loops.
static ONE_DEMO_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn calibrated_setup() -> DemoSetup {
    let cal: BetaCalibration =
        serde_json::from_str(include_str!("../../assets/authority/beta.json"))
            .expect("calibration");
    let mut setup = DemoSetup::new(
        DigitalTwin::mockup().expect("twin"),
        cal.betas().expect("β"),
    )
    .expect("setup");
    // These runs assert that no switch goes unexplained. A debug build on a 2-core CI machine
    // shows a sensor frame 20 ms late about once a minute (twice in CI, 2026-12-23: a false
    // `sensor_silent` at 0.5 s and at 9.7 s), so the watchdog gets 40 ms here; the 20 ms default
    // is measured in release (BENCHMARKS.md, issue #19).
    setup.control.authority.frame_tolerance_ns = Some(40_000_000);
    setup
}

#[test]
fn every_node_talks_over_zenoh_and_an_outside_session_can_watch() {
    let _one = ONE_DEMO_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let setup = calibrated_setup();
    // This test is about the network, not the rule: in a debug build perception runs close to
    // the staleness limit, where the smooth rule's dwell rarely completes and guidance (and so
    // `authority/events`) may never come; the paper's rule switches on every fresh estimate.
    let mut setup = setup;
    setup.control.authority.rule = AuthorityRule::Paper;
    let estimator = setup.estimator().expect("estimator");
    let port = free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let config = ScenarioConfig::new(Scenario::Nominal, 60_000_000_000, 0);
    let recording = std::env::temp_dir().join(format!("spirit-demo-{}.mcap", std::process::id()));
    let options = LiveOptions {
        listen: vec![endpoint.clone()],
        status_every_s: None,
        perception_threads: 1,
        realtime: false,
        wake: spirit_core::runtime::LoopWake::default(),
        record: Some(recording.clone()),
        repeat: false,
        stop: None,
        ros2: None,
    };
    let watcher = std::thread::Builder::new()
        .name("outside-session".into())
        .spawn(move || {
            // A supervisor-like session joins through the demo's --listen endpoint.
            std::thread::sleep(Duration::from_millis(1500));
            let node = Node::open(
                &NetArgs::loopback(None, Some(endpoint)),
                DEMO_ROBOT,
                "watcher",
            )
            .expect("outside session connects");
            let state = node
                .latest::<v1::AuthorityState>(Topic::AuthorityState)
                .expect("subscribe");
            let alive = node.alive_nodes().expect("liveliness");
            // Liveliness tokens arrive independently of the data: wait (bounded) until every
            // node's token is seen, not only until the first authority state (a race that
            // once reported `perceive` missing).
            let expected = ["sim", "sensor", "haptic", "perceive", "authority"];
            let mut seen = None;
            for _ in 0..500 {
                std::thread::sleep(Duration::from_millis(10));
                if let Some((s, _)) = state.get() {
                    let names = alive.names();
                    let all = expected.iter().all(|n| names.iter().any(|m| m == n));
                    seen = Some((s.alpha, names));
                    if all {
                        break;
                    }
                }
            }
            seen
        })
        .expect("thread");
    let summary = run_zenoh(&setup, &config, Box::new(estimator), &options).expect("demo runs");
    assert!(summary.all_tasks_done, "{:#?}", summary.tasks);
    assert_eq!(
        summary.false_teleop_switches, 0,
        "{:#?}",
        summary.false_teleop_details
    );
    assert_eq!(summary.run.transport, "zenoh");
    // Issue #15: stale-estimate switches count as "explained", so the assertion above cannot
    // see perception overrunning its period. On loopback they must stay rare even on a loaded
    // 2-core CI machine (the window-starved console of issue #14 made 138 a minute).
    assert!(
        summary.stale_estimate_failsafes <= 12,
        "{} stale-estimate fail-safes in 60 s: perception overruns its period ({:?})",
        summary.stale_estimate_failsafes,
        summary.run.perception
    );
    for key in [
        "robot/state",
        "haptic/state",
        "sensor/points",
        "perception/estimate",
        "authority/state",
        "authority/events",
        "cmd/wrench",
        "haptic/feedback",
    ] {
        let n = summary.run.messages_published[&format!("spirit/demo/{key}")];
        assert!(n > 0, "{key}: {n}");
    }
    let perception = summary.run.perception.expect("perception figures");
    assert!(perception.frames > 100, "{perception:?}");
    // The recording holds every published topic with its schema, readable by the mcap crate.
    let stats = summary.run.recording.as_ref().expect("recording stats");
    assert_eq!(stats.dropped_queue_full, 0);
    assert!(stats.skipped_unknown_schema.is_empty(), "{stats:?}");
    let bytes = std::fs::read(&recording).expect("recording exists");
    let mut per_topic = std::collections::BTreeMap::<String, u64>::new();
    for message in mcap::MessageStream::new(&bytes).expect("valid MCAP") {
        let message = message.expect("intact message");
        let schema = message.channel.schema.as_ref().expect("schema");
        assert_eq!(schema.encoding, "protobuf");
        *per_topic.entry(message.channel.topic.clone()).or_insert(0) += 1;
    }
    for key in [
        "sensor/points",
        "perception/estimate",
        "authority/state",
        "cmd/wrench",
    ] {
        let recorded = per_topic[&format!("spirit/demo/{key}")];
        let published = summary.run.messages_published[&format!("spirit/demo/{key}")];
        // Latest-wins topics may drop under load; events and commands may not, and clouds at
        // 10 Hz should not.
        assert!(
            recorded * 10 >= published * 9,
            "{key}: recorded {recorded} of {published}"
        );
    }
    assert_eq!(
        per_topic["spirit/demo/authority/events"],
        summary.run.messages_published["spirit/demo/authority/events"]
    );
    assert_eq!(stats.messages, per_topic.values().sum::<u64>());
    let _ = std::fs::remove_file(&recording);
    let (alpha, alive) = watcher
        .join()
        .expect("watcher")
        .expect("authority state seen outside");
    assert!(
        [0.5, 1.0].iter().any(|a| (alpha - a).abs() < 1e-12),
        "{alpha}"
    );
    for node in ["sim", "sensor", "haptic", "perceive", "authority"] {
        assert!(
            alive.iter().any(|n| n == node),
            "{node} not alive in {alive:?}"
        );
    }
}

/// Issue #17, "a ROS robot in simulation": the simulator publishes only what a ROS 2 robot would
/// (PointCloud2, /tf, joint states, task mode on rmw_zenoh keys) and obeys spirit's
/// WrenchStamped; the link turns those into spirit's topics and the four tasks complete from
/// them, with no false switch.
#[test]
fn the_demo_runs_from_a_simulated_ros_robot() {
    use spirit_core::ros2::link::Ros2Config;
    let _one = ONE_DEMO_AT_A_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let mut setup = calibrated_setup();
    setup.control.authority.rule = AuthorityRule::Paper;
    let estimator = setup.estimator().expect("estimator");
    let config = ScenarioConfig::new(Scenario::Nominal, 60_000_000_000, 0);
    let options = LiveOptions {
        ros2: Some(Ros2Config::simulated_robot()),
        ..LiveOptions::default()
    };
    let summary = run_zenoh(&setup, &config, Box::new(estimator), &options).expect("demo runs");
    assert!(summary.all_tasks_done, "{:#?}", summary.tasks);
    assert_eq!(
        summary.false_teleop_switches, 0,
        "{:#?}",
        summary.false_teleop_details
    );
    assert_eq!(summary.run.transport, "zenoh+ros2");
    let ros = summary.run.ros2.as_ref().expect("the link's counts");
    // The robot reached spirit only through ROS: the simulator published no native state or
    // cloud, the link made them from /tf and PointCloud2.
    for key in ["robot/state", "sensor/points"] {
        let native = summary
            .run
            .messages_published
            .get(&format!("spirit/demo/{key}"))
            .copied()
            .unwrap_or(0);
        assert_eq!(native, 0, "{key} published natively");
    }
    assert!(ros.received["/tf"] > 5_000, "{ros:?}");
    assert!(ros.ingested["robot/state"] > 5_000, "{ros:?}");
    assert!(ros.ingested["sensor/points"] > 100, "{ros:?}");
    assert!(ros.published["/spirit/cmd_wrench"] > 5_000, "{ros:?}");
    // A cloud may outrun its TF on a loaded machine and wait; refusals stay rare.
    let refused: u64 = ros.ros_refused.values().sum();
    assert!(refused <= 3, "{ros:?}");
    let perception = summary.run.perception.expect("perception figures");
    assert!(perception.frames > 100, "{perception:?}");
}
