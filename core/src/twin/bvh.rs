//! [`Bvh`]: a bounding-volume hierarchy for ray casting a triangle mesh.
//!
//! Written here rather than taken from a crate: the `bvh` crate pins an older nalgebra, and
//! parry3d brings a physics engine's dependency tree for one query. A median-split BVH over a few
//! thousand triangles is ~150 lines and casts a 160×120 depth image in a few milliseconds.

use nalgebra::{Point3, Vector3};

use super::TriangleMesh;

/// The closest intersection of a ray with the mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayHit {
    /// Distance along the (unit) ray direction (m).
    pub distance_m: f64,
    /// Triangle index in the mesh.
    pub triangle: usize,
    /// Geometric normal of that triangle (unit, the winding's outward side).
    pub normal: Vector3<f64>,
}

#[derive(Debug, Clone, Copy)]
struct Node {
    min: Point3<f64>,
    max: Point3<f64>,
    /// Leaf: first triangle in `order`; inner: index of the left child (right = left + 1).
    start: u32,
    /// Triangles in a leaf; 0 marks an inner node.
    count: u32,
}

/// A BVH over a mesh's triangles (median split on the longest centroid axis, ≤ 4 per leaf).
#[derive(Debug, Clone)]
pub struct Bvh {
    triangles: Vec<[Point3<f64>; 3]>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

const LEAF_SIZE: usize = 4;

impl Bvh {
    /// Builds the hierarchy over `mesh`.
    pub fn build(mesh: &TriangleMesh) -> Self {
        let triangles: Vec<[Point3<f64>; 3]> = (0..mesh.triangles().len())
            .map(|i| mesh.corners(i))
            .collect();
        let centroids: Vec<Point3<f64>> = triangles
            .iter()
            .map(|t| Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0))
            .collect();
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut bvh = Self {
            triangles,
            order: Vec::new(),
            nodes: Vec::with_capacity(2 * centroids.len() / LEAF_SIZE + 1),
        };
        let root = bvh.empty_node();
        bvh.split(root, &mut order, 0, &centroids);
        bvh.order = order;
        bvh
    }

    fn empty_node(&mut self) -> usize {
        self.nodes.push(Node {
            min: Point3::origin(),
            max: Point3::origin(),
            start: 0,
            count: 0,
        });
        self.nodes.len() - 1
    }

    fn split(&mut self, node: usize, order: &mut [u32], offset: usize, centroids: &[Point3<f64>]) {
        let (mut lo, mut hi) = (
            Point3::from([f64::INFINITY; 3]),
            Point3::from([f64::NEG_INFINITY; 3]),
        );
        let (mut clo, mut chi) = (lo, hi);
        for &t in order.iter() {
            for p in &self.triangles[t as usize] {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
            clo = clo.inf(&centroids[t as usize]);
            chi = chi.sup(&centroids[t as usize]);
        }
        self.nodes[node].min = lo;
        self.nodes[node].max = hi;
        let extent = chi - clo;
        if order.len() <= LEAF_SIZE || extent.max() <= 0.0 {
            self.nodes[node].start = offset as u32;
            self.nodes[node].count = order.len() as u32;
            return;
        }
        let axis = extent.imax();
        let mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        let left = self.empty_node();
        let right = self.empty_node();
        debug_assert_eq!(right, left + 1);
        self.nodes[node].start = left as u32;
        let (l, r) = order.split_at_mut(mid);
        self.split(left, l, offset, centroids);
        self.split(right, r, offset + mid, centroids);
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.triangles.len()
    }

    /// True for an empty mesh.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The nearest hit of the ray `origin + s·direction` (unit `direction`) with `0 < s ≤ max_m`.
    pub fn cast(
        &self,
        origin: &Point3<f64>,
        direction: &Vector3<f64>,
        max_m: f64,
    ) -> Option<RayHit> {
        if self.nodes.is_empty() || self.triangles.is_empty() {
            return None;
        }
        let inv = direction.map(|d| 1.0 / d);
        let mut best: Option<(f64, usize)> = None;
        let mut limit = max_m;
        let mut stack = [0usize; 64];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = self.nodes[stack[top]];
            if slab(&node, origin, &inv).is_none_or(|t| t > limit) {
                continue;
            }
            if node.count > 0 {
                for &t in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    if let Some(s) = intersect(&self.triangles[t as usize], origin, direction)
                        && s <= limit
                    {
                        limit = s;
                        best = Some((s, t as usize));
                    }
                }
            } else if top + 2 <= stack.len() {
                let (l, r) = (node.start as usize, node.start as usize + 1);
                let dl = slab(&self.nodes[l], origin, &inv).unwrap_or(f64::INFINITY);
                let dr = slab(&self.nodes[r], origin, &inv).unwrap_or(f64::INFINITY);
                // Push the farther child first so the nearer one is visited first.
                let (near, far) = if dl <= dr { (l, r) } else { (r, l) };
                stack[top] = far;
                stack[top + 1] = near;
                top += 2;
            }
        }
        best.map(|(distance_m, triangle)| {
            let [a, b, c] = self.triangles[triangle];
            RayHit {
                distance_m,
                triangle,
                normal: (b - a).cross(&(c - a)).normalize(),
            }
        })
    }
}

/// Entry distance of the ray into the node's box (slab test), `None` if it misses.
fn slab(node: &Node, origin: &Point3<f64>, inv: &Vector3<f64>) -> Option<f64> {
    let mut t0: f64 = 0.0;
    let mut t1 = f64::INFINITY;
    for k in 0..3 {
        let a = (node.min[k] - origin[k]) * inv[k];
        let b = (node.max[k] - origin[k]) * inv[k];
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        // NaN (0 · ∞ for a ray on the slab plane) must not shrink the interval.
        if !lo.is_nan() {
            t0 = t0.max(lo);
        }
        if !hi.is_nan() {
            t1 = t1.min(hi);
        }
    }
    (t0 <= t1).then_some(t0)
}

/// Möller–Trumbore ray–triangle intersection (1997): distance along the ray, two-sided.
fn intersect(tri: &[Point3<f64>; 3], origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
    const EPS: f64 = 1e-12;
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = dir.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < EPS {
        return None;
    }
    let inv_det = 1.0 / det;
    let s = origin - tri[0];
    let u = s.dot(&p) * inv_det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = dir.dot(&q) * inv_det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(&q) * inv_det;
    (t > EPS).then_some(t)
}
