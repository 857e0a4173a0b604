//! CDR as ROS 2 puts it on the wire (rmw_zenoh `docs/design.md`, "Serialization"; OMG XCDR1
//! plain CDR): a 4-byte encapsulation header `00 01 00 00` (CDR, little endian), then every
//! primitive aligned to its own size counted from the end of that header, strings as a `u32`
//! length that includes the NUL, the bytes and the NUL, sequences as a `u32` count and the
//! elements.
//!
//! Hand-written rather than taken from the `cdr` or `cdr-encoding` crates: both go through serde,
//! which would copy a PointCloud2's `data` element by element (a `u8` sequence is one `memcpy`
//! here), and neither bounds a hostile length before allocating. The reader indexes nothing it
//! has not checked (`clippy::indexing_slicing` is denied on this file).

#![deny(clippy::indexing_slicing)]

/// The encapsulation header of little-endian plain CDR (`CDR_LE`).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why CDR bytes could not be read. Each names the field being read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// The payload is shorter than the encapsulation header, or the header is not `CDR_LE`.
    #[error("encapsulation header {got:02x?} is not little-endian CDR (00 01 00 00)")]
    Header {
        /// The first bytes.
        got: Vec<u8>,
    },
    /// The bytes end inside `field`.
    #[error("{field}: truncated ({needed} bytes needed at offset {offset}, {len} in the message)")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Bytes it needed.
        needed: usize,
        /// Where (from the start of the CDR body).
        offset: usize,
        /// The body's length.
        len: usize,
    },
    /// A string is not NUL-terminated UTF-8.
    #[error("{field}: not a NUL-terminated UTF-8 string")]
    String {
        /// The field being read.
        field: &'static str,
    },
    /// A sequence claims more elements than the rest of the message could hold.
    #[error("{field}: {count} elements of {element_size} bytes cannot fit in {left} bytes left")]
    Count {
        /// The field being read.
        field: &'static str,
        /// The count read.
        count: usize,
        /// Bytes per element (at least).
        element_size: usize,
        /// Bytes left in the message.
        left: usize,
    },
}

/// Writes little-endian plain CDR, header first.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    bytes: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::with_capacity(64)
    }
}

impl CdrWriter {
    /// A writer with room for `capacity` body bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        let mut bytes = Vec::with_capacity(capacity + CDR_LE_HEADER.len());
        bytes.extend_from_slice(&CDR_LE_HEADER);
        Self { bytes }
    }

    /// The header and the body written so far.
    pub fn into_bytes(self) -> Vec<u8> {
        self.bytes
    }

    fn align(&mut self, size: usize) {
        let body = self.bytes.len() - CDR_LE_HEADER.len();
        let pad = (size - body % size) % size;
        self.bytes.resize(self.bytes.len() + pad, 0);
    }

    /// A `uint8`, `byte`, `char` or `bool`.
    pub fn u8(&mut self, v: u8) {
        self.bytes.push(v);
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) {
        self.u8(u8::from(v));
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string`: length with the NUL, bytes, NUL.
    pub fn string(&mut self, s: &str) {
        self.sequence_len(s.len() + 1);
        self.bytes.extend_from_slice(s.as_bytes());
        self.bytes.push(0);
    }

    /// The count of a sequence that follows. CDR counts are `u32`: longer sequences saturate
    /// (a ROS message cannot hold them either).
    pub fn sequence_len(&mut self, n: usize) {
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }

    /// A `uint8[]` (count and bytes, one copy).
    pub fn bytes(&mut self, data: &[u8]) {
        self.sequence_len(data.len());
        self.bytes.extend_from_slice(data);
    }

    /// A `uint8[]` of `len` bytes that `fill` writes in place (a cloud's data without a copy).
    pub fn bytes_with(&mut self, len: usize, fill: impl FnOnce(&mut [u8])) {
        self.sequence_len(len);
        let start = self.bytes.len();
        self.bytes.resize(start + len, 0);
        if let Some(body) = self.bytes.get_mut(start..) {
            fill(body);
        }
    }

    /// A fixed-size `float64[N]` (no count).
    pub fn f64_array(&mut self, values: &[f64]) {
        for &v in values {
            self.f64(v);
        }
    }
}

/// Reads little-endian plain CDR; every read names its field in the error.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    offset: usize,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header and starts after it.
    pub fn new(payload: &'a [u8]) -> Result<Self, CdrError> {
        match payload.split_at_checked(CDR_LE_HEADER.len()) {
            // The last two header bytes are options, which CDR_LE leaves zero; readers ignore them.
            Some((header, body)) if header.get(..2) == CDR_LE_HEADER.get(..2) => {
                Ok(Self { body, offset: 0 })
            }
            _ => Err(CdrError::Header {
                got: payload.iter().take(4).copied().collect(),
            }),
        }
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.body.len().saturating_sub(self.offset)
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], CdrError> {
        let end = self.offset.checked_add(n);
        match end.and_then(|end| self.body.get(self.offset..end)) {
            Some(s) => {
                self.offset += n;
                Ok(s)
            }
            None => Err(CdrError::Truncated {
                field,
                needed: n,
                offset: self.offset,
                len: self.body.len(),
            }),
        }
    }

    fn align(&mut self, size: usize, field: &'static str) -> Result<(), CdrError> {
        let pad = (size - self.offset % size) % size;
        self.take(pad, field).map(|_| ())
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        self.align(N, field)?;
        let s = self.take(N, field)?;
        let mut out = [0u8; N];
        out.copy_from_slice(s);
        Ok(out)
    }

    /// A `uint8`.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.array::<1>(field)?[0])
    }

    /// A `bool` (any non-zero byte is true).
    pub fn bool(&mut self, field: &'static str) -> Result<bool, CdrError> {
        self.u8(field).map(|b| b != 0)
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        self.array(field).map(i32::from_le_bytes)
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        self.array(field).map(u32::from_le_bytes)
    }

    /// A `float32`.
    pub fn f32(&mut self, field: &'static str) -> Result<f32, CdrError> {
        self.array(field).map(f32::from_le_bytes)
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        self.array(field).map(f64::from_le_bytes)
    }

    /// A `string`.
    pub fn string(&mut self, field: &'static str) -> Result<&'a str, CdrError> {
        let n = self.sequence_len(field, 1)?;
        let raw = self.take(n, field)?;
        match raw.split_last() {
            Some((0, text)) => std::str::from_utf8(text).map_err(|_| CdrError::String { field }),
            _ => Err(CdrError::String { field }),
        }
    }

    /// The count of a sequence whose elements take at least `element_size` bytes each, refused
    /// when the rest of the message cannot hold that many (so a hostile count allocates nothing).
    pub fn sequence_len(
        &mut self,
        field: &'static str,
        element_size: usize,
    ) -> Result<usize, CdrError> {
        let count = self.u32(field)? as usize;
        let left = self.remaining();
        if count.saturating_mul(element_size.max(1)) > left {
            return Err(CdrError::Count {
                field,
                count,
                element_size,
                left,
            });
        }
        Ok(count)
    }

    /// A `uint8[]`, borrowed.
    pub fn bytes(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let n = self.sequence_len(field, 1)?;
        self.take(n, field)
    }

    /// A fixed-size `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64(field)?;
        }
        Ok(out)
    }
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, reason = "tests index what they built")]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_aligned_from_the_end_of_the_header() {
        let mut w = CdrWriter::default();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u32(9);
        let bytes = w.into_bytes();
        // header, u8, 7 bytes padding, f64, u32 length 3, "ab\0", 1 byte padding, u32.
        let mut expected = vec![0, 1, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
        expected.extend_from_slice(&1.5f64.to_le_bytes());
        expected.extend_from_slice(&[3, 0, 0, 0, b'a', b'b', 0, 0, 9, 0, 0, 0]);
        assert_eq!(bytes, expected);
        let mut r = CdrReader::new(&bytes).expect("header");
        assert_eq!(r.u8("a"), Ok(7));
        assert_eq!(r.f64("b"), Ok(1.5));
        assert_eq!(r.string("c"), Ok("ab"));
        assert_eq!(r.u32("d"), Ok(9));
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn a_hostile_count_or_a_cut_is_a_named_error_not_an_allocation() {
        let mut w = CdrWriter::default();
        w.u32(u32::MAX);
        let bytes = w.into_bytes();
        let mut r = CdrReader::new(&bytes).expect("header");
        assert!(matches!(
            r.bytes("data"),
            Err(CdrError::Count { field: "data", .. })
        ));
        let mut w = CdrWriter::default();
        w.f64(2.0);
        let bytes = w.into_bytes();
        let mut r = CdrReader::new(&bytes[..8]).expect("header");
        assert!(matches!(
            r.f64("x"),
            Err(CdrError::Truncated { field: "x", .. })
        ));
        assert!(matches!(
            CdrReader::new(&[0, 0, 0, 0, 1]),
            Err(CdrError::Header { .. })
        ));
        assert!(matches!(
            CdrReader::new(&[0, 1]),
            Err(CdrError::Header { .. })
        ));
        let mut w = CdrWriter::default();
        w.u32(2);
        w.u8(b'a');
        w.u8(b'b');
        let bytes = w.into_bytes();
        let mut r = CdrReader::new(&bytes).expect("header");
        assert_eq!(
            r.string("frame_id"),
            Err(CdrError::String { field: "frame_id" })
        );
    }
}
