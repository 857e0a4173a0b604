//! Training the regressor with candle (CPU): the same network as [`super::network`], MSE on the
//! standardised (ω, t) outputs (paper §IV-A), AdamW with a cosine learning-rate decay.
//!
//! Deterministic for a seed: the initial weights (PyTorch's `Linear` default, U(±1/√fan_in))
//! and the batch order come from a seeded ChaCha8 stream rather than candle's unseeded RNG, and
//! candle's CPU kernels do not split reductions across threads nondeterministically (tested).
//! Pure computation: progress is reported through a callback, files are the caller's.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use nalgebra::{DMatrix, DVector};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use super::examples::{EpochReport, Examples, TrainParams};
use super::network::{Dense, INPUT_DIM, OUTPUT_DIM, Regressor, layer_shapes};

/// Why training failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// No training views, or inputs of different shapes.
    #[error("training data: {0}")]
    Data(String),
    /// candle reported an error.
    #[error("candle: {0}")]
    Candle(candle_core::Error),
    /// The loss became NaN or infinite.
    #[error("the training loss diverged at epoch {epoch} (got {loss})")]
    Diverged {
        /// Epoch.
        epoch: usize,
        /// Loss value.
        loss: f64,
    },
}

// Not `#[from]`: that would also make the inner error the `source()`, and a chain printed with
// `{:#}` would say its message twice.
impl From<candle_core::Error> for TrainError {
    fn from(e: candle_core::Error) -> Self {
        Self::Candle(e)
    }
}

struct Layer {
    w: Var,
    b: Var,
}

fn linear(x: &Tensor, l: &Layer) -> candle_core::Result<Tensor> {
    x.matmul(&l.w.as_tensor().t()?)?
        .broadcast_add(l.b.as_tensor())
}

/// The candle twin of [`Regressor::forward`] for a batch `(B, K, 7)` → `(B, 6)`.
fn forward(layers: &[Layer], x: &Tensor) -> candle_core::Result<Tensor> {
    let (b, k, _) = x.dims3()?;
    let mut h = x.reshape((b * k, INPUT_DIM))?;
    let mut pooled = Vec::with_capacity(6);
    for l in &layers[..3] {
        h = linear(&h, l)?.relu()?;
        let width = h.dim(1)?;
        let per_view = h.reshape((b, k, width))?;
        pooled.push(per_view.max(1)?);
        pooled.push(per_view.mean(1)?);
    }
    let g = Tensor::cat(&pooled, 1)?;
    let a1 = linear(&g, &layers[3])?.relu()?;
    let a2 = linear(&a1, &layers[4])?.relu()?;
    linear(&a2, &layers[5])
}

fn batch_tensor(examples: &Examples, idx: &[usize]) -> candle_core::Result<(Tensor, Tensor)> {
    let k = examples.inputs[idx[0]].nrows();
    let mut x = Vec::with_capacity(idx.len() * k * INPUT_DIM);
    let mut y = Vec::with_capacity(idx.len() * OUTPUT_DIM);
    for &i in idx {
        let m = &examples.inputs[i];
        for r in 0..k {
            x.extend((0..INPUT_DIM).map(|c| m[(r, c)] as f32));
        }
        y.extend(examples.targets[i].iter().map(|&v| v as f32));
    }
    Ok((
        Tensor::from_vec(x, (idx.len(), k, INPUT_DIM), &Device::Cpu)?,
        Tensor::from_vec(y, (idx.len(), OUTPUT_DIM), &Device::Cpu)?,
    ))
}

fn check(examples: &Examples, what: &str) -> Result<(), TrainError> {
    if examples.inputs.len() != examples.targets.len() {
        return Err(TrainError::Data(format!(
            "{what}: inputs and targets differ in count"
        )));
    }
    if let Some(first) = examples.inputs.first()
        && examples
            .inputs
            .iter()
            .any(|m| m.shape() != first.shape() || m.ncols() != INPUT_DIM || m.nrows() == 0)
    {
        return Err(TrainError::Data(format!(
            "{what}: every view needs the same K × {INPUT_DIM} correspondence matrix"
        )));
    }
    Ok(())
}

fn mean_loss(layers: &[Layer], examples: &Examples) -> Result<f64, TrainError> {
    if examples.inputs.is_empty() {
        return Ok(f64::NAN);
    }
    let idx: Vec<usize> = (0..examples.inputs.len()).collect();
    let mut total = 0.0;
    for chunk in idx.chunks(64) {
        let (x, y) = batch_tensor(examples, chunk)?;
        let loss = candle_nn::loss::mse(&forward(layers, &x)?, &y)?.to_scalar::<f32>()?;
        total += f64::from(loss) * chunk.len() as f64;
    }
    Ok(total / examples.inputs.len() as f64)
}

/// Trains on `train` (and reports the loss on `validation` each epoch) and returns the weights.
pub fn train(
    train: &Examples,
    validation: &Examples,
    params: &TrainParams,
    on_epoch: &mut dyn FnMut(EpochReport),
) -> Result<Regressor, TrainError> {
    check(train, "training set")?;
    check(validation, "validation set")?;
    if train.inputs.is_empty() {
        return Err(TrainError::Data("no training views".into()));
    }
    if params.batch_size == 0 || params.epochs == 0 {
        return Err(TrainError::Data(
            "epochs and batch size must be positive".into(),
        ));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut layers = Vec::with_capacity(6);
    for (_, rows, cols) in layer_shapes() {
        let bound = 1.0 / (cols as f32).sqrt();
        let w: Vec<f32> = (0..rows * cols)
            .map(|_| rng.random_range(-bound..bound))
            .collect();
        let b: Vec<f32> = (0..rows).map(|_| rng.random_range(-bound..bound)).collect();
        layers.push(Layer {
            w: Var::from_tensor(&Tensor::from_vec(w, (rows, cols), &Device::Cpu)?)?,
            b: Var::from_tensor(&Tensor::from_vec(b, rows, &Device::Cpu)?)?,
        });
    }
    let vars: Vec<Var> = layers
        .iter()
        .flat_map(|l| [l.w.clone(), l.b.clone()])
        .collect();
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: params.learning_rate,
            weight_decay: params.weight_decay,
            ..ParamsAdamW::default()
        },
    )?;
    let mut order: Vec<usize> = (0..train.inputs.len()).collect();
    let steps_per_epoch = order.len().div_ceil(params.batch_size);
    let total_steps = (steps_per_epoch * params.epochs) as f64;
    let mut step = 0usize;
    for epoch in 1..=params.epochs {
        order.shuffle(&mut rng);
        let mut sum = 0.0;
        for chunk in order.chunks(params.batch_size) {
            let progress = step as f64 / total_steps;
            let floor = 0.05 * params.learning_rate;
            opt.set_learning_rate(
                floor
                    + (params.learning_rate - floor)
                        * 0.5
                        * (1.0 + (std::f64::consts::PI * progress).cos()),
            );
            let (x, y) = batch_tensor(train, chunk)?;
            let loss = candle_nn::loss::mse(&forward(&layers, &x)?, &y)?;
            opt.backward_step(&loss)?;
            sum += f64::from(loss.to_scalar::<f32>()?);
            step += 1;
        }
        let train_loss = sum / steps_per_epoch as f64;
        if !train_loss.is_finite() {
            return Err(TrainError::Diverged {
                epoch,
                loss: train_loss,
            });
        }
        on_epoch(EpochReport {
            epoch,
            train_loss,
            validation_loss: mean_loss(&layers, validation)?,
        });
    }
    to_regressor(&layers)
}

fn to_regressor(layers: &[Layer]) -> Result<Regressor, TrainError> {
    let dense = |l: &Layer| -> Result<Dense, TrainError> {
        let w = l.w.as_tensor().to_dtype(DType::F64)?.to_vec2::<f64>()?;
        let b = l.b.as_tensor().to_dtype(DType::F64)?.to_vec1::<f64>()?;
        let rows = w.len();
        let cols = w.first().map_or(0, Vec::len);
        Ok(Dense {
            w: DMatrix::from_fn(rows, cols, |i, j| w[i][j]),
            b: DVector::from_vec(b),
        })
    };
    let d: Vec<Dense> = layers.iter().map(dense).collect::<Result<_, _>>()?;
    let mut it = d.into_iter();
    let mut next = || {
        it.next()
            .ok_or_else(|| TrainError::Data("layer missing".into()))
    };
    let encoder = [next()?, next()?, next()?];
    let head = [next()?, next()?, next()?];
    Regressor::new(encoder, head).map_err(|e| TrainError::Data(e.to_string()))
}

/// The candle forward pass of `net` on one view, for testing the two implementations agree.
pub fn candle_forward(net: &Regressor, input: &DMatrix<f64>) -> Result<Vec<f64>, TrainError> {
    let layers: Vec<Layer> = net
        .layers()
        .map(|d| -> candle_core::Result<Layer> {
            let w: Vec<f32> = (0..d.w.nrows())
                .flat_map(|i| (0..d.w.ncols()).map(move |j| (i, j)))
                .map(|(i, j)| d.w[(i, j)] as f32)
                .collect();
            let b: Vec<f32> = d.b.iter().map(|&v| v as f32).collect();
            Ok(Layer {
                w: Var::from_tensor(&Tensor::from_vec(w, d.w.shape(), &Device::Cpu)?)?,
                b: Var::from_tensor(&Tensor::from_vec(b, d.b.len(), &Device::Cpu)?)?,
            })
        })
        .collect::<candle_core::Result<_>>()?;
    let examples = Examples {
        inputs: vec![input.clone()],
        targets: vec![[0.0; OUTPUT_DIM]],
    };
    let (x, _) = batch_tensor(&examples, &[0])?;
    let y = forward(&layers, &x)?
        .to_dtype(DType::F64)?
        .to_vec2::<f64>()?;
    Ok(y.into_iter().next().unwrap_or_default())
}
