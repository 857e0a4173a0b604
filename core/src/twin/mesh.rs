//! [`TriangleMesh`]: an indexed triangle mesh with validated geometry.

use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;

use super::TwinError;
use crate::cloud::PointCloud;

/// An indexed triangle mesh (m). Triangles wind counter-clockwise seen from outside, so
/// `(b − a) × (c − a)` is the outward normal.
///
/// Built through [`TriangleMesh::new`], which rejects bad indices and non-finite vertices,
/// drops zero-area triangles (counted in [`TriangleMesh::degenerate_dropped`]) and fails if no
/// triangle has positive area.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    name: String,
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
    degenerate_dropped: usize,
}

impl TriangleMesh {
    /// Validates and builds a mesh.
    pub fn new(
        name: impl Into<String>,
        vertices: Vec<Point3<f64>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Self, TwinError> {
        let name = name.into();
        if let Some(vertex) = vertices
            .iter()
            .position(|v| !v.coords.iter().all(|c| c.is_finite()))
        {
            return Err(TwinError::NonFiniteVertex { mesh: name, vertex });
        }
        for (triangle, t) in triangles.iter().enumerate() {
            if let Some(&index) = t.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(TwinError::BadIndex {
                    mesh: name,
                    triangle,
                    index,
                    vertices: vertices.len(),
                });
            }
        }
        let total = triangles.len();
        let area = |t: &[u32; 3]| {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            0.5 * (b - a).cross(&(c - a)).norm()
        };
        let kept: Vec<[u32; 3]> = triangles.into_iter().filter(|t| area(t) > 1e-12).collect();
        if kept.is_empty() {
            return Err(TwinError::ZeroArea {
                mesh: name,
                triangles: total,
            });
        }
        Ok(Self {
            name,
            degenerate_dropped: total - kept.len(),
            vertices,
            triangles: kept,
        })
    }

    /// The part's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Vertex positions.
    pub fn vertices(&self) -> &[Point3<f64>] {
        &self.vertices
    }
    /// Triangles as vertex indices.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }
    /// Zero-area triangles removed on construction.
    pub fn degenerate_dropped(&self) -> usize {
        self.degenerate_dropped
    }

    /// The three corners of triangle `i`.
    pub fn corners(&self, i: usize) -> [Point3<f64>; 3] {
        self.triangles[i].map(|v| self.vertices[v as usize])
    }

    /// Unit outward normal of triangle `i`.
    pub fn face_normal(&self, i: usize) -> Vector3<f64> {
        let [a, b, c] = self.corners(i);
        (b - a).cross(&(c - a)).normalize()
    }

    /// Area of triangle `i` (m²).
    pub fn face_area(&self, i: usize) -> f64 {
        let [a, b, c] = self.corners(i);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Total surface area (m²).
    pub fn area(&self) -> f64 {
        (0..self.triangles.len()).map(|i| self.face_area(i)).sum()
    }

    /// The mesh moved by `world_from_local`.
    #[must_use]
    pub fn transformed(&self, world_from_local: &Isometry3<f64>) -> Self {
        Self {
            vertices: self.vertices.iter().map(|v| world_from_local * v).collect(),
            ..self.clone()
        }
    }

    /// Concatenates meshes into one named mesh.
    pub fn merged(name: impl Into<String>, parts: &[Self]) -> Result<Self, TwinError> {
        let mut vertices = Vec::new();
        let mut triangles = Vec::new();
        for p in parts {
            let base = vertices.len() as u32;
            vertices.extend_from_slice(&p.vertices);
            triangles.extend(p.triangles.iter().map(|t| t.map(|i| i + base)));
        }
        Self::new(name, vertices, triangles)
    }

    /// Samples points uniformly over the surface at `density_per_m2` (the count per triangle is
    /// its expected share, the fractional part drawn), each with its face's outward normal.
    pub fn sample_surface(
        &self,
        density_per_m2: f64,
        rng: &mut impl Rng,
        frame_id: &str,
    ) -> PointCloud {
        let mut points = Vec::new();
        let mut normals = Vec::new();
        for i in 0..self.triangles.len() {
            let expected = self.face_area(i) * density_per_m2;
            let count =
                expected.floor() as usize + usize::from(rng.random::<f64>() < expected.fract());
            let [a, b, c] = self.corners(i);
            let n = self.face_normal(i);
            for _ in 0..count {
                // Uniform barycentric sample (Osada et al. 2002).
                let r1: f64 = rng.random::<f64>().sqrt();
                let r2: f64 = rng.random();
                let p = a.coords * (1.0 - r1) + b.coords * (r1 * (1.0 - r2)) + c.coords * (r1 * r2);
                points.push(Point3::from(p));
                normals.push(n);
            }
        }
        PointCloud::from_parts(frame_id, points, Some(normals), None)
            .unwrap_or_else(|_| PointCloud::new(frame_id, Vec::new()))
    }
}
