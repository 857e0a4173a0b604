//! [`read_records`]: the messages and metadata of a recording in file order, streamed from any
//! `Read + Seek` (a file of any size, memory), every record length bounded; [`read_messages`]:
//! the messages of a recording in memory. Nothing read is indexed (clippy's `indexing_slicing`
//! is denied here).

#![deny(clippy::indexing_slicing)]

use std::io::{Cursor, Read, Seek, SeekFrom};

use mcap::sans_io::LinearReaderOptions;

/// The longest record read from a recording (bytes): 64 MiB, four times the largest message
/// spirit writes (a million-point cloud, 16 MB). A recording is outside input: the `mcap`
/// crate's `MessageStream` trusts each record's length inside a chunk and reserves it before
/// checking (a 2^40 length was a 1 TiB allocation), so every reader here goes through this bound.
pub const MAX_RECORD_BYTES: usize = 64 << 20;

/// One record of a recording that a reader needs.
#[derive(Debug)]
pub enum Recorded {
    /// A message, linked to its channel and schema.
    Message(mcap::Message<'static>),
    /// A metadata record (what the writer said about the session, e.g. `spirit.session`).
    Metadata(mcap::records::Metadata),
}

/// Feeds one item of [`read_records`] into a session report: a message as a message, a metadata
/// record as metadata, a read error as where the file is cut. Here, not in `report`, which stays
/// pure and knows no MCAP.
pub fn feed_report(builder: &mut crate::report::ReportBuilder, record: &Result<Recorded, String>) {
    match record {
        Ok(Recorded::Message(m)) => builder.message(
            &m.channel.topic,
            m.channel.schema.as_ref().map(|s| s.name.as_str()),
            m.log_time,
            &m.data,
        ),
        Ok(Recorded::Metadata(m)) => builder.metadata(&m.name, &m.metadata),
        Err(e) => builder.cut(e.clone()),
    }
}

/// The messages of the MCAP file `bytes` in file order: [`read_records`] over memory, metadata
/// left out.
pub fn read_messages(
    bytes: &[u8],
    to_data_end: bool,
) -> impl Iterator<Item = Result<mcap::Message<'static>, String>> + '_ {
    read_records(Cursor::new(bytes), to_data_end).filter_map(|r| match r {
        Ok(Recorded::Message(m)) => Some(Ok(m)),
        Ok(Recorded::Metadata(_)) => None,
        Err(e) => Some(Err(e)),
    })
}

/// The messages and metadata records of the MCAP stream `source` in file order, linked to their
/// channels and schemas (the `mcap` crate's checks), with every record — inside chunks too —
/// refused beyond [`MAX_RECORD_BYTES`] (`McapError::RecordTooLarge`, naming the record's opcode
/// and length). Reads as it goes: memory holds one chunk at a time, whatever the file's size.
/// With `to_data_end` the stream ends at the data end record (no end magic needed: a recording
/// cut short ends with an error after its last intact message either way). Nothing follows an
/// error; a source that cannot be read or sought ends the stream with that error.
///
/// Drives the crate's `LinearReader` itself rather than its `MessageReader`, for two holes found
/// by fuzzing (`core/tests/fuzz.rs`) in mcap 0.26:
/// - `parse_record` (binrw) reserves a string's or map's length as read, before checking that
///   the record holds it: a mutated topic or chunk-index length reserved 4 GiB from a 20 KB file.
///   Here only schema, channel, message and metadata records are parsed, each after its length
///   prefixes are checked against the record (`check_nested_lengths`).
/// - The linear reader subtracts a record's length from what is left of an uncompressed chunk
///   without checking it (`sans_io/linear_reader.rs`): a record claiming more than its chunk
///   holds underflows — a panic where overflow checks are on. Uncompressed chunks are checked
///   first (`first_overrunning_chunk`, which seeks over compressed ones) and the reader stops
///   before such a chunk, which is then the stream's error; a panic that still escapes the
///   reader is caught and reported, so hostile input never takes the process down (to be fixed
///   upstream).
pub fn read_records<R: Read + Seek>(
    mut source: R,
    to_data_end: bool,
) -> impl Iterator<Item = Result<Recorded, String>> {
    let mut reader = mcap::sans_io::LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(MAX_RECORD_BYTES)
            .with_skip_end_magic(to_data_end)
            .with_emit_chunks(false),
    );
    let mut channels = mcap::read::ChannelAccumulator::default();
    // The reader reads only up to the first uncompressed chunk that would underflow it; that
    // chunk is the stream's error, after every record before it.
    let scanned = first_overrunning_chunk(&mut source)
        .and_then(|bad| source.seek(SeekFrom::Start(0)).map(|_| bad));
    let (limit, mut bad_chunk, mut scan_error) = match scanned {
        Ok(Some((offset, why))) => (offset, Some(why), None),
        Ok(None) => (u64::MAX, None, None),
        Err(e) => (0, None, Some(format!("reading the recording: {e}"))),
    };
    let mut input = Input {
        source,
        fed: 0,
        limit,
        exhausted: false,
    };
    let mut past_data_end = false;
    let mut done = false;
    std::iter::from_fn(move || {
        if let Some(e) = scan_error.take() {
            done = true;
            return Some(Err(e));
        }
        if done {
            return None;
        }
        let item = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            next_record(
                &mut reader,
                &mut channels,
                &mut input,
                &mut past_data_end,
                to_data_end,
            )
        })) {
            Ok(None) => bad_chunk.take().map(Err),
            // The reader ran out of the bytes it was given: the bad chunk is why.
            Ok(Some(Err(e))) if input.exhausted => Some(Err(bad_chunk.take().unwrap_or(e))),
            Ok(next) => next,
            Err(_) => Some(Err(
                "malformed chunk: a record is longer than the chunk that holds it".to_string(),
            )),
        };
        done = !matches!(item, Some(Ok(_)));
        item
    })
}

/// What the reader is fed from: the source, how much of it was fed, where feeding stops.
struct Input<R> {
    source: R,
    fed: u64,
    limit: u64,
    /// Every byte up to the limit (or the end of the source) was fed.
    exhausted: bool,
}

impl<R: Read> Input<R> {
    /// Fills `buf` as far as the source and the limit allow; the count read.
    fn fill(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let room = usize::try_from(self.limit.saturating_sub(self.fed)).unwrap_or(usize::MAX);
        let want = buf.len().min(room);
        let mut got = 0;
        while got < want {
            let Some(rest) = buf.get_mut(got..want) else {
                break;
            };
            match self.source.read(rest) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        self.fed += got as u64;
        if got < buf.len() {
            self.exhausted = true;
        }
        Ok(got)
    }
}

/// The next message or metadata record: feeds the input to the reader as it asks, files schemas
/// and channels, skips every other record unparsed.
fn next_record<R: Read>(
    reader: &mut mcap::sans_io::LinearReader,
    channels: &mut mcap::read::ChannelAccumulator<'static>,
    input: &mut Input<R>,
    past_data_end: &mut bool,
    to_data_end: bool,
) -> Option<Result<Recorded, String>> {
    use mcap::records::{Record, op};
    use mcap::sans_io::LinearReadEvent;
    loop {
        let event = match reader.next_event()? {
            Ok(e) => e,
            // With `to_data_end`, what follows the data end (a summary cut short) is not read.
            Err(_) if *past_data_end && to_data_end => return None,
            Err(e) => return Some(Err(e.to_string())),
        };
        match event {
            LinearReadEvent::ReadRequest(need) => {
                let got = match input.fill(reader.insert(need)) {
                    Ok(n) => n,
                    Err(e) => return Some(Err(format!("reading the recording: {e}"))),
                };
                reader.notify_read(got);
            }
            LinearReadEvent::Record { opcode, data } => {
                if opcode == op::DATA_END {
                    // The reader does not say whether it is inside a chunk: the rest is still
                    // read, and a message after a data end record is an error, not dropped.
                    *past_data_end = true;
                    continue;
                }
                if *past_data_end {
                    if opcode == op::MESSAGE {
                        return Some(Err(
                            "a message record follows the data end record".to_string()
                        ));
                    }
                    continue;
                }
                if !matches!(
                    opcode,
                    op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA
                ) {
                    continue;
                }
                if let Err(e) = check_nested_lengths(opcode, data) {
                    return Some(Err(e));
                }
                let record = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => return Some(Err(e.to_string())),
                };
                match record {
                    Record::Schema { header, data } => {
                        let data = std::borrow::Cow::Owned(data.into_owned());
                        if let Err(e) = channels.add_schema(header, data) {
                            return Some(Err(e.to_string()));
                        }
                    }
                    Record::Channel(channel) => {
                        if let Err(e) = channels.add_channel(channel) {
                            return Some(Err(e.to_string()));
                        }
                    }
                    Record::Message { header, data } => {
                        let Some(channel) = channels.get(header.channel_id) else {
                            return Some(Err(format!(
                                "message {} is on channel {}, which no channel record declared",
                                header.sequence, header.channel_id
                            )));
                        };
                        return Some(Ok(Recorded::Message(mcap::Message {
                            channel,
                            sequence: header.sequence,
                            log_time: header.log_time,
                            publish_time: header.publish_time,
                            data: std::borrow::Cow::Owned(data.into_owned()),
                        })));
                    }
                    Record::Metadata(metadata) => return Some(Ok(Recorded::Metadata(metadata))),
                    _ => {}
                }
            }
        }
    }
}

/// Checks that every length prefix inside a schema, channel or message record fits in what is
/// left of the record (MCAP spec: strings and byte arrays are a u32 length then the bytes; a
/// map is a u32 byte length then key/value strings), so parsing reserves no more than the
/// record's own size.
fn check_nested_lengths(opcode: u8, body: &[u8]) -> Result<(), String> {
    use mcap::records::op;
    let name = match opcode {
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::METADATA => "metadata",
        _ => "message",
    };
    let mut at = 0usize;
    let fixed = |at: &mut usize, n: usize| -> Result<(), String> {
        if body.len() - *at < n {
            return Err(format!("{name} record of {} bytes ends early", body.len()));
        }
        *at += n;
        Ok(())
    };
    // A u32 length, then that many bytes: returns the bytes' range.
    let u32_at = |at: usize| -> Option<usize> {
        let b: [u8; 4] = body.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(u32::from_le_bytes(b) as usize)
    };
    let prefixed = |at: &mut usize, field: &str| -> Result<std::ops::Range<usize>, String> {
        let Some(len) = u32_at(*at) else {
            return Err(format!("{name} record ends before its {field} length"));
        };
        let start = *at + 4;
        if body.len() - start < len {
            return Err(format!(
                "{name} record: {field} claims {len} bytes, {} are left",
                body.len() - start
            ));
        }
        *at = start + len;
        Ok(start..start + len)
    };
    match opcode {
        op::SCHEMA => {
            fixed(&mut at, 2)?;
            prefixed(&mut at, "name")?;
            prefixed(&mut at, "encoding")?;
            prefixed(&mut at, "data")?;
        }
        op::CHANNEL => {
            fixed(&mut at, 4)?;
            prefixed(&mut at, "topic")?;
            prefixed(&mut at, "message encoding")?;
            let map = prefixed(&mut at, "metadata")?;
            check_string_map(map, name, u32_at)?;
        }
        op::METADATA => {
            prefixed(&mut at, "name")?;
            let map = prefixed(&mut at, "metadata")?;
            check_string_map(map, name, u32_at)?;
        }
        _ => fixed(&mut at, 2 + 4 + 8 + 8)?,
    }
    Ok(())
}

/// Checks that the key/value strings of a string map (`body[map]`) each fit in the map.
fn check_string_map(
    map: std::ops::Range<usize>,
    record: &str,
    u32_at: impl Fn(usize) -> Option<usize>,
) -> Result<(), String> {
    let mut inner = map.start;
    while inner < map.end {
        for field in ["metadata key", "metadata value"] {
            let Some(len) = u32_at(inner).filter(|_| inner + 4 <= map.end) else {
                return Err(format!("{record} record: {field} runs past the metadata"));
            };
            if map.end - (inner + 4) < len {
                return Err(format!(
                    "{record} record: {field} claims {len} bytes, {} are left in the metadata",
                    map.end - (inner + 4)
                ));
            }
            inner += 4 + len;
        }
    }
    Ok(())
}

/// The file offset of the first top-level uncompressed chunk whose records claim more than the
/// chunk holds, and why. Walks the top-level records (MCAP spec: magic, then opcode u8, length
/// u64, body), seeking over every body but an uncompressed chunk's record headers; stops quietly
/// where that framing itself is broken (the reader reports it). Only a failing source is an
/// error.
fn first_overrunning_chunk<R: Read + Seek>(
    source: &mut R,
) -> std::io::Result<Option<(u64, String)>> {
    let file_len = source.seek(SeekFrom::End(0))?;
    // `buf.len()` bytes at `at` into `buf`; false past the end.
    let bytes_at = |source: &mut R, at: u64, buf: &mut [u8]| -> std::io::Result<bool> {
        if at
            .checked_add(buf.len() as u64)
            .is_none_or(|e| e > file_len)
        {
            return Ok(false);
        }
        source.seek(SeekFrom::Start(at))?;
        source.read_exact(buf)?;
        Ok(true)
    };
    let u64_at = |source: &mut R, at: u64| -> std::io::Result<Option<u64>> {
        let mut b = [0u8; 8];
        Ok(bytes_at(source, at, &mut b)?.then(|| u64::from_le_bytes(b)))
    };
    let mut at = 8u64;
    while at < file_len {
        let mut head = [0u8; 9];
        if !bytes_at(source, at, &mut head)? {
            return Ok(None);
        }
        let [opcode, len @ ..] = head;
        let len = u64::from_le_bytes(len);
        let body = at + 9;
        let Some(end) = body.checked_add(len).filter(|&e| e <= file_len) else {
            return Ok(None);
        };
        if opcode == mcap::records::op::CHUNK {
            // start u64, end u64, uncompressed size u64, crc u32, compression string, records.
            let mut compression_len = [0u8; 4];
            if !bytes_at(source, body + 28, &mut compression_len)? {
                return Ok(None);
            }
            let compression_len = u64::from(u32::from_le_bytes(compression_len));
            let records_len_at = body + 32 + compression_len;
            if compression_len == 0 && records_len_at + 8 <= end {
                let Some(records_len) = u64_at(source, records_len_at)? else {
                    return Ok(None);
                };
                let records = records_len_at + 8;
                let Some(records_end) = records.checked_add(records_len).filter(|&e| e <= end)
                else {
                    return Ok(None);
                };
                let mut inner = records;
                while inner < records_end {
                    let left = records_end - inner;
                    let claimed = if left >= 9 {
                        u64_at(source, inner + 1)?
                    } else {
                        None
                    };
                    match claimed {
                        Some(n) if n <= left - 9 => inner += 9 + n,
                        _ => {
                            return Ok(Some((
                                at,
                                format!(
                                    "malformed chunk at byte {at}: a record at byte {inner} claims \
                                     {} bytes, {} are left in the chunk",
                                    claimed.map_or_else(|| "more".to_string(), |n| n.to_string()),
                                    left.saturating_sub(9)
                                ),
                            )));
                        }
                    }
                }
            }
        }
        at = end;
    }
    Ok(None)
}
