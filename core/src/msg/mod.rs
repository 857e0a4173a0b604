//! Wire messages (DESIGN §4, layer 6): protobuf types and their conversions to domain types.
//!
//! - [`v1`]: the `spirit.v1` messages generated from `core/proto/spirit/v1/spirit.proto`.
//! - [`schema`]: schema names and descriptor sets for MCAP channels and WebSocket adverts.
//! - [`convert`]: domain ↔ wire, validating everything that comes in.
//! - [`cloud`]: [`crate::cloud::PointCloud`] ↔ `foxglove.PointCloud`.
//! - [`Topic`]: every key of DESIGN §4 with its schema and delivery; [`RawSample`]: one sample
//!   before decoding (`viewer::decode` turns it into values).
//! - [`DecodeStats`]: per-topic decode counters with rate-limited logging.
//!
//! Algorithm modules never import this one; nodes convert at the edge.

pub mod cloud;
pub mod convert;
mod decode_stats;
pub mod image;
mod sample;
pub mod schema;
mod topic;
#[path = "generated.rs"]
pub mod v1;

pub use decode_stats::DecodeStats;
pub use sample::RawSample;
pub use topic::{Topic, split_key};

/// Why a message could not be turned into a domain value. Each variant names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MsgError {
    /// The bytes are not a valid protobuf message of the expected type.
    #[error("{message}: cannot decode: {detail}")]
    Decode {
        /// Message type.
        message: &'static str,
        /// prost's description.
        detail: String,
    },
    /// A required field is missing.
    #[error("{message}.{field} is missing")]
    Missing {
        /// Message type.
        message: &'static str,
        /// Field.
        field: &'static str,
    },
    /// A field has an invalid value.
    #[error("{message}.{field}: {problem}")]
    Invalid {
        /// Message type.
        message: &'static str,
        /// Field.
        field: &'static str,
        /// What is wrong.
        problem: String,
    },
}

#[cfg(test)]
mod tests;
