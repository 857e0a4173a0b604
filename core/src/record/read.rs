//! [`read_messages`]: the messages of a recording in file order, every record length bounded.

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
/// The `mcap` reader (0.26) subtracts a record's length from what is left of an uncompressed
/// chunk without checking it (`sans_io/linear_reader.rs`): a record claiming more than its
/// chunk holds underflows — a panic where overflow checks are on. That panic is caught here and
/// reported as an error, so hostile input never takes the process down (to be fixed upstream).
pub fn read_messages(
    bytes: &[u8],
    to_data_end: bool,
) -> impl Iterator<Item = Result<mcap::Message<'static>, String>> + '_ {
    let mut reader = mcap::io::MessageReader::new_with_options(
        bytes,
        LinearReaderOptions::default()
            .with_record_length_limit(MAX_RECORD_BYTES)
            .with_skip_end_magic(to_data_end),
    );
    let mut done = false;
    std::iter::from_fn(move || {
        if done {
            return None;
        }
        let item = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| reader.next())) {
            Ok(next) => next.map(|r| r.map_err(|e| e.to_string())),
            Err(_) => Some(Err(
                "malformed chunk: a record is longer than the chunk that holds it".to_string(),
            )),
        };
        done = !matches!(item, Some(Ok(_)));
        item
    })
}
