//! [`recover`]: salvaging a recording cut short (a crash, `kill -9`, a full disk).

use std::collections::BTreeMap;
use std::io::Cursor;

use super::{RecordError, Recorder, RecorderOptions};

/// What [`recover`] salvaged.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoveryReport {
    /// Messages copied into the new file.
    pub messages: u64,
    /// Channels that had at least one message.
    pub channels: usize,
    /// Log time of the last recovered message (ns), if any.
    pub last_log_time_ns: Option<u64>,
    /// Why reading stopped early (`None` if the input was complete).
    pub stopped_by: Option<String>,
}

/// Reads every message of the intact prefix of `input` (an MCAP file, possibly truncated
/// anywhere) and writes them, with their channels and schemas, into a complete new recording.
pub fn recover(input: &[u8]) -> Result<(Vec<u8>, RecoveryReport), RecordError> {
    if !input.starts_with(mcap::MAGIC) {
        return Err(RecordError::NotMcap(
            "the file does not start with the MCAP magic bytes".into(),
        ));
    }
    let stream = super::read_messages(input, true);
    let mut out = Recorder::new(
        Cursor::new(Vec::new()),
        RecorderOptions {
            flush_interval_ns: i64::MAX,
            ..RecorderOptions::default()
        },
    )?;
    let mut channel_map = BTreeMap::new();
    let mut report = RecoveryReport {
        messages: 0,
        channels: 0,
        last_log_time_ns: None,
        stopped_by: None,
    };
    for item in stream {
        let message = match item {
            Ok(m) => m,
            Err(e) => {
                report.stopped_by = Some(e);
                break;
            }
        };
        let ch = &message.channel;
        let id = if let Some(&id) = channel_map.get(&ch.id) {
            id
        } else {
            let (name, data) = ch
                .schema
                .as_ref()
                .map_or(("", &[][..]), |s| (s.name.as_str(), s.data.as_ref()));
            let id = out.channel(&ch.topic, name, data)?;
            channel_map.insert(ch.id, id);
            id
        };
        out.write_mcap_times(id, message.log_time, message.publish_time, &message.data)?;
        report.messages += 1;
        report.last_log_time_ns = Some(message.log_time);
    }
    report.channels = channel_map.len();
    Ok((out.finish()?.into_inner(), report))
}
