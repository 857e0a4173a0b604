//! Reading experts from a model folder.

use std::path::Path;

use anyhow::Context as _;
use spirit_core::learned::{Expert, Mixture, model_file};
use spirit_core::twin::TaskMode;
use spirit_core::twin::{Bvh, DigitalTwin};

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

/// The mixture of the four experts in `dir` (the learned perception) and their β, which the
/// authority must use with it (the classical β belong to another Σ). Every expert must have been
/// calibrated (`spirit calibrate --models DIR --data …`).
pub fn load_mixture(
    dir: &Path,
    twin: &DigitalTwin,
    bvh: &Bvh,
) -> anyhow::Result<(Mixture, [f64; 4])> {
    let experts: Vec<Expert> = TaskMode::ALL
        .iter()
        .map(|&m| read_expert(dir, m))
        .collect::<anyhow::Result<_>>()?;
    let beta = learned_beta(&experts, dir)?;
    let mixture = Mixture::new(experts, twin, bvh)
        .with_context(|| format!("assembling the experts of {}", dir.display()))?;
    Ok((mixture, beta))
}

/// β per mode from the experts in `dir` (for an authority node that runs without them).
pub fn load_learned_beta(dir: &Path) -> anyhow::Result<[f64; 4]> {
    let experts: Vec<Expert> = TaskMode::ALL
        .iter()
        .map(|&m| read_expert(dir, m))
        .collect::<anyhow::Result<_>>()?;
    learned_beta(&experts, dir)
}

fn learned_beta(experts: &[Expert], dir: &Path) -> anyhow::Result<[f64; 4]> {
    let mut beta = [0.0; 4];
    for e in experts {
        beta[e.mode.index()] = e.beta.filter(|b| b.is_finite() && *b > 0.0).ok_or_else(|| {
            anyhow::anyhow!(
                "the {} expert in {} has no β: run `spirit calibrate --models {} --data DATASET`",
                e.mode,
                dir.display(),
                dir.display()
            )
        })?;
    }
    Ok(beta)
}
