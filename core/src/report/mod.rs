//! `spirit report`'s figures: one recorded session read once, in file order, into a
//! [`SessionReport`] — the α timeline with each switch's source and reason, the authority's
//! metric (tr Σ) against β per mode, detection latencies for every failure window the recording
//! declares ([`SessionInfo`], which `spirit demo --record` writes as MCAP metadata), commanded and felt force, the tasks, the pedal, link gaps and
//! refusals: the paper's Table II (success, time, forces, torques) and Fig. 5 (force and
//! authority over a session with its failures) for one run. Pure: the caller reads the file
//! (`record::read_records`) and draws the page; the figures are tested through real MCAP
//! bytes in `core/tests/report_figures.rs`.
//!
//! - [`ReportBuilder`]: takes the records one by one (a 10-minute recording is 3 M messages;
//!   nothing but the small series is kept).
//! - [`SessionReport`]: the figures (`--json`), and [`Series`] for the plots.

mod builder;
mod figures;
mod series;
mod session;

pub use builder::ReportBuilder;
pub use figures::{
    AuthorityFigures, DecodeProblem, FailureFigures, LinkGap, ModeUncertainty, PedalFigures,
    SessionReport, Switch, TaskSegment, TopicLink, WindowDetection, WrenchFigures,
};
pub use series::{Series, SessionSeries};
pub use session::{
    BOUNDS_METADATA, SESSION_METADATA, SessionBounds, SessionInfo, SessionMetadataError,
};
