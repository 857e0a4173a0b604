//! Where the console's messages come from: a live zenoh link ([`LiveLink`], also used by the
//! embedded demo, [`EmbeddedDemo`]), or a recording ([`ReplayPlayer`]).

mod demo;
mod live;
mod replay;

pub use demo::{EmbeddedDemo, LearnedPerception};
pub use live::{LiveLink, Role, lock, log_recording};
pub use replay::{ReplayError, ReplayPlayer};
