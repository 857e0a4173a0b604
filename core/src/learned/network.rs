//! The regressor's network (paper Tab. III, DESIGN §3.1) as plain `f64` matrices: the forward
//! pass the online path runs and the activations the NTK Jacobians need.
//!
//! ```text
//! correspondence c_i ∈ ℝ⁷ ─ E1 7→32 ─ ReLU ─ E2 32→64 ─ ReLU ─ E3 64→80 ─ ReLU      (shared, per i)
//!                               │max,mean        │max,mean         │max,mean       (pool over i)
//!                               └──────── concat: 2·(32+64+80) = 352 = h ──────────┘
//! h ─ H1 352→128 ─ ReLU ─ H2 128→16 ─ ReLU ─ H3 16→6 = [ω (3); t (3)]   (standardised units)
//! ```
//!
//! Training runs in candle ([`super::train`]); this hand-written copy exists because the GP needs
//! the head's pre-activations and closed-form parameter Jacobians (not a framework's autograd,
//! which costs one backward pass per output, TOOLCHAIN.md), because the 1 kHz-adjacent online path
//! should not share rayon's pool with a tensor library's thread heuristics, and because a second
//! implementation is the reference the candle model is tested against.

use nalgebra::{DMatrix, DVector};

/// Features per correspondence: source point (sensor frame, m), matched target point
/// (partition frame, m), FPFH distance of the match / 100.
pub const INPUT_DIM: usize = 7;
/// Widths of the shared per-correspondence encoder layers.
pub const ENCODER_WIDTHS: [usize; 3] = [32, 64, 80];
/// Width of the pooled global feature: max and mean of every encoder layer.
pub const GLOBAL_DIM: usize = 2 * (ENCODER_WIDTHS[0] + ENCODER_WIDTHS[1] + ENCODER_WIDTHS[2]);
/// Widths of the head: 352 → 128 → 16 → 6 (paper Tab. III).
pub const HEAD_WIDTHS: [usize; 3] = [128, 16, OUTPUT_DIM];
/// Outputs: rotation vector ω (3) then translation t (3), standardised ([`super::OutputCoding`]).
pub const OUTPUT_DIM: usize = 6;

const _: () = assert!(GLOBAL_DIM == 352);

/// One fully connected layer `z = W x + b`, `W` of shape out × in.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    /// Weights, out × in.
    pub w: DMatrix<f64>,
    /// Bias, out.
    pub b: DVector<f64>,
}

impl Dense {
    /// Input width.
    pub fn inputs(&self) -> usize {
        self.w.ncols()
    }

    /// Output width.
    pub fn outputs(&self) -> usize {
        self.w.nrows()
    }

    /// Number of parameters (weights then bias).
    pub fn parameter_count(&self) -> usize {
        self.w.len() + self.b.len()
    }

    fn apply(&self, x: &DVector<f64>) -> DVector<f64> {
        &self.w * x + &self.b
    }
}

/// The whole network's parameters. Layer shapes are checked by [`Regressor::new`].
#[derive(Debug, Clone, PartialEq)]
pub struct Regressor {
    /// E1, E2, E3.
    pub encoder: [Dense; 3],
    /// H1, H2, H3 (H3's rows 0–2 are the ω head, rows 3–5 the t head).
    pub head: [Dense; 3],
}

/// A layer of the wrong shape.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "layer {layer} has weights {got_rows}×{got_cols} and bias {got_bias}, expected {rows}×{cols} and {rows}"
)]
pub struct ShapeError {
    /// The layer's name (`encoder.0` … `head.2`).
    pub layer: String,
    /// Expected output width.
    pub rows: usize,
    /// Expected input width.
    pub cols: usize,
    /// Rows found.
    pub got_rows: usize,
    /// Columns found.
    pub got_cols: usize,
    /// Bias length found.
    pub got_bias: usize,
}

/// Expected (out, in) of every layer, encoder then head, with its name.
pub fn layer_shapes() -> [(&'static str, usize, usize); 6] {
    [
        ("encoder.0", ENCODER_WIDTHS[0], INPUT_DIM),
        ("encoder.1", ENCODER_WIDTHS[1], ENCODER_WIDTHS[0]),
        ("encoder.2", ENCODER_WIDTHS[2], ENCODER_WIDTHS[1]),
        ("head.0", HEAD_WIDTHS[0], GLOBAL_DIM),
        ("head.1", HEAD_WIDTHS[1], HEAD_WIDTHS[0]),
        ("head.2", HEAD_WIDTHS[2], HEAD_WIDTHS[1]),
    ]
}

/// The head's intermediate values for one input, what the NTK Jacobians are made of.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadActivations {
    /// Global feature h (352).
    pub global: DVector<f64>,
    /// H1 pre-activation (128).
    pub z1: DVector<f64>,
    /// ReLU(z1).
    pub a1: DVector<f64>,
    /// H2 pre-activation (16).
    pub z2: DVector<f64>,
    /// ReLU(z2).
    pub a2: DVector<f64>,
    /// Output (6, standardised).
    pub output: DVector<f64>,
}

fn relu(v: &DVector<f64>) -> DVector<f64> {
    v.map(|x| x.max(0.0))
}

impl Regressor {
    /// Checks every layer's shape against [`layer_shapes`].
    pub fn new(encoder: [Dense; 3], head: [Dense; 3]) -> Result<Self, ShapeError> {
        let net = Self { encoder, head };
        for ((name, rows, cols), layer) in layer_shapes().into_iter().zip(net.layers()) {
            if layer.w.nrows() != rows || layer.w.ncols() != cols || layer.b.len() != rows {
                return Err(ShapeError {
                    layer: name.to_string(),
                    rows,
                    cols,
                    got_rows: layer.w.nrows(),
                    got_cols: layer.w.ncols(),
                    got_bias: layer.b.len(),
                });
            }
        }
        Ok(net)
    }

    /// The six layers, encoder first.
    pub fn layers(&self) -> impl Iterator<Item = &Dense> {
        self.encoder.iter().chain(self.head.iter())
    }

    /// The pooled global feature of `correspondences` (one row per correspondence, already
    /// normalised by [`super::InputNormalizer`]): max and mean of every encoder layer's ReLU output
    /// over the rows, concatenated `[max₁, mean₁, max₂, mean₂, max₃, mean₃]`. `None` for no rows.
    pub fn global_feature(&self, correspondences: &DMatrix<f64>) -> Option<DVector<f64>> {
        self.encode(correspondences).map(|(_, global)| global)
    }

    /// The encoder's per-correspondence output (ReLU of E3, one row of 80 per correspondence) and
    /// the pooled global feature ([`Self::global_feature`]): what the GR baseline's inlier head
    /// reads (PointNet-segmentation style, local feature beside the global one). `None` for no
    /// rows or rows of the wrong width.
    pub fn encode(&self, correspondences: &DMatrix<f64>) -> Option<(DMatrix<f64>, DVector<f64>)> {
        let n = correspondences.nrows();
        if n == 0 || correspondences.ncols() != INPUT_DIM {
            return None;
        }
        let mut pooled = Vec::with_capacity(GLOBAL_DIM);
        let mut x = correspondences.clone();
        for layer in &self.encoder {
            // Rows are correspondences: Z = X Wᵀ + 1 bᵀ.
            let mut z = &x * layer.w.transpose();
            for mut row in z.row_iter_mut() {
                for (v, b) in row.iter_mut().zip(layer.b.iter()) {
                    *v = (*v + b).max(0.0);
                }
            }
            for col in z.column_iter() {
                pooled.push(col.max());
            }
            for col in z.column_iter() {
                pooled.push(col.sum() / n as f64);
            }
            x = z;
        }
        // The concatenation order above is per layer [max…, mean…]; see the diagram.
        Some((x, DVector::from_vec(pooled)))
    }

    /// The head applied to a global feature.
    pub fn head_forward(&self, global: DVector<f64>) -> HeadActivations {
        let z1 = self.head[0].apply(&global);
        let a1 = relu(&z1);
        let z2 = self.head[1].apply(&a1);
        let a2 = relu(&z2);
        let output = self.head[2].apply(&a2);
        HeadActivations {
            global,
            z1,
            a1,
            z2,
            a2,
            output,
        }
    }

    /// Encoder and head: the standardised output for `correspondences`, `None` for no rows.
    pub fn forward(&self, correspondences: &DMatrix<f64>) -> Option<HeadActivations> {
        self.global_feature(correspondences)
            .map(|g| self.head_forward(g))
    }
}
