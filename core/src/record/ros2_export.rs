//! [`export_ros2`]: a spirit recording as a rosbag2 bag (issue #17, "ROS 2 recordings"): the
//! MCAP storage rosbag2 writes — profile `ros2`, one `ros2msg` schema per type (the `.msg` text
//! with its dependencies), `cdr` messages, channel metadata `offered_qos_profiles` and
//! `topic_type_hash` — and the bag's `metadata.yaml` (version 9), so `ros2 bag info/play`,
//! rosbags and mcap-ros2-support open it. Each spirit message becomes what `spirit ros2` would
//! publish (`ros2::link::to_ros`, every authority state kept); topics it does not map are left
//! out and counted.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::Cursor;

use super::{ChannelId, RecordError, Recorder, RecorderOptions, read_messages};
use crate::msg::{RawSample, Topic};
use crate::ros2::key::Reliability;
use crate::ros2::link::{Outlet, Ros2Config, to_ros};
use crate::ros2::type_hash::{rihs01, ros2msg_schema};
use crate::viewer::decode;

/// A bag in memory: the MCAP file and its `metadata.yaml`.
#[derive(Debug, Clone)]
pub struct Ros2Bag {
    /// The MCAP storage file's bytes.
    pub mcap: Vec<u8>,
    /// `metadata.yaml`, naming the storage file `file_name`.
    pub metadata_yaml: String,
    /// Messages written, by ROS topic.
    pub written: BTreeMap<String, u64>,
    /// Input messages left out (no ROS counterpart, or refused), by spirit topic.
    pub skipped: BTreeMap<String, u64>,
    /// The input's read error, if it ended early (a truncated recording).
    pub input_error: Option<String>,
}

/// rosbag2's `offered_qos_profiles` YAML for one publisher with `reliability` and keep-last
/// `depth` (volatile, default deadline, lifespan and liveliness).
fn offered_qos(reliability: Reliability, depth: u32) -> String {
    let r = match reliability {
        Reliability::Reliable => "reliable",
        Reliability::BestEffort => "best_effort",
    };
    let infinite = "\n    sec: 9223372036\n    nsec: 854775807";
    format!(
        "- history: keep_last\n  depth: {depth}\n  reliability: {r}\n  durability: volatile\n  \
         deadline:{infinite}\n  lifespan:{infinite}\n  liveliness: automatic\n  \
         liveliness_lease_duration:{infinite}\n  avoid_ros_namespace_conventions: false"
    )
}

/// Converts `input` (a spirit MCAP recording) into a bag whose storage file is `file_name`.
pub fn export_ros2(
    input: &[u8],
    config: &Ros2Config,
    file_name: &str,
) -> Result<Ros2Bag, RecordError> {
    config
        .validate()
        .map_err(|e| RecordError::Writer(format!("ROS 2 config: {e}")))?;
    let options = RecorderOptions {
        flush_interval_ns: i64::MAX,
        ..RecorderOptions::default()
    };
    let mut bag = Recorder::with_profile(Cursor::new(Vec::new()), options, "ros2")?;
    let outlets = config.outlets();
    let mut channels: BTreeMap<Outlet, (ChannelId, String)> = BTreeMap::new();
    let mut types: BTreeMap<String, (&'static str, String, String)> = BTreeMap::new();
    let mut written: BTreeMap<String, u64> = BTreeMap::new();
    let mut skipped: BTreeMap<String, u64> = BTreeMap::new();
    let (mut first_ns, mut last_ns) = (u64::MAX, 0u64);
    let mut input_error = None;
    for m in read_messages(input, false) {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                input_error = Some(e);
                break;
            }
        };
        let key = m.channel.topic.clone();
        // The robot is the key's second segment: a recording holds one robot's topics.
        let mut parts = key.splitn(3, '/');
        let (Some("spirit"), Some(robot), Some(suffix)) =
            (parts.next(), parts.next(), parts.next())
        else {
            *skipped.entry(key).or_insert(0) += 1;
            continue;
        };
        let sample = RawSample {
            key: key.clone(),
            schema: m.channel.schema.as_ref().map(|s| s.name.clone()),
            payload: m.data.to_vec(),
            received_ns: i64::try_from(m.log_time).unwrap_or(i64::MAX),
        };
        let converted = Topic::from_suffix(suffix)
            .and_then(|t| decode(t, sample.schema.as_deref(), &sample.payload).ok())
            .and_then(|d| to_ros(config, robot, &d));
        let Some((outlet, cdr)) = converted else {
            *skipped.entry(suffix.to_string()).or_insert(0) += 1;
            continue;
        };
        let Some(&(_, topic, type_name, qos)) = outlets.iter().find(|o| o.0 == outlet) else {
            *skipped.entry(suffix.to_string()).or_insert(0) += 1;
            continue;
        };
        let (id, topic) = match channels.entry(outlet) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(v) => {
                let schema =
                    ros2msg_schema(type_name).map_err(|e| RecordError::Writer(e.to_string()))?;
                let hash = rihs01(type_name).map_err(|e| RecordError::Writer(e.to_string()))?;
                let qos_yaml = offered_qos(qos.reliability, qos.depth);
                let metadata = BTreeMap::from([
                    ("offered_qos_profiles".to_string(), qos_yaml.clone()),
                    ("topic_type_hash".to_string(), hash.clone()),
                ]);
                let id = bag.foreign_channel(
                    topic,
                    (type_name, "ros2msg", schema.as_bytes()),
                    "cdr",
                    &metadata,
                )?;
                types.insert(topic.to_string(), (type_name, hash, qos_yaml));
                v.insert((id, topic.to_string()))
            }
        };
        bag.write_mcap_times(*id, m.log_time, m.publish_time, &cdr)?;
        *written.entry(topic.clone()).or_insert(0) += 1;
        first_ns = first_ns.min(m.log_time);
        last_ns = last_ns.max(m.log_time);
    }
    let mcap = bag.finish()?.into_inner();
    let total: u64 = written.values().sum();
    let first_ns = if total == 0 { 0 } else { first_ns };
    let duration = last_ns.saturating_sub(first_ns);
    let mut yaml = String::from("rosbag2_bagfile_information:\n");
    let _ = write!(
        yaml,
        "  version: 9\n  storage_identifier: mcap\n  duration:\n    nanoseconds: {duration}\n  \
         starting_time:\n    nanoseconds_since_epoch: {first_ns}\n  message_count: {total}\n  \
         topics_with_message_count:\n"
    );
    for (topic, n) in &written {
        let (type_name, hash, qos) = &types[topic];
        let qos_indented = qos.replace('\n', "\n        ");
        let _ = write!(
            yaml,
            "    - topic_metadata:\n        name: {topic}\n        type: {type_name}\n        \
             serialization_format: cdr\n        offered_qos_profiles:\n        {qos_indented}\n        \
             type_description_hash: {hash}\n      message_count: {n}\n"
        );
    }
    let _ = write!(
        yaml,
        "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n    - \
         {file_name}\n  files:\n    - path: {file_name}\n      starting_time:\n        \
         nanoseconds_since_epoch: {first_ns}\n      duration:\n        nanoseconds: {duration}\n      \
         message_count: {total}\n  custom_data: ~\n  ros_distro: spirit\n"
    );
    Ok(Ros2Bag {
        mcap,
        metadata_yaml: yaml,
        written,
        skipped,
        input_error,
    })
}
