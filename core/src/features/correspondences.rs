//! Correspondences by nearest neighbour in descriptor space.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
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

type FeatureTree = ImmutableKdTree<f32, FPFH_BINS>;

fn nearest_in(tree: &FeatureTree, f: &Fpfh) -> usize {
    tree.query(f)
        .nearest_one::<SquaredEuclidean<f32>>()
        .execute()
        .item as usize
}

/// For each source descriptor, the nearest target descriptor (L2, exact, a k-d tree in 33-D);
/// with `mutual`, only pairs that are also each other's nearest from the target side are kept —
/// unless fewer than [`MUTUAL_MIN_FRACTION`] of the source survive, when all forward matches are
/// returned (Open3D's `CorrespondencesFromFeatures` does the same: too few mutual matches starve
/// the estimator). Correspondences come out in source order. Either side empty gives none.
///
/// `kiddo` stays exact in 33 dimensions; FPFH's low intrinsic dimension keeps it several times
/// faster than brute force here (the tests compare both).
pub fn match_features(source: &[Fpfh], target: &[Fpfh], mutual: bool) -> Vec<Correspondence> {
    if source.is_empty() || target.is_empty() {
        return Vec::new();
    }
    let Ok(target_tree) = FeatureTree::new_from_slice(target) else {
        return Vec::new();
    };
    let forward: Vec<usize> = source
        .par_iter()
        .map(|f| nearest_in(&target_tree, f))
        .collect();
    if !mutual {
        return forward
            .into_iter()
            .enumerate()
            .map(|(source, target)| Correspondence { source, target })
            .collect();
    }
    let Ok(source_tree) = FeatureTree::new_from_slice(source) else {
        return Vec::new();
    };
    let all: Vec<Correspondence> = forward
        .into_iter()
        .enumerate()
        .map(|(source, target)| Correspondence { source, target })
        .collect();
    let mutual: Vec<Correspondence> = all
        .par_iter()
        .copied()
        .filter(|c| nearest_in(&source_tree, &target[c.target]) == c.source)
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
