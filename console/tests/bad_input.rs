//! Bad input never stops the console: each problem is counted on its topic, shown as a specific
//! notice, and the rest keeps working.

mod support;

use nalgebra::{Matrix6, Point3};
use prost::Message;
use spirit_console::model::EventKind;
use spirit_console::source::ReplayPlayer;
use spirit_console::synthetic::{SyntheticSession, to_mcap};
use spirit_core::cloud::PointCloud;
use spirit_core::msg::RawSample;
use spirit_core::msg::cloud::cloud_to_foxglove;
use spirit_core::msg::convert::{EstimateFields, estimate_to_wire};
use spirit_core::task_mode::TaskMode;
use support::{messages, model_of};

fn raw(suffix: &str, schema: &str, payload: Vec<u8>, t: i64) -> RawSample {
    RawSample {
        key: format!("spirit/demo/{suffix}"),
        schema: Some(schema.into()),
        payload,
        received_ns: t,
    }
}

fn good() -> Vec<RawSample> {
    messages(&SyntheticSession {
        duration_s: 1.0,
        ..SyntheticSession::default()
    })
}

fn estimate(t: i64, covariance: &Matrix6<f64>) -> RawSample {
    let fields = EstimateFields {
        stamp_ns: t,
        frame_id: "partition",
        mode: TaskMode::PickCage,
        target_from_sensor: nalgebra::Isometry3::identity(),
        covariance: *covariance,
        method: "test",
        latency_ns: 0,
        error: None,
    };
    raw(
        "perception/estimate",
        "spirit.v1.Estimate",
        estimate_to_wire(&fields).encode_to_vec(),
        t,
    )
}

#[test]
fn garbage_and_unknown_schemas_are_refused_by_name_and_counted() {
    let samples = good();
    let t = samples.last().map_or(0, |s| s.received_ns);
    let mut m = model_of(&samples);
    let before = m.scene.estimate.as_ref().map(|e| e.input.stamp_ns);
    m.ingest(&raw(
        "perception/estimate",
        "spirit.v1.Estimate",
        vec![0xff; 5],
        t,
    ));
    m.ingest(&raw(
        "authority/state",
        "spirit.v2.AuthorityState",
        vec![],
        t,
    ));
    let est = &m.link.topics["perception/estimate"];
    assert_eq!(est.rejected.get("garbage bytes"), Some(&1));
    let auth = &m.link.topics["authority/state"];
    assert_eq!(auth.rejected.get("unknown schema"), Some(&1));
    let text = &m.notices["authority/state"].text;
    assert!(text.contains("spirit.v2.AuthorityState"), "{text}");
    assert!(
        m.notices["perception/estimate"]
            .text
            .contains("cannot decode")
    );
    // The last good estimate is still shown.
    assert_eq!(m.scene.estimate.as_ref().map(|e| e.input.stamp_ns), before);
    // Good data clears the notice.
    m.ingest(&samples[samples.len() - 3..][0]);
    for s in samples.iter().rev().take(10) {
        m.ingest(s);
    }
    assert!(m.events.count(EventKind::Input) >= 2);
}

#[test]
fn nan_and_empty_clouds_are_named() {
    let t = 1_700_000_000_000_000_000;
    let mut m = model_of(&good());
    // PointCloud itself refuses NaN, so the NaN is written into the wire bytes, as a faulty
    // sensor driver would.
    let finite = PointCloud::new(
        "sensor",
        vec![Point3::new(0.5, 0.0, 1.0), Point3::new(0.0, 0.0, 1.0)],
    )
    .with_stamp_ns(t);
    let mut wire = cloud_to_foxglove(&finite);
    let x = wire.fields.iter().find(|f| f.name == "x").expect("x field");
    let offset = x.offset as usize;
    let mut data = wire.data.to_vec();
    if x.r#type == foxglove::messages::packed_element_field::NumericType::Float64 as i32 {
        data[offset..offset + 8].copy_from_slice(&f64::NAN.to_le_bytes());
    } else {
        data[offset..offset + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    }
    wire.data = data.into();
    m.ingest(&raw(
        "sensor/points",
        "foxglove.PointCloud",
        wire.encode_to_vec(),
        t,
    ));
    let n = m
        .notices
        .get("sensor/points finite")
        .map(|n| n.text.clone())
        .unwrap_or_default();
    assert!(n.contains("1 non-finite points dropped"), "{n}");
    let empty = PointCloud::new("sensor", vec![]).with_stamp_ns(t);
    m.ingest(&raw(
        "sensor/points",
        "foxglove.PointCloud",
        cloud_to_foxglove(&empty).encode_to_vec(),
        t,
    ));
    assert!(m.notices["sensor/points"].text.contains("empty cloud"));
    assert_eq!(
        m.link.topics["sensor/points"].rejected.get("empty cloud"),
        Some(&1)
    );
    // The last finite cloud is still the one shown.
    assert_eq!(m.scene.cloud.as_ref().map(|c| c.len()), Some(1));
}

#[test]
fn a_non_positive_definite_covariance_is_not_drawn_and_is_shown() {
    let samples = good();
    let t = samples.last().map_or(0, |s| s.received_ns);
    let mut m = model_of(&samples);
    let mut sigma = Matrix6::identity() * 1e-4;
    sigma[(2, 2)] = -1e-3;
    m.ingest(&estimate(t, &sigma));
    let e = m
        .scene
        .estimate
        .as_ref()
        .expect("estimate kept for display");
    assert!(e.glyph_error.is_some());
    assert!(
        m.notices["covariance"]
            .text
            .contains("not positive semi-definite")
    );
    m.ingest(&estimate(t + 1, &(Matrix6::identity() * 1e-4)));
    assert!(!m.notices.contains_key("covariance"), "a good Σ clears it");
}

#[test]
fn a_failed_registration_is_said_to_have_failed_not_to_have_a_bad_covariance() {
    let samples = good();
    let t = samples.last().map_or(0, |s| s.received_ns);
    let mut m = model_of(&samples);
    // What perception publishes when registration fails: its error and a NaN Σ.
    let fields = EstimateFields {
        stamp_ns: t,
        frame_id: "partition",
        mode: TaskMode::PickCage,
        target_from_sensor: nalgebra::Isometry3::identity(),
        covariance: Matrix6::from_element(f64::NAN),
        method: "test",
        latency_ns: 0,
        error: Some("ICP found no correspondences"),
    };
    m.ingest(&raw(
        "perception/estimate",
        "spirit.v1.Estimate",
        estimate_to_wire(&fields).encode_to_vec(),
        t,
    ));
    let text = &m.notices["covariance"].text;
    assert!(
        text.contains("registration failed: ICP found no correspondences"),
        "{text}"
    );
    assert!(!text.contains("cannot be drawn"), "{text}");
}

#[test]
fn a_peer_that_disappears_is_an_event_and_a_notice() {
    let mut m = model_of(&good());
    m.set_alive(["sim".to_string(), "perceive".to_string()].into(), 1);
    m.set_alive(["sim".to_string()].into(), 2);
    assert!(m.notices["node perceive"].text.contains("disappeared"));
    // One event for one departure, on the link.
    let departures: Vec<_> = m
        .events
        .iter()
        .filter(|e| e.text.contains("perceive disappeared"))
        .collect();
    assert_eq!(departures.len(), 1, "{departures:?}");
    assert_eq!(departures[0].kind, EventKind::Link);
    m.set_alive(["sim".to_string(), "perceive".to_string()].into(), 3);
    assert!(!m.notices.contains_key("node perceive"));
}

#[test]
fn two_robots_with_the_same_name_are_a_notice_while_it_lasts() {
    let mut m = model_of(&good());
    let same = |n: usize| {
        std::collections::BTreeMap::from([(
            "demo".to_string(),
            std::collections::BTreeMap::from([("authority".to_string(), n)]),
        )])
    };
    m.set_same_name(same(2), 1);
    let text = &m.notices["same name authority"].text;
    assert!(
        text.contains("2 processes are node authority of robot demo") && text.contains("mix"),
        "{text}"
    );
    // Another robot's same-name trouble is its own model's notice, not this one's.
    m.set_same_name(
        std::collections::BTreeMap::from([(
            "r2".to_string(),
            std::collections::BTreeMap::from([("sim".to_string(), 2)]),
        )]),
        2,
    );
    assert!(!m.notices.contains_key("same name authority"));
    assert!(!m.notices.contains_key("same name sim"));
    assert!(
        m.events
            .filtered(&EventKind::ALL, "one process again")
            .next()
            .is_some()
    );
}

#[test]
fn missing_corrupt_and_truncated_recordings() {
    let missing = ReplayPlayer::open(std::path::Path::new("/nonexistent/x.mcap"));
    let e = missing.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("/nonexistent/x.mcap"), "{e}");
    let junk = ReplayPlayer::from_bytes("junk.mcap", b"not an mcap file at all");
    let e = junk.err().map(|e| e.to_string()).unwrap_or_default();
    assert!(
        e.contains("junk.mcap") && e.contains("not an MCAP file"),
        "{e}"
    );
    let long = messages(&SyntheticSession {
        duration_s: 4.0,
        ..SyntheticSession::default()
    });
    let bytes = to_mcap(&long).expect("mcap");
    let cut = &bytes[..bytes.len() / 2];
    let p = ReplayPlayer::from_bytes("cut.mcap", cut).expect("the prefix plays");
    assert!(p.truncated.is_some());
    assert!(
        !p.is_empty() && p.len() < long.len(),
        "{} of {}",
        p.len(),
        long.len()
    );
    let nothing = ReplayPlayer::from_bytes("head.mcap", &bytes[..40]);
    assert!(nothing.is_err());
}

/// A log time past `i64::MAX` ns was cast to a negative time: the message sorted first, the span
/// covered all of i64 and the play head's `+=` could overflow. It is skipped and counted now.
#[test]
fn a_log_time_past_the_signed_range_is_skipped_not_wrapped() {
    use spirit_core::msg::v1;
    use spirit_core::record::{Recorder, RecorderOptions};
    let mut rec = Recorder::new(std::io::Cursor::new(Vec::new()), RecorderOptions::default())
        .expect("recorder");
    let ch = rec
        .spirit_channel::<v1::Estimate>("spirit/r1/perception/estimate")
        .expect("channel");
    rec.write_mcap_times(ch, 1_000_000_000, 1_000_000_000, b"")
        .expect("write");
    rec.write_mcap_times(ch, u64::MAX, u64::MAX, b"")
        .expect("write");
    let bytes = rec.finish().expect("finish").into_inner();
    let mut p = ReplayPlayer::from_bytes("far.mcap", &bytes).expect("plays");
    assert_eq!((p.len(), p.skipped), (1, 1));
    assert_eq!(p.span_ns(), (1_000_000_000, 1_000_000_000));
    let mut model = model_of(&[]);
    p.speed = 4.0;
    p.position_ns = i64::MAX - 10;
    p.advance(1e9, &mut model);
    assert_eq!(
        p.position_ns, 1_000_000_000,
        "clamped to the end, no overflow"
    );
}

/// The authority side's `scene` draws the fixture target and the glyphs while it is current; a
/// garbage one is refused by name; once estimates run a second ahead of it (its publisher
/// stopped) the console derives them again, as it does for recordings made before the topic.
#[test]
fn the_scene_topic_is_drawn_while_current_and_derived_after() {
    use spirit_core::viewer::SceneContent;
    let samples = good();
    let t = samples.last().map_or(0, |s| s.received_ns);
    let mut m = model_of(&samples);
    let derived = m
        .scene
        .fixture_target()
        .expect("a target from the synthetic session");
    let target = derived * nalgebra::Isometry3::translation(0.0, 0.0, 0.25);
    let partition = m.scene.perceived_world_from_partition().expect("partition");
    let newest = m.scene.estimate.as_ref().map_or(t, |e| e.input.stamp_ns);
    let cov = Matrix6::from_diagonal(&nalgebra::Vector6::new(
        4e-6, 1e-6, 9e-6, 1e-4, 4e-4, 2.5e-5,
    ));
    let content = SceneContent::of(t + 1, newest, partition, target, Some(&cov), 3.0);
    m.ingest(&raw(
        "scene",
        "foxglove.SceneUpdate",
        content.to_scene_update().encode_to_vec(),
        t + 1,
    ));
    let drawn = m.scene.fixture_target().expect("target");
    assert!((drawn.translation.vector - target.translation.vector).norm() < 1e-12);
    let glyphs = m
        .scene
        .published_glyphs(2.0)
        .expect("the topic is current")
        .expect("valid Σ");
    let expected = content.glyphs.as_ref().expect("glyphs").translation.radii_m * (2.0 / 3.0);
    assert!((glyphs.translation.radii_m - expected).norm() < 1e-12);
    // Garbage on `scene` is refused by name; the last good one stays.
    m.ingest(&raw("scene", "foxglove.SceneUpdate", vec![0xff; 7], t + 2));
    assert_eq!(
        m.link.topics["scene"].rejected.get("garbage bytes"),
        Some(&1)
    );
    assert!(m.scene.current_scene().is_some());
    // An estimate 1.5 s after the one the scene drew: the scene is stale, the target derived.
    m.ingest(&estimate(newest + 1_500_000_000, &cov));
    assert!(m.scene.current_scene().is_none());
    assert!(m.scene.published_glyphs(2.0).is_none());
}
