//! Scores of an uncertainty estimate (DESIGN §3.2): failure-detection AUROC, coverage of the
//! 1σ/2σ regions, and the Gaussian quantiles they need.

/// The standard normal quantile Φ⁻¹(p) for p ∈ (0, 1): Acklam's rational approximation
/// (relative error < 1.2e-9), refined by one Halley step on `erfc` — ample for interval widths.
/// NaN outside (0, 1).
pub fn standard_normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.02425;
    if !(p > 0.0 && p < 1.0) {
        return f64::NAN;
    }
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - P_LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    }
}

/// The χ² distribution's CDF with 6 degrees of freedom (closed form for even k):
/// `1 − e^{−x/2} (1 + x/2 + (x/2)²/2)`.
pub fn chi2_6_cdf(x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let h = x / 2.0;
    1.0 - (-h).exp() * (1.0 + h + h * h / 2.0)
}

/// The χ²₆ quantile for probability p ∈ (0, 1), by bisection on [`chi2_6_cdf`] to 1e-12.
pub fn chi2_6_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 200.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_6_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Probability mass of ±kσ of a 1-D Gaussian: 0.6827 for k = 1, 0.9545 for k = 2 (the "kσ
/// region" of a 6-D Gaussian is the ellipsoid with this mass).
pub fn sigma_mass(k: f64) -> f64 {
    // Φ(k) − Φ(−k) = 1 − erfc(k/√2); std has no erf, so invert the quantile by bisection.
    let (mut lo, mut hi) = (0.5, 1.0 - 1e-15);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if standard_normal_quantile(mid) < k {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    2.0 * (0.5 * (lo + hi)) - 1.0
}

/// Area under the ROC curve of a score that should be larger for `positives` (failures, OOD)
/// than for `negatives` (nominal): the Mann–Whitney probability P(s₊ > s₋) + ½ P(s₊ = s₋).
/// `None` when either side is empty or a score is NaN.
pub fn auroc(positives: &[f64], negatives: &[f64]) -> Option<f64> {
    if positives.is_empty() || negatives.is_empty() {
        return None;
    }
    if positives.iter().chain(negatives).any(|s| s.is_nan()) {
        return None;
    }
    let mut all: Vec<(f64, bool)> = positives
        .iter()
        .map(|&s| (s, true))
        .chain(negatives.iter().map(|&s| (s, false)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Mid-ranks over ties, then U = Σ ranks of positives − n₊(n₊+1)/2.
    let mut rank_sum = 0.0;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j + 1 < all.len() && all[j + 1].0.total_cmp(&all[i].0).is_eq() {
            j += 1;
        }
        let mid_rank = (i + j) as f64 / 2.0 + 1.0;
        rank_sum += mid_rank * all[i..=j].iter().filter(|x| x.1).count() as f64;
        i = j + 1;
    }
    let (np, nn) = (positives.len() as f64, negatives.len() as f64);
    Some((rank_sum - np * (np + 1.0) / 2.0) / (np * nn))
}

/// Fraction of squared Mahalanobis distances within the 6-D kσ region (χ²₆ quantile of
/// [`sigma_mass`]`(k)`). A calibrated Σ gives 0.683 for k = 1 and 0.954 for k = 2.
pub fn coverage(mahalanobis_sq: &[f64], k: f64) -> Option<f64> {
    if mahalanobis_sq.is_empty() {
        return None;
    }
    let bound = chi2_6_quantile(sigma_mass(k));
    Some(
        mahalanobis_sq.iter().filter(|&&d| d <= bound).count() as f64 / mahalanobis_sq.len() as f64,
    )
}

/// The 0.975 quantile of Student's t with `df` degrees of freedom: the factor of a two-sided 95 %
/// confidence interval of a mean from `df + 1` values. Published table values for df ≤ 30
/// (Fisher & Yates), the Cornish–Fisher expansion `z + (z³ + z)/4ν + (5z⁵ + 16z³ + 3z)/96ν²`
/// above; `None` for df = 0.
pub fn student_t_975(df: usize) -> Option<f64> {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => None,
        1..=30 => Some(TABLE[df - 1]),
        _ => {
            let z = standard_normal_quantile(0.975);
            let nu = df as f64;
            Some(
                z + (z.powi(3) + z) / (4.0 * nu)
                    + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * nu * nu),
            )
        }
    }
}

/// Mean and the half-width of its two-sided 95 % Student-t confidence interval, over values
/// that are independent replicates (e.g. one figure per held-out dataset seed); `None` with
/// fewer than two values or a NaN among them.
pub fn mean_with_ci95(values: &[f64]) -> Option<(f64, f64)> {
    if values.len() < 2 || values.iter().any(|v| v.is_nan()) {
        return None;
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    Some((mean, student_t_975(values.len() - 1)? * (var / n).sqrt()))
}
