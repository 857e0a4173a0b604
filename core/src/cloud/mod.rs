//! Point clouds and the operations every registration method needs.
//!
//! - [`PointCloud`]: positions (m) in a named frame, optional normals and colours; non-finite
//!   points are dropped on construction and counted, never propagated.
//! - [`voxel_downsample`]: one centroid per occupied voxel.
//! - [`SpatialIndex`]: a k-d tree (kiddo) with nearest, k-NN and hybrid radius queries.
//! - [`estimate_normals`]: PCA normals, oriented toward the sensor.
//! - [`OccupancyGrid`]: a dense bit grid of the cells near a point set (O(1) overlap tests).
//! - [`CropBox`]: oriented box crops.
//! - [`ply`]: PLY read/write (ASCII and binary little endian) of points, normals, colours, faces.

mod crop;
mod error;
mod nearest_tree;
mod normals;
mod occupancy;
pub mod ply;
mod point_cloud;
mod spatial_index;
mod voxel;

pub use crop::CropBox;
pub use error::CloudError;
pub use nearest_tree::NearestTree;
pub use normals::{NormalsParams, estimate_normals};
pub use occupancy::OccupancyGrid;
pub use point_cloud::PointCloud;
pub use spatial_index::{Neighbour, SpatialIndex, brute_force_knn};
pub use voxel::voxel_downsample;

#[cfg(test)]
mod tests;
