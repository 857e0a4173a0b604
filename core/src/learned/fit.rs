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
    let views = view_inputs(
        data,
        target,
        &input,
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
    let normalizer = InputNormalizer::fit(train_raw.iter().filter_map(|v| v.raw.as_ref().ok()));
    let truths: Vec<Isometry3<f64>> = train_raw.iter().map(|v| v.truth).collect();
    let coding = OutputCoding::fit(&truths).ok_or(LearnedError::NoCorrespondences)?;
    let examples = |vs: &[&ViewInput]| Examples {
        inputs: vs
            .iter()
            .filter_map(|v| v.raw.as_ref().ok().map(|m| normalizer.apply(m)))
            .collect(),
        targets: vs.iter().map(|v| coding.encode(&v.truth)).collect(),
    };
    let train_set = examples(&train_raw);
    let val_set = examples(&val_raw);
    let stress_views = view_inputs(
        data,
        target,
        &input,
        &[Split::Validation],
        Some((&OodParams::default(), STRESS_SEED ^ params.seed)),
    );
    let stress_raw: Vec<&ViewInput> = stress_views.iter().filter(|v| v.raw.is_ok()).collect();
    let stress_set = examples(&stress_raw);
    let mut last = None;
    let net = train(&train_set, &val_set, params, &mut |r| {
        last = Some(r);
        on_epoch(r);
    })
    .map_err(|e| LearnedError::Calibration(format!("training: {e}")))?;
    let record = TrainingRecord {
        params: *params,
        command,
        train_views: train_set.inputs.len(),
        validation_views: val_set.inputs.len(),
        final_train_loss: last.map_or(f64::NAN, |r| r.train_loss),
        final_validation_loss: last.map_or(f64::NAN, |r| r.validation_loss),
    };
    Expert::fit(
        data.header.mode,
        input,
        normalizer,
        coding,
        net,
        gp,
        &train_set,
        &val_set,
        &stress_set,
        record,
    )
}
