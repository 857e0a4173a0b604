//! [`read_messages`]: the messages of a recording in file order, every record length bounded.
//! Nothing read is indexed (clippy's `indexing_slicing` is denied here).

#![deny(clippy::indexing_slicing)]

use mcap::sans_io::LinearReaderOptions;

/// The longest record read from a recording (bytes): 64 MiB, four times the largest message
/// spirit writes (a million-point cloud, 16 MB). A recording is outside input: the `mcap`
/// crate's `MessageStream` trusts each record's length inside a chunk and reserves it before
/// checking (a 2^40 length was a 1 TiB allocation), so every reader here goes through this bound.
pub const MAX_RECORD_BYTES: usize = 64 << 20;

/// The messages of the MCAP file `bytes` in file order, linked to their channels and schemas
/// (the `mcap` crate's checks), with every record — inside chunks too — refused beyond
/// [`MAX_RECORD_BYTES`] (`McapError::RecordTooLarge`, naming the record's opcode and length).
/// With `to_data_end` the stream ends at the data end record (no end magic needed: a recording
/// cut short ends with an error after its last intact message either way). Nothing follows an
/// error.
///
/// Drives the crate's `LinearReader` itself rather than its `MessageReader`, for two holes found
/// by fuzzing (`core/tests/fuzz.rs`) in mcap 0.26:
/// - `parse_record` (binrw) reserves a string's or map's length as read, before checking that
///   the record holds it: a mutated topic or chunk-index length reserved 4 GiB from a 20 KB file.
///   Here only schema, channel and message records are parsed (nothing else is needed for the
///   messages), each after its length prefixes are checked against the record
///   (`check_nested_lengths`).
/// - The linear reader subtracts a record's length from what is left of an uncompressed chunk
///   without checking it (`sans_io/linear_reader.rs`): a record claiming more than its chunk
///   holds underflows — a panic where overflow checks are on. Uncompressed chunks are checked
///   first (`first_overrunning_chunk`) and the reader stops before such a chunk, which is then
///   the stream's error; a panic that still escapes the reader is caught and reported, so
///   hostile input never takes the process down (to be fixed upstream).
pub fn read_messages(
    bytes: &[u8],
    to_data_end: bool,
) -> impl Iterator<Item = Result<mcap::Message<'static>, String>> + '_ {
    let mut reader = mcap::sans_io::LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_record_length_limit(MAX_RECORD_BYTES)
            .with_skip_end_magic(to_data_end)
            .with_emit_chunks(false),
    );
    let mut channels = mcap::read::ChannelAccumulator::default();
    // The reader reads only up to the first uncompressed chunk that would underflow it; that
    // chunk is the stream's error, after every message before it.
    let bad_chunk = first_overrunning_chunk(bytes);
    let bytes = match &bad_chunk {
        Some((offset, _)) => bytes.get(..*offset).unwrap_or_default(),
        None => bytes,
    };
    let mut bad_chunk = bad_chunk.map(|(_, why)| why);
    let mut fed = 0usize;
    let mut past_data_end = false;
    let mut done = false;
    std::iter::from_fn(move || {
        if done {
            return None;
        }
        let item = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            next_message(
                &mut reader,
                &mut channels,
                bytes,
                &mut fed,
                &mut past_data_end,
                to_data_end,
            )
        })) {
            Ok(None) => bad_chunk.take().map(Err),
            // The reader ran out of the bytes it was given: the bad chunk is why.
            Ok(Some(Err(e))) if fed == bytes.len() => Some(Err(bad_chunk.take().unwrap_or(e))),
            Ok(next) => next,
            Err(_) => Some(Err(
                "malformed chunk: a record is longer than the chunk that holds it".to_string(),
            )),
        };
        done = !matches!(item, Some(Ok(_)));
        item
    })
}

/// The next message: feeds `bytes` to the reader as it asks, files schemas and channels, skips
/// every other record unparsed.
fn next_message(
    reader: &mut mcap::sans_io::LinearReader,
    channels: &mut mcap::read::ChannelAccumulator<'static>,
    bytes: &[u8],
    fed: &mut usize,
    past_data_end: &mut bool,
    to_data_end: bool,
) -> Option<Result<mcap::Message<'static>, String>> {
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
                let chunk = bytes.get(*fed..).unwrap_or_default();
                let chunk = chunk.get(..need.min(chunk.len())).unwrap_or_default();
                reader.insert(chunk.len()).copy_from_slice(chunk);
                reader.notify_read(chunk.len());
                *fed += chunk.len();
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
                if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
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
                        return Some(Ok(mcap::Message {
                            channel,
                            sequence: header.sequence,
                            log_time: header.log_time,
                            publish_time: header.publish_time,
                            data: std::borrow::Cow::Owned(data.into_owned()),
                        }));
                    }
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
            let mut inner = map.start;
            while inner < map.end {
                for field in ["metadata key", "metadata value"] {
                    let Some(len) = u32_at(inner).filter(|_| inner + 4 <= map.end) else {
                        return Err(format!("channel record: {field} runs past the metadata"));
                    };
                    if map.end - (inner + 4) < len {
                        return Err(format!(
                            "channel record: {field} claims {len} bytes, {} are left in the metadata",
                            map.end - (inner + 4)
                        ));
                    }
                    inner += 4 + len;
                }
            }
        }
        _ => fixed(&mut at, 2 + 4 + 8 + 8)?,
    }
    Ok(())
}

/// The file offset of the first top-level uncompressed chunk whose records claim more than the
/// chunk holds, and why. Walks the top-level records (MCAP spec: magic, then opcode u8, length
/// u64, body); stops quietly where that framing itself is broken (the reader reports it).
fn first_overrunning_chunk(bytes: &[u8]) -> Option<(usize, String)> {
    let u64_at = |at: usize| -> Option<u64> {
        let b = bytes.get(at..at.checked_add(8)?)?;
        Some(u64::from_le_bytes(b.try_into().ok()?))
    };
    let u32_at = |at: usize| -> Option<u32> {
        let b = bytes.get(at..at.checked_add(4)?)?;
        Some(u32::from_le_bytes(b.try_into().ok()?))
    };
    let mut at = 8usize;
    while at < bytes.len() {
        let opcode = *bytes.get(at)?;
        let len = usize::try_from(u64_at(at + 1)?).ok()?;
        let body = at + 9;
        let end = body.checked_add(len).filter(|&e| e <= bytes.len())?;
        if opcode == mcap::records::op::CHUNK {
            // start u64, end u64, uncompressed size u64, crc u32, compression string, records.
            let compression_len = u32_at(body + 28)? as usize;
            let records_len_at = (body + 32).checked_add(compression_len)?;
            if compression_len == 0 && records_len_at + 8 <= end {
                let records_len = usize::try_from(u64_at(records_len_at)?).ok()?;
                let records = records_len_at + 8;
                let records_end = records.checked_add(records_len).filter(|&e| e <= end)?;
                let mut inner = records;
                while inner < records_end {
                    let left = records_end - inner;
                    let claimed = u64_at(inner + 1).filter(|_| left >= 9);
                    match claimed {
                        Some(n) if n <= (left - 9) as u64 => inner += 9 + n as usize,
                        _ => {
                            return Some((
                                at,
                                format!(
                                    "malformed chunk at byte {at}: a record at byte {inner} claims \
                                     {} bytes, {} are left in the chunk",
                                    claimed.map_or_else(|| "more".to_string(), |n| n.to_string()),
                                    left.saturating_sub(9)
                                ),
                            ));
                        }
                    }
                }
            }
        }
        at = end;
    }
    None
}
