//! [`SpatialIndex`]: nearest-neighbour queries over a fixed point set (kiddo's immutable k-d tree).

use std::num::NonZero;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

use super::NearestTree;

/// One query result: the index of a point in the indexed slice and its squared distance (m²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index into the slice the index was built from.
    pub index: usize,
    /// Squared Euclidean distance to the query point (m²).
    pub distance_sq: f64,
}

/// kiddo's `ImmutableKdTree` (Eytzinger stems, 32-point arena leaves). kiddo's array-leaf
/// layouts answer nearest queries ~40 % faster on twin clouds, but fail to build
/// (`UnsplittableBucket`) when more than a leaf's worth of points share a coordinate — every
/// planar face of the twin does; the arena leaves accept any duplication.
type Tree = ImmutableKdTree<f64, 3>;

impl From<kiddo::QueryResultItem<(), u32, f64>> for Neighbour {
    fn from(r: kiddo::QueryResultItem<(), u32, f64>) -> Self {
        Self {
            index: r.item as usize,
            distance_sq: r.distance,
        }
    }
}

/// A k-d tree over a point set, built once, queried many times (ICP, normals, FPFH).
///
/// Wraps kiddo 6; queries return indices into the original slice, sorted by distance unless
/// stated. Should the tree ever fail to build, queries fall back to exhaustive search (logged),
/// so answers are always exact.
pub struct SpatialIndex {
    /// kiddo's tree, built on the first k-NN or radius query (normals, FPFH): ICP asks only
    /// the nearest tree below, so an index that only ICP queries never pays for this one.
    /// `None` inside for an empty set, or if construction failed (then `points` is searched).
    tree: std::sync::OnceLock<Option<Tree>>,
    /// Built on the first nearest/2-NN query (ICP), since many indices never need it.
    nearest: std::sync::OnceLock<NearestTree>,
    points: Vec<Point3<f64>>,
}

impl SpatialIndex {
    /// An index over `points`; each tree is built on the first query that needs it. An empty
    /// slice gives an index whose queries return nothing.
    pub fn build(points: &[Point3<f64>]) -> Self {
        Self {
            tree: std::sync::OnceLock::new(),
            nearest: std::sync::OnceLock::new(),
            points: points.to_vec(),
        }
    }

    fn kd_tree(&self) -> Option<&Tree> {
        self.tree
            .get_or_init(|| {
                let coords: Vec<[f64; 3]> = self.points.iter().map(|p| [p.x, p.y, p.z]).collect();
                if coords.is_empty() {
                    return None;
                }
                Tree::new_from_slice(&coords)
                    .inspect_err(|e| {
                        tracing::error!(points = coords.len(), error = ?e, "k-d tree construction failed; using exhaustive search");
                    })
                    .ok()
            })
            .as_ref()
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when nothing is indexed.
    pub fn is_empty(&self) -> bool {
        self.points.len() == 0
    }

    fn nearest_tree(&self) -> &NearestTree {
        self.nearest
            .get_or_init(|| NearestTree::build(&self.points))
    }

    /// The nearest indexed point, or `None` when the index is empty.
    pub fn nearest(&self, query: &Point3<f64>) -> Option<Neighbour> {
        self.nearest_tree().nearest(query)
    }

    /// The two nearest indexed points strictly closer than `bound_m`, closest first (ICP's
    /// neighbour cache needs the second; the bound keeps queries from far-away points cheap).
    pub fn nearest_two_within(&self, query: &Point3<f64>, bound_m: f64) -> [Option<Neighbour>; 2] {
        self.nearest_tree().nearest_k_within::<2>(query, bound_m)
    }

    /// The `k` nearest points, closest first (fewer if the index holds fewer).
    pub fn knn(&self, query: &Point3<f64>, k: usize) -> Vec<Neighbour> {
        let (Some(tree), Some(k)) = (self.kd_tree(), NonZero::new(k.min(self.points.len()))) else {
            return brute_force_knn(&self.points, query, k);
        };
        let q = [query.x, query.y, query.z];
        tree.query(&q)
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .execute()
            .into_iter()
            .map(Neighbour::from)
            .collect()
    }

    /// Hybrid search (Open3D's `KDTreeSearchParamHybrid`): at most `max_nn` nearest points
    /// strictly closer than `radius_m`, closest first. The strict bound is Open3D's (k-NN cut by
    /// `lower_bound(r²)`); FPFH then agrees with Open3D neighbour for neighbour.
    pub fn knn_within(&self, query: &Point3<f64>, radius_m: f64, max_nn: usize) -> Vec<Neighbour> {
        let (Some(tree), Some(k)) = (self.kd_tree(), NonZero::new(max_nn.min(self.points.len())))
        else {
            let mut v = brute_force_knn(&self.points, query, max_nn);
            v.retain(|n| n.distance_sq < radius_m * radius_m);
            return v;
        };
        let q = [query.x, query.y, query.z];
        tree.query(&q)
            .nearest_n::<SquaredEuclidean<f64>>(k)
            .within(radius_m * radius_m)
            .exclusive_boundaries()
            .execute()
            .into_iter()
            .map(Neighbour::from)
            .collect()
    }
}

impl SpatialIndex {
    /// Every point strictly closer than `radius_m`, closest first (no cap on the count).
    pub fn within_radius(&self, query: &Point3<f64>, radius_m: f64) -> Vec<Neighbour> {
        let mut out = Vec::new();
        self.knn_within_unsorted(query, radius_m, usize::MAX, &mut out);
        out.sort_by(|a, b| {
            a.distance_sq
                .total_cmp(&b.distance_sq)
                .then(a.index.cmp(&b.index))
        });
        out
    }

    /// Like [`SpatialIndex::knn_within`] but in no particular order, written into `out` (cleared
    /// first). Cheaper: an unsorted radius query and a partial selection instead of a bounded
    /// heap (2.8 µs against 4.5 µs for 100 neighbours on twin clouds).
    pub fn knn_within_unsorted(
        &self,
        query: &Point3<f64>,
        radius_m: f64,
        max_nn: usize,
        out: &mut Vec<Neighbour>,
    ) {
        out.clear();
        let Some(tree) = self.kd_tree() else {
            out.extend(self.knn_within(query, radius_m, max_nn));
            return;
        };
        let q = [query.x, query.y, query.z];
        let found = tree
            .query(&q)
            .within::<SquaredEuclidean<f64>>(radius_m * radius_m)
            .exclusive_boundaries()
            .unsorted()
            .execute();
        out.extend(found.into_iter().map(|r| Neighbour {
            index: r.item as usize,
            distance_sq: r.distance,
        }));
        if out.len() > max_nn {
            if max_nn == 0 {
                out.clear();
                return;
            }
            out.select_nth_unstable_by(max_nn - 1, |a, b| {
                a.distance_sq
                    .total_cmp(&b.distance_sq)
                    .then(a.index.cmp(&b.index))
            });
            out.truncate(max_nn);
        }
    }
}

/// The `k` nearest points by exhaustive search, closest first, ties broken by index. This is
/// the oracle the k-d tree is tested and benchmarked against; it is O(N) per query.
pub fn brute_force_knn(points: &[Point3<f64>], query: &Point3<f64>, k: usize) -> Vec<Neighbour> {
    let mut all: Vec<Neighbour> = points
        .iter()
        .enumerate()
        .map(|(index, p)| Neighbour {
            index,
            distance_sq: (p - query).norm_squared(),
        })
        .collect();
    let k = k.min(all.len());
    if k == 0 {
        return Vec::new();
    }
    let cmp = |a: &Neighbour, b: &Neighbour| {
        a.distance_sq
            .total_cmp(&b.distance_sq)
            .then(a.index.cmp(&b.index))
    };
    all.select_nth_unstable_by(k - 1, cmp);
    all.truncate(k);
    all.sort_by(cmp);
    all
}
