//! The XR protocol, version 1 (`xr-bridge/PROTOCOL.md` is its specification): one binary
//! WebSocket message per protocol message, a 16-byte header, little-endian fields.
//!
//! ```text
//! 0  u8   version (1)      1  u8  kind      2  u16 flags (0)
//! 4  u32  seq (server: the bridge's message counter; client: its own)
//! 8  i64  stamp_ns (server: the source message's stamp; client: its clock)
//! ```
//!
//! Server → client kinds are below 0x80, client → server kinds from 0x80. Pure bytes: no I/O.

mod client_to_server;
mod quantize;
mod server_to_client;
mod wire;

pub use client_to_server::{ClientMessage, GestureKind, MAX_CLIENT_FRAME, decode_client};
pub use quantize::{QuantisedCloud, rgb565, rgb888};
pub use server_to_client::{
    CameraFrame, CloudMessage, Degraded, EllipsoidId, EllipsoidMessage, EventMessage, Hello, Mesh,
    Notice, NoticeLevel, PoseId, ServerMessage, Telemetry, decode_server, encode_cloud,
};
pub use wire::{DecodeError, Reader, Writer};

/// The protocol version this build speaks.
pub const VERSION: u8 = 1;

/// Bytes in every message's header.
pub const HEADER_LEN: usize = 16;

/// The header of every message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// Message kind.
    pub kind: u8,
    /// Sequence number.
    pub seq: u32,
    /// Stamp (ns).
    pub stamp_ns: i64,
}

impl Header {
    /// Writes the header.
    pub fn write(&self, w: &mut Writer) {
        w.u8(VERSION);
        w.u8(self.kind);
        w.u16(0);
        w.u32(self.seq);
        w.i64(self.stamp_ns);
    }

    /// Reads and checks a header.
    pub fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let version = r.u8("header.version")?;
        if version != VERSION {
            return Err(DecodeError::Version {
                got: version,
                expected: VERSION,
            });
        }
        let kind = r.u8("header.kind")?;
        let flags = r.u16("header.flags")?;
        if flags != 0 {
            return Err(DecodeError::Invalid {
                field: "header.flags",
                why: format!("0x{flags:04x}: no flags are defined in version {VERSION}"),
            });
        }
        Ok(Self {
            kind,
            seq: r.u32("header.seq")?,
            stamp_ns: r.i64("header.stamp_ns")?,
        })
    }
}

#[cfg(test)]
mod tests;
