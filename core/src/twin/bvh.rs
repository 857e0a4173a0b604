//! [`Bvh`]: a bounding-volume hierarchy for ray casting a triangle mesh.
//!
//! Written here rather than taken from a crate: the `bvh` crate pins an older nalgebra, and
//! parry3d brings a physics engine's dependency tree for one query. Built with the binned surface
//! area heuristic (Wald, "On fast Construction of SAH-based Bounding Volume Hierarchies", 2007):
//! a median split put the twin's long pipe facets in boxes that overlap along the whole pipe, and
//! a 160×120 frame took ~55 ms on one core (BENCHMARKS.md, `--bench sensor`).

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
    /// Leaf: first triangle in `tris`; inner: index of the left child (right = left + 1).
    start: u32,
    /// Triangles in a leaf; 0 marks an inner node.
    count: u32,
}

/// A triangle as Möller–Trumbore reads it: a corner and the two edges from it.
#[derive(Debug, Clone, Copy)]
struct Tri {
    v0: Point3<f64>,
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    /// Index in the mesh.
    index: u32,
}

/// A BVH over a mesh's triangles (binned SAH, leaves of at most `MAX_LEAF` triangles).
#[derive(Debug, Clone)]
pub struct Bvh {
    /// In leaf order.
    tris: Vec<Tri>,
    nodes: Vec<Node>,
}

/// Bins per axis of the SAH sweep.
const BINS: usize = 16;
/// Leaves hold at most this many triangles, whatever the SAH says.
const MAX_LEAF: usize = 8;
/// Deeper nodes become leaves (the traversal stack holds at most depth + 1 nodes).
const MAX_DEPTH: usize = 62;
/// Cost of visiting a node relative to one ray–triangle test (the SAH's traversal constant).
const TRAVERSAL_COST: f64 = 1.0;

#[derive(Clone, Copy)]
struct Aabb {
    min: Point3<f64>,
    max: Point3<f64>,
}

impl Aabb {
    const EMPTY: Self = Self {
        min: Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY),
        max: Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY),
    };

    fn grow(&mut self, p: &Point3<f64>) {
        self.min = self.min.inf(p);
        self.max = self.max.sup(p);
    }

    fn merge(&mut self, other: &Self) {
        self.min = self.min.inf(&other.min);
        self.max = self.max.sup(&other.max);
    }

    /// Half the surface area (the SAH only compares them); 0 for an empty box.
    fn half_area(&self) -> f64 {
        let d = self.max - self.min;
        if d.x < 0.0 {
            return 0.0;
        }
        d.x * d.y + d.y * d.z + d.z * d.x
    }
}

/// What the build reads of each triangle.
struct BuildTri {
    bounds: Aabb,
    centroid: Point3<f64>,
}

impl Bvh {
    /// Builds the hierarchy over `mesh`.
    pub fn build(mesh: &TriangleMesh) -> Self {
        let corners: Vec<[Point3<f64>; 3]> = (0..mesh.triangles().len())
            .map(|i| mesh.corners(i))
            .collect();
        let info: Vec<BuildTri> = corners
            .iter()
            .map(|t| {
                let mut bounds = Aabb::EMPTY;
                for p in t {
                    bounds.grow(p);
                }
                BuildTri {
                    bounds,
                    centroid: Point3::from((t[0].coords + t[1].coords + t[2].coords) / 3.0),
                }
            })
            .collect();
        let mut order: Vec<u32> = (0..corners.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * corners.len() / 2 + 1);
        if !corners.is_empty() {
            nodes.push(Node {
                min: Point3::origin(),
                max: Point3::origin(),
                start: 0,
                count: 0,
            });
            split(&mut nodes, 0, &mut order, 0, 0, &info);
        }
        let tris = order
            .iter()
            .map(|&i| {
                let [a, b, c] = corners[i as usize];
                Tri {
                    v0: a,
                    e1: b - a,
                    e2: c - a,
                    index: i,
                }
            })
            .collect();
        Self { tris, nodes }
    }

    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.tris.len()
    }

    /// True for an empty mesh.
    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The nearest hit of the ray `origin + s·direction` (unit `direction`) with `0 < s ≤ max_m`.
    /// Of hits at the same distance, the lowest triangle index (so the answer does not depend on
    /// the traversal order).
    pub fn cast(
        &self,
        origin: &Point3<f64>,
        direction: &Vector3<f64>,
        max_m: f64,
    ) -> Option<RayHit> {
        let root = self.nodes.first()?;
        let inv = direction.map(|d| 1.0 / d);
        // (distance, mesh index, position in `tris`)
        let mut best: Option<(f64, usize, usize)> = None;
        let mut limit = max_m;
        // (node, entry distance): a node is skipped when popped if a hit nearer than its entry
        // was found since it was pushed.
        let mut stack = [(0usize, 0.0f64); MAX_DEPTH + 2];
        let mut top = 0;
        if let Some(t) = slab(root, origin, &inv)
            && t <= limit
        {
            stack[0] = (0, t);
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (index, entry) = stack[top];
            if entry > limit {
                continue;
            }
            let node = &self.nodes[index];
            if node.count > 0 {
                let start = node.start as usize;
                for (k, tri) in self.tris[start..start + node.count as usize]
                    .iter()
                    .enumerate()
                {
                    if let Some(s) = intersect(tri, origin, direction) {
                        let t = tri.index as usize;
                        let nearer = s < limit
                            || (s.total_cmp(&limit).is_eq() && best.is_none_or(|(_, b, _)| t < b));
                        if nearer && s <= max_m {
                            limit = s;
                            best = Some((s, t, start + k));
                        }
                    }
                }
                continue;
            }
            let (l, r) = (node.start as usize, node.start as usize + 1);
            let dl = slab(&self.nodes[l], origin, &inv).filter(|t| *t <= limit);
            let dr = slab(&self.nodes[r], origin, &inv).filter(|t| *t <= limit);
            // The nearer child is pushed last, so it is visited first.
            // Never full: a node at depth d leaves at most d + 1 entries (MAX_DEPTH).
            let mut push = |node: usize, t: f64| {
                if top < stack.len() {
                    stack[top] = (node, t);
                    top += 1;
                }
            };
            match (dl, dr) {
                (Some(a), Some(b)) if a <= b => {
                    push(r, b);
                    push(l, a);
                }
                (Some(a), Some(b)) => {
                    push(l, a);
                    push(r, b);
                }
                (Some(a), None) => push(l, a),
                (None, Some(b)) => push(r, b),
                (None, None) => {}
            }
        }
        best.map(|(distance_m, triangle, at)| {
            let tri = &self.tris[at];
            RayHit {
                distance_m,
                triangle,
                normal: tri.e1.cross(&tri.e2).normalize(),
            }
        })
    }
}

/// Sets `nodes[node]`'s bounds and splits `order` (the triangles at `offset..`) under it.
fn split(
    nodes: &mut Vec<Node>,
    node: usize,
    order: &mut [u32],
    offset: usize,
    depth: usize,
    info: &[BuildTri],
) {
    let mut bounds = Aabb::EMPTY;
    let mut centroids = Aabb::EMPTY;
    for &t in order.iter() {
        bounds.merge(&info[t as usize].bounds);
        centroids.grow(&info[t as usize].centroid);
    }
    nodes[node].min = bounds.min;
    nodes[node].max = bounds.max;
    let len = order.len();
    let make_leaf = |nodes: &mut Vec<Node>| {
        nodes[node].start = offset as u32;
        nodes[node].count = len as u32;
    };
    let extent = centroids.max - centroids.min;
    if order.len() <= 2 || extent.max() <= 0.0 || depth >= MAX_DEPTH {
        return make_leaf(nodes);
    }
    // Binned SAH over all three axes: bin centroids, sweep the bin boundaries.
    let mut best: Option<(f64, usize, usize)> = None;
    for axis in 0..3 {
        if extent[axis] <= 0.0 {
            continue;
        }
        let scale = BINS as f64 / extent[axis];
        let bin_of = |t: u32| {
            let c = info[t as usize].centroid[axis] - centroids.min[axis];
            ((c * scale) as usize).min(BINS - 1)
        };
        let mut counts = [0usize; BINS];
        let mut boxes = [Aabb::EMPTY; BINS];
        for &t in order.iter() {
            let b = bin_of(t);
            counts[b] += 1;
            boxes[b].merge(&info[t as usize].bounds);
        }
        // Right-to-left suffix areas and counts, then a left-to-right sweep.
        let mut right_area = [0.0; BINS];
        let mut right_count = [0usize; BINS];
        let (mut acc, mut n) = (Aabb::EMPTY, 0);
        for b in (1..BINS).rev() {
            acc.merge(&boxes[b]);
            n += counts[b];
            right_area[b] = acc.half_area();
            right_count[b] = n;
        }
        let (mut acc, mut n) = (Aabb::EMPTY, 0);
        for b in 0..BINS - 1 {
            acc.merge(&boxes[b]);
            n += counts[b];
            let (nr, ar) = (right_count[b + 1], right_area[b + 1]);
            if n == 0 || nr == 0 {
                continue;
            }
            let cost = acc.half_area() * n as f64 + ar * nr as f64;
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, b));
            }
        }
    }
    let parent_area = bounds.half_area();
    let leaf_cost = order.len() as f64;
    let split_at = best.and_then(|(cost, axis, bin)| {
        let cost = if parent_area > 0.0 {
            TRAVERSAL_COST + cost / parent_area
        } else {
            f64::INFINITY
        };
        (cost < leaf_cost || order.len() > MAX_LEAF).then_some((axis, bin))
    });
    let mid = match split_at {
        Some((axis, bin)) => {
            let scale = BINS as f64 / extent[axis];
            let left_of = |t: &u32| {
                let c = info[*t as usize].centroid[axis] - centroids.min[axis];
                ((c * scale) as usize).min(BINS - 1) <= bin
            };
            partition_in_place(order, left_of)
        }
        None if order.len() <= MAX_LEAF => return make_leaf(nodes),
        // Every split costs more than the leaf, but the leaf is too big: halve by centroid.
        None => {
            let axis = extent.imax();
            let mid = order.len() / 2;
            order.select_nth_unstable_by(mid, |&a, &b| {
                info[a as usize].centroid[axis].total_cmp(&info[b as usize].centroid[axis])
            });
            mid
        }
    };
    if mid == 0 || mid == order.len() {
        return make_leaf(nodes);
    }
    let left = nodes.len();
    for _ in 0..2 {
        nodes.push(Node {
            min: Point3::origin(),
            max: Point3::origin(),
            start: 0,
            count: 0,
        });
    }
    nodes[node].start = left as u32;
    let (l, r) = order.split_at_mut(mid);
    split(nodes, left, l, offset, depth + 1, info);
    split(nodes, left + 1, r, offset + mid, depth + 1, info);
}

/// Moves the elements satisfying `left` to the front (stable on neither side); returns how many.
fn partition_in_place(order: &mut [u32], left: impl Fn(&u32) -> bool) -> usize {
    let mut i = 0;
    for j in 0..order.len() {
        if left(&order[j]) {
            order.swap(i, j);
            i += 1;
        }
    }
    i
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
fn intersect(tri: &Tri, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
    const EPS: f64 = 1e-12;
    let p = dir.cross(&tri.e2);
    let det = tri.e1.dot(&p);
    if det.abs() < EPS {
        return None;
    }
    let inv_det = 1.0 / det;
    let s = origin - tri.v0;
    let u = s.dot(&p) * inv_det;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&tri.e1);
    let v = dir.dot(&q) * inv_det;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = tri.e2.dot(&q) * inv_det;
    (t > EPS).then_some(t)
}
