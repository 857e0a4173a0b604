//! What every viewer of a robot (the console's model, the XR bridge's scene) derives from the
//! same samples, kept once so the viewers cannot drift (issue #16): so far the sensor-pose
//! history that places clouds and estimates, the perceived partition and fixture target, and
//! the authority state as shown; the rest of the viewer state is to follow. Pure: no I/O.

mod authority;
mod perceived;
mod pose_history;

pub use authority::{AuthorityView, SourceView};
pub use perceived::Perceived;
pub use pose_history::{SensorPoseHistory, WORLD_FRAME};
