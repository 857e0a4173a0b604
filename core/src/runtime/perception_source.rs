//! [`PerceptionSource`]: which estimator perception runs and which β the authority compares
//! its Σ with — the one flag group (`--beta`, `--models`, `--icp-refine`) of `spirit demo`, the
//! node processes and the console's embedded demo, and the one loader behind all of them.

use std::path::{Path, PathBuf};

use super::DemoSetup;
use crate::eval::BetaCalibration;
use crate::learned::model_dir::{self, ModelDirError};
use crate::perception::PoseEstimator;
use crate::twin::DigitalTwin;

/// The β calibration the classical perception ships with.
pub const DEFAULT_BETA_PATH: &str = "assets/authority/beta.json";

/// Where perception's estimator and the authority's β come from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct PerceptionSource {
    /// β calibration of the classical perception (partitioned RANSAC+ICP), from `spirit
    /// calibrate`.
    #[cfg_attr(
        feature = "clap",
        arg(long, value_name = "FILE", default_value = DEFAULT_BETA_PATH)
    )]
    pub beta: PathBuf,
    /// Learned perception: the experts in this folder (`assets/models`) with their GP Σ and
    /// their own β (then `--beta` is not used) instead of partitioned RANSAC+ICP.
    #[cfg_attr(feature = "clap", arg(long, value_name = "DIR"))]
    pub models: Option<PathBuf>,
    /// With `--models`: refine the regressed pose by point-to-plane ICP against the partition
    /// (paper §IV-A, "optionally"); Σ becomes a Σ_GP + b Σ_ICP with its own β, both calibrated
    /// by `spirit calibrate --models`. Give it to perception and authority alike.
    #[cfg_attr(feature = "clap", arg(long, requires = "models"))]
    pub icp_refine: bool,
}

impl Default for PerceptionSource {
    fn default() -> Self {
        Self {
            beta: PathBuf::from(DEFAULT_BETA_PATH),
            models: None,
            icp_refine: false,
        }
    }
}

/// Why the perception's files cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionSourceError {
    /// The β calibration file is missing or malformed.
    #[error("β calibration {}: {why}", path.display())]
    Beta {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// The experts' folder cannot be read or assembled.
    #[error("{0}")]
    Models(ModelDirError),
    /// The twin or the control set-up refused.
    #[error("setting up the system: {0}")]
    Setup(String),
}

impl From<ModelDirError> for PerceptionSourceError {
    fn from(e: ModelDirError) -> Self {
        Self::Models(e)
    }
}

/// β per mode from a calibration file (`assets/authority/beta.json`).
pub fn load_beta(path: &Path) -> Result<[f64; 4], PerceptionSourceError> {
    let beta_err = |why: String| PerceptionSourceError::Beta {
        path: path.to_path_buf(),
        why,
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| beta_err(format!("{e} (make it with `spirit calibrate`)")))?;
    let cal: BetaCalibration =
        serde_json::from_str(&text).map_err(|e| beta_err(format!("not a β calibration: {e}")))?;
    cal.betas().map_err(beta_err)
}

impl PerceptionSource {
    /// The β per mode the authority compares tr(Σ) with: the experts' (GP or ICP-refined) with
    /// `models`, the calibration file's otherwise. Reads every file the estimator will need, so
    /// it is also the check a launcher runs before starting anything.
    pub fn betas(&self) -> Result<[f64; 4], PerceptionSourceError> {
        match &self.models {
            Some(dir) => Ok(model_dir::read_betas(dir, self.icp_refine)?),
            None => load_beta(&self.beta),
        }
    }

    /// The estimator perception runs on `setup`'s twin (a perception node, whose β is the
    /// authority's business, reads no β file).
    pub fn estimator(
        &self,
        setup: &DemoSetup,
    ) -> Result<Box<dyn PoseEstimator>, PerceptionSourceError> {
        match &self.models {
            Some(dir) => {
                let (mixture, _) =
                    model_dir::read_mixture(dir, &setup.twin, &setup.bvh, self.icp_refine)?;
                Ok(Box::new(mixture))
            }
            None => {
                Ok(Box::new(setup.estimator().map_err(|e| {
                    PerceptionSourceError::Setup(e.to_string())
                })?))
            }
        }
    }

    /// The system's set-up on `twin` with this β, and the estimator perception runs (the
    /// experts are read once for both).
    pub fn prepare(
        &self,
        twin: DigitalTwin,
    ) -> Result<(DemoSetup, Box<dyn PoseEstimator>), PerceptionSourceError> {
        let setup_err = |e: &dyn std::fmt::Display| PerceptionSourceError::Setup(e.to_string());
        if let Some(dir) = &self.models {
            let bvh = twin.bvh().map_err(|e| setup_err(&e))?;
            let (mixture, beta) = model_dir::read_mixture(dir, &twin, &bvh, self.icp_refine)?;
            let setup = DemoSetup::new(twin, beta).map_err(|e| setup_err(&e))?;
            return Ok((setup, Box::new(mixture)));
        }
        let setup = DemoSetup::new(twin, load_beta(&self.beta)?).map_err(|e| setup_err(&e))?;
        let estimator = setup.estimator().map_err(|e| setup_err(&e))?;
        Ok((setup, Box::new(estimator)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each file problem names the file; with `models`, `--beta` is not read at all.
    #[test]
    fn the_files_it_reads_are_named_when_wrong() {
        let missing = PerceptionSource {
            beta: PathBuf::from("/nonexistent/beta.json"),
            ..PerceptionSource::default()
        };
        let e = missing.betas().expect_err("missing").to_string();
        assert!(
            e.contains("/nonexistent/beta.json") && e.contains("spirit calibrate"),
            "{e}"
        );
        let dir = std::env::temp_dir().join(format!("spirit-beta-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let file = dir.join("beta.json");
        std::fs::write(&file, "{\"beta\": 3}").expect("write");
        let bad = PerceptionSource {
            beta: file.clone(),
            ..PerceptionSource::default()
        };
        let e = bad.betas().expect_err("malformed").to_string();
        assert!(
            e.contains("beta.json") && e.contains("not a β calibration"),
            "{e}"
        );
        let learned = PerceptionSource {
            beta: file,
            models: Some(dir.clone()),
            icp_refine: false,
        };
        let e = learned.betas().expect_err("no experts").to_string();
        assert!(e.contains("safetensors"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        let shipped = PerceptionSource {
            beta: Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/authority/beta.json"),
            ..PerceptionSource::default()
        };
        assert!(shipped.betas().expect("shipped β").iter().all(|b| *b > 0.0));
    }
}
