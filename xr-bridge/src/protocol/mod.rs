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
mod grid_cloud;
mod quantize;
mod server_to_client;
mod wire;

pub use client_to_server::{ClientMessage, GestureKind, MAX_CLIENT_FRAME, decode_client};
pub use grid_cloud::{GRID_RESOLUTION_M, GridCloud, MAX_GRID_CELL};
pub use quantize::{QuantisedCloud, rgb565, rgb888};
pub use server_to_client::{
    CameraFrame, CloudMessage, CompactCloudMessage, Degraded, EllipsoidId, EllipsoidMessage,
    EventMessage, Hello, Mesh, Notice, NoticeLevel, PoseId, ServerMessage, Telemetry,
    decode_server, encode_cloud, encode_compact_cloud,
};
pub use wire::{DecodeError, Reader, Writer};

/// The protocol version this build speaks.
pub const VERSION: u8 = 1;

/// Bytes in every message's header.
pub const HEADER_LEN: usize = 16;

/// How a cloud's points travel (PROTOCOL.md, "Cloud codings"). A client lists the codings it
/// decodes in its hello, in its order of preference; the bridge answers with the one it uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CloudCoding {
    /// 1: the `Cloud` message (0x03), 16 bits per coordinate relative to the bounding box and
    /// RGB565 — 6 or 8 bytes a point, no decoding beyond a typed-array view. What a client that
    /// names no coding gets.
    Box16 = 1,
    /// 2: the `CompactCloud` message (0x0b), [`GridCloud`]: 1 mm grid steps, varint planes,
    /// raw DEFLATE — ≈ 1–2 bytes a point on a depth sensor's scan.
    GridDelta = 2,
}

impl CloudCoding {
    /// Every coding this build speaks.
    pub const ALL: [Self; 2] = [Self::Box16, Self::GridDelta];

    /// From its byte.
    pub fn from_u8(v: u8) -> Option<Self> {
        Self::ALL.into_iter().find(|c| *c as u8 == v)
    }

    /// Its name in PROTOCOL.md and logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Box16 => "box16",
            Self::GridDelta => "grid-delta-deflate",
        }
    }
}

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
