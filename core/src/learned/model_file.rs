//! An expert on disk: one safetensors file per task mode (`<mode>.safetensors`), readable by
//! candle, PyTorch or any safetensors tool.
//!
//! - Tensors `encoder.{0,1,2}.{weight,bias}` and `head.{0,1,2}.{weight,bias}` (f32, weights out ×
//!   in, as PyTorch's `Linear`): the network.
//! - Tensor `gp.train_global` (f64, N × 352): the pooled global features of the GP's training
//!   views; the posterior is rebuilt from them at load (deterministic, and far smaller than a
//!   P × P or N × N factor for the deeper Bayesian-layer choices).
//! - Metadata key `spirit`: the JSON [`ExpertHeader`] (format name and [`MODEL_VERSION`], mode,
//!   mode count, input parameters and normalisation, output coding, GP configuration, the
//!   calibrated noise, β, and how it was trained).
//!
//! Pure bytes in, bytes out; the CLI reads and writes the files.

use std::collections::HashMap;

use nalgebra::{DMatrix, DVector};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use super::expert::{Expert, ExpertConfig, NOISE_FEATURES};
use super::network::{Dense, GLOBAL_DIM, OUTPUT_DIM, Regressor, ShapeError, layer_shapes};
use crate::task_mode::TaskMode;

/// The `format` field of every expert file.
pub const MODEL_FORMAT: &str = "spirit-regressor";
/// Version of the expert file layout; readers refuse any other.
pub const MODEL_VERSION: u32 = 1;
const METADATA_KEY: &str = "spirit";

/// The JSON header of an expert file: the format, its version and the mixture's size beside
/// the expert's description (flattened: one JSON object, as files have always been written).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExpertHeader {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// [`MODEL_VERSION`] when written.
    pub version: u32,
    /// Number of modes of the mixture the expert belongs to ([`TaskMode::ALL`]`.len()`).
    pub mode_count: usize,
    /// Everything else the header says about the expert.
    #[serde(flatten)]
    pub expert: ExpertConfig,
}

impl ExpertHeader {
    /// The header written for `expert`.
    pub fn of(expert: &Expert) -> Self {
        Self {
            format: MODEL_FORMAT.to_string(),
            version: MODEL_VERSION,
            mode_count: TaskMode::ALL.len(),
            expert: expert.config(),
        }
    }
}

/// Why an expert file could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ModelFileError {
    /// Not a safetensors file, or a cut one.
    #[error("not a readable safetensors file: {0}")]
    Safetensors(String),
    /// No `spirit` metadata.
    #[error("the safetensors file has no `{METADATA_KEY}` metadata: not a spirit expert")]
    MissingHeader,
    /// The header is not valid JSON of the expected shape.
    #[error("the expert header is malformed: {0}")]
    Header(String),
    /// Another format.
    #[error("the file's format is {found:?}, expected {MODEL_FORMAT:?}")]
    Format {
        /// What the file says.
        found: String,
    },
    /// Another version.
    #[error("the expert file is version {found}, this build reads version {MODEL_VERSION}")]
    Version {
        /// What the file says.
        found: u32,
    },
    /// Trained for a mixture with another number of modes.
    #[error("the expert belongs to a {found}-mode mixture, this build has {expected} task modes")]
    ModeCount {
        /// What the file says.
        found: usize,
        /// `TaskMode::ALL.len()`.
        expected: usize,
    },
    /// A tensor is missing.
    #[error("tensor `{0}` is missing")]
    MissingTensor(String),
    /// A tensor has the wrong type or rank.
    #[error("tensor `{name}` is {found}, expected {expected}")]
    Tensor {
        /// Tensor name.
        name: String,
        /// What was found.
        found: String,
        /// What was expected.
        expected: String,
    },
    /// A tensor holds NaN or infinity.
    #[error("tensor `{0}` holds non-finite values")]
    NonFinite(String),
    /// The layers have the wrong shapes.
    #[error(transparent)]
    Shape(#[from] ShapeError),
    /// The expert could not be assembled (GP posterior).
    #[error("the expert could not be assembled: {0}")]
    Assemble(String),
}

fn f32_bytes(values: impl Iterator<Item = f64>) -> Vec<u8> {
    values.flat_map(|v| (v as f32).to_le_bytes()).collect()
}

/// Serialises `expert` (with its provenance header fields) to safetensors bytes.
pub fn encode(expert: &Expert) -> Result<Vec<u8>, ModelFileError> {
    let header = ExpertHeader::of(expert);
    let json = serde_json::to_string(&header).map_err(|e| ModelFileError::Header(e.to_string()))?;
    let mut buffers: Vec<(String, Dtype, Vec<usize>, Vec<u8>)> = Vec::new();
    for ((name, _, _), layer) in layer_shapes().into_iter().zip(expert.net.layers()) {
        let (rows, cols) = layer.w.shape();
        let w = f32_bytes(
            (0..rows)
                .flat_map(|i| (0..cols).map(move |j| (i, j)))
                .map(|(i, j)| layer.w[(i, j)]),
        );
        buffers.push((format!("{name}.weight"), Dtype::F32, vec![rows, cols], w));
        buffers.push((
            format!("{name}.bias"),
            Dtype::F32,
            vec![rows],
            f32_bytes(layer.b.iter().copied()),
        ));
    }
    let globals = expert.gp_train_global();
    let g: Vec<u8> = globals
        .iter()
        .flat_map(|v| v.iter().flat_map(|x| x.to_le_bytes()))
        .collect();
    buffers.push((
        "gp.train_global".into(),
        Dtype::F64,
        vec![globals.len(), GLOBAL_DIM],
        g,
    ));
    let views: Vec<(String, TensorView<'_>)> = buffers
        .iter()
        .map(|(name, dtype, shape, bytes)| {
            TensorView::new(*dtype, shape.clone(), bytes)
                .map(|v| (name.clone(), v))
                .map_err(|e| ModelFileError::Safetensors(e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let metadata = HashMap::from([(METADATA_KEY.to_string(), json)]);
    safetensors::serialize(views, Some(metadata))
        .map_err(|e| ModelFileError::Safetensors(e.to_string()))
}

#[deny(clippy::indexing_slicing)]
fn read_tensor(
    st: &SafeTensors<'_>,
    name: &str,
    dtype: Dtype,
    rank: usize,
) -> Result<(Vec<usize>, Vec<f64>), ModelFileError> {
    let view = st
        .tensor(name)
        .map_err(|_| ModelFileError::MissingTensor(name.to_string()))?;
    if view.dtype() != dtype || view.shape().len() != rank {
        return Err(ModelFileError::Tensor {
            name: name.to_string(),
            found: format!("{:?} of rank {}", view.dtype(), view.shape().len()),
            expected: format!("{dtype:?} of rank {rank}"),
        });
    }
    let values: Vec<f64> = match dtype {
        Dtype::F32 => view
            .data()
            .chunks_exact(4)
            .map(|c| f64::from(f32::from_le_bytes(c.try_into().unwrap_or_default())))
            .collect(),
        _ => view
            .data()
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or_default()))
            .collect(),
    };
    if values.iter().any(|v| !v.is_finite()) {
        return Err(ModelFileError::NonFinite(name.to_string()));
    }
    Ok((view.shape().to_vec(), values))
}

/// Reads an expert from safetensors bytes, checking format, version, mode count, every tensor's
/// type and shape, and finiteness; then rebuilds its GP posterior.
#[deny(clippy::indexing_slicing)]
pub fn decode(bytes: &[u8]) -> Result<Expert, ModelFileError> {
    let (_, metadata) = SafeTensors::read_metadata(bytes)
        .map_err(|e| ModelFileError::Safetensors(e.to_string()))?;
    let json = metadata
        .metadata()
        .as_ref()
        .and_then(|m| m.get(METADATA_KEY))
        .ok_or(ModelFileError::MissingHeader)?;
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| ModelFileError::Header(e.to_string()))?;
    // Format and version first, so an old or foreign file names that, not a missing field.
    let format = value
        .get("format")
        .and_then(|v| v.as_str())
        .unwrap_or_default();
    if format != MODEL_FORMAT {
        return Err(ModelFileError::Format {
            found: format.to_string(),
        });
    }
    let version = value
        .get("version")
        .and_then(serde_json::Value::as_u64)
        .unwrap_or(0) as u32;
    if version != MODEL_VERSION {
        return Err(ModelFileError::Version { found: version });
    }
    let header: ExpertHeader =
        serde_json::from_value(value).map_err(|e| ModelFileError::Header(e.to_string()))?;
    if header.mode_count != TaskMode::ALL.len() {
        return Err(ModelFileError::ModeCount {
            found: header.mode_count,
            expected: TaskMode::ALL.len(),
        });
    }
    if let Some(noise) = &header.expert.calibration.noise {
        let features = NOISE_FEATURES;
        if noise.len() != OUTPUT_DIM || !noise.iter().all(|n| n.is_well_formed(features)) {
            return Err(ModelFileError::Header(format!(
                "calibration.noise must hold {OUTPUT_DIM} log-linear noise models over {features} \
                 features with positive scales and spreads, got {} model(s)",
                noise.len()
            )));
        }
    }
    let st =
        SafeTensors::deserialize(bytes).map_err(|e| ModelFileError::Safetensors(e.to_string()))?;
    let mut dense = Vec::with_capacity(6);
    for (name, _, _) in layer_shapes() {
        let (ws, w) = read_tensor(&st, &format!("{name}.weight"), Dtype::F32, 2)?;
        let (_, b) = read_tensor(&st, &format!("{name}.bias"), Dtype::F32, 1)?;
        // Rank 2 was checked, and safetensors checks the bytes against the shape.
        let (&[rows, cols], true) = (ws.as_slice(), w.len() == ws.iter().product::<usize>()) else {
            return Err(ModelFileError::Tensor {
                name: format!("{name}.weight"),
                found: format!("shape {ws:?} with {} values", w.len()),
                expected: "a matrix".into(),
            });
        };
        dense.push(Dense {
            w: DMatrix::from_row_slice(rows, cols, &w),
            b: DVector::from_vec(b),
        });
    }
    let mut it = dense.into_iter();
    let mut next = || {
        it.next()
            .ok_or_else(|| ModelFileError::MissingTensor("layer".into()))
    };
    let encoder = [next()?, next()?, next()?];
    let head = [next()?, next()?, next()?];
    let net = Regressor::new(encoder, head)?;
    let (gs, g) = read_tensor(&st, "gp.train_global", Dtype::F64, 2)?;
    let &[rows, cols] = gs.as_slice() else {
        return Err(ModelFileError::Tensor {
            name: "gp.train_global".into(),
            found: format!("shape {gs:?}"),
            expected: format!("N × {GLOBAL_DIM} with N > 0"),
        });
    };
    if cols != GLOBAL_DIM || rows == 0 {
        return Err(ModelFileError::Tensor {
            name: "gp.train_global".into(),
            found: format!("{rows} × {cols}"),
            expected: format!("N × {GLOBAL_DIM} with N > 0"),
        });
    }
    let globals: Vec<DVector<f64>> = g
        .chunks_exact(GLOBAL_DIM)
        .map(DVector::from_column_slice)
        .collect();
    Expert::from_config(header.expert, net, globals)
        .map_err(|e| ModelFileError::Assemble(e.to_string()))
}
