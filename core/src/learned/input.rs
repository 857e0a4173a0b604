//! From a sensor cloud to the network's input: FPFH correspondences against the active mode's
//! partition `Q_m`, each a 7-vector (paper §IV-A: "correspondences from nearest neighbours in
//! feature space"), and their normalisation.

use nalgebra::{DMatrix, Point3};

use super::LearnedError;
use super::network::INPUT_DIM;
use crate::cloud::PointCloud;
use crate::features::{FPFH_BINS, match_features, match_features_indexed};
use crate::registration::CloudRole;
use crate::registration::pipeline::{PipelineParams, PreparedCloud, StageTimings};

/// How correspondences are made.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InputParams {
    /// Voxel size the source is down-sampled to (m); normals and FPFH radii follow from it as in
    /// the classical pipeline (2× and 5×).
    pub voxel_m: f64,
    /// Correspondences fed to the network: more are thinned evenly, fewer are repeated
    /// cyclically (max and mean pooling are unchanged by repetition up to the mean's weights).
    pub correspondences: usize,
}

impl Default for InputParams {
    fn default() -> Self {
        Self {
            voxel_m: 0.05,
            correspondences: 256,
        }
    }
}

impl InputParams {
    /// The classical pipeline's parameters at this voxel size (normals, FPFH).
    pub fn pipeline(&self) -> PipelineParams {
        // ICP refines the regressed pose; no global method runs, so no cliques (nor their grid).
        PipelineParams {
            consistency: None,
            ..PipelineParams::for_voxel(self.voxel_m)
        }
    }
}

/// Prepares a mode's partition once: down-sampled, normals, FPFH.
pub fn prepare_target(
    partition_cloud: &PointCloud,
    params: &InputParams,
) -> Result<PreparedCloud, LearnedError> {
    let mut timings = StageTimings::default();
    Ok(PreparedCloud::prepare(
        partition_cloud,
        CloudRole::Target,
        &params.pipeline(),
        &Point3::origin(),
        true,
        &mut timings,
    )?)
}

/// The raw (un-normalised) correspondence matrix, one row `[p (sensor, m); q (partition, m);
/// ‖f_p − f_q‖ / 100]` per correspondence, `params.correspondences` rows.
pub fn correspondences(
    sensor_cloud: &PointCloud,
    target: &PreparedCloud,
    params: &InputParams,
) -> Result<DMatrix<f64>, LearnedError> {
    correspondences_prepared(&prepare_source(sensor_cloud, params)?, target, params)
}

/// A sensor cloud down-sampled, with normals facing the sensor origin and FPFH: what
/// [`correspondences_prepared`] matches and what the optional ICP refinement aligns.
pub fn prepare_source(
    sensor_cloud: &PointCloud,
    params: &InputParams,
) -> Result<PreparedCloud, LearnedError> {
    let mut timings = StageTimings::default();
    Ok(PreparedCloud::prepare(
        sensor_cloud,
        CloudRole::Source,
        &params.pipeline(),
        &Point3::origin(),
        true,
        &mut timings,
    )?)
}

/// [`correspondences`] of an already prepared source.
pub fn correspondences_prepared(
    source: &PreparedCloud,
    target: &PreparedCloud,
    params: &InputParams,
) -> Result<DMatrix<f64>, LearnedError> {
    let (Some(fs), Some(ft)) = (&source.features, &target.features) else {
        return Err(LearnedError::NoCorrespondences);
    };
    let matches = match &target.feature_index {
        Some(index) => match_features_indexed(fs, ft, index, false),
        None => match_features(fs, ft, false),
    };
    if matches.is_empty() || params.correspondences == 0 {
        return Err(LearnedError::NoCorrespondences);
    }
    let k = params.correspondences;
    let mut rows = DMatrix::zeros(k, INPUT_DIM);
    for r in 0..k {
        // Evenly spaced picks over the matches (which come in source order), so the sample
        // covers the whole view and is deterministic.
        let c = matches[(r * matches.len()) / k];
        let p = source.cloud.points()[c.source];
        let q = target.cloud.points()[c.target];
        let d = feature_distance(&fs[c.source], &ft[c.target]);
        let row = [p.x, p.y, p.z, q.x, q.y, q.z, d / 100.0];
        if row.iter().any(|v| !v.is_finite()) {
            return Err(LearnedError::NonFiniteInput { row: r });
        }
        for (j, v) in row.into_iter().enumerate() {
            rows[(r, j)] = v;
        }
    }
    Ok(rows)
}

fn feature_distance(a: &[f32; FPFH_BINS], b: &[f32; FPFH_BINS]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| f64::from(x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Per-column standardisation of the correspondence features, fitted on the training set.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InputNormalizer {
    /// Column means.
    pub mean: [f64; INPUT_DIM],
    /// Column standard deviations (floored at 1e-6).
    pub std: [f64; INPUT_DIM],
}

impl InputNormalizer {
    /// Fits mean and standard deviation over all rows of all matrices.
    pub fn fit<'a>(inputs: impl IntoIterator<Item = &'a DMatrix<f64>>) -> Self {
        let mut sum = [0.0; INPUT_DIM];
        let mut sum_sq = [0.0; INPUT_DIM];
        let mut n = 0usize;
        for m in inputs {
            for row in m.row_iter() {
                for j in 0..INPUT_DIM {
                    sum[j] += row[j];
                    sum_sq[j] += row[j] * row[j];
                }
                n += 1;
            }
        }
        let n = n.max(1) as f64;
        let mean = sum.map(|s| s / n);
        let std = std::array::from_fn(|j| {
            (sum_sq[j] / n - mean[j] * mean[j])
                .max(0.0)
                .sqrt()
                .max(1e-6)
        });
        Self { mean, std }
    }

    /// `(x − mean) / std` per column.
    pub fn apply(&self, raw: &DMatrix<f64>) -> DMatrix<f64> {
        let mut out = raw.clone();
        for mut row in out.row_iter_mut() {
            for j in 0..INPUT_DIM {
                row[j] = (row[j] - self.mean[j]) / self.std[j];
            }
        }
        out
    }
}
