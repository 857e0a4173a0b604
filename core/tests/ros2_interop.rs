//! spirit's ROS 2 wire format checked by code spirit did not write (issue #17): Python's
//! `rosbags` (ROS 2 type store, RIHS01, CDR) and `eclipse-zenoh`, in a venv this test makes from
//! `scripts/interop/requirements-ros2.txt` (pip reaches PyPI in CI). A real Jazzy/Kilted robot is
//! out of reach here; README lists the manual check.
//!
//! - Rust → Python: spirit publishes a PoseWithCovarianceStamped and a PointCloud2 on rmw_zenoh
//!   keys; rosbags' RIHS01 must be the key's hash, the attachment must unpack, rosbags must
//!   decode the values spirit sent (and re-encode the same bytes), and `@ros2_lv/**` must hold
//!   spirit's node and publisher tokens.
//! - Python → Rust: rosbags serialises a twin view as a padded float64 PointCloud2 with NaN
//!   pixels, and world → base_link (/tf) and base_link → camera_link (/tf_static); spirit decodes
//!   them, resolves world_from_sensor at the cloud's stamp and registers the cloud; the same
//!   robot (plus task mode, valve joint, haptic pose and Joy pedal) drives spirit's own topics
//!   through `spirit ros2`'s link.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion};
use spirit_core::eval::BetaCalibration;
use spirit_core::eval::registration::{SUCCESS_ROTATION_DEG, SUCCESS_TRANSLATION_M};
use spirit_core::lie::{rotation_angle_between, translation_between};
use spirit_core::net::{NetArgs, Node, wall_clock_ns};
use spirit_core::perception::PoseEstimator;
use spirit_core::ros2::key::Qos;
use spirit_core::ros2::msgs::{
    self, Header, POINT_CLOUD2, POSE_WITH_COVARIANCE_STAMPED, PoseWithCovarianceStamped, TF_MESSAGE,
};
use spirit_core::ros2::tf::TfBuffer;
use spirit_core::runtime::{DemoSetup, free_loopback_port};
use spirit_core::sim::key_views;
use spirit_core::task_mode::TaskMode;
use spirit_core::twin::DigitalTwin;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The venv with rosbags and eclipse-zenoh, made once per target folder (once per process: the
/// tests run in parallel and must not build it side by side).
fn python() -> PathBuf {
    static PYTHON: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    PYTHON.get_or_init(make_venv).clone()
}

fn make_venv() -> PathBuf {
    let venv = root().join("target/ros2-interop-venv");
    let python = venv.join("bin/python");
    let requirements = root().join("scripts/interop/requirements-ros2.txt");
    let marker = venv.join("installed.txt");
    let wanted = std::fs::read_to_string(&requirements).expect("requirements");
    if std::fs::read_to_string(&marker).ok().as_deref() != Some(wanted.as_str()) {
        let status = Command::new("python3")
            .args(["-m", "venv"])
            .arg(&venv)
            .status()
            .expect("python3 is installed (3.10+)");
        assert!(status.success(), "python3 -m venv {}", venv.display());
        let status = Command::new(&python)
            .args(["-m", "pip", "install", "--quiet", "-r"])
            .arg(&requirements)
            .status()
            .expect("pip runs");
        assert!(
            status.success(),
            "pip install -r {}",
            requirements.display()
        );
        std::fs::write(&marker, wanted).expect("marker");
    }
    python
}

fn script() -> PathBuf {
    root().join("scripts/interop/ros2_check.py")
}

/// Runs `ros2_check.py` with `args` in the venv.
fn run_checker(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(python())
        .arg(script())
        .args(args)
        .output()
        .expect("python runs")
}

/// The JSON report on the checker's last stdout line, the run having succeeded (`context` is
/// shown if it did not).
fn json_report(out: &std::process::Output, context: &str) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}\n{context}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(text.lines().last().unwrap_or("{}")).expect("the checker's JSON")
}

fn setup() -> DemoSetup {
    let cal: BetaCalibration =
        serde_json::from_str(include_str!("../../assets/authority/beta.json")).expect("beta");
    DemoSetup::new(
        DigitalTwin::mockup().expect("twin"),
        cal.betas().expect("betas"),
    )
    .expect("setup")
}

fn xyz_qxyzw(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

#[test]
fn rosbags_and_python_zenoh_read_what_spirit_publishes() {
    python(); // the venv first, before any session waits on the checker
    let port = free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let node = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "demo",
        "ros2",
    )
    .expect("node");
    let ros = node.ros2_node(0, "/", "spirit_test").expect("ros node");
    let estimate_pub = ros
        .publisher(
            "/spirit/estimate",
            POSE_WITH_COVARIANCE_STAMPED,
            Qos::DEFAULT,
        )
        .expect("publisher");
    let cloud_pub = ros
        .publisher("/spirit/points", POINT_CLOUD2, Qos::SENSOR_DATA)
        .expect("publisher");

    // An asymmetric Σ, so a transposed or column-major matrix would not pass.
    let covariance =
        Matrix6::from_fn(|i, j| (10 * i + j) as f64 * 1e-4 + if i == j { 1.0 } else { 0.0 });
    let pose = Isometry3::from_parts(
        Translation3::new(0.5, -1.25, 2.0),
        UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
    );
    let stamp_ns = 1_766_000_000_123_456_789;
    let estimate = PoseWithCovarianceStamped {
        header: Header {
            stamp_ns,
            frame_id: "grasp_valve".into(),
        },
        pose,
        covariance,
    };
    let points: Vec<nalgebra::Point3<f64>> = (0..500)
        .map(|i| {
            let f = f64::from(i);
            nalgebra::Point3::new(f * 0.01, (f * 0.37).sin(), 1.0 + f * 1e-3)
        })
        .collect();
    let cloud_header = Header {
        stamp_ns,
        frame_id: "camera_link".into(),
    };
    let expected = serde_json::json!({
        "node": "spirit_test",
        "topics": [
            {
                "topic": "/spirit/estimate",
                "type": POSE_WITH_COVARIANCE_STAMPED,
                "values": {
                    "frame_id": "grasp_valve",
                    "stamp_ns": stamp_ns,
                    "pose_xyz_qxyzw": xyz_qxyzw(&pose),
                    "covariance_row_major": (0..36).map(|k| covariance[(k / 6, k % 6)]).collect::<Vec<_>>(),
                }
            },
            {
                "topic": "/spirit/points",
                "type": POINT_CLOUD2,
                "values": {
                    "frame_id": "camera_link",
                    "points": points.iter().map(|p| [p.x, p.y, p.z].map(|v| f64::from(v as f32))).collect::<Vec<_>>(),
                }
            }
        ]
    });
    let dir = std::env::temp_dir().join(format!("spirit-ros2-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let expected_path = dir.join("expected.json");
    std::fs::write(&expected_path, expected.to_string()).expect("expected");

    let stop = Arc::new(AtomicBool::new(false));
    let publisher = {
        let stop = Arc::clone(&stop);
        let (estimate_bytes, cloud_bytes) = (
            estimate.encode(),
            msgs::encode_point_cloud2(&cloud_header, &points),
        );
        std::thread::Builder::new()
            .name("ros2 publisher".into())
            .spawn(move || {
                while !stop.load(Ordering::Relaxed) {
                    estimate_pub.put(estimate_bytes.clone()).expect("put");
                    cloud_pub.put(cloud_bytes.clone()).expect("put");
                    std::thread::sleep(Duration::from_millis(50));
                }
            })
            .expect("thread")
    };
    let out = run_checker(&[
        "listen".as_ref(),
        endpoint.as_ref(),
        expected_path.as_os_str(),
    ]);
    stop.store(true, Ordering::Relaxed);
    publisher.join().expect("publisher");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!("{text}");
    assert!(
        out.status.success(),
        "the Python ROS 2 checks failed:\n{text}"
    );
    assert!(
        text.contains("ok /spirit/estimate") && text.contains("ok /spirit/points"),
        "{text}"
    );
}

/// Kills the child when the test ends, however it ends.
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn a_ros_robots_cloud_and_tf_from_rosbags_register_in_spirit() {
    let python = python(); // the venv first, before any session waits on the checker
    let setup = setup();
    let mode = TaskMode::GraspValve;
    let world_from_sensor = key_views(&setup.twin).expect("key views")[mode.index()];
    let cloud = setup
        .camera
        .capture(&setup.bvh, &world_from_sensor, 7)
        .expect("view");
    // The robot's TF: world → base_link moves, base_link → camera_link is static.
    let base_from_camera = Isometry3::from_parts(
        Translation3::new(0.1, 0.0, 0.3),
        UnitQuaternion::from_euler_angles(0.0, 0.2, 0.0),
    );
    let world_from_base = world_from_sensor * base_from_camera.inverse();
    let stamp_ns = wall_clock_ns();
    let scene = serde_json::json!({
        "points": cloud.points().iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
        "stamp_ns": stamp_ns,
        "world_from_base": xyz_qxyzw(&world_from_base),
        "base_from_camera": xyz_qxyzw(&base_from_camera),
    });
    let dir = std::env::temp_dir().join(format!("spirit-ros2-in-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let scene_path = dir.join("scene.json");
    std::fs::write(&scene_path, scene.to_string()).expect("scene");

    let port = free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let node = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "demo",
        "ros2",
    )
    .expect("node");
    let ros = node
        .ros2_node(0, "/", "spirit_perception")
        .expect("ros node");
    let clouds: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
    let tf = Arc::new(Mutex::new(TfBuffer::new(100_000_000)));
    let refused: Arc<Mutex<Vec<String>>> = Arc::default();
    let _cloud_sub = {
        let (clouds, refused) = (Arc::clone(&clouds), Arc::clone(&refused));
        ros.subscriber(
            "/camera/depth/points",
            POINT_CLOUD2,
            Qos::SENSOR_DATA,
            move |s| match s.attachment {
                Ok(_) => clouds.lock().expect("lock").push(s.payload),
                Err(e) => refused.lock().expect("lock").push(e.to_string()),
            },
        )
        .expect("subscriber")
    };
    let subs: Vec<_> =
        [("/tf", false), ("/tf_static", true)]
            .into_iter()
            .map(|(topic, is_static)| {
                let (tf, refused) = (Arc::clone(&tf), Arc::clone(&refused));
                ros.subscriber(topic, TF_MESSAGE, Qos::DEFAULT, move |s| {
                    match msgs::decode_tf_message(&s.payload) {
                        Ok(t) => tf.lock().expect("lock").insert(&t, is_static),
                        Err(e) => refused.lock().expect("lock").push(e.to_string()),
                    }
                })
                .expect("subscriber")
            })
            .collect();
    let _robot = Child(
        Command::new(&python)
            .arg(script())
            .args(["publish", endpoint.as_str()])
            .arg(&scene_path)
            .stdout(Stdio::null())
            .spawn()
            .expect("python runs"),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let (payload, resolved) = loop {
        let payload = clouds.lock().expect("lock").first().cloned();
        let resolved = tf
            .lock()
            .expect("lock")
            .lookup("world", "camera_link", stamp_ns);
        if let (Some(p), Ok(r)) = (payload, &resolved) {
            break (p, *r);
        }
        assert!(
            Instant::now() < deadline,
            "no cloud and TF from the ROS robot in 30 s (TF: {resolved:?}; refused: {:?})",
            refused.lock().expect("lock")
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    drop(subs);
    assert!(
        refused.lock().expect("lock").is_empty(),
        "{:?}",
        refused.lock().expect("lock")
    );
    let (received, counts) = msgs::decode_point_cloud2(&payload).expect("PointCloud2 decodes");
    let sent = cloud.len() / 2 * 2;
    assert_eq!(counts.points, sent, "every pixel of both rows read");
    assert_eq!(
        counts.non_finite, 2,
        "the two NaN pixels dropped and counted"
    );
    assert_eq!(received.len(), sent - 2);
    assert_eq!(received.frame_id(), "camera_link");
    assert_eq!(received.stamp_ns(), stamp_ns);
    // float64 on the wire: the points are the ones rendered, exactly (pixel 0 was NaN).
    assert_eq!(received.points().first(), cloud.points().get(1));
    assert!(
        translation_between(&resolved, &world_from_sensor) < 1e-9
            && rotation_angle_between(&resolved, &world_from_sensor) < 1e-9,
        "TF chain resolved to {resolved:?}, expected {world_from_sensor:?}"
    );
    let mut estimator = setup.estimator().expect("estimator");
    let estimate = estimator.estimate(mode, &received).expect("registers");
    let truth = setup.world_from_partition[mode.index()].inverse() * resolved;
    let (dt, dr) = (
        translation_between(&estimate.partition_from_sensor, &truth),
        rotation_angle_between(&estimate.partition_from_sensor, &truth).to_degrees(),
    );
    assert!(
        dt < SUCCESS_TRANSLATION_M && dr < SUCCESS_ROTATION_DEG,
        "registration of the ROS cloud off by {dt} m, {dr}°"
    );
}

/// Every type spirit speaks has rosbags' RIHS01 (subscriptions match any hash, so only this
/// checks the hashes of types spirit only reads or only its simulated robot sends).
#[test]
fn every_type_hash_is_rosbags() {
    use spirit_core::ros2::type_hash::{MESSAGE_DEFINITIONS, rihs01};
    let names: Vec<&str> = MESSAGE_DEFINITIONS.iter().map(|(n, _)| *n).collect();
    let args: Vec<&std::ffi::OsStr> = std::iter::once("hashes")
        .chain(names.iter().copied())
        .map(std::ffi::OsStr::new)
        .collect();
    let theirs = json_report(&run_checker(&args), "hashes");
    for name in names {
        assert_eq!(
            serde_json::json!(rihs01(name).expect("hash")),
            theirs[name],
            "{name}"
        );
    }
}

/// A ROS robot (rosbags' bytes from Python, with rmw_zenoh's attachments and tokens) drives
/// spirit's own topics through the link of `config/ros2/example.toml`: its PointCloud2 becomes
/// `sensor/points`, TF + task mode + valve joint become `robot/state`, the haptic PoseStamped
/// `haptic/state`, the Joy pedal `cmd/pedal` — read back by a spirit node as perception and the
/// authority would. A sample without an attachment is a counted refusal.
#[test]
fn a_ros_robot_drives_spirits_topics_through_the_link() {
    use spirit_core::authority::PedalRequest;
    use spirit_core::msg::Topic;
    use spirit_core::msg::cloud::cloud_from_foxglove;
    use spirit_core::msg::convert::{
        haptic_state_from_wire, pedal_from_wire, robot_state_from_wire,
    };
    use spirit_core::msg::v1;
    use spirit_core::ros2::link::Ros2Config;
    use spirit_core::runtime::Ros2Link;

    let python = python();
    let setup = setup();
    let world_from_sensor = key_views(&setup.twin).expect("key views")[TaskMode::TurnValve.index()];
    let cloud = setup
        .camera
        .capture(&setup.bvh, &world_from_sensor, 3)
        .expect("view");
    let base_from_camera = Isometry3::translation(0.0, 0.1, 0.4);
    let world_from_base = world_from_sensor * base_from_camera.inverse();
    let base_from_tool = Isometry3::from_parts(
        Translation3::new(0.4, -0.1, -1.2),
        UnitQuaternion::from_euler_angles(0.1, 0.0, 0.5),
    );
    let world_from_hand = Isometry3::translation(0.5, 0.2, 1.1);
    let stamp_ns = wall_clock_ns();
    let scene = serde_json::json!({
        "points": cloud.points().iter().map(|p| [p.x, p.y, p.z]).collect::<Vec<_>>(),
        "stamp_ns": stamp_ns,
        "world_from_base": xyz_qxyzw(&world_from_base),
        "base_from_camera": xyz_qxyzw(&base_from_camera),
        "base_from_tool": xyz_qxyzw(&base_from_tool),
        "world_from_hand": xyz_qxyzw(&world_from_hand),
        "valve_angle": 0.3,
        "mode": "turn_valve",
    });
    let dir = std::env::temp_dir().join(format!("spirit-ros2-ingest-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let scene_path = dir.join("scene.json");
    std::fs::write(&scene_path, scene.to_string()).expect("scene");

    let config: Ros2Config =
        toml::from_str(include_str!("../../config/ros2/example.toml")).expect("example config");
    let port = free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let link_node = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "demo",
        "ros2",
    )
    .expect("node");
    let link = Ros2Link::start(&link_node, &config).expect("link");
    let mut args = NetArgs::loopback(None, None);
    args.connect = vec![endpoint.clone()];
    let reader = Node::open(&args, "demo", "authority").expect("reader");
    let points = reader
        .latest::<foxglove::messages::PointCloud>(Topic::SensorPoints)
        .expect("sub");
    let robot = reader
        .latest::<v1::RobotState>(Topic::RobotState)
        .expect("sub");
    let hand = reader
        .latest::<v1::HapticState>(Topic::HapticState)
        .expect("sub");
    let pedal = reader.latest::<v1::Pedal>(Topic::CmdPedal).expect("sub");
    let _robot_process = Child(
        Command::new(&python)
            .arg(script())
            .args(["publish", endpoint.as_str()])
            .arg(&scene_path)
            .stdout(Stdio::null())
            .spawn()
            .expect("python runs"),
    );
    let deadline = Instant::now() + Duration::from_secs(30);
    let pressed = |p: &Option<(v1::Pedal, i64)>| {
        p.as_ref()
            .and_then(|(m, _)| pedal_from_wire(m).ok())
            .is_some_and(|(_, r)| r == PedalRequest::ForceTeleop)
    };
    loop {
        let state = robot
            .get()
            .and_then(|(m, _)| robot_state_from_wire(&m).ok());
        if points.get().is_some()
            && state.is_some_and(|s| {
                s.stamp_ns >= stamp_ns + 50_000_000
                    && s.mode == Some(TaskMode::TurnValve)
                    && s.valve_angle_rad.to_bits() == 0.3_f64.to_bits()
            })
            && hand.get().is_some()
            && pressed(&pedal.get())
            && link
                .stats()
                .ros_refused
                .contains_key("joint_states: attachment")
        {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the robot's topics did not all arrive in 30 s: {:?}",
            link.stats()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let stats = link.stop();
    // The cloud: every finite pixel, in the sensor frame, at the capture stamp.
    let (m, _) = points.get().expect("cloud");
    let ingested = cloud_from_foxglove(&m).expect("spirit cloud");
    assert_eq!(ingested.frame_id(), "camera_link");
    assert_eq!(ingested.stamp_ns(), stamp_ns);
    let sent = cloud.len() / 2 * 2;
    assert_eq!(ingested.len(), sent - 2, "{stats:?}");
    assert!(
        stats.non_finite_points >= 2,
        "the NaN pixels counted: {stats:?}"
    );
    // The robot: the TF chain at its newest stamp (the Python robot's /tf streams on), the mode
    // and the valve from their topics.
    let (m, _) = robot.get().expect("robot");
    let state = robot_state_from_wire(&m).expect("robot state");
    assert_eq!(state.mode, Some(TaskMode::TurnValve));
    // float64 on the wire: the angle sent, bit for bit.
    assert_eq!(state.valve_angle_rad.to_bits(), 0.3_f64.to_bits());
    let world_from_tool = world_from_base * base_from_tool;
    assert!(
        translation_between(&state.world_from_tool, &world_from_tool) < 1e-9
            && rotation_angle_between(&state.world_from_tool, &world_from_tool) < 1e-9,
        "{:?} vs {world_from_tool:?}",
        state.world_from_tool
    );
    assert!(
        translation_between(&state.world_from_sensor, &world_from_sensor) < 1e-9
            && rotation_angle_between(&state.world_from_sensor, &world_from_sensor) < 1e-9
    );
    let (m, _) = hand.get().expect("hand");
    let h = haptic_state_from_wire(&m).expect("haptic state");
    assert!(translation_between(&h.world_from_hand, &world_from_hand) < 1e-12);
    assert!(pressed(&pedal.get()), "Joy button 0 held: force teleop");
    // The sample without an attachment was refused, by topic and cause. Besides it, only the
    // robot's first /tf messages, heard before its /tf_static, may have failed to make a state
    // (the cloud waits for TF instead).
    assert!(
        stats.ros_refused["joint_states: attachment"] >= 1,
        "{stats:?}"
    );
    for (cause, n) in &stats.ros_refused {
        assert!(
            cause == "joint_states: attachment" || (cause == "tf: tf_unknown_frame" && *n <= 2),
            "{stats:?}"
        );
    }
}

#[test]
fn spirit_ros2_shows_the_estimate_authority_and_wrench_to_ros_tools() {
    use spirit_core::authority::{Decision, GuidancePhase, Reason, Source, Twist6};
    use spirit_core::msg::Topic;
    use spirit_core::msg::convert::{
        EstimateFields, authority_state_to_wire, estimate_to_wire, wrench_to_wire,
    };
    use spirit_core::msg::v1;
    use spirit_core::ros2::link::Ros2Config;
    use spirit_core::runtime::Ros2Link;

    python(); // the venv first, before any session waits on the checker
    let port = free_loopback_port().expect("port");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let link_node = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "demo",
        "ros2",
    )
    .expect("node");
    let link = Ros2Link::start(&link_node, &Ros2Config::default()).expect("link");
    let feeder = Node::open(
        &NetArgs::loopback(None, Some(endpoint.clone())),
        "demo",
        "feeder",
    )
    .expect("feeder");
    let estimates = feeder
        .publisher::<v1::Estimate>(Topic::PerceptionEstimate)
        .expect("pub");
    let states = feeder
        .publisher::<v1::AuthorityState>(Topic::AuthorityState)
        .expect("pub");
    let wrenches = feeder
        .publisher::<v1::Wrench>(Topic::CmdWrench)
        .expect("pub");
    let covariance = Matrix6::from_fn(|i, j| if i == j { 1e-4 * (i + 1) as f64 } else { 0.0 });
    let pose = Isometry3::translation(0.2, -0.1, 1.4);
    let wrench = Twist6::new(1.0, -2.0, 3.0, 0.1, 0.2, 0.3);
    let stop = Arc::new(AtomicBool::new(false));
    let feeding = {
        let stop = Arc::clone(&stop);
        std::thread::Builder::new()
            .name("spirit feeder".into())
            .spawn(move || {
                let mut k = 0u32;
                while !stop.load(Ordering::Relaxed) {
                    k += 1;
                    let now = wall_clock_ns();
                    // Every fourth estimate is a failed registration: it must not reach ROS as
                    // a pose.
                    let failed = k.is_multiple_of(4);
                    estimates
                        .put(&estimate_to_wire(&EstimateFields {
                            stamp_ns: now,
                            frame_id: "grasp_valve",
                            mode: TaskMode::GraspValve,
                            target_from_sensor: pose,
                            covariance: if failed {
                                Matrix6::from_element(f64::NAN)
                            } else {
                                covariance
                            },
                            method: "ransac+icp",
                            latency_ns: 20_000_000,
                            error: failed.then_some("too few inliers"),
                        }))
                        .expect("put");
                    let decision = Decision {
                        alpha: 0.5,
                        phase: GuidancePhase::On,
                        source: Source::Uncertainty,
                        reason: Reason::BelowThreshold {
                            metric: covariance.trace(),
                            beta: 0.05,
                        },
                        metric: Some(covariance.trace()),
                        beta: Some(0.05),
                        refused: None,
                    };
                    states
                        .put(&authority_state_to_wire(
                            now,
                            &decision,
                            Some(TaskMode::GraspValve),
                        ))
                        .expect("put");
                    wrenches
                        .put(&wrench_to_wire(now, "world", &wrench))
                        .expect("put");
                    std::thread::sleep(Duration::from_millis(50));
                }
            })
            .expect("thread")
    };
    let out = run_checker(&["watch".as_ref(), endpoint.as_ref(), "4".as_ref()]);
    stop.store(true, Ordering::Relaxed);
    feeding.join().expect("feeder");
    let stats = link.stop();
    let seen = json_report(&out, "watch");
    let topic = |name: &str| seen["topics"][name].clone();
    for name in [
        "/spirit/estimate",
        "/spirit/authority",
        "/spirit/cmd_wrench",
    ] {
        let t = topic(name);
        assert!(
            t["count"].as_u64().unwrap_or(0) >= 10,
            "{name}: {t}\n{stats:?}"
        );
        assert_eq!(t["problems"], serde_json::json!([]), "{name}: {t}");
    }
    let e = topic("/spirit/estimate")["last"].clone();
    assert_eq!(e["frame_id"], "grasp_valve");
    let row_major: Vec<f64> = (0..36).map(|k| covariance[(k / 6, k % 6)]).collect();
    assert_eq!(e["covariance_row_major"], serde_json::json!(row_major));
    assert_eq!(e["pose_xyz_qxyzw"], serde_json::json!(xyz_qxyzw(&pose)));
    // Failed registrations publish no pose: about three of four estimates reach ROS.
    let (poses, sent) = (
        stats.published["/spirit/estimate"],
        stats.published["/spirit/authority"],
    );
    assert!(
        poses * 4 <= sent * 3 + 4 && poses * 4 + 8 >= sent * 3,
        "{stats:?}"
    );
    let a = topic("/spirit/authority")["last"][0].clone();
    assert_eq!(a["values"]["alpha"], "0.5", "{a}");
    assert_eq!(a["values"]["source"], "uncertainty", "{a}");
    assert_eq!(a["level"], 0, "guidance on is OK: {a}");
    let w = topic("/spirit/cmd_wrench")["last"].clone();
    assert_eq!(w["force"], serde_json::json!([1.0, -2.0, 3.0]));
    assert_eq!(w["frame_id"], "world");
    let tokens = seen["tokens"].as_array().cloned().unwrap_or_default();
    assert!(
        tokens
            .iter()
            .any(|t| t.as_str().is_some_and(|t| t.ends_with("/NN/%/%/spirit"))),
        "{tokens:?}"
    );
}

#[test]
fn an_exported_bag_opens_in_rosbags_and_the_official_mcap_ros2_decoder() {
    use prost::Message as _;
    use spirit_core::authority::{Decision, GuidancePhase, Reason, Source, Twist6};
    use spirit_core::cloud::PointCloud;
    use spirit_core::msg::cloud::cloud_to_foxglove;
    use spirit_core::msg::convert::{
        EstimateFields, authority_state_to_wire, estimate_to_wire, wrench_to_wire,
    };
    use spirit_core::msg::v1;
    use spirit_core::record::{Recorder, RecorderOptions, export_ros2};
    use spirit_core::ros2::link::Ros2Config;

    python(); // the venv first, before any session waits on the checker
    let mut rec = Recorder::new(std::io::Cursor::new(Vec::new()), RecorderOptions::default())
        .expect("recorder");
    let est = rec
        .spirit_channel::<v1::Estimate>("spirit/demo/perception/estimate")
        .expect("channel");
    let auth = rec
        .spirit_channel::<v1::AuthorityState>("spirit/demo/authority/state")
        .expect("channel");
    let wr = rec
        .spirit_channel::<v1::Wrench>("spirit/demo/cmd/wrench")
        .expect("channel");
    let pts = rec
        .spirit_channel::<foxglove::messages::PointCloud>("spirit/demo/sensor/points")
        .expect("channel");
    let pedal = rec
        .spirit_channel::<v1::Pedal>("spirit/demo/cmd/pedal")
        .expect("channel");
    let t0 = 1_766_000_000_000_000_000_i64;
    for k in 0..50 {
        let now = t0 + k * 10_000_000;
        let e = estimate_to_wire(&EstimateFields {
            stamp_ns: now,
            frame_id: "turn_valve",
            mode: TaskMode::TurnValve,
            target_from_sensor: Isometry3::translation(0.1, 0.2, 1.0),
            covariance: Matrix6::identity() * 1e-4,
            method: "ransac+icp",
            latency_ns: 0,
            error: None,
        });
        rec.write(est, now, now, &e.encode_to_vec()).expect("write");
        let d = Decision {
            alpha: 1.0,
            phase: GuidancePhase::Off,
            source: Source::Failsafe,
            reason: Reason::NoEstimate,
            metric: None,
            beta: None,
            refused: None,
        };
        rec.write(
            auth,
            now,
            now,
            &authority_state_to_wire(now, &d, None).encode_to_vec(),
        )
        .expect("write");
        let w = wrench_to_wire(now, "world", &Twist6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0));
        rec.write(wr, now, now, &w.encode_to_vec()).expect("write");
        if k % 10 == 0 {
            let cloud = PointCloud::new(
                "sensor",
                (0..300)
                    .map(|i| nalgebra::Point3::new(f64::from(i) * 0.01, 0.0, 1.0))
                    .collect(),
            )
            .with_stamp_ns(now);
            rec.write(pts, now, now, &cloud_to_foxglove(&cloud).encode_to_vec())
                .expect("write");
        }
        let p = v1::Pedal {
            timestamp: None,
            ..v1::Pedal::default()
        };
        rec.write(pedal, now, now, &p.encode_to_vec())
            .expect("write");
    }
    let input = rec.finish().expect("finish").into_inner();
    let bag = export_ros2(&input, &Ros2Config::default(), "run_0.mcap").expect("export");
    assert_eq!(bag.input_error, None);
    assert_eq!(bag.written["/spirit/estimate"], 50);
    assert_eq!(
        bag.written["/spirit/authority"], 50,
        "every state kept in a bag"
    );
    assert_eq!(bag.written["/spirit/cmd_wrench"], 50);
    assert_eq!(bag.written["/spirit/points"], 5);
    assert_eq!(
        bag.skipped["cmd/pedal"], 50,
        "no ROS counterpart: left out, counted"
    );
    let dir = std::env::temp_dir().join(format!("spirit-bag-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let bag_dir = dir.join("run");
    std::fs::create_dir_all(&bag_dir).expect("dir");
    std::fs::write(bag_dir.join("run_0.mcap"), &bag.mcap).expect("mcap");
    std::fs::write(bag_dir.join("metadata.yaml"), &bag.metadata_yaml).expect("yaml");
    let out = run_checker(&["bag".as_ref(), bag_dir.as_os_str()]);
    let seen = json_report(&out, &bag.metadata_yaml);
    assert_eq!(seen["profile"], "ros2");
    assert_eq!(seen["problems"], serde_json::json!([]), "{seen}");
    for reader in ["rosbags", "mcap"] {
        for (topic, n) in &bag.written {
            assert_eq!(
                seen[reader][topic],
                serde_json::json!(n),
                "{reader} {topic}: {seen}"
            );
        }
    }
}
