//! [`SpatialIndex`]: nearest-neighbour queries over a fixed point set (kiddo's immutable k-d tree).

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

/// One query result: the index of a point in the indexed slice and its squared distance (m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index into the slice the index was built from.
    pub index: usize,
    /// Squared Euclidean distance to the query point (m²).
    pub distance_sq: f64,
}

/// A k-d tree over a point set, built once, queried many times (ICP, normals, FPFH).
///
/// Wraps kiddo 6's `ImmutableKdTree` (Eytzinger stems, 32-point leaves); queries return indices
/// into the original slice, sorted by distance unless stated.
pub struct SpatialIndex {
    tree: Option<ImmutableKdTree<f64, 3>>,
    len: usize,
}

impl SpatialIndex {
    /// Builds the tree. An empty slice gives an index whose queries return nothing.
    pub fn build(points: &[Point3<f64>]) -> Self {
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = if coords.is_empty() { None } else { ImmutableKdTree::new_from_slice(&coords).ok() };
        Self { tree, len: points.len() }
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is indexed.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The nearest indexed point, or `None` when the index is empty.
    pub fn nearest(&self, query: &Point3<f64>) -> Option<Neighbour> {
        let tree = self.tree.as_ref()?;
        let q = [query.x, query.y, query.z];
        let nn = tree.query(&q).nearest_one::<SquaredEuclidean<f64>>().execute();
        Some(Neighbour { index: nn.item as usize, distance_sq: nn.distance })
    }

    /// The `k` nearest points, closest first (fewer if the index holds fewer).
    pub fn knn(&self, query: &Point3<f64>, k: usize) -> Vec<Neighbour> {
        let (Some(tree), Some(k)) = (self.tree.as_ref(), NonZero::new(k.min(self.len))) else {
            return Vec::new();
        };
        let q = [query.x, query.y, query.z];
        tree.query(&q)
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .execute()
            .into_iter()
            .map(|r| Neighbour { index: r.item as usize, distance_sq: r.distance })
            .collect()
    }

    /// Hybrid search (Open3D's `KDTreeSearchParamHybrid`): at most `max_nn` nearest points
    /// strictly closer than `radius_m`, closest first. The strict bound is Open3D's (k-NN cut by
    /// `lower_bound(r²)`); FPFH then agrees with Open3D neighbour for neighbour.
    pub fn knn_within(&self, query: &Point3<f64>, radius_m: f64, max_nn: usize) -> Vec<Neighbour> {
        let (Some(tree), Some(k)) = (self.tree.as_ref(), NonZero::new(max_nn.min(self.len))) else {
            return Vec::new();
        };
        let q = [query.x, query.y, query.z];
        tree.query(&q)
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .within(radius_m * radius_m)
            .exclusive_boundaries()
            .execute()
            .into_iter()
            .map(|r| Neighbour { index: r.item as usize, distance_sq: r.distance })
            .collect()
    }
}

/// The `k` nearest points by exhaustive search, closest first, ties broken by index. This is
/// the oracle the k-d tree is tested and benchmarked against; it is O(N) per query.
pub fn brute_force_knn(points: &[Point3<f64>], query: &Point3<f64>, k: usize) -> Vec<Neighbour> {
    let mut all: Vec<Neighbour> = points
        .iter()
        .enumerate()
        .map(|(index, p)| Neighbour { index, distance_sq: (p - query).norm_squared() })
        .collect();
    let k = k.min(all.len());
    if k == 0 {
        return Vec::new();
    }
    let cmp = |a: &Neighbour, b: &Neighbour| a.distance_sq.total_cmp(&b.distance_sq).then(a.index.cmp(&b.index));
    all.select_nth_unstable_by(k - 1, cmp);
    all.truncate(k);
    all.sort_by(cmp);
    all
}
