//! [`TwinView`]: what the console draws of the digital twin — its meshes and each mode's
//! reference partition in the world — built once from core's twin.

use std::sync::Arc;

use nalgebra::{Isometry3, Point3};
use spirit_core::task_mode::TaskMode;
use spirit_core::twin::DigitalTwin;

/// A twin triangle in the world: its corners and its face normal.
pub type WorldTriangle = ([Point3<f64>; 3], nalgebra::Vector3<f64>);

/// The twin, ready to draw.
#[derive(Debug, Clone)]
pub struct TwinView {
    /// `world_from_partition` per mode ([`TaskMode::index`]).
    pub world_from_partition: [Isometry3<f64>; 4],
    /// Each mode's reference cloud `Q_m`, in the world (m).
    pub partition_in_world: [Arc<Vec<Point3<f64>>>; 4],
    /// Mesh triangles in the world.
    pub triangles: Arc<Vec<WorldTriangle>>,
    /// The robot camera's key view per mode (`world_from_sensor`).
    pub key_views: [Isometry3<f64>; 4],
    /// Centre of the task area: the mean of all partitions' points (the default camera target).
    pub task_center_in_world: Point3<f64>,
}

impl TwinView {
    /// From the built-in mock-up (DigitalTwin::mockup), ray-casting the partitions once.
    pub fn mockup() -> Result<Self, String> {
        let twin = DigitalTwin::mockup().map_err(|e| format!("twin: {e}"))?;
        Self::from_twin(&twin)
    }

    /// From a twin.
    pub fn from_twin(twin: &DigitalTwin) -> Result<Self, String> {
        let bvh = twin.bvh().map_err(|e| format!("twin: {e}"))?;
        let mut world_from_partition = [Isometry3::identity(); 4];
        let mut partition_in_world: [Arc<Vec<Point3<f64>>>; 4] = Default::default();
        for m in TaskMode::ALL {
            let p = twin.partition(m);
            world_from_partition[m.index()] = p.world_from_partition;
            let cloud = twin
                .partition_cloud(m, &bvh)
                .map_err(|e| format!("twin partition {m}: {e}"))?;
            partition_in_world[m.index()] = Arc::new(
                cloud
                    .points()
                    .iter()
                    .map(|q| p.world_from_partition * q)
                    .collect(),
            );
        }
        let mut triangles = Vec::new();
        for part in &twin.parts {
            for i in 0..part.mesh.triangles().len() {
                triangles.push((part.mesh.corners(i), part.mesh.face_normal(i)));
            }
        }
        let all: Vec<&Point3<f64>> = partition_in_world.iter().flat_map(|p| p.iter()).collect();
        let task_center_in_world = if all.is_empty() {
            Point3::origin()
        } else {
            Point3::from(
                all.iter().map(|p| p.coords).sum::<nalgebra::Vector3<f64>>() / all.len() as f64,
            )
        };
        let key_views =
            spirit_core::sim::key_views(twin).map_err(|e| format!("twin key views: {e}"))?;
        Ok(Self {
            key_views,
            task_center_in_world,
            world_from_partition,
            partition_in_world,
            triangles: Arc::new(triangles),
        })
    }
}
