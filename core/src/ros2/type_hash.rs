//! RIHS01 type hashes (ROS REP 2011, "Type version hashing"), computed from the `.msg` texts of
//! the messages spirit speaks rather than copied from a table: the type description of a message
//! and of every type it references, as JSON with the default values left out, hashed with
//! SHA-256 — what `rosidl_generator_type_description` does at build time, and what rmw_zenoh puts
//! in the last segment of every data key.
//!
//! The JSON is written by hand in the exact form rosidl hashes (Python's `json.dumps` with
//! separators `", "` and `": "`, keys in rosidl's order): a serialiser's own formatting would
//! change the hash.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use sha2::{Digest, Sha256};

/// `.msg` texts of every message spirit publishes or reads over ROS 2, by full type name. Only
/// the fields matter to the hash (constants and comments do not); the texts are the upstream
/// definitions of Jazzy/Kilted, whose hashes agree for these types.
pub const MESSAGE_DEFINITIONS: [(&str, &str); 23] = [
    ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n"),
    (
        "std_msgs/msg/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    ),
    ("std_msgs/msg/Bool", "bool data\n"),
    ("std_msgs/msg/String", "string data\n"),
    (
        "sensor_msgs/msg/JointState",
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n\
         float64[] effort\n",
    ),
    (
        "sensor_msgs/msg/PointField",
        "uint8 INT8 = 1\nuint8 UINT8 = 2\nuint8 INT16 = 3\nuint8 UINT16 = 4\nuint8 INT32 = 5\n\
         uint8 UINT32 = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n\
         string name\nuint32 offset\nuint8 datatype\nuint32 count\n",
    ),
    (
        "sensor_msgs/msg/PointCloud2",
        "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n\
         bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
    ),
    (
        "sensor_msgs/msg/Joy",
        "std_msgs/Header header\nfloat32[] axes\nint32[] buttons\n",
    ),
    (
        "geometry_msgs/msg/Point",
        "float64 x\nfloat64 y\nfloat64 z\n",
    ),
    (
        "geometry_msgs/msg/Vector3",
        "float64 x\nfloat64 y\nfloat64 z\n",
    ),
    (
        "geometry_msgs/msg/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    ),
    (
        "geometry_msgs/msg/Pose",
        "Point position\nQuaternion orientation\n",
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        "std_msgs/Header header\nPose pose\n",
    ),
    (
        "geometry_msgs/msg/PoseWithCovariance",
        "Pose pose\nfloat64[36] covariance\n",
    ),
    (
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        "std_msgs/Header header\nPoseWithCovariance pose\n",
    ),
    (
        "geometry_msgs/msg/Wrench",
        "Vector3 force\nVector3 torque\n",
    ),
    (
        "geometry_msgs/msg/WrenchStamped",
        "std_msgs/Header header\nWrench wrench\n",
    ),
    (
        "geometry_msgs/msg/Transform",
        "Vector3 translation\nQuaternion rotation\n",
    ),
    (
        "geometry_msgs/msg/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    ),
    (
        "tf2_msgs/msg/TFMessage",
        "geometry_msgs/TransformStamped[] transforms\n",
    ),
    ("diagnostic_msgs/msg/KeyValue", "string key\nstring value\n"),
    (
        "diagnostic_msgs/msg/DiagnosticStatus",
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n\
         byte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n",
    ),
    (
        "diagnostic_msgs/msg/DiagnosticArray",
        "std_msgs/Header header\nDiagnosticStatus[] status\n",
    ),
];

/// Why a hash could not be computed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TypeHashError {
    /// The type (or one it references) has no definition here.
    #[error("no .msg definition of {0}")]
    Unknown(String),
    /// A line of a definition could not be read.
    #[error("{type_name}: cannot read field line {line:?}")]
    Line {
        /// The type.
        type_name: String,
        /// The line.
        line: String,
    },
}

/// rosidl's `FieldType` ids (type_description_interfaces/msg/FieldType).
fn primitive_id(name: &str) -> Option<u8> {
    Some(match name {
        "int8" => 2,
        "uint8" | "char" => 3,
        "int16" => 4,
        "uint16" => 5,
        "int32" => 6,
        "uint32" => 7,
        "int64" => 8,
        "uint64" => 9,
        "float32" => 10,
        "float64" => 11,
        "bool" => 15,
        "byte" => 16,
        "string" => 17,
        "wstring" => 18,
        _ => return None,
    })
}

/// One field of a type description.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Field {
    name: String,
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

/// Reads the fields of `type_name` from its `.msg` text; constants (`type NAME=value`) and
/// comments are skipped, default values ignored.
fn parse_fields(type_name: &str, text: &str) -> Result<Vec<Field>, TypeHashError> {
    let package = type_name.split('/').next().unwrap_or("");
    let bad = |line: &str| TypeHashError::Line {
        type_name: type_name.to_string(),
        line: line.to_string(),
    };
    let mut fields = Vec::new();
    for raw in text.lines() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let mut words = line.split_whitespace();
        let (Some(ty), Some(name)) = (words.next(), words.next()) else {
            return Err(bad(raw));
        };
        if name.contains('=') || words.next().is_some_and(|w| w.starts_with('=')) {
            continue; // a constant
        }
        let (base, array) = match ty.split_once('[') {
            Some((base, rest)) => (base, Some(rest.trim_end_matches(']'))),
            None => (ty, None),
        };
        let (base, string_capacity) = match base.split_once("<=") {
            Some((b, n)) => (b, n.parse::<u64>().map_err(|_| bad(raw))?),
            None => (base, 0),
        };
        let (mut type_id, nested_type_name) = match primitive_id(base) {
            Some(id) if string_capacity > 0 => (id + 4, String::new()), // bounded (w)string
            Some(id) => (id, String::new()),
            None => {
                let nested = match base.split_once('/') {
                    Some((pkg, msg)) => format!("{pkg}/msg/{msg}"),
                    None => format!("{package}/msg/{base}"),
                };
                (1, nested)
            }
        };
        let mut capacity = 0;
        match array {
            None => {}
            Some("") => type_id += 144,
            Some(bound) => {
                if let Some(max) = bound.strip_prefix("<=") {
                    capacity = max.parse().map_err(|_| bad(raw))?;
                    type_id += 96;
                } else {
                    capacity = bound.parse().map_err(|_| bad(raw))?;
                    type_id += 48;
                }
            }
        }
        fields.push(Field {
            name: name.to_string(),
            type_id,
            capacity,
            string_capacity,
            nested_type_name,
        });
    }
    Ok(fields)
}

fn definition(type_name: &str) -> Result<&'static str, TypeHashError> {
    MESSAGE_DEFINITIONS
        .iter()
        .find(|(name, _)| *name == type_name)
        .map(|(_, text)| *text)
        .ok_or_else(|| TypeHashError::Unknown(type_name.to_string()))
}

fn write_description(out: &mut String, type_name: &str, fields: &[Field]) {
    let _ = write!(out, "{{\"type_name\": \"{type_name}\", \"fields\": [");
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        let _ = write!(
            out,
            "{{\"name\": \"{}\", \"type\": {{\"type_id\": {}, \"capacity\": {}, \
             \"string_capacity\": {}, \"nested_type_name\": \"{}\"}}}}",
            f.name, f.type_id, f.capacity, f.string_capacity, f.nested_type_name
        );
    }
    out.push_str("]}");
}

/// The JSON rosidl hashes for `type_name`: its description and every referenced type's,
/// sorted by name.
pub fn hash_input(type_name: &str) -> Result<String, TypeHashError> {
    let root = parse_fields(type_name, definition(type_name)?)?;
    let mut referenced: BTreeMap<String, Vec<Field>> = BTreeMap::new();
    let mut pending: Vec<String> = root
        .iter()
        .filter(|f| !f.nested_type_name.is_empty())
        .map(|f| f.nested_type_name.clone())
        .collect();
    while let Some(name) = pending.pop() {
        if referenced.contains_key(&name) {
            continue;
        }
        let fields = parse_fields(&name, definition(&name)?)?;
        pending.extend(
            fields
                .iter()
                .filter(|f| !f.nested_type_name.is_empty())
                .map(|f| f.nested_type_name.clone()),
        );
        referenced.insert(name, fields);
    }
    let mut out = String::from("{\"type_description\": ");
    write_description(&mut out, type_name, &root);
    out.push_str(", \"referenced_type_descriptions\": [");
    for (i, (name, fields)) in referenced.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        write_description(&mut out, name, fields);
    }
    out.push_str("]}");
    Ok(out)
}

/// The `ros2msg` schema text of `type_name` as rosbag2 writes it into MCAP: its `.msg` text,
/// then every type it references (depth first, each once) after a line of 80 `=` and
/// `MSG: pkg/Type`.
pub fn ros2msg_schema(type_name: &str) -> Result<String, TypeHashError> {
    fn visit(
        type_name: &str,
        out: &mut String,
        seen: &mut Vec<String>,
        root: bool,
    ) -> Result<(), TypeHashError> {
        let text = definition(type_name)?;
        if !root {
            let short = type_name.replacen("/msg/", "/", 1);
            out.push_str(&"=".repeat(80));
            let _ = write!(out, "\nMSG: {short}\n");
        }
        out.push_str(text);
        for f in parse_fields(type_name, text)? {
            if !f.nested_type_name.is_empty() && !seen.contains(&f.nested_type_name) {
                seen.push(f.nested_type_name.clone());
                visit(&f.nested_type_name, out, seen, false)?;
            }
        }
        Ok(())
    }
    let mut out = String::new();
    visit(type_name, &mut out, &mut vec![type_name.to_string()], true)?;
    Ok(out)
}

/// `RIHS01_<sha256 hex>` of `type_name` (e.g. `sensor_msgs/msg/PointCloud2`).
pub fn rihs01(type_name: &str) -> Result<String, TypeHashError> {
    let digest = Sha256::digest(hash_input(type_name)?.as_bytes());
    let mut out = String::from("RIHS01_");
    for b in digest {
        let _ = write!(out, "{b:02x}");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashes_equal_the_published_ones() {
        // The values rmw_zenoh shows in its keys on Jazzy (quoted in issue #17 and in ROS 2's
        // generated type support).
        assert_eq!(
            rihs01("sensor_msgs/msg/PointCloud2").as_deref(),
            Ok("RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5")
        );
        assert_eq!(
            rihs01("geometry_msgs/msg/PoseWithCovarianceStamped").as_deref(),
            Ok("RIHS01_26432f9803e43727d3c8f668d1fdb3c630f548af631e2f4e31382371bfea3b6e")
        );
    }

    #[test]
    fn every_definition_parses_and_an_unknown_type_is_named() {
        for (name, _) in MESSAGE_DEFINITIONS {
            assert!(rihs01(name).is_ok(), "{name}");
        }
        assert_eq!(
            rihs01("nav_msgs/msg/Odometry"),
            Err(TypeHashError::Unknown("nav_msgs/msg/Odometry".into()))
        );
    }

    #[test]
    fn constants_and_defaults_do_not_count() {
        let fields = parse_fields(
            "diagnostic_msgs/msg/DiagnosticStatus",
            definition("diagnostic_msgs/msg/DiagnosticStatus").expect("known"),
        )
        .expect("parses");
        let names: Vec<&str> = fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["level", "name", "message", "hardware_id", "values"]);
        assert_eq!(fields[0].type_id, 16);
        assert_eq!(fields[4].type_id, 1 + 144);
        assert_eq!(fields[4].nested_type_name, "diagnostic_msgs/msg/KeyValue");
        let q = parse_fields(
            "geometry_msgs/msg/Quaternion",
            definition("geometry_msgs/msg/Quaternion").expect("known"),
        )
        .expect("parses");
        assert_eq!(q.len(), 4);
    }
}
