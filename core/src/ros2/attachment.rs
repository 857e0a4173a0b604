//! The attachment rmw_zenoh puts on every published sample (rmw_zenoh `docs/design.md`,
//! "Publishers"; its `attachment_helpers.cpp`), without which its subscriptions drop the sample:
//! the publisher's sequence number (`i64` LE), the source timestamp (`i64` LE, ns since the
//! epoch), then the 16-byte publisher GID as zenoh-ext serialises a byte array — its length as
//! one LEB128 byte (16) and the bytes.

#![deny(clippy::indexing_slicing)]

/// The encoded length: 8 + 8 + 1 + 16 bytes.
pub const ATTACHMENT_LEN: usize = 33;

/// What rmw_zenoh attaches to a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// Per-publisher sequence number, from 1.
    pub sequence_number: i64,
    /// When the sample was published (ns since the epoch).
    pub source_timestamp_ns: i64,
    /// The publisher's global id.
    pub source_gid: [u8; 16],
}

/// Why an attachment was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AttachmentError {
    /// Not the 33 bytes rmw_zenoh writes.
    #[error(
        "attachment of {len} bytes, expected {ATTACHMENT_LEN} (sequence, timestamp, 16-byte GID)"
    )]
    Length {
        /// Its length.
        len: usize,
    },
    /// The GID's length byte is not 16.
    #[error("attachment GID length {got}, expected 16")]
    GidLength {
        /// The length byte.
        got: u8,
    },
}

impl Attachment {
    /// The bytes rmw_zenoh reads.
    pub fn to_bytes(&self) -> [u8; ATTACHMENT_LEN] {
        let mut out = [0u8; ATTACHMENT_LEN];
        let (seq, rest) = out.split_at_mut(8);
        seq.copy_from_slice(&self.sequence_number.to_le_bytes());
        let (stamp, rest) = rest.split_at_mut(8);
        stamp.copy_from_slice(&self.source_timestamp_ns.to_le_bytes());
        let (len, gid) = rest.split_at_mut(1);
        len.copy_from_slice(&[16]);
        gid.copy_from_slice(&self.source_gid);
        out
    }

    /// Reads an attachment.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, AttachmentError> {
        let array: &[u8; ATTACHMENT_LEN] = bytes
            .try_into()
            .map_err(|_| AttachmentError::Length { len: bytes.len() })?;
        let (seq, rest) = array.split_at(8);
        let (stamp, rest) = rest.split_at(8);
        let (len, gid) = rest.split_at(1);
        let eight = |s: &[u8]| -> [u8; 8] {
            let mut a = [0u8; 8];
            a.copy_from_slice(s);
            a
        };
        if len != [16] {
            return Err(AttachmentError::GidLength {
                got: len.first().copied().unwrap_or(0),
            });
        }
        let mut source_gid = [0u8; 16];
        source_gid.copy_from_slice(gid);
        Ok(Self {
            sequence_number: i64::from_le_bytes(eight(seq)),
            source_timestamp_ns: i64::from_le_bytes(eight(stamp)),
            source_gid,
        })
    }
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, reason = "tests index what they built")]
mod tests {
    use super::*;

    #[test]
    fn the_layout_is_sequence_stamp_length_gid() {
        let a = Attachment {
            sequence_number: 0x0102,
            source_timestamp_ns: 1_700_000_000_123_456_789,
            source_gid: [0xab; 16],
        };
        let bytes = a.to_bytes();
        assert_eq!(&bytes[..8], &[0x02, 0x01, 0, 0, 0, 0, 0, 0]);
        assert_eq!(&bytes[8..16], &1_700_000_000_123_456_789_i64.to_le_bytes());
        assert_eq!(bytes[16], 16);
        assert_eq!(&bytes[17..], &[0xab; 16]);
        assert_eq!(Attachment::from_bytes(&bytes), Ok(a));
        assert_eq!(
            Attachment::from_bytes(&bytes[..32]),
            Err(AttachmentError::Length { len: 32 })
        );
        let mut bad = bytes;
        bad[16] = 15;
        assert_eq!(
            Attachment::from_bytes(&bad),
            Err(AttachmentError::GidLength { got: 15 })
        );
    }
}
