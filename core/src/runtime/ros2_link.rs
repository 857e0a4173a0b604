//! [`Ros2Link`]: spirit's streams shown to a ROS 2 graph on the same zenoh network (issue #17,
//! "Out"; what `spirit ros2` runs): a raw subscription to `spirit/<robot>/**` feeds a bounded
//! queue (full: dropped and counted, zenoh is never blocked), and one thread decodes each
//! sample (`viewer::decode`), converts it (`ros2::link::to_ros`) and publishes it on the ROS
//! topic of the config, as rmw_zenoh would; the 1 kHz authority state is thinned to the config's
//! rate, every switch of guidance or of its source passing at once (`ros2::link::AuthorityGate`).
//!
//! With a `[subscribe]` table ("In"), the link is also the ROS robot's side of spirit: a
//! subscription per configured ROS topic feeds a second bounded queue, and one thread assembles
//! the messages (`ros2::ingest::RosIngest`) into `sensor/points`, `robot/state`, `haptic/state`
//! and `cmd/pedal`, which spirit's own nodes (`perceive`, `authority`, viewers) read unchanged —
//! one source of truth for what a robot is, whatever it speaks. Every refusal (bytes, TF, a
//! missing attachment) is counted by topic and cause and logged; nothing is guessed.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{RecvTimeoutError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use super::lock;
use crate::cloud::PointCloud;
use crate::msg::cloud::cloud_to_foxglove;
use crate::msg::convert::{haptic_state_to_wire, pedal_to_wire, robot_state_to_wire};
use crate::msg::v1;
use crate::msg::{RawSample, Topic};
use crate::net::{
    NetError, Node, Ros2Node, Ros2Publisher, Ros2Sample, Ros2Subscriber, wall_clock_ns,
};
use crate::ros2::ingest::{IngestError, Inlet, RosIngest, SubscribeTopics};
use crate::ros2::key::Qos;
use crate::ros2::link::{AuthorityGate, Outlet, Ros2Config, Ros2LinkStats, to_ros};
use crate::ros2::msgs::CloudCounts;
use crate::viewer::{Decoded, decode};

/// Samples queued between zenoh's callback and the link's thread.
const QUEUE: usize = 1024;

/// A running link; [`Ros2Link::stop`] ends it and returns its figures.
pub struct Ros2Link {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Ros2LinkStats>>,
    stats: Arc<Mutex<Ros2LinkStats>>,
    _subscriber: crate::net::RawSubscriber,
    inbound: Option<Inbound>,
    _ros: Arc<Ros2Node>,
}

/// The inbound half: its thread and subscriptions.
struct Inbound {
    thread: Option<JoinHandle<()>>,
    _subscribers: Vec<Ros2Subscriber>,
}

impl Ros2Link {
    /// Declares the ROS node and its publishers on `node`'s session and starts forwarding.
    pub fn start(node: &Node, config: &Ros2Config) -> Result<Self, NetError> {
        config.validate()?;
        let ros = Arc::new(node.ros2_node(config.domain, &config.namespace, &config.node)?);
        let mut publishers: BTreeMap<Outlet, (String, Ros2Publisher)> = BTreeMap::new();
        for (outlet, topic, type_name, qos) in config.outlets() {
            publishers.insert(
                outlet,
                (topic.to_string(), ros.publisher(topic, type_name, qos)?),
            );
        }
        let (tx, rx) = sync_channel::<RawSample>(QUEUE);
        let dropped = Arc::new(AtomicU64::new(0));
        let subscriber = {
            let dropped = Arc::clone(&dropped);
            // What the ingest below publishes is the robot's own, on ROS already: not sent back.
            node.remote_raw_subscriber(move |s| {
                if let Err(TrySendError::Full(_)) = tx.try_send(s) {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            })?
        };
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(Mutex::new(Ros2LinkStats::default()));
        let thread = {
            let (stop, stats, config) = (Arc::clone(&stop), Arc::clone(&stats), config.clone());
            let dropped = Arc::clone(&dropped);
            let robot = node.robot().to_string();
            std::thread::Builder::new()
                .name("ros2 link".into())
                .spawn(move || {
                    let mut gate = AuthorityGate::new(config.publish.authority_rate_hz);
                    while !stop.load(Ordering::Relaxed) {
                        let sample = match rx.recv_timeout(Duration::from_millis(100)) {
                            Ok(s) => s,
                            Err(RecvTimeoutError::Timeout) => continue,
                            Err(RecvTimeoutError::Disconnected) => break,
                        };
                        let Some(topic) = sample.suffix(&robot).and_then(Topic::from_suffix)
                        else {
                            continue;
                        };
                        let decoded =
                            match decode(topic, sample.schema.as_deref(), &sample.payload) {
                                Ok(d) => d,
                                Err(e) => {
                                    tracing::warn!(error = %e, "ros2 link: refused");
                                    *lock(&stats)
                                        .refused
                                        .entry(format!("{}: {}", topic.suffix(), e.cause()))
                                        .or_insert(0) += 1;
                                    continue;
                                }
                            };
                        if let Decoded::Authority(a) = &decoded
                            && !gate.admit(a)
                        {
                            continue;
                        }
                        let Some((outlet, bytes)) = to_ros(&config, &robot, &decoded) else {
                            continue;
                        };
                        if let Some((ros_topic, publisher)) = publishers.get(&outlet) {
                            match publisher.put(bytes) {
                                Ok(()) => {
                                    *lock(&stats).published.entry(ros_topic.clone()).or_insert(0) +=
                                        1;
                                }
                                Err(e) => {
                                    tracing::warn!(topic = %ros_topic, error = %e, "ros2 publish failed");
                                }
                            }
                        }
                    }
                    let mut s = lock(&stats).clone();
                    s.dropped_queue_full = dropped.load(Ordering::Relaxed);
                    s
                })
                .map_err(|e| NetError::Zenoh(format!("ros2 link thread: {e}")))?
        };
        let inbound = match &config.subscribe {
            Some(topics) => Some(Inbound::start(
                node, &ros, config, topics, &stop, &stats, &dropped,
            )?),
            None => None,
        };
        Ok(Self {
            stop,
            thread: Some(thread),
            stats,
            _subscriber: subscriber,
            inbound,
            _ros: ros,
        })
    }

    /// The figures so far.
    pub fn stats(&self) -> Ros2LinkStats {
        lock(&self.stats).clone()
    }

    /// Stops forwarding and returns the figures.
    pub fn stop(mut self) -> Ros2LinkStats {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.inbound.as_mut().and_then(|i| i.thread.take()) {
            let _ = t.join();
        }
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_else(|| lock(&self.stats).clone())
    }
}

impl Drop for Ros2Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.inbound.as_mut().and_then(|i| i.thread.take()) {
            let _ = t.join();
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The pedal is republished this often while held or released (the authority's assist request
/// must stay fresh; teleop holds whatever its stamp).
const PEDAL_REPEAT_NS: i64 = 50_000_000;

/// spirit's publishers for what a ROS robot says.
struct Natives {
    points: crate::net::TypedPublisher<foxglove::messages::PointCloud>,
    robot: crate::net::TypedPublisher<v1::RobotState>,
    haptic: crate::net::TypedPublisher<v1::HapticState>,
    pedal: Option<crate::net::TypedPublisher<v1::Pedal>>,
}

impl Inbound {
    fn start(
        node: &Node,
        ros: &Ros2Node,
        config: &Ros2Config,
        topics: &SubscribeTopics,
        stop: &Arc<AtomicBool>,
        stats: &Arc<Mutex<Ros2LinkStats>>,
        dropped: &Arc<AtomicU64>,
    ) -> Result<Self, NetError> {
        topics.validate()?;
        let natives = Natives {
            points: node.publisher(Topic::SensorPoints)?,
            robot: node.publisher(Topic::RobotState)?,
            haptic: node.publisher(Topic::HapticState)?,
            pedal: if topics.pedal.is_empty() {
                None
            } else {
                Some(node.publisher(Topic::CmdPedal)?)
            },
        };
        let (tx, rx) = sync_channel::<(Inlet, String, Ros2Sample)>(QUEUE);
        let mut subscribers = Vec::new();
        for (inlet, topic, type_name) in topics.inlets() {
            let qos = match inlet {
                Inlet::Points => Qos::SENSOR_DATA,
                _ => Qos::DEFAULT,
            };
            let (tx, dropped, name) = (tx.clone(), Arc::clone(dropped), topic.to_string());
            subscribers.push(ros.subscriber(topic, type_name, qos, move |s| {
                if let Err(TrySendError::Full(_)) = tx.try_send((inlet, name.clone(), s)) {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            })?);
        }
        drop(tx);
        let mut ingest = RosIngest::new(topics, &config.world_frame);
        let (stop, stats) = (Arc::clone(stop), Arc::clone(stats));
        let has_pedal = natives.pedal.is_some();
        let thread = std::thread::Builder::new()
            .name("ros2 ingest".into())
            .spawn(move || {
                let mut pedal_heard = false;
                let mut last_pedal: Option<(i64, v1::PedalRequest, bool)> = None;
                // A decoded cloud whose sensor pose has not arrived yet, placed again as TF comes,
                // until its deadline (tf2's message filter does the same).
                let mut waiting: Option<Waiting> = None;
                let count = |inlet: Inlet, outcome: Outcome| {
                    let mut st = lock(&stats);
                    match outcome {
                        Ok(made) => {
                            for (suffix, non_finite) in made {
                                *st.ingested.entry(suffix.into()).or_insert(0) += 1;
                                st.non_finite_points += non_finite as u64;
                            }
                        }
                        Err(e) => {
                            let key = format!("{}: {}", inlet.label(), e.cause());
                            let n = st.ros_refused.entry(key).or_insert(0);
                            *n += 1;
                            // Each cause once loudly, then every thousandth.
                            if *n == 1 || n.is_multiple_of(1000) {
                                tracing::warn!(inlet = inlet.label(), count = *n, error = %e, "ros2: refused");
                            }
                        }
                    }
                };
                while !stop.load(Ordering::Relaxed) {
                    match rx.recv_timeout(Duration::from_millis(10)) {
                        Ok((inlet, topic, sample)) => {
                            pedal_heard |= inlet == Inlet::Pedal;
                            *lock(&stats).received.entry(topic).or_insert(0) += 1;
                            if inlet == Inlet::Points {
                                match decode_points(&sample) {
                                    Ok((cloud, counts)) => {
                                        let w = Waiting {
                                            cloud,
                                            non_finite: counts.non_finite,
                                            deadline_ns: sample.received_ns + CLOUD_TF_WAIT_NS,
                                        };
                                        if let Some(w) = place(&ingest, &natives, w, false, &count)
                                        {
                                            if waiting.is_some() {
                                                count(inlet, Err(InboundError::Superseded));
                                            }
                                            waiting = Some(w);
                                        }
                                    }
                                    Err(e) => count(inlet, Err(e)),
                                }
                            } else {
                                count(inlet, ingest_one(&mut ingest, &natives, inlet, &sample));
                            }
                            if matches!(inlet, Inlet::Tf | Inlet::TfStatic)
                                && let Some(w) = waiting.take()
                            {
                                waiting = place(&ingest, &natives, w, false, &count);
                            }
                        }
                        Err(RecvTimeoutError::Timeout) => {}
                        Err(RecvTimeoutError::Disconnected) => break,
                    }
                    if let Some(w) = waiting.take() {
                        let expired = wall_clock_ns() >= w.deadline_ns;
                        waiting = place(&ingest, &natives, w, expired, &count);
                    }
                    if has_pedal && pedal_heard {
                        let now = wall_clock_ns();
                        let (request, pressed) = ingest.pedal(now);
                        let wire = pedal_to_wire(now, request, pressed);
                        let request = wire.request();
                        let due = last_pedal.is_none_or(|(t, r, p)| {
                            r != request || p != pressed || now - t >= PEDAL_REPEAT_NS
                        });
                        if due && let Some(p) = &natives.pedal {
                            if let Err(e) = p.put(&wire) {
                                tracing::warn!(error = %e, "cmd/pedal publish failed");
                            }
                            last_pedal = Some((now, request, pressed));
                            *lock(&stats).ingested.entry("cmd/pedal".into()).or_insert(0) += 1;
                        }
                    }
                }
            })
            .map_err(|e| NetError::Zenoh(format!("ros2 ingest thread: {e}")))?;
        Ok(Self {
            thread: Some(thread),
            _subscribers: subscribers,
        })
    }
}

/// One ROS message through the ingest: the spirit topics it made (suffix, non-finite points
/// dropped) or why it was refused. rmw_zenoh drops a sample without a usable attachment; spirit
/// refuses it the same way, counted.
fn ingest_one(
    ingest: &mut RosIngest,
    natives: &Natives,
    inlet: Inlet,
    sample: &Ros2Sample,
) -> Outcome {
    if let Err(e) = &sample.attachment {
        return Err(InboundError::Attachment(e.to_string()));
    }
    let bytes = &sample.payload;
    let put_failed = |e: NetError| {
        tracing::warn!(error = %e, "ros2 ingest: publish failed");
    };
    match inlet {
        // Clouds go through `decode_points` and `place` (they may wait for TF).
        Inlet::Points => {}
        Inlet::Tf | Inlet::TfStatic => {
            if let Some(robot) = ingest.on_tf(bytes, inlet == Inlet::TfStatic)? {
                natives
                    .robot
                    .put(&robot_state_to_wire(&robot))
                    .unwrap_or_else(put_failed);
                return Ok(vec![(Topic::RobotState.suffix(), 0)]);
            }
        }
        Inlet::Mode => ingest.on_mode(bytes)?,
        Inlet::Joints => ingest.on_joints(bytes)?,
        Inlet::TaskGoal => ingest.on_task_goal(bytes)?,
        Inlet::HapticPose => {
            let hand = ingest.on_haptic_pose(bytes)?;
            natives
                .haptic
                .put(&haptic_state_to_wire(&hand))
                .unwrap_or_else(put_failed);
            return Ok(vec![(Topic::HapticState.suffix(), 0)]);
        }
        Inlet::Pedal => ingest.on_pedal(bytes, sample.received_ns)?,
    }
    Ok(Vec::new())
}

/// The spirit topics one ROS message made (suffix, non-finite points dropped), or why it was
/// refused.
type Outcome = Result<Vec<(&'static str, usize)>, InboundError>;

/// A decoded cloud waiting for its transform.
struct Waiting {
    cloud: PointCloud,
    non_finite: usize,
    deadline_ns: i64,
}

/// A ROS cloud's bytes decoded (attachment first, as every sample).
fn decode_points(sample: &Ros2Sample) -> Result<(PointCloud, CloudCounts), InboundError> {
    if let Err(e) = &sample.attachment {
        return Err(InboundError::Attachment(e.to_string()));
    }
    Ok(RosIngest::decode_cloud(&sample.payload)?)
}

/// Places `w` in the sensor frame and publishes it; gives it back to wait longer when TF has not
/// reached it yet and `give_up` is false; otherwise counts the outcome.
fn place(
    ingest: &RosIngest,
    natives: &Natives,
    w: Waiting,
    give_up: bool,
    count: &dyn Fn(Inlet, Outcome),
) -> Option<Waiting> {
    let mut w = w;
    match ingest.place_cloud(&mut w.cloud) {
        Ok(()) => {
            if let Err(e) = natives.points.put(&cloud_to_foxglove(&w.cloud)) {
                tracing::warn!(error = %e, "ros2 ingest: publish failed");
            }
            count(
                Inlet::Points,
                Ok(vec![(Topic::SensorPoints.suffix(), w.non_finite)]),
            );
            None
        }
        Err(e) if e.waits_for_tf() && !give_up => Some(w),
        Err(e) => {
            count(Inlet::Points, Err(e.into()));
            None
        }
    }
}

/// How long a cloud waits for TF to reach its stamp before it is refused (ns).
const CLOUD_TF_WAIT_NS: i64 = 200_000_000;

/// Why the inbound half refused a ROS sample.
#[derive(Debug, thiserror::Error)]
enum InboundError {
    /// A newer cloud arrived while this one waited for TF.
    #[error("a newer cloud arrived while this one waited for its transform")]
    Superseded,
    /// Without rmw_zenoh's attachment (rmw_zenoh drops these too).
    #[error("attachment: {0}")]
    Attachment(String),
    /// The message itself.
    #[error(transparent)]
    Ingest(#[from] IngestError),
}

impl InboundError {
    fn cause(&self) -> &'static str {
        match self {
            Self::Attachment(_) => "attachment",
            Self::Superseded => "superseded_waiting_for_tf",
            Self::Ingest(e) => e.cause(),
        }
    }
}
