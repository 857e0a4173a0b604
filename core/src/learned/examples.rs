//! What training takes and reports — hyper-parameters, examples, per-epoch figures — as plain
//! data: the model file records them and the experts' fitting reads them without the training
//! backend (candle, behind the `train` feature: [`super::train`]).

use nalgebra::DMatrix;

use super::network::OUTPUT_DIM;

/// Training hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainParams {
    /// Passes over the training set.
    pub epochs: usize,
    /// Views per optimiser step.
    pub batch_size: usize,
    /// Initial learning rate (decays by a cosine to 5 % of it).
    pub learning_rate: f64,
    /// AdamW's decoupled weight decay.
    pub weight_decay: f64,
    /// Seed of the initial weights and the batch order.
    pub seed: u64,
}

impl Default for TrainParams {
    fn default() -> Self {
        Self {
            epochs: 100,
            batch_size: 16,
            learning_rate: 2e-3,
            weight_decay: 1e-4,
            seed: 0,
        }
    }
}

/// One epoch's figures, for progress reporting.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct EpochReport {
    /// 1-based epoch.
    pub epoch: usize,
    /// Mean training loss over the epoch's batches.
    pub train_loss: f64,
    /// Loss on the validation views after the epoch (NaN without validation views).
    pub validation_loss: f64,
}

/// Normalised inputs (one `K × 7` matrix per view, all with the same K) and their standardised
/// targets.
#[derive(Debug, Clone, Default)]
pub struct Examples {
    /// Inputs.
    pub inputs: Vec<DMatrix<f64>>,
    /// Targets.
    pub targets: Vec<[f64; OUTPUT_DIM]>,
}
