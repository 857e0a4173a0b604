//! Deterministic samples as the robot side would publish them (made with core's conversions),
//! for tests and the benchmark: a coloured cloud of any size, robot states, authority states.
//! Never used by a deployment.

use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{PackedElementField, PointCloud as FoxgloveCloud, Timestamp};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use spirit_core::authority::Twist6;
use spirit_core::msg::RawSample;
use spirit_core::msg::convert::{robot_state_to_wire, timestamp};
use spirit_core::msg::schema::WireMessage;
use spirit_core::msg::v1;
use spirit_core::sim::RobotSnapshot;
use spirit_core::task_mode::TaskMode;

fn sample(robot: &str, suffix: &str, schema: &str, payload: Vec<u8>, now_ns: i64) -> RawSample {
    RawSample {
        key: format!("spirit/{robot}/{suffix}"),
        schema: Some(schema.to_string()),
        payload,
        received_ns: now_ns,
    }
}

/// A `foxglove.PointCloud` of `n` points (x, y, z float32 and red, green, blue uint8; 16-byte
/// stride) on a noisy 1.5 m × 1 m patch 2 m in front of the sensor, in the sensor frame, row
/// by row as a depth camera scans it (a 3:2 grid, each point jittered within its cell, depth
/// noise ±5 mm).
pub fn cloud(n: usize, stamp_ns: i64, seed: u64) -> FoxgloveCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut data = Vec::with_capacity(n * 16);
    let columns = ((n as f32 * 1.5).sqrt().ceil() as usize).max(1);
    let rows = n.div_ceil(columns).max(1);
    let cell = (1.5 / columns as f32, 1.0 / rows as f32);
    for k in 0..n {
        let (col, row) = ((k % columns) as f32, (k / columns) as f32);
        let u = -0.75 + (col + rng.random_range(0.25..0.75)) * cell.0;
        let v = -0.5 + (row + rng.random_range(0.25..0.75)) * cell.1;
        let z = 2.0 + 0.1 * (3.0 * u).sin() + rng.random_range(-0.005..0.005);
        for c in [u, v, z] {
            data.extend_from_slice(&c.to_le_bytes());
        }
        data.extend_from_slice(&[
            (128.0 + 127.0 * u / 0.75) as u8,
            (128.0 + 127.0 * v / 0.5) as u8,
            200,
            0,
        ]);
    }
    let field = |name: &str, offset, t: NumericType| PackedElementField {
        name: name.into(),
        offset,
        r#type: t as i32,
    };
    FoxgloveCloud {
        timestamp: Some(Timestamp::new(
            (stamp_ns / 1_000_000_000) as u32,
            (stamp_ns % 1_000_000_000) as u32,
        )),
        frame_id: "sensor".into(),
        pose: None,
        point_stride: 16,
        fields: vec![
            field("x", 0, NumericType::Float32),
            field("y", 4, NumericType::Float32),
            field("z", 8, NumericType::Float32),
            field("red", 12, NumericType::Uint8),
            field("green", 13, NumericType::Uint8),
            field("blue", 14, NumericType::Uint8),
        ],
        data: data.into(),
    }
}

/// The points of [`cloud`] (as the bridge reads them: `scene::cloud_points`), for checking what
/// a client received against what was published.
pub fn cloud_points(n: usize, stamp_ns: i64, seed: u64) -> Vec<nalgebra::Point3<f32>> {
    crate::scene::cloud_points(&cloud(n, stamp_ns, seed)).map_or_else(|_| Vec::new(), |(p, _)| p)
}

/// `sensor/points` with [`cloud`].
pub fn cloud_sample(robot: &str, n: usize, stamp_ns: i64, seed: u64) -> RawSample {
    sample(
        robot,
        "sensor/points",
        FoxgloveCloud::SCHEMA_NAME,
        cloud(n, stamp_ns, seed).encode_to_vec(),
        stamp_ns,
    )
}

/// A robot at a fixed pose (grasp-valve mode), camera 2 m back from the tool looking along +x.
pub fn robot_snapshot(stamp_ns: i64) -> RobotSnapshot {
    let world_from_tool = Isometry3::from_parts(
        Translation3::new(0.0, -0.8, 1.0),
        UnitQuaternion::identity(),
    );
    RobotSnapshot {
        stamp_ns,
        world_from_tool,
        twist: Twist6::zeros(),
        base_offset_m: Vector3::new(0.01, 0.0, -0.02),
        mode: Some(TaskMode::GraspValve),
        valve_angle_rad: 0.0,
        holding: false,
        world_from_sensor: Isometry3::from_parts(
            Translation3::new(-2.0, -0.8, 1.2),
            UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
        ),
        task_goal: None,
    }
}

/// `robot/state` with [`robot_snapshot`].
pub fn robot_sample(robot: &str, stamp_ns: i64) -> RawSample {
    sample(
        robot,
        "robot/state",
        v1::RobotState::SCHEMA_NAME,
        robot_state_to_wire(&robot_snapshot(stamp_ns)).encode_to_vec(),
        stamp_ns,
    )
}

/// `authority/state` with α, the metric and β.
pub fn authority_sample(
    robot: &str,
    stamp_ns: i64,
    alpha: f64,
    metric: f64,
    beta: f64,
) -> RawSample {
    let m = v1::AuthorityState {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: String::new(),
        alpha,
        source: v1::AuthoritySource::Uncertainty as i32,
        reason: if alpha < 1.0 {
            "uncertainty_low"
        } else {
            "uncertainty_high"
        }
        .into(),
        reason_detail: format!("‖Σ‖ {metric:.4} vs β {beta:.4}"),
        metric,
        beta,
        mode: v1::TaskMode::GraspValve as i32,
        refused: String::new(),
        guidance: if alpha < 1.0 {
            v1::GuidancePhase::On
        } else {
            v1::GuidancePhase::Off
        } as i32,
    };
    sample(
        robot,
        "authority/state",
        v1::AuthorityState::SCHEMA_NAME,
        m.encode_to_vec(),
        stamp_ns,
    )
}

/// `scene` carrying `content` (as the authority node publishes it).
pub fn scene_sample(robot: &str, content: &spirit_core::viewer::SceneContent) -> RawSample {
    sample(
        robot,
        "scene",
        foxglove::messages::SceneUpdate::SCHEMA_NAME,
        content.to_scene_update().encode_to_vec(),
        content.stamp_ns,
    )
}
