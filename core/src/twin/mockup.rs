//! [`DigitalTwin`]: the industrial mock-up of paper Fig. 2, built procedurally.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::primitives::{cuboid, cylinder, quad, torus};
use super::{Bvh, DepthCamera, DepthNoise, PinholeIntrinsics, TaskMode, TriangleMesh, TwinError};
use crate::cloud::{CropBox, PointCloud, voxel_downsample};

/// One named rigid part of the twin (a pipe, the valve, the cage …), in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct TwinPart {
    /// Part name (also its file name on export).
    pub name: String,
    /// Its mesh, in the world frame.
    pub mesh: TriangleMesh,
}

/// The reference region `Q_m` of one task mode (paper Fig. 3, left) and the view the robot has
/// of it while doing the task.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Partition {
    /// The task mode.
    pub mode: TaskMode,
    /// The crop of the twin that forms `Q_m`, in the world frame.
    pub crop: CropBox,
    /// The partition frame: `Q_m` is stored in it, registration returns `partition_from_sensor`.
    pub world_from_partition: Isometry3<f64>,
    /// Camera position of the key view (world, m).
    pub key_eye: Point3<f64>,
    /// The point the key view looks at (world, m).
    pub key_target: Point3<f64>,
}

/// The digital twin: parts plus one partition per task mode. World frame: z up, floor at z = 0,
/// pipes along x.
#[derive(Debug, Clone, PartialEq)]
pub struct DigitalTwin {
    /// The parts.
    pub parts: Vec<TwinPart>,
    /// One partition per mode, in [`TaskMode::ALL`] order.
    pub partitions: Vec<Partition>,
}

/// The fewest points a mode's reference cloud `Q_m` may have. Registration needs ten
/// correspondences at the very least; a partition a hundred times sparser than the mock-up's
/// (≈ 10⁴ points on a 1 cm grid) is a crop or key view that misses the object.
pub const MIN_PARTITION_POINTS: usize = 100;

/// Pipe radius (m), about a DN200 line.
pub const PIPE_RADIUS_M: f64 = 0.1;

/// Centre line of the three pipes: (x start, x end, height z), m. The 0.3 m gaps between their
/// ends are what a magnetic crawler cannot cross.
pub const PIPES: [(f64, f64, f64); 3] = [(-2.6, -1.0, 1.0), (-0.7, 0.9, 1.3), (1.2, 2.8, 1.1)];

/// Where the valve sits on the middle pipe (x, m) and the handwheel's height (z, m).
pub const VALVE_X_M: f64 = 0.1;
/// Handwheel height above the floor (m).
pub const HANDWHEEL_Z_M: f64 = 1.85;
/// Where the pressure gauge stands on the far pipe (x, m).
pub const GAUGE_X_M: f64 = 1.55;
/// The cage's starting position on the first pipe (x, m).
pub const CAGE_X_M: f64 = -1.8;
/// Where the cage is to be placed on the far pipe (x, m).
pub const CAGE_PLACE_X_M: f64 = 1.9;

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

fn part(name: &str, pieces: Result<Vec<TriangleMesh>, TwinError>) -> Result<TwinPart, TwinError> {
    Ok(TwinPart {
        name: name.to_string(),
        mesh: TriangleMesh::merged(name, &pieces?)?,
    })
}

fn aabb(min: [f64; 3], max: [f64; 3]) -> CropBox {
    CropBox::axis_aligned(Point3::from(min), Point3::from(max))
}

impl DigitalTwin {
    /// The mock-up of paper Fig. 2, the same on every call.
    pub fn mockup() -> Result<Self, TwinError> {
        let mut parts = vec![part(
            "floor",
            Ok(vec![quad("floor", &at(0.1, 0.0, 0.0), 3.2, 1.5)?]),
        )?];
        for (k, &(x0, x1, z)) in PIPES.iter().enumerate() {
            let name = format!("pipe_{}", ["a", "b", "c"][k]);
            let post_half = (z - PIPE_RADIUS_M) / 2.0;
            let pieces = vec![
                cylinder(
                    &name,
                    Point3::new(x0, 0.0, z),
                    Point3::new(x1, 0.0, z),
                    PIPE_RADIUS_M,
                    32,
                )?,
                cuboid(
                    &name,
                    &at(x0 + 0.25, 0.0, post_half),
                    Vector3::new(0.04, 0.04, post_half),
                )?,
                cuboid(
                    &name,
                    &at(x1 - 0.25, 0.0, post_half),
                    Vector3::new(0.04, 0.04, post_half),
                )?,
                // foot plates make the supports asymmetric along the pipe
                cuboid(
                    &name,
                    &at(x0 + 0.25, 0.0, 0.01),
                    Vector3::new(0.12, 0.15, 0.01),
                )?,
                cuboid(
                    &name,
                    &at(x1 - 0.25, 0.0, 0.01),
                    Vector3::new(0.12, 0.15, 0.01),
                )?,
            ];
            parts.push(part(&name, Ok(pieces))?);
        }
        parts.push(part("gauge", Self::gauge())?);
        parts.push(part("valve", Self::valve())?);
        parts.push(part("cage", Self::cage(CAGE_X_M))?);
        Ok(Self {
            parts,
            partitions: Self::partitions(),
        })
    }

    fn valve() -> Result<Vec<TriangleMesh>, TwinError> {
        let (x, z) = (VALVE_X_M, PIPES[1].2);
        let mut v = vec![
            cylinder(
                "valve",
                Point3::new(x - 0.16, 0.0, z),
                Point3::new(x - 0.12, 0.0, z),
                0.2,
                32,
            )?,
            cylinder(
                "valve",
                Point3::new(x + 0.12, 0.0, z),
                Point3::new(x + 0.16, 0.0, z),
                0.2,
                32,
            )?,
            cuboid("valve", &at(x, 0.0, z), Vector3::new(0.12, 0.14, 0.14))?,
            cylinder(
                "valve",
                Point3::new(x, 0.0, z + 0.14),
                Point3::new(x, 0.0, z + 0.3),
                0.07,
                24,
            )?,
            cylinder(
                "valve",
                Point3::new(x, 0.0, z + 0.3),
                Point3::new(x, 0.0, HANDWHEEL_Z_M),
                0.02,
                12,
            )?,
            torus("valve", &at(x, 0.0, HANDWHEEL_Z_M), 0.18, 0.018, (48, 10))?,
            cylinder(
                "valve",
                Point3::new(x, 0.0, HANDWHEEL_Z_M - 0.02),
                Point3::new(x, 0.0, HANDWHEEL_Z_M + 0.02),
                0.035,
                16,
            )?,
            // the grasp knob on the rim breaks the wheel's rotational symmetry
            cylinder(
                "valve",
                Point3::new(x + 0.18, 0.0, HANDWHEEL_Z_M),
                Point3::new(x + 0.18, 0.0, HANDWHEEL_Z_M + 0.1),
                0.016,
                12,
            )?,
        ];
        for k in 0..3 {
            let a = f64::from(k) * std::f64::consts::TAU / 3.0;
            let pose = Isometry3::from_parts(
                Translation3::new(x + 0.09 * a.cos(), 0.09 * a.sin(), HANDWHEEL_Z_M),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a),
            );
            v.push(cuboid("valve", &pose, Vector3::new(0.09, 0.01, 0.008))?);
        }
        // gearbox on the bonnet's +y side and a drain stub below: what makes a real valve
        // asymmetric, and what keeps registration from flipping it by 180°
        v.push(cuboid(
            "valve",
            &at(x + 0.05, 0.12, z + 0.22),
            Vector3::new(0.06, 0.05, 0.06),
        )?);
        v.push(cylinder(
            "valve",
            Point3::new(x - 0.05, 0.05, z - 0.14),
            Point3::new(x - 0.05, 0.05, z - 0.32),
            0.025,
            12,
        )?);
        // flange bolts, asymmetric count on the two sides
        for k in 0..6 {
            let a = f64::from(k) * std::f64::consts::TAU / 6.0 + 0.3;
            let (dy, dz) = (0.16 * a.cos(), 0.16 * a.sin());
            v.push(cylinder(
                "valve",
                Point3::new(x - 0.19, dy, z + dz),
                Point3::new(x - 0.09, dy, z + dz),
                0.015,
                8,
            )?);
        }
        Ok(v)
    }

    /// A pressure gauge on the far pipe: a stub, a dial facing the robot (−y) and a bracket.
    fn gauge() -> Result<Vec<TriangleMesh>, TwinError> {
        let (x, z) = (GAUGE_X_M, PIPES[2].2 + PIPE_RADIUS_M);
        Ok(vec![
            cylinder(
                "gauge",
                Point3::new(x, 0.0, z - 0.02),
                Point3::new(x, 0.0, z + 0.16),
                0.02,
                12,
            )?,
            cylinder(
                "gauge",
                Point3::new(x, 0.01, z + 0.22),
                Point3::new(x, -0.03, z + 0.22),
                0.07,
                24,
            )?,
            cuboid(
                "gauge",
                &at(x + 0.09, 0.0, z + 0.06),
                Vector3::new(0.01, 0.04, 0.06),
            )?,
        ])
    }

    /// The crawler cage straddling a pipe at `x` (m): a bar frame with a solid back board, a
    /// handle on top, and the crawler inside.
    pub fn cage(x: f64) -> Result<Vec<TriangleMesh>, TwinError> {
        let z_pipe = PIPES[0].2;
        let (hx, hy) = (0.22, 0.17);
        let (z0, z1) = (z_pipe + 0.02, z_pipe + 0.36);
        let bar = 0.012;
        let mut v = Vec::new();
        for sx in [-1.0, 1.0] {
            for sy in [-1.0, 1.0] {
                v.push(cuboid(
                    "cage",
                    &at(x + sx * hx, sy * hy, f64::midpoint(z0, z1)),
                    Vector3::new(bar, bar, (z1 - z0) / 2.0),
                )?);
            }
        }
        for z in [z0, z1] {
            for sy in [-1.0, 1.0] {
                v.push(cuboid(
                    "cage",
                    &at(x, sy * hy, z),
                    Vector3::new(hx, bar, bar),
                )?);
            }
            for sx in [-1.0, 1.0] {
                v.push(cuboid(
                    "cage",
                    &at(x + sx * hx, 0.0, z),
                    Vector3::new(bar, hy, bar),
                )?);
            }
        }
        v.push(cuboid(
            "cage",
            &at(x, hy + 0.01, f64::midpoint(z0, z1)),
            Vector3::new(hx, 0.005, (z1 - z0) / 2.0),
        )?);
        v.push(cuboid(
            "cage",
            &at(x - 0.08, 0.0, z1 + 0.06),
            Vector3::new(bar, bar, 0.06),
        )?);
        v.push(cuboid(
            "cage",
            &at(x + 0.08, 0.0, z1 + 0.06),
            Vector3::new(bar, bar, 0.06),
        )?);
        v.push(cuboid(
            "cage",
            &at(x, 0.0, z1 + 0.12),
            Vector3::new(0.09, bar, bar),
        )?);
        v.push(cuboid(
            "cage",
            &at(x + 0.03, 0.0, z_pipe + PIPE_RADIUS_M + 0.05),
            Vector3::new(0.14, 0.08, 0.05),
        )?);
        Ok(v)
    }

    fn partitions() -> Vec<Partition> {
        let make = |mode, crop: CropBox, eye: [f64; 3], target: [f64; 3]| Partition {
            mode,
            crop,
            world_from_partition: Isometry3::from_parts(
                crop.frame_from_box.translation,
                UnitQuaternion::identity(),
            ),
            key_eye: Point3::from(eye),
            key_target: Point3::from(target),
        };
        let x = VALVE_X_M;
        vec![
            make(
                TaskMode::GraspValve,
                aabb([x - 0.65, -0.45, 0.5], [x + 0.65, 0.45, 2.1]),
                [x - 0.3, -1.2, 2.5],
                [x, 0.0, HANDWHEEL_Z_M],
            ),
            make(
                TaskMode::TurnValve,
                aabb([x - 0.45, -0.35, 1.15], [x + 0.45, 0.35, 2.1]),
                [x + 0.5, -1.0, 2.4],
                [x, 0.0, 1.7],
            ),
            make(
                TaskMode::PickCage,
                aabb([-2.65, -0.45, 0.5], [-0.95, 0.45, 1.7]),
                [CAGE_X_M + 0.2, -1.3, 2.1],
                [CAGE_X_M, 0.0, 1.25],
            ),
            // Only the near end of the far pipe is inside: with both ends the crop is symmetric
            // under a half-turn and registration flips.
            make(
                TaskMode::PlaceCage,
                aabb([0.95, -0.45, 0.5], [2.5, 0.45, 1.6]),
                [CAGE_PLACE_X_M - 0.2, -1.3, 1.9],
                [CAGE_PLACE_X_M, 0.0, 1.1],
            ),
        ]
    }

    /// The partition of `mode`.
    pub fn partition(&self, mode: TaskMode) -> &Partition {
        &self.partitions[mode.index()]
    }

    /// All parts merged into one mesh.
    pub fn merged_mesh(&self) -> Result<TriangleMesh, TwinError> {
        let meshes: Vec<TriangleMesh> = self.parts.iter().map(|p| p.mesh.clone()).collect();
        TriangleMesh::merged("twin", &meshes)
    }

    /// A ray-casting structure over every part.
    pub fn bvh(&self) -> Result<Bvh, TwinError> {
        Ok(Bvh::build(&self.merged_mesh()?))
    }

    /// The whole twin as a dense cloud with outward normals (world frame), seeded.
    pub fn sample_cloud(&self, density_per_m2: f64, seed: u64) -> PointCloud {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for p in &self.parts {
            let c = p.mesh.sample_surface(density_per_m2, &mut rng, "world");
            points.extend_from_slice(c.points());
            normals.extend_from_slice(c.normals().unwrap_or_default());
        }
        PointCloud::from_parts("world", points, Some(normals), None)
            .unwrap_or_else(|_| PointCloud::new("world", Vec::new()))
    }

    /// The part of `world_cloud` inside the mode's crop, in the partition frame.
    pub fn crop_to_partition(&self, mode: TaskMode, world_cloud: &PointCloud) -> PointCloud {
        let p = self.partition(mode);
        p.crop.crop(world_cloud).transformed(
            &p.world_from_partition.inverse(),
            format!("partition/{}", mode.name()),
        )
    }

    /// `Q_m`, the reference cloud of a mode (paper §IV-A: "captured based on robot's position in
    /// the digital twin"): noise-free renders of the twin from the key view and eight views on a
    /// 0.3 m ring around it, merged on a 1 cm grid and cropped to the partition, in the partition
    /// frame, with the true surface normals. Only surfaces the robot can see from its working
    /// position are in it, so its descriptors match a live view's; a cloud sampled on every
    /// surface would give a pipe's front points neighbours on its back side that no sensor sees.
    pub fn partition_cloud(&self, mode: TaskMode, bvh: &Bvh) -> Result<PointCloud, TwinError> {
        let p = self.partition(mode);
        let camera = DepthCamera {
            intrinsics: PinholeIntrinsics::from_fov(320, 240, 70f64.to_radians()),
            min_depth_m: 0.1,
            max_depth_m: 4.0,
            noise: DepthNoise::NONE,
        };
        let ring = 0.3;
        let axis = (p.key_target - p.key_eye).normalize();
        let u = axis
            .cross(&Vector3::z())
            .try_normalize(1e-9)
            .unwrap_or_else(Vector3::x);
        let w = axis.cross(&u);
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for k in 0..=8 {
            let eye = if k == 0 {
                p.key_eye
            } else {
                let a = f64::from(k) * std::f64::consts::TAU / 8.0;
                p.key_eye + (u * a.cos() + w * a.sin()) * ring
            };
            let Some(world_from_sensor) = super::look_at(&eye, &p.key_target) else {
                continue;
            };
            let view = camera
                .capture_with_normals(bvh, &world_from_sensor, 0)?
                .transformed(&world_from_sensor, "world");
            points.extend_from_slice(view.points());
            normals.extend_from_slice(view.normals().unwrap_or_default());
        }
        let merged =
            PointCloud::from_parts("world", points, Some(normals), None).map_err(|_| {
                TwinError::InvalidParameter {
                    name: "partition render",
                    value: 0.0,
                    reason: "normals and points differ",
                }
            })?;
        let merged = voxel_downsample(&merged, 0.01).map_err(|_| TwinError::InvalidParameter {
            name: "partition grid",
            value: 0.01,
            reason: "must be positive",
        })?;
        let partition = self.crop_to_partition(mode, &merged);
        if partition.len() < MIN_PARTITION_POINTS {
            return Err(TwinError::SparsePartition {
                mode,
                points: partition.len(),
                needed: MIN_PARTITION_POINTS,
            });
        }
        Ok(partition)
    }
}
