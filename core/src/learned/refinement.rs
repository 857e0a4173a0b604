//! The optional ICP refinement of the regressed pose (paper §IV-A: "optionally refined with
//! ICP") and the covariance that goes with it.
//!
//! ICP from the regressed pose cuts the error on nominal views by more than an order of magnitude,
//! so the GP's Σ — which describes the *regressed* pose's error — no longer fits the refined one;
//! ICP's own σ̂²H⁻¹ sees only the residuals of the basin it converged in and is overconfident
//! where displaced points pulled it into a wrong one. The refined estimate therefore reports
//!
//! ```text
//! Σ = a Σ_GP + b Σ_ICP,    a, b > 0
//! ```
//!
//! with (a, b) per mode chosen by Gaussian NLL on the validation views, clean and OOD-corrupted
//! (the stress seed that also helps choose σ₀²), and its own β. The GP term is kept (a > 0 on the
//! grid): it is the paper's detector of inputs unlike the training views.

use nalgebra::{Isometry3, Matrix6, Vector6};

use super::{InputParams, LearnedError};
use crate::lie::Covariance6;
use crate::registration::RegistrationError;
use crate::registration::pipeline::{Method, PreparedCloud, register_prepared};

/// The scales tried for Σ_GP in [`fit_combination`].
pub const GP_SCALES: [f64; 6] = [1e-3, 1e-2, 3e-2, 0.1, 0.3, 1.0];
/// The scales tried for Σ_ICP (σ̂²H⁻¹ is overconfident: it sees only the final basin).
pub const ICP_SCALES: [f64; 9] = [1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1e3, 3e3, 1e4];

/// The calibrated Σ of the refined estimate of one mode, stored in the expert's file by
/// `spirit calibrate --models`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IcpCombination {
    /// a, the weight of Σ_GP.
    pub gp_scale: f64,
    /// b, the weight of Σ_ICP.
    pub icp_scale: f64,
    /// β for tr Σ of the refined estimate (m² + rad²).
    pub beta: f64,
}

impl IcpCombination {
    /// `a Σ_GP + b Σ_ICP` (DESIGN §2 coordinates).
    pub fn covariance(&self, gp: &Matrix6<f64>, icp: &Matrix6<f64>) -> Matrix6<f64> {
        gp * self.gp_scale + icp * self.icp_scale
    }
}

/// Point-to-plane ICP from the regressed `partition_from_sensor` against the prepared partition
/// (correspondence distance 2ν, [`crate::registration::pipeline::PipelineParams::for_voxel`]).
/// Returns the refined pose and ICP's geometric covariance σ̂²H⁻¹ (DESIGN §2). Fails when too few
/// points lie within 2ν of the partition (the regressed pose is far off) and when ICP reports no
/// covariance (fewer than seven matched points, or no constraint at all): a zero Σ_ICP would
/// leave only the down-weighted a Σ_GP and report a confident pose the geometry never checked.
pub fn refine_with_icp(
    source: &PreparedCloud,
    target: &PreparedCloud,
    input: &InputParams,
    partition_from_sensor: &Isometry3<f64>,
) -> Result<(Isometry3<f64>, Matrix6<f64>), LearnedError> {
    let out = register_prepared(
        source,
        target,
        partition_from_sensor,
        Method::IcpPlane,
        &input.pipeline(),
    )?;
    let geometric = out.result.covariance.ok_or_else(|| {
        LearnedError::Registration(RegistrationError::Degenerate {
            stage: "ICP refinement",
            detail:
                "the final alignment constrains no covariance (fewer than seven matched points)"
                    .into(),
        })
    })?;
    Ok((out.result.target_from_source, *geometric.matrix()))
}

/// One calibration view of the refined estimate: its error (DESIGN §2, estimate → truth), Σ_GP of
/// the regressed pose and Σ_ICP of the refined one.
pub type RefinedSample = (Vector6<f64>, Matrix6<f64>, Matrix6<f64>);

/// `[a, b]` minimising the mean Gaussian NLL of `a Σ_GP + b Σ_ICP` over `samples` on the grid
/// [`GP_SCALES`] × [`ICP_SCALES`]; `None` without samples or when no pair gives every sample a
/// valid covariance.
pub fn fit_combination(samples: &[RefinedSample]) -> Option<[f64; 2]> {
    if samples.is_empty() {
        return None;
    }
    let mut best: Option<(f64, [f64; 2])> = None;
    for a in GP_SCALES {
        for b in ICP_SCALES {
            let mut total = 0.0;
            for (error, gp, geometric) in samples {
                match Covariance6::new(gp * a + geometric * b) {
                    Ok(sigma) => total += sigma.negative_log_likelihood(error),
                    Err(_) => total = f64::INFINITY,
                }
            }
            let nll = total / samples.len() as f64;
            // Strictly better only: ties keep the earlier (smaller) scales.
            if nll.is_finite() && best.is_none_or(|(n, _)| nll < n) {
                best = Some((nll, [a, b]));
            }
        }
    }
    best.map(|(_, ab)| ab)
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix6, Vector6};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    use super::{IcpCombination, fit_combination};

    #[test]
    fn the_combination_fit_recovers_the_scales_errors_were_drawn_with() {
        // Errors drawn from N(0, a Σ_GP + b Σ_ICP) with (a, b) on the grid: the NLL fit finds
        // them, although Σ_GP and Σ_ICP vary from sample to sample and differ in shape.
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let (a, b) = (0.03, 300.0);
        let samples: Vec<_> = (0..4000)
            .map(|k| {
                let s = 1.0 + (k % 7) as f64;
                let gp = Matrix6::from_diagonal(&Vector6::new(1.0, 2.0, 1.0, 0.5, 0.5, 1.0)) * s;
                let icp = Matrix6::from_diagonal(&Vector6::from_fn(|i, _| {
                    1e-4 * (1.0 + ((i + k) % 3) as f64)
                })) / s;
                let sigma = gp * a + icp * b;
                let l = sigma.cholesky().expect("PD").l();
                let z = Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng));
                (l * z, gp, icp)
            })
            .collect();
        assert_eq!(fit_combination(&samples), Some([a, b]));
        assert_eq!(fit_combination(&[]), None);
        // Σ_ICP = 0 everywhere (ICP reported none) still fits through the GP term.
        let gp_only: Vec<_> = samples
            .iter()
            .map(|(e, gp, _)| (*e, *gp, Matrix6::zeros()))
            .collect();
        assert!(fit_combination(&gp_only).is_some());
        let c = IcpCombination {
            gp_scale: a,
            icp_scale: b,
            beta: 1.0,
        };
        let (_, gp, icp) = &samples[3];
        assert!((c.covariance(gp, icp) - (gp * a + icp * b)).norm() <= 1e-15);
    }
}
