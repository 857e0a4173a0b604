//! Server → client messages: the scene snapshot on connect, then updates.

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

use super::{CloudCoding, DecodeError, GridCloud, Header, QuantisedCloud, Reader, Writer};

/// Longest string the server sends in a field (bytes); clients may rely on it.
const MAX_TEXT: usize = 4096;

/// Which pose a [`ServerMessage::Poses`] entry is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum PoseId {
    /// The end-effector (`world_from_tool`).
    Tool = 1,
    /// The virtual fixture's target `s_a` from perception.
    FixtureTarget = 2,
    /// The floating base (hover point + offset).
    Base = 3,
    /// The depth camera (`world_from_sensor`).
    Sensor = 4,
    /// Where perception places the mode's partition (`world_from_partition`).
    PerceivedPartition = 5,
    /// The operator's hand on the haptic device (`world_from_hand`).
    Hand = 6,
}

impl PoseId {
    /// From its byte.
    pub fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::Tool,
            2 => Self::FixtureTarget,
            3 => Self::Base,
            4 => Self::Sensor,
            5 => Self::PerceivedPartition,
            6 => Self::Hand,
            _ => return None,
        })
    }
}

/// Which glyph an [`EllipsoidMessage`] is (paper Fig. 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum EllipsoidId {
    /// The k-σ translation ellipsoid at the perceived target.
    Translation = 1,
    /// The rotation ellipse at the tip of the target's x axis (flat: one radius is 0).
    RotationX = 2,
    /// … y axis.
    RotationY = 3,
    /// … z axis.
    RotationZ = 4,
}

/// One ellipsoid: centre, orientation (columns of its rotation = principal axes), semi-axes.
#[derive(Debug, Clone, PartialEq)]
pub struct EllipsoidMessage {
    /// Which glyph.
    pub id: EllipsoidId,
    /// Centre (world, m).
    pub center_in_world: Point3<f64>,
    /// `world_from_axes`: its columns are the principal axes.
    pub rotation: UnitQuaternion<f64>,
    /// Semi-axis lengths `k √λ` (m), one per principal axis.
    pub radii_m: Vector3<f64>,
}

/// 0x01: sent first on every connection.
#[derive(Debug, Clone, PartialEq)]
pub struct Hello {
    /// The robot (`spirit/<robot>/…`).
    pub robot: String,
    /// The bridge's version.
    pub bridge_version: String,
    /// Points per cloud this client will get at most (its request, capped by the bridge).
    pub point_budget: u32,
    /// Cloud rate it will get at most (Hz).
    pub cloud_rate_hz: f32,
    /// Camera rate it will get at most (Hz).
    pub camera_rate_hz: f32,
    /// How its clouds will travel: the first coding of the client's list (a trailing byte; a
    /// hello without it, from a bridge before codings existed, means [`CloudCoding::Box16`]).
    pub cloud_coding: CloudCoding,
}

/// 0x02: a static triangle mesh in the world frame (the digital twin), sent once per connection.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Id (0 = the twin).
    pub id: u8,
    /// Name.
    pub name: String,
    /// Vertices (world, m).
    pub vertices: Vec<[f32; 3]>,
    /// Triangles (indices into `vertices`).
    pub triangles: Vec<[u32; 3]>,
}

/// 0x03: a point cloud, decimated to the client's budget.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudMessage {
    /// Id (0 = the live sensor cloud).
    pub id: u8,
    /// `world_from_cloud`: where the cloud's frame is.
    pub world_from_cloud: Isometry3<f64>,
    /// Points in the source cloud before decimation.
    pub total_points: u32,
    /// The points sent.
    pub cloud: QuantisedCloud,
}

/// 0x0b: a point cloud in coding 2 ([`CloudCoding::GridDelta`]), decimated to the client's
/// budget.
#[derive(Debug, Clone, PartialEq)]
pub struct CompactCloudMessage {
    /// Id (0 = the live sensor cloud).
    pub id: u8,
    /// `world_from_cloud`: where the cloud's frame is.
    pub world_from_cloud: Isometry3<f64>,
    /// Points in the source cloud before decimation.
    pub total_points: u32,
    /// The points sent.
    pub cloud: GridCloud,
}

/// 0x05 telemetry: the authority state and the estimate behind it.
#[derive(Debug, Clone, PartialEq)]
pub struct Telemetry {
    /// α (1 = pure teleoperation, ½ = shared).
    pub alpha: f32,
    /// The authority's metric on Σ (tr Σ; NaN on the wire is sent as −1 = none).
    pub metric: f32,
    /// β of the active mode (−1 = unknown).
    pub beta: f32,
    /// tr Σ of the latest estimate (−1 = none).
    pub estimate_trace: f32,
    /// Latest estimate's latency, cloud stamp → published (ms; −1 = none).
    pub estimate_latency_ms: f32,
    /// 0 unspecified, 1 uncertainty, 2 pedal, 3 fail-safe (`spirit.v1.AuthoritySource`).
    pub source: u8,
    /// 0 none, 1 grasp valve, 2 turn valve, 3 pick cage, 4 place cage (`spirit.v1.TaskMode`).
    pub mode: u8,
    /// Whether the latest estimate is valid (no error flag, Σ finite).
    pub estimate_valid: bool,
    /// Machine-readable reason (`uncertainty_low`, `stale_estimate`, …).
    pub reason: String,
    /// Human-readable reason.
    pub reason_detail: String,
    /// Non-empty: a force-assist request is being refused, and why.
    pub refused: String,
    /// The estimate's method (`ransac+icp`, `rt+gp`).
    pub method: String,
}

/// 0x06: α changed (the client plays its audio cue).
#[derive(Debug, Clone, PartialEq)]
pub struct EventMessage {
    /// α before.
    pub old_alpha: f32,
    /// α after.
    pub new_alpha: f32,
    /// As in [`Telemetry::source`].
    pub source: u8,
    /// A refused pedal request rather than a change.
    pub refusal: bool,
    /// Machine-readable reason.
    pub reason: String,
    /// Human-readable reason.
    pub reason_detail: String,
}

/// 0x07: one camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraFrame {
    /// Camera name (`camera/<name>`).
    pub name: String,
    /// Pixels.
    pub width: u16,
    /// Pixels.
    pub height: u16,
    /// The JPEG file's bytes.
    pub jpeg: Vec<u8>,
}

/// 0x08: the bridge lowered this client's rate or budget (it was not keeping up), or raised it
/// back.
#[derive(Debug, Clone, PartialEq)]
pub struct Degraded {
    /// Cloud rate now (Hz).
    pub cloud_rate_hz: f32,
    /// Point budget now.
    pub point_budget: u32,
    /// Why.
    pub reason: String,
}

/// Severity of a [`Notice`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum NoticeLevel {
    /// For information.
    Info = 0,
    /// Something is degraded (a topic went silent, the zenoh peer left).
    Warning = 1,
}

/// 0x09: a line for the client's status bar.
#[derive(Debug, Clone, PartialEq)]
pub struct Notice {
    /// Severity.
    pub level: NoticeLevel,
    /// Text.
    pub text: String,
}

/// Every server → client message.
#[derive(Debug, Clone, PartialEq)]
pub enum ServerMessage {
    /// 0x01.
    Hello(Hello),
    /// 0x02.
    Mesh(Mesh),
    /// 0x03.
    Cloud(CloudMessage),
    /// 0x04: named poses (world frame).
    Poses(Vec<(PoseId, Isometry3<f64>)>),
    /// 0x05.
    Telemetry(Telemetry),
    /// 0x06.
    Event(EventMessage),
    /// 0x07.
    Camera(CameraFrame),
    /// 0x08.
    Degraded(Degraded),
    /// 0x09.
    Notice(Notice),
    /// 0x0b.
    CompactCloud(CompactCloudMessage),
    /// 0x0a: the covariance glyphs at `k_sigma` σ; an empty list clears them (no valid Σ).
    Ellipsoids {
        /// The σ multiple the radii are drawn at.
        k_sigma: f32,
        /// The glyphs.
        items: Vec<EllipsoidMessage>,
    },
}

impl ServerMessage {
    /// The kind byte.
    pub fn kind(&self) -> u8 {
        match self {
            Self::Hello(_) => 0x01,
            Self::Mesh(_) => 0x02,
            Self::Cloud(_) => 0x03,
            Self::Poses(_) => 0x04,
            Self::Telemetry(_) => 0x05,
            Self::Event(_) => 0x06,
            Self::Camera(_) => 0x07,
            Self::Degraded(_) => 0x08,
            Self::Notice(_) => 0x09,
            Self::Ellipsoids { .. } => 0x0a,
            Self::CompactCloud(_) => 0x0b,
        }
    }

    /// Encodes with header `seq` and `stamp_ns`.
    pub fn encode(&self, seq: u32, stamp_ns: i64) -> Vec<u8> {
        if let Self::Cloud(c) = self {
            return encode_cloud(
                seq,
                stamp_ns,
                c.id,
                &c.world_from_cloud,
                c.total_points,
                &c.cloud,
                usize::MAX,
            );
        }
        if let Self::CompactCloud(c) = self {
            let all: Vec<usize> = (0..c.cloud.len()).collect();
            return encode_compact_cloud(
                seq,
                stamp_ns,
                c.id,
                &c.world_from_cloud,
                c.total_points,
                &c.cloud,
                &all,
            );
        }
        let mut w = Writer::with_capacity(128);
        Header {
            kind: self.kind(),
            seq,
            stamp_ns,
        }
        .write(&mut w);
        match self {
            Self::Hello(h) => {
                w.string(&h.robot);
                w.string(&h.bridge_version);
                w.u32(h.point_budget);
                w.f32(h.cloud_rate_hz);
                w.f32(h.camera_rate_hz);
                w.u8(h.cloud_coding as u8);
            }
            Self::Mesh(m) => {
                w.u8(m.id);
                w.u8(0);
                w.string(&m.name);
                w.u32(m.vertices.len() as u32);
                w.u32(m.triangles.len() as u32);
                for v in &m.vertices {
                    for c in v {
                        w.f32(*c);
                    }
                }
                for t in &m.triangles {
                    for i in t {
                        w.u32(*i);
                    }
                }
            }
            Self::Cloud(_) | Self::CompactCloud(_) => {}
            Self::Poses(poses) => {
                w.u8(poses.len().min(255) as u8);
                for (id, pose) in poses.iter().take(255) {
                    w.u8(*id as u8);
                    w.pose(pose);
                }
            }
            Self::Telemetry(t) => {
                for v in [
                    t.alpha,
                    t.metric,
                    t.beta,
                    t.estimate_trace,
                    t.estimate_latency_ms,
                ] {
                    w.f32(if v.is_finite() { v } else { -1.0 });
                }
                w.u8(t.source);
                w.u8(t.mode);
                w.u8(u8::from(t.estimate_valid));
                w.u8(0);
                for s in [&t.reason, &t.reason_detail, &t.refused, &t.method] {
                    w.string(s);
                }
            }
            Self::Event(e) => {
                w.f32(e.old_alpha);
                w.f32(e.new_alpha);
                w.u8(e.source);
                w.u8(u8::from(e.refusal));
                w.string(&e.reason);
                w.string(&e.reason_detail);
            }
            Self::Camera(c) => {
                w.string(&c.name);
                w.u16(c.width);
                w.u16(c.height);
                w.u32(c.jpeg.len() as u32);
                w.bytes(&c.jpeg);
            }
            Self::Degraded(d) => {
                w.f32(d.cloud_rate_hz);
                w.u32(d.point_budget);
                w.string(&d.reason);
            }
            Self::Notice(n) => {
                w.u8(n.level as u8);
                w.string(&n.text);
            }
            Self::Ellipsoids { k_sigma, items } => {
                w.f32(*k_sigma);
                w.u8(items.len().min(255) as u8);
                for e in items.iter().take(255) {
                    w.u8(e.id as u8);
                    w.vec3(&e.center_in_world.coords);
                    let q = e.rotation.quaternion();
                    for c in [q.i, q.j, q.k, q.w] {
                        w.f32(c as f32);
                    }
                    w.vec3(&e.radii_m);
                }
            }
        }
        w.into_bytes()
    }
}

/// Encodes a cloud message with at most `budget` points of `cloud` (evenly decimated): the
/// per-client step, a copy of the chosen points and no re-quantisation.
///
/// Layout after the header: `u8 id, u8 flags (bit 0: colour), u16 0, pose (7 f32),
/// min (3 f32), extent (3 f32), u32 total_points, u32 count`, then `count × 3 u16` positions,
/// then `count` RGB565 colours if flagged — 80 bytes before the positions, so both arrays are
/// 2-byte aligned for a `Uint16Array` view.
pub fn encode_cloud(
    seq: u32,
    stamp_ns: i64,
    id: u8,
    world_from_cloud: &Isometry3<f64>,
    total_points: u32,
    cloud: &QuantisedCloud,
    budget: usize,
) -> Vec<u8> {
    let count = budget.min(cloud.len());
    let per_point = if cloud.colours.is_some() { 8 } else { 6 };
    let mut w = Writer::with_capacity(80 + count * per_point);
    Header {
        kind: 0x03,
        seq,
        stamp_ns,
    }
    .write(&mut w);
    w.u8(id);
    w.u8(u8::from(cloud.colours.is_some()));
    w.u16(0);
    w.pose(world_from_cloud);
    cloud.min.iter().for_each(|c| w.f32(*c));
    cloud.extent.iter().for_each(|c| w.f32(*c));
    w.u32(total_points);
    w.u32(count as u32);
    debug_assert_eq!(w.len(), 80);
    let mut raw = Vec::with_capacity(count * per_point);
    for i in cloud.decimated_indices(count) {
        for c in cloud.positions[i] {
            raw.extend_from_slice(&c.to_le_bytes());
        }
    }
    if let Some(colours) = &cloud.colours {
        for i in cloud.decimated_indices(count) {
            raw.extend_from_slice(&colours[i].to_le_bytes());
        }
    }
    w.bytes(&raw);
    w.into_bytes()
}

/// Encodes a coding-2 cloud message with the points of `cloud` at `indices`, in that order (the
/// session's decimation; indices past the end are skipped).
///
/// Layout after the header: `u8 id, u8 flags (bit 0: colour, bit 1: x and y predicted along
/// rays), u8 coding (2), u8 0, pose (7 f32), f32 resolution_m, u32 total_points, u32 count,
/// u32 packed_len`, then `packed_len` bytes of raw DEFLATE ([`GridCloud::pack`]) — 64 bytes
/// before them.
pub fn encode_compact_cloud(
    seq: u32,
    stamp_ns: i64,
    id: u8,
    world_from_cloud: &Isometry3<f64>,
    total_points: u32,
    cloud: &GridCloud,
    indices: &[usize],
) -> Vec<u8> {
    let count = indices.iter().filter(|&&i| i < cloud.len()).count();
    let packed = cloud.pack(indices);
    let mut w = Writer::with_capacity(64 + packed.bytes.len());
    Header {
        kind: 0x0b,
        seq,
        stamp_ns,
    }
    .write(&mut w);
    w.u8(id);
    w.u8(u8::from(cloud.colours.is_some()) | (u8::from(packed.along_rays) << 1));
    w.u8(CloudCoding::GridDelta as u8);
    w.u8(0);
    w.pose(world_from_cloud);
    w.f32(cloud.resolution_m);
    w.u32(total_points);
    w.u32(count as u32);
    w.u32(packed.bytes.len() as u32);
    debug_assert_eq!(w.len(), 64);
    w.bytes(&packed.bytes);
    w.into_bytes()
}

fn invalid(field: &'static str, why: impl Into<String>) -> DecodeError {
    DecodeError::Invalid {
        field,
        why: why.into(),
    }
}

/// Decodes a server message (the Rust reference client, tests, the fuzz target).
#[deny(clippy::indexing_slicing)]
pub fn decode_server(bytes: &[u8]) -> Result<(Header, ServerMessage), DecodeError> {
    let mut r = Reader::new(bytes);
    let header = Header::read(&mut r)?;
    let message = match header.kind {
        0x01 => ServerMessage::Hello(Hello {
            robot: r.string("hello.robot", MAX_TEXT)?,
            bridge_version: r.string("hello.bridge_version", MAX_TEXT)?,
            point_budget: r.u32("hello.point_budget")?,
            cloud_rate_hz: r.f32("hello.cloud_rate_hz")?,
            camera_rate_hz: r.f32("hello.camera_rate_hz")?,
            cloud_coding: if r.remaining() == 0 {
                CloudCoding::Box16
            } else {
                let v = r.u8("hello.cloud_coding")?;
                CloudCoding::from_u8(v).ok_or_else(|| {
                    invalid(
                        "hello.cloud_coding",
                        format!("{v} is not a coding this client knows"),
                    )
                })?
            },
        }),
        0x02 => {
            let id = r.u8("mesh.id")?;
            let _ = r.u8("mesh.reserved")?;
            let name = r.string("mesh.name", MAX_TEXT)?;
            let nv = r.u32("mesh.vertex_count")? as usize;
            let nt = r.u32("mesh.triangle_count")? as usize;
            if nv.saturating_mul(12).saturating_add(nt.saturating_mul(12)) != r.remaining() {
                return Err(invalid(
                    "mesh",
                    format!("{nv} vertices and {nt} triangles do not fill the message"),
                ));
            }
            let mut vertices = Vec::with_capacity(nv);
            for _ in 0..nv {
                vertices.push([
                    r.f32("mesh.vertex")?,
                    r.f32("mesh.vertex")?,
                    r.f32("mesh.vertex")?,
                ]);
            }
            let mut triangles = Vec::with_capacity(nt);
            for _ in 0..nt {
                let t = [
                    r.u32("mesh.triangle")?,
                    r.u32("mesh.triangle")?,
                    r.u32("mesh.triangle")?,
                ];
                if t.iter().any(|&i| i as usize >= nv) {
                    return Err(invalid("mesh.triangle", "index past the vertices"));
                }
                triangles.push(t);
            }
            ServerMessage::Mesh(Mesh {
                id,
                name,
                vertices,
                triangles,
            })
        }
        0x03 => {
            let id = r.u8("cloud.id")?;
            let flags = r.u8("cloud.flags")?;
            if flags > 1 {
                return Err(invalid("cloud.flags", format!("0x{flags:02x}")));
            }
            let _ = r.u16("cloud.reserved")?;
            let world_from_cloud = r.pose("cloud.world_from_cloud")?;
            let min = [
                r.f32("cloud.min")?,
                r.f32("cloud.min")?,
                r.f32("cloud.min")?,
            ];
            let extent = [
                r.f32("cloud.extent")?,
                r.f32("cloud.extent")?,
                r.f32("cloud.extent")?,
            ];
            let total_points = r.u32("cloud.total_points")?;
            let count = r.u32("cloud.count")? as usize;
            let per_point = if flags == 1 { 8 } else { 6 };
            if count.saturating_mul(per_point) != r.remaining() {
                return Err(invalid(
                    "cloud.count",
                    format!("{count} points do not fill {} bytes", r.remaining()),
                ));
            }
            let raw = r.bytes(count * 6, "cloud.positions")?;
            // `chunks_exact` gives whole chunks only, so the conversions cannot fail.
            let u16s = |b: &[u8]| -> Vec<u16> {
                b.chunks_exact(2)
                    .map(|p| p.try_into().map_or(0, u16::from_le_bytes))
                    .collect()
            };
            let positions = u16s(raw)
                .chunks_exact(3)
                .map(|p| p.try_into().unwrap_or([0; 3]))
                .collect();
            let colours = if flags == 1 {
                Some(u16s(r.bytes(count * 2, "cloud.colours")?))
            } else {
                None
            };
            ServerMessage::Cloud(CloudMessage {
                id,
                world_from_cloud,
                total_points,
                cloud: QuantisedCloud {
                    min,
                    extent,
                    positions,
                    colours,
                },
            })
        }
        0x04 => {
            let n = r.u8("poses.count")?;
            let mut poses = Vec::with_capacity(usize::from(n));
            for _ in 0..n {
                let raw = r.u8("poses.id")?;
                let id = PoseId::from_u8(raw)
                    .ok_or_else(|| invalid("poses.id", format!("{raw} is not a pose id")))?;
                poses.push((id, r.pose("poses.pose")?));
            }
            ServerMessage::Poses(poses)
        }
        0x05 => {
            let alpha = r.f32("telemetry.alpha")?;
            let metric = r.f32("telemetry.metric")?;
            let beta = r.f32("telemetry.beta")?;
            let estimate_trace = r.f32("telemetry.estimate_trace")?;
            let estimate_latency_ms = r.f32("telemetry.estimate_latency_ms")?;
            let source = r.u8("telemetry.source")?;
            let mode = r.u8("telemetry.mode")?;
            let estimate_valid = r.u8("telemetry.estimate_valid")? != 0;
            let _ = r.u8("telemetry.reserved")?;
            ServerMessage::Telemetry(Telemetry {
                alpha,
                metric,
                beta,
                estimate_trace,
                estimate_latency_ms,
                source,
                mode,
                estimate_valid,
                reason: r.string("telemetry.reason", MAX_TEXT)?,
                reason_detail: r.string("telemetry.reason_detail", MAX_TEXT)?,
                refused: r.string("telemetry.refused", MAX_TEXT)?,
                method: r.string("telemetry.method", MAX_TEXT)?,
            })
        }
        0x06 => ServerMessage::Event(EventMessage {
            old_alpha: r.f32("event.old_alpha")?,
            new_alpha: r.f32("event.new_alpha")?,
            source: r.u8("event.source")?,
            refusal: r.u8("event.refusal")? != 0,
            reason: r.string("event.reason", MAX_TEXT)?,
            reason_detail: r.string("event.reason_detail", MAX_TEXT)?,
        }),
        0x07 => {
            let name = r.string("camera.name", MAX_TEXT)?;
            let width = r.u16("camera.width")?;
            let height = r.u16("camera.height")?;
            let len = r.u32("camera.length")? as usize;
            let jpeg = r.bytes(len, "camera.jpeg")?.to_vec();
            ServerMessage::Camera(CameraFrame {
                name,
                width,
                height,
                jpeg,
            })
        }
        0x08 => ServerMessage::Degraded(Degraded {
            cloud_rate_hz: r.f32("degraded.cloud_rate_hz")?,
            point_budget: r.u32("degraded.point_budget")?,
            reason: r.string("degraded.reason", MAX_TEXT)?,
        }),
        0x09 => {
            let level = match r.u8("notice.level")? {
                0 => NoticeLevel::Info,
                1 => NoticeLevel::Warning,
                l => return Err(invalid("notice.level", format!("{l}"))),
            };
            ServerMessage::Notice(Notice {
                level,
                text: r.string("notice.text", MAX_TEXT)?,
            })
        }
        0x0a => {
            let k_sigma = r.f32("ellipsoids.k_sigma")?;
            let n = r.u8("ellipsoids.count")?;
            let mut items = Vec::with_capacity(usize::from(n));
            for _ in 0..n {
                let id = match r.u8("ellipsoids.id")? {
                    1 => EllipsoidId::Translation,
                    2 => EllipsoidId::RotationX,
                    3 => EllipsoidId::RotationY,
                    4 => EllipsoidId::RotationZ,
                    v => return Err(invalid("ellipsoids.id", format!("{v}"))),
                };
                let center_in_world = r.point("ellipsoids.center")?;
                let (x, y, z, w) = (
                    r.f32("ellipsoids.rotation")?,
                    r.f32("ellipsoids.rotation")?,
                    r.f32("ellipsoids.rotation")?,
                    r.f32("ellipsoids.rotation")?,
                );
                let rotation = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    f64::from(w),
                    f64::from(x),
                    f64::from(y),
                    f64::from(z),
                ));
                let radii_m = r.point("ellipsoids.radii")?.coords;
                items.push(EllipsoidMessage {
                    id,
                    center_in_world,
                    rotation,
                    radii_m,
                });
            }
            ServerMessage::Ellipsoids { k_sigma, items }
        }
        0x0b => {
            let id = r.u8("compact_cloud.id")?;
            let flags = r.u8("compact_cloud.flags")?;
            if flags > 3 {
                return Err(invalid("compact_cloud.flags", format!("0x{flags:02x}")));
            }
            let coding = r.u8("compact_cloud.coding")?;
            if coding != CloudCoding::GridDelta as u8 {
                return Err(invalid(
                    "compact_cloud.coding",
                    format!("{coding}, only coding 2 travels in this message"),
                ));
            }
            let _ = r.u8("compact_cloud.reserved")?;
            let world_from_cloud = r.pose("compact_cloud.world_from_cloud")?;
            let resolution_m = r.f32("compact_cloud.resolution_m")?;
            if resolution_m <= 0.0 {
                return Err(invalid(
                    "compact_cloud.resolution_m",
                    format!("{resolution_m}, must be positive"),
                ));
            }
            let total_points = r.u32("compact_cloud.total_points")?;
            let count = r.u32("compact_cloud.count")? as usize;
            let packed_len = r.u32("compact_cloud.packed_len")? as usize;
            if packed_len != r.remaining() {
                return Err(invalid(
                    "compact_cloud.packed_len",
                    format!("{packed_len}, but {} bytes follow", r.remaining()),
                ));
            }
            let packed = r.bytes(packed_len, "compact_cloud.points")?;
            let (cells, colours) =
                GridCloud::unpack(packed, count, flags & 1 == 1, flags & 2 == 2)?;
            ServerMessage::CompactCloud(CompactCloudMessage {
                id,
                world_from_cloud,
                total_points,
                cloud: GridCloud {
                    resolution_m,
                    cells,
                    colours,
                },
            })
        }
        k => return Err(DecodeError::UnknownKind(k)),
    };
    r.finish()?;
    Ok((header, message))
}
