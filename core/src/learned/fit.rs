//! The whole training procedure of one expert, from a dataset to a calibrated expert: views →
//! correspondences → normalisation and coding → candle training → GP and calibration.

use nalgebra::Isometry3;

use super::examples::{EpochReport, Examples, TrainParams};
use super::expert::TrainingRecord;
use super::expert::{Expert, GpConfig};
use super::input::{InputNormalizer, InputParams};
use super::train::train;
use super::views::{STRESS_SEED, ViewInput, view_inputs};
use super::{LearnedError, OutputCoding};
use crate::dataset::{ModeDataset, Split};
use crate::registration::pipeline::PreparedCloud;
use crate::twin::OodParams;
use crate::uncertainty::LogLinearParams;

/// A mode's training, validation and stress (validation OOD-corrupted) views as examples, with
/// the normaliser and coding they are expressed in: fitted on the training views (`None`) or an
/// existing expert's (`Some`).
struct ModeExamples {
    normalizer: InputNormalizer,
    coding: OutputCoding,
    train: Examples,
    validation: Examples,
    stress: Examples,
}

fn mode_examples(
    data: &ModeDataset,
    target: &PreparedCloud,
    input: &InputParams,
    stress_seed: u64,
    existing: Option<(&InputNormalizer, &OutputCoding)>,
) -> Result<ModeExamples, LearnedError> {
    let views = view_inputs(
        data,
        target,
        input,
        &[Split::Train, Split::Validation],
        None,
    );
    let usable = |s: Split| views.iter().filter(move |v| v.split == s && v.raw.is_ok());
    let train_raw: Vec<&ViewInput> = usable(Split::Train).collect();
    let val_raw: Vec<&ViewInput> = usable(Split::Validation).collect();
    if train_raw.is_empty() || val_raw.is_empty() {
        return Err(LearnedError::Calibration(format!(
            "{}: {} training and {} validation views have correspondences; both must be non-zero",
            data.header.mode,
            train_raw.len(),
            val_raw.len()
        )));
    }
    let (normalizer, coding) = if let Some((n, c)) = existing {
        (n.clone(), c.clone())
    } else {
        let normalizer = InputNormalizer::fit(train_raw.iter().filter_map(|v| v.raw.as_ref().ok()));
        let truths: Vec<Isometry3<f64>> = train_raw.iter().map(|v| v.truth).collect();
        let coding = OutputCoding::fit(&truths).ok_or(LearnedError::NoCorrespondences)?;
        (normalizer, coding)
    };
    let examples = |vs: &[&ViewInput]| as_examples(vs, &normalizer, &coding);
    let train = examples(&train_raw);
    let validation = examples(&val_raw);
    let stress_views = view_inputs(
        data,
        target,
        input,
        &[Split::Validation],
        Some((&OodParams::default(), stress_seed)),
    );
    let stress_raw: Vec<&ViewInput> = stress_views.iter().filter(|v| v.raw.is_ok()).collect();
    let stress = examples(&stress_raw);
    Ok(ModeExamples {
        normalizer,
        coding,
        train,
        validation,
        stress,
    })
}

/// The views with correspondences as examples in `normalizer`'s inputs and `coding`'s targets
/// (a view without is left out of both, so inputs and targets stay paired).
fn as_examples(
    views: &[&ViewInput],
    normalizer: &InputNormalizer,
    coding: &OutputCoding,
) -> Examples {
    let (inputs, targets) = views
        .iter()
        .filter_map(|v| {
            Some((
                normalizer.apply(v.raw.as_ref().ok()?),
                coding.encode(&v.truth),
            ))
        })
        .unzip();
    Examples { inputs, targets }
}

/// Refuses a dataset of another mode than `expert`'s (`doing`: what would have been done).
fn same_mode(expert: &Expert, data: &ModeDataset, doing: &str) -> Result<(), LearnedError> {
    if data.header.mode == expert.mode {
        return Ok(());
    }
    Err(LearnedError::Calibration(format!(
        "the {} expert cannot be {doing} on a {} dataset",
        expert.mode, data.header.mode
    )))
}

/// Trains and calibrates the expert of `data`'s mode; `target` is that mode's prepared partition
/// (at `input.voxel_m`). Views without correspondences are left out of training and counted in
/// the record's view counts as absent.
pub fn fit_expert(
    data: &ModeDataset,
    target: &PreparedCloud,
    input: InputParams,
    params: &TrainParams,
    gp: GpConfig,
    command: String,
    on_epoch: &mut dyn FnMut(EpochReport),
) -> Result<Expert, LearnedError> {
    let ex = mode_examples(data, target, &input, STRESS_SEED ^ params.seed, None)?;
    let mut last = None;
    let net = train(&ex.train, &ex.validation, params, &mut |r| {
        last = Some(r);
        on_epoch(r);
    })
    .map_err(|e| LearnedError::Calibration(format!("training: {e}")))?;
    let record = TrainingRecord {
        params: *params,
        command,
        train_views: ex.train.inputs.len(),
        validation_views: ex.validation.inputs.len(),
        final_train_loss: last.map_or(f64::NAN, |r| r.train_loss),
        final_validation_loss: last.map_or(f64::NAN, |r| r.validation_loss),
    };
    Expert::fit(
        data.header.mode,
        input,
        ex.normalizer,
        ex.coding,
        net,
        gp,
        &ex.train,
        &ex.validation,
        &ex.stress,
        record,
    )
}

/// Keeps `expert`'s network, normaliser and coding and fits its GP and calibration again with
/// `gp` on `data` (the dataset it was trained on): what changing the GP alone costs, without
/// the network's training. The record keeps the network's provenance, with `command` appended.
/// β and the ICP combination are not carried over (`spirit calibrate` sets them again).
pub fn refit_gp(
    expert: &Expert,
    data: &ModeDataset,
    target: &PreparedCloud,
    gp: GpConfig,
    command: &str,
) -> Result<Expert, LearnedError> {
    same_mode(expert, data, "refitted")?;
    let ex = mode_examples(
        data,
        target,
        &expert.input,
        STRESS_SEED ^ expert.training.params.seed,
        Some((&expert.normalizer, &expert.coding)),
    )?;
    let mut record = expert.training.clone();
    record.command = format!("{}; GP refitted: {command}", record.command);
    Expert::fit(
        data.header.mode,
        expert.input,
        ex.normalizer,
        ex.coding,
        expert.net.clone(),
        gp,
        &ex.train,
        &ex.validation,
        &ex.stress,
        record,
    )
}

/// Calibrates `expert`'s noise on every view of `data` (all splits: a dataset of its own, from
/// a seed the expert was not trained on), with the GP's log-linear noise
/// ([`Expert::calibrate`]). Returns how many views had correspondences and were used. β and
/// the ICP combination are cleared (`spirit calibrate` sets them again).
pub fn calibrate_on_dataset(
    expert: &mut Expert,
    data: &ModeDataset,
    target: &PreparedCloud,
    params: &LogLinearParams,
) -> Result<usize, LearnedError> {
    same_mode(expert, data, "calibrated")?;
    let views = view_inputs(
        data,
        target,
        &expert.input,
        &[Split::Train, Split::Validation, Split::Test],
        None,
    );
    let all: Vec<&ViewInput> = views.iter().collect();
    let examples = as_examples(&all, &expert.normalizer, &expert.coding);
    expert.calibrate(&examples, Some(params))?;
    Ok(examples.inputs.len())
}
