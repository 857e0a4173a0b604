//! [`Recorder`]: an MCAP writer with one schema per type and periodic flushes.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use mcap::records::MessageHeader;

use super::RecordError;

/// A channel created by [`Recorder::channel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(u16);

/// Recording settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecorderOptions {
    /// Flush (finish the open chunk and flush the writer) at least this often (ns): the most a
    /// crash can lose.
    pub flush_interval_ns: i64,
    /// Target uncompressed chunk size (bytes).
    pub chunk_size: u64,
    /// Compress chunks with zstd.
    pub compress: bool,
}

impl Default for RecorderOptions {
    /// 1 s flushes, 4 MiB chunks, zstd.
    fn default() -> Self {
        Self {
            flush_interval_ns: 1_000_000_000,
            chunk_size: 4 << 20,
            compress: true,
        }
    }
}

/// Writes messages of registered channels into an MCAP file.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    schemas: BTreeMap<String, u16>,
    channels: BTreeMap<u16, u32>,
    options: RecorderOptions,
    last_flush_ns: Option<i64>,
    bytes_written: u64,
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording (writes the header) with profile `spirit`.
    pub fn new(writer: W, options: RecorderOptions) -> Result<Self, RecordError> {
        Self::with_profile(writer, options, "spirit")
    }

    /// Starts a recording with another MCAP profile (`ros2` for rosbag2's storage).
    pub fn with_profile(
        writer: W,
        options: RecorderOptions,
        profile: &str,
    ) -> Result<Self, RecordError> {
        let compression = options.compress.then_some(mcap::Compression::Zstd);
        let writer = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(options.chunk_size))
            .profile(profile)
            .create(writer)?;
        Ok(Self {
            writer,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            options,
            last_flush_ns: None,
            bytes_written: 0,
        })
    }

    /// A channel on `topic` whose messages are `schema_name` protobuf messages described by the
    /// serialised `FileDescriptorSet` `descriptor`. Each schema is written once, however many
    /// channels use it.
    pub fn channel(
        &mut self,
        topic: &str,
        schema_name: &str,
        descriptor: &[u8],
    ) -> Result<ChannelId, RecordError> {
        let schema_id = if let Some(&id) = self.schemas.get(schema_name) {
            id
        } else {
            let id = self
                .writer
                .add_schema(schema_name, "protobuf", descriptor)?;
            self.schemas.insert(schema_name.to_string(), id);
            id
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, "protobuf", &BTreeMap::new())?;
        self.channels.insert(id, 0);
        Ok(ChannelId(id))
    }

    /// A channel of any encoding: schema `schema_name` in `schema_encoding` (e.g. `ros2msg`),
    /// messages in `message_encoding` (e.g. `cdr`), with channel `metadata`.
    pub fn foreign_channel(
        &mut self,
        topic: &str,
        (schema_name, schema_encoding, schema_data): (&str, &str, &[u8]),
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<ChannelId, RecordError> {
        let key = format!("{schema_encoding}:{schema_name}");
        let schema_id = if let Some(&id) = self.schemas.get(&key) {
            id
        } else {
            let id = self
                .writer
                .add_schema(schema_name, schema_encoding, schema_data)?;
            self.schemas.insert(key, id);
            id
        };
        let id = self
            .writer
            .add_channel(schema_id, topic, message_encoding, metadata)?;
        self.channels.insert(id, 0);
        Ok(ChannelId(id))
    }

    /// A channel for one of spirit's own message types.
    pub fn spirit_channel<M: crate::msg::schema::WireMessage>(
        &mut self,
        topic: &str,
    ) -> Result<ChannelId, RecordError> {
        self.channel(topic, M::SCHEMA_NAME, M::descriptor())
    }

    /// Appends one message (already-encoded protobuf bytes) at `log_time_ns` (receive time) and
    /// `publish_time_ns` (the message's own stamp); flushes if the interval has passed. A
    /// negative time (before 1970) is written as 0: MCAP times are unsigned.
    pub fn write(
        &mut self,
        channel: ChannelId,
        log_time_ns: i64,
        publish_time_ns: i64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        self.write_mcap_times(
            channel,
            u64::try_from(log_time_ns).unwrap_or(0),
            u64::try_from(publish_time_ns).unwrap_or(0),
            data,
        )
    }

    /// [`Self::write`] with MCAP's own unsigned times, written unchanged (`spirit recover` copies
    /// a file's times exactly, also those past `i64::MAX`).
    pub fn write_mcap_times(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let sequence = self
            .channels
            .get_mut(&channel.0)
            .ok_or(RecordError::UnknownChannel(channel.0))?;
        *sequence = sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel.0,
            sequence: *sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer.write_to_known_channel(&header, data)?;
        self.bytes_written += data.len() as u64;
        self.maybe_flush(i64::try_from(log_time_ns).unwrap_or(i64::MAX))
    }

    /// Writes a metadata record `name` (MCAP: outside any chunk; readers list it in the summary's
    /// metadata index), e.g. `spirit.session`: what the session was, for `spirit report`.
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), RecordError> {
        self.writer.write_metadata(&mcap::records::Metadata {
            name: name.to_string(),
            metadata,
        })?;
        Ok(())
    }

    /// Flushes if `flush_interval_ns` has passed since the last flush (or none happened yet).
    pub fn maybe_flush(&mut self, now_ns: i64) -> Result<(), RecordError> {
        let start = *self.last_flush_ns.get_or_insert(now_ns);
        // Saturating: a recovered file's log times may jump anywhere in the i64 range.
        if now_ns.saturating_sub(start) >= self.options.flush_interval_ns {
            self.writer.flush()?;
            self.last_flush_ns = Some(now_ns);
        }
        Ok(())
    }

    /// Message payload bytes written so far.
    pub fn bytes_written(&self) -> u64 {
        self.bytes_written
    }

    /// Writes the summary and footer and returns the underlying writer.
    pub fn finish(mut self) -> Result<W, RecordError> {
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}
