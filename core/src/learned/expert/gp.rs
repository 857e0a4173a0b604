//! The GP of one expert (paper §IV-B, DESIGN §3.2): its posterior per output, in weight space on
//! explicit tangent features or in function space on the closed-form NTK, built from the training
//! views' tangent summaries, and the epistemic variance it gives a new input.

use nalgebra::{DMatrix, DVector};

use super::{GpConfig, InducingSelection};
use crate::learned::LearnedError;
use crate::learned::network::{HeadActivations, OUTPUT_DIM, Regressor};
use crate::learned::ntk::{
    BayesianLayers, LayerWeights, TangentSummary, ntk_kernel, tangent_features,
};
use crate::uncertainty::{GpPosterior, PosteriorForm};

/// The training inputs of the closed-form kernel, one row per training view: `H` (N × 352),
/// `A₁` (N × 128), `A₂` (N × 16) and per output `G₁` (N × 128, whole head only) and `G₂`
/// (N × 16, unless last layer only). Then, for output o,
///
/// ```text
/// K_o = (A₂A₂ᵀ + 1) + (G₂G₂ᵀ) ∘ (A₁A₁ᵀ + 1) + (G₁G₁ᵀ) ∘ (HHᵀ + 1)       (∘: elementwise)
/// k_o(x*) = (A₂a₂* + 1) + (G₂g₂*) ∘ (A₁a₁* + 1) + (G₁g₁*) ∘ (Hh* + 1)
/// ```
///
/// — [`ntk_kernel`] for all rows at once, as matrix products.
#[derive(Debug, Clone)]
pub(super) struct KernelRows {
    h: DMatrix<f64>,
    a1: DMatrix<f64>,
    a2: DMatrix<f64>,
    g1: Vec<DMatrix<f64>>,
    g2: Vec<DMatrix<f64>>,
}

fn stack(rows: &[&DVector<f64>]) -> DMatrix<f64> {
    let cols = rows.first().map_or(0, |r| r.len());
    DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j])
}

impl KernelRows {
    fn new(summaries: &[TangentSummary]) -> Self {
        let per_output =
            |pick: &dyn Fn(&TangentSummary) -> &Vec<DVector<f64>>| -> Vec<DMatrix<f64>> {
                let count = summaries.first().map_or(0, |s| pick(s).len());
                (0..count)
                    .map(|o| stack(&summaries.iter().map(|s| &pick(s)[o]).collect::<Vec<_>>()))
                    .collect()
            };
        Self {
            h: stack(&summaries.iter().map(|s| &s.global).collect::<Vec<_>>()),
            a1: stack(&summaries.iter().map(|s| &s.a1).collect::<Vec<_>>()),
            a2: stack(&summaries.iter().map(|s| &s.a2).collect::<Vec<_>>()),
            g1: per_output(&|s| &s.g1),
            g2: per_output(&|s| &s.g2),
        }
    }

    /// The Gram block between these rows and `other`'s for output o.
    fn cross(&self, other: &Self, o: usize) -> DMatrix<f64> {
        let mut k = (&self.a2 * other.a2.transpose()).add_scalar(1.0);
        if let (Some(g2), Some(g2o)) = (self.g2.get(o), other.g2.get(o)) {
            k += (g2 * g2o.transpose())
                .component_mul(&(&self.a1 * other.a1.transpose()).add_scalar(1.0));
        }
        if let (Some(g1), Some(g1o)) = (self.g1.get(o), other.g1.get(o)) {
            k += (g1 * g1o.transpose())
                .component_mul(&(&self.h * other.h.transpose()).add_scalar(1.0));
        }
        k
    }

    /// Kernel rows of one test input for every output.
    fn row(&self, s: &TangentSummary) -> Vec<DVector<f64>> {
        let base = (&self.a2 * &s.a2).add_scalar(1.0);
        let a1 = (!self.g2.is_empty()).then(|| (&self.a1 * &s.a1).add_scalar(1.0));
        let h = (!self.g1.is_empty()).then(|| (&self.h * &s.global).add_scalar(1.0));
        (0..OUTPUT_DIM)
            .map(|o| {
                let mut k = base.clone();
                if let (Some(g2), Some(a1)) = (self.g2.get(o), &a1) {
                    k += (g2 * &s.g2[o]).component_mul(a1);
                }
                if let (Some(g1), Some(h)) = (self.g1.get(o), &h) {
                    k += (g1 * &s.g1[o]).component_mul(h);
                }
                k
            })
            .collect()
    }
}

/// The GP of all six outputs: weight space on explicit φ, or function space on the closed-form
/// NTK with the training rows kept for the test-time kernel row.
#[derive(Debug, Clone)]
pub(super) struct Gp {
    pub(super) posteriors: Vec<GpPosterior>,
    /// `None` in weight space.
    kernel: Option<KernelRows>,
    weights: LayerWeights,
}

pub(super) fn build_gp(
    net: &Regressor,
    gp: &GpConfig,
    weights: LayerWeights,
    train_global: &[DVector<f64>],
    training_noise: &[f64; OUTPUT_DIM],
    prior_variance: &[f64; OUTPUT_DIM],
) -> Result<Gp, LearnedError> {
    let n = train_global.len();
    let p = gp.layers.parameter_count(net);
    let weight_space = match gp.form {
        PosteriorForm::Auto => n >= p,
        PosteriorForm::WeightSpace => true,
        PosteriorForm::FunctionSpace => false,
    };
    let acts: Vec<HeadActivations> = train_global
        .iter()
        .map(|g| net.head_forward(g.clone()))
        .collect();
    if weight_space {
        let features: Vec<[Vec<f64>; OUTPUT_DIM]> = acts
            .iter()
            .map(|a| tangent_features(net, a, gp.layers, weights))
            .collect();
        let posteriors = (0..OUTPUT_DIM)
            .map(|o| {
                let rows: Vec<Vec<f64>> = features.iter().map(|f| f[o].clone()).collect();
                GpPosterior::fit(
                    &rows,
                    prior_variance[o],
                    training_noise[o],
                    PosteriorForm::WeightSpace,
                )
            })
            .collect::<Result<_, _>>()?;
        return Ok(Gp {
            posteriors,
            kernel: None,
            weights,
        });
    }
    let summaries: Vec<TangentSummary> = acts
        .iter()
        .map(|a| TangentSummary::new(net, a, gp.layers, weights))
        .collect();
    let rows = KernelRows::new(&summaries);
    if let Some(m) = gp.inducing.filter(|&m| m > 0 && m < n) {
        let picked: Vec<TangentSummary> = match gp.inducing_selection {
            InducingSelection::Stride => (0..m).map(|k| summaries[k * n / m].clone()).collect(),
            InducingSelection::Greedy => greedy_inducing(&rows, &summaries, m)
                .into_iter()
                .map(|i| summaries[i].clone())
                .collect(),
        };
        let m = picked.len();
        let inducing = KernelRows::new(&picked);
        let posteriors = (0..OUTPUT_DIM)
            .map(|o| {
                let mm = inducing.cross(&inducing, o);
                let mn = inducing.cross(&rows, o);
                GpPosterior::fit_sparse(
                    m,
                    n,
                    |a, b| mm[(a, b)],
                    |a, i| mn[(a, i)],
                    prior_variance[o],
                    training_noise[o],
                    p,
                )
            })
            .collect::<Result<_, _>>()?;
        return Ok(Gp {
            posteriors,
            kernel: Some(inducing),
            weights,
        });
    }
    let posteriors = (0..OUTPUT_DIM)
        .map(|o| {
            let gram = rows.cross(&rows, o);
            GpPosterior::fit_gram(
                n,
                |i, j| gram[(i, j)],
                prior_variance[o],
                training_noise[o],
                p,
            )
        })
        .collect::<Result<_, _>>()?;
    Ok(Gp {
        posteriors,
        kernel: Some(rows),
        weights,
    })
}

/// Up to `m` inducing views by greedy variance selection: pivoted Cholesky (Harbrecht, Peters &
/// Schneider 2012; the "greedy" Nyström of Fine & Scheinberg 2001) on the six outputs' kernels at
/// once. Each step takes the view with the largest residual `Σ_o r_o(i) / mean_i K_o(i, i)` — the
/// prior variance the views picked so far leave unexplained, each output's in its own scale —
/// and updates every output's partial factor with that view's kernel columns. The residual trace
/// is the Nyström error `tr(K − K_nm K_mm⁻¹ K_mn)`; pivoting on the largest residual diagonal is
/// the classical cheap greedy rule for shrinking it (not the optimum over all M-subsets, nor
/// the step that removes the most trace). An evenly spaced subsample ignores where the kernel
/// puts the views. Ties go to the lowest index. Views that leave some output almost nothing
/// (below 1e-9 of its mean prior variance) are skipped, since they would make that output's
/// K_mm singular. The selection stops early when nothing is left (residual ≤ 1e-12 of the
/// prior), so it may return fewer than `m`.
fn greedy_inducing(rows: &KernelRows, summaries: &[TangentSummary], m: usize) -> Vec<usize> {
    let n = summaries.len();
    let mut residual: Vec<[f64; OUTPUT_DIM]> = summaries
        .iter()
        .map(|s| std::array::from_fn(|o| ntk_kernel(s, s, o)))
        .collect();
    let scale: [f64; OUTPUT_DIM] = std::array::from_fn(|o| {
        let mean = residual.iter().map(|r| r[o]).sum::<f64>() / n.max(1) as f64;
        if mean > 0.0 { 1.0 / mean } else { 0.0 }
    });
    let score = |r: &[f64; OUTPUT_DIM]| (0..OUTPUT_DIM).map(|o| r[o] * scale[o]).sum::<f64>();
    let prior = residual.iter().map(score).sum::<f64>();
    // factor[o][k] is column k of output o's partial Cholesky factor (length n).
    let mut factor: Vec<Vec<Vec<f64>>> = (0..OUTPUT_DIM).map(|_| Vec::with_capacity(m)).collect();
    let mut picked = Vec::with_capacity(m);
    let mut taken = vec![false; n];
    for _ in 0..m.min(n) {
        // A view some output has (numerically) nothing left of would make that output's K_mm
        // singular — its Cholesky pivot in pick order is exactly this residual — so it is not
        // a candidate: 1e-9 of the output's mean prior variance stays far above the rounding
        // of the factor and the 1e-10 jitter of `fit_sparse`.
        let eligible =
            |i: usize| (0..OUTPUT_DIM).all(|o| scale[o] == 0.0 || residual[i][o] * scale[o] > 1e-9);
        let Some((p, best)) = (0..n)
            .filter(|&i| !taken[i] && eligible(i))
            .map(|i| (i, score(&residual[i])))
            .fold(None, |acc: Option<(usize, f64)>, (i, s)| match acc {
                Some((_, b)) if b >= s => acc,
                _ => Some((i, s)),
            })
        else {
            break;
        };
        if best.partial_cmp(&(1e-12 * prior)) != Some(std::cmp::Ordering::Greater) {
            break;
        }
        taken[p] = true;
        picked.push(p);
        let columns = rows.row(&summaries[p]);
        for o in 0..OUTPUT_DIM {
            let pivot = residual[p][o];
            let mut col: Vec<f64> = columns[o].iter().copied().collect();
            for prev in &factor[o] {
                let c = prev[p];
                for (x, l) in col.iter_mut().zip(prev) {
                    *x -= c * l;
                }
            }
            if pivot > 0.0 {
                let inv = 1.0 / pivot.sqrt();
                for x in &mut col {
                    *x *= inv;
                }
            } else {
                // This output has nothing left at the pivot: no new direction for it.
                col.fill(0.0);
            }
            for (r, x) in residual.iter_mut().zip(&col) {
                r[o] = (r[o] - x * x).max(0.0);
            }
            factor[o].push(col);
        }
        residual[p] = [0.0; OUTPUT_DIM];
    }
    picked
}

/// Epistemic variances and prior self-kernels of one input.
pub(super) fn gp_variances(
    gp: &Gp,
    net: &Regressor,
    act: &HeadActivations,
    layers: BayesianLayers,
) -> Result<([f64; OUTPUT_DIM], [f64; OUTPUT_DIM]), LearnedError> {
    let mut epistemic = [0.0; OUTPUT_DIM];
    let mut prior_kernel = [0.0; OUTPUT_DIM];
    match &gp.kernel {
        None => {
            let phi = tangent_features(net, act, layers, gp.weights);
            for o in 0..OUTPUT_DIM {
                epistemic[o] = gp.posteriors[o].epistemic_variance(&phi[o])?;
                prior_kernel[o] = gp.posteriors[o].prior_kernel(&phi[o]);
            }
        }
        Some(rows) => {
            let s = TangentSummary::new(net, act, layers, gp.weights);
            for (o, k_star) in rows.row(&s).into_iter().enumerate() {
                let k_ss = ntk_kernel(&s, &s, o);
                epistemic[o] =
                    gp.posteriors[o].epistemic_variance_from_kernel(k_star.as_slice(), k_ss)?;
                prior_kernel[o] = gp.posteriors[o].prior_variance() * k_ss;
            }
        }
    }
    Ok((epistemic, prior_kernel))
}

pub(super) fn checked_layer_weights(w: LayerWeights) -> Result<LayerWeights, LearnedError> {
    if w.is_valid() {
        Ok(w)
    } else {
        Err(LearnedError::Calibration(format!(
            "GP layer weights must be positive finite numbers, got λ₁ = {}, λ₂ = {}",
            w.h1, w.h2
        )))
    }
}
