//! Correspondences by nearest neighbour in descriptor space.

use rayon::prelude::*;

use super::{FPFH_BINS, Fpfh};

/// A putative match: point `source` of the source cloud and point `target` of the target cloud.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Correspondence {
    /// Index in the source cloud.
    pub source: usize,
    /// Index in the target cloud.
    pub target: usize,
}

/// Below this fraction of mutual survivors, [`match_features`] falls back to forward matches
/// (Open3D's `mutual_consistent_ratio`, 0.1).
pub const MUTUAL_MIN_FRACTION: f64 = 0.1;

/// Descriptors at most this many go into the principal axes' covariance (a stride subsample).
const PCA_SAMPLES: usize = 4096;

/// Exact nearest-descriptor search (L2): a k-d tree over the descriptors rotated into their
/// principal axes, searched with incremental cell distances (Arya & Mount 1993) and partial
/// distances.
///
/// Written here because the k-d trees at hand are poor in 33-D: kiddo's (and scipy's) visit most
/// buckets, 0.7 ms per query on a 30k-descriptor target, 6 × nanoflann's on the same descriptors
/// (`core/benches/global_scenes.rs`). A rotation keeps every distance, so the search stays exact,
/// and FPFH's variance sits in few directions (eight principal axes hold 99 % of it on the
/// generated scenes): splitting each cell on its widest axis then splits along those few, whose
/// bounds prune, and a distance summed axis by axis in variance order stops as soon as it exceeds
/// the best. (The sweep along the first axis alone that this replaced visited ~6 × more
/// descriptors.)
#[derive(Debug, Clone)]
pub struct FeatureIndex {
    mean: Fpfh,
    /// Rows: principal axes, largest variance first.
    axes: Box<[[f32; FPFH_BINS]; FPFH_BINS]>,
    /// The rotated descriptors, in the tree's leaf order.
    rotated: Vec<Fpfh>,
    /// `rotated[i]` is descriptor `original[i]`.
    original: Vec<usize>,
    /// The tree in pre-order: a split's left child follows it.
    nodes: Vec<KdNode>,
}

/// Descriptors per leaf at most.
const LEAF_SIZE: usize = 16;

#[derive(Debug, Clone, Copy)]
enum KdNode {
    /// `rotated[start..end]`.
    Leaf { start: u32, end: u32 },
    /// Left: coordinate `axis` < `value` (at the node after this one); right: ≥, at `right`.
    Split { axis: u8, value: f32, right: u32 },
}

/// Appends the subtree over `order` (indices into `rotated`) to `nodes`; `at` is where `order`
/// starts in the final leaf order.
#[allow(clippy::cast_possible_truncation)] // < 2³² descriptors, 33 axes
fn build_subtree(rotated: &[Fpfh], order: &mut [usize], at: usize, nodes: &mut Vec<KdNode>) {
    let leaf = KdNode::Leaf {
        start: at as u32,
        end: (at + order.len()) as u32,
    };
    if order.len() <= LEAF_SIZE {
        nodes.push(leaf);
        return;
    }
    let mut lo = [f32::INFINITY; FPFH_BINS];
    let mut hi = [f32::NEG_INFINITY; FPFH_BINS];
    for &i in order.iter() {
        for (k, &x) in rotated[i].iter().enumerate() {
            lo[k] = lo[k].min(x);
            hi[k] = hi[k].max(x);
        }
    }
    let axis = (0..FPFH_BINS)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    let Some((split, value)) = median_split(rotated, order, axis) else {
        // Every descriptor here has one coordinate along its widest axis: they are all the
        // same, one leaf whatever its size.
        nodes.push(leaf);
        return;
    };
    let here = nodes.len();
    nodes.push(KdNode::Split {
        axis: axis as u8,
        value,
        right: 0,
    });
    let (l, r) = order.split_at_mut(split);
    build_subtree(rotated, l, at, nodes);
    let right = nodes.len() as u32;
    nodes[here] = KdNode::Split {
        axis: axis as u8,
        value,
        right,
    };
    build_subtree(rotated, r, at + split, nodes);
}

/// Reorders `order` about the median along `axis` so that `order[..split]` lies strictly below
/// `value` and `order[split..]` at or above it, with both sides non-empty; None when every
/// coordinate along `axis` is equal (no split exists).
fn median_split(rotated: &[Fpfh], order: &mut [usize], axis: usize) -> Option<(usize, f32)> {
    let key = |i: usize| rotated[i][axis];
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| key(a).total_cmp(&key(b)));
    let median = key(order[mid]);
    // Moves the elements of `part` that pass `keep` to its front; returns how many.
    let partition = |part: &mut [usize], keep: &dyn Fn(f32) -> bool| {
        let mut n = 0;
        for k in 0..part.len() {
            if keep(key(part[k])) {
                part.swap(n, k);
                n += 1;
            }
        }
        n
    };
    // Everything left of `mid` is ≤ the median: those equal to it go right, so that left < value.
    let below = partition(&mut order[..mid], &|x| x < median);
    if below > 0 {
        return Some((below, median));
    }
    // The whole left half equals the median: split above it instead, at the least coordinate
    // right of it (so that left < value ≤ right holds exactly).
    let split = mid + partition(&mut order[mid..], &|x| x <= median);
    let value = order[split..]
        .iter()
        .map(|&i| key(i))
        .fold(f32::INFINITY, f32::min);
    (split < order.len()).then_some((split, value))
}

impl FeatureIndex {
    /// Builds the index of `descriptors`.
    pub fn build(descriptors: &[Fpfh]) -> Self {
        let n = descriptors.len();
        let mut mean64 = [0f64; FPFH_BINS];
        for f in descriptors {
            for (m, &x) in mean64.iter_mut().zip(f) {
                *m += f64::from(x);
            }
        }
        let inv = 1.0 / n.max(1) as f64;
        for m in &mut mean64 {
            *m *= inv;
        }
        let stride = n.div_ceil(PCA_SAMPLES).max(1);
        let mut cov = nalgebra::SMatrix::<f64, FPFH_BINS, FPFH_BINS>::zeros();
        for f in descriptors.iter().step_by(stride) {
            let d =
                nalgebra::SVector::<f64, FPFH_BINS>::from_fn(|i, _| f64::from(f[i]) - mean64[i]);
            cov.ger(1.0, &d, &d, 1.0);
        }
        let eigen = cov.symmetric_eigen();
        let mut order: Vec<usize> = (0..FPFH_BINS).collect();
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        let mut axes = Box::new([[0f32; FPFH_BINS]; FPFH_BINS]);
        for (row, &k) in axes.iter_mut().zip(&order) {
            for (i, a) in row.iter_mut().enumerate() {
                *a = eigen.eigenvectors[(i, k)] as f32;
            }
        }
        let mut index = Self {
            mean: mean64.map(|m| m as f32),
            axes,
            rotated: Vec::new(),
            original: Vec::new(),
            nodes: Vec::new(),
        };
        let rotated: Vec<Fpfh> = descriptors.iter().map(|f| index.rotate(f)).collect();
        let mut order: Vec<usize> = (0..n).collect();
        let mut nodes = Vec::new();
        if n > 0 {
            build_subtree(&rotated, &mut order, 0, &mut nodes);
        }
        index.rotated = order.iter().map(|&i| rotated[i]).collect();
        index.original = order;
        index.nodes = nodes;
        index
    }

    fn rotate(&self, f: &Fpfh) -> Fpfh {
        let d: Fpfh = std::array::from_fn(|i| f[i] - self.mean[i]);
        std::array::from_fn(|r| self.axes[r].iter().zip(&d).map(|(a, x)| a * x).sum())
    }

    /// Index of the descriptor nearest `f` (L2 in the rotated coordinates; among exact ties, the
    /// lowest index); None for an empty index.
    pub fn nearest(&self, f: &Fpfh) -> Option<usize> {
        if self.rotated.is_empty() {
            return None;
        }
        let q = self.rotate(f);
        let mut best = f32::INFINITY;
        let mut best_at = 0;
        let mut offset = [0f32; FPFH_BINS];
        self.search(0, &q, &mut offset, 0.0, &mut best, &mut best_at);
        Some(self.original[best_at])
    }

    /// Depth-first search of the subtree at `node`, whose cell lies `cell_sq` (squared) from `q`
    /// along the per-axis offsets in `offset`.
    fn search(
        &self,
        node: usize,
        q: &Fpfh,
        offset: &mut Fpfh,
        cell_sq: f32,
        best: &mut f32,
        best_at: &mut usize,
    ) {
        match self.nodes[node] {
            KdNode::Leaf { start, end } => {
                for i in start as usize..end as usize {
                    if let Some(d) = partial_distance_sq(&self.rotated[i], q, *best) {
                        // An exact tie goes to the lowest original index, so the answer does not
                        // depend on the tree's layout.
                        if d < *best || self.original[i] < self.original[*best_at] {
                            *best = d;
                            *best_at = i;
                        }
                    }
                }
            }
            KdNode::Split { axis, value, right } => {
                let axis = axis as usize;
                let diff = q[axis] - value;
                let (near, far) = if diff < 0.0 {
                    (node + 1, right as usize)
                } else {
                    (right as usize, node + 1)
                };
                self.search(near, q, offset, cell_sq, best, best_at);
                let old = offset[axis];
                let far_sq = cell_sq - old * old + diff * diff;
                if far_sq <= *best {
                    offset[axis] = diff;
                    self.search(far, q, offset, far_sq, best, best_at);
                    offset[axis] = old;
                }
            }
        }
    }
}

/// Squared distance of `r` to `q`, or None once it exceeds `bound` (summed four axes at a time,
/// in variance order, so a far candidate is dropped after a few).
fn partial_distance_sq(r: &Fpfh, q: &Fpfh, bound: f32) -> Option<f32> {
    let mut d = 0.0f32;
    for (chunk_r, chunk_q) in r.chunks(4).zip(q.chunks(4)) {
        d += chunk_r
            .iter()
            .zip(chunk_q)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f32>();
        if d > bound {
            return None;
        }
    }
    Some(d)
}

/// For each source descriptor, the nearest target descriptor (L2, exact, a k-d tree in 33-D);
/// with `mutual`, only pairs that are also each other's nearest from the target side are kept —
/// unless fewer than [`MUTUAL_MIN_FRACTION`] of the source survive, when all forward matches are
/// returned (Open3D's `CorrespondencesFromFeatures` does the same: too few mutual matches starve
/// the estimator). Correspondences come out in source order. Either side empty gives none.
///
/// The search is exact ([`FeatureIndex`]; the tests compare it with brute force).
pub fn match_features(source: &[Fpfh], target: &[Fpfh], mutual: bool) -> Vec<Correspondence> {
    if source.is_empty() || target.is_empty() {
        return Vec::new();
    }
    match_features_indexed(source, target, &FeatureIndex::build(target), mutual)
}

/// [`match_features`] with the target's index built once beforehand (a prepared target:
/// `registration::PreparedCloud::feature_index`), so a frame pays only for its own source.
/// `target_index` must be `FeatureIndex::build(target)`.
pub fn match_features_indexed(
    source: &[Fpfh],
    target: &[Fpfh],
    target_index: &FeatureIndex,
    mutual: bool,
) -> Vec<Correspondence> {
    if !mutual {
        return forward_matches(source, target, target_index);
    }
    cross_checked_matches(source, target, target_index)
        .split_preferred()
        .0
}

/// Every source descriptor's nearest target descriptor, in source order (none if either side is
/// empty or a descriptor is not finite).
fn forward_matches(
    source: &[Fpfh],
    target: &[Fpfh],
    target_index: &FeatureIndex,
) -> Vec<Correspondence> {
    if source.is_empty() || target.is_empty() {
        return Vec::new();
    }
    source
        .par_iter()
        .map(|f| target_index.nearest(f))
        .collect::<Option<Vec<usize>>>()
        .map_or_else(Vec::new, |forward| {
            forward
                .into_iter()
                .enumerate()
                .map(|(source, target)| Correspondence { source, target })
                .collect()
        })
}

/// Forward feature matches and their mutual subset, both in source order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CrossChecked {
    /// Each source descriptor's nearest target descriptor.
    pub forward: Vec<Correspondence>,
    /// The forward matches whose target descriptor's nearest source descriptor is their source
    /// (FGR's cross-check, Zhou et al. 2016 §3.1), however few.
    pub mutual: Vec<Correspondence>,
}

impl CrossChecked {
    /// The set [`match_features_indexed`] returns with `mutual` — the mutual matches, or the
    /// forward ones when fewer than [`MUTUAL_MIN_FRACTION`] of the source survived the
    /// cross-check — and then the other set, for an estimator to fall back on.
    pub fn split_preferred(self) -> (Vec<Correspondence>, Vec<Correspondence>) {
        let Self { forward, mutual } = self;
        if (mutual.len() as f64) < MUTUAL_MIN_FRACTION * forward.len() as f64 {
            tracing::debug!(
                mutual = mutual.len(),
                source = forward.len(),
                "too few mutual feature matches, using all forward matches"
            );
            (forward, mutual)
        } else {
            (mutual, forward)
        }
    }
}

/// Both match sets of [`match_features_indexed`] with `mutual`, before it picks one
/// ([`CrossChecked::split_preferred`]): FGR, whose tuple test finds no three consistent matches
/// in one set on some sparse clouds, then tries the other.
pub fn cross_checked_matches(
    source: &[Fpfh],
    target: &[Fpfh],
    target_index: &FeatureIndex,
) -> CrossChecked {
    let forward = forward_matches(source, target, target_index);
    if forward.is_empty() {
        return CrossChecked::default();
    }
    let source_index = FeatureIndex::build(source);
    let mutual = forward
        .par_iter()
        .copied()
        .filter(|c| source_index.nearest(&target[c.target]) == Some(c.source))
        .collect();
    CrossChecked { forward, mutual }
}
