//! Errors of the twin, its files and its sensor.

use std::path::PathBuf;

/// What is wrong with a twin, a mesh or a twin file.
#[derive(Debug, thiserror::Error)]
pub enum TwinError {
    /// A mesh has no triangle of positive area.
    #[error(
        "mesh '{mesh}' has no triangle of positive area ({triangles} triangles, all degenerate)"
    )]
    ZeroArea {
        /// Mesh name.
        mesh: String,
        /// Triangles given.
        triangles: usize,
    },
    /// A triangle refers to a missing vertex.
    #[error(
        "mesh '{mesh}': triangle {triangle} refers to vertex {index}, but there are {vertices}"
    )]
    BadIndex {
        /// Mesh name.
        mesh: String,
        /// Triangle number.
        triangle: usize,
        /// Offending index.
        index: u32,
        /// Vertex count.
        vertices: usize,
    },
    /// A vertex is NaN or infinite.
    #[error("mesh '{mesh}': vertex {vertex} is not finite")]
    NonFiniteVertex {
        /// Mesh name.
        mesh: String,
        /// Vertex number.
        vertex: usize,
    },
    /// A parameter is out of range.
    #[error("{name} = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Value.
        value: f64,
        /// Allowed range.
        reason: &'static str,
    },
    /// A mode's reference cloud `Q_m` came out (nearly) empty: the key view sees too little of
    /// the twin inside the crop box.
    #[error(
        "partition '{mode}': the key view and its ring see {points} twin points inside the crop \
         box, at least {needed} are needed (check key_eye, key_target and the crop)"
    )]
    SparsePartition {
        /// The task mode.
        mode: crate::task_mode::TaskMode,
        /// Points in the cropped render.
        points: usize,
        /// The least a partition needs ([`super::MIN_PARTITION_POINTS`]).
        needed: usize,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// A mesh file could not be parsed.
    #[error("{path}: {cause}")]
    Ply {
        /// The file.
        path: PathBuf,
        /// The PLY error.
        cause: crate::cloud::ply::PlyError,
    },
    /// The manifest is malformed.
    #[error("{path}: {message}")]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}
