//! Oriented box crops.

use nalgebra::{Isometry3, Point3, Vector3};

use super::PointCloud;

/// An oriented box: centre and axes given by `frame_from_box`, half extents (m) along its axes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CropBox {
    /// Pose of the box in the cloud's frame.
    pub frame_from_box: Isometry3<f64>,
    /// Half edge lengths along the box's x, y, z axes (m).
    pub half_extents_m: Vector3<f64>,
}

impl CropBox {
    /// An axis-aligned box from its two corners.
    pub fn axis_aligned(min: Point3<f64>, max: Point3<f64>) -> Self {
        let centre = nalgebra::center(&min, &max);
        Self {
            frame_from_box: Isometry3::translation(centre.x, centre.y, centre.z),
            half_extents_m: (max - min) * 0.5,
        }
    }

    /// True if `p_in_frame` lies inside the box (boundary included).
    pub fn contains(&self, p_in_frame: &Point3<f64>) -> bool {
        let p_in_box = self.frame_from_box.inverse_transform_point(p_in_frame);
        (0..3).all(|k| p_in_box[k].abs() <= self.half_extents_m[k])
    }

    /// The points of `cloud` inside the box, attributes kept.
    pub fn crop(&self, cloud: &PointCloud) -> PointCloud {
        let keep: Vec<usize> = (0..cloud.len())
            .filter(|&i| self.contains(&cloud.points()[i]))
            .collect();
        cloud.select(&keep)
    }
}
