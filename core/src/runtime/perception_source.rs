//! [`PerceptionSource`]: which estimator perception runs and which β the authority compares
//! its Σ with — the one flag group (`--models`, `--no-icp-refine`, `--classical`, `--beta`) of
//! `spirit demo`, the node processes and the console's embedded demo, and the one loader behind
//! all of them.
//!
//! The default is the learned perception refined by ICP (`rt+icp+gp`, the experts in
//! `assets/models`): on held-out views it detects corruption best with a calibrated Σ (issue
//! #20; BENCHMARKS "Issue #20 figures"), and in the failures demo it catches every failure
//! within its bound without a false switch. The classical partitioned RANSAC+ICP is a flag away
//! (`--classical`, or `--beta FILE`, its calibration).

use std::path::{Path, PathBuf};

use super::DemoSetup;
use crate::eval::BetaCalibration;
use crate::learned::model_dir::{self, ModelDirError};
use crate::perception::PoseEstimator;
use crate::twin::DigitalTwin;

/// The β calibration the classical perception ships with.
pub const DEFAULT_BETA_PATH: &str = "assets/authority/beta.json";

/// The experts (weights, GP, β) the learned perception ships with.
pub const DEFAULT_MODELS_PATH: &str = "assets/models";

/// Which estimator, resolved from the flags.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum EstimatorChoice {
    /// Partitioned RANSAC+ICP with the β of this calibration file.
    Classical {
        /// The β calibration (`spirit calibrate`).
        beta: PathBuf,
    },
    /// The experts of this folder, their GP Σ and β; refined by ICP (`Σ_GP + b Σ_ICP`, its own
    /// β) when `icp_refine`.
    Learned {
        /// The experts' folder.
        models: PathBuf,
        /// Point-to-plane ICP refinement of the regressed pose (paper §IV-A, "optionally").
        icp_refine: bool,
    },
}

/// Where perception's estimator and the authority's β come from: the flags as given;
/// [`Self::choice`] resolves them.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct PerceptionSource {
    /// The learned perception's experts (weights, GP Σ and β per mode) [default:
    /// assets/models, relative to where it runs].
    #[cfg_attr(feature = "clap", arg(long, value_name = "DIR"))]
    pub models: Option<PathBuf>,
    /// Without the ICP refinement of the learned perception's pose (`rt+gp`; its Σ is the GP's
    /// alone, with the experts' own β). Give it to perception and authority alike.
    #[cfg_attr(feature = "clap", arg(long, conflicts_with_all = ["classical", "beta"]))]
    #[serde(default)]
    pub no_icp_refine: bool,
    /// The classical perception, partitioned RANSAC+ICP, instead of the learned one, with the
    /// β of `--beta` (default assets/authority/beta.json).
    #[cfg_attr(feature = "clap", arg(long, conflicts_with = "models"))]
    #[serde(default)]
    pub classical: bool,
    /// β calibration of the classical perception (`spirit calibrate`); giving it selects the
    /// classical perception.
    #[cfg_attr(
        feature = "clap",
        arg(long, value_name = "FILE", conflicts_with = "models")
    )]
    pub beta: Option<PathBuf>,
    /// Accepted for scripts written when the refinement was opt-in: it is the default now.
    #[cfg_attr(feature = "clap", arg(long, hide = true, conflicts_with_all = ["classical", "beta", "no_icp_refine"]))]
    #[serde(default, skip_serializing)]
    pub icp_refine: bool,
}

impl PerceptionSource {
    /// The classical perception with the β of `beta`.
    pub fn classical(beta: &Path) -> Self {
        Self {
            beta: Some(beta.to_path_buf()),
            classical: true,
            ..Self::default()
        }
    }

    /// The learned perception of the experts in `models`, refined by ICP when `icp_refine`.
    pub fn learned(models: &Path, icp_refine: bool) -> Self {
        Self {
            models: Some(models.to_path_buf()),
            no_icp_refine: !icp_refine,
            ..Self::default()
        }
    }

    /// Which estimator these flags select: the classical one with `--classical` or `--beta`,
    /// else the learned one (`--models`, default [`DEFAULT_MODELS_PATH`]), refined by ICP unless
    /// `--no-icp-refine`.
    pub fn choice(&self) -> EstimatorChoice {
        if self.classical || (self.beta.is_some() && self.models.is_none()) {
            EstimatorChoice::Classical {
                beta: self
                    .beta
                    .clone()
                    .unwrap_or_else(|| PathBuf::from(DEFAULT_BETA_PATH)),
            }
        } else {
            EstimatorChoice::Learned {
                models: self
                    .models
                    .clone()
                    .unwrap_or_else(|| PathBuf::from(DEFAULT_MODELS_PATH)),
                icp_refine: !self.no_icp_refine,
            }
        }
    }

    /// What the console's header and the logs call the choice: the estimate's method label.
    pub fn label(&self) -> &'static str {
        match self.choice() {
            EstimatorChoice::Classical { .. } => "ransac+icp",
            EstimatorChoice::Learned {
                icp_refine: true, ..
            } => "rt+icp+gp",
            EstimatorChoice::Learned {
                icp_refine: false, ..
            } => "rt+gp",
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
        match self.choice() {
            EstimatorChoice::Learned { models, icp_refine } => {
                Ok(model_dir::read_betas(&models, icp_refine)?)
            }
            EstimatorChoice::Classical { beta } => load_beta(&beta),
        }
    }

    /// The estimator perception runs on `setup`'s twin (a perception node, whose β is the
    /// authority's business, reads no β file).
    pub fn estimator(
        &self,
        setup: &DemoSetup,
    ) -> Result<Box<dyn PoseEstimator>, PerceptionSourceError> {
        match self.choice() {
            EstimatorChoice::Learned { models, icp_refine } => {
                let (mixture, _) =
                    model_dir::read_mixture(&models, &setup.twin, &setup.bvh, icp_refine)?;
                Ok(Box::new(mixture))
            }
            EstimatorChoice::Classical { .. } => {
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
        let beta = match self.choice() {
            EstimatorChoice::Learned { models, icp_refine } => {
                let bvh = twin.bvh().map_err(|e| setup_err(&e))?;
                let (mixture, beta) = model_dir::read_mixture(&models, &twin, &bvh, icp_refine)?;
                let setup = DemoSetup::new(twin, beta).map_err(|e| setup_err(&e))?;
                return Ok((setup, Box::new(mixture)));
            }
            EstimatorChoice::Classical { beta } => beta,
        };
        let setup = DemoSetup::new(twin, load_beta(&beta)?).map_err(|e| setup_err(&e))?;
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
        let missing = PerceptionSource::classical(Path::new("/nonexistent/beta.json"));
        let e = missing.betas().expect_err("missing").to_string();
        assert!(
            e.contains("/nonexistent/beta.json") && e.contains("spirit calibrate"),
            "{e}"
        );
        let dir = std::env::temp_dir().join(format!("spirit-beta-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let file = dir.join("beta.json");
        std::fs::write(&file, "{\"beta\": 3}").expect("write");
        let bad = PerceptionSource::classical(&file);
        let e = bad.betas().expect_err("malformed").to_string();
        assert!(
            e.contains("beta.json") && e.contains("not a β calibration"),
            "{e}"
        );
        let learned = PerceptionSource::learned(&dir, false);
        let e = learned.betas().expect_err("no experts").to_string();
        assert!(e.contains("safetensors"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        let shipped = PerceptionSource::classical(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/authority/beta.json"),
        );
        assert!(shipped.betas().expect("shipped β").iter().all(|b| *b > 0.0));
    }

    /// No flag is the learned, refined perception; `--beta` or `--classical` the classical one.
    #[test]
    fn the_default_is_the_learned_refined_estimator_and_the_classical_one_a_flag_away() {
        let none = PerceptionSource::default();
        assert_eq!(
            none.choice(),
            EstimatorChoice::Learned {
                models: PathBuf::from(DEFAULT_MODELS_PATH),
                icp_refine: true
            }
        );
        assert_eq!(none.label(), "rt+icp+gp");
        let unrefined = PerceptionSource {
            no_icp_refine: true,
            ..PerceptionSource::default()
        };
        assert_eq!(unrefined.label(), "rt+gp");
        let classical = PerceptionSource {
            classical: true,
            ..PerceptionSource::default()
        };
        assert_eq!(
            classical.choice(),
            EstimatorChoice::Classical {
                beta: PathBuf::from(DEFAULT_BETA_PATH)
            }
        );
        let by_beta = PerceptionSource {
            beta: Some(PathBuf::from("b.json")),
            ..PerceptionSource::default()
        };
        assert_eq!(by_beta.label(), "ransac+icp");
    }
}
