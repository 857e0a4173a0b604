//! Little-endian byte writer and a bounds-checked reader for the XR protocol. Every read names
//! the field it was reading, so a malformed client frame is refused with a reason.
//! Nothing read from a frame is indexed (clippy's `indexing_slicing` is denied here).
#![deny(clippy::indexing_slicing)]

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Why bytes are not a valid protocol message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The message ended before `field`.
    #[error("message ends inside `{field}` (needs {needed} more bytes, {left} left)")]
    Truncated {
        /// Field being read.
        field: &'static str,
        /// Bytes it needs.
        needed: usize,
        /// Bytes that were left.
        left: usize,
    },
    /// Bytes after the last field.
    #[error("{0} trailing bytes after the message")]
    Trailing(usize),
    /// A protocol version this build does not speak.
    #[error("protocol version {got} (this bridge speaks {expected})")]
    Version {
        /// Received.
        got: u8,
        /// Spoken here.
        expected: u8,
    },
    /// A message kind not defined for this direction.
    #[error("unknown message kind 0x{0:02x}")]
    UnknownKind(u8),
    /// A field with an invalid value.
    #[error("field `{field}`: {why}")]
    Invalid {
        /// Field.
        field: &'static str,
        /// What is wrong.
        why: String,
    },
    /// The whole message is larger than allowed.
    #[error("message of {len} bytes exceeds the limit of {limit}")]
    TooLarge {
        /// Received length.
        len: usize,
        /// Limit.
        limit: usize,
    },
}

/// Appends little-endian fields to a buffer.
#[derive(Debug, Default)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Writer {
    /// An empty writer with room for `capacity` bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            buf: Vec::with_capacity(capacity),
        }
    }

    /// The bytes written.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    /// Bytes written so far.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// Whether nothing was written.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    /// One byte.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// u16 LE.
    pub fn u16(&mut self, v: u16) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// u32 LE.
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// i64 LE.
    pub fn i64(&mut self, v: i64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// f32 LE.
    pub fn f32(&mut self, v: f32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Raw bytes.
    pub fn bytes(&mut self, v: &[u8]) {
        self.buf.extend_from_slice(v);
    }

    /// A string: u16 byte length, then UTF-8, cut at a character boundary to fit.
    pub fn string(&mut self, s: &str) {
        let mut end = s.len().min(usize::from(u16::MAX));
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        self.u16(end as u16);
        self.buf
            .extend_from_slice(s.as_bytes().get(..end).unwrap_or_default());
    }

    /// Three f32.
    pub fn vec3(&mut self, v: &Vector3<f64>) {
        for c in v.iter() {
            self.f32(*c as f32);
        }
    }

    /// A pose as 7 f32: position (m), then the unit quaternion x, y, z, w.
    pub fn pose(&mut self, p: &Isometry3<f64>) {
        self.vec3(&p.translation.vector);
        let q = p.rotation.quaternion();
        for c in [q.i, q.j, q.k, q.w] {
            self.f32(c as f32);
        }
    }
}

/// Reads little-endian fields, refusing to read past the end.
#[derive(Debug)]
pub struct Reader<'a> {
    bytes: &'a [u8],
}

impl<'a> Reader<'a> {
    /// Reads from `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes }
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], DecodeError> {
        if self.bytes.len() < n {
            return Err(DecodeError::Truncated {
                field,
                needed: n,
                left: self.bytes.len(),
            });
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Ok(head)
    }

    fn array<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], DecodeError> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N, field)?);
        Ok(out)
    }

    /// One byte.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, DecodeError> {
        Ok(self.array::<1>(field)?[0])
    }

    /// u16 LE.
    pub fn u16(&mut self, field: &'static str) -> Result<u16, DecodeError> {
        Ok(u16::from_le_bytes(self.array(field)?))
    }

    /// u32 LE.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, DecodeError> {
        Ok(u32::from_le_bytes(self.array(field)?))
    }

    /// i64 LE.
    pub fn i64(&mut self, field: &'static str) -> Result<i64, DecodeError> {
        Ok(i64::from_le_bytes(self.array(field)?))
    }

    /// f32 LE, which must be finite.
    pub fn f32(&mut self, field: &'static str) -> Result<f32, DecodeError> {
        let v = f32::from_le_bytes(self.array(field)?);
        if v.is_finite() {
            Ok(v)
        } else {
            Err(DecodeError::Invalid {
                field,
                why: format!("not a finite number ({v})"),
            })
        }
    }

    /// `n` raw bytes.
    pub fn bytes(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], DecodeError> {
        self.take(n, field)
    }

    /// A string of at most `max_len` bytes of UTF-8.
    pub fn string(&mut self, field: &'static str, max_len: usize) -> Result<String, DecodeError> {
        let len = usize::from(self.u16(field)?);
        if len > max_len {
            return Err(DecodeError::Invalid {
                field,
                why: format!("{len} bytes, at most {max_len} allowed"),
            });
        }
        let raw = self.take(len, field)?;
        String::from_utf8(raw.to_vec()).map_err(|_| DecodeError::Invalid {
            field,
            why: "not UTF-8".into(),
        })
    }

    /// Three finite f32.
    pub fn point(&mut self, field: &'static str) -> Result<Point3<f64>, DecodeError> {
        Ok(Point3::new(
            f64::from(self.f32(field)?),
            f64::from(self.f32(field)?),
            f64::from(self.f32(field)?),
        ))
    }

    /// A pose (7 finite f32); the quaternion must have a norm within 1 % of one (it is then
    /// renormalised).
    pub fn pose(&mut self, field: &'static str) -> Result<Isometry3<f64>, DecodeError> {
        let t = self.point(field)?;
        let (x, y, z, w) = (
            f64::from(self.f32(field)?),
            f64::from(self.f32(field)?),
            f64::from(self.f32(field)?),
            f64::from(self.f32(field)?),
        );
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if (norm - 1.0).abs() > 0.01 {
            return Err(DecodeError::Invalid {
                field,
                why: format!("quaternion norm {norm:.4}, not a rotation"),
            });
        }
        Ok(Isometry3::from_parts(
            Translation3::from(t.coords),
            UnitQuaternion::from_quaternion(q),
        ))
    }

    /// Ends the message: any byte left is an error.
    pub fn finish(self) -> Result<(), DecodeError> {
        if self.bytes.is_empty() {
            Ok(())
        } else {
            Err(DecodeError::Trailing(self.bytes.len()))
        }
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.bytes.len()
    }
}
