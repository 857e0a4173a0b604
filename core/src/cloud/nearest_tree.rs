//! [`NearestTree`]: exact 1- and 2-nearest-neighbour queries in 3-D, for ICP's inner loop.
//!
//! Written here rather than using kiddo for this one query: on twin clouds kiddo 6 answers a
//! nearest query in ~216 ns on this machine (its faster array-leaf layouts cannot hold planar
//! faces), which made spirit's ICP slower than Open3D's (nanoflann) on the same frames. ICP's
//! correspondence search is the product's hot loop; kiddo still serves k-NN and radius queries.

use nalgebra::Point3;

use super::Neighbour;

const LEAF: usize = 8;

#[derive(Debug, Clone, Copy)]
enum Node {
    Leaf { start: u32, end: u32 },
    Split { left: u32, right: u32 },
}

/// A static k-d tree: median splits on the widest axis, 8-point leaves stored contiguously,
/// every node with the tight bounding box of its points.
///
/// The tight boxes are what make it fast on the twin's and a room's surfaces: a split cell is
/// unbounded along every axis it was never split on, so a query 10 cm off a densely sampled
/// wall would visit every cell within 10 cm *in the wall's plane* (hundreds of points) — the
/// box of those points is flat, and its distance includes the 10 cm (issue #19: 2.6× fewer
/// nanoseconds per query on a room at 1.5 cm).
#[derive(Debug, Clone)]
pub struct NearestTree {
    points: Vec<[f64; 3]>,
    original: Vec<u32>,
    nodes: Vec<Node>,
    /// Per node: `[lo, hi]` of its points.
    boxes: Vec<[[f64; 3]; 2]>,
}

impl NearestTree {
    /// Builds the tree (O(n log n)); any point set, duplicates included.
    pub fn build(points: &[Point3<f64>]) -> Self {
        // Points and their indices move together, so that every scan and selection below reads
        // memory in order (an index permutation made each comparison a cache miss: the build was
        // a third of ICP's time on a 136k-point target). The comparisons, and so the tree, are
        // the same as over an index permutation.
        let mut items: Vec<([f64; 3], u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (p.coords.into(), i as u32))
            .collect();
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF + 1);
        let mut boxes = Vec::with_capacity(2 * points.len() / LEAF + 1);
        if !items.is_empty() {
            build_node(&mut items, 0, &mut nodes, &mut boxes);
        }
        Self {
            points: items.iter().map(|x| x.0).collect(),
            original: items.iter().map(|x| x.1).collect(),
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

fn build_node(
    order: &mut [([f64; 3], u32)],
    offset: usize,
    nodes: &mut Vec<Node>,
    boxes: &mut Vec<[[f64; 3]; 2]>,
) -> u32 {
    let id = nodes.len();
    nodes.push(Node::Leaf {
        start: offset as u32,
        end: (offset + order.len()) as u32,
    });
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for (p, _) in order.iter() {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    boxes.push([lo, hi]);
    if order.len() <= LEAF {
        return id as u32;
    }
    let dim = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    if hi[dim] <= lo[dim] {
        return id as u32; // all points coincide: one (long) leaf
    }
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |a, b| a.0[dim].total_cmp(&b.0[dim]));
    let (l, r) = order.split_at_mut(mid);
    let left = build_node(l, offset, nodes, boxes);
    let right = build_node(r, offset + mid, nodes, boxes);
    nodes[id] = Node::Split { left, right };
    id as u32
}
