//! The zenoh layer on loopback: two real sessions, multicast scouting off, every wait bounded.

use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Matrix6};
use spirit_core::msg::Topic;
use spirit_core::msg::convert::{EstimateFields, estimate_from_wire, estimate_to_wire};
use spirit_core::msg::v1;
use spirit_core::net::{NetArgs, Node};
use spirit_core::task_mode::TaskMode;
use zenoh::bytes::Encoding;

fn free_port() -> u16 {
    spirit_core::runtime::free_loopback_port().expect("a free port")
}

/// Polls `f` until it returns `Some` or `timeout` passes.
fn wait_for<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if let Some(v) = f() {
            return Some(v);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

fn pair(robot: &str) -> (Node, Node) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let a = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        robot,
        "perceive",
    )
    .expect("listener opens");
    let b =
        Node::open(&NetArgs::loopback(None, Some(endpoint)), robot, "authority").expect("connects");
    (a, b)
}

fn estimate(k: i64) -> v1::Estimate {
    estimate_to_wire(&EstimateFields {
        stamp_ns: k,
        frame_id: "partition/pick_cage",
        mode: TaskMode::PickCage,
        target_from_sensor: Isometry3::translation(0.1, 0.2, 0.3),
        covariance: Matrix6::identity() * 1e-4,
        method: "ransac+icp",
        latency_ns: 5,
        error: None,
    })
}

#[test]
fn estimates_arrive_decoded_and_bad_messages_are_counted_by_cause() {
    let (a, b) = pair("r1");
    let latest = b
        .latest::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("subscribes");
    let publisher = a
        .publisher::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("declares");
    // Publish until the link is up and one arrives (discovery takes a moment).
    let got = wait_for(Duration::from_secs(10), || {
        publisher.put(&estimate(42)).ok()?;
        latest.get()
    })
    .expect("an estimate arrives within 10 s");
    let input = estimate_from_wire(&got.0).expect("valid").input;
    assert_eq!((input.stamp_ns, input.mode), (42, TaskMode::PickCage));

    // Garbage with the right encoding, and a valid message with another schema.
    let schema = Encoding::APPLICATION_PROTOBUF.with_schema("spirit.v1.Estimate");
    a.put_raw(
        Topic::PerceptionEstimate,
        vec![0xff, 0xff, 0xff, 0xff, 0x0f],
        schema,
    )
    .expect("puts");
    a.put_raw(
        Topic::PerceptionEstimate,
        vec![],
        Encoding::APPLICATION_PROTOBUF.with_schema("spirit.v2.Estimate"),
    )
    .expect("puts");
    let stats = wait_for(Duration::from_secs(10), || {
        let s = latest.stats();
        (s.rejected >= 2).then_some(s)
    })
    .expect("both rejections are counted");
    assert!(
        stats.by_cause.keys().any(|c| c.contains("cannot decode")),
        "{:?}",
        stats.by_cause
    );
    assert!(
        stats
            .by_cause
            .keys()
            .any(|c| c.contains("spirit.v2.Estimate")),
        "{:?}",
        stats.by_cause
    );
    // The last good value survives the bad ones.
    assert_eq!(
        estimate_from_wire(&latest.get().expect("kept").0)
            .expect("valid")
            .input
            .stamp_ns,
        42
    );
}

#[test]
fn liveliness_shows_who_is_alive_and_who_left() {
    let (a, b) = pair("r2");
    let alive = b.alive_nodes().expect("subscribes");
    wait_for(Duration::from_secs(10), || {
        alive
            .names()
            .contains(&"perceive".to_string())
            .then_some(())
    })
    .expect("the other node shows up");
    assert!(
        alive.names().contains(&"authority".to_string()),
        "a node sees itself"
    );
    drop(a);
    wait_for(Duration::from_secs(10), || {
        (!alive.names().contains(&"perceive".to_string())).then_some(())
    })
    .expect("a closed node disappears");
}

#[test]
fn a_watcher_sees_every_robot_on_the_network_and_robots_that_go() {
    // Two robots' nodes on one loopback network and a watcher of a third name: it hears both
    // robots' liveliness (what a supervisor console lists), not only its own robot's.
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let r1 = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "r1",
        "sim",
    )
    .expect("listener opens");
    let r2 = Node::open(
        &NetArgs::loopback(None, Some(endpoint.clone())),
        "r2",
        "perceive",
    )
    .expect("connects");
    let watcher =
        Node::open(&NetArgs::loopback(None, Some(endpoint)), "demo", "console").expect("connects");
    let robots = watcher.alive_robots().expect("subscribes");
    let seen = wait_for(Duration::from_secs(10), || {
        let map = robots.snapshot();
        (map.contains_key("r1") && map.contains_key("r2")).then_some(map)
    })
    .expect("both robots show up");
    assert!(seen["r1"].contains("sim") && seen["r2"].contains("perceive"));
    assert!(
        seen["demo"].contains("console"),
        "the watcher's own robot too"
    );
    drop(r2);
    wait_for(Duration::from_secs(10), || {
        (!robots.snapshot().contains_key("r2")).then_some(())
    })
    .expect("a robot whose last node closed is gone");
    assert!(robots.snapshot().contains_key("r1"));
    drop(r1);
}

#[test]
fn two_robots_started_with_the_same_name_are_told_apart() {
    // Two processes both calling themselves r1's `authority` (two robots given one name): the
    // watcher hears one node name held by two sessions, and one again when a copy closes.
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let first = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "r1",
        "authority",
    )
    .expect("listener opens");
    let second = Node::open(
        &NetArgs::loopback(None, Some(endpoint.clone())),
        "r1",
        "authority",
    )
    .expect("connects");
    let own =
        Node::open(&NetArgs::loopback(None, Some(endpoint)), "r1", "console").expect("connects");
    let robots = own.alive_robots().expect("subscribes");
    let nodes = own.alive_nodes().expect("subscribes");
    let seen = wait_for(Duration::from_secs(10), || {
        let d = robots.same_name();
        (d.get("r1").and_then(|n| n.get("authority")) == Some(&2)
            && nodes.same_name().get("authority") == Some(&2))
        .then_some(d)
    })
    .expect("the same name twice is seen, by both kinds of watcher");
    assert_eq!(seen.len(), 1, "{seen:?}");
    assert_eq!(
        nodes.names(),
        vec!["authority".to_string(), "console".to_string()],
        "still one node name"
    );
    drop(second);
    wait_for(Duration::from_secs(10), || {
        (robots.same_name().is_empty() && nodes.same_name().is_empty()).then_some(())
    })
    .expect("one copy left: nothing to say");
    assert!(
        robots.snapshot()["r1"].contains("authority"),
        "the other stays"
    );
    drop(first);
}

#[test]
fn a_supervisor_hears_every_robots_authority_and_a_bad_one_is_named() {
    // Three robots on one network: two publish their α, one garbage; the watcher (another
    // robot's name, as a supervisor console) keeps each one's newest state.
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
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
    let r3 = Node::open(
        &NetArgs::loopback(None, Some(endpoint.clone())),
        "r3",
        "authority",
    )
    .expect("connects");
    let watcher =
        Node::open(&NetArgs::loopback(None, Some(endpoint)), "demo", "console").expect("connects");
    let fleet = watcher.robots_authority().expect("subscribes");
    let state = |alpha: f64, reason: &str| v1::AuthorityState {
        timestamp: Some(spirit_core::msg::convert::timestamp(
            spirit_core::net::wall_clock_ns(),
        )),
        alpha,
        source: v1::AuthoritySource::Failsafe as i32,
        reason: reason.into(),
        ..Default::default()
    };
    let p1 = r1
        .publisher::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("declares");
    let p2 = r2
        .publisher::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("declares");
    let seen = wait_for(Duration::from_secs(10), || {
        p1.put(&state(0.5, "below_threshold")).expect("put");
        p2.put(&state(1.0, "sensor_silent")).expect("put");
        r3.put_raw(
            Topic::AuthorityState,
            vec![0xff, 0xff],
            Encoding::APPLICATION_PROTOBUF.with_schema("spirit.v1.AuthorityState"),
        )
        .expect("put");
        let map = fleet.snapshot();
        (["r1", "r2", "r3"].iter().all(|r| map.contains_key(*r))).then_some(map)
    })
    .expect("every robot's state arrives");
    let r1_state = seen["r1"].state.as_ref().expect("r1 decodes");
    assert!((r1_state.alpha - 0.5).abs() < 1e-12 && r1_state.reason == "below_threshold");
    let r2_state = seen["r2"].state.as_ref().expect("r2 decodes");
    assert!(r2_state.is_teleop() && r2_state.reason == "sensor_silent");
    let bad = seen["r3"].state.as_ref().expect_err("garbage is refused");
    assert!(bad.contains("authority/state"), "{bad}");
    assert!(
        !seen.contains_key("demo"),
        "no state from the watcher's own robot was sent"
    );
}

#[test]
fn topics_follow_design_section_4() {
    assert_eq!(Topic::CmdPedal.key("r1"), "spirit/r1/cmd/pedal");
    assert!(Topic::CmdWrench.is_reliable() && Topic::AuthorityEvents.is_reliable());
    assert!(!Topic::SensorPoints.is_reliable() && !Topic::AuthorityState.is_reliable());
    let config = NetArgs::loopback(Some("tcp/127.0.0.1:7447".into()), None)
        .to_config()
        .expect("valid");
    assert!(format!("{config}").contains("7447"));
}

#[test]
fn a_late_sample_stamped_before_the_held_one_does_not_replace_it() {
    let (a, b) = pair("r-order");
    let latest = b
        .latest::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("subscribes");
    let publisher = a
        .publisher::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("declares");
    let stamp_of = |l: &spirit_core::net::Latest<v1::Estimate>| {
        l.get()
            .and_then(|(m, _)| estimate_from_wire(&m).ok())
            .map(|e| e.input.stamp_ns)
    };
    let now = spirit_core::net::wall_clock_ns();
    wait_for(Duration::from_secs(10), || {
        publisher.put(&estimate(now)).ok()?;
        stamp_of(&latest)
    })
    .expect("the link is up");
    // An older estimate delivered after the newer one: counted as rejected, the newer one kept.
    publisher.put(&estimate(now - 50_000_000)).expect("puts");
    let stats = wait_for(Duration::from_secs(10), || {
        let s = latest.stats();
        (s.rejected >= 1).then_some(s)
    })
    .expect("the late one is rejected");
    assert!(
        stats.by_cause.keys().any(|c| c.contains("stamped before")),
        "{:?}",
        stats.by_cause
    );
    assert_eq!(stamp_of(&latest), Some(now));
    // A newer one replaces it as before.
    publisher.put(&estimate(now + 1)).expect("puts");
    assert_eq!(
        wait_for(Duration::from_secs(10), || stamp_of(&latest)
            .filter(|&s| s == now + 1)),
        Some(now + 1)
    );
    // A value stamped far ahead of this clock (a broken clock) does not shut out real ones.
    publisher
        .put(&estimate(now + 3_600_000_000_000))
        .expect("puts");
    wait_for(Duration::from_secs(10), || {
        stamp_of(&latest).filter(|&s| s == now + 3_600_000_000_000)
    })
    .expect("the future one arrives");
    publisher.put(&estimate(now + 2)).expect("puts");
    assert_eq!(
        wait_for(Duration::from_secs(10), || stamp_of(&latest)
            .filter(|&s| s == now + 2)),
        Some(now + 2),
        "a real sample replaces one stamped an hour ahead"
    );
}

#[test]
fn the_ros_2_graphs_nodes_are_heard_from_their_tokens() {
    // A ROS node (rmw_zenoh's `NN` token) on one session, another in another domain, and a
    // watcher of domain 0: it lists the first by its fully qualified name, as `ros2 node list`.
    let (a, b) = pair("r-graph");
    let driver = a.ros2_node(0, "/spirit/arm", "driver").expect("ros node");
    let _elsewhere = a.ros2_node(7, "/", "other_domain").expect("ros node");
    let graph = b.ros2_graph_nodes(0).expect("subscribes");
    let seen = wait_for(Duration::from_secs(10), || {
        let names: Vec<String> = graph
            .snapshot()
            .iter()
            .map(spirit_core::ros2::key::AnnouncedNode::fully_qualified)
            .collect();
        names
            .contains(&"/spirit/arm/driver".to_string())
            .then_some(names)
    })
    .expect("the node is heard");
    assert_eq!(
        seen,
        vec!["/spirit/arm/driver".to_string()],
        "domain 0 only"
    );
    drop(driver);
    wait_for(Duration::from_secs(10), || {
        graph.snapshot().is_empty().then_some(())
    })
    .expect("a node that goes is gone");
}
