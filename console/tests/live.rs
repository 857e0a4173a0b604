//! The console on a real zenoh link to the embedded demo: an operator console and a supervisor
//! console both see the system; the operator's pedal reaches the authority node, the
//! supervisor's console refuses to publish; recording from the console writes a file the replay
//! reads.

mod support;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use spirit_console::model::{ConsoleModel, NodeState, TopicState};
use spirit_console::source::{DemoOptions, EmbeddedDemo, LiveLink, ReplayPlayer, Role, lock};
use spirit_core::authority::PedalRequest;
use spirit_core::net::{NetArgs, wall_clock_ns};
use spirit_core::runtime::demo_node_names;
use spirit_core::sim::Scenario;

fn wait_until(what: &str, timeout: Duration, mut ok: impl FnMut() -> bool) {
    let start = Instant::now();
    while !ok() {
        assert!(start.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn operator_and_supervisor_consoles_on_the_embedded_demo() {
    let beta =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/authority/beta.json");
    let demo =
        EmbeddedDemo::start(&DemoOptions::new(Scenario::Nominal, 120.0, 3, &beta)).expect("demo");
    let args = NetArgs::loopback(None, Some(demo.endpoint().to_string()));
    let model = || Arc::new(Mutex::new(ConsoleModel::new("demo", support::twin())));
    let (op_model, sup_model) = (model(), model());
    let mut operator =
        LiveLink::connect(&args, "demo", Role::Operator, Arc::clone(&op_model)).expect("operator");
    let supervisor = LiveLink::connect(&args, "demo", Role::Supervisor, Arc::clone(&sup_model))
        .expect("supervisor");
    let timeout = Duration::from_mins(1);
    for (name, m) in [("operator", &op_model), ("supervisor", &sup_model)] {
        wait_until(
            &format!("{name}: estimate, cloud and authority state"),
            timeout,
            || {
                let m = lock(m);
                m.scene.estimate.is_some() && m.scene.cloud.is_some() && m.scene.authority.is_some()
            },
        );
    }
    wait_until("all five nodes alive", timeout, || {
        let alive = operator.alive();
        ["sim", "sensor", "haptic", "perceive", "authority"]
            .iter()
            .all(|n| alive.contains(*n))
    });
    // The robots on the network as a supervisor hears them: this one, with its nodes.
    let robots = supervisor.robots();
    assert!(
        robots.get("demo").is_some_and(|n| n.contains("perceive")),
        "{robots:?}"
    );
    // And the robot's authority as the fleet strip shows it: heard, decoded, current.
    wait_until(
        "the demo's authority state in the fleet view",
        timeout,
        || {
            supervisor
                .fleet()
                .get("demo")
                .is_some_and(|a| a.state.is_ok() && wall_clock_ns() - a.received_ns < 1_000_000_000)
        },
    );
    // Link health from what the deployment declares (the demo's nodes): all up, and every topic
    // the demo publishes live by its own rhythm.
    {
        let mut m = lock(&op_model);
        m.link.deployment.nodes = demo_node_names(false)
            .iter()
            .map(|n| (*n).to_string())
            .collect();
        m.set_alive(operator.alive(), wall_clock_ns());
        let nodes = m.link.nodes();
        assert!(
            demo_node_names(false)
                .iter()
                .all(|n| nodes.get(n) == Some(&NodeState::Up)),
            "{nodes:?}"
        );
    }
    wait_until(
        "the demo's topics live by their own rhythm",
        timeout,
        || {
            let m = lock(&op_model);
            let now = wall_clock_ns();
            [
                "sensor/points",
                "robot/state",
                "perception/estimate",
                "authority/state",
            ]
            .iter()
            .all(|t| m.link.topic_state(t, now) == Some(TopicState::Live))
        },
    );

    let dir = std::env::temp_dir().join(format!("spirit-console-live-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("session.mcap");
    operator.start_recording("demo", &file).expect("recording");

    // The operator holds the pedal (teleop) for a while: the authority node says so.
    wait_until("authority source pedal", timeout, || {
        operator
            .publish_pedal(PedalRequest::ForceTeleop, true)
            .expect("operator may publish the pedal");
        let m = lock(&op_model);
        m.scene
            .authority
            .as_ref()
            .is_some_and(|a| a.is_teleop() && a.reason == "pedal_forced_teleop")
    });
    let refused = supervisor.publish_pedal(PedalRequest::ForceTeleop, true);
    assert!(refused.is_err(), "a supervisor console must not publish");
    operator
        .publish_pedal(PedalRequest::None, false)
        .expect("release");
    std::thread::sleep(Duration::from_millis(500));
    let stats = operator
        .stop_recording()
        .expect("stop")
        .expect("a recording was running");
    assert!(stats.messages > 100, "{stats:?}");
    let player = ReplayPlayer::open(&file).expect("the console's recording replays");
    assert_eq!(player.robot, "demo");
    assert!(player.len() as u64 >= stats.messages / 2);
    let _ = std::fs::remove_dir_all(&dir);

    drop(supervisor);
    drop(operator);
    let summary = demo.stop().expect("demo summary");
    assert_eq!(summary["scenario"], "nominal");
    assert!(summary["flicker_switches"].is_u64(), "{summary}");
}

#[test]
fn the_embedded_demo_runs_the_learned_perception_refined_by_icp() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let learned = |dir: &std::path::Path| DemoOptions {
        perception: spirit_core::runtime::PerceptionSource::learned(dir, true),
        ..DemoOptions::new(
            Scenario::Nominal,
            60.0,
            3,
            &root.join("assets/authority/beta.json"),
        )
    };
    let demo = EmbeddedDemo::start(&learned(&root.join("assets/models")))
        .expect("demo with the committed experts");
    let args = NetArgs::loopback(None, Some(demo.endpoint().to_string()));
    let model = Arc::new(Mutex::new(ConsoleModel::new("demo", support::twin())));
    let link =
        LiveLink::connect(&args, "demo", Role::Supervisor, Arc::clone(&model)).expect("link");
    wait_until("a refined learned estimate", Duration::from_mins(1), || {
        lock(&model)
            .scene
            .estimate
            .as_ref()
            .is_some_and(|e| e.method == "rt+icp+gp")
    });
    drop(link);
    let _ = demo.stop();
    // Experts that are not calibrated for the refinement are refused with the mode named.
    let dir = std::env::temp_dir().join(format!("spirit-console-icp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    for mode in spirit_core::twin::TaskMode::ALL {
        let name = format!("{mode}.safetensors");
        let mut expert =
            spirit_core::learned::model_dir::read_expert(&root.join("assets/models"), mode)
                .expect("committed expert");
        expert.icp = None;
        std::fs::write(
            dir.join(&name),
            spirit_core::learned::model_file::encode(&expert).expect("encode"),
        )
        .expect("write");
    }
    let refused = EmbeddedDemo::start(&learned(&dir));
    let e = refused.err().expect("refused");
    assert!(
        e.contains("ICP-refined") || e.contains("ICP-refinement"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_supervisor_switches_robots_in_place_and_an_operator_stays_on_its_own() {
    use egui_kittest::Harness;
    use egui_kittest::kittest::Queryable;
    use spirit_console::app::{ConsoleApp, Feed};
    use spirit_console::command::Command;
    use spirit_core::authority::PedalConfig;
    use spirit_core::msg::Topic;
    use spirit_core::msg::v1;
    use spirit_core::net::Node;

    // Two robots' authority nodes on one real zenoh network, each with its own α; a supervisor
    // console and an operator console of r1 connect to it.
    let endpoint = format!(
        "tcp/127.0.0.1:{}",
        spirit_core::runtime::free_loopback_port().expect("a free port")
    );
    let r1 = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "r1",
        "authority",
    )
    .expect("listener opens");
    let r2 = Node::open(
        &NetArgs::loopback(None, Some(endpoint.clone())),
        "r2",
        "authority",
    )
    .expect("connects");
    let p1 = r1
        .publisher::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("declares");
    let p2 = r2
        .publisher::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("declares");
    let state = |alpha: f64, source: v1::AuthoritySource, reason: &str| v1::AuthorityState {
        timestamp: Some(spirit_core::msg::convert::timestamp(wall_clock_ns())),
        alpha,
        source: source as i32,
        reason: reason.into(),
        ..Default::default()
    };
    let publish = || {
        p1.put(&state(
            0.5,
            v1::AuthoritySource::Uncertainty,
            "below_threshold",
        ))
        .expect("put");
        p2.put(&state(1.0, v1::AuthoritySource::Failsafe, "sensor_silent"))
            .expect("put");
    };
    let console = |role: Role| {
        let model = Arc::new(Mutex::new(ConsoleModel::new("r1", support::twin())));
        let args = NetArgs::loopback(None, Some(endpoint.clone()));
        let link = LiveLink::connect(&args, "r1", role, Arc::clone(&model)).expect("console");
        let app = ConsoleApp::new(
            model,
            Feed::Live { link, demo: None },
            role,
            None,
            PedalConfig::default(),
        );
        Harness::builder()
            .with_size([1600.0, 900.0])
            .build_ui_state(
                |ui, app: &mut ConsoleApp| {
                    app.logic(ui.ctx());
                    app.show(ui);
                },
                app,
            )
    };
    let mut sup = console(Role::Supervisor);
    let mut op = console(Role::Operator);
    let r2_model = |h: &Harness<'static, ConsoleApp>| match &h.state().feed {
        Feed::Live { link, .. } => link.model_of("r2"),
        _ => None,
    };
    // The supervisor's link starts watching r2 once it hears of it, and r2's α fills r2's model
    // while r1 is the robot shown.
    wait_until(
        "the supervisor watching r2, with its α",
        Duration::from_secs(20),
        || {
            publish();
            sup.step();
            op.step();
            std::thread::sleep(Duration::from_millis(30));
            r2_model(&sup).is_some_and(|m| lock(&m).scene.authority.is_some())
                && lock(&sup.state().model).scene.authority.is_some()
        },
    );
    assert!(
        r2_model(&op).is_none(),
        "an operator's link watches its own robot only"
    );
    sup.step();
    assert_eq!(lock(&sup.state().model).robot, "r1");
    assert!(sup.query_by_label("below_threshold").is_some());
    assert!(sup.query_by_label("sensor_silent").is_none());
    // One click on r2 in the strip: the frame after it shows r2 — its name, its α 1 and why.
    sup.get_by_label_contains("r2 (").click();
    sup.step(); // the click's frame: the strip asks for r2
    sup.step(); // the next frame shows it
    {
        let m = lock(&sup.state().model);
        assert_eq!(m.robot, "r2");
        let a = m
            .scene
            .authority
            .as_ref()
            .expect("r2's authority already held");
        assert!(a.is_teleop() && a.reason == "sensor_silent", "{a:?}");
    }
    assert!(
        sup.query_by_label("robot r2").is_some(),
        "the header names r2"
    );
    assert!(
        sup.query_by_label("sensor_silent").is_some(),
        "the authority panel gives r2's reason"
    );
    // And back to r1, whose model kept going meanwhile.
    sup.get_by_label_contains("r1 (").click();
    sup.step();
    sup.step();
    assert_eq!(lock(&sup.state().model).robot, "r1");

    // The operator's strip lists r2 as a label; asking to show it is refused, and said.
    wait_until(
        "the operator hearing of r2",
        Duration::from_secs(20),
        || {
            publish();
            op.step();
            std::thread::sleep(Duration::from_millis(30));
            op.query_by_label_contains("r2 (").is_some()
        },
    );
    op.state_mut()
        .push_command(Command::WatchRobot("r2".into()));
    op.step();
    let m = lock(&op.state().model);
    assert_eq!(m.robot, "r1");
    assert!(
        m.events
            .filtered(&spirit_console::model::EventKind::ALL, "refused")
            .any(|e| e.text.contains("stays on robot r1")),
        "the refusal is an event"
    );
}
