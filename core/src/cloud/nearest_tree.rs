//! [`NearestTree`]: exact 1- and 2-nearest-neighbour queries in 3-D, for ICP's inner loop.
//!
//! Written here rather than using kiddo for this one query: on twin clouds kiddo 6 answers a
//! nearest query in ~216 ns on this machine (its faster array-leaf layouts cannot hold planar
//! faces), which made spirit's ICP slower than Open3D's (nanoflann) on the same frames. ICP's
//! correspondence search is the product's hot loop; kiddo still serves k-NN and radius queries.

use nalgebra::Point3;

use super::Neighbour;

/// Points per leaf at most: 16 answered ICP's queries 2–5 % faster than 8, and builds 10 %
/// faster (fewer nodes), on issue #19's generated targets.
const LEAF: usize = 16;

#[derive(Debug, Clone, Copy)]
enum Node {
    Leaf { start: u32, end: u32 },
    Split { left: u32, right: u32 },
}

/// A static binary tree over the points in Morton (Z-curve) order, cut where the codes' highest
/// differing bit flips — a binary radix tree (Karras 2012, "Maximizing parallelism in the
/// construction of BVHs, octrees, and k-d trees"): an octree's cells, each split in three
/// binary steps, empty cells skipped. Leaves hold at most 16 points, stored contiguously; every
/// node keeps the tight bounding box of its points. Points that share a Morton cell (30-bit
/// codes: 1024 cells along the widest extent) are split at the median of their widest axis.
///
/// The build is a radix sort and a binary search per node, where median splits need a
/// selection over every point at every level: on ICP's generated targets it is 3.4× faster
/// than median splits, and the same queries take 9–15 % less time in all (issue #19, BENCHMARKS).
///
/// The tight boxes are what make it fast on the twin's and a room's surfaces: a split cell is
/// unbounded along every axis it was never split on, so a query 10 cm off a densely sampled
/// wall would visit every cell within 10 cm *in the wall's plane* (hundreds of points) — the
/// box of those points is flat, and its distance includes the 10 cm (issue #19: 2.6× fewer
/// nanoseconds per query on a room at 1.5 cm). The search prunes on the boxes alone, so the
/// answers are exact whatever the cuts.
#[derive(Debug, Clone)]
pub struct NearestTree {
    points: Vec<[f64; 3]>,
    original: Vec<u32>,
    nodes: Vec<Node>,
    /// Per node: `[lo, hi]` of its points. (f32 boxes rounded outward, half the bytes, made the
    /// queries 3–5 % slower: the search is not bound by memory.)
    boxes: Vec<[[f64; 3]; 2]>,
}

impl NearestTree {
    /// Builds the tree: a radix sort, then a binary search per node (median selections only
    /// inside cells shared by more than a leaf's points); any point set, duplicates included.
    pub fn build(points: &[Point3<f64>]) -> Self {
        let mut order = morton_order(points);
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF + 1);
        if !order.is_empty() {
            build_node(points, &mut order, 0, &mut nodes);
        }
        let original: Vec<u32> = order.iter().map(|&(_, i)| i).collect();
        let points: Vec<[f64; 3]> = original
            .iter()
            .map(|&i| points[i as usize].coords.into())
            .collect();
        let boxes = tight_boxes(&nodes, &points);
        Self {
            points,
            original,
            nodes,
            boxes,
        }
    }

    /// The nearest point, or `None` for an empty tree.
    pub fn nearest(&self, q: &Point3<f64>) -> Option<Neighbour> {
        let [first] = self.nearest_k_within::<1>(q, f64::INFINITY);
        first
    }

    /// The two nearest points, closest first (fewer if the tree holds fewer).
    pub fn nearest_two(&self, q: &Point3<f64>) -> [Option<Neighbour>; 2] {
        self.nearest_k_within::<2>(q, f64::INFINITY)
    }

    /// The `K` nearest points strictly closer than `bound_m`, closest first. A finite bound
    /// prunes the search from the root, which is what makes far-away queries cheap.
    pub fn nearest_k_within<const K: usize>(
        &self,
        q: &Point3<f64>,
        bound_m: f64,
    ) -> [Option<Neighbour>; K] {
        let mut best = [(bound_m * bound_m, u32::MAX); K];
        if !self.nodes.is_empty() {
            let q = [q.x, q.y, q.z];
            let root = box_distance_sq(&self.boxes[0], &q);
            if root < best[K - 1].0 {
                self.search(0, &q, &mut best);
            }
        }
        best.map(|(d, i)| {
            (i != u32::MAX).then(|| Neighbour {
                index: self.original[i as usize] as usize,
                distance_sq: d,
            })
        })
    }

    /// Depth-first search keeping the `K` best (sorted) in `best`, nearer child first; a child is
    /// visited only if its box is nearer than the K-th best (the caller checked `node`'s).
    fn search<const K: usize>(&self, node: usize, q: &[f64; 3], best: &mut [(f64, u32); K]) {
        match self.nodes[node] {
            Node::Leaf { start, end } => {
                for i in start..end {
                    let p = &self.points[i as usize];
                    let d = (p[0] - q[0]) * (p[0] - q[0])
                        + (p[1] - q[1]) * (p[1] - q[1])
                        + (p[2] - q[2]) * (p[2] - q[2]);
                    if d < best[K - 1].0 {
                        let mut k = K - 1;
                        while k > 0 && best[k - 1].0 > d {
                            best[k] = best[k - 1];
                            k -= 1;
                        }
                        best[k] = (d, i);
                    }
                }
            }
            Node::Split { left, right, .. } => {
                let (l, r) = (left as usize, right as usize);
                let (dl, dr) = (
                    box_distance_sq(&self.boxes[l], q),
                    box_distance_sq(&self.boxes[r], q),
                );
                let ((near, d_near), (far, d_far)) = if dl <= dr {
                    ((l, dl), (r, dr))
                } else {
                    ((r, dr), (l, dl))
                };
                if d_near < best[K - 1].0 {
                    self.search(near, q, best);
                }
                if d_far < best[K - 1].0 {
                    self.search(far, q, best);
                }
            }
        }
    }
}

/// Squared distance from `q` to the box `[lo, hi]` (0 inside).
#[inline]
fn box_distance_sq(b: &[[f64; 3]; 2], q: &[f64; 3]) -> f64 {
    let mut d = 0.0;
    for k in 0..3 {
        let e = (b[0][k] - q[k]).max(0.0) + (q[k] - b[1][k]).max(0.0);
        d += e * e;
    }
    d
}

/// Every node's `[lo, hi]`: leaves from their points, splits as the union of their children's.
/// Children are pushed after their parent, so one backward sweep sees them first.
fn tight_boxes(nodes: &[Node], points: &[[f64; 3]]) -> Vec<[[f64; 3]; 2]> {
    let empty = [[f64::INFINITY; 3], [f64::NEG_INFINITY; 3]];
    let mut boxes = vec![empty; nodes.len()];
    for id in (0..nodes.len()).rev() {
        let [mut lo, mut hi] = empty;
        match nodes[id] {
            Node::Leaf { start, end } => {
                for p in &points[start as usize..end as usize] {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
            }
            Node::Split { left, right } => {
                let (l, r) = (boxes[left as usize], boxes[right as usize]);
                for k in 0..3 {
                    lo[k] = l[0][k].min(r[0][k]);
                    hi[k] = l[1][k].max(r[1][k]);
                }
            }
        }
        boxes[id] = [lo, hi];
    }
    boxes
}

/// Bits of a Morton code per axis.
const MORTON_BITS: u32 = 10;

/// Digits of one radix-sort pass.
const RADIX: usize = 1 << MORTON_BITS;

/// `(code, index)` of every point, sorted by code (stably: ties keep the input order). The codes
/// interleave the points' cells on a 1024³ grid over the bounding cube.
///
/// The sort is written here rather than taken from a crate: the keys are 30-bit, so it is three
/// counting passes of 10 bits (each a histogram and a scatter, O(n)) — less code than the
/// dependency would add.
fn morton_order(points: &[Point3<f64>]) -> Vec<(u32, u32)> {
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let cells = f64::from((1u32 << MORTON_BITS) - 1);
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    // A cube's cells, so that the radix tree's cuts are an octree's. Non-finite input gives
    // scale 0 or NaN products, which the saturating casts below turn into cell 0: still a
    // valid (if slow) tree.
    let scale = if extent > 0.0 { cells / extent } else { 0.0 };
    let cell = |p: &Point3<f64>, k: usize| (((p[k] - lo[k]) * scale) as u32).min(cells as u32);
    let mut sorted: Vec<(u32, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let code = spread_bits(cell(p, 0))
                | (spread_bits(cell(p, 1)) << 1)
                | (spread_bits(cell(p, 2)) << 2);
            (code, i as u32)
        })
        .collect();
    let mut scratch = vec![(0u32, 0u32); sorted.len()];
    for pass in 0..3 {
        let digit = |code: u32| ((code >> (pass * MORTON_BITS)) as usize) & (RADIX - 1);
        let mut start = [0usize; RADIX + 1];
        for &(code, _) in &sorted {
            start[digit(code) + 1] += 1;
        }
        for d in 0..RADIX {
            start[d + 1] += start[d];
        }
        for &item in &sorted {
            let slot = &mut start[digit(item.0)];
            scratch[*slot] = item;
            *slot += 1;
        }
        std::mem::swap(&mut sorted, &mut scratch);
    }
    sorted
}

/// `v`'s low 10 bits, moved to every third bit (bit i to bit 3i).
fn spread_bits(v: u32) -> u32 {
    let mut x = v & 0x3ff;
    x = (x | (x << 16)) & 0x0300_00ff;
    x = (x | (x << 8)) & 0x0300_f00f;
    x = (x | (x << 4)) & 0x030c_30c3;
    (x | (x << 2)) & 0x0924_9249
}

/// The node over `order` (Morton-sorted; the points at `offset..`), recursively: cut where the
/// range's highest differing code bit flips; a range within one cell is split by medians.
fn build_node(
    points: &[Point3<f64>],
    order: &mut [(u32, u32)],
    offset: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    let (first, last) = (order[0].0, order[order.len() - 1].0);
    if order.len() > LEAF && first == last {
        return median_subtree(points, order, offset, nodes);
    }
    let id = push_leaf(nodes, offset, order.len());
    if order.len() <= LEAF {
        return id;
    }
    let bit = (first ^ last).ilog2(); // ≠ 0: the codes differ here
    // Sorted codes that agree above `bit`: those with it clear come first.
    let mid = order.partition_point(|&(code, _)| code & (1 << bit) == 0);
    let (l, r) = order.split_at_mut(mid);
    let left = build_node(points, l, offset, nodes);
    let right = build_node(points, r, offset + mid, nodes);
    nodes[id as usize] = Node::Split { left, right };
    id
}

/// Pushes the points at `offset..offset + len` as a leaf node and returns its id; a builder that
/// splits them overwrites it once its children exist, so a parent precedes its children.
fn push_leaf(nodes: &mut Vec<Node>, offset: usize, len: usize) -> u32 {
    nodes.push(Node::Leaf {
        start: offset as u32,
        end: (offset + len) as u32,
    });
    (nodes.len() - 1) as u32
}

/// Median splits for points that share one Morton cell (dense clouds over a large extent),
/// reordering `order`'s indices to the subtree's leaves.
fn median_subtree(
    points: &[Point3<f64>],
    order: &mut [(u32, u32)],
    offset: usize,
    nodes: &mut Vec<Node>,
) -> u32 {
    // f32 copies suffice: the cuts need only be near the median, the boxes are exact.
    let mut items: Vec<([f32; 3], u32)> = order
        .iter()
        .map(|&(_, i)| {
            let p = points[i as usize];
            ([p.x as f32, p.y as f32, p.z as f32], i)
        })
        .collect();
    let id = build_median(&mut items, offset, nodes);
    for (slot, (_, i)) in order.iter_mut().zip(items) {
        slot.1 = i;
    }
    id
}

/// Splits `order` (the points at `offset..`) at the median of its widest axis, recursively.
fn build_median(order: &mut [([f32; 3], u32)], offset: usize, nodes: &mut Vec<Node>) -> u32 {
    let id = push_leaf(nodes, offset, order.len());
    if order.len() <= LEAF {
        return id;
    }
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for (p, _) in order.iter() {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let dim = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    if hi[dim] <= lo[dim] {
        return id; // all points coincide (to f32): one (long) leaf
    }
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |a, b| a.0[dim].total_cmp(&b.0[dim]));
    let (l, r) = order.split_at_mut(mid);
    let left = build_median(l, offset, nodes);
    let right = build_median(r, offset + mid, nodes);
    nodes[id as usize] = Node::Split { left, right };
    id
}
