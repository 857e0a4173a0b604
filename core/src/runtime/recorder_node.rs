//! [`RecorderNode`]: records every topic of a robot to MCAP (what `spirit record` and
//! `spirit demo --record` run). zenoh's callback only queues the bytes (bounded; a full queue
//! drops and counts, it never blocks the network or the publishers); a writer thread owns the
//! file, registers one channel per key and schema, and flushes on a timer so `kill -9` loses at
//! most one flush interval (`spirit recover` repairs the file).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::eval::RecordingStats;
use crate::msg::RawSample;
use crate::msg::schema::descriptor_for;
use crate::net::{NetError, Node, RawSubscriber, wall_clock_ns};
use crate::record::{ChannelId, RecordError, Recorder, RecorderOptions};

/// Samples queued between zenoh's callback and the writer.
pub const RECORDER_QUEUE: usize = 8192;

/// A running recording.
pub struct RecorderNode {
    subscriber: Option<RawSubscriber>,
    sender: Option<SyncSender<Entry>>,
    writer: Option<JoinHandle<Result<RecordingStats, RecordError>>>,
    dropped: Arc<AtomicU64>,
}

/// What the writer thread is given.
enum Entry {
    /// A sample from zenoh.
    Sample(RawSample),
    /// A metadata record: name, key/value pairs.
    Metadata(String, BTreeMap<String, String>),
}

/// Why a recording could not start.
#[derive(Debug, thiserror::Error)]
pub enum RecorderNodeError {
    /// The file could not be created.
    #[error("creating {path}: {cause}")]
    Create {
        /// The path.
        path: PathBuf,
        /// Why.
        cause: std::io::Error,
    },
    /// MCAP header.
    #[error(transparent)]
    Record(#[from] RecordError),
    /// Subscribing failed.
    #[error(transparent)]
    Net(#[from] NetError),
    /// The writer thread could not start.
    #[error("starting the writer thread: {0}")]
    Thread(std::io::Error),
}

impl RecorderNode {
    /// Starts recording everything `node` sees under its robot into `path`.
    pub fn start(
        node: &Node,
        path: &Path,
        options: RecorderOptions,
    ) -> Result<Self, RecorderNodeError> {
        Self::start_for(node, node.robot(), path, options)
    }

    /// Starts recording everything `node` sees under `spirit/<robot>/**` into `path`: a
    /// supervisor console records the robot it watches, which need not be its node's.
    pub fn start_for(
        node: &Node,
        robot: &str,
        path: &Path,
        options: RecorderOptions,
    ) -> Result<Self, RecorderNodeError> {
        let file = File::create(path).map_err(|source| RecorderNodeError::Create {
            path: path.to_path_buf(),
            cause: source,
        })?;
        let recorder = Recorder::new(BufWriter::new(file), options)?;
        let (sender, receiver) = sync_channel::<Entry>(RECORDER_QUEUE);
        let dropped = Arc::new(AtomicU64::new(0));
        let callback_sender = Mutex::new(sender.clone());
        let callback_dropped = Arc::clone(&dropped);
        let subscriber = node.raw_subscriber_of(robot, move |sample| {
            let s = callback_sender
                .lock()
                .unwrap_or_else(PoisonError::into_inner);
            if let Err(TrySendError::Full(_)) = s.try_send(Entry::Sample(sample)) {
                callback_dropped.fetch_add(1, Ordering::Relaxed);
            }
        })?;
        let path = path.to_path_buf();
        let stats_dropped = Arc::clone(&dropped);
        let writer = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || write_loop(recorder, &receiver, path, &stats_dropped))
            .map_err(RecorderNodeError::Thread)?;
        Ok(Self {
            subscriber: Some(subscriber),
            sender: Some(sender),
            writer: Some(writer),
            dropped,
        })
    }

    /// Adds a metadata record `name` to the recording (after what is queued; it waits for room,
    /// never dropped): what the session was (`spirit.session`: the scenario, the failure
    /// windows), which `spirit report` reads. False when the writer has stopped.
    pub fn annotate(&self, name: &str, metadata: BTreeMap<String, String>) -> bool {
        self.sender
            .as_ref()
            .is_some_and(|s| s.send(Entry::Metadata(name.to_string(), metadata)).is_ok())
    }

    /// Samples dropped so far because the writer fell behind.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Stops subscribing, writes what is queued, finishes the file (summary and footer).
    pub fn stop(mut self) -> Result<RecordingStats, RecordError> {
        // The subscriber's callback holds a sender: both must go for the writer to see the end.
        self.subscriber.take();
        self.sender.take();
        match self.writer.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            _ => Err(RecordError::Writer("the writer thread panicked".into())),
        }
    }
}

fn write_loop(
    mut recorder: Recorder<BufWriter<File>>,
    receiver: &Receiver<Entry>,
    path: PathBuf,
    dropped: &AtomicU64,
) -> Result<RecordingStats, RecordError> {
    let mut channels: BTreeMap<(String, String), ChannelId> = BTreeMap::new();
    let mut stats = RecordingStats {
        path,
        ..RecordingStats::default()
    };
    loop {
        let sample = match receiver.recv_timeout(Duration::from_millis(100)) {
            Ok(Entry::Sample(s)) => s,
            Ok(Entry::Metadata(name, metadata)) => {
                recorder.write_metadata(&name, metadata)?;
                continue;
            }
            Err(RecvTimeoutError::Timeout) => {
                recorder.maybe_flush(wall_clock_ns())?;
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let Some(descriptor) = sample.schema.as_deref().and_then(descriptor_for) else {
            let n = stats
                .skipped_unknown_schema
                .entry(sample.key.clone())
                .or_insert(0);
            if *n == 0 {
                tracing::warn!(key = %sample.key, schema = ?sample.schema, "not recorded: unknown schema");
            }
            *n += 1;
            continue;
        };
        let schema = sample.schema.unwrap_or_default();
        let channel_key = (sample.key.clone(), schema);
        let id = if let Some(id) = channels.get(&channel_key) {
            *id
        } else {
            let id = recorder.channel(&channel_key.0, &channel_key.1, descriptor)?;
            channels.insert(channel_key, id);
            id
        };
        // The receive time serves as both log and publish time: the bytes are not decoded here.
        recorder.write(id, sample.received_ns, sample.received_ns, &sample.payload)?;
        stats.messages += 1;
    }
    stats.bytes = recorder.bytes_written();
    stats.dropped_queue_full = dropped.load(Ordering::Relaxed);
    recorder.finish()?;
    Ok(stats)
}
