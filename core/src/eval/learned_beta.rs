//! β per mode for the learned estimate (DESIGN §3.3, paper eq. 4): the upper bound — or a stated
//! quantile — of tr Σ on the nominal validation views, with the false-teleoperation rate it
//! implies on the ID test views and the detection rate on the same views OOD-corrupted; and the
//! same for the ICP-refined estimate, whose Σ weights are fitted first ([`calibrate_icp`]).

use rayon::prelude::*;

use crate::dataset::{ModeDataset, Split};
use crate::learned::LearnedError;
use crate::learned::expert::{Expert, UncertaintyKind};
use crate::learned::input::{correspondences_prepared, prepare_source};
use crate::learned::refinement::{IcpCombination, RefinedSample, fit_combination, refine_with_icp};
use crate::learned::views::{STRESS_SEED, sample_cloud, view_inputs};
use crate::lie::pose_error;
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
    check_params(params)?;
    let val = traces(expert, data, target, Split::Validation, None);
    let id = traces(expert, data, target, Split::Test, None);
    let ood = traces(
        expert,
        data,
        target,
        Split::Test,
        Some((&params.ood, params.seed)),
    );
    beta_from_traces(data.header.mode, val, &id, &ood, params)
}

/// The refined estimate of every view of `split`: error, Σ_GP of the regressed pose, Σ_ICP; `None`
/// where a stage failed (no estimate).
fn refined_samples(
    expert: &Expert,
    data: &ModeDataset,
    target: &PreparedCloud,
    split: Split,
    ood: Option<(&OodParams, u64)>,
) -> Vec<Option<RefinedSample>> {
    (0..data.samples.len())
        .into_par_iter()
        .filter(|&i| data.samples[i].split == split)
        .map(|i| {
            let source = prepare_source(&sample_cloud(data, i, ood), &expert.input).ok()?;
            let raw = correspondences_prepared(&source, target, &expert.input).ok()?;
            let p = expert.predict(&raw).ok()?;
            let gp = expert.covariance(&p, UncertaintyKind::Gp);
            let (pose, icp) =
                refine_with_icp(&source, target, &expert.input, &p.partition_from_sensor).ok()?;
            Some((
                pose_error(&pose, &data.samples[i].partition_from_sensor),
                gp,
                icp,
            ))
        })
        .collect()
}

/// Calibrates the ICP-refined estimate of `expert` ([`crate::learned::refinement`]): (a, b) by NLL on the
/// validation views clean and corrupted with the training's stress seed, then β as
/// [`calibrate_expert`] does, on the refined Σ.
pub fn calibrate_icp(
    expert: &Expert,
    data: &ModeDataset,
    target: &PreparedCloud,
    params: &BetaParams,
) -> Result<(IcpCombination, LearnedBeta), LearnedError> {
    check_params(params)?;
    let mode = data.header.mode;
    let clean = refined_samples(expert, data, target, Split::Validation, None);
    let stress = refined_samples(
        expert,
        data,
        target,
        Split::Validation,
        Some((&params.ood, STRESS_SEED)),
    );
    let fit: Vec<RefinedSample> = clean.iter().chain(&stress).flatten().copied().collect();
    let [gp_scale, icp_scale] = fit_combination(&fit).ok_or_else(|| {
        LearnedError::Calibration(format!(
            "{mode}: no validation view gave a refined estimate to fit its Σ on"
        ))
    })?;
    let mut combination = IcpCombination {
        gp_scale,
        icp_scale,
        beta: f64::NAN,
    };
    let trace = |samples: Vec<Option<RefinedSample>>| -> Vec<f64> {
        samples
            .into_iter()
            .map(|s| {
                s.map_or(f64::INFINITY, |(_, gp, icp)| {
                    combination.covariance(&gp, &icp).trace()
                })
            })
            .collect()
    };
    let val = trace(clean);
    let id = trace(refined_samples(expert, data, target, Split::Test, None));
    let ood = trace(refined_samples(
        expert,
        data,
        target,
        Split::Test,
        Some((&params.ood, params.seed)),
    ));
    let beta = beta_from_traces(mode, val, &id, &ood, params)?;
    combination.beta = beta.beta;
    Ok((combination, beta))
}

fn check_params(params: &BetaParams) -> Result<(), LearnedError> {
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
    Ok(())
}

/// β = margin × the quantile of the finite validation traces, and its rates on the test traces
/// (infinite: no estimate).
fn beta_from_traces(
    mode: TaskMode,
    validation: Vec<f64>,
    id: &[f64],
    ood: &[f64],
    params: &BetaParams,
) -> Result<LearnedBeta, LearnedError> {
    let mut val: Vec<f64> = validation.into_iter().filter(|t| t.is_finite()).collect();
    if val.is_empty() {
        return Err(LearnedError::Calibration(format!(
            "{mode}: no validation view gave an estimate"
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
    Ok(LearnedBeta {
        mode,
        beta,
        validation_views: val.len(),
        test_views: id.len(),
        false_teleop_rate: rate(id),
        ood_detection_rate: rate(ood),
    })
}
