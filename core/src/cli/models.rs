//! Reading experts from a model folder (the library's `learned::model_dir`, with anyhow errors).

use std::path::Path;

use spirit_core::learned::{Expert, model_dir};
use spirit_core::twin::TaskMode;

/// `<dir>/<mode>.safetensors`, decoded and checked to be `mode`'s expert.
pub fn read_expert(dir: &Path, mode: TaskMode) -> anyhow::Result<Expert> {
    Ok(model_dir::read_expert(dir, mode)?)
}
