//! Where the console's messages come from: a live zenoh link ([`LiveLink`], also used by the
//! embedded demo, [`EmbeddedDemo`]), or a recording ([`ReplayPlayer`]).

mod demo;
mod live;
mod replay;

pub use demo::{CHILD_FLAG, DemoOptions, EmbeddedDemo, child_main};
pub use live::{LiveLink, Role, lock, log_recording};
pub use replay::{ReplayError, ReplayPlayer};
