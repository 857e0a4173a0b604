use nalgebra::{Isometry3, Matrix6, Vector3};
use prost::Message;

use super::cloud::{cloud_from_foxglove, cloud_to_foxglove};
use super::convert::*;
use super::schema::{SPIRIT_V1_DESCRIPTOR, WireMessage, decode};
use super::*;
use crate::authority::{
    Authority, AuthorityConfig, AuthorityInput, PedalRequest, Twist6, UncertaintyMetric,
};
use crate::cloud::PointCloud;
use crate::task_mode::TaskMode;

fn fields(cov: &Matrix6<f64>) -> EstimateFields<'static> {
    EstimateFields {
        stamp_ns: 1_765_000_000_123_456_789,
        frame_id: "partition/grasp_valve",
        mode: TaskMode::GraspValve,
        target_from_sensor: Isometry3::new(
            Vector3::new(0.1, -0.2, 0.3),
            Vector3::new(0.4, 0.5, -0.6),
        ),
        covariance: *cov,
        method: "ransac+icp",
        latency_ns: 12_000_000,
        error: None,
    }
}

#[test]
fn estimate_roundtrips_through_bytes() {
    let mut cov = Matrix6::identity() * 1e-4;
    cov[(0, 5)] = 3e-6;
    cov[(5, 0)] = 3e-6;
    let f = fields(&cov);
    let bytes = estimate_to_wire(&f).encode_to_vec();
    let back: v1::Estimate = decode(&bytes).expect("decodes");
    let received = estimate_from_wire(&back).expect("valid");
    let (input, pose) = (&received.input, received.partition_from_sensor);
    assert_eq!(input.stamp_ns, f.stamp_ns);
    assert_eq!(input.mode, f.mode);
    assert_eq!(input.covariance, cov, "row-major order preserved");
    assert!((pose.translation.vector - f.target_from_sensor.translation.vector).norm() < 1e-15);
    assert!(input.perception_error.is_none());
    assert_eq!(
        (received.method.as_str(), received.latency_ns),
        (f.method, f.latency_ns)
    );
}

#[test]
fn malformed_estimates_name_the_field() {
    let good = estimate_to_wire(&fields(&Matrix6::identity()));
    let mut short = good.clone();
    short.covariance.pop();
    assert!(matches!(
        estimate_from_wire(&short),
        Err(MsgError::Invalid {
            field: "covariance",
            ..
        })
    ));
    let mut no_mode = good.clone();
    no_mode.mode = 0;
    assert!(matches!(
        estimate_from_wire(&no_mode),
        Err(MsgError::Invalid { field: "mode", .. })
    ));
    let mut bad_q = good.clone();
    if let Some(p) = bad_q.target_from_sensor.as_mut() {
        p.orientation = Some(v1::Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 2.0,
        });
    }
    assert!(matches!(
        estimate_from_wire(&bad_q),
        Err(MsgError::Invalid {
            field: "target_from_sensor",
            ..
        })
    ));
    let mut no_time = good.clone();
    no_time.timestamp = None;
    assert!(matches!(
        estimate_from_wire(&no_time),
        Err(MsgError::Missing {
            field: "timestamp",
            ..
        })
    ));
    // NaN covariances pass through for the authority to reject with its reason.
    let mut nan = good.clone();
    nan.covariance[7] = f64::NAN;
    let input = estimate_from_wire(&nan).expect("structurally valid").input;
    assert!(input.covariance[(1, 1)].is_nan());
    // A flagged estimate without a pose keeps its flag.
    let mut flagged = good;
    flagged.target_from_sensor = None;
    flagged.error = "zero correspondences".into();
    let input = estimate_from_wire(&flagged).expect("flag survives").input;
    assert_eq!(
        input.perception_error.as_deref(),
        Some("zero correspondences")
    );
}

#[test]
fn garbage_bytes_are_decode_errors_that_name_the_message() {
    let bytes = estimate_to_wire(&fields(&Matrix6::identity())).encode_to_vec();
    match decode::<v1::Estimate>(&bytes[..bytes.len() / 2]) {
        Err(MsgError::Decode {
            message: "spirit.v1.Estimate",
            ..
        }) => {}
        other => panic!("truncated bytes: {other:?}"),
    }
    assert!(decode::<v1::Wrench>(&[0xff, 0xff, 0xff, 0xff, 0x0f]).is_err());
}

#[test]
fn wrenches_and_pedals_validate() {
    let w = Twist6::new(1.0, 2.0, 3.0, 0.1, 0.2, 0.3);
    let (stamp, back) = wrench_from_wire(&wrench_to_wire(5, "world", &w)).expect("valid");
    assert_eq!((stamp, back), (5, w));
    let nan = wrench_to_wire(5, "world", &Twist6::new(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0));
    assert!(matches!(
        wrench_from_wire(&nan),
        Err(MsgError::Invalid { field: "force", .. })
    ));
    let p = pedal_to_wire(9, PedalRequest::ForceAssist, true);
    assert_eq!(
        pedal_from_wire(&p).expect("valid"),
        (9, PedalRequest::ForceAssist)
    );
    let mut unknown = p;
    unknown.request = 17;
    assert!(matches!(
        pedal_from_wire(&unknown),
        Err(MsgError::Invalid {
            field: "request",
            ..
        })
    ));
    let now = 1_765_000_000_123_456_789;
    assert_eq!(stamp_ns(Some(&timestamp(now)), "t").expect("valid"), now);
    assert_eq!(stamp_ns(Some(&timestamp(0)), "t").expect("valid"), 0);
}

#[test]
fn implausible_stamps_are_refused_by_name() {
    // Before the epoch, after 2100, and i64's extremes (whose ages would overflow downstream).
    for seconds in [
        -1,
        MAX_STAMP_SECONDS + 1,
        i64::MAX / 1_000_000_000,
        i64::MAX,
        i64::MIN,
    ] {
        let t = prost_types::Timestamp { seconds, nanos: 0 };
        let err = stamp_ns(Some(&t), "spirit.v1.HapticState").expect_err("implausible");
        let text = err.to_string();
        assert!(
            text.contains("timestamp")
                && text.contains("plausible")
                && text.contains("HapticState"),
            "{seconds}: {text}"
        );
    }
    let t = prost_types::Timestamp {
        seconds: MAX_STAMP_SECONDS,
        nanos: 999_999_999,
    };
    assert!(stamp_ns(Some(&t), "t").is_ok(), "the last plausible second");
}

#[test]
fn authority_decisions_and_events_go_on_the_wire() {
    let mut a = Authority::new(AuthorityConfig {
        beta: [0.01; 4],
        metric: UncertaintyMetric::Trace,
        staleness_ns: 200_000_000,
        future_tolerance_ns: 0,
        hysteresis: None,
        rule: crate::authority::AuthorityRule::default(),
        frame_tolerance_ns: None,
    })
    .expect("valid");
    let (d, events) = a.decide(&AuthorityInput {
        now_ns: 0,
        estimate: None,
        task_mode: Some(TaskMode::PickCage),
        pedal: PedalRequest::ForceAssist,
        interlock: None,
        newest_frame_ns: None,
    });
    let state = authority_state_to_wire(0, &d, Some(TaskMode::PickCage));
    assert!((state.alpha - 1.0).abs() < f64::EPSILON);
    assert_eq!(state.reason, "no_estimate");
    assert_eq!(state.source, v1::AuthoritySource::Failsafe as i32);
    assert!(!state.refused.is_empty(), "the refusal is visible");
    assert!(state.metric.is_nan());
    let ev: Vec<_> = events.iter().map(authority_event_to_wire).collect();
    assert_eq!(ev.len(), 1);
    assert!(ev[0].refusal);
}

#[test]
fn descriptor_set_defines_every_schema_name() {
    let fds =
        prost_types::FileDescriptorSet::decode(SPIRIT_V1_DESCRIPTOR).expect("descriptor decodes");
    let names: Vec<String> = fds
        .file
        .iter()
        .filter(|f| f.package() == "spirit.v1")
        .flat_map(|f| {
            f.message_type
                .iter()
                .map(|m| format!("spirit.v1.{}", m.name()))
        })
        .collect();
    for name in [
        v1::Estimate::SCHEMA_NAME,
        v1::AuthorityState::SCHEMA_NAME,
        v1::AuthorityEvent::SCHEMA_NAME,
        v1::Wrench::SCHEMA_NAME,
        v1::Pedal::SCHEMA_NAME,
        v1::RobotState::SCHEMA_NAME,
        v1::HapticState::SCHEMA_NAME,
    ] {
        assert!(
            names.iter().any(|n| n == name),
            "{name} missing from {names:?}"
        );
    }
    assert!(
        fds.file
            .iter()
            .any(|f| f.name() == "google/protobuf/timestamp.proto"),
        "imports are included"
    );
}

#[test]
fn point_clouds_roundtrip_through_foxglove() {
    let pts = vec![
        nalgebra::Point3::new(0.1, -2.5, 3.25),
        nalgebra::Point3::new(1e3, 0.0, -1e-3),
    ];
    let cloud = PointCloud::new("sensor", pts.clone()).with_stamp_ns(1_700_000_000_000_000_123);
    let wire = cloud_to_foxglove(&cloud);
    let bytes = foxglove::messages::PointCloud::encode_to_vec(&wire);
    let back = cloud_from_foxglove(
        &foxglove::messages::PointCloud::decode(bytes.as_slice()).expect("decodes"),
    )
    .expect("valid");
    assert_eq!(back.frame_id(), "sensor");
    assert_eq!(back.stamp_ns(), cloud.stamp_ns());
    for (a, b) in back.points().iter().zip(&pts) {
        assert!(
            (a - b).norm() <= 1e-7 * b.coords.norm().max(1.0),
            "f32 precision"
        );
    }
    // Broken layouts are named.
    let mut bad = wire.clone();
    bad.point_stride = 8;
    assert!(
        matches!(
            cloud_from_foxglove(&bad),
            Err(MsgError::Invalid {
                field: "fields",
                ..
            })
        ),
        "z at offset 8 overruns an 8-byte stride"
    );
    let mut odd = wire.clone();
    odd.data = odd.data.slice(..odd.data.len() - 1);
    assert!(matches!(
        cloud_from_foxglove(&odd),
        Err(MsgError::Invalid { field: "data", .. })
    ));
    let mut no_z = wire.clone();
    no_z.fields.pop();
    assert!(matches!(
        cloud_from_foxglove(&no_z),
        Err(MsgError::Missing {
            field: "fields",
            ..
        })
    ));
    // NaN points are dropped and counted.
    let mut nan = wire;
    let mut data = nan.data.to_vec();
    data[0..4].copy_from_slice(&f32::NAN.to_le_bytes());
    nan.data = data.into();
    let c = cloud_from_foxglove(&nan).expect("structurally valid");
    assert_eq!((c.len(), c.non_finite_dropped()), (1, 1));
}

#[test]
fn decode_stats_rate_limit_logging_per_cause() {
    let mut s = DecodeStats::default();
    let second = 1_000_000_000;
    assert!(s.reject("bad covariance", 0, second));
    assert!(!s.reject("bad covariance", second / 2, second));
    assert!(
        s.reject("bad mode", second / 2, second),
        "another cause logs at once"
    );
    assert!(s.reject("bad covariance", second, second));
    s.accept();
    assert_eq!(
        (s.accepted, s.rejected, s.by_cause["bad covariance"]),
        (1, 4, 3)
    );
}

#[test]
fn robot_and_haptic_states_round_trip_and_nan_device_poses_are_rejected() {
    use crate::sim::{HapticSnapshot, RobotSnapshot};
    let r = RobotSnapshot {
        stamp_ns: 1_765_000_000_000_000_001,
        world_from_tool: Isometry3::new(Vector3::new(0.1, 0.2, 1.5), Vector3::new(3.0, 0.1, 0.0)),
        twist: Twist6::new(0.1, -0.2, 0.3, 0.01, 0.02, -0.03),
        base_offset_m: Vector3::new(0.01, -0.02, 0.0),
        mode: Some(TaskMode::PlaceCage),
        valve_angle_rad: 0.25,
        holding: true,
        world_from_sensor: Isometry3::new(
            Vector3::new(-1.0, 1.0, 2.0),
            Vector3::new(0.0, 2.0, 0.0),
        ),
        task_goal: None,
    };
    let wire = robot_state_to_wire(&r);
    let back =
        robot_state_from_wire(&decode(&wire.encode_to_vec()).expect("decode")).expect("valid");
    assert_eq!(back.mode, r.mode);
    assert_eq!(back.task_goal, None);
    assert!(
        (back.world_from_tool.translation.vector - r.world_from_tool.translation.vector).norm()
            < 1e-12
    );
    assert!(
        back.world_from_sensor
            .rotation
            .angle_to(&r.world_from_sensor.rotation)
            < 1e-12
    );
    assert_eq!(back.twist, r.twist);
    let done = robot_state_from_wire(&v1::RobotState {
        mode: 0,
        ..wire.clone()
    })
    .expect("complete scenario");
    assert_eq!(done.mode, None);
    let err =
        robot_state_from_wire(&v1::RobotState { mode: 17, ..wire }).expect_err("unknown mode");
    assert!(err.to_string().contains("mode"), "{err}");

    let h = HapticSnapshot {
        stamp_ns: 5,
        world_from_hand: Isometry3::translation(0.0, 0.0, 1.0),
        twist: Twist6::zeros(),
    };
    let mut wire = haptic_state_to_wire(&h);
    assert_eq!(haptic_state_from_wire(&wire).expect("valid"), h);
    if let Some(p) = wire
        .world_from_hand
        .as_mut()
        .and_then(|p| p.position.as_mut())
    {
        p.x = f64::NAN;
    }
    let err = haptic_state_from_wire(&wire).expect_err("NaN hand pose");
    assert!(err.to_string().contains("world_from_hand"), "{err}");
}

#[test]
fn keys_split_into_robot_and_suffix_only_inside_spirits_key_space() {
    assert_eq!(
        split_key("spirit/r1/authority/state"),
        Some(("r1", "authority/state"))
    );
    assert_eq!(
        split_key(&Topic::SensorPoints.key("demo")),
        Some(("demo", Topic::SensorPoints.suffix()))
    );
    for bad in [
        "spirit/r1",
        "spirit//authority/state",
        "spirit/r1/",
        "other/r1/authority/state",
        "",
    ] {
        assert_eq!(split_key(bad), None, "{bad}");
    }
    let sample = |key: &str| RawSample {
        key: key.into(),
        schema: None,
        payload: Vec::new(),
        received_ns: 0,
    };
    let s = sample("spirit/r1/robot/state");
    assert_eq!(s.robot(), Some("r1"));
    assert_eq!(s.suffix("r1"), Some("robot/state"));
    assert_eq!(s.suffix("r"), None);
    assert_eq!(sample("spirit/r1").robot(), None);
}
