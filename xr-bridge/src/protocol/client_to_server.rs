//! Client → server messages: view and gesture state and acknowledgements only. There is no
//! message that could command the robot, by design (issue #6): the bridge is read-only.
//! Nothing read from a frame is indexed (clippy's `indexing_slicing` is denied here).
#![deny(clippy::indexing_slicing)]

use nalgebra::{Isometry3, Point3};

use super::{CloudCoding, DecodeError, Header, Reader, Writer};

/// The largest client frame the bridge reads (bytes); larger frames close the connection.
pub const MAX_CLIENT_FRAME: usize = 512;

/// The most points a client may ask for per cloud.
pub const MAX_POINT_BUDGET: u32 = 1_000_000;

/// The highest cloud or camera rate a client may ask for (Hz).
pub const MAX_RATE_HZ: f32 = 120.0;

/// The lowest non-zero rate a client may ask for (Hz): one frame a minute. Anything slower is
/// a broken client, and its period would not fit a `Duration` (1 / 1e-25 s).
pub const MIN_RATE_HZ: f32 = 1.0 / 60.0;

const MAX_NAME: usize = 64;

/// Most codings a hello may list.
const MAX_CODINGS: u8 = 8;

/// A hand gesture the client reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum GestureKind {
    /// Air tap / click on something.
    Select = 1,
    /// Pinch started (grab a panel, the view).
    PinchStart = 2,
    /// Pinch released.
    PinchEnd = 3,
}

/// One message from a client.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientMessage {
    /// 0x81: what the client can take. Sent first; may be sent again to change the settings.
    Hello {
        /// Most points per cloud (1 ..= 1 000 000).
        point_budget: u32,
        /// Highest cloud rate it wants (Hz, (0, 120]).
        max_cloud_rate_hz: f32,
        /// Camera frames per second it wants (Hz, [0, 120]; 0 = none).
        camera_rate_hz: f32,
        /// A label for logs (≤ 64 bytes UTF-8).
        name: String,
        /// The cloud codings it decodes, preferred first (trailing `u8 n, n × u8`; a hello
        /// without them, from a client before codings existed, means `[Box16]`).
        cloud_codings: Vec<CloudCoding>,
    },
    /// 0x82: where the viewer's head is (world frame).
    View {
        /// `world_from_head`.
        world_from_head: Isometry3<f64>,
    },
    /// 0x83: a gesture.
    Gesture {
        /// Which.
        kind: GestureKind,
        /// The pose id it was made on (0 = none; see `PoseId`).
        target: u8,
        /// Where (world, m).
        point_in_world: Point3<f64>,
    },
    /// 0x84: the client has drawn server message `seq`.
    Ack {
        /// Acknowledged sequence number.
        seq: u32,
    },
}

impl ClientMessage {
    /// The kind byte.
    pub fn kind(&self) -> u8 {
        match self {
            Self::Hello { .. } => 0x81,
            Self::View { .. } => 0x82,
            Self::Gesture { .. } => 0x83,
            Self::Ack { .. } => 0x84,
        }
    }

    /// Encodes with the client's `seq` and clock `stamp_ns` (clients and tests use this).
    pub fn encode(&self, seq: u32, stamp_ns: i64) -> Vec<u8> {
        let mut w = Writer::with_capacity(64);
        Header {
            kind: self.kind(),
            seq,
            stamp_ns,
        }
        .write(&mut w);
        match self {
            Self::Hello {
                point_budget,
                max_cloud_rate_hz,
                camera_rate_hz,
                name,
                cloud_codings,
            } => {
                w.u32(*point_budget);
                w.f32(*max_cloud_rate_hz);
                w.f32(*camera_rate_hz);
                w.string(name);
                if !cloud_codings.is_empty() {
                    w.u8(cloud_codings.len().min(usize::from(MAX_CODINGS)) as u8);
                    for c in cloud_codings.iter().take(usize::from(MAX_CODINGS)) {
                        w.u8(*c as u8);
                    }
                }
            }
            Self::View { world_from_head } => w.pose(world_from_head),
            Self::Gesture {
                kind,
                target,
                point_in_world,
            } => {
                w.u8(*kind as u8);
                w.u8(*target);
                w.vec3(&point_in_world.coords);
            }
            Self::Ack { seq } => w.u32(*seq),
        }
        w.into_bytes()
    }
}

fn invalid(field: &'static str, why: impl Into<String>) -> DecodeError {
    DecodeError::Invalid {
        field,
        why: why.into(),
    }
}

/// Decodes one client frame, refusing anything malformed: wrong version, unknown kind, a field
/// out of range, a non-finite number, trailing bytes, or more than [`MAX_CLIENT_FRAME`] bytes.
pub fn decode_client(bytes: &[u8]) -> Result<(Header, ClientMessage), DecodeError> {
    if bytes.len() > MAX_CLIENT_FRAME {
        return Err(DecodeError::TooLarge {
            len: bytes.len(),
            limit: MAX_CLIENT_FRAME,
        });
    }
    let mut r = Reader::new(bytes);
    let header = Header::read(&mut r)?;
    let message = match header.kind {
        0x81 => {
            let point_budget = r.u32("hello.point_budget")?;
            if point_budget == 0 || point_budget > MAX_POINT_BUDGET {
                return Err(invalid(
                    "hello.point_budget",
                    format!("{point_budget}, must be 1 ..= {MAX_POINT_BUDGET}"),
                ));
            }
            let max_cloud_rate_hz = r.f32("hello.max_cloud_rate_hz")?;
            if !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&max_cloud_rate_hz) {
                return Err(invalid(
                    "hello.max_cloud_rate_hz",
                    format!("{max_cloud_rate_hz}, must be in [{MIN_RATE_HZ}, {MAX_RATE_HZ}]"),
                ));
            }
            let camera_rate_hz = r.f32("hello.camera_rate_hz")?;
            if !(camera_rate_hz == 0.0 || (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&camera_rate_hz)) {
                return Err(invalid(
                    "hello.camera_rate_hz",
                    format!(
                        "{camera_rate_hz}, must be 0 (off) or in [{MIN_RATE_HZ}, {MAX_RATE_HZ}]"
                    ),
                ));
            }
            let name = r.string("hello.name", MAX_NAME)?;
            let cloud_codings = if r.remaining() == 0 {
                vec![CloudCoding::Box16]
            } else {
                let n = r.u8("hello.cloud_codings")?;
                if n == 0 || n > MAX_CODINGS {
                    return Err(invalid(
                        "hello.cloud_codings",
                        format!("{n} codings listed, must be 1 ..= {MAX_CODINGS}"),
                    ));
                }
                let mut codings = Vec::with_capacity(usize::from(n));
                for _ in 0..n {
                    let v = r.u8("hello.cloud_codings")?;
                    // A client that claims a coding this bridge cannot send is refused by
                    // name rather than served one it did not ask for.
                    let coding = CloudCoding::from_u8(v).ok_or_else(|| {
                        invalid(
                            "hello.cloud_codings",
                            format!(
                                "coding {v} is unknown (this bridge speaks {})",
                                CloudCoding::ALL
                                    .map(|c| format!("{} = {}", c as u8, c.name()))
                                    .join(", ")
                            ),
                        )
                    })?;
                    codings.push(coding);
                }
                codings
            };
            ClientMessage::Hello {
                point_budget,
                max_cloud_rate_hz,
                camera_rate_hz,
                name,
                cloud_codings,
            }
        }
        0x82 => ClientMessage::View {
            world_from_head: r.pose("view.world_from_head")?,
        },
        0x83 => {
            let kind = match r.u8("gesture.kind")? {
                1 => GestureKind::Select,
                2 => GestureKind::PinchStart,
                3 => GestureKind::PinchEnd,
                k => return Err(invalid("gesture.kind", format!("{k} is not a gesture"))),
            };
            ClientMessage::Gesture {
                kind,
                target: r.u8("gesture.target")?,
                point_in_world: r.point("gesture.point_in_world")?,
            }
        }
        0x84 => ClientMessage::Ack {
            seq: r.u32("ack.seq")?,
        },
        k => return Err(DecodeError::UnknownKind(k)),
    };
    r.finish()?;
    Ok((header, message))
}
