//! MCAP recording (DESIGN §5, layer 8): protobuf schemas registered once per channel, chunked
//! and zstd-compressed, flushed on a timer so a crash loses at most one flush interval, and a
//! recovery that rewrites a truncated file.
//!
//! - [`Recorder`]: writes to any `Write + Seek` (a file in the CLI, memory in tests).
//! - [`recover`]: reads a truncated recording's intact prefix and writes a valid file.
//! - [`read_records`] / [`read_messages`]: every reader of recordings (recovery, replay, the
//!   console's timeline, `spirit report`) reads through them, with record lengths bounded.
//!
//! The recorder *node* (zenoh subscriptions) is `runtime::RecorderNode`.

mod read;
mod recorder;
mod recovery;
mod ros2_export;

pub use read::{MAX_RECORD_BYTES, Recorded, feed_report, read_messages, read_records};
pub use recorder::{ChannelId, Recorder, RecorderOptions};
pub use recovery::{RecoveryReport, recover};
pub use ros2_export::{Ros2Bag, export_ros2};

/// What went wrong writing or reading a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The MCAP library reported an error.
    #[error("MCAP: {0}")]
    Mcap(mcap::McapError),
    /// A message was written to a channel this recorder did not create.
    #[error("unknown channel {0}")]
    UnknownChannel(u16),
    /// Writing the file failed outside the MCAP library.
    #[error("recording: {0}")]
    Writer(String),
    /// The input has no intact MCAP header.
    #[error("not an MCAP recording (no intact header): {0}")]
    NotMcap(String),
}

// Not `#[from]`: that would also make the inner error the `source()`, and a chain printed with
// `{:#}` would say its message twice.
impl From<mcap::McapError> for RecordError {
    fn from(e: mcap::McapError) -> Self {
        Self::Mcap(e)
    }
}

#[cfg(test)]
mod tests;
