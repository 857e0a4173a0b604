//! [`calibrate_beta`]: β per mode from nominal validation views (DESIGN §3.3: "the upper bound of
//! the metric, or a stated quantile").

use crate::authority::UncertaintyMetric;
use crate::cloud::SpatialIndex;
use crate::eval::registration::TWIN_DENSITY_PER_M2;
use crate::lie::{rotation_angle_between, translation_between};
use crate::task_mode::TaskMode;
use crate::twin::{
    Bvh, DepthCamera, DigitalTwin, TwinError, ViewSamplingParams, ViewSplit, sample_views,
};

use super::run::Quantiles;
use crate::perception::PoseEstimator;

/// How β is derived.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CalibrationParams {
    /// Validation views per mode (taken from the training split of the paper's view sampling).
    pub views_per_mode: usize,
    /// β = `margin` × the largest metric over the *correct* validation estimates.
    pub margin: f64,
    /// An estimate is correct within this rotation (deg) …
    pub max_rotation_deg: f64,
    /// … and translation (m).
    pub max_translation_m: f64,
    /// The metric.
    pub metric: UncertaintyMetric,
    /// View sampling seed.
    pub seed: u64,
}

impl Default for CalibrationParams {
    fn default() -> Self {
        Self {
            views_per_mode: 40,
            margin: 1.5,
            max_rotation_deg: 5.0,
            max_translation_m: 0.1,
            metric: UncertaintyMetric::Trace,
            seed: 7,
        }
    }
}

/// β of one mode and the sample it came from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ModeCalibration {
    /// Mode.
    pub mode: TaskMode,
    /// The threshold.
    pub beta: f64,
    /// Views used.
    pub views: usize,
    /// Of which the estimate was correct (these define β).
    pub correct: usize,
    /// The metric over correct estimates: p50, p99, max.
    pub metric_p50: f64,
    /// 99th percentile.
    pub metric_p99: f64,
    /// Largest.
    pub metric_max: f64,
}

/// The calibration file (`assets/authority/beta.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BetaCalibration {
    /// Format version (1).
    pub version: u32,
    /// Estimator label the β belong to.
    pub method: String,
    /// Settings used.
    pub params: CalibrationParams,
    /// Per mode, in [`TaskMode::ALL`] order.
    pub modes: Vec<ModeCalibration>,
}

impl BetaCalibration {
    /// β per mode in [`TaskMode::ALL`] order, checked (four positive finite values).
    pub fn betas(&self) -> Result<[f64; 4], String> {
        if self.version != 1 {
            return Err(format!(
                "beta calibration version {} (expected 1)",
                self.version
            ));
        }
        let mut out = [0.0; 4];
        for m in TaskMode::ALL {
            let c = self
                .modes
                .iter()
                .find(|c| c.mode == m)
                .ok_or_else(|| format!("beta calibration has no entry for {m}"))?;
            if !(c.beta.is_finite() && c.beta > 0.0) {
                return Err(format!("beta for {m} is {}, not a positive number", c.beta));
            }
            out[m.index()] = c.beta;
        }
        Ok(out)
    }
}

/// Renders validation views of every mode, runs `estimator` and sets β per mode.
pub fn calibrate_beta(
    twin: &DigitalTwin,
    bvh: &Bvh,
    camera: &DepthCamera,
    estimator: &mut dyn PoseEstimator,
    params: &CalibrationParams,
) -> Result<BetaCalibration, TwinError> {
    let dense = twin.sample_cloud(TWIN_DENSITY_PER_M2, 1);
    let index = SpatialIndex::build(dense.points());
    let view_params = ViewSamplingParams {
        seed: params.seed,
        ..ViewSamplingParams::default()
    };
    let mut modes = Vec::new();
    for mode in TaskMode::ALL {
        let partition = twin.partition(mode);
        let set = sample_views(partition, &index, &view_params)?;
        let mut metrics = Vec::new();
        let mut used = 0;
        for (k, &i) in set
            .indices(ViewSplit::Train)
            .iter()
            .take(params.views_per_mode)
            .enumerate()
        {
            used += 1;
            let world_from_sensor = set.views[i];
            let cloud = camera.capture(bvh, &world_from_sensor, params.seed ^ (k as u64 + 1))?;
            let truth = partition.world_from_partition.inverse() * world_from_sensor;
            if let Ok(e) = estimator.estimate(mode, &cloud) {
                let correct = rotation_angle_between(&e.partition_from_sensor, &truth).to_degrees()
                    < params.max_rotation_deg
                    && translation_between(&e.partition_from_sensor, &truth)
                        < params.max_translation_m;
                if correct {
                    metrics.push(params.metric.of(&e.covariance));
                }
            }
        }
        let q = Quantiles::of_unsorted(metrics.clone());
        modes.push(ModeCalibration {
            mode,
            beta: q.max * params.margin,
            views: used,
            correct: metrics.len(),
            metric_p50: q.p50,
            metric_p99: q.p99,
            metric_max: q.max,
        });
    }
    Ok(BetaCalibration {
        version: 1,
        method: estimator.method().to_string(),
        params: *params,
        modes,
    })
}
