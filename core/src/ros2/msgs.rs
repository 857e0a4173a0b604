//! The ROS 2 messages spirit reads and writes, in CDR ([`super::cdr`]), field by field as their
//! `.msg` definitions ([`super::type_hash::MESSAGE_DEFINITIONS`]) lay them out.
//!
//! In: `sensor_msgs/PointCloud2` (any layout of float32 or float64 x/y/z, padding and other
//! fields skipped, organised or not, either byte order; non-finite points dropped and counted),
//! `tf2_msgs/TFMessage`, `geometry_msgs/PoseStamped`, `sensor_msgs/Joy`, `std_msgs/Bool`,
//! `std_msgs/String` (the task mode), `sensor_msgs/JointState` (the valve), and
//! `geometry_msgs/WrenchStamped` for a simulated ROS robot. Out: `geometry_msgs/PoseWithCovarianceStamped` (spirit's Σ over `[δt; δω]` is ROS's row-major
//! 6×6 over (x, y, z, rotation about X, Y, Z) unchanged: DESIGN §2 orders it so),
//! `geometry_msgs/WrenchStamped`, `diagnostic_msgs/DiagnosticArray`, and PointCloud2/TF for a
//! simulated ROS robot.

#![deny(clippy::indexing_slicing)]

use nalgebra::{Isometry3, Matrix6, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::cdr::{CdrError, CdrReader, CdrWriter};
use crate::cloud::PointCloud;

/// Why a ROS message was refused. Each names the message and, where it is one field, the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RosMsgError {
    /// The CDR bytes are malformed.
    #[error("{message}: {cause}")]
    Cdr {
        /// Message type.
        message: &'static str,
        /// Why.
        cause: CdrError,
    },
    /// Decoded, but a field's value is unusable.
    #[error("{message}.{field}: {problem}")]
    Invalid {
        /// Message type.
        message: &'static str,
        /// Field.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

fn cdr(message: &'static str) -> impl Fn(CdrError) -> RosMsgError {
    move |cause| RosMsgError::Cdr { message, cause }
}

/// `std_msgs/Header`: the stamp (ns since the epoch) and the frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// `stamp` as ns since the epoch.
    pub stamp_ns: i64,
    /// `frame_id`.
    pub frame_id: String,
}

impl Header {
    fn write(&self, w: &mut CdrWriter) {
        let sec = self.stamp_ns.div_euclid(1_000_000_000);
        let nanosec = self.stamp_ns.rem_euclid(1_000_000_000);
        w.i32(i32::try_from(sec).unwrap_or(if sec < 0 { i32::MIN } else { i32::MAX }));
        w.u32(u32::try_from(nanosec).unwrap_or(0));
        w.string(&self.frame_id);
    }

    fn read(r: &mut CdrReader<'_>, message: &'static str) -> Result<Self, RosMsgError> {
        let sec = r.i32("header.stamp.sec").map_err(cdr(message))?;
        let nanosec = r.u32("header.stamp.nanosec").map_err(cdr(message))?;
        if nanosec >= 1_000_000_000 {
            return Err(RosMsgError::Invalid {
                message,
                field: "header.stamp.nanosec",
                problem: format!("{nanosec} is not below 10⁹"),
            });
        }
        let frame_id = r.string("header.frame_id").map_err(cdr(message))?;
        Ok(Self {
            stamp_ns: i64::from(sec) * 1_000_000_000 + i64::from(nanosec),
            frame_id: frame_id.to_string(),
        })
    }
}

fn write_pose(w: &mut CdrWriter, pose: &Isometry3<f64>) {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    w.f64_array(&[t.x, t.y, t.z, q.i, q.j, q.k, q.w]);
}

fn read_pose(
    r: &mut CdrReader<'_>,
    message: &'static str,
    field: &'static str,
) -> Result<Isometry3<f64>, RosMsgError> {
    let [x, y, z, qx, qy, qz, qw] = r.f64_array::<7>(field).map_err(cdr(message))?;
    isometry(message, field, Vector3::new(x, y, z), [qx, qy, qz, qw])
}

fn isometry(
    message: &'static str,
    field: &'static str,
    t: Vector3<f64>,
    [qx, qy, qz, qw]: [f64; 4],
) -> Result<Isometry3<f64>, RosMsgError> {
    let q = Quaternion::new(qw, qx, qy, qz);
    let norm = q.norm();
    if !(t.iter().all(|v| v.is_finite()) && norm.is_finite() && (norm - 1.0).abs() < 1e-3) {
        return Err(RosMsgError::Invalid {
            message,
            field,
            problem: format!("not a rigid transform (translation {t:?}, quaternion norm {norm})"),
        });
    }
    Ok(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::new_normalize(q),
    ))
}

/// `geometry_msgs/PoseWithCovarianceStamped`.
pub const POSE_WITH_COVARIANCE_STAMPED: &str = "geometry_msgs/msg/PoseWithCovarianceStamped";
/// `sensor_msgs/PointCloud2`.
pub const POINT_CLOUD2: &str = "sensor_msgs/msg/PointCloud2";
/// `tf2_msgs/TFMessage`.
pub const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";
/// `geometry_msgs/PoseStamped`.
pub const POSE_STAMPED: &str = "geometry_msgs/msg/PoseStamped";
/// `std_msgs/String`.
pub const STRING: &str = "std_msgs/msg/String";
/// `sensor_msgs/JointState`.
pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";
/// `geometry_msgs/WrenchStamped`.
pub const WRENCH_STAMPED: &str = "geometry_msgs/msg/WrenchStamped";
/// `sensor_msgs/Joy`.
pub const JOY: &str = "sensor_msgs/msg/Joy";
/// `std_msgs/Bool`.
pub const BOOL: &str = "std_msgs/msg/Bool";
/// `diagnostic_msgs/DiagnosticArray`.
pub const DIAGNOSTIC_ARRAY: &str = "diagnostic_msgs/msg/DiagnosticArray";

/// A pose with its covariance, in `header.frame_id`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseWithCovarianceStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose (`frame_from_child`: here `partition_from_sensor`).
    pub pose: Isometry3<f64>,
    /// Row-major 6×6 over (x, y, z, rot X, rot Y, rot Z): spirit's `[δt; δω]`.
    pub covariance: Matrix6<f64>,
}

impl PoseWithCovarianceStamped {
    /// CDR bytes, header included.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(400);
        self.header.write(&mut w);
        write_pose(&mut w, &self.pose);
        // Row-major: element (i, j) at 6i + j; nalgebra stores column-major, so walk rows.
        for row in self.covariance.row_iter() {
            for &v in row.iter() {
                w.f64(v);
            }
        }
        w.into_bytes()
    }

    /// Reads one; the pose must be rigid (the covariance is returned as sent: the authority
    /// checks it).
    pub fn decode(payload: &[u8]) -> Result<Self, RosMsgError> {
        const M: &str = POSE_WITH_COVARIANCE_STAMPED;
        let mut r = CdrReader::new(payload).map_err(cdr(M))?;
        let header = Header::read(&mut r, M)?;
        let pose = read_pose(&mut r, M, "pose.pose")?;
        let c = r.f64_array::<36>("pose.covariance").map_err(cdr(M))?;
        Ok(Self {
            header,
            pose,
            covariance: Matrix6::from_row_slice(&c),
        })
    }
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// `frame_from_child`.
    pub pose: Isometry3<f64>,
}

impl PoseStamped {
    /// CDR bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(96);
        self.header.write(&mut w);
        write_pose(&mut w, &self.pose);
        w.into_bytes()
    }

    /// Reads one (the pose must be rigid).
    pub fn decode(payload: &[u8]) -> Result<Self, RosMsgError> {
        const M: &str = POSE_STAMPED;
        let mut r = CdrReader::new(payload).map_err(cdr(M))?;
        let header = Header::read(&mut r, M)?;
        let pose = read_pose(&mut r, M, "pose")?;
        Ok(Self { header, pose })
    }
}

/// `geometry_msgs/WrenchStamped`.
#[derive(Debug, Clone, PartialEq)]
pub struct WrenchStamped {
    /// Stamp and frame.
    pub header: Header,
    /// Force (N).
    pub force: Vector3<f64>,
    /// Torque (N·m).
    pub torque: Vector3<f64>,
}

impl WrenchStamped {
    /// CDR bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(80);
        self.header.write(&mut w);
        w.f64_array(self.force.as_slice());
        w.f64_array(self.torque.as_slice());
        w.into_bytes()
    }

    /// Reads one (a non-finite force or torque refuses it: it would reach the robot).
    pub fn decode(payload: &[u8]) -> Result<Self, RosMsgError> {
        const M: &str = WRENCH_STAMPED;
        let mut r = CdrReader::new(payload).map_err(cdr(M))?;
        let header = Header::read(&mut r, M)?;
        let [fx, fy, fz, tx, ty, tz] = r.f64_array::<6>("wrench").map_err(cdr(M))?;
        let (force, torque) = (Vector3::new(fx, fy, fz), Vector3::new(tx, ty, tz));
        if !force.iter().chain(torque.iter()).all(|v| v.is_finite()) {
            return Err(RosMsgError::Invalid {
                message: M,
                field: "wrench",
                problem: format!("not finite (force {force:?}, torque {torque:?})"),
            });
        }
        Ok(Self {
            header,
            force,
            torque,
        })
    }
}

/// `sensor_msgs/JointState`: names and positions (velocity and effort are written empty and
/// read past).
#[derive(Debug, Clone, PartialEq)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// `(name, position)` per joint (rad or m).
    pub positions: Vec<(String, f64)>,
}

impl JointState {
    /// CDR bytes.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(64 + 24 * self.positions.len());
        self.header.write(&mut w);
        w.sequence_len(self.positions.len());
        for (name, _) in &self.positions {
            w.string(name);
        }
        w.sequence_len(self.positions.len());
        for (_, p) in &self.positions {
            w.f64(*p);
        }
        w.sequence_len(0);
        w.sequence_len(0);
        w.into_bytes()
    }

    /// Reads one; `position` must be as long as `name` (ROS leaves it empty only for joints it
    /// does not measure, which spirit cannot use).
    pub fn decode(payload: &[u8]) -> Result<Self, RosMsgError> {
        const M: &str = JOINT_STATE;
        let mut r = CdrReader::new(payload).map_err(cdr(M))?;
        let header = Header::read(&mut r, M)?;
        let n = r.sequence_len("name", 4).map_err(cdr(M))?;
        let names = (0..n)
            .map(|_| r.string("name").map(str::to_string))
            .collect::<Result<Vec<_>, _>>()
            .map_err(cdr(M))?;
        let m = r.sequence_len("position", 8).map_err(cdr(M))?;
        if m != n {
            return Err(RosMsgError::Invalid {
                message: M,
                field: "position",
                problem: format!("{m} positions for {n} names"),
            });
        }
        let positions = names
            .into_iter()
            .map(|name| r.f64("position").map(|p| (name, p)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(cdr(M))?;
        Ok(Self { header, positions })
    }
}

/// `std_msgs/String`: CDR bytes.
pub fn encode_string(data: &str) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(16 + data.len());
    w.string(data);
    w.into_bytes()
}

/// Reads a `std_msgs/String`.
pub fn decode_string(payload: &[u8]) -> Result<String, RosMsgError> {
    let mut r = CdrReader::new(payload).map_err(cdr(STRING))?;
    r.string("data").map(str::to_string).map_err(cdr(STRING))
}

/// `std_msgs/Bool`: CDR bytes.
pub fn encode_bool(data: bool) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(8);
    w.bool(data);
    w.into_bytes()
}

/// `sensor_msgs/Joy` with no axes: CDR bytes (a simulated pedal).
pub fn encode_joy_buttons(header: &Header, buttons: &[i32]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(48 + 4 * buttons.len());
    header.write(&mut w);
    w.sequence_len(0);
    w.sequence_len(buttons.len());
    for b in buttons {
        w.i32(*b);
    }
    w.into_bytes()
}

/// One `geometry_msgs/TransformStamped`: `parent_from_child` at a stamp.
#[derive(Debug, Clone, PartialEq)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub parent_from_child: Isometry3<f64>,
}

/// `tf2_msgs/TFMessage`: CDR bytes of `transforms`.
pub fn encode_tf_message(transforms: &[TransformStamped]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(16 + 120 * transforms.len());
    w.sequence_len(transforms.len());
    for t in transforms {
        t.header.write(&mut w);
        w.string(&t.child_frame_id);
        write_pose(&mut w, &t.parent_from_child);
    }
    w.into_bytes()
}

/// Reads a `tf2_msgs/TFMessage`; a transform that is not rigid refuses the message.
pub fn decode_tf_message(payload: &[u8]) -> Result<Vec<TransformStamped>, RosMsgError> {
    const M: &str = TF_MESSAGE;
    let mut r = CdrReader::new(payload).map_err(cdr(M))?;
    // A TransformStamped takes at least 4 + 4 + 4 + 4 + 56 bytes.
    let n = r.sequence_len("transforms", 72).map_err(cdr(M))?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = Header::read(&mut r, M)?;
        let child = r.string("transforms.child_frame_id").map_err(cdr(M))?;
        let parent_from_child = read_pose(&mut r, M, "transforms.transform")?;
        out.push(TransformStamped {
            header,
            child_frame_id: child.to_string(),
            parent_from_child,
        });
    }
    Ok(out)
}

/// `sensor_msgs/Joy`: the buttons (axes are read past, not kept).
pub fn decode_joy_buttons(payload: &[u8]) -> Result<(Header, Vec<i32>), RosMsgError> {
    const M: &str = JOY;
    let mut r = CdrReader::new(payload).map_err(cdr(M))?;
    let header = Header::read(&mut r, M)?;
    let axes = r.sequence_len("axes", 4).map_err(cdr(M))?;
    for _ in 0..axes {
        r.f32("axes").map_err(cdr(M))?;
    }
    let n = r.sequence_len("buttons", 4).map_err(cdr(M))?;
    let buttons = (0..n)
        .map(|_| r.i32("buttons"))
        .collect::<Result<Vec<_>, _>>()
        .map_err(cdr(M))?;
    Ok((header, buttons))
}

/// `std_msgs/Bool`.
pub fn decode_bool(payload: &[u8]) -> Result<bool, RosMsgError> {
    let mut r = CdrReader::new(payload).map_err(cdr(BOOL))?;
    r.bool("data").map_err(cdr(BOOL))
}

/// One `diagnostic_msgs/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DiagnosticStatus {
    /// 0 OK, 1 WARN, 2 ERROR, 3 STALE.
    pub level: u8,
    /// Name (e.g. `spirit/authority`).
    pub name: String,
    /// One line.
    pub message: String,
    /// The robot.
    pub hardware_id: String,
    /// Key/value pairs (α, tr Σ, β, source, reason).
    pub values: Vec<(String, String)>,
}

/// `diagnostic_msgs/DiagnosticArray`: CDR bytes.
pub fn encode_diagnostic_array(header: &Header, status: &[DiagnosticStatus]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(256);
    header.write(&mut w);
    w.sequence_len(status.len());
    for s in status {
        w.u8(s.level);
        w.string(&s.name);
        w.string(&s.message);
        w.string(&s.hardware_id);
        w.sequence_len(s.values.len());
        for (k, v) in &s.values {
            w.string(k);
            w.string(v);
        }
    }
    w.into_bytes()
}

/// PointField datatypes (sensor_msgs/PointField constants).
const FLOAT32: u8 = 7;
const FLOAT64: u8 = 8;

/// What a PointCloud2 held besides its finite points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CloudCounts {
    /// Points in the message (width × height).
    pub points: usize,
    /// Of them not finite (NaN marks "no return" in organised clouds), dropped.
    pub non_finite: usize,
}

/// One coordinate's place in a point.
#[derive(Debug, Clone, Copy)]
struct Coordinate {
    offset: usize,
    float64: bool,
}

/// Reads a `sensor_msgs/PointCloud2` into a cloud in `header.frame_id`, stamped: x, y, z as
/// float32 or float64 at any offsets (other fields and padding skipped), rows of `row_step`
/// bytes, either byte order. Refused: fields without x/y/z, other types for them, `data` shorter
/// than `row_step × height`, a point or row that does not fit its step.
pub fn decode_point_cloud2(payload: &[u8]) -> Result<(PointCloud, CloudCounts), RosMsgError> {
    const M: &str = POINT_CLOUD2;
    let invalid = |field: &'static str, problem: String| RosMsgError::Invalid {
        message: M,
        field,
        problem,
    };
    let mut r = CdrReader::new(payload).map_err(cdr(M))?;
    let header = Header::read(&mut r, M)?;
    let height = r.u32("height").map_err(cdr(M))? as usize;
    let width = r.u32("width").map_err(cdr(M))? as usize;
    // A PointField takes at least 4 + 1 + 4 + 1 + 4 bytes.
    let n_fields = r.sequence_len("fields", 14).map_err(cdr(M))?;
    let mut xyz: [Option<Coordinate>; 3] = [None; 3];
    for _ in 0..n_fields {
        let name = r.string("fields.name").map_err(cdr(M))?;
        let offset = r.u32("fields.offset").map_err(cdr(M))? as usize;
        let datatype = r.u8("fields.datatype").map_err(cdr(M))?;
        let count = r.u32("fields.count").map_err(cdr(M))?;
        let axis = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => continue,
        };
        let float64 = match datatype {
            FLOAT32 => false,
            FLOAT64 => true,
            other => {
                return Err(invalid(
                    "fields.datatype",
                    format!("{name} has datatype {other}; spirit reads float32 (7) or float64 (8)"),
                ));
            }
        };
        if count != 1 {
            return Err(invalid(
                "fields.count",
                format!("{name} has count {count}, expected 1"),
            ));
        }
        if let Some(slot) = xyz.get_mut(axis) {
            *slot = Some(Coordinate { offset, float64 });
        }
    }
    let [Some(x), Some(y), Some(z)] = xyz else {
        return Err(invalid("fields", "no x, y and z fields".into()));
    };
    let big_endian = r.bool("is_bigendian").map_err(cdr(M))?;
    let point_step = r.u32("point_step").map_err(cdr(M))? as usize;
    let row_step = r.u32("row_step").map_err(cdr(M))? as usize;
    let data = r.bytes("data").map_err(cdr(M))?;
    for c in [x, y, z] {
        let size = if c.float64 { 8 } else { 4 };
        if c.offset + size > point_step {
            return Err(invalid(
                "point_step",
                format!(
                    "a coordinate at offset {} does not fit a point of {point_step} bytes",
                    c.offset
                ),
            ));
        }
    }
    let row_bytes = width.checked_mul(point_step);
    if row_bytes.is_none_or(|b| b > row_step) {
        return Err(invalid(
            "row_step",
            format!("{width} points of {point_step} bytes do not fit a row of {row_step} bytes"),
        ));
    }
    let needed = row_step.checked_mul(height);
    if needed != Some(data.len()) {
        return Err(invalid(
            "data",
            format!(
                "{} bytes, but height {height} × row_step {row_step} is {}",
                data.len(),
                needed.map_or_else(|| "too large".into(), |n| n.to_string())
            ),
        ));
    }
    let read = |point: &[u8], c: Coordinate| -> f64 {
        let at = |n: usize| -> Option<&[u8]> { point.get(c.offset..c.offset + n) };
        if c.float64 {
            let mut b = [0u8; 8];
            if let Some(s) = at(8) {
                b.copy_from_slice(s);
            }
            if big_endian {
                f64::from_be_bytes(b)
            } else {
                f64::from_le_bytes(b)
            }
        } else {
            let mut b = [0u8; 4];
            if let Some(s) = at(4) {
                b.copy_from_slice(s);
            }
            f64::from(if big_endian {
                f32::from_be_bytes(b)
            } else {
                f32::from_le_bytes(b)
            })
        }
    };
    let mut points = Vec::with_capacity(width.saturating_mul(height));
    if point_step > 0 {
        let rows = data.chunks_exact(row_step.max(1)).take(height);
        if !big_endian && !x.float64 && !y.float64 && !z.float64 {
            // What depth drivers send: one branch-free loop (the offsets were checked above).
            let f = |point: &[u8], c: Coordinate| -> f64 {
                point
                    .get(c.offset..c.offset + 4)
                    .and_then(|s| <[u8; 4]>::try_from(s).ok())
                    .map_or(f64::NAN, |b| f64::from(f32::from_le_bytes(b)))
            };
            for row in rows {
                for point in row.chunks_exact(point_step).take(width) {
                    points.push(Point3::new(f(point, x), f(point, y), f(point, z)));
                }
            }
        } else {
            for row in rows {
                for point in row.chunks_exact(point_step).take(width) {
                    points.push(Point3::new(read(point, x), read(point, y), read(point, z)));
                }
            }
        }
    }
    let total = points.len();
    let cloud = PointCloud::new(header.frame_id, points).with_stamp_ns(header.stamp_ns);
    let counts = CloudCounts {
        points: total,
        non_finite: cloud.non_finite_dropped(),
    };
    Ok((cloud, counts))
}

/// A `sensor_msgs/PointCloud2` of `points` (x, y, z float32, 12 bytes a point, unorganised,
/// dense): what a ROS depth driver publishes once NaNs are removed.
pub fn encode_point_cloud2(header: &Header, points: &[Point3<f64>]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(96 + 12 * points.len());
    header.write(&mut w);
    w.u32(1);
    w.u32(u32::try_from(points.len()).unwrap_or(u32::MAX));
    w.sequence_len(3);
    for (i, name) in ["x", "y", "z"].iter().enumerate() {
        w.string(name);
        w.u32(4 * i as u32);
        w.u8(FLOAT32);
        w.u32(1);
    }
    w.bool(false);
    w.u32(12);
    w.u32(u32::try_from(12 * points.len()).unwrap_or(u32::MAX));
    w.bytes_with(12 * points.len(), |data| {
        for (dst, p) in data.chunks_exact_mut(12).zip(points) {
            for (d, v) in dst.chunks_exact_mut(4).zip([p.x, p.y, p.z]) {
                d.copy_from_slice(&(v as f32).to_le_bytes());
            }
        }
    });
    w.bool(true);
    w.into_bytes()
}

#[cfg(test)]
#[allow(clippy::indexing_slicing, reason = "tests index what they built")]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            stamp_ns: 1_700_000_000_250_000_000,
            frame_id: "camera_link".into(),
        }
    }

    /// A PointCloud2 with the given fields (name, offset, datatype), `point_step`, rows and data.
    fn cloud2(
        fields: &[(&str, u32, u8)],
        big_endian: bool,
        point_step: u32,
        (width, height, row_step): (u32, u32, u32),
        data: &[u8],
    ) -> Vec<u8> {
        let mut w = CdrWriter::default();
        header().write(&mut w);
        w.u32(height);
        w.u32(width);
        w.sequence_len(fields.len());
        for (name, offset, datatype) in fields {
            w.string(name);
            w.u32(*offset);
            w.u8(*datatype);
            w.u32(1);
        }
        w.bool(big_endian);
        w.u32(point_step);
        w.u32(row_step);
        w.bytes(data);
        w.bool(false);
        w.into_bytes()
    }

    #[test]
    fn our_cloud_round_trips_and_a_big_endian_float64_cloud_reads_the_same() {
        let points = vec![Point3::new(1.0, 2.0, 3.0), Point3::new(-0.5, 0.25, 4.0)];
        let (cloud, counts) =
            decode_point_cloud2(&encode_point_cloud2(&header(), &points)).expect("decodes");
        assert_eq!(cloud.points(), points.as_slice());
        assert_eq!(cloud.stamp_ns(), header().stamp_ns);
        assert_eq!(
            counts,
            CloudCounts {
                points: 2,
                non_finite: 0
            }
        );
        let mut data = Vec::new();
        for p in &points {
            for v in [p.x, p.y, p.z] {
                data.extend_from_slice(&v.to_be_bytes());
            }
            data.extend_from_slice(&[0; 8]); // another field's bytes
        }
        let xyz = [("x", 0, FLOAT64), ("y", 8, FLOAT64), ("z", 16, FLOAT64)];
        let bytes = cloud2(&xyz, true, 32, (2, 1, 64), &data);
        let (cloud, _) = decode_point_cloud2(&bytes).expect("decodes");
        assert_eq!(cloud.points(), points.as_slice());
    }

    #[test]
    fn a_cloud_that_disagrees_with_itself_is_refused_by_field() {
        let xyz = [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32)];
        let field = |bytes: Vec<u8>| match decode_point_cloud2(&bytes) {
            Err(RosMsgError::Invalid { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        // data shorter than row_step × height.
        assert_eq!(field(cloud2(&xyz, false, 12, (2, 1, 24), &[0; 20])), "data");
        // no z.
        assert_eq!(
            field(cloud2(&xyz[..2], false, 12, (1, 1, 12), &[0; 12])),
            "fields"
        );
        // an integer x.
        let int_x = [("x", 0, 5), ("y", 4, FLOAT32), ("z", 8, FLOAT32)];
        assert_eq!(
            field(cloud2(&int_x, false, 12, (1, 1, 12), &[0; 12])),
            "fields.datatype"
        );
        // a coordinate outside its point.
        assert_eq!(
            field(cloud2(&xyz, false, 8, (1, 1, 8), &[0; 8])),
            "point_step"
        );
        // rows narrower than their points.
        assert_eq!(
            field(cloud2(&xyz, false, 12, (2, 1, 12), &[0; 12])),
            "row_step"
        );
        // a wrong encapsulation header, and a cut.
        let mut bytes = encode_point_cloud2(&header(), &[Point3::new(1.0, 1.0, 1.0)]);
        assert!(matches!(
            decode_point_cloud2(&bytes[..bytes.len() - 6]),
            Err(RosMsgError::Cdr { .. })
        ));
        bytes[1] = 0x00;
        assert!(matches!(
            decode_point_cloud2(&bytes),
            Err(RosMsgError::Cdr {
                cause: CdrError::Header { .. },
                ..
            })
        ));
    }

    #[test]
    fn poses_and_transforms_round_trip_and_a_broken_rotation_is_refused() {
        let pose = Isometry3::from_parts(
            Translation3::new(1.0, -2.0, 0.5),
            UnitQuaternion::from_euler_angles(0.3, 0.2, -0.1),
        );
        let covariance = Matrix6::from_fn(|i, j| (i * 6 + j) as f64);
        let m = PoseWithCovarianceStamped {
            header: header(),
            pose,
            covariance,
        };
        let back = PoseWithCovarianceStamped::decode(&m.encode()).expect("decodes");
        assert_eq!(back.header, m.header);
        assert!((back.pose.to_homogeneous() - pose.to_homogeneous()).norm() < 1e-15);
        assert_eq!(back.covariance, covariance);
        let tf = TransformStamped {
            header: header(),
            child_frame_id: "tool0".into(),
            parent_from_child: pose,
        };
        let decoded = decode_tf_message(&encode_tf_message(&[tf.clone(), tf.clone()])).expect("tf");
        assert_eq!(decoded.len(), 2);
        assert_eq!(decoded[1].child_frame_id, "tool0");
        let mut w = CdrWriter::default();
        header().write(&mut w);
        w.f64_array(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]); // a zero quaternion
        assert!(matches!(
            PoseStamped::decode(&w.into_bytes()),
            Err(RosMsgError::Invalid { field: "pose", .. })
        ));
    }
}
