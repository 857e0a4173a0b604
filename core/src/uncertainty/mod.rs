//! Uncertainty of a pose estimate (paper §IV-B, appendix "Uncertainty Estimation", DESIGN §3.2):
//! the pure numerics, independent of which network or registration produced the estimate.
//!
//! - [`gp`]: Bayesian linear regression on tangent features, weight- or function-space.
//! - [`aleatoric`]: σ_n² and the input-dependent correction c(x, x), fitted by likelihood.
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
pub mod metrics;

pub use aleatoric::AleatoricNoise;
pub use gp::{GpError, GpPosterior, PosteriorForm};

#[cfg(test)]
mod tests;
