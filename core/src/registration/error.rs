//! Registration errors.

use crate::cloud::CloudError;

/// Which input a message is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloudRole {
    /// The cloud being moved (the live sensor cloud).
    Source,
    /// The reference (the twin or its partition).
    Target,
}

impl std::fmt::Display for CloudRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Source => "source cloud",
            Self::Target => "target cloud",
        })
    }
}

/// Why a registration could not produce an estimate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    /// A cloud has fewer points than the method needs.
    #[error(
        "{role} has {got} points (after dropping {dropped} non-finite ones), {method} needs at least {needed}"
    )]
    TooFewPoints {
        /// Which cloud.
        role: CloudRole,
        /// Method or stage that needs them.
        method: &'static str,
        /// Points required.
        needed: usize,
        /// Points present.
        got: usize,
        /// Non-finite points dropped on input.
        dropped: usize,
    },
    /// Processing a cloud failed.
    #[error("{role}: {cause}")]
    Cloud {
        /// Which cloud.
        role: CloudRole,
        /// The cloud error.
        cause: CloudError,
    },
    /// Not enough correspondences survived to estimate a pose.
    #[error("{stage}: only {found} correspondences, at least {needed} are needed")]
    TooFewCorrespondences {
        /// The stage that ran out.
        stage: &'static str,
        /// Correspondences found.
        found: usize,
        /// Needed.
        needed: usize,
    },
    /// The geometry does not determine a pose (collinear or coincident points).
    #[error("{stage}: degenerate geometry ({detail})")]
    Degenerate {
        /// The stage.
        stage: &'static str,
        /// What is degenerate.
        detail: String,
    },
    /// A parameter is out of range.
    #[error("parameter {name} = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Parameter name as the CLI spells it.
        name: &'static str,
        /// The value given.
        value: f64,
        /// Allowed range.
        reason: &'static str,
    },
}

/// Fails unless `value` is positive and finite.
pub(crate) fn require_positive(name: &'static str, value: f64) -> Result<(), RegistrationError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(RegistrationError::InvalidParameter {
            name,
            value,
            reason: "must be a positive finite number",
        })
    }
}
