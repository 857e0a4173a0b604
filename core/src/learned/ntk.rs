//! Closed-form Jacobians of the head's outputs with respect to the parameters of the Bayesian
//! layers: the tangent features φ(x) = J_f(x)ᵀ of the NTK `k(x, x') = J(x) Σ₀ J(x')ᵀ`
//! (paper eq. in appendix "Efficient computations", DESIGN §3.2).
//!
//! With `y = W₃ a₂ + b₃`, `a₂ = ReLU(z₂)`, `z₂ = W₂ a₁ + b₂`, `a₁ = ReLU(z₁)`, `z₁ = W₁ h + b₁`:
//!
//! ```text
//! ∂y_o/∂W₃[o',j] = δ_oo' a₂_j            ∂y_o/∂b₃[o'] = δ_oo'
//! g₂[j] = W₃[o,j] 1[z₂_j > 0]            ∂y_o/∂W₂[j,k] = g₂[j] a₁_k,   ∂y_o/∂b₂[j] = g₂[j]
//! g₁[i] = (Σ_j g₂[j] W₂[j,i]) 1[z₁_i > 0] ∂y_o/∂W₁[i,k] = g₁[i] h_k,    ∂y_o/∂b₁[i] = g₁[i]
//! ```
//!
//! Parameters are ordered layer by layer from the earliest Bayesian layer, each as its weights
//! row-major then its bias — the order [`perturb_parameter`] uses, which the finite-difference
//! tests rely on.
//!
//! The prior over the Bayesian parameters is `N(0, σ₀² diag(λ_l))` with one relative variance λ_l
//! per layer ([`LayerWeights`]; λ₃ = 1, the overall scale being σ₀²) — the per-layer weight
//! variances of the NTK parametrisation (Jacot et al. 2018; Lee et al. 2019). The kernel becomes
//! `k = Σ_l λ_l J_l J_lᵀ`; [`tangent_features`] returns `diag(√λ) Jᵀ`, [`TangentSummary`] holds the
//! gates scaled by √λ, so every form of the posterior sees the same kernel.

use nalgebra::DVector;

use super::network::{HeadActivations, OUTPUT_DIM, Regressor};

/// Which of the head's layers are treated as Bayesian (the rest is a fixed feature extractor).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum BayesianLayers {
    /// H3 only: 6 × 16 + 6 = 102 parameters (weight-space posterior with the paper's data sizes).
    Last,
    /// H2 and H3: 2166 parameters (function space for fewer training views than that).
    LastTwo,
    /// H1, H2, H3: 47 350 parameters (function space).
    Head,
}

impl BayesianLayers {
    /// Index in `net.head` of the first Bayesian layer.
    fn first(self) -> usize {
        match self {
            Self::Last => 2,
            Self::LastTwo => 1,
            Self::Head => 0,
        }
    }

    /// P, the number of Bayesian parameters.
    pub fn parameter_count(self, net: &Regressor) -> usize {
        net.head[self.first()..]
            .iter()
            .map(super::network::Dense::parameter_count)
            .sum()
    }

    /// The name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Last => "last",
            Self::LastTwo => "last-two",
            Self::Head => "head",
        }
    }
}

/// The prior variance of H1's and H2's parameters relative to H3's (λ₁, λ₂; λ₃ = 1): the prior
/// is `N(0, σ₀² diag(λ_l))` (module docs). Unit weights are the plain NTK `J Jᵀ`; a layer that is
/// not Bayesian ignores its weight.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LayerWeights {
    /// λ₁, for H1 (352 → 128).
    pub h1: f64,
    /// λ₂, for H2 (128 → 16).
    pub h2: f64,
}

impl LayerWeights {
    /// λ₁ = λ₂ = 1: the plain NTK (every model file before the weights were stored).
    pub const UNIT: Self = Self { h1: 1.0, h2: 1.0 };

    /// Whether both are positive and finite.
    pub fn is_valid(&self) -> bool {
        [self.h1, self.h2].iter().all(|w| w.is_finite() && *w > 0.0)
    }
}

impl Default for LayerWeights {
    fn default() -> Self {
        Self::UNIT
    }
}

/// φ_o(x) = √λ ⊙ J_o(x)ᵀ for every output o: `OUTPUT_DIM` vectors of length P.
pub fn tangent_features(
    net: &Regressor,
    act: &HeadActivations,
    layers: BayesianLayers,
    weights: LayerWeights,
) -> [Vec<f64>; OUTPUT_DIM] {
    let [h1, h2, h3] = &net.head;
    let (s1, s2) = (weights.h1.sqrt(), weights.h2.sqrt());
    std::array::from_fn(|o| {
        let mut phi = Vec::with_capacity(layers.parameter_count(net));
        // g₂ = ∂y_o/∂z₂ and g₁ = ∂y_o/∂z₁, needed only for the deeper layers.
        let g2: DVector<f64> = DVector::from_fn(h2.outputs(), |j, _| {
            if act.z2[j] > 0.0 { h3.w[(o, j)] } else { 0.0 }
        });
        if layers == BayesianLayers::Head {
            let back = h2.w.transpose() * &g2;
            let g1 = DVector::from_fn(h1.outputs(), |i, _| {
                if act.z1[i] > 0.0 { s1 * back[i] } else { 0.0 }
            });
            for i in 0..h1.outputs() {
                phi.extend(act.global.iter().map(|h| g1[i] * h));
            }
            phi.extend(g1.iter());
        }
        if layers != BayesianLayers::Last {
            for j in 0..h2.outputs() {
                phi.extend(act.a1.iter().map(|a| s2 * g2[j] * a));
            }
            phi.extend(g2.iter().map(|g| s2 * g));
        }
        for o2 in 0..h3.outputs() {
            if o2 == o {
                phi.extend(act.a2.iter());
            } else {
                phi.extend(std::iter::repeat_n(0.0, h3.inputs()));
            }
        }
        phi.extend((0..h3.outputs()).map(|o2| if o2 == o { 1.0 } else { 0.0 }));
        phi
    })
}

/// Adds `delta` to Bayesian parameter `index` (in [`tangent_features`]' order) of `net`.
/// Returns false when `index` is out of range.
pub fn perturb_parameter(
    net: &mut Regressor,
    layers: BayesianLayers,
    mut index: usize,
    delta: f64,
) -> bool {
    for layer in &mut net.head[layers.first()..] {
        let (rows, cols) = layer.w.shape();
        if index < rows * cols {
            layer.w[(index / cols, index % cols)] += delta;
            return true;
        }
        index -= rows * cols;
        if index < rows {
            layer.b[index] += delta;
            return true;
        }
        index -= rows;
    }
    false
}

/// What the closed-form NTK needs of one input: the activations and the back-propagated gates
/// `g₂ = ∂y_o/∂z₂`, `g₁ = ∂y_o/∂z₁` per output, scaled by √λ₂ and √λ₁ — `O(352 + 6 · 144)` numbers
/// instead of the P-long φ (47 350 for the whole head).
#[derive(Debug, Clone, PartialEq)]
pub struct TangentSummary {
    /// h (352).
    pub global: DVector<f64>,
    /// a₁ (128).
    pub a1: DVector<f64>,
    /// a₂ (16).
    pub a2: DVector<f64>,
    /// √λ₁ g₁ per output (128 each; empty unless the whole head is Bayesian).
    pub g1: Vec<DVector<f64>>,
    /// √λ₂ g₂ per output (16 each; empty for the last layer only).
    pub g2: Vec<DVector<f64>>,
}

impl TangentSummary {
    /// Summarises `act` for the kernel over `layers` with the layers' relative prior variances.
    pub fn new(
        net: &Regressor,
        act: &HeadActivations,
        layers: BayesianLayers,
        weights: LayerWeights,
    ) -> Self {
        let [_, h2, h3] = &net.head;
        let (s1, s2) = (weights.h1.sqrt(), weights.h2.sqrt());
        let mut g1 = Vec::new();
        let mut g2 = Vec::new();
        if layers != BayesianLayers::Last {
            for o in 0..OUTPUT_DIM {
                let g = DVector::from_fn(h2.outputs(), |j, _| {
                    if act.z2[j] > 0.0 { h3.w[(o, j)] } else { 0.0 }
                });
                if layers == BayesianLayers::Head {
                    let back = h2.w.transpose() * &g;
                    g1.push(DVector::from_fn(back.len(), |i, _| {
                        if act.z1[i] > 0.0 { s1 * back[i] } else { 0.0 }
                    }));
                }
                g2.push(g * s2);
            }
        }
        Self {
            global: act.global.clone(),
            a1: act.a1.clone(),
            a2: act.a2.clone(),
            g1,
            g2,
        }
    }
}

/// The NTK of output `o` without the prior scale, `J_o(x) diag(λ) J_o(x')ᵀ`, in closed form:
///
/// ```text
/// k_o = (a₂·a₂' + 1)  [+ λ₂ (g₂·g₂')(a₁·a₁' + 1)  if H2 is Bayesian]  [+ λ₁ (g₁·g₁')(h·h' + 1)  if H1 is]
/// ```
///
/// (the λ are inside the summaries' gates).
///
/// equal to the dot product of [`tangent_features`] (tested), at the cost of a few dot products.
pub fn ntk_kernel(a: &TangentSummary, b: &TangentSummary, o: usize) -> f64 {
    let mut k = a.a2.dot(&b.a2) + 1.0;
    if let (Some(ga), Some(gb)) = (a.g2.get(o), b.g2.get(o)) {
        k += ga.dot(gb) * (a.a1.dot(&b.a1) + 1.0);
    }
    if let (Some(ga), Some(gb)) = (a.g1.get(o), b.g1.get(o)) {
        k += ga.dot(gb) * (a.global.dot(&b.global) + 1.0);
    }
    k
}
