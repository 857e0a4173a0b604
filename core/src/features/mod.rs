//! Local geometric descriptors and correspondences between clouds in descriptor space.
//!
//! - [`compute_fpfh`]: Fast Point Feature Histograms (Rusu et al., ICRA 2009), 33 bins, with
//!   exactly Open3D's pair features, binning and weighting, so parameters transfer.
//! - [`match_features`]: nearest neighbour in feature space, optionally mutual.

mod correspondences;
pub(crate) mod fpfh;

pub use correspondences::{
    Correspondence, CrossChecked, FeatureIndex, MUTUAL_MIN_FRACTION, cross_checked_matches,
    match_features, match_features_indexed,
};
pub use fpfh::{FPFH_BINS, Fpfh, FpfhParams, compute_fpfh, pair_features};

#[cfg(test)]
mod tests;
