//! [`Ros2Link`]: spirit's streams shown to a ROS 2 graph on the same zenoh network (issue #17,
//! "Out"; what `spirit ros2` runs): a raw subscription to `spirit/<robot>/**` feeds a bounded
//! queue (full: dropped and counted, zenoh is never blocked), and one thread decodes each
//! sample (`viewer::decode`), converts it (`ros2::link::to_ros`) and publishes it on the ROS
//! topic of the config, as rmw_zenoh would; the 1 kHz authority state is thinned to the config's
//! rate, every switch of guidance or of its source passing at once (`ros2::link::AuthorityGate`).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{RecvTimeoutError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use super::lock;
use crate::msg::{RawSample, Topic};
use crate::net::{NetError, Node, Ros2Node, Ros2Publisher};
use crate::ros2::link::{AuthorityGate, Outlet, Ros2Config, to_ros};
use crate::viewer::{Decoded, decode};

/// Samples queued between zenoh's callback and the link's thread.
const QUEUE: usize = 1024;

/// What a link did.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct Ros2LinkStats {
    /// Messages published, by ROS topic.
    pub published: BTreeMap<String, u64>,
    /// spirit samples refused (schema, bytes or values), by topic suffix and cause.
    pub refused: BTreeMap<String, u64>,
    /// Samples dropped because the queue was full.
    pub dropped_queue_full: u64,
}

/// A running link; [`Ros2Link::stop`] ends it and returns its figures.
pub struct Ros2Link {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Ros2LinkStats>>,
    stats: Arc<Mutex<Ros2LinkStats>>,
    _subscriber: crate::net::RawSubscriber,
    _ros: Arc<Ros2Node>,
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
            node.raw_subscriber(move |s| {
                if let Err(TrySendError::Full(_)) = tx.try_send(s) {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            })?
        };
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(Mutex::new(Ros2LinkStats::default()));
        let thread = {
            let (stop, stats, config) = (Arc::clone(&stop), Arc::clone(&stats), config.clone());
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
        Ok(Self {
            stop,
            thread: Some(thread),
            stats,
            _subscriber: subscriber,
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
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_else(|| lock(&self.stats).clone())
    }
}

impl Drop for Ros2Link {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
