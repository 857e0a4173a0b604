//! Errors of cloud construction and processing.

/// What is wrong with a cloud or a cloud operation's parameters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    /// A per-point attribute has a different length than the positions.
    #[error("{attribute} has {got} entries but the cloud has {expected} points")]
    LengthMismatch {
        /// Which attribute (`normals`, `colors`).
        attribute: &'static str,
        /// Number of points.
        expected: usize,
        /// Number of attribute entries.
        got: usize,
    },
    /// A parameter is not a positive finite number.
    #[error("{name} must be a positive finite number, got {value}")]
    InvalidParameter {
        /// Parameter name as the user sees it.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The operation needs more points than the cloud has.
    #[error("needs at least {needed} points, the cloud has {got}")]
    TooFewPoints {
        /// Minimum number of points.
        needed: usize,
        /// Points present.
        got: usize,
    },
    /// The operation needs normals and the cloud has none.
    #[error("the cloud has no normals (estimate them first)")]
    MissingNormals,
}
