//! β per mode for the learned estimate (DESIGN §3.3, paper eq. 4): the upper bound — or a stated
//! quantile — of tr Σ on the nominal validation views, with the false-teleoperation rate it
//! implies on the ID test views and the detection rate on the same views OOD-corrupted.

use super::LearnedError;
use super::expert::{Expert, UncertaintyKind};
use super::fit::view_inputs;
use crate::dataset::{ModeDataset, Split};
use crate::registration::pipeline::PreparedCloud;
use crate::task_mode::TaskMode;
use crate::twin::OodParams;

/// How β is set.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BetaParams {
    /// Quantile of the validation tr Σ (1.0: the largest, the paper's upper bound).
    pub quantile: f64,
    /// β = margin × that quantile.
    pub margin: f64,
    /// The corruption of the OOD check.
    pub ood: OodParams,
    /// Its seed.
    pub seed: u64,
}

impl Default for BetaParams {
    fn default() -> Self {
        Self {
            quantile: 1.0,
            margin: 1.0,
            ood: OodParams::default(),
            seed: 0,
        }
    }
}

/// β of one mode and what it implies.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LearnedBeta {
    /// Mode.
    pub mode: TaskMode,
    /// The threshold on tr Σ (m² + rad²).
    pub beta: f64,
    /// Validation views that defined it.
    pub validation_views: usize,
    /// ID test views.
    pub test_views: usize,
    /// Fraction of ID test views with tr Σ > β or no estimate (guidance off without need).
    pub false_teleop_rate: f64,
    /// Fraction of OOD test views with tr Σ > β or no estimate (failure detected).
    pub ood_detection_rate: f64,
}

fn traces(
    expert: &Expert,
    data: &ModeDataset,
    target: &PreparedCloud,
    split: Split,
    ood: Option<(&OodParams, u64)>,
) -> Vec<f64> {
    view_inputs(data, target, &expert.input, &[split], ood)
        .into_iter()
        .map(|v| {
            // No estimate is the same as an infinite uncertainty for the authority rule.
            v.raw
                .ok()
                .and_then(|raw| expert.predict(&raw).ok())
                .map_or(f64::INFINITY, |p| {
                    expert.covariance(&p, UncertaintyKind::Gp).trace()
                })
        })
        .collect()
}

/// Sets β for `expert` from `data`'s validation views and scores it on the test views.
pub fn calibrate_expert(
    expert: &Expert,
    data: &ModeDataset,
    target: &PreparedCloud,
    params: &BetaParams,
) -> Result<LearnedBeta, LearnedError> {
    let valid = params.quantile > 0.0
        && params.quantile <= 1.0
        && params.margin.is_finite()
        && params.margin > 0.0;
    if !valid {
        return Err(LearnedError::Calibration(format!(
            "quantile must be in (0, 1] and margin positive, got {} and {}",
            params.quantile, params.margin
        )));
    }
    let mut val: Vec<f64> = traces(expert, data, target, Split::Validation, None)
        .into_iter()
        .filter(|t| t.is_finite())
        .collect();
    if val.is_empty() {
        return Err(LearnedError::Calibration(format!(
            "{}: no validation view gave an estimate",
            data.header.mode
        )));
    }
    val.sort_by(f64::total_cmp);
    let rank = ((params.quantile * val.len() as f64).ceil() as usize).clamp(1, val.len());
    let beta = params.margin * val[rank - 1];
    let rate = |t: &[f64]| {
        if t.is_empty() {
            f64::NAN
        } else {
            t.iter().filter(|&&x| x > beta).count() as f64 / t.len() as f64
        }
    };
    let id = traces(expert, data, target, Split::Test, None);
    let ood = traces(
        expert,
        data,
        target,
        Split::Test,
        Some((&params.ood, params.seed)),
    );
    Ok(LearnedBeta {
        mode: data.header.mode,
        beta,
        validation_views: val.len(),
        test_views: id.len(),
        false_teleop_rate: rate(&id),
        ood_detection_rate: rate(&ood),
    })
}
