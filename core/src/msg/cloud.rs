//! [`PointCloud`] ↔ `foxglove.PointCloud` (packed float32 x, y, z; 12-byte stride), the schema
//! the Foxglove app and our console both draw. The decoder indexes nothing it read.

#![deny(clippy::indexing_slicing)]

use foxglove::messages::packed_element_field::NumericType;
use foxglove::messages::{PackedElementField, PointCloud as FoxgloveCloud, Timestamp};
use nalgebra::Point3;

use super::MsgError;
use crate::cloud::PointCloud;

const MSG: &str = "foxglove.PointCloud";

fn foxglove_timestamp(ns: i64) -> Timestamp {
    let ns = ns.max(0);
    Timestamp::new(
        u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
        (ns % 1_000_000_000) as u32,
    )
}

/// A cloud → `foxglove.PointCloud` (positions as float32; the wire is `f32`, DESIGN §2).
pub fn cloud_to_foxglove(cloud: &PointCloud) -> FoxgloveCloud {
    let mut data = Vec::with_capacity(cloud.len() * 12);
    for p in cloud.points() {
        for c in [p.x, p.y, p.z] {
            data.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    let field = |name: &str, offset| PackedElementField {
        name: name.into(),
        offset,
        r#type: NumericType::Float32 as i32,
    };
    FoxgloveCloud {
        timestamp: Some(foxglove_timestamp(cloud.stamp_ns())),
        frame_id: cloud.frame_id().to_string(),
        pose: None,
        point_stride: 12,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        data: data.into(),
    }
}

/// `foxglove.PointCloud` → a cloud: x, y, z must be float32 or float64 fields inside the stride,
/// the data a whole number of points. Non-finite points are dropped and counted by the cloud.
pub fn cloud_from_foxglove(m: &FoxgloveCloud) -> Result<PointCloud, MsgError> {
    let stride = m.point_stride as usize;
    let invalid = |field: &'static str, problem: String| MsgError::Invalid {
        message: MSG,
        field,
        problem,
    };
    if stride == 0 {
        return Err(invalid("point_stride", "is 0".into()));
    }
    if !m.data.len().is_multiple_of(stride) {
        return Err(invalid(
            "data",
            format!(
                "{} bytes is not a multiple of the stride {stride}",
                m.data.len()
            ),
        ));
    }
    let mut axes = [(0usize, 4usize); 3];
    for (k, name) in ["x", "y", "z"].iter().enumerate() {
        let f = m
            .fields
            .iter()
            .find(|f| f.name == *name)
            .ok_or(MsgError::Missing {
                message: MSG,
                field: "fields",
            })?;
        let size = match NumericType::try_from(f.r#type) {
            Ok(NumericType::Float32) => 4,
            Ok(NumericType::Float64) => 8,
            _ => {
                return Err(invalid(
                    "fields",
                    format!(
                        "field {name} has type {}, expected float32 or float64",
                        f.r#type
                    ),
                ));
            }
        };
        if f.offset as usize + size > stride {
            return Err(invalid(
                "fields",
                format!(
                    "field {name} at offset {} overruns the stride {stride}",
                    f.offset
                ),
            ));
        }
        if let Some(axis) = axes.get_mut(k) {
            *axis = (f.offset as usize, size);
        }
    }
    let points = m
        .data
        .chunks_exact(stride)
        .map(|row| {
            // In the stride by the checks above; a miss would be NaN (a dropped point), never
            // a panic.
            let read = |(offset, size): (usize, usize)| {
                let b = row.get(offset..offset + size).unwrap_or_default();
                match (<[u8; 4]>::try_from(b), <[u8; 8]>::try_from(b)) {
                    (Ok(b), _) => f64::from(f32::from_le_bytes(b)),
                    (_, Ok(b)) => f64::from_le_bytes(b),
                    _ => f64::NAN,
                }
            };
            Point3::new(read(axes[0]), read(axes[1]), read(axes[2]))
        })
        .collect();
    let stamp = m
        .timestamp
        .map_or(0, |t| i64::try_from(t.total_nanos()).unwrap_or(i64::MAX));
    Ok(PointCloud::new(m.frame_id.clone(), points).with_stamp_ns(stamp))
}
