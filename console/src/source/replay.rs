//! [`ReplayPlayer`]: a recording loaded into memory and played into the model on a timeline —
//! play, pause, speed, scrub. Scrubbing back rebuilds the model from the start of the file
//! (decoding is ~1 µs per message, so a minute of 1 kHz data takes a fraction of a second).
//! Loading also reads the whole session's figures (`spirit_core::report`, what `spirit report`
//! prints), so the plots span the recording and its switches can be jumped to.

use std::path::Path;

use spirit_core::msg::RawSample;
use spirit_core::record::{Recorded, feed_report, read_records};
use spirit_core::report::{ReportBuilder, SessionReport};

use crate::model::ConsoleModel;

/// Why a recording cannot be played.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The file cannot be read.
    #[error("recording {path}: {cause}")]
    Read {
        /// The file.
        path: String,
        /// The error.
        cause: std::io::Error,
    },
    /// Not MCAP, or nothing readable in it.
    #[error("recording {path}: {problem}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        problem: String,
    },
}

/// A loaded recording and the play head.
pub struct ReplayPlayer {
    /// The file's name, for the UI.
    pub name: String,
    samples: Vec<RawSample>,
    /// The robot recorded (`spirit/<robot>/…`).
    pub robot: String,
    /// Next sample to apply.
    next: usize,
    /// Play head (ns, log time).
    pub position_ns: i64,
    /// Whether the head moves.
    pub playing: bool,
    /// Speed factor.
    pub speed: f64,
    /// A cut file's reason (the prefix before the damage is played).
    pub truncated: Option<String>,
    /// Messages skipped (not spirit topics, no schema, a log time past `i64::MAX` ns).
    pub skipped: u64,
    /// The whole session's figures and series, read once at load: the plots over the whole
    /// recording and its list of switches.
    pub overview: SessionReport,
}

impl ReplayPlayer {
    /// Loads `path`; a truncated file plays its readable prefix and says so.
    pub fn open(path: &Path) -> Result<Self, ReplayError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ReplayError::Read {
            path: p.clone(),
            cause: source,
        })?;
        Self::from_bytes(&p, &bytes)
    }

    /// From the bytes of an MCAP file named `name`.
    pub fn from_bytes(name: &str, bytes: &[u8]) -> Result<Self, ReplayError> {
        let format = |problem: String| ReplayError::Format {
            path: name.to_string(),
            problem,
        };
        if !bytes.starts_with(mcap::MAGIC) {
            return Err(format(
                "not an MCAP file (no magic bytes at the start)".into(),
            ));
        }
        let stream = read_records(std::io::Cursor::new(bytes), false);
        let mut samples = Vec::new();
        let mut truncated = None;
        let mut skipped = 0;
        let mut robot = None;
        let mut overview = ReportBuilder::new(name);
        for record in stream {
            feed_report(&mut overview, &record);
            let m = match record {
                Ok(Recorded::Message(m)) => m,
                Ok(Recorded::Metadata(_)) => continue,
                Err(e) => {
                    truncated = Some(e);
                    break;
                }
            };
            // The model's clocks are i64 ns; a log time past 2262 is damage, not a moment.
            let Ok(received_ns) = i64::try_from(m.log_time) else {
                skipped += 1;
                continue;
            };
            let topic = &m.channel.topic;
            let r = spirit_core::msg::split_key(topic).map(|(r, _)| r.to_string());
            let (Some(r), Some(schema)) = (r, m.channel.schema.as_ref()) else {
                skipped += 1;
                continue;
            };
            if robot.as_ref().is_some_and(|first| first != &r) {
                skipped += 1;
                continue;
            }
            robot.get_or_insert(r);
            samples.push(RawSample {
                key: topic.clone(),
                schema: Some(schema.name.clone()),
                payload: m.data.into_owned(),
                received_ns,
            });
        }
        samples.sort_by_key(|s| s.received_ns);
        let Some(robot) = robot else {
            return Err(format(match truncated {
                Some(t) => format!("no readable spirit message before the damage ({t})"),
                None => "no spirit messages in it".into(),
            }));
        };
        let position_ns = samples.first().map_or(0, |s| s.received_ns);
        Ok(Self {
            name: name.to_string(),
            samples,
            robot,
            next: 0,
            position_ns,
            playing: true,
            speed: 1.0,
            truncated,
            skipped,
            overview: overview.finish(),
        })
    }

    /// Messages in the file.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// First and last log time (ns).
    pub fn span_ns(&self) -> (i64, i64) {
        (
            self.samples.first().map_or(0, |s| s.received_ns),
            self.samples.last().map_or(0, |s| s.received_ns),
        )
    }

    /// Messages applied so far.
    pub fn applied(&self) -> usize {
        self.next
    }

    /// Advances the head by `dt_secs` of wall time (× speed, when playing) and applies the
    /// messages it passed.
    pub fn advance(&mut self, dt_secs: f64, model: &mut ConsoleModel) {
        if self.playing && dt_secs.is_finite() && dt_secs > 0.0 {
            self.position_ns = self
                .position_ns
                .saturating_add((dt_secs * self.speed * 1e9) as i64);
        }
        let end = self.span_ns().1;
        if self.position_ns >= end {
            self.position_ns = end;
            self.playing = false;
        }
        self.apply_until(model);
    }

    /// Moves the head to `position_ns`; going back rebuilds `model` from the start.
    pub fn seek(&mut self, position_ns: i64, model: &mut ConsoleModel) {
        let (start, end) = self.span_ns();
        let target = position_ns.clamp(start, end);
        if target < self.position_ns {
            *model = ConsoleModel::new(self.robot.clone(), std::sync::Arc::clone(&model.twin));
            self.next = 0;
        }
        self.position_ns = target;
        self.apply_until(model);
    }

    fn apply_until(&mut self, model: &mut ConsoleModel) {
        while let Some(s) = self.samples.get(self.next) {
            if s.received_ns > self.position_ns {
                break;
            }
            model.ingest(s);
            self.next += 1;
        }
    }
}
