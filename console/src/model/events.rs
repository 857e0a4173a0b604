//! [`EventLog`]: what happened, newest last — authority changes, refusals, fail-safes, the
//! console's own notices — with a filter for the panel.

use std::collections::VecDeque;

/// What kind of entry.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum EventKind {
    /// α changed (from `authority/events`).
    Authority,
    /// A force-assist request was refused.
    Refusal,
    /// The audible cue for an authority change (logged whether or not audio plays).
    Cue,
    /// The link: a node appeared or disappeared, decode errors.
    Link,
    /// Bad input the console refused (cloud, covariance, schema).
    Input,
    /// Recording started or stopped.
    Recording,
}

impl EventKind {
    /// All kinds in filter order.
    pub const ALL: [Self; 6] = [
        Self::Authority,
        Self::Refusal,
        Self::Cue,
        Self::Link,
        Self::Input,
        Self::Recording,
    ];

    /// Short label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Authority => "authority",
            Self::Refusal => "refusal",
            Self::Cue => "cue",
            Self::Link => "link",
            Self::Input => "input",
            Self::Recording => "recording",
        }
    }
}

/// One entry.
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    /// When (ns since the epoch; the message's stamp where it has one).
    pub stamp_ns: i64,
    /// Kind.
    pub kind: EventKind,
    /// One line of text.
    pub text: String,
}

/// The last `capacity` events.
#[derive(Debug, Clone)]
pub struct EventLog {
    events: VecDeque<Event>,
    capacity: usize,
    total: u64,
}

impl EventLog {
    /// Keeps the newest `capacity` entries.
    pub fn new(capacity: usize) -> Self {
        Self {
            events: VecDeque::new(),
            capacity: capacity.max(1),
            total: 0,
        }
    }

    /// Adds an entry; logs it through `tracing` too, so the log file has it.
    pub fn push(&mut self, stamp_ns: i64, kind: EventKind, text: impl Into<String>) {
        let text = text.into();
        tracing::info!(kind = kind.label(), "{text}");
        if self.events.len() == self.capacity {
            self.events.pop_front();
        }
        self.events.push_back(Event {
            stamp_ns,
            kind,
            text,
        });
        self.total += 1;
    }

    /// Entries ever pushed (including those scrolled out).
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Entries, oldest first.
    pub fn iter(&self) -> impl DoubleEndedIterator<Item = &Event> {
        self.events.iter()
    }

    /// Entries of the given kinds whose text contains `needle` (case-insensitive), newest first.
    pub fn filtered<'a>(
        &'a self,
        kinds: &'a [EventKind],
        needle: &'a str,
    ) -> impl Iterator<Item = &'a Event> + 'a {
        let needle = needle.to_lowercase();
        self.events.iter().rev().filter(move |e| {
            kinds.contains(&e.kind)
                && (needle.is_empty() || e.text.to_lowercase().contains(&needle))
        })
    }

    /// Count of entries of a kind still kept.
    pub fn count(&self, kind: EventKind) -> usize {
        self.events.iter().filter(|e| e.kind == kind).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filter_by_kind_and_text_newest_first() {
        let mut log = EventLog::new(3);
        log.push(1, EventKind::Authority, "α 0.5 → 1 stale estimate");
        log.push(2, EventKind::Link, "node sim left");
        log.push(3, EventKind::Authority, "α 1 → 0.5 uncertainty");
        log.push(4, EventKind::Refusal, "force assist refused");
        assert_eq!(log.total(), 4);
        let a: Vec<_> = log
            .filtered(&[EventKind::Authority], "")
            .map(|e| e.stamp_ns)
            .collect();
        assert_eq!(a, vec![3]);
        let s: Vec<_> = log
            .filtered(&EventKind::ALL, "REFUSED")
            .map(|e| e.stamp_ns)
            .collect();
        assert_eq!(s, vec![4]);
    }
}
