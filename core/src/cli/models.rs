//! Reading experts from a model folder (the library's `learned::model_dir`, with anyhow errors).

use std::path::Path;

use spirit_core::learned::{Expert, Mixture, model_dir};
use spirit_core::twin::{Bvh, DigitalTwin, TaskMode};

/// `<dir>/<mode>.safetensors`, decoded and checked to be `mode`'s expert.
pub fn read_expert(dir: &Path, mode: TaskMode) -> anyhow::Result<Expert> {
    Ok(model_dir::read_expert(dir, mode)?)
}

/// The four experts' mixture (optionally refining by ICP) and the β of the Σ it reports.
pub fn load_mixture(
    dir: &Path,
    twin: &DigitalTwin,
    bvh: &Bvh,
    icp_refine: bool,
) -> anyhow::Result<(Mixture, [f64; 4])> {
    Ok(model_dir::read_mixture(dir, twin, bvh, icp_refine)?)
}

/// β per mode from the experts in `dir` (for an authority node that runs without them).
pub fn load_learned_beta(dir: &Path, icp_refine: bool) -> anyhow::Result<[f64; 4]> {
    Ok(model_dir::read_betas(dir, icp_refine)?)
}
