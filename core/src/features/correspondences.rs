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

/// Exact nearest-descriptor search (L2): the descriptors in their principal axes, sorted along
/// the first, searched outward from the query's place on it with partial distances.
///
/// Written here because the k-d trees at hand are poor in 33-D: kiddo's (and scipy's) visit most
/// buckets, 0.7 ms per query on a 30k-descriptor target, 6 × nanoflann's on the same descriptors
/// (`core/benches/global_scenes.rs`). A rotation keeps every distance, so the search stays exact,
/// and FPFH's variance sits in few directions (eight principal axes hold 99 % of it on the
/// generated scenes): a candidate whose first-axis gap alone exceeds the best distance ends that
/// side of the sweep, and a distance summed axis by axis in variance order stops as soon as it
/// exceeds the best.
#[derive(Debug, Clone)]
pub struct FeatureIndex {
    mean: Fpfh,
    /// Rows: principal axes, largest variance first.
    axes: Box<[[f32; FPFH_BINS]; FPFH_BINS]>,
    /// The rotated descriptors, sorted by their first coordinate.
    rotated: Vec<Fpfh>,
    /// `rotated[i]` is descriptor `original[i]`.
    original: Vec<usize>,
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
        };
        let rotated: Vec<Fpfh> = descriptors.iter().map(|f| index.rotate(f)).collect();
        let mut original: Vec<usize> = (0..n).collect();
        original.sort_by(|&a, &b| rotated[a][0].total_cmp(&rotated[b][0]));
        index.rotated = original.iter().map(|&i| rotated[i]).collect();
        index.original = original;
        index
    }

    fn rotate(&self, f: &Fpfh) -> Fpfh {
        let d: Fpfh = std::array::from_fn(|i| f[i] - self.mean[i]);
        std::array::from_fn(|r| self.axes[r].iter().zip(&d).map(|(a, x)| a * x).sum())
    }

    /// Index of the descriptor nearest `f` (L2; the lowest index among exact ties is not
    /// guaranteed); None for an empty index.
    pub fn nearest(&self, f: &Fpfh) -> Option<usize> {
        if self.rotated.is_empty() {
            return None;
        }
        let q = self.rotate(f);
        let start = self.rotated.partition_point(|r| r[0] < q[0]);
        let mut best = f32::INFINITY;
        let mut best_at = start.min(self.rotated.len() - 1);
        // Squared distance, abandoned once it passes `bound`.
        let partial = |r: &Fpfh, bound: f32| -> Option<f32> {
            let mut d = 0.0f32;
            for (chunk_r, chunk_q) in r.chunks(4).zip(q.chunks(4)) {
                d += chunk_r
                    .iter()
                    .zip(chunk_q)
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f32>();
                if d >= bound {
                    return None;
                }
            }
            Some(d)
        };
        // One step of the sweep at `i`, either side: false once the first-axis gap alone
        // exceeds the best distance (that side is done).
        let visit = |i: usize, best: &mut f32, best_at: &mut usize| -> bool {
            let r = &self.rotated[i];
            let gap = r[0] - q[0];
            if gap * gap >= *best {
                return false;
            }
            if let Some(d) = partial(r, *best) {
                *best = d;
                *best_at = i;
            }
            true
        };
        let (mut lo, mut hi) = (start, start);
        let (mut lo_open, mut hi_open) = (lo > 0, hi < self.rotated.len());
        while lo_open || hi_open {
            if hi_open {
                hi_open = visit(hi, &mut best, &mut best_at) && {
                    hi += 1;
                    hi < self.rotated.len()
                };
            }
            if lo_open {
                lo_open = visit(lo - 1, &mut best, &mut best_at) && {
                    lo -= 1;
                    lo > 0
                };
            }
        }
        Some(self.original[best_at])
    }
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
    if source.is_empty() || target.is_empty() {
        return Vec::new();
    }
    let Some(forward) = source
        .par_iter()
        .map(|f| target_index.nearest(f))
        .collect::<Option<Vec<usize>>>()
    else {
        return Vec::new();
    };
    if !mutual {
        return forward
            .into_iter()
            .enumerate()
            .map(|(source, target)| Correspondence { source, target })
            .collect();
    }
    let source_index = FeatureIndex::build(source);
    let all: Vec<Correspondence> = forward
        .into_iter()
        .enumerate()
        .map(|(source, target)| Correspondence { source, target })
        .collect();
    let mutual: Vec<Correspondence> = all
        .par_iter()
        .copied()
        .filter(|c| source_index.nearest(&target[c.target]) == Some(c.source))
        .collect();
    if (mutual.len() as f64) < MUTUAL_MIN_FRACTION * source.len() as f64 {
        tracing::debug!(
            mutual = mutual.len(),
            source = source.len(),
            "too few mutual feature matches, using all forward matches"
        );
        return all;
    }
    mutual
}
