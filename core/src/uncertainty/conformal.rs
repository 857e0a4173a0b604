//! Split conformal prediction (Vovk et al.; Fontana, Zeni, Vantini 2023) on a regressor's
//! calibration residuals, turned into a per-output standard deviation (the paper's CP baseline).

/// The miscoverage the CP baseline is calibrated for: 10 % (90 % prediction intervals).
pub const CP_MISCOVERAGE: f64 = 0.1;

/// The conformal half-width q: the ⌈(n + 1)(1 − α)⌉-th smallest |r_i| (Lei et al. 2018, eq. 2),
/// so that a new residual falls within ±q with probability ≥ 1 − α. `None` for no residuals,
/// non-finite ones, α outside (0, 1), or too few residuals for the rank (n < 1/α − 1).
pub fn conformal_quantile(residuals: &[f64], miscoverage: f64) -> Option<f64> {
    if residuals.is_empty() || !(miscoverage > 0.0 && miscoverage < 1.0) {
        return None;
    }
    if residuals.iter().any(|r| !r.is_finite()) {
        return None;
    }
    let mut abs: Vec<f64> = residuals.iter().map(|r| r.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let n = abs.len();
    let rank = ((n as f64 + 1.0) * (1.0 - miscoverage)).ceil() as usize;
    (rank >= 1 && rank <= n).then(|| abs[rank - 1])
}

/// The Gaussian standard deviation whose central 1 − α interval is ±q: σ = q / z_{1−α/2}.
pub fn conformal_std(half_width: f64, miscoverage: f64) -> f64 {
    half_width / super::metrics::standard_normal_quantile(1.0 - miscoverage / 2.0)
}
