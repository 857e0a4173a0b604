//! The digital twin of the industrial mock-up (paper Fig. 2) and its synthetic depth sensor,
//! replacing the paper's BlenderProc pipeline.
//!
//! - [`TriangleMesh`] and [`primitives`]: meshes with outward-facing triangles.
//! - [`DigitalTwin::mockup`]: floor, three pipes at different heights with gaps a crawler cannot
//!   cross, a flange valve with a handwheel, a crawler cage; and [`TaskMode`] partitions with key
//!   views.
//! - [`Bvh`]: ray casting; [`DepthCamera`]: a pinhole depth sensor with depth-dependent noise
//!   and dropout, returning clouds in the sensor frame.
//! - [`sample_views`]: the paper's per-regime viewpoints; [`corrupt_ood`]: its OOD corruption.
//! - [`mesh_io`]: export to and load from a directory (PLY meshes + `twin.json`).
//! - [`generated`]: seeded scenes unlike the mock-up (a room, a plant, clutter) for benchmarks
//!   that must not fit it.

mod bvh;
mod corruption;
mod depth_camera;
mod depth_image;
mod error;
pub mod generated;
mod mesh;
pub mod mesh_io;
pub mod mockup;
pub mod primitives;
mod views;

pub use crate::task_mode::TaskMode;
pub use bvh::{Bvh, RayHit};
pub use corruption::{OodParams, corrupt_ood, displace_fraction};
pub use depth_camera::{DepthCamera, DepthNoise, PinholeIntrinsics};
pub use depth_image::depth_image;
pub use error::TwinError;
pub use mesh::TriangleMesh;
pub use mockup::{DigitalTwin, MIN_PARTITION_POINTS, Partition, TwinPart};
pub use views::{ViewSamplingParams, ViewSet, ViewSplit, look_at, sample_views};

#[cfg(test)]
mod tests;
