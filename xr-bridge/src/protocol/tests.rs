use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

/// A pose whose components are exact in f32, so a round trip compares equal.
fn pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.5, -1.25, 2.0),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(0.5, 0.5, -0.5, 0.5)),
    )
}

fn server_messages() -> Vec<ServerMessage> {
    vec![
        ServerMessage::Hello(Hello {
            robot: "demo".into(),
            bridge_version: "0.1.0".into(),
            point_budget: 50_000,
            cloud_rate_hz: 30.0,
            camera_rate_hz: 5.0,
            cloud_coding: CloudCoding::GridDelta,
        }),
        ServerMessage::Mesh(Mesh {
            id: 0,
            name: "twin".into(),
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.5]],
            triangles: vec![[0, 1, 2]],
        }),
        ServerMessage::Cloud(CloudMessage {
            id: 0,
            world_from_cloud: pose(),
            total_points: 3,
            cloud: QuantisedCloud {
                min: [-1.0, 0.0, 2.0],
                extent: [2.0, 1.0, 0.5],
                positions: vec![[0, 0, 0], [65535, 1, 2], [3, 40000, 65535]],
                colours: Some(vec![0xf800, 0x07e0, 0x001f]),
            },
        }),
        ServerMessage::Poses(vec![
            (PoseId::Tool, pose()),
            (PoseId::FixtureTarget, pose()),
        ]),
        ServerMessage::Telemetry(Telemetry {
            alpha: 0.5,
            metric: 0.25,
            beta: 0.5,
            estimate_trace: 0.125,
            estimate_latency_ms: 12.5,
            source: 1,
            mode: 2,
            estimate_valid: true,
            reason: "uncertainty_low".into(),
            reason_detail: "‖Σ‖ 0.25 ≤ β 0.5".into(),
            refused: String::new(),
            method: "rt+gp".into(),
        }),
        ServerMessage::Event(EventMessage {
            old_alpha: 0.5,
            new_alpha: 1.0,
            source: 3,
            refusal: false,
            reason: "stale_estimate".into(),
            reason_detail: "estimate 210 ms old".into(),
        }),
        ServerMessage::Camera(CameraFrame {
            name: "depth".into(),
            width: 64,
            height: 48,
            jpeg: vec![0xff, 0xd8, 0xff, 0xd9],
        }),
        ServerMessage::Degraded(Degraded {
            cloud_rate_hz: 15.0,
            point_budget: 25_000,
            reason: "slow".into(),
        }),
        ServerMessage::Notice(Notice {
            level: NoticeLevel::Warning,
            text: "no data".into(),
        }),
        ServerMessage::CompactCloud(CompactCloudMessage {
            id: 0,
            world_from_cloud: pose(),
            total_points: 9,
            cloud: GridCloud::from_points(
                &[
                    Point3::new(0.5, -0.25, 2.0),
                    Point3::new(0.504, -0.25, 2.001),
                    Point3::new(0.508, -0.246, 1.999),
                ],
                Some(&[0xf800, 0x07e0, 0x001f]),
            ),
        }),
        ServerMessage::Ellipsoids {
            k_sigma: 3.0,
            items: vec![EllipsoidMessage {
                id: EllipsoidId::Translation,
                center_in_world: Point3::new(1.0, 2.0, 0.5),
                rotation: pose().rotation,
                radii_m: Vector3::new(0.25, 0.125, 0.0),
            }],
        },
    ]
}

fn client_messages() -> Vec<ClientMessage> {
    vec![
        ClientMessage::Hello {
            point_budget: 20_000,
            max_cloud_rate_hz: 30.0,
            camera_rate_hz: 0.0,
            name: "HoloLens 2".into(),
            cloud_codings: vec![CloudCoding::GridDelta, CloudCoding::Box16],
        },
        ClientMessage::View {
            world_from_head: pose(),
        },
        ClientMessage::Gesture {
            kind: GestureKind::Select,
            target: 2,
            point_in_world: Point3::new(0.5, 0.25, 1.0),
        },
        ClientMessage::Ack { seq: 77 },
    ]
}

#[test]
fn every_server_message_round_trips() {
    for m in server_messages() {
        let bytes = m.encode(42, 1_700_000_000_123_456_789);
        let (h, back) = decode_server(&bytes).unwrap_or_else(|e| panic!("{m:?}: {e}"));
        assert_eq!(h.kind, m.kind());
        assert_eq!(h.seq, 42);
        assert_eq!(h.stamp_ns, 1_700_000_000_123_456_789);
        assert_eq!(back, m);
    }
}

#[test]
fn every_client_message_round_trips() {
    for m in client_messages() {
        let bytes = m.encode(9, -5);
        assert!(bytes.len() <= MAX_CLIENT_FRAME);
        let (h, back) = decode_client(&bytes).unwrap_or_else(|e| panic!("{m:?}: {e}"));
        assert_eq!((h.kind, h.seq, h.stamp_ns), (m.kind(), 9, -5));
        assert_eq!(back, m);
    }
}

#[test]
fn malformed_client_frames_are_refused_with_a_reason() {
    let hello = client_messages()[0].encode(1, 0);
    let mut wrong_version = hello.clone();
    wrong_version[0] = 2;
    assert!(matches!(
        decode_client(&wrong_version),
        Err(DecodeError::Version { got: 2, .. })
    ));
    let mut unknown = hello.clone();
    unknown[1] = 0x99;
    assert_eq!(decode_client(&unknown), Err(DecodeError::UnknownKind(0x99)));
    // A server kind sent by a client is unknown in that direction.
    let mut server_kind = hello.clone();
    server_kind[1] = 0x05;
    assert_eq!(
        decode_client(&server_kind),
        Err(DecodeError::UnknownKind(0x05))
    );
    let mut flags = hello.clone();
    flags[2] = 1;
    assert!(matches!(
        decode_client(&flags),
        Err(DecodeError::Invalid {
            field: "header.flags",
            ..
        })
    ));
    let mut trailing = hello.clone();
    trailing.push(0);
    assert_eq!(decode_client(&trailing), Err(DecodeError::Trailing(1)));
    // Cut anywhere but right after the name (a hello from before codings: valid).
    let name_end = hello.len() - 3;
    assert!(decode_client(&hello[..name_end]).is_ok());
    for cut in (0..hello.len()).filter(|&c| c != name_end) {
        assert!(
            matches!(
                decode_client(&hello[..cut]),
                Err(DecodeError::Truncated { .. })
            ),
            "cut at {cut}"
        );
    }
    let budget0 = ClientMessage::Hello {
        point_budget: 0,
        max_cloud_rate_hz: 30.0,
        camera_rate_hz: 0.0,
        name: String::new(),
        cloud_codings: vec![CloudCoding::Box16],
    }
    .encode(1, 0);
    assert!(matches!(
        decode_client(&budget0),
        Err(DecodeError::Invalid {
            field: "hello.point_budget",
            ..
        })
    ));
    let nan_rate = ClientMessage::Hello {
        point_budget: 10,
        max_cloud_rate_hz: f32::NAN,
        camera_rate_hz: 0.0,
        name: String::new(),
        cloud_codings: vec![CloudCoding::Box16],
    }
    .encode(1, 0);
    let e = decode_client(&nan_rate).expect_err("NaN rate");
    assert!(e.to_string().contains("hello.max_cloud_rate_hz"), "{e}");
    // Issue #15: 1e-25 Hz passed "(0, 120]" and panicked in Duration::from_secs_f32.
    for (cloud, camera, field) in [
        (1e-25f32, 0.0f32, "hello.max_cloud_rate_hz"),
        (f32::MIN_POSITIVE, 0.0, "hello.max_cloud_rate_hz"),
        (-1.0, 0.0, "hello.max_cloud_rate_hz"),
        (f32::INFINITY, 0.0, "hello.max_cloud_rate_hz"),
        (30.0, 1e-25, "hello.camera_rate_hz"),
        (30.0, f32::NAN, "hello.camera_rate_hz"),
        (30.0, -0.5, "hello.camera_rate_hz"),
    ] {
        let hello = ClientMessage::Hello {
            point_budget: 10,
            max_cloud_rate_hz: cloud,
            camera_rate_hz: camera,
            name: String::new(),
            cloud_codings: vec![CloudCoding::Box16],
        }
        .encode(1, 0);
        let e = decode_client(&hello).expect_err("implausible rate");
        assert!(e.to_string().contains(field), "{cloud} {camera}: {e}");
    }
    let bad_quaternion = {
        let mut w = Writer::default();
        Header {
            kind: 0x82,
            seq: 1,
            stamp_ns: 0,
        }
        .write(&mut w);
        for v in [0.0f32, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0] {
            w.f32(v);
        }
        w.into_bytes()
    };
    assert!(
        decode_client(&bad_quaternion)
            .expect_err("norm 2")
            .to_string()
            .contains("quaternion")
    );
    let big = vec![1u8; MAX_CLIENT_FRAME + 1];
    assert!(matches!(
        decode_client(&big),
        Err(DecodeError::TooLarge { .. })
    ));
    let bad_gesture = {
        let mut b = client_messages()[2].encode(1, 0);
        b[HEADER_LEN] = 9;
        b
    };
    assert!(
        decode_client(&bad_gesture)
            .expect_err("gesture 9")
            .to_string()
            .contains("gesture.kind")
    );
}

/// Seeded fuzzing of both decoders: random bytes and single-byte/length mutations of valid
/// frames must give `Ok` or an error, never a panic (the `fuzz/` target does the same
/// coverage-guided).
#[test]
fn decoders_survive_mutated_and_random_input() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let seeds: Vec<Vec<u8>> = client_messages()
        .iter()
        .map(|m| m.encode(1, 2))
        .chain(server_messages().iter().map(|m| m.encode(3, 4)))
        .collect();
    let mut refused = 0;
    for i in 0..20_000 {
        let mut bytes = if i % 5 == 0 {
            (0..rng.random_range(0..64)).map(|_| rng.random()).collect()
        } else {
            seeds[rng.random_range(0..seeds.len())].clone()
        };
        for _ in 0..rng.random_range(1..4) {
            match rng.random_range(0..3) {
                0 if !bytes.is_empty() => {
                    let k = rng.random_range(0..bytes.len());
                    bytes[k] = rng.random();
                }
                1 => bytes.truncate(rng.random_range(0..=bytes.len())),
                _ => bytes.push(rng.random()),
            }
        }
        let c = decode_client(&bytes);
        let s = decode_server(&bytes);
        refused += usize::from(c.is_err()) + usize::from(s.is_err());
    }
    assert!(
        refused > 20_000,
        "most mutations must be refused, {refused} were"
    );
}

#[test]
fn quantisation_error_is_within_half_a_step_and_colour_costs_two_bytes() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let points: Vec<Point3<f32>> = (0..5000)
        .map(|_| {
            Point3::new(
                rng.random_range(-3.0..4.0),
                rng.random_range(0.0..0.1),
                rng.random_range(1.0..1.5),
            )
        })
        .collect();
    let rgb: Vec<[u8; 3]> = (0..5000)
        .map(|_| [rng.random(), rng.random(), rng.random()])
        .collect();
    let q = QuantisedCloud::quantise(&points, Some(&rgb));
    assert_eq!(q.len(), points.len());
    for (i, p) in points.iter().enumerate() {
        let back = q.point(i);
        for a in 0..3 {
            let step = q.extent[a] / 65_535.0;
            assert!(
                (back[a] - p[a]).abs() <= 0.5 * step + 1e-6 * q.extent[a],
                "axis {a}"
            );
        }
    }
    let colours = q.colours.as_ref().expect("colour");
    for (c, original) in colours.iter().zip(&rgb) {
        let back = rgb888(*c);
        for k in 0..3 {
            let bits = if k == 1 { 6 } else { 5 };
            assert!(i32::from(back[k]).abs_diff(i32::from(original[k])) < 1 << (8 - bits));
        }
    }
    let bytes = encode_cloud(1, 0, 0, &Isometry3::identity(), 5000, &q, usize::MAX);
    assert_eq!((bytes.len() - 80) / 5000, 8, "bytes per point with colour");
    let plain = QuantisedCloud::quantise(&points, None);
    let bytes = encode_cloud(1, 0, 0, &Isometry3::identity(), 5000, &plain, usize::MAX);
    assert_eq!(
        (bytes.len() - 80) / 5000,
        6,
        "bytes per point without colour"
    );
}

#[test]
fn non_finite_points_are_skipped_and_an_empty_cloud_encodes() {
    let points = [
        Point3::new(f32::NAN, 0.0, 0.0),
        Point3::new(1.0, 2.0, 3.0),
        Point3::new(0.0, f32::INFINITY, 0.0),
    ];
    let q = QuantisedCloud::quantise(&points, Some(&[[1, 2, 3], [250, 128, 3], [0, 0, 0]]));
    assert_eq!(q.len(), 1);
    assert_eq!(q.colours.as_ref().map(Vec::len), Some(1));
    assert_eq!(q.point(0), Point3::new(1.0, 2.0, 3.0));
    let empty = QuantisedCloud::quantise(&[], None);
    let bytes = encode_cloud(1, 0, 0, &Isometry3::identity(), 0, &empty, 100);
    let (_, m) = decode_server(&bytes).expect("empty cloud");
    assert!(matches!(m, ServerMessage::Cloud(c) if c.cloud.is_empty()));
}

#[test]
fn decimation_keeps_the_budget_spread_over_the_cloud() {
    let points: Vec<Point3<f32>> = (0..10_000)
        .map(|i| Point3::new(i as f32, 0.0, 0.0))
        .collect();
    let q = QuantisedCloud::quantise(&points, None);
    let idx: Vec<usize> = q.decimated_indices(1000).collect();
    assert_eq!(idx.len(), 1000);
    assert!(idx.windows(2).all(|w| w[1] - w[0] == 10));
    assert_eq!(q.decimated_indices(50_000).count(), 10_000);
    let bytes = encode_cloud(1, 0, 0, &Isometry3::identity(), 10_000, &q, 1000);
    let (_, ServerMessage::Cloud(c)) = decode_server(&bytes).expect("cloud") else {
        panic!("not a cloud");
    };
    assert_eq!((c.total_points, c.cloud.len()), (10_000, 1000));
    assert!((c.cloud.point(999).x - 9990.0).abs() < 0.1);
}

#[test]
fn a_hello_without_codings_means_coding_one_both_ways() {
    // Clients and bridges from before codings existed send hellos that end at the name.
    let old_client = ClientMessage::Hello {
        point_budget: 1000,
        max_cloud_rate_hz: 10.0,
        camera_rate_hz: 0.0,
        name: "old".into(),
        cloud_codings: Vec::new(),
    }
    .encode(1, 0);
    let Ok((_, ClientMessage::Hello { cloud_codings, .. })) = decode_client(&old_client) else {
        panic!("old hello refused");
    };
    assert_eq!(cloud_codings, vec![CloudCoding::Box16]);
    let mut old_bridge = server_messages()[0].encode(1, 0);
    old_bridge.pop();
    let Ok((_, ServerMessage::Hello(h))) = decode_server(&old_bridge) else {
        panic!("old hello refused");
    };
    assert_eq!(h.cloud_coding, CloudCoding::Box16);
}

#[test]
fn a_client_claiming_a_coding_the_bridge_cannot_send_is_refused_by_name() {
    let hello = |codings: &[u8]| {
        let mut bytes = ClientMessage::Hello {
            point_budget: 1000,
            max_cloud_rate_hz: 10.0,
            camera_rate_hz: 0.0,
            name: "x".into(),
            cloud_codings: Vec::new(),
        }
        .encode(1, 0);
        bytes.push(codings.len() as u8);
        bytes.extend_from_slice(codings);
        decode_client(&bytes)
    };
    let why = |r: Result<(Header, ClientMessage), DecodeError>| match r {
        Err(DecodeError::Invalid { field, why }) => format!("{field}: {why}"),
        other => panic!("{other:?}"),
    };
    let unknown = why(hello(&[2, 9]));
    assert!(
        unknown.contains("hello.cloud_codings: coding 9 is unknown (this bridge speaks 1 = box16, 2 = grid-delta-deflate)"),
        "{unknown}"
    );
    assert!(why(hello(&[])).contains("0 codings listed"));
    assert!(why(hello(&[1; 9])).contains("9 codings listed"));
    let Ok((_, ClientMessage::Hello { cloud_codings, .. })) = hello(&[2, 1]) else {
        panic!("a good list refused");
    };
    assert_eq!(cloud_codings, [CloudCoding::GridDelta, CloudCoding::Box16]);
    // A hello that says it has three codings and carries one is cut short.
    let mut cut = ClientMessage::Hello {
        point_budget: 1000,
        max_cloud_rate_hz: 10.0,
        camera_rate_hz: 0.0,
        name: "x".into(),
        cloud_codings: Vec::new(),
    }
    .encode(1, 0);
    cut.extend_from_slice(&[3, 2]);
    assert!(matches!(
        decode_client(&cut),
        Err(DecodeError::Truncated { .. })
    ));
}

#[test]
fn compact_clouds_decode_to_the_cells_and_refuse_a_wrong_length() {
    let points: Vec<Point3<f32>> = (0..2000)
        .map(|i| Point3::new((i % 50) as f32 * 0.004, (i / 50) as f32 * 0.004, 1.5))
        .collect();
    let grid = GridCloud::from_points(&points, None);
    let chosen: Vec<usize> = (0..2000).step_by(2).collect();
    let bytes = encode_compact_cloud(3, 7, 0, &pose(), 2000, &grid, &chosen);
    let (h, m) = decode_server(&bytes).expect("compact cloud");
    assert_eq!(h.kind, 0x0b);
    let ServerMessage::CompactCloud(c) = m else {
        panic!("not a compact cloud");
    };
    assert_eq!((c.total_points, c.cloud.len()), (2000, 1000));
    for (k, &i) in chosen.iter().enumerate() {
        assert_eq!(c.cloud.cells[k], grid.cells[i]);
    }
    // A flat grid of 4 mm steps: under a byte a point, header included.
    assert!(bytes.len() < 64 + 1000, "{} bytes", bytes.len());
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(
        decode_server(&longer),
        Err(DecodeError::Invalid {
            field: "compact_cloud.packed_len",
            ..
        })
    ));
    let mut wrong_coding = bytes.clone();
    wrong_coding[18] = 1;
    assert!(matches!(
        decode_server(&wrong_coding),
        Err(DecodeError::Invalid {
            field: "compact_cloud.coding",
            ..
        })
    ));
    // A count the planes cannot hold is refused before anything is allocated for it.
    let mut huge = bytes.clone();
    huge[56..60].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        decode_server(&huge),
        Err(DecodeError::Invalid {
            field: "compact_cloud.points",
            ..
        })
    ));
    for cut in 0..bytes.len() {
        assert!(decode_server(&bytes[..cut]).is_err(), "cut at {cut}");
    }
}
