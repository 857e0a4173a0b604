//! Scenes unlike the mock-up, generated from a seed, for benchmarks that must not fit it
//! (issue #19: registration and ray casting are measured against peers on another twin that is
//! kept back): a furnished room, a pipe plant, clutter of random primitives on a floor. Each
//! comes with [`GeneratedScene::views`], eyes inside it looking at its geometry.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{TriangleMesh, TwinError, look_at, primitives};

/// Which kind of scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneKind {
    /// A 6 × 5 × 3 m room (floor, ceiling, four walls) with a table, shelves, boxes and pipes
    /// along the walls: large planes, few edges.
    Room,
    /// Pipes of random length and direction with elbows and boxes in a 10 m hall: long thin
    /// curved surfaces crossing each other (the sensor benchmark's `plant`).
    Plant,
    /// Cuboids, cylinders and tori of random size and pose on a 4 m floor: many small
    /// surfaces, occlusion everywhere.
    Clutter,
}

impl SceneKind {
    /// Every kind, in a fixed order.
    pub const ALL: [Self; 3] = [Self::Room, Self::Plant, Self::Clutter];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Room => "room",
            Self::Plant => "plant",
            Self::Clutter => "clutter",
        }
    }
}

/// A generated scene: its mesh and the box eyes may stand in (world frame, m).
#[derive(Debug, Clone)]
pub struct GeneratedScene {
    /// What it is.
    pub kind: SceneKind,
    /// The surfaces.
    pub mesh: TriangleMesh,
    eye_min: Point3<f64>,
    eye_max: Point3<f64>,
    look_min: Point3<f64>,
    look_max: Point3<f64>,
}

impl GeneratedScene {
    /// The scene of `kind` for `seed`.
    pub fn new(kind: SceneKind, seed: u64) -> Result<Self, TwinError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mesh, eye, look) = match kind {
            SceneKind::Room => (
                room(&mut rng)?,
                (Point3::new(-2.3, -1.8, 1.1), Point3::new(2.3, 1.8, 2.2)),
                (Point3::new(-3.0, -2.5, 0.0), Point3::new(3.0, 2.5, 2.0)),
            ),
            SceneKind::Plant => (
                plant(&mut rng, 60)?,
                (Point3::new(-4.0, -4.0, 1.0), Point3::new(4.0, 4.0, 2.5)),
                (Point3::new(-3.0, -3.0, 0.3), Point3::new(3.0, 3.0, 2.0)),
            ),
            SceneKind::Clutter => (
                clutter(&mut rng, 40)?,
                (Point3::new(-2.5, -2.5, 1.6), Point3::new(2.5, 2.5, 2.4)),
                (Point3::new(-1.5, -1.5, 0.0), Point3::new(1.5, 1.5, 0.8)),
            ),
        };
        Ok(Self {
            kind,
            mesh,
            eye_min: eye.0,
            eye_max: eye.1,
            look_min: look.0,
            look_max: look.1,
        })
    }

    /// `n` sensor poses (`world_from_sensor`, optical axis +z), seeded: each looks at a point
    /// drawn uniformly over the surfaces inside the scene's look box, from an eye 1–2.2 m away
    /// (within the default sensor's 2.5 m) inside its eye box, from above the point's horizon.
    /// Occlusion is not checked: an eye may stand inside an object and see nothing.
    pub fn views(&self, n: usize, seed: u64) -> Vec<Isometry3<f64>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let inside = |p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>| {
            (0..3).all(|i| p[i] >= a[i] && p[i] <= b[i])
        };
        // Triangles by area, for surface points.
        let mut cumulative = Vec::with_capacity(self.mesh.triangles().len());
        let mut total = 0.0;
        for i in 0..self.mesh.triangles().len() {
            total += self.mesh.face_area(i);
            cumulative.push(total);
        }
        let mut views = Vec::with_capacity(n);
        let mut tries = 0usize;
        while views.len() < n && total > 0.0 && tries < 1_000_000 {
            tries += 1;
            let u = rng.random_range(0.0..total);
            let face = cumulative
                .partition_point(|&c| c < u)
                .min(cumulative.len() - 1);
            let [a, b, c] = self.mesh.corners(face);
            let (r1, r2) = (rng.random::<f64>().sqrt(), rng.random::<f64>());
            let at = Point3::from(
                a.coords * (1.0 - r1) + b.coords * (r1 * (1.0 - r2)) + c.coords * (r1 * r2),
            );
            if !inside(&at, &self.look_min, &self.look_max) {
                continue;
            }
            let dir = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(0.2..1.0),
            )
            .normalize();
            let eye = at + dir * rng.random_range(1.0..2.2);
            if inside(&eye, &self.eye_min, &self.eye_max)
                && let Some(v) = look_at(&eye, &at)
            {
                views.push(v);
            }
        }
        views
    }
}

/// The room: floor, ceiling and walls facing inward, furniture and pipes.
fn room(rng: &mut ChaCha8Rng) -> Result<TriangleMesh, TwinError> {
    let (hx, hy, h) = (3.0, 2.5, 3.0);
    let wall = |name: &str, centre: Point3<f64>, facing: Vector3<f64>, half: (f64, f64)| {
        let z = facing.normalize();
        let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &z)
            .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI));
        primitives::quad(
            name,
            &Isometry3::from_parts(Translation3::from(centre.coords), rotation),
            half.0,
            half.1,
        )
    };
    let mut parts = vec![
        wall("floor", Point3::origin(), Vector3::z(), (hx, hy))?,
        wall("ceiling", Point3::new(0.0, 0.0, h), -Vector3::z(), (hx, hy))?,
        wall(
            "wall+x",
            Point3::new(hx, 0.0, h / 2.0),
            -Vector3::x(),
            (h / 2.0, hy),
        )?,
        wall(
            "wall-x",
            Point3::new(-hx, 0.0, h / 2.0),
            Vector3::x(),
            (h / 2.0, hy),
        )?,
        wall(
            "wall+y",
            Point3::new(0.0, hy, h / 2.0),
            -Vector3::y(),
            (hx, h / 2.0),
        )?,
        wall(
            "wall-y",
            Point3::new(0.0, -hy, h / 2.0),
            Vector3::y(),
            (hx, h / 2.0),
        )?,
    ];
    let yaw = |rng: &mut ChaCha8Rng| {
        UnitQuaternion::from_euler_angles(0.0, 0.0, rng.random_range(0.0..PI))
    };
    // A table: top and four legs.
    let table_at = Point3::new(
        rng.random_range(-1.5..1.5),
        rng.random_range(-1.0..1.0),
        0.0,
    );
    let table = Isometry3::from_parts(Translation3::from(table_at.coords), yaw(rng));
    parts.push(primitives::cuboid(
        "table top",
        &(table * Translation3::new(0.0, 0.0, 0.74)),
        Vector3::new(0.8, 0.45, 0.02),
    )?);
    for (i, (x, y)) in [(-0.75, -0.4), (0.75, -0.4), (-0.75, 0.4), (0.75, 0.4)]
        .into_iter()
        .enumerate()
    {
        let foot = table * Point3::new(x, y, 0.0);
        parts.push(primitives::cylinder(
            &format!("leg{i}"),
            foot,
            foot + Vector3::new(0.0, 0.0, 0.72),
            0.025,
            12,
        )?);
    }
    // Shelves against the +y wall: a frame with four boards.
    let sx = rng.random_range(-2.0..2.0);
    for k in 0..4 {
        parts.push(primitives::cuboid(
            &format!("shelf{k}"),
            &Isometry3::translation(sx, hy - 0.2, 0.1 + 0.5 * f64::from(k)),
            Vector3::new(0.5, 0.18, 0.015),
        )?);
    }
    // Boxes on the floor, pipes along the walls.
    for i in 0..rng.random_range(4..8) {
        let half = Vector3::new(
            rng.random_range(0.1..0.4),
            rng.random_range(0.1..0.4),
            rng.random_range(0.1..0.5),
        );
        let at = Translation3::new(
            rng.random_range(-2.5..2.5),
            rng.random_range(-2.0..2.0),
            half.z,
        );
        parts.push(primitives::cuboid(
            &format!("box{i}"),
            &Isometry3::from_parts(at, yaw(rng)),
            half,
        )?);
    }
    for i in 0..rng.random_range(2..5) {
        let z = rng.random_range(0.5..2.6);
        let r = rng.random_range(0.03..0.12);
        let (a, b) = if i % 2 == 0 {
            (
                Point3::new(-hx + 0.3, -hy + 0.2 + r, z),
                Point3::new(hx - 0.3, -hy + 0.2 + r, z),
            )
        } else {
            (
                Point3::new(hx - 0.2 - r, -hy + 0.3, z),
                Point3::new(hx - 0.2 - r, hy - 0.3, z),
            )
        };
        parts.push(primitives::cylinder(&format!("pipe{i}"), a, b, r, 32)?);
    }
    TriangleMesh::merged("room", &parts)
}

/// `pipes` pipes of random length and direction in a 10 m hall, an elbow on every third, a box
/// under every fifth, on a 12 m floor.
pub fn plant(rng: &mut impl Rng, pipes: usize) -> Result<TriangleMesh, TwinError> {
    let mut parts = vec![primitives::quad("floor", &Isometry3::identity(), 6.0, 6.0)?];
    for i in 0..pipes {
        let a = Point3::new(
            rng.random_range(-5.0..5.0),
            rng.random_range(-5.0..5.0),
            rng.random_range(0.2..3.0),
        );
        let dir = Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-0.3..0.3),
        )
        .normalize();
        let b = a + dir * rng.random_range(0.5..6.0);
        let r = rng.random_range(0.03..0.25);
        parts.push(primitives::cylinder(&format!("pipe{i}"), a, b, r, 96)?);
        if i % 3 == 0 {
            let pose = Isometry3::from_parts(
                Translation3::from(b.coords),
                UnitQuaternion::from_euler_angles(
                    rng.random_range(0.0..3.0),
                    rng.random_range(0.0..3.0),
                    0.0,
                ),
            );
            parts.push(primitives::torus(
                &format!("elbow{i}"),
                &pose,
                r * 3.0,
                r,
                (48, 16),
            )?);
        }
        if i % 5 == 0 {
            let pose = Isometry3::from_parts(
                Translation3::new(a.x, a.y, 0.4),
                UnitQuaternion::from_euler_angles(0.0, 0.0, rng.random_range(0.0..3.0)),
            );
            parts.push(primitives::cuboid(
                &format!("box{i}"),
                &pose,
                Vector3::new(0.4, 0.3, 0.4),
            )?);
        }
    }
    TriangleMesh::merged("plant", &parts)
}

/// `n` random cuboids, cylinders and tori on a 4 m floor.
fn clutter(rng: &mut ChaCha8Rng, n: usize) -> Result<TriangleMesh, TwinError> {
    let mut parts = vec![primitives::quad("floor", &Isometry3::identity(), 2.5, 2.5)?];
    for i in 0..n {
        let at = Vector3::new(
            rng.random_range(-1.8..1.8),
            rng.random_range(-1.8..1.8),
            rng.random_range(0.0..0.6),
        );
        let rotation = UnitQuaternion::from_euler_angles(
            rng.random_range(0.0..PI),
            rng.random_range(0.0..PI),
            rng.random_range(0.0..PI),
        );
        let pose = Isometry3::from_parts(Translation3::from(at), rotation);
        let size = rng.random_range(0.05..0.35);
        parts.push(match i % 3 {
            0 => primitives::cuboid(
                &format!("c{i}"),
                &pose,
                Vector3::new(
                    size,
                    size * rng.random_range(0.3..1.5),
                    size * rng.random_range(0.3..1.5),
                ),
            )?,
            1 => {
                let a = Point3::from(at);
                primitives::cylinder(
                    &format!("c{i}"),
                    a,
                    a + rotation * Vector3::new(0.0, 0.0, size * 3.0),
                    size * 0.4,
                    24,
                )?
            }
            _ => primitives::torus(&format!("c{i}"), &pose, size, size * 0.3, (32, 12))?,
        });
    }
    TriangleMesh::merged("clutter", &parts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::twin::{Bvh, DepthCamera};

    #[test]
    fn every_kind_is_seeded_and_its_views_see_it() {
        for kind in SceneKind::ALL {
            let a = GeneratedScene::new(kind, 7).expect("scene");
            let b = GeneratedScene::new(kind, 7).expect("scene");
            let c = GeneratedScene::new(kind, 8).expect("scene");
            assert_eq!(a.mesh.vertices(), b.mesh.vertices(), "{}", kind.name());
            assert_ne!(a.mesh.vertices(), c.mesh.vertices(), "{}", kind.name());
            let bvh = Bvh::build(&a.mesh);
            let camera = DepthCamera::default();
            let rays = (camera.intrinsics.width * camera.intrinsics.height) as usize;
            let hits: Vec<usize> = a
                .views(4, 1)
                .iter()
                .enumerate()
                .map(|(i, v)| camera.capture(&bvh, v, i as u64).expect("capture").len())
                .collect();
            // Most views see a lot (an eye may stand inside a pipe: users of views redraw).
            assert!(
                hits.iter().filter(|&&h| h * 4 > rays).count() >= 3,
                "{}: {hits:?} of {rays} rays hit",
                kind.name()
            );
        }
    }
}
