//! [`Hub`]: the zenoh side of the bridge. A read-only raw subscription (role `xr`) feeds a
//! bounded queue; one hub thread decodes each sample into protocol messages ([`BridgeScene`]),
//! encodes each once and stores it in a latest-value slot (state, clouds, camera) or a bounded
//! broadcast (authority events). Client sessions only read those: nothing a client does can
//! block the hub, zenoh or the robot, and nothing is ever published back.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use axum::body::Bytes;
use nalgebra::Isometry3;
use spirit_core::msg::DecodeStats;
use spirit_core::msg::RawSample;
use spirit_core::net::{NetArgs, Node, RawSubscriber, wall_clock_ns};
use tokio::sync::{broadcast, watch};

use crate::foxglove_endpoint::FoxgloveEndpoint;
use crate::protocol::{
    CloudCoding, GridCloud, Notice, NoticeLevel, QuantisedCloud, ServerMessage, encode_cloud,
    encode_compact_cloud,
};
use crate::scene::BridgeScene;

/// Samples queued between zenoh's callback and the hub thread (≈ 2 s of every topic at 1 kHz).
pub const SAMPLE_QUEUE: usize = 4096;

/// Authority events and notices buffered per client before it counts as lagging.
pub const EVENT_BUFFER: usize = 256;

/// Silence after which clients are told that no data arrives (ns).
const SILENCE_NS: i64 = 2_000_000_000;

/// Once per cause per interval, a rejected sample is logged (ns).
const LOG_INTERVAL_NS: i64 = 5_000_000_000;

/// An encoded message shared by every client.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Its header's sequence number.
    pub seq: u32,
    /// The WebSocket payload.
    pub bytes: Bytes,
}

/// The latest cloud, quantised once for each coding; each client encodes its own decimation.
/// Decimations every client would get alike (an even stride to a budget) are encoded once per
/// cloud and shared, so 16 clients with the same budget cost one DEFLATE, not 16. Encoding runs
/// on tokio's blocking pool: a session waiting for it never holds a worker thread the other
/// sessions need.
#[derive(Debug)]
pub struct SharedCloud {
    /// Sequence number.
    pub seq: u32,
    /// Stamp of the source cloud (ns).
    pub stamp_ns: i64,
    /// Cloud id.
    pub id: u8,
    /// `world_from_cloud`.
    pub world_from_cloud: Isometry3<f64>,
    /// The points, coding 1.
    pub cloud: QuantisedCloud,
    /// The same points in the same order, coding 2.
    pub grid: GridCloud,
    /// Stride decimations encoded or being encoded: (coding, budget) → message.
    shared: Mutex<Vec<SharedEncoding>>,
}

/// One shared encoding: its key and the message, once made (concurrent askers await the one
/// encoding).
type SharedEncoding = ((CloudCoding, usize), Arc<tokio::sync::OnceCell<Bytes>>);

/// Shared encodings kept per cloud (distinct budgets among the clients).
const SHARED_ENCODINGS: usize = 8;

impl SharedCloud {
    /// A cloud to share, `seq` its message number.
    pub fn new(
        seq: u32,
        stamp_ns: i64,
        id: u8,
        world_from_cloud: Isometry3<f64>,
        cloud: QuantisedCloud,
    ) -> Self {
        Self {
            seq,
            stamp_ns,
            id,
            world_from_cloud,
            grid: GridCloud::from_quantised(&cloud),
            cloud,
            shared: Mutex::new(Vec::new()),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.cloud.len()
    }

    /// Whether it has no points.
    pub fn is_empty(&self) -> bool {
        self.cloud.is_empty()
    }

    /// The message for a client with `budget` points, evenly decimated, in `coding`: made once
    /// per cloud and key, off the async workers.
    pub async fn encode(
        self: &Arc<Self>,
        coding: CloudCoding,
        budget: usize,
    ) -> Result<Bytes, String> {
        let key = (coding, budget.min(self.len()));
        let cell = {
            let mut shared = self.shared.lock().unwrap_or_else(PoisonError::into_inner);
            if let Some((_, cell)) = shared.iter().find(|(k, _)| *k == key) {
                Arc::clone(cell)
            } else {
                if shared.len() >= SHARED_ENCODINGS {
                    shared.remove(0);
                }
                let cell = Arc::new(tokio::sync::OnceCell::new());
                shared.push((key, Arc::clone(&cell)));
                cell
            }
        };
        let cloud = Arc::clone(self);
        cell.get_or_try_init(|| async move {
            tokio::task::spawn_blocking(move || cloud.encode_stride(coding, budget))
                .await
                .map_err(|e| format!("encoding a cloud failed: {e}"))
        })
        .await
        .cloned()
    }

    /// The message for a client's own choice of points (a view-dependent one), off the async
    /// workers.
    pub async fn encode_chosen(
        self: &Arc<Self>,
        coding: CloudCoding,
        indices: Vec<usize>,
    ) -> Result<Bytes, String> {
        let cloud = Arc::clone(self);
        tokio::task::spawn_blocking(move || cloud.encode_indices(coding, &indices))
            .await
            .map_err(|e| format!("encoding a cloud failed: {e}"))
    }

    /// The message with `budget` points evenly decimated, in `coding` (blocking: milliseconds
    /// for a large cloud in coding 2).
    pub fn encode_stride(&self, coding: CloudCoding, budget: usize) -> Bytes {
        match coding {
            CloudCoding::Box16 => Bytes::from(encode_cloud(
                self.seq,
                self.stamp_ns,
                self.id,
                &self.world_from_cloud,
                self.len() as u32,
                &self.cloud,
                budget,
            )),
            CloudCoding::GridDelta => {
                let indices: Vec<usize> = self.cloud.decimated_indices(budget).collect();
                self.encode_indices(coding, &indices)
            }
        }
    }

    /// The message with the points at `indices` (a view-dependent choice, one client's own), in
    /// `coding`.
    pub fn encode_indices(&self, coding: CloudCoding, indices: &[usize]) -> Bytes {
        Bytes::from(match coding {
            CloudCoding::Box16 => {
                let picked = QuantisedCloud {
                    min: self.cloud.min,
                    extent: self.cloud.extent,
                    positions: indices
                        .iter()
                        .filter_map(|&i| self.cloud.positions.get(i).copied())
                        .collect(),
                    colours: self
                        .cloud
                        .colours
                        .as_ref()
                        .map(|c| indices.iter().filter_map(|&i| c.get(i).copied()).collect()),
                };
                encode_cloud(
                    self.seq,
                    self.stamp_ns,
                    self.id,
                    &self.world_from_cloud,
                    self.len() as u32,
                    &picked,
                    usize::MAX,
                )
            }
            CloudCoding::GridDelta => encode_compact_cloud(
                self.seq,
                self.stamp_ns,
                self.id,
                &self.world_from_cloud,
                self.len() as u32,
                &self.grid,
                indices,
            ),
        })
    }
}

/// What sessions read: one latest-value slot per stream and the event broadcast.
#[derive(Debug)]
pub struct Channels {
    /// The robot name.
    pub robot: String,
    /// The twin mesh message (sent once per connection).
    pub twin: Frame,
    /// Latest sensor cloud.
    pub cloud: watch::Receiver<Option<Arc<SharedCloud>>>,
    /// Latest poses.
    pub poses: watch::Receiver<Option<Frame>>,
    /// Latest covariance glyphs.
    pub ellipsoids: watch::Receiver<Option<Frame>>,
    /// Latest telemetry.
    pub telemetry: watch::Receiver<Option<Frame>>,
    /// Latest camera frame.
    pub camera: watch::Receiver<Option<Frame>>,
    /// Authority events and notices, in order.
    pub events: broadcast::Sender<Frame>,
    /// Counters.
    pub stats: Arc<HubStats>,
}

/// Counters of the zenoh side.
#[derive(Debug, Default)]
pub struct HubStats {
    /// Samples received.
    pub received: AtomicU64,
    /// Samples dropped because the hub queue was full.
    pub dropped: AtomicU64,
    /// Per-topic decode counters.
    pub decode: Mutex<std::collections::BTreeMap<String, DecodeStats>>,
    /// Wall-clock time of the last sample (ns).
    pub last_sample_ns: AtomicU64,
}

struct Senders {
    cloud: watch::Sender<Option<Arc<SharedCloud>>>,
    poses: watch::Sender<Option<Frame>>,
    ellipsoids: watch::Sender<Option<Frame>>,
    telemetry: watch::Sender<Option<Frame>>,
    camera: watch::Sender<Option<Frame>>,
    events: broadcast::Sender<Frame>,
}

/// The hub: its queue, its thread, and the channels sessions read.
pub struct Hub {
    queue: SyncSender<RawSample>,
    channels: Arc<Channels>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

/// The message counter shared by every stream.
static SEQ: AtomicU32 = AtomicU32::new(1);

fn next_seq() -> u32 {
    SEQ.fetch_add(1, Ordering::Relaxed)
}

/// Encodes a message with a fresh sequence number.
pub fn frame(stamp_ns: i64, message: &ServerMessage) -> Frame {
    let seq = next_seq();
    Frame {
        seq,
        bytes: Bytes::from(message.encode(seq, stamp_ns)),
    }
}

impl Hub {
    /// Starts the hub thread on `scene` for `robot`, forwarding to a Foxglove endpoint too
    /// if one is given.
    pub fn start(
        robot: &str,
        scene: BridgeScene,
        foxglove: Option<FoxgloveEndpoint>,
    ) -> Result<Self, String> {
        let twin = frame(0, &ServerMessage::Mesh(scene.twin_mesh().clone()));
        let (cloud_tx, cloud) = watch::channel(None);
        let (poses_tx, poses) = watch::channel(None);
        let (ellipsoids_tx, ellipsoids) = watch::channel(None);
        let (telemetry_tx, telemetry) = watch::channel(None);
        let (camera_tx, camera) = watch::channel(None);
        let (events, _) = broadcast::channel(EVENT_BUFFER);
        let stats = Arc::new(HubStats::default());
        let channels = Arc::new(Channels {
            robot: robot.to_string(),
            twin,
            cloud,
            poses,
            ellipsoids,
            telemetry,
            camera,
            events: events.clone(),
            stats: Arc::clone(&stats),
        });
        let senders = Senders {
            cloud: cloud_tx,
            poses: poses_tx,
            ellipsoids: ellipsoids_tx,
            telemetry: telemetry_tx,
            camera: camera_tx,
            events,
        };
        let (queue, rx) = sync_channel(SAMPLE_QUEUE);
        let prefix = format!("spirit/{robot}/");
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("xr-hub".into())
            .spawn(move || {
                let mut hub = HubThread {
                    prefix,
                    scene,
                    foxglove,
                };
                hub.run(&rx, &senders, &stats, &stop_flag);
            })
            .map_err(|e| format!("hub thread: {e}"))?;
        Ok(Self {
            queue,
            channels,
            stop,
            thread: Some(thread),
        })
    }

    /// What sessions read.
    pub fn channels(&self) -> Arc<Channels> {
        Arc::clone(&self.channels)
    }

    /// Queues a sample (never blocks: a full queue drops and counts it).
    pub fn push(&self, sample: RawSample) {
        push(&self.queue, &self.channels.stats, sample);
    }

    /// A handle that queues samples from any thread.
    pub fn sender(&self) -> HubSender {
        HubSender {
            queue: self.queue.clone(),
            stats: Arc::clone(&self.channels.stats),
        }
    }

    /// Subscribes `node` to this hub's robot's `spirit/<robot>/**` (raw, read-only; the node
    /// may be another robot's: one bridge node serves several hubs) and feeds this hub.
    pub fn subscribe(&self, node: &Node) -> Result<RawSubscriber, String> {
        let queue = self.queue.clone();
        let stats = Arc::clone(&self.channels.stats);
        let robot = &self.channels.robot;
        node.raw_subscriber_of(robot, move |sample| push(&queue, &stats, sample))
            .map_err(|e| format!("subscribing to spirit/{robot}/**: {e}"))
    }
}

/// Queues samples into a [`Hub`] (a feeder thread, a test).
#[derive(Clone)]
pub struct HubSender {
    queue: SyncSender<RawSample>,
    stats: Arc<HubStats>,
}

impl HubSender {
    /// Queues a sample (never blocks: a full queue drops and counts it).
    pub fn push(&self, sample: RawSample) {
        push(&self.queue, &self.stats, sample);
    }
}

impl Drop for Hub {
    fn drop(&mut self) {
        // Other senders (a subscriber callback, a feeder) may outlive the hub: stop by flag.
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn push(queue: &SyncSender<RawSample>, stats: &HubStats, sample: RawSample) {
    stats.received.fetch_add(1, Ordering::Relaxed);
    match queue.try_send(sample) {
        Ok(()) | Err(TrySendError::Disconnected(_)) => {}
        Err(TrySendError::Full(_)) => {
            if stats
                .dropped
                .fetch_add(1, Ordering::Relaxed)
                .is_multiple_of(1000)
            {
                tracing::warn!("hub queue full: dropping samples (the bridge is overloaded)");
            }
        }
    }
}

struct HubThread {
    prefix: String,
    scene: BridgeScene,
    foxglove: Option<FoxgloveEndpoint>,
}

impl HubThread {
    fn run(
        &mut self,
        rx: &Receiver<RawSample>,
        out: &Senders,
        stats: &HubStats,
        stop: &AtomicBool,
    ) {
        let mut silent = true;
        while !stop.load(Ordering::Relaxed) {
            let sample = match rx.recv_timeout(Duration::from_millis(200)) {
                Ok(s) => s,
                Err(RecvTimeoutError::Timeout) => {
                    let last = stats.last_sample_ns.load(Ordering::Relaxed) as i64;
                    if !silent && wall_clock_ns() - last > SILENCE_NS {
                        silent = true;
                        notice(
                            out,
                            NoticeLevel::Warning,
                            "no data from the robot for 2 s (zenoh peer gone?)",
                        );
                        tracing::warn!("no samples for 2 s");
                    }
                    continue;
                }
                Err(RecvTimeoutError::Disconnected) => return,
            };
            stats
                .last_sample_ns
                .store(sample.received_ns.max(0) as u64, Ordering::Relaxed);
            if silent {
                silent = false;
                notice(out, NoticeLevel::Info, "receiving data from the robot");
            }
            let Some(suffix) = sample.key.strip_prefix(self.prefix.as_str()) else {
                continue;
            };
            let outcome = self
                .scene
                .ingest(suffix, sample.schema.as_deref(), &sample.payload);
            let mut decode = stats.decode.lock().unwrap_or_else(PoisonError::into_inner);
            let topic_stats = decode.entry(suffix.to_string()).or_default();
            match outcome {
                Ok(messages) => {
                    topic_stats.accept();
                    drop(decode);
                    if let Some(f) = self.foxglove.as_mut() {
                        f.forward(suffix, sample.schema.as_deref(), &sample.payload);
                        // While the authority side publishes `scene`, Foxglove gets it as
                        // forwarded; the glyphs are rebuilt for it only without one.
                        if self.scene.current_scene().is_none() {
                            for (stamp, m) in &messages {
                                f.scene(*stamp, m);
                            }
                        }
                    }
                    for (stamp, m) in messages {
                        publish(out, stamp, m);
                    }
                }
                Err(e) => {
                    let cause = e.to_string();
                    if topic_stats.reject(&cause, sample.received_ns, LOG_INTERVAL_NS) {
                        tracing::warn!(%cause, "rejected sample");
                    }
                }
            }
        }
    }
}

fn notice(out: &Senders, level: NoticeLevel, text: &str) {
    let m = ServerMessage::Notice(Notice {
        level,
        text: text.into(),
    });
    // No receiver yet is not an error.
    let _ = out.events.send(frame(wall_clock_ns(), &m));
}

fn publish(out: &Senders, stamp_ns: i64, m: ServerMessage) {
    match m {
        ServerMessage::Cloud(c) => {
            out.cloud.send_replace(Some(Arc::new(SharedCloud::new(
                next_seq(),
                stamp_ns,
                c.id,
                c.world_from_cloud,
                c.cloud,
            ))));
        }
        ServerMessage::Poses(_) => {
            out.poses.send_replace(Some(frame(stamp_ns, &m)));
        }
        ServerMessage::Ellipsoids { .. } => {
            out.ellipsoids.send_replace(Some(frame(stamp_ns, &m)));
        }
        ServerMessage::Telemetry(_) => {
            out.telemetry.send_replace(Some(frame(stamp_ns, &m)));
        }
        ServerMessage::Camera(_) => {
            out.camera.send_replace(Some(frame(stamp_ns, &m)));
        }
        ServerMessage::Event(_) | ServerMessage::Notice(_) => {
            let _ = out.events.send(frame(stamp_ns, &m));
        }
        ServerMessage::Hello(_)
        | ServerMessage::Mesh(_)
        | ServerMessage::Degraded(_)
        | ServerMessage::CompactCloud(_) => {}
    }
}

/// Opens the bridge's zenoh node (read-only by construction: it declares no publisher).
pub fn open_node(args: &NetArgs, robot: &str) -> Result<Node, String> {
    Node::open(args, robot, "xr-bridge").map_err(|e| format!("zenoh: {e}"))
}
