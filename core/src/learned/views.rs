//! Dataset views turned into the network's inputs: a sample's sensor cloud (optionally
//! OOD-corrupted) and its correspondences against the mode's partition. Training, β
//! calibration and the ablation all start here; none of it needs the training backend.

use nalgebra::{DMatrix, Isometry3};
use rayon::prelude::*;

use super::input::{InputParams, correspondences};
use crate::cloud::PointCloud;
use crate::dataset::{ModeDataset, Split};
use crate::registration::pipeline::PreparedCloud;
use crate::twin::{OodParams, corrupt_ood};

/// Seed of the OOD corruption of the validation views that helps choose σ₀² (the evaluation's
/// corruption uses its own seeds).
pub const STRESS_SEED: u64 = 0x5EED_CA11_B4A7_E000;

/// One view turned into the network's raw input, with its truth.
#[derive(Debug, Clone)]
pub struct ViewInput {
    /// The split.
    pub split: Split,
    /// Index of the sample in its dataset.
    pub index: usize,
    /// Raw correspondence matrix, or why there is none.
    pub raw: Result<DMatrix<f64>, String>,
    /// Ground truth `partition_from_sensor`.
    pub truth: Isometry3<f64>,
}

/// The sensor cloud of sample `i`, optionally OOD-corrupted (paper §V-A) with a per-view seed.
pub fn sample_cloud(data: &ModeDataset, i: usize, ood: Option<(&OodParams, u64)>) -> PointCloud {
    let s = &data.samples[i];
    let cloud = PointCloud::new(
        "sensor",
        s.points_in_sensor.iter().map(|p| p.cast::<f64>()).collect(),
    );
    match ood {
        Some((params, seed)) => corrupt_ood(&cloud, params, crate::seed::for_index(seed, i as u64)),
        None => cloud,
    }
}

/// Correspondences for every sample of `splits` (rayon over views).
pub fn view_inputs(
    data: &ModeDataset,
    target: &PreparedCloud,
    input: &InputParams,
    splits: &[Split],
    ood: Option<(&OodParams, u64)>,
) -> Vec<ViewInput> {
    (0..data.samples.len())
        .into_par_iter()
        .filter(|&i| splits.contains(&data.samples[i].split))
        .map(|i| ViewInput {
            split: data.samples[i].split,
            index: i,
            raw: correspondences(&sample_cloud(data, i, ood), target, input)
                .map_err(|e| e.to_string()),
            truth: data.samples[i].partition_from_sensor,
        })
        .collect()
}
