//! A folder of experts (`<mode>.safetensors`, as `spirit train` writes them): the module's one
//! file-touching part, so the CLI and the console load the learned perception the same way.

use std::path::{Path, PathBuf};

use super::Expert;
use super::mixture::{Mixture, MixtureError};
use super::model_file::{self, ModelFileError};
use crate::task_mode::TaskMode;
use crate::twin::{Bvh, DigitalTwin};

/// Why a model folder could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelDirError {
    /// The file could not be read.
    #[error("reading the {mode} expert {}: {cause}", path.display())]
    Io {
        /// Mode.
        mode: TaskMode,
        /// File.
        path: PathBuf,
        /// Cause.
        cause: std::io::Error,
    },
    /// The file is not a usable expert.
    #[error("decoding {}: {cause}", path.display())]
    Decode {
        /// File.
        path: PathBuf,
        /// Cause.
        cause: ModelFileError,
    },
    /// The file holds another mode's expert.
    #[error("{} holds the {found} expert, expected {expected}", path.display())]
    WrongMode {
        /// File.
        path: PathBuf,
        /// Its mode.
        found: TaskMode,
        /// The mode of its name.
        expected: TaskMode,
    },
    /// An expert has no β (for the Σ asked for).
    #[error("the {mode} expert in {} has {what}: run `spirit calibrate --models {} --data DATASET`", dir.display(), dir.display())]
    NoBeta {
        /// Mode.
        mode: TaskMode,
        /// Which β is missing.
        what: &'static str,
        /// Folder.
        dir: PathBuf,
    },
    /// The mixture could not be assembled.
    #[error("assembling the experts of {}: {cause}", dir.display())]
    Mixture {
        /// Folder.
        dir: PathBuf,
        /// Cause.
        cause: MixtureError,
    },
}

/// `<dir>/<mode>.safetensors`, decoded and checked to be `mode`'s expert.
pub fn read_expert(dir: &Path, mode: TaskMode) -> Result<Expert, ModelDirError> {
    let path = dir.join(format!("{mode}.safetensors"));
    let bytes = std::fs::read(&path).map_err(|source| ModelDirError::Io {
        mode,
        path: path.clone(),
        cause: source,
    })?;
    let expert = model_file::decode(&bytes).map_err(|source| ModelDirError::Decode {
        path: path.clone(),
        cause: source,
    })?;
    if expert.mode != mode {
        return Err(ModelDirError::WrongMode {
            path,
            found: expert.mode,
            expected: mode,
        });
    }
    Ok(expert)
}

/// β per mode from the four experts in `dir` (each must be calibrated): the GP's, or with
/// `icp_refine` the ICP-refined estimate's.
pub fn read_betas(dir: &Path, icp_refine: bool) -> Result<[f64; 4], ModelDirError> {
    let experts = read_all(dir)?;
    betas(&experts, dir, icp_refine)
}

fn read_all(dir: &Path) -> Result<Vec<Expert>, ModelDirError> {
    TaskMode::ALL.iter().map(|&m| read_expert(dir, m)).collect()
}

fn betas(experts: &[Expert], dir: &Path, icp_refine: bool) -> Result<[f64; 4], ModelDirError> {
    let mut beta = [0.0; 4];
    for e in experts {
        beta[e.mode.index()] = e
            .beta_for(icp_refine)
            .filter(|b| b.is_finite() && *b > 0.0)
            .ok_or_else(|| ModelDirError::NoBeta {
                mode: e.mode,
                dir: dir.to_path_buf(),
                what: if icp_refine {
                    "no β for its ICP-refined estimate"
                } else {
                    "no β"
                },
            })?;
    }
    Ok(beta)
}

/// The mixture of the four experts in `dir` (the learned perception), with the optional ICP
/// refinement, and the β the authority must use with it: the classical β, and the GP's β for the
/// refined estimate, belong to another Σ.
pub fn read_mixture(
    dir: &Path,
    twin: &DigitalTwin,
    bvh: &Bvh,
    icp_refine: bool,
) -> Result<(Mixture, [f64; 4]), ModelDirError> {
    let experts = read_all(dir)?;
    let beta = betas(&experts, dir, icp_refine)?;
    let mixture = Mixture::new(experts, twin, bvh)
        .and_then(|m| m.with_icp_refinement(icp_refine))
        .map_err(|source| ModelDirError::Mixture {
            dir: dir.to_path_buf(),
            cause: source,
        })?;
    Ok((mixture, beta))
}
