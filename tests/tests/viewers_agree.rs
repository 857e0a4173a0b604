//! Both viewers — the console's model and the XR bridge's scene — fed the same samples place the
//! cloud, the perceived partition and the fixture target identically (issue #16: they had
//! drifted three times). The camera moves between the cloud's capture and the latest robot state, so
//! a viewer that placed with the wrong robot state would be caught by the comparison.

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3};
use prost::Message as _;
use spirit_console::model::{ConsoleModel, TwinView};
use spirit_core::msg::RawSample;
use spirit_core::msg::convert::{EstimateFields, estimate_to_wire, robot_state_to_wire};
use spirit_core::msg::schema::WireMessage as _;
use spirit_core::msg::{Topic, v1};
use spirit_core::task_mode::TaskMode;
use spirit_core::twin::DigitalTwin;
use spirit_xr_bridge::protocol::{PoseId, ServerMessage};
use spirit_xr_bridge::scene::BridgeScene;
use spirit_xr_bridge::synthetic;

const T0_NS: i64 = 1_700_000_000_000_000_000;
const MS: i64 = 1_000_000;

/// The camera at robot state `k`: 4 mm and 0.01 rad further per state.
fn world_from_sensor(k: i64) -> Isometry3<f64> {
    let s = synthetic::robot_snapshot(0).world_from_sensor;
    Isometry3::from_parts(
        Translation3::from(s.translation.vector + Vector3::new(0.004 * k as f64, 0.0, 0.0)),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.01 * k as f64) * s.rotation,
    )
}

fn robot_state(k: i64) -> RawSample {
    let mut r = synthetic::robot_snapshot(T0_NS + k * MS);
    r.world_from_sensor = world_from_sensor(k);
    RawSample {
        key: "spirit/demo/robot/state".into(),
        schema: Some(v1::RobotState::SCHEMA_NAME.into()),
        payload: robot_state_to_wire(&r).encode_to_vec(),
        received_ns: r.stamp_ns,
    }
}

fn estimate(stamp_ns: i64) -> RawSample {
    let m = estimate_to_wire(&EstimateFields {
        stamp_ns,
        frame_id: "grasp_valve",
        mode: TaskMode::GraspValve,
        target_from_sensor: Isometry3::from_parts(
            Translation3::new(0.3, -0.1, 2.1),
            UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
        ),
        covariance: Matrix6::identity() * 1e-5,
        method: "ransac+icp",
        latency_ns: 30 * MS as u64,
        error: None,
    });
    RawSample {
        key: "spirit/demo/perception/estimate".into(),
        schema: Some(v1::Estimate::SCHEMA_NAME.into()),
        payload: m.encode_to_vec(),
        received_ns: stamp_ns + 30 * MS,
    }
}

struct Viewers {
    console: ConsoleModel,
    bridge: BridgeScene,
    bridge_cloud: Option<Isometry3<f64>>,
    bridge_poses: Vec<(PoseId, Isometry3<f64>)>,
}

impl Viewers {
    fn new() -> Self {
        let twin = DigitalTwin::mockup().expect("twin");
        Self {
            console: ConsoleModel::new("demo", Arc::new(TwinView::from_twin(&twin).expect("view"))),
            bridge: BridgeScene::new(&twin, 3.0).expect("scene"),
            bridge_cloud: None,
            bridge_poses: Vec::new(),
        }
    }

    fn feed(&mut self, sample: &RawSample) {
        self.console.ingest(sample);
        let suffix = sample.key.strip_prefix("spirit/demo/").expect("demo key");
        let out = self
            .bridge
            .ingest(suffix, sample.schema.as_deref(), &sample.payload)
            .unwrap_or_else(|e| panic!("bridge refused {suffix}: {e}"));
        for (_, m) in out {
            match m {
                ServerMessage::Cloud(c) => self.bridge_cloud = Some(c.world_from_cloud),
                ServerMessage::Poses(p) => self.bridge_poses = p,
                _ => {}
            }
        }
    }

    /// Where both placed the latest cloud, after checking they agree.
    fn placed_cloud(&self, what: &str) -> Isometry3<f64> {
        let (_, console) = self
            .console
            .scene
            .sensor_placement()
            .unwrap_or_else(|| panic!("{what}: the console did not place it"));
        let bridge = self
            .bridge_cloud
            .unwrap_or_else(|| panic!("{what}: the bridge did not place it"));
        assert_same(what, console, bridge);
        console
    }

    fn bridge_pose(&self, id: PoseId) -> Isometry3<f64> {
        self.bridge_poses
            .iter()
            .find(|(i, _)| *i == id)
            .map_or_else(|| panic!("the bridge sent no {id:?}"), |(_, p)| *p)
    }
}

fn assert_same(what: &str, console: Isometry3<f64>, bridge: Isometry3<f64>) {
    let d = console.inverse() * bridge;
    assert!(
        d.translation.vector.norm() < 1e-9 && d.rotation.angle() < 1e-9,
        "{what}: console {console} vs bridge {bridge}"
    );
}

fn far_apart(a: Isometry3<f64>, b: Isometry3<f64>) -> bool {
    (a.inverse() * b).translation.vector.norm() > 0.01
}

#[test]
fn both_viewers_place_the_same_samples_in_the_same_places() {
    let mut v = Viewers::new();
    for k in 0..20 {
        v.feed(&robot_state(k));
    }
    // A cloud captured between states 12 and 13 (nearer 12), fed after state 19.
    let capture_ns = T0_NS + 12 * MS + 400_000;
    v.feed(&synthetic::cloud_sample("demo", 500, capture_ns, 1));
    assert_same(
        "cloud, camera at its capture",
        v.placed_cloud("cloud"),
        world_from_sensor(12),
    );
    // The estimate of that cloud, then the camera moves on.
    v.feed(&estimate(capture_ns));
    for k in 20..40 {
        v.feed(&robot_state(k));
    }
    assert!(
        far_apart(world_from_sensor(12), world_from_sensor(39)),
        "the camera moved"
    );
    let partition = v
        .console
        .scene
        .perceived_world_from_partition()
        .expect("console partition");
    assert_same(
        "perceived partition",
        partition,
        v.bridge_pose(PoseId::PerceivedPartition),
    );
    let target = v.console.scene.fixture_target().expect("console target");
    assert_same(
        "fixture target",
        target,
        v.bridge_pose(PoseId::FixtureTarget),
    );
    // Each drawn with its documented robot state: the partition with the capture's camera, the
    // target with the latest (as the authority applies it) — so the two are different poses.
    assert!(far_apart(
        partition,
        world_from_sensor(39) * world_from_sensor(12).inverse() * partition
    ));

    // An unstamped cloud goes with the newest camera in both.
    v.feed(&synthetic::cloud_sample("demo", 500, 0, 2));
    assert_same(
        "unstamped cloud, newest camera",
        v.placed_cloud("unstamped cloud"),
        world_from_sensor(39),
    );

    // A cloud already in world coordinates stays where it is in both.
    let mut in_world = synthetic::cloud(300, capture_ns, 3);
    in_world.frame_id = "world".into();
    v.feed(&RawSample {
        key: "spirit/demo/sensor/points".into(),
        schema: Topic::SensorPoints.schema().map(str::to_string),
        payload: in_world.encode_to_vec(),
        received_ns: capture_ns,
    });
    assert_same(
        "world cloud, identity",
        v.placed_cloud("world cloud"),
        Isometry3::identity(),
    );
}
