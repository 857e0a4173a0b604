//! The GR baseline of the ablation: learned correspondence inlier weights and the weighted
//! Procrustes of them, in the style of deep global registration (Choy, Dong & Koltun, CVPR 2020:
//! a network scores every putative correspondence, the pose is the closed-form weighted
//! Procrustes of the scores).
//!
//! The classifier reads, per correspondence, the regressor's *frozen* encoder — its normalised
//! input row and its last encoder layer (the local feature) — beside the pooled global feature of
//! the whole view, as PointNet's segmentation head does: whether a match is an inlier depends on
//! the pose the other matches imply, which only the global feature carries. One hidden layer:
//!
//! ```text
//! s_i = cᵀ ReLU(A uᵢ + B g + b) + d,   wᵢ = σ(sᵢ)          (uᵢ local, g global, standardised)
//! L   = (1/R) Σᵢ κ_{yᵢ} [softplus(sᵢ) − yᵢ sᵢ],  κ₁ = 1/(2π₁), κ₀ = 1/(2(1 − π₁))
//! ```
//!
//! a class-balanced binary cross-entropy (π₁ the inlier fraction of the training rows; DGR
//! balances its loss the same way), fitted by mini-batch Adam with the closed-form gradient
//! (checked against finite differences). A row is an inlier when the true pose maps its source
//! point within [`InlierParams::inlier_threshold_m`] of its matched target point. Written by hand
//! for the same reason as the evidential head: the backbone is frozen, so what is trained is a
//! small two-layer function whose gradient is four lines, and the online path stays free of a
//! tensor library.

use nalgebra::{DMatrix, DVector, Isometry3, Point3};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::registration::{RegistrationError, weighted_procrustes};

/// Training settings of the inlier head.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct InlierParams {
    /// Hidden units.
    pub hidden: usize,
    /// Passes over the training views.
    pub epochs: usize,
    /// Views per Adam step.
    pub batch_views: usize,
    /// Adam learning rate.
    pub learning_rate: f64,
    /// A correspondence is an inlier when ‖T_true p − q‖ ≤ this (m); twice the 5 cm voxel.
    pub inlier_threshold_m: f64,
    /// Weights below this confidence are set to zero in the Procrustes (the rest keep σ(s)).
    pub min_weight: f64,
    /// Seed of the initial weights and the batch order.
    pub seed: u64,
}

impl Default for InlierParams {
    fn default() -> Self {
        Self {
            hidden: 32,
            epochs: 30,
            batch_views: 8,
            learning_rate: 1e-3,
            inlier_threshold_m: 0.1,
            min_weight: 0.5,
            seed: 0,
        }
    }
}

/// One training view: per-correspondence local features (K × d_l), the view's global feature
/// (d_g) and the K labels.
#[derive(Debug, Clone, PartialEq)]
pub struct InlierView {
    /// Local features, one row per correspondence.
    pub local: DMatrix<f64>,
    /// Global feature of the view.
    pub global: DVector<f64>,
    /// Inlier labels, one per row of `local`.
    pub labels: Vec<bool>,
}

/// The labels of raw correspondences `[p (3); q (3); …]` under the true `target_from_source`.
pub fn inlier_labels(
    raw: &DMatrix<f64>,
    target_from_source: &Isometry3<f64>,
    threshold_m: f64,
) -> Vec<bool> {
    raw.row_iter()
        .map(|r| {
            let p = Point3::new(r[0], r[1], r[2]);
            let q = Point3::new(r[3], r[4], r[5]);
            (target_from_source * p - q).norm() <= threshold_m
        })
        .collect()
}

/// The head's parameters (see the module equation).
#[derive(Debug, Clone, PartialEq)]
struct Weights {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    bias: DVector<f64>,
    c: DVector<f64>,
    d: f64,
}

impl Weights {
    fn zeros_like(other: &Self) -> Self {
        Self {
            a: DMatrix::zeros(other.a.nrows(), other.a.ncols()),
            b: DMatrix::zeros(other.b.nrows(), other.b.ncols()),
            bias: DVector::zeros(other.bias.len()),
            c: DVector::zeros(other.c.len()),
            d: 0.0,
        }
    }

    fn flat(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.a.len() + self.b.len() + 2 * self.c.len() + 1);
        v.extend(self.a.iter());
        v.extend(self.b.iter());
        v.extend(self.bias.iter());
        v.extend(self.c.iter());
        v.push(self.d);
        v
    }

    fn set_flat(&mut self, v: &[f64]) {
        let mut it = v.iter().copied();
        for x in self
            .a
            .iter_mut()
            .chain(self.b.iter_mut())
            .chain(self.bias.iter_mut())
            .chain(self.c.iter_mut())
        {
            *x = it.next().unwrap_or(0.0);
        }
        self.d = it.next().unwrap_or(0.0);
    }

    /// Pre-activations (K × h) and logits (K) of standardised features.
    fn forward(&self, u: &DMatrix<f64>, g: &DVector<f64>) -> (DMatrix<f64>, DVector<f64>) {
        let shared = &self.b * g + &self.bias;
        let mut pre = u * self.a.transpose();
        for mut row in pre.row_iter_mut() {
            for (v, s) in row.iter_mut().zip(shared.iter()) {
                *v += s;
            }
        }
        let hidden = pre.map(|v| v.max(0.0));
        let logits = hidden * &self.c + DVector::from_element(u.nrows(), self.d);
        (pre, logits)
    }

    /// Σ over `views` of κ_y [softplus(s) − y s] / `rows`, and its gradient.
    fn loss_and_gradient(
        &self,
        views: &[(&DMatrix<f64>, &DVector<f64>, &[bool])],
        kappa: [f64; 2],
        rows: f64,
    ) -> (f64, Self) {
        let mut grad = Self::zeros_like(self);
        let mut loss = 0.0;
        for &(u, g, labels) in views {
            let (pre, logits) = self.forward(u, g);
            let mut gs = DVector::zeros(u.nrows());
            for (i, (&s, &y)) in logits.iter().zip(labels).enumerate() {
                let (k, yf) = if y { (kappa[1], 1.0) } else { (kappa[0], 0.0) };
                loss += k * (softplus(s) - yf * s) / rows;
                gs[i] = k * (sigmoid(s) - yf) / rows;
            }
            let hidden = pre.map(|v| v.max(0.0));
            grad.c += hidden.transpose() * &gs;
            grad.d += gs.sum();
            // Δ = (gs cᵀ) ∘ 1[pre > 0]
            let mut delta = &gs * self.c.transpose();
            delta.zip_apply(&pre, |dv, p| {
                if p <= 0.0 {
                    *dv = 0.0;
                }
            });
            grad.a += delta.transpose() * u;
            let delta_sum = delta.row_sum().transpose();
            grad.b += &delta_sum * g.transpose();
            grad.bias += delta_sum;
        }
        (loss, grad)
    }
}

fn softplus(x: f64) -> f64 {
    if x > 30.0 { x } else { x.exp().ln_1p() }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// A fitted inlier classifier.
#[derive(Debug, Clone, PartialEq)]
pub struct InlierHead {
    local_mean: DVector<f64>,
    local_scale: DVector<f64>,
    global_mean: DVector<f64>,
    global_scale: DVector<f64>,
    weights: Weights,
    /// Inlier fraction of the training rows (π₁).
    pub inlier_fraction: f64,
    /// Settings it was fitted with.
    pub params: InlierParams,
}

/// Per-column mean and standard deviation (floored at 1e-6) over every row of `mats`.
fn column_stats<'a>(
    mats: impl Iterator<Item = &'a DMatrix<f64>> + Clone,
    d: usize,
) -> (DVector<f64>, DVector<f64>) {
    let mut n = 0usize;
    let mut sum = DVector::zeros(d);
    for m in mats.clone() {
        sum += m.row_sum().transpose();
        n += m.nrows();
    }
    let mean = sum / n.max(1) as f64;
    let mut sq = DVector::<f64>::zeros(d);
    for m in mats {
        for r in m.row_iter() {
            for (j, v) in r.iter().enumerate() {
                sq[j] += (v - mean[j]).powi(2);
            }
        }
    }
    let scale = sq.map(|v| (v / n.max(1) as f64).sqrt().max(1e-6));
    (mean, scale)
}

impl InlierHead {
    /// Fits the head on `views`. `None` without views, with views of mismatched widths, with
    /// non-finite features, or when the rows are all inliers or all outliers (nothing to learn).
    pub fn fit(views: &[InlierView], params: &InlierParams) -> Option<Self> {
        let first = views.first()?;
        let (dl, dg) = (first.local.ncols(), first.global.len());
        if dl == 0
            || params.hidden == 0
            || views.iter().any(|v| {
                v.local.ncols() != dl
                    || v.global.len() != dg
                    || v.labels.len() != v.local.nrows()
                    || v.local
                        .iter()
                        .chain(v.global.iter())
                        .any(|x| !x.is_finite())
            })
        {
            return None;
        }
        let rows: usize = views.iter().map(|v| v.labels.len()).sum();
        let positives = views.iter().flat_map(|v| &v.labels).filter(|&&y| y).count();
        if positives == 0 || positives == rows {
            return None;
        }
        let pi = positives as f64 / rows as f64;
        let kappa = [0.5 / (1.0 - pi), 0.5 / pi];
        let (local_mean, local_scale) = column_stats(views.iter().map(|v| &v.local), dl);
        let globals: Vec<DMatrix<f64>> = views
            .iter()
            .map(|v| DMatrix::from_row_slice(1, dg, v.global.as_slice()))
            .collect();
        let (global_mean, global_scale) = column_stats(globals.iter(), dg);
        let standardised: Vec<(DMatrix<f64>, DVector<f64>)> = views
            .iter()
            .map(|v| {
                (
                    standardise_rows(&v.local, &local_mean, &local_scale),
                    (&v.global - &global_mean).component_div(&global_scale),
                )
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let h = params.hidden;
        let he = Normal::new(0.0, (2.0 / (dl + dg) as f64).sqrt()).ok()?;
        let out = Normal::new(0.0, (1.0 / h as f64).sqrt()).ok()?;
        let mut weights = Weights {
            a: DMatrix::from_fn(h, dl, |_, _| he.sample(&mut rng)),
            b: DMatrix::from_fn(h, dg, |_, _| he.sample(&mut rng)),
            bias: DVector::zeros(h),
            c: DVector::from_fn(h, |_, _| out.sample(&mut rng)),
            d: 0.0,
        };
        let mut theta = weights.flat();
        let (mut m, mut v) = (vec![0.0; theta.len()], vec![0.0; theta.len()]);
        let (b1, b2) = (0.9f64, 0.999f64);
        let mut order: Vec<usize> = (0..views.len()).collect();
        let mut step = 0i32;
        for _ in 0..params.epochs {
            order.shuffle(&mut rng);
            for batch in order.chunks(params.batch_views.max(1)) {
                let set: Vec<_> = batch
                    .iter()
                    .map(|&i| {
                        (
                            &standardised[i].0,
                            &standardised[i].1,
                            views[i].labels.as_slice(),
                        )
                    })
                    .collect();
                let batch_rows: usize = batch.iter().map(|&i| views[i].labels.len()).sum();
                let (_, grad) = weights.loss_and_gradient(&set, kappa, batch_rows.max(1) as f64);
                step += 1;
                let (c1, c2) = (1.0 - b1.powi(step), 1.0 - b2.powi(step));
                for ((t, g), (mi, vi)) in theta
                    .iter_mut()
                    .zip(grad.flat())
                    .zip(m.iter_mut().zip(v.iter_mut()))
                {
                    *mi = b1 * *mi + (1.0 - b1) * g;
                    *vi = b2 * *vi + (1.0 - b2) * g * g;
                    *t -= params.learning_rate * (*mi / c1) / ((*vi / c2).sqrt() + 1e-8);
                }
                weights.set_flat(&theta);
            }
        }
        if theta.iter().any(|t| !t.is_finite()) {
            return None;
        }
        Some(Self {
            local_mean,
            local_scale,
            global_mean,
            global_scale,
            weights,
            inlier_fraction: pi,
            params: *params,
        })
    }

    /// The inlier logits s of one view's correspondences; `None` for features of the wrong width
    /// or non-finite ones.
    pub fn logits(&self, local: &DMatrix<f64>, global: &DVector<f64>) -> Option<DVector<f64>> {
        if local.ncols() != self.local_mean.len()
            || global.len() != self.global_mean.len()
            || local.iter().chain(global.iter()).any(|x| !x.is_finite())
        {
            return None;
        }
        let u = standardise_rows(local, &self.local_mean, &self.local_scale);
        let g = (global - &self.global_mean).component_div(&self.global_scale);
        Some(self.weights.forward(&u, &g).1)
    }

    /// The GR estimate `target_from_source` from raw correspondences `[p; q; …]` (K × ≥ 6) and
    /// their features: weighted Procrustes with wᵢ = σ(sᵢ), zeroed below
    /// [`InlierParams::min_weight`]. Fails with the Procrustes' error when fewer than three
    /// correspondences keep a weight.
    pub fn estimate(
        &self,
        raw: &DMatrix<f64>,
        local: &DMatrix<f64>,
        global: &DVector<f64>,
    ) -> Result<Isometry3<f64>, RegistrationError> {
        let logits = self
            .logits(local, global)
            .filter(|l| l.len() == raw.nrows() && raw.ncols() >= 6)
            .ok_or_else(|| RegistrationError::Degenerate {
                stage: "inlier weights",
                detail: format!(
                    "features of {}×{} do not fit the head ({} local values) or are not finite",
                    local.nrows(),
                    local.ncols(),
                    self.local_mean.len()
                ),
            })?;
        let weights: Vec<f64> = logits
            .iter()
            .map(|&s| {
                let w = sigmoid(s);
                if w >= self.params.min_weight { w } else { 0.0 }
            })
            .collect();
        let source: Vec<Point3<f64>> = raw
            .row_iter()
            .map(|r| Point3::new(r[0], r[1], r[2]))
            .collect();
        let target: Vec<Point3<f64>> = raw
            .row_iter()
            .map(|r| Point3::new(r[3], r[4], r[5]))
            .collect();
        weighted_procrustes(&source, &target, Some(&weights))
    }
}

fn standardise_rows(m: &DMatrix<f64>, mean: &DVector<f64>, scale: &DVector<f64>) -> DMatrix<f64> {
    let mut out = m.clone();
    for mut row in out.row_iter_mut() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (*v - mean[j]) / scale[j];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use rand::Rng;

    use super::*;

    fn synthetic_views(n: usize, k: usize, seed: u64) -> Vec<InlierView> {
        // The label is a function of local and global together (x₀ + g₀ > 0): the head must use
        // both inputs to separate it.
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let global = DVector::from_fn(5, |_, _| rng.random_range(-1.0..1.0));
                let local = DMatrix::from_fn(k, 3, |_, _| rng.random_range(-1.0..1.0));
                let labels = local
                    .row_iter()
                    .map(|r| r[0] + 0.8 * global[0] > 0.0)
                    .collect();
                InlierView {
                    local,
                    global,
                    labels,
                }
            })
            .collect()
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let views = synthetic_views(3, 6, 1);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let normal = Normal::new(0.0, 0.7).unwrap();
        let w = Weights {
            a: DMatrix::from_fn(4, 3, |_, _| normal.sample(&mut rng)),
            b: DMatrix::from_fn(4, 5, |_, _| normal.sample(&mut rng)),
            bias: DVector::from_fn(4, |_, _| normal.sample(&mut rng)),
            c: DVector::from_fn(4, |_, _| normal.sample(&mut rng)),
            d: 0.3,
        };
        let set: Vec<_> = views
            .iter()
            .map(|v| (&v.local, &v.global, v.labels.as_slice()))
            .collect();
        let kappa = [0.7, 1.9];
        let (_, grad) = w.loss_and_gradient(&set, kappa, 18.0);
        let theta = w.flat();
        let analytic = grad.flat();
        let h = 1e-6;
        for j in 0..theta.len() {
            let mut plus = w.clone();
            let mut minus = w.clone();
            let mut t = theta.clone();
            t[j] += h;
            plus.set_flat(&t);
            t[j] -= 2.0 * h;
            minus.set_flat(&t);
            let numeric = (plus.loss_and_gradient(&set, kappa, 18.0).0
                - minus.loss_and_gradient(&set, kappa, 18.0).0)
                / (2.0 * h);
            assert!(
                (numeric - analytic[j]).abs() <= 1e-6 * (1.0 + numeric.abs()),
                "parameter {j}: finite difference {numeric}, closed form {}",
                analytic[j]
            );
        }
    }

    #[test]
    fn learns_a_label_that_needs_the_global_feature() {
        let train = synthetic_views(200, 16, 3);
        let params = InlierParams {
            epochs: 60,
            learning_rate: 3e-3,
            ..InlierParams::default()
        };
        let head = InlierHead::fit(&train, &params).expect("fits");
        let test = synthetic_views(50, 16, 4);
        let (mut right, mut total) = (0usize, 0usize);
        for v in &test {
            let s = head.logits(&v.local, &v.global).expect("logits");
            for (si, &y) in s.iter().zip(&v.labels) {
                right += usize::from((*si > 0.0) == y);
                total += 1;
            }
        }
        let accuracy = right as f64 / total as f64;
        assert!(accuracy > 0.95, "held-out accuracy {accuracy}");
        // Deterministic for a seed.
        let again = InlierHead::fit(&train, &params).expect("fits");
        assert_eq!(again, head);
    }

    #[test]
    fn refuses_what_it_cannot_learn_from() {
        let mut views = synthetic_views(4, 5, 5);
        for v in &mut views {
            v.labels.iter_mut().for_each(|y| *y = true);
        }
        assert!(InlierHead::fit(&views, &InlierParams::default()).is_none());
        let mut views = synthetic_views(4, 5, 5);
        views[2].global[1] = f64::NAN;
        assert!(InlierHead::fit(&views, &InlierParams::default()).is_none());
        assert!(InlierHead::fit(&[], &InlierParams::default()).is_none());
    }

    #[test]
    fn estimate_recovers_the_pose_from_weighted_inliers() {
        // Local feature 0 marks the inliers; the head learns it, and the Procrustes of its
        // weights recovers the pose the inliers obey despite 40 % gross outliers.
        let truth = Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 1.1),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.2, -0.1, 0.4)),
        );
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let make = |rng: &mut ChaCha8Rng| {
            let k = 40;
            let mut raw = DMatrix::zeros(k, 7);
            let mut local = DMatrix::zeros(k, 2);
            for r in 0..k {
                let p = Point3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                );
                let inlier = r % 5 >= 2;
                let q = if inlier {
                    truth * p
                } else {
                    Point3::new(
                        rng.random_range(-2.0..2.0),
                        rng.random_range(-2.0..2.0),
                        rng.random_range(-2.0..2.0),
                    )
                };
                for j in 0..3 {
                    raw[(r, j)] = p[j];
                    raw[(r, 3 + j)] = q[j];
                }
                local[(r, 0)] = if inlier { 1.0 } else { -1.0 } + rng.random_range(-0.3..0.3);
                local[(r, 1)] = rng.random_range(-1.0..1.0);
            }
            (raw, local)
        };
        let train: Vec<InlierView> = (0..30)
            .map(|_| {
                let (raw, local) = make(&mut rng);
                InlierView {
                    labels: inlier_labels(&raw, &truth, 0.05),
                    local,
                    global: DVector::from_element(1, rng.random_range(-1.0..1.0)),
                }
            })
            .collect();
        let head = InlierHead::fit(&train, &InlierParams::default()).expect("fits");
        let (raw, local) = make(&mut rng);
        let estimate = head
            .estimate(&raw, &local, &DVector::from_element(1, 0.0))
            .expect("estimate");
        let error = crate::lie::pose_error(&estimate, &truth);
        assert!(error.norm() < 1e-9, "pose error {}", error.norm());
        // Wrong feature width: a named error, not a panic.
        let e = head
            .estimate(&raw, &DMatrix::zeros(40, 3), &DVector::zeros(1))
            .unwrap_err();
        assert!(e.to_string().contains("inlier weights"), "{e}");
    }
}
