//! Reading experts from a model folder.

use std::path::Path;

use anyhow::Context as _;
use spirit_core::learned::{Expert, model_file};
use spirit_core::twin::TaskMode;

/// `<dir>/<mode>.safetensors`, decoded and checked to be `mode`'s expert.
pub fn read_expert(dir: &Path, mode: TaskMode) -> anyhow::Result<Expert> {
    let path = dir.join(format!("{mode}.safetensors"));
    let bytes = std::fs::read(&path)
        .with_context(|| format!("reading the {mode} expert {}", path.display()))?;
    let expert =
        model_file::decode(&bytes).with_context(|| format!("decoding {}", path.display()))?;
    anyhow::ensure!(
        expert.mode == mode,
        "{} holds the {} expert, expected {mode}",
        path.display(),
        expert.mode
    );
    Ok(expert)
}
