//! Record → replay → record over real zenoh sessions: the bytes come back unchanged, in order,
//! under the new robot name; a file cut short replays up to the cut and says so.

use std::time::Duration;

use nalgebra::{Isometry3, Matrix6};
use prost::Message as _;
use spirit_core::msg::convert::{EstimateFields, estimate_to_wire};
use spirit_core::msg::v1;
use spirit_core::net::{NetArgs, Node};
use spirit_core::record::{Recorder, RecorderOptions};
use spirit_core::runtime::{RecorderNode, ReplayOptions, free_loopback_port, replay};
use spirit_core::task_mode::TaskMode;

fn recording(n: i64) -> (Vec<u8>, Vec<Vec<u8>>) {
    // Small chunks, so that a cut lands inside the messages rather than in the summary.
    let options = RecorderOptions {
        chunk_size: 2048,
        ..RecorderOptions::default()
    };
    let mut rec = Recorder::new(std::io::Cursor::new(Vec::new()), options).expect("recorder");
    let ch = rec
        .spirit_channel::<v1::Estimate>("spirit/robotA/perception/estimate")
        .expect("channel");
    let mut payloads = Vec::new();
    for k in 0..n {
        let stamp = 1_765_000_000_000_000_000 + k * 1_000_000;
        let bytes = estimate_to_wire(&EstimateFields {
            stamp_ns: stamp,
            frame_id: "grasp_valve",
            mode: TaskMode::GraspValve,
            target_from_sensor: Isometry3::translation(0.001 * k as f64, 0.0, 1.0),
            covariance: Matrix6::identity() * 1e-4,
            method: "ransac+icp",
            latency_ns: 10_000_000,
            error: None,
        })
        .encode_to_vec();
        rec.write(ch, stamp, stamp, &bytes).expect("write");
        payloads.push(bytes);
    }
    (rec.finish().expect("finish").into_inner(), payloads)
}

#[test]
fn a_replayed_recording_is_recorded_again_byte_for_byte_and_a_cut_file_replays_its_prefix() {
    let (file, payloads) = recording(300);
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let player = Node::open(
        &NetArgs::loopback(Some(endpoint.clone()), None),
        "robotB",
        "replay",
    )
    .expect("player");
    let listener = Node::open(
        &NetArgs::loopback(None, Some(endpoint)),
        "robotB",
        "recorder",
    )
    .expect("listener");
    let out = std::env::temp_dir().join(format!("spirit-replay-{}.mcap", std::process::id()));
    let recorder =
        RecorderNode::start(&listener, &out, RecorderOptions::default()).expect("record");
    std::thread::sleep(Duration::from_millis(500)); // let the subscription reach the player

    // Four times real time: 299 ms of recording in about 75 ms.
    let stats = replay(&player, &file, ReplayOptions { speed: 4.0 }).expect("replay");
    assert_eq!(stats.messages, 300);
    assert!(stats.truncated.is_none());
    assert!(
        (stats.recorded_span_s - 0.299).abs() < 1e-9,
        "{}",
        stats.recorded_span_s
    );
    assert!(
        stats.wall_s >= 0.299 / 4.0 - 0.005,
        "paced: {}",
        stats.wall_s
    );
    std::thread::sleep(Duration::from_millis(500));
    let recorded = recorder.stop().expect("stop");
    assert_eq!(recorded.messages, 300, "{recorded:?}");

    let again = std::fs::read(&out).expect("second recording");
    let mut seen = Vec::new();
    for m in mcap::MessageStream::new(&again).expect("valid") {
        let m = m.expect("intact");
        assert_eq!(m.channel.topic, "spirit/robotB/perception/estimate");
        assert_eq!(
            m.channel.schema.as_ref().map(|s| s.name.as_str()),
            Some("spirit.v1.Estimate")
        );
        seen.push(m.data.into_owned());
    }
    assert_eq!(seen, payloads, "same bytes, same order");

    // Cut inside the data: the intact prefix is replayed and the cut reported.
    let cut = &file[..file.len() * 3 / 5];
    let partial = replay(&player, cut, ReplayOptions { speed: 0.0 }).expect("replays the prefix");
    assert!(partial.truncated.is_some(), "{partial:?}");
    assert!(partial.messages < 300, "{partial:?}");
    assert!(replay(&player, b"not an mcap file", ReplayOptions { speed: 0.0 }).is_err());
    let _ = std::fs::remove_file(&out);
}

/// A silence in a recording longer than `MAX_REPLAY_GAP_SECS` is shortened to it and counted: a
/// log time near `u64::MAX` after a normal one made the replay sleep for centuries (or, divided
/// by a speed near 0, panic in `Duration::from_secs_f64`); such speeds are now refused by name.
#[test]
fn a_replay_shortens_long_silences_and_refuses_absurd_speeds() {
    let mut rec = Recorder::new(std::io::Cursor::new(Vec::new()), RecorderOptions::default())
        .expect("recorder");
    let ch = rec
        .spirit_channel::<v1::Estimate>("spirit/robotA/perception/estimate")
        .expect("channel");
    for t in [1_000_000_000u64, 1_001_000_000, u64::MAX - 5, u64::MAX - 4] {
        rec.write_mcap_times(ch, t, t, b"").expect("write");
    }
    let file = rec.finish().expect("finish").into_inner();
    let endpoint = format!("tcp/127.0.0.1:{}", free_loopback_port().expect("port"));
    let player =
        Node::open(&NetArgs::loopback(Some(endpoint), None), "robotB", "replay").expect("player");
    // 1000×: the 10 s a silence is shortened to take 10 ms.
    let stats = replay(&player, &file, ReplayOptions { speed: 1000.0 }).expect("replay");
    assert_eq!((stats.messages, stats.gaps_shortened), (4, 1), "{stats:?}");
    assert!(stats.wall_s < 5.0, "{stats:?}");
    for speed in [1e-300, f64::NAN, f64::INFINITY, 1e6] {
        let err = replay(&player, &file, ReplayOptions { speed }).expect_err("refused");
        assert!(err.contains("speed"), "{err}");
    }
}
