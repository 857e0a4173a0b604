//! Point-cloud registration: the paper's classical baselines and the refinement every method
//! shares, each returning `target_from_source` with a geometric covariance.
//!
//! - [`weighted_procrustes`]: closed-form weighted rigid alignment (Kabsch/Umeyama).
//! - [`icp`](mod@icp): point-to-point and point-to-plane ICP, Gauss–Newton on SE(3) in the pose-error
//!   coordinates of DESIGN §2.
//! - [`geometric_covariance`]: Σ = σ̂² H⁻¹ from the ICP Hessian (Fisher information).
//! - [`ransac`]: RANSAC over FPFH correspondences (Open3D's checkers), the paper's RG/RP.
//! - [`consistency`]: pose hypotheses from cliques of mutually consistent matches (TEASER++, MAC).
//! - [`fgr`]: Fast Global Registration (Zhou, Park, Koltun, ECCV 2016), the paper's FG/FP.
//! - [`pipeline`]: down-sampling → normals → features → global → refine, with stage timings.

mod alignment;
pub mod consistency;
mod covariance;
mod error;
pub mod fgr;
pub mod icp;
pub mod pipeline;
mod procrustes;
pub mod ransac;
mod result;

pub use alignment::{AlignmentStats, ResidualKind, evaluate_alignment};
pub use covariance::{MIN_RESIDUAL_STD_M, geometric_covariance};
pub use error::{CloudRole, RegistrationError};
pub use icp::{IcpParams, IcpVariant, icp};
pub use procrustes::weighted_procrustes;
pub use result::{RegistrationResult, Termination};

#[cfg(test)]
mod tests;
