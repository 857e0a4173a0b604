//! What every viewer of a robot (the console's model, the XR bridge's scene) derives from the
//! same samples, kept once so the viewers cannot drift (issue #16), the way one entity store
//! feeds rerun's native and web viewers: [`decode`] (a sample → [`Decoded`], schema checked and
//! validated), the sensor-pose history that places clouds and estimates, the perceived partition
//! and fixture target, the `scene` topic's content, and the authority state as shown, when a topic's silence is a gap
//! ([`rhythm`]), and how a plot's samples are thinned for display ([`decimate`]). Pure: no I/O.

mod authority;
pub mod decimate;
mod decode;
mod perceived;
mod pose_history;
pub mod rhythm;
mod scene;

pub use authority::{AuthorityView, SourceView};
pub use decode::{DecodeError, Decoded, decode};
pub use perceived::Perceived;
pub use pose_history::{SensorPoseHistory, WORLD_FRAME};
pub use scene::{
    COVARIANCE_ENTITY, FIXTURE_TARGET_ENTITY, GLYPH_AXIS_M, PARTITION_ENTITY, SceneContent,
    SceneGlyphs,
};
