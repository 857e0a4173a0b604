use std::io::{Cursor, Seek, SeekFrom, Write};
use std::sync::{Arc, Mutex};

use foxglove::Encode as _;
use mcap::read::MessageStream;
use nalgebra::{Isometry3, Matrix6, Point3};
use prost::Message;

use super::*;
use crate::msg::cloud::cloud_to_foxglove;
use crate::msg::convert::{EstimateFields, estimate_to_wire, wrench_to_wire};
use crate::msg::v1;
use crate::task_mode::TaskMode;

/// A `Write + Seek` whose bytes the test can read while the recorder still owns it, as a
/// `kill -9` would leave them on disk.
#[derive(Clone, Default)]
struct SharedFile(Arc<Mutex<Cursor<Vec<u8>>>>);

impl Write for SharedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0
            .lock()
            .map_err(|_| std::io::Error::other("poisoned"))?
            .write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for SharedFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.0
            .lock()
            .map_err(|_| std::io::Error::other("poisoned"))?
            .seek(pos)
    }
}

impl SharedFile {
    fn snapshot(&self) -> Vec<u8> {
        self.0
            .lock()
            .map(|c| c.get_ref().clone())
            .unwrap_or_default()
    }
}

fn estimate_bytes(k: i64) -> Vec<u8> {
    estimate_to_wire(&EstimateFields {
        stamp_ns: k * 1_000_000,
        frame_id: "partition/grasp_valve",
        mode: TaskMode::GraspValve,
        target_from_sensor: Isometry3::translation(0.001 * k as f64, 0.0, 0.0),
        covariance: Matrix6::identity() * 1e-4,
        method: "ransac+icp",
        latency_ns: 1,
        error: None,
    })
    .encode_to_vec()
}

#[test]
fn recordings_read_back_with_schemas_written_once() {
    let mut rec =
        Recorder::new(Cursor::new(Vec::new()), RecorderOptions::default()).expect("header");
    let est = rec
        .spirit_channel::<v1::Estimate>("spirit/r1/perception/estimate")
        .expect("channel");
    let est2 = rec
        .spirit_channel::<v1::Estimate>("spirit/r1/perception/estimate_raw")
        .expect("channel");
    let wrench = rec
        .spirit_channel::<v1::Wrench>("spirit/r1/cmd/wrench")
        .expect("channel");
    let schema = foxglove::messages::PointCloud::get_schema().expect("foxglove schema");
    let points = rec
        .channel("spirit/r1/sensor/points", &schema.name, &schema.data)
        .expect("channel");
    let cloud =
        crate::cloud::PointCloud::new("sensor", vec![Point3::new(1.0, 2.0, 3.0)]).with_stamp_ns(5);
    for k in 0..100 {
        rec.write(est, k * 1_000_000, k * 1_000_000, &estimate_bytes(k))
            .expect("write");
        rec.write(est2, k * 1_000_000, k * 1_000_000, &estimate_bytes(k))
            .expect("write");
        let w = wrench_to_wire(k, "world", &nalgebra::Vector6::repeat(k as f64)).encode_to_vec();
        rec.write(wrench, k * 1_000_000, k, &w).expect("write");
    }
    rec.write(
        points,
        0,
        5,
        &foxglove::messages::PointCloud::encode_to_vec(&cloud_to_foxglove(&cloud)),
    )
    .expect("write");
    let bytes = rec.finish().expect("finish").into_inner();
    let summary = mcap::Summary::read(&bytes)
        .expect("readable")
        .expect("has a summary");
    assert_eq!(
        summary.schemas.len(),
        3,
        "Estimate, Wrench, PointCloud: each once"
    );
    assert_eq!(summary.channels.len(), 4);
    let mut count = 0;
    for m in MessageStream::new(&bytes).expect("stream") {
        let m = m.expect("message");
        let schema = m.channel.schema.as_ref().expect("schema");
        assert_eq!(schema.encoding, "protobuf");
        if schema.name == "spirit.v1.Estimate" {
            let e = v1::Estimate::decode(m.data.as_ref()).expect("decodes");
            assert_eq!(e.covariance.len(), 36);
        }
        count += 1;
    }
    assert_eq!(count, 301);
}

#[test]
fn a_recording_cut_short_recovers_every_message_up_to_the_last_flush() {
    let file = SharedFile::default();
    let options = RecorderOptions {
        flush_interval_ns: 100_000_000,
        ..RecorderOptions::default()
    };
    let mut rec = Recorder::new(file.clone(), options).expect("header");
    let ch = rec
        .spirit_channel::<v1::Estimate>("spirit/r1/perception/estimate")
        .expect("channel");
    // 1 kHz for 2.55 s of sim time, then "kill -9": the bytes on disk are whatever was written.
    let mut crashed = Vec::new();
    for k in 0..2550 {
        rec.write(ch, k * 1_000_000, k * 1_000_000, &estimate_bytes(k))
            .expect("write");
        if k == 2549 {
            crashed = file.snapshot();
        }
    }
    drop(rec);
    let (fixed, report) = recover(&crashed).expect("recovers");
    // Flushes happen every 100 ms of log time: everything logged before 2.5 s is on disk.
    assert!(report.messages >= 2500, "{report:?}");
    assert!(report.messages <= 2550);
    assert!(report.stopped_by.is_some(), "the input was truncated");
    // The recovered file is complete and its messages are the originals, in order.
    let mut k = 0i64;
    for m in MessageStream::new(&fixed).expect("complete file") {
        let m = m.expect("message");
        assert_eq!(m.data.as_ref(), estimate_bytes(k).as_slice());
        k += 1;
    }
    assert_eq!(k as u64, report.messages);
    // Cut anywhere: recovery never fails once the header is intact, and never invents data.
    for cut in (crashed.len() / 7..crashed.len()).step_by(crashed.len() / 7 + 1) {
        let (_, r) = recover(&crashed[..cut]).expect("recovers a prefix");
        assert!(r.messages <= report.messages);
    }
    assert!(matches!(
        recover(b"not an mcap file"),
        Err(RecordError::NotMcap(_))
    ));
}

/// `spirit recover` copies MCAP's unsigned times exactly: a log time past `i64::MAX` was cast to a
/// negative i64 and written as 0 (and a jump across the range overflowed the flush clock).
#[test]
fn recovery_keeps_log_times_past_the_signed_range() {
    let mut rec =
        Recorder::new(Cursor::new(Vec::new()), RecorderOptions::default()).expect("header");
    let ch = rec
        .spirit_channel::<v1::Estimate>("spirit/r1/perception/estimate")
        .expect("channel");
    let times = [5, u64::MAX - 1, 7, (1 << 63) + 3];
    for (k, t) in times.iter().enumerate() {
        rec.write_mcap_times(ch, *t, *t, &estimate_bytes(k as i64))
            .expect("write");
    }
    let file = rec.finish().expect("finish").into_inner();
    let (fixed, report) = recover(&file).expect("recovers");
    assert_eq!(report.messages, 4);
    let got: Vec<(u64, u64)> = MessageStream::new(&fixed)
        .expect("complete file")
        .map(|m| m.map(|m| (m.log_time, m.publish_time)).expect("message"))
        .collect();
    assert_eq!(got, times.map(|t| (t, t)).to_vec());
}

/// An uncompressed one-message MCAP whose message record inside the chunk claims `len` bytes.
fn mcap_with_message_length(len: u64) -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(Cursor::new(Vec::new()))
        .expect("writer");
    let channel = w
        .add_channel(
            0,
            "spirit/r/test",
            "raw",
            &std::collections::BTreeMap::new(),
        )
        .expect("channel");
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: channel,
            sequence: 1,
            log_time: 5,
            publish_time: 5,
        },
        b"HOSTILE-PAYLOAD",
    )
    .expect("message");
    w.finish().expect("finish");
    let mut bytes = w.into_inner().into_inner();
    let at = bytes
        .windows(15)
        .position(|x| x == b"HOSTILE-PAYLOAD")
        .expect("payload in the chunk");
    // opcode(1) length(8) channel(2) sequence(4) log time(8) publish time(8), then the data.
    let record = at - 31;
    assert_eq!(bytes[record], 0x05, "a message record");
    bytes[record + 1..record + 9].copy_from_slice(&len.to_le_bytes());
    bytes
}

#[test]
fn a_record_length_beyond_the_bound_is_an_error_not_an_allocation() {
    // Issue #15: a 2^40 length inside a chunk was reserved before it was checked (1 TiB).
    // channel (2) + sequence (4) + log and publish times (16) + the 15-byte payload.
    let good = mcap_with_message_length(22 + 15);
    let read: Vec<_> = read_messages(&good, false).collect();
    assert_eq!(read.len(), 1, "the unmodified file reads");
    assert_eq!(
        read[0].as_ref().expect("message").data.as_ref(),
        b"HOSTILE-PAYLOAD"
    );
    // Beyond the bound, and within it but past the chunk's end (the `mcap` crate's reader
    // underflows its chunk counter there: a panic with overflow checks, caught and reported).
    for len in [1u64 << 40, u64::MAX, MAX_RECORD_BYTES as u64 + 1, 1000] {
        let hostile = mcap_with_message_length(len);
        let errors: Vec<String> = read_messages(&hostile, false)
            .filter_map(Result::err)
            .collect();
        assert_eq!(errors.len(), 1, "{len}: {errors:?}");
        let (report_bytes, report) = recover(&hostile).expect("recovery reports, never aborts");
        assert_eq!(report.messages, 0, "{len}");
        assert!(report.stopped_by.is_some(), "{len}");
        assert!(report_bytes.starts_with(mcap::MAGIC));
    }
}

#[test]
fn a_chunk_record_overrunning_its_chunk_is_named_by_offset_without_a_panic() {
    // Within the length bound but past the chunk's end: the `mcap` reader would underflow; the
    // chunk is found first and is the error, with its offset.
    let hostile = mcap_with_message_length(1000);
    let errors: Vec<String> = read_messages(&hostile, false)
        .filter_map(Result::err)
        .collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("malformed chunk at byte") && errors[0].contains("claims 1000 bytes"),
        "{errors:?}"
    );
}

#[test]
fn a_string_length_beyond_its_record_is_an_error_not_a_4_gib_reservation() {
    // Found by `core/tests/fuzz.rs`: mcap's parser reserved a string's length as read.
    let good = mcap_with_message_length(22 + 15);
    let topic = b"spirit/r/test";
    let at = good
        .windows(topic.len())
        .position(|x| x == topic)
        .expect("topic in the file");
    let mut hostile = good.clone();
    hostile[at - 4..at].copy_from_slice(&u32::MAX.to_le_bytes());
    let items: Vec<_> = read_messages(&hostile, false).collect();
    let errors: Vec<&String> = items.iter().filter_map(|r| r.as_ref().err()).collect();
    assert_eq!(errors.len(), 1, "{items:?}");
    assert!(
        errors[0].contains("topic claims 4294967295 bytes"),
        "{errors:?}"
    );
}
