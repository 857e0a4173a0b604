//! Evaluation of registration methods on the twin (the paper's ablation protocol, §V-A).
//! Pure: scenes in, records and summaries out; the CLI prints them.

pub mod ablation;
pub mod registration;
