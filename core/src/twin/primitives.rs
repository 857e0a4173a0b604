//! Closed primitive meshes with outward winding, built in a local frame and placed by a pose.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::{TriangleMesh, TwinError};

/// A pose whose local z axis points from `a` to `b`, origin at `a` (for cylinders).
fn frame_along(a: &Point3<f64>, b: &Point3<f64>) -> Isometry3<f64> {
    let z = (b - a).normalize();
    let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &z).unwrap_or_else(|| {
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_axis_angle(
            &Vector3::x_axis(),
            std::f64::consts::PI,
        ))
    });
    Isometry3::from_parts(Translation3::from(a.coords), rotation)
}

/// A capped cylinder of `radius` (m) from `a` to `b`, with `segments` facets around.
pub fn cylinder(
    name: &str,
    a: Point3<f64>,
    b: Point3<f64>,
    radius: f64,
    segments: u32,
) -> Result<TriangleMesh, TwinError> {
    let length = (b - a).norm();
    let n = segments.max(3);
    let mut v = Vec::with_capacity(2 * n as usize + 2);
    for z in [0.0, length] {
        for k in 0..n {
            let th = std::f64::consts::TAU * f64::from(k) / f64::from(n);
            v.push(Point3::new(radius * th.cos(), radius * th.sin(), z));
        }
    }
    let c0 = v.len() as u32;
    v.push(Point3::origin());
    v.push(Point3::new(0.0, 0.0, length));
    let c1 = c0 + 1;
    let mut t = Vec::with_capacity(4 * n as usize);
    for k in 0..n {
        let k1 = (k + 1) % n;
        let (b0, b1, t0, t1) = (k, k1, n + k, n + k1);
        t.push([b0, b1, t1]);
        t.push([b0, t1, t0]);
        t.push([c0, b1, b0]);
        t.push([c1, t0, t1]);
    }
    Ok(TriangleMesh::new(name, v, t)?.transformed(&frame_along(&a, &b)))
}

/// A box with `half_extents` (m) along its axes, placed by `world_from_box`.
pub fn cuboid(
    name: &str,
    world_from_box: &Isometry3<f64>,
    half_extents: Vector3<f64>,
) -> Result<TriangleMesh, TwinError> {
    let mut v = Vec::with_capacity(24);
    let mut t = Vec::with_capacity(12);
    let e = [Vector3::x(), Vector3::y(), Vector3::z()];
    for k in 0..3 {
        for s in [1.0, -1.0] {
            let (mut u, mut w) = ((k + 1) % 3, (k + 2) % 3);
            if s < 0.0 {
                std::mem::swap(&mut u, &mut w);
            }
            let c = e[k] * (s * half_extents[k]);
            let du = e[u] * half_extents[u];
            let dw = e[w] * half_extents[w];
            let base = v.len() as u32;
            v.extend([c - du - dw, c + du - dw, c + du + dw, c - du + dw].map(Point3::from));
            t.push([base, base + 1, base + 2]);
            t.push([base, base + 2, base + 3]);
        }
    }
    Ok(TriangleMesh::new(name, v, t)?.transformed(world_from_box))
}

/// A torus around the local z axis: ring radius `major` (m), tube radius `minor` (m).
pub fn torus(
    name: &str,
    world_from_local: &Isometry3<f64>,
    major: f64,
    minor: f64,
    segments: (u32, u32),
) -> Result<TriangleMesh, TwinError> {
    let (nu, nv) = (segments.0.max(3), segments.1.max(3));
    let mut v = Vec::with_capacity((nu * nv) as usize);
    for i in 0..nu {
        let phi = std::f64::consts::TAU * f64::from(i) / f64::from(nu);
        for j in 0..nv {
            let th = std::f64::consts::TAU * f64::from(j) / f64::from(nv);
            let r = major + minor * th.cos();
            v.push(Point3::new(r * phi.cos(), r * phi.sin(), minor * th.sin()));
        }
    }
    let idx = |i: u32, j: u32| (i % nu) * nv + (j % nv);
    let mut t = Vec::with_capacity((2 * nu * nv) as usize);
    for i in 0..nu {
        for j in 0..nv {
            t.push([idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)]);
            t.push([idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)]);
        }
    }
    Ok(TriangleMesh::new(name, v, t)?.transformed(world_from_local))
}

/// A one-sided rectangle in the local xy plane, normal +z, of `half_extents` (m).
pub fn quad(
    name: &str,
    world_from_local: &Isometry3<f64>,
    half_x: f64,
    half_y: f64,
) -> Result<TriangleMesh, TwinError> {
    let v = vec![
        Point3::new(-half_x, -half_y, 0.0),
        Point3::new(half_x, -half_y, 0.0),
        Point3::new(half_x, half_y, 0.0),
        Point3::new(-half_x, half_y, 0.0),
    ];
    Ok(TriangleMesh::new(name, v, vec![[0, 1, 2], [0, 2, 3]])?.transformed(world_from_local))
}
