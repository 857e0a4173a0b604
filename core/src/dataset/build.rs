//! Draws one mode's views ([`crate::twin::sample_views`]) and renders each with the synthetic
//! depth sensor; the ground truth is exact (`world_from_partition⁻¹ · world_from_sensor`).

use rayon::prelude::*;

use super::format::{DatasetHeader, ModeDataset, Sample, Split};
use crate::cloud::{SpatialIndex, voxel_downsample};
use crate::task_mode::TaskMode;
use crate::twin::{
    Bvh, DepthCamera, DigitalTwin, TwinError, ViewSamplingParams, ViewSplit, sample_views,
};

/// How a dataset is made.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DatasetParams {
    /// Views: count, spread (paper: 1200 on a 0.2 m sphere), split, seed.
    pub views: ViewSamplingParams,
    /// Every k-th training view goes to the validation slice (k = 10: 10 % of train).
    pub validation_every: usize,
    /// Voxel size the clouds are stored at (m); the demo's perception uses 0.05.
    pub voxel_m: f64,
    /// The depth camera.
    pub camera: DepthCamera,
}

impl Default for DatasetParams {
    fn default() -> Self {
        Self {
            views: ViewSamplingParams::default(),
            validation_every: 10,
            voxel_m: 0.05,
            camera: DepthCamera::default(),
        }
    }
}

/// Builds `mode`'s data from `twin` (`bvh` its ray-casting structure, `twin_index` a dense twin
/// cloud's index for the views' clearance test). Views that see nothing are dropped and counted
/// in no split. Deterministic for the seed; rayon renders the views in parallel.
pub fn build_mode(
    twin: &DigitalTwin,
    bvh: &Bvh,
    twin_index: &SpatialIndex,
    mode: TaskMode,
    params: &DatasetParams,
) -> Result<ModeDataset, TwinError> {
    let bad_voxel = || TwinError::InvalidParameter {
        name: "voxel size",
        value: params.voxel_m,
        reason: "must be a positive number of metres",
    };
    if !(params.voxel_m.is_finite() && params.voxel_m > 0.0) {
        return Err(bad_voxel());
    }
    let partition = twin.partition(mode);
    let set = sample_views(partition, twin_index, &params.views)?;
    let mut train_seen = 0usize;
    let splits: Vec<Split> = set
        .splits
        .iter()
        .map(|s| match s {
            ViewSplit::Test => Split::Test,
            ViewSplit::Train => {
                train_seen += 1;
                if params.validation_every > 0 && train_seen.is_multiple_of(params.validation_every)
                {
                    Split::Validation
                } else {
                    Split::Train
                }
            }
        })
        .collect();
    let world_from_partition = partition.world_from_partition;
    let rendered: Vec<Result<Option<Sample>, TwinError>> = set
        .views
        .par_iter()
        .enumerate()
        .map(|(i, world_from_sensor)| {
            let seed = crate::seed::for_index(params.views.seed, i as u64);
            let cloud = params.camera.capture(bvh, world_from_sensor, seed)?;
            if cloud.is_empty() {
                return Ok(None);
            }
            // The size was checked above: the only error voxel_downsample has.
            let cloud = voxel_downsample(&cloud, params.voxel_m).map_err(|_| bad_voxel())?;
            Ok(Some(Sample {
                split: splits[i],
                partition_from_sensor: world_from_partition.inverse() * world_from_sensor,
                world_from_sensor: *world_from_sensor,
                points_in_sensor: cloud.points().iter().map(|p| p.cast::<f32>()).collect(),
            }))
        })
        .collect();
    let mut samples = Vec::with_capacity(rendered.len());
    for r in rendered {
        if let Some(s) = r? {
            samples.push(s);
        }
    }
    let counts = [Split::Train, Split::Validation, Split::Test]
        .map(|s| samples.iter().filter(|x| x.split == s).count());
    Ok(ModeDataset {
        header: DatasetHeader {
            mode,
            params: *params,
            counts,
        },
        samples,
    })
}
