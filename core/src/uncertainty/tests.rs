use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::aleatoric::AleatoricNoise;
use super::conformal::{conformal_quantile, conformal_std};
use super::gp::{GpPosterior, PosteriorForm};
use super::isotropic::fit_isotropic;
use super::metrics::{
    auroc, chi2_6_cdf, chi2_6_quantile, coverage, mean_with_ci95, sigma_mass,
    standard_normal_quantile, student_t_975,
};

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

fn features(n: usize, p: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| (0..p).map(|_| rng.random_range(-1.0..1.0)).collect())
        .collect()
}

fn gram(phi: &[Vec<f64>]) -> Vec<Vec<f64>> {
    phi.iter()
        .map(|a| {
            phi.iter()
                .map(|b| a.iter().zip(b).map(|(x, y)| x * y).sum())
                .collect()
        })
        .collect()
}

#[test]
fn weight_and_function_space_give_the_same_variance() {
    // Both regimes: N > P and N < P; forms forced so each is compared with the other.
    for (n, p) in [(40, 7), (9, 30)] {
        let phi = features(n, p, 1);
        let tests = features(5, p, 2);
        let w = GpPosterior::fit(&phi, 0.7, 0.05, PosteriorForm::WeightSpace).expect("weight");
        let f = GpPosterior::fit(&phi, 0.7, 0.05, PosteriorForm::FunctionSpace).expect("function");
        let g = gram(&phi);
        let k = GpPosterior::fit_gram(n, |i, j| g[i][j], 0.7, 0.05, p).expect("gram");
        for x in &tests {
            let vw = w.epistemic_variance(x).expect("w");
            let vf = f.epistemic_variance(x).expect("f");
            let k_star: Vec<f64> = phi
                .iter()
                .map(|r| r.iter().zip(x).map(|(a, b)| a * b).sum())
                .collect();
            let kss: f64 = x.iter().map(|v| v * v).sum();
            let vk = k.epistemic_variance_from_kernel(&k_star, kss).expect("k");
            assert!(
                (vw - vf).abs() <= 1e-8 * vw.abs(),
                "N={n} P={p}: {vw} vs {vf}"
            );
            assert!(
                (vw - vk).abs() <= 1e-8 * vw.abs(),
                "N={n} P={p}: {vw} vs {vk}"
            );
        }
        let auto = GpPosterior::fit(&phi, 0.7, 0.05, PosteriorForm::Auto).expect("auto");
        let expected = if n >= p {
            PosteriorForm::WeightSpace
        } else {
            PosteriorForm::FunctionSpace
        };
        assert_eq!(auto.form(), expected);
    }
}

#[test]
fn gp_variance_matches_an_explicit_posterior_covariance() {
    // Independent reference: Σ_w = (I/σ₀² + ΦᵀΦ/σ²)⁻¹ by nalgebra's LU inverse.
    let phi = features(12, 4, 3);
    let (s0, s2) = (2.0, 0.1);
    let m = nalgebra::DMatrix::from_fn(12, 4, |i, j| phi[i][j]);
    let a = nalgebra::DMatrix::identity(4, 4) / s0 + m.transpose() * &m / s2;
    let sigma_w = a.try_inverse().expect("invertible");
    let gp = GpPosterior::fit(&phi, s0, s2, PosteriorForm::Auto).expect("gp");
    let x = nalgebra::DVector::from_vec(vec![0.3, -1.2, 0.5, 2.0]);
    let expected = (x.transpose() * &sigma_w * &x)[(0, 0)];
    let got = gp.epistemic_variance(x.as_slice()).expect("var");
    assert!(
        (got - expected).abs() < 1e-12 * expected,
        "{got} vs {expected}"
    );
    // Far from the data the variance approaches the prior σ₀²‖x‖²; at the data it shrinks.
    let far: Vec<f64> = vec![0.0, 0.0, 0.0, 1.0];
    assert!(gp.epistemic_variance(&far).expect("far") < gp.prior_kernel(&far));
}

#[test]
fn gp_rejects_bad_input_by_name() {
    assert!(GpPosterior::fit(&[], 1.0, 1.0, PosteriorForm::Auto).is_err());
    let mut phi = features(3, 2, 4);
    phi[1][0] = f64::NAN;
    let e = GpPosterior::fit(&phi, 1.0, 1.0, PosteriorForm::Auto).expect_err("NaN");
    assert!(e.to_string().contains("row 1"), "{e}");
    let e =
        GpPosterior::fit(&features(3, 2, 4), -1.0, 1.0, PosteriorForm::Auto).expect_err("prior");
    assert!(e.to_string().contains("prior variance"), "{e}");
    let gp = GpPosterior::fit(&features(3, 2, 4), 1.0, 1.0, PosteriorForm::Auto).expect("gp");
    assert!(gp.epistemic_variance(&[1.0]).is_err(), "wrong length");
}

#[test]
fn aleatoric_fit_recovers_known_noise() {
    // Residuals with variance 0.04 + 0.5·k: the fit must find σ_n² and γ near those values.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 4000;
    let kernel: Vec<f64> = (0..n).map(|_| rng.random_range(0.0..0.4)).collect();
    let residuals: Vec<f64> = kernel
        .iter()
        .map(|k| (0.04 + 0.5 * k).sqrt() * gauss(&mut rng))
        .collect();
    let zeros = vec![0.0; n];
    let fit = AleatoricNoise::fit(&residuals, &zeros, &kernel).expect("fit");
    assert!((fit.noise_variance / 0.04 - 1.0).abs() < 0.35, "{fit:?}");
    assert!((fit.kernel_scale / 0.5 - 1.0).abs() < 0.35, "{fit:?}");
    let homo = AleatoricNoise::fit_homoscedastic(&residuals, &zeros).expect("homo");
    assert!(homo.kernel_scale.abs() < f64::MIN_POSITIVE);
    let var = residuals.iter().map(|r| r * r).sum::<f64>() / n as f64;
    assert!(
        (homo.noise_variance / var - 1.0).abs() < 0.15,
        "{homo:?} vs {var}"
    );
    assert!(AleatoricNoise::fit(&[f64::NAN], &[0.0], &[0.0]).is_none());
}

#[test]
fn normal_and_chi_square_quantiles_match_published_values() {
    // Abramowitz & Stegun, Table 26.5 / 26.8.
    for (p, z) in [
        (0.975, 1.959_963_984_540_054),
        (0.95, 1.644_853_626_951_472),
        (0.5, 0.0),
        (0.001, -3.090_232_306_167_813),
    ] {
        assert!((standard_normal_quantile(p) - z).abs() < 1e-8, "{p}");
    }
    assert!((sigma_mass(1.0) - 0.682_689_492_137).abs() < 1e-8);
    assert!((sigma_mass(2.0) - 0.954_499_736_104).abs() < 1e-8);
    // χ²₆: 12.5916 at 0.95, 16.8119 at 0.99.
    assert!((chi2_6_quantile(0.95) - 12.591_587_243_743_977).abs() < 1e-9);
    assert!((chi2_6_quantile(0.99) - 16.811_893_829_770_927).abs() < 1e-9);
    assert!((chi2_6_cdf(chi2_6_quantile(0.3)) - 0.3).abs() < 1e-12);
}

#[test]
fn student_t_quantiles_match_published_values_and_cover() {
    // The expansion above the table meets the table at df = 30 and the published df = 60, 120.
    assert_eq!(student_t_975(0), None);
    assert!((student_t_975(31).expect("31") - 2.040).abs() < 1e-3);
    assert!((student_t_975(60).expect("60") - 2.000).abs() < 1e-3);
    assert!((student_t_975(120).expect("120") - 1.980).abs() < 1e-3);
    // A 95 % interval from three normal draws covers the true mean 95 % of the time.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let trials = 20_000;
    let covered = (0..trials)
        .filter(|_| {
            let v: Vec<f64> = (0..3).map(|_| 2.0 + 0.5 * gauss(&mut rng)).collect();
            let (m, h) = mean_with_ci95(&v).expect("ci");
            (m - 2.0).abs() <= h
        })
        .count();
    assert!(
        (covered as f64 / f64::from(trials) - 0.95).abs() < 0.006,
        "{covered}"
    );
    assert_eq!(mean_with_ci95(&[1.0]), None);
    assert_eq!(mean_with_ci95(&[1.0, f64::NAN]), None);
}

#[test]
fn auroc_matches_a_pairwise_count() {
    let pos: [f64; 4] = [0.9, 0.8, 0.8, 0.3];
    let neg: [f64; 3] = [0.1, 0.8, 0.4];
    // Brute force: P(s+ > s−) + ½ P(=).
    let mut u = 0.0;
    for p in pos {
        for n in neg {
            u += if p > n {
                1.0
            } else if (p - n).abs() < 1e-15 {
                0.5
            } else {
                0.0
            };
        }
    }
    let expected = u / 12.0;
    assert!((auroc(&pos, &neg).expect("auroc") - expected).abs() < 1e-15);
    assert_eq!(auroc(&[2.0], &[1.0]), Some(1.0));
    assert_eq!(auroc(&[], &[1.0]), None);
    assert_eq!(auroc(&[f64::NAN], &[1.0]), None);
}

#[test]
fn coverage_of_gaussian_samples_is_nominal() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let d: Vec<f64> = (0..20_000)
        .map(|_| (0..6).map(|_| gauss(&mut rng).powi(2)).sum())
        .collect();
    assert!((coverage(&d, 1.0).expect("1σ") - 0.6827).abs() < 0.01);
    assert!((coverage(&d, 2.0).expect("2σ") - 0.9545).abs() < 0.01);
}

#[test]
fn conformal_intervals_cover_new_residuals() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cal: Vec<f64> = (0..500).map(|_| 0.3 * gauss(&mut rng)).collect();
    let q = conformal_quantile(&cal, 0.1).expect("q");
    let fresh: Vec<f64> = (0..20_000).map(|_| 0.3 * gauss(&mut rng)).collect();
    let covered = fresh.iter().filter(|r| r.abs() <= q).count() as f64 / fresh.len() as f64;
    assert!(covered >= 0.88, "{covered}");
    // The Gaussian σ with the same 90 % interval is close to the true 0.3.
    assert!((conformal_std(q, 0.1) - 0.3).abs() < 0.03);
    assert_eq!(
        conformal_quantile(&[1.0, 2.0], 0.1),
        None,
        "too few for the rank"
    );
}

#[test]
fn isotropic_fit_is_the_nll_minimiser() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let errors: Vec<nalgebra::Vector6<f64>> = (0..300)
        .map(|_| {
            nalgebra::Vector6::from_fn(|i, _| (if i < 3 { 0.02 } else { 0.005 }) * gauss(&mut rng))
        })
        .collect();
    let sigma = fit_isotropic(&errors).expect("fit");
    let nll = |c: &crate::lie::Covariance6| {
        errors
            .iter()
            .map(|e| c.negative_log_likelihood(e))
            .sum::<f64>()
    };
    let best = nll(&sigma);
    for scale in [0.9, 1.1] {
        let m = sigma.matrix() * scale;
        let other = crate::lie::Covariance6::new(m).expect("pd");
        assert!(
            nll(&other) > best,
            "scaling by {scale} must not lower the NLL"
        );
    }
    assert!(fit_isotropic(&[]).is_none());
}

#[test]
fn the_sparse_gp_on_all_training_inputs_is_the_exact_gp() {
    // N < P so K is positive definite; inducing inputs = every training input.
    let (n, p) = (12, 30);
    let phi = features(n, p, 21);
    let g = gram(&phi);
    let exact = GpPosterior::fit_gram(n, |i, j| g[i][j], 0.5, 0.02, p).expect("exact");
    let sparse = GpPosterior::fit_sparse(n, n, |a, b| g[a][b], |a, i| g[a][i], 0.5, 0.02, p)
        .expect("sparse");
    for x in features(4, p, 22) {
        let k_star: Vec<f64> = phi
            .iter()
            .map(|r| r.iter().zip(&x).map(|(a, b)| a * b).sum())
            .collect();
        let kss: f64 = x.iter().map(|v| v * v).sum();
        let a = exact
            .epistemic_variance_from_kernel(&k_star, kss)
            .expect("a");
        let b = sparse
            .epistemic_variance_from_kernel(&k_star, kss)
            .expect("b");
        assert!((a - b).abs() <= 1e-6 * a, "{a} vs {b}");
    }
    // Fewer inducing inputs can only forget information: the variance does not drop below exact.
    let m = 4;
    let sub: Vec<usize> = (0..m).map(|k| k * n / m).collect();
    let small = GpPosterior::fit_sparse(
        m,
        n,
        |a, b| g[sub[a]][sub[b]],
        |a, i| g[sub[a]][i],
        0.5,
        0.02,
        p,
    )
    .expect("small");
    for x in features(4, p, 23) {
        let k_all: Vec<f64> = phi
            .iter()
            .map(|r| r.iter().zip(&x).map(|(a, b)| a * b).sum())
            .collect();
        let k_sub: Vec<f64> = sub.iter().map(|&i| k_all[i]).collect();
        let kss: f64 = x.iter().map(|v| v * v).sum();
        let a = exact
            .epistemic_variance_from_kernel(&k_all, kss)
            .expect("a");
        let b = small
            .epistemic_variance_from_kernel(&k_sub, kss)
            .expect("b");
        assert!(b >= a * (1.0 - 1e-9), "{b} < {a}");
    }
}
