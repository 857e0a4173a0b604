//! Viewpoint sampling per task mode (paper §V-A and appendix "Data collection").

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::{Partition, TaskMode, TwinError};
use crate::cloud::SpatialIndex;
use crate::lie::so3_exp;

/// The camera pose at `eye` looking at `target`, optical convention (z forward, x right,
/// y down), with world z as "up". Returns `None` if `eye == target` or the view is vertical.
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>) -> Option<Isometry3<f64>> {
    let z = (target - eye).try_normalize(1e-9)?;
    let x = z.cross(&Vector3::z()).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Some(Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    ))
}

/// How views are drawn around a mode's key view.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewSamplingParams {
    /// Views per mode (paper: 1200).
    pub count: usize,
    /// Standard deviation of the camera position around the key eye, per axis (m). The paper's
    /// "sphere with a variance of 0.2 m" is read as a 0.2 m isotropic spread.
    pub position_std_m: f64,
    /// Uniform orientation jitter per axis after looking at the target (rad; appendix: ±0.1).
    pub rotation_jitter_rad: f64,
    /// Views closer than this to any twin surface are redrawn (appendix: 0.7 m).
    pub min_clearance_m: f64,
    /// Fraction of views for training (paper: 0.8); the rest is the test split.
    pub train_fraction: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for ViewSamplingParams {
    fn default() -> Self {
        Self {
            count: 1200,
            position_std_m: 0.2,
            rotation_jitter_rad: 0.1,
            min_clearance_m: 0.7,
            train_fraction: 0.8,
            seed: 0,
        }
    }
}

/// Which split a view belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ViewSplit {
    /// Training views.
    Train,
    /// Held-out test views.
    Test,
}

/// The sampled views of one mode.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSet {
    /// The mode.
    pub mode: TaskMode,
    /// Camera poses, `world_from_sensor`.
    pub views: Vec<Isometry3<f64>>,
    /// Split of each view.
    pub splits: Vec<ViewSplit>,
}

impl ViewSet {
    /// Indices of the views in `split`.
    pub fn indices(&self, split: ViewSplit) -> Vec<usize> {
        (0..self.views.len())
            .filter(|&i| self.splits[i] == split)
            .collect()
    }
}

/// Draws `params.count` views of `partition`: eye = key eye + N(0, σ²I), looking at the key
/// target, then rotated by exp(δ^) with δ uniform in ±jitter; views within `min_clearance_m` of
/// the twin (`twin_index`, a dense twin cloud) are redrawn. A seeded shuffle assigns the split.
pub fn sample_views(
    partition: &Partition,
    twin_index: &SpatialIndex,
    params: &ViewSamplingParams,
) -> Result<ViewSet, TwinError> {
    if !(params.position_std_m >= 0.0 && params.position_std_m.is_finite()) {
        return Err(TwinError::InvalidParameter {
            name: "position std",
            value: params.position_std_m,
            reason: "must be ≥ 0",
        });
    }
    if !(0.0..=1.0).contains(&params.train_fraction) {
        return Err(TwinError::InvalidParameter {
            name: "train fraction",
            value: params.train_fraction,
            reason: "must lie in [0, 1]",
        });
    }
    let mode_seed =
        params.seed ^ (partition.mode.index() as u64 + 1).wrapping_mul(0xD1B5_4A32_D192_ED03);
    let mut rng = ChaCha8Rng::seed_from_u64(mode_seed);
    let offset = Normal::new(0.0, params.position_std_m.max(f64::MIN_POSITIVE)).map_err(|_| {
        TwinError::InvalidParameter {
            name: "position std",
            value: params.position_std_m,
            reason: "must be ≥ 0",
        }
    })?;
    let mut views = Vec::with_capacity(params.count);
    let mut attempts = 0usize;
    while views.len() < params.count {
        attempts += 1;
        if attempts > params.count * 100 + 1000 {
            return Err(TwinError::InvalidParameter {
                name: "min clearance",
                value: params.min_clearance_m,
                reason: "almost no view around the key view keeps that clearance",
            });
        }
        let jitter = Vector3::new(
            offset.sample(&mut rng),
            offset.sample(&mut rng),
            offset.sample(&mut rng),
        );
        let eye = partition.key_eye + jitter;
        if twin_index
            .nearest(&eye)
            .is_some_and(|n| n.distance_sq < params.min_clearance_m * params.min_clearance_m)
        {
            continue;
        }
        let Some(base) = look_at(&eye, &partition.key_target) else {
            continue;
        };
        let j = params.rotation_jitter_rad;
        let delta = Vector3::new(
            rng.random_range(-j..=j),
            rng.random_range(-j..=j),
            rng.random_range(-j..=j),
        );
        let rotation = UnitQuaternion::from_rotation_matrix(&so3_exp(&delta)) * base.rotation;
        views.push(Isometry3::from_parts(base.translation, rotation));
    }
    let n_train = (params.train_fraction * params.count as f64).round() as usize;
    let mut order: Vec<usize> = (0..params.count).collect();
    order.shuffle(&mut rng);
    let mut splits = vec![ViewSplit::Test; params.count];
    for &i in &order[..n_train] {
        splits[i] = ViewSplit::Train;
    }
    Ok(ViewSet {
        mode: partition.mode,
        views,
        splits,
    })
}
