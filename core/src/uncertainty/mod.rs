//! Uncertainty of a pose estimate (paper §IV-B, appendix "Uncertainty Estimation", DESIGN §3.2):
//! the pure numerics, independent of which network or registration produced the estimate.
//!
//! - [`gp`]: Bayesian linear regression on tangent features, weight- or function-space.
//! - [`aleatoric`]: σ_n² and the input-dependent correction c(x, x), fitted by likelihood.
//! - [`log_linear`]: input-dependent noise log-linear in a view's features, with a scaled
//!   epistemic term (the GP's Σ in experts calibrated on a calibration dataset).
//! - [`conformal`]: split conformal prediction (the CP baseline).
//! - [`isotropic`]: the NLL-calibrated fixed Σ of deterministic methods.
//! - [`metrics`]: AUROC, kσ coverage, Gaussian quantiles.
//!
//! The NTK Jacobians that feed [`gp`] belong to the network and live in [`crate::learned::ntk`].

pub mod aleatoric;
pub mod conformal;
pub mod evidential;
pub mod gp;
pub mod isotropic;
pub mod log_linear;
pub mod metrics;

pub use aleatoric::AleatoricNoise;
pub use gp::{GpError, GpPosterior, PosteriorForm};
pub use log_linear::{LogLinearNoise, LogLinearParams};

#[cfg(test)]
mod tests;
