//! The embedded demo over real zenoh sessions on loopback: every node its own session, the whole
//! loop closed through the network, an outside session joining through `--listen`.

use std::time::Duration;

use spirit_core::msg::v1;
use spirit_core::net::{NetArgs, Node, Topic};
use spirit_core::runtime::{
    BetaCalibration, DEMO_ROBOT, DemoSetup, LiveOptions, Scenario, ScenarioConfig,
    free_loopback_port, run_zenoh,
};
use spirit_core::twin::DigitalTwin;

#[test]
fn every_node_talks_over_zenoh_and_an_outside_session_can_watch() {
    let cal: BetaCalibration =
        serde_json::from_str(include_str!("../../assets/authority/beta.json"))
            .expect("calibration");
    let setup = DemoSetup::new(
        DigitalTwin::mockup().expect("twin"),
        cal.betas().expect("β"),
    )
    .expect("setup");
    let estimator = setup.estimator().expect("estimator");
    let port = free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let config = ScenarioConfig::new(Scenario::Nominal, 60_000_000_000, 0);
    let options = LiveOptions {
        listen: vec![endpoint.clone()],
        status_every_s: None,
        perception_threads: 1,
        realtime: false,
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
            let mut seen = None;
            for _ in 0..500 {
                std::thread::sleep(Duration::from_millis(10));
                if let Some((s, _)) = state.get() {
                    seen = Some((s.alpha, alive.names()));
                    break;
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
    assert_eq!(summary.transport, "zenoh");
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
        let n = summary.messages_published[&format!("spirit/demo/{key}")];
        assert!(n > 0, "{key}: {n}");
    }
    let perception = summary.perception.expect("perception figures");
    assert!(perception.frames > 100, "{perception:?}");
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
