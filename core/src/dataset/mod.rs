//! Training and evaluation data for the learned registration (issue #5, paper §V-A): per task
//! mode, views around the key view, synthetic depth clouds from the twin, and the ground-truth
//! `partition_from_sensor` (the regressor's `target_from_source`).
//!
//! - [`build`]: draws the views and renders the clouds (pure: the twin in, samples out).
//! - [`format`](mod@format): the versioned on-disk format, as bytes (the CLI does the file I/O).
//!
//! [`crate::learned`] trains and calibrates the experts on it; [`crate::eval`] runs the ablation.

pub mod build;
pub mod format;

pub use build::{DatasetParams, build_mode};
pub use format::{DatasetError, DatasetHeader, FORMAT_VERSION, MAGIC, ModeDataset, Sample, Split};

#[cfg(test)]
mod tests;
