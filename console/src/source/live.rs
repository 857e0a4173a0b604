//! [`LiveLink`]: the console as a zenoh node — a raw subscription to `spirit/<robot>/**`
//! decoded on an ingest thread into the shared model, liveliness of the other nodes, the pedal
//! publisher (operator only) and recording to MCAP.
//!
//! A supervisor's link also watches every other robot it hears of (`spirit/*/alive/**`): one
//! subscription and one [`ConsoleModel`] per robot, all fed by the same ingest thread, so the
//! console switches between robots by showing another model — no reconnect, nothing to wait
//! for, and the last minute of the robot switched to is already plotted.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, OnceLock, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use eframe::egui;
use spirit_core::authority::PedalRequest;
use spirit_core::eval::RecordingStats;
use spirit_core::msg::RawSample;
use spirit_core::msg::Topic;
use spirit_core::msg::convert::pedal_to_wire;
use spirit_core::msg::v1;
use spirit_core::net::wall_clock_ns;
use spirit_core::net::{
    AliveNodes, AliveRobots, NetArgs, Node, RawSubscriber, RobotsAuthority, TypedPublisher,
};
use spirit_core::record::RecorderOptions;
use spirit_core::ros2::link::Ros2Config;
use spirit_core::runtime::{RecorderNode, Ros2Link};

use crate::model::{Changed, ConsoleModel, EventKind};

/// Who sits at the console (DESIGN §4 roles).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum Role {
    /// May press the pedal (publishes `cmd/pedal`).
    Operator,
    /// Read-only: publishes nothing.
    Supervisor,
}

impl Role {
    /// Label.
    pub fn label(self) -> &'static str {
        match self {
            Self::Operator => "operator",
            Self::Supervisor => "supervisor",
        }
    }
}

/// Samples queued between zenoh's callback and the ingest thread. At 1 kHz × six topics this is
/// over a second of slack; a full queue is counted, never blocks zenoh.
const INGEST_QUEUE: usize = 16_384;

/// Robots a supervisor's link watches at most (its own included): each costs a subscription, a
/// model (a minute of plots, the newest cloud) and its share of the ingest thread. Robots beyond
/// it still show in the header's strip, with their authority state.
pub const MAX_WATCHED_ROBOTS: usize = 16;

/// Each watched robot's model, by name (the ingest thread routes samples by their key).
type Models = Arc<Mutex<std::collections::BTreeMap<String, Arc<Mutex<ConsoleModel>>>>>;

/// A live link to a running system.
pub struct LiveLink {
    node: Node,
    _subscriber: RawSubscriber,
    /// The other robots' subscriptions (supervisor), by robot.
    watching: std::collections::BTreeMap<String, RawSubscriber>,
    /// Robots heard of but not watched (over [`MAX_WATCHED_ROBOTS`], or refused): said once.
    unwatched: std::collections::BTreeSet<String>,
    models: Models,
    /// The twin every watched robot's model shows (the home model's).
    twin: Arc<crate::model::TwinView>,
    /// The ingest queue's sender, for the subscriptions declared later.
    ingest_tx: SyncSender<RawSample>,
    alive: AliveNodes,
    robots: AliveRobots,
    fleet: RobotsAuthority,
    pedal: Option<TypedPublisher<v1::Pedal>>,
    recorder: Option<RecorderNode>,
    recording_path: Option<PathBuf>,
    dropped: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    ingest: Option<JoinHandle<()>>,
    role: Role,
    wake: Arc<Wake>,
    ros2: Option<Ros2Link>,
    /// The ROS 2 nodes of the linked robot's domain (`--ros2`).
    ros2_nodes: Option<spirit_core::net::Ros2GraphNodes>,
}

/// Wakes the GUI when samples arrive, with at most two outstanding requests between frames:
/// egui keeps every request's cause until its next frame, and a hidden window may run none.
#[derive(Default)]
struct Wake {
    ctx: OnceLock<egui::Context>,
    /// 0 none, 1 a delayed repaint requested, 2 an immediate one.
    requested: AtomicU8,
    /// The frame pacer's interval (ns; 0 until the GUI sets one: 33 ms).
    interval_ns: AtomicU64,
}

impl Wake {
    fn request(&self, urgent: bool) {
        let Some(ctx) = self.ctx.get() else {
            return;
        };
        let level = if urgent { 2 } else { 1 };
        if self.requested.fetch_max(level, Ordering::AcqRel) < level {
            if urgent {
                ctx.request_repaint();
            } else {
                let ns = self.interval_ns.load(Ordering::Relaxed);
                ctx.request_repaint_after(if ns == 0 {
                    Duration::from_millis(33)
                } else {
                    Duration::from_nanos(ns)
                });
            }
        }
    }
}

/// Locks the shared model (a panicked holder leaves usable data: the model has no invariants a
/// half-applied sample breaks).
pub fn lock(model: &Mutex<ConsoleModel>) -> std::sync::MutexGuard<'_, ConsoleModel> {
    model.lock().unwrap_or_else(PoisonError::into_inner)
}

impl LiveLink {
    /// Opens a zenoh session with `args` for `robot` as `role` and feeds `model`. Call
    /// [`Self::wake_on`] with the GUI's context so arrivals repaint it.
    pub fn connect(
        args: &NetArgs,
        robot: &str,
        role: Role,
        model: Arc<Mutex<ConsoleModel>>,
    ) -> Result<Self, String> {
        let name = format!("console-{}-{}", role.label(), std::process::id());
        let node = Node::open(args, robot, &name).map_err(|e| format!("zenoh: {e}"))?;
        let (tx, rx): (SyncSender<RawSample>, Receiver<RawSample>) = sync_channel(INGEST_QUEUE);
        let dropped = Arc::new(AtomicU64::new(0));
        let subscriber = node
            .raw_subscriber(enqueue(tx.clone(), Arc::clone(&dropped)))
            .map_err(|e| format!("zenoh subscriber: {e}"))?;
        let alive = node
            .alive_nodes()
            .map_err(|e| format!("zenoh liveliness: {e}"))?;
        let robots = node
            .alive_robots()
            .map_err(|e| format!("zenoh liveliness: {e}"))?;
        let fleet = node
            .robots_authority()
            .map_err(|e| format!("zenoh subscriber (every robot's authority state): {e}"))?;
        let pedal = match role {
            Role::Operator => Some(
                node.publisher::<v1::Pedal>(Topic::CmdPedal)
                    .map_err(|e| format!("zenoh pedal publisher: {e}"))?,
            ),
            Role::Supervisor => None,
        };
        let stop = Arc::new(AtomicBool::new(false));
        let s = Arc::clone(&stop);
        let wake = Arc::new(Wake::default());
        let w = Arc::clone(&wake);
        let twin = Arc::clone(&lock(&model).twin);
        let models: Models = Arc::new(Mutex::new(std::collections::BTreeMap::from([(
            robot.to_string(),
            model,
        )])));
        let m = Arc::clone(&models);
        let ingest = std::thread::Builder::new()
            .name("console-ingest".into())
            .spawn(move || ingest_loop(&rx, &m, &w, &s))
            .map_err(|e| format!("ingest thread: {e}"))?;
        Ok(Self {
            node,
            _subscriber: subscriber,
            watching: std::collections::BTreeMap::new(),
            unwatched: std::collections::BTreeSet::new(),
            models,
            twin,
            ingest_tx: tx,
            alive,
            robots,
            fleet,
            pedal,
            recorder: None,
            recording_path: None,
            dropped,
            stop,
            ingest: Some(ingest),
            role,
            wake,
            ros2: None,
            ros2_nodes: None,
        })
    }

    /// Joins a ROS 2 robot on the same zenoh network (`--ros2 FILE.toml`): a
    /// [`Ros2Link`] on this console's session makes the robot's cloud, TF, mode, haptic device
    /// and pedal spirit's topics (which this console and spirit's nodes read) and shows spirit's
    /// streams to ROS, as `spirit ros2` does.
    pub fn with_ros2(mut self, config: &Ros2Config) -> Result<Self, String> {
        self.ros2 =
            Some(Ros2Link::start(&self.node, config).map_err(|e| format!("ROS 2 link: {e}"))?);
        self.ros2_nodes =
            Some(self.node.ros2_graph_nodes(config.domain).map_err(|e| {
                format!("ROS 2 graph (liveliness of domain {}): {e}", config.domain)
            })?);
        Ok(self)
    }

    /// The ROS 2 nodes alive in the linked robot's domain, by fully qualified name (this
    /// console's own link node included), if there is a ROS 2 link.
    pub fn ros2_nodes(&self) -> Option<std::collections::BTreeSet<String>> {
        self.ros2_nodes.as_ref().map(|g| {
            g.snapshot()
                .iter()
                .map(spirit_core::ros2::key::AnnouncedNode::fully_qualified)
                .collect()
        })
    }

    /// What the ROS 2 link has done, if there is one.
    pub fn ros2_stats(&self) -> Option<spirit_core::ros2::link::Ros2LinkStats> {
        self.ros2.as_ref().map(Ros2Link::stats)
    }

    /// Repaints `ctx` when samples arrive: at once for an authority change, within one frame
    /// interval otherwise (33 ms, or the pacer's: [`Self::set_frame_interval`]). Only a context that runs
    /// frames may be given: egui keeps every repaint request's cause until its next frame.
    pub fn wake_on(&self, ctx: &egui::Context) {
        let _ = self.wake.ctx.set(ctx.clone());
    }

    /// The GUI's frame interval now (the frame pacer's): data that is not urgent repaints at
    /// that pace, so arrivals cannot drive the frame rate above it.
    pub fn set_frame_interval(&self, interval: Duration) {
        let ns = u64::try_from(interval.as_nanos())
            .unwrap_or(u64::MAX)
            .max(1);
        self.wake.interval_ns.store(ns, Ordering::Relaxed);
    }

    /// Called at the start of every frame: the requests made so far are being served.
    pub fn frame_started(&self) {
        self.wake.requested.store(0, Ordering::Release);
    }

    /// The role.
    pub fn role(&self) -> Role {
        self.role
    }

    /// The robot this link's node belongs to (`--robot`): an operator's, the only one it shows.
    pub fn home_robot(&self) -> &str {
        self.node.robot()
    }

    /// Whether this console may show another robot than its own: a supervisor may; an
    /// operator console stays bound to the robot its pedal drives.
    pub fn can_switch(&self) -> bool {
        self.role == Role::Supervisor
    }

    /// Starts watching every robot in `robots` not watched yet (a supervisor's link; an
    /// operator's watches its own only), up to [`MAX_WATCHED_ROBOTS`]. Returns what to log:
    /// each robot now watched, or why one could not be.
    pub fn watch(&mut self, robots: impl IntoIterator<Item = String>) -> Vec<String> {
        let mut said = Vec::new();
        if !self.can_switch() {
            return said;
        }
        for robot in robots {
            let mut models = self.models.lock().unwrap_or_else(PoisonError::into_inner);
            if models.contains_key(&robot) || self.unwatched.contains(&robot) {
                continue;
            }
            if models.len() >= MAX_WATCHED_ROBOTS {
                said.push(format!(
                    "robot {robot} not watched: {MAX_WATCHED_ROBOTS} robots are already \
                     (its authority state stays in the strip)"
                ));
                self.unwatched.insert(robot);
                continue;
            }
            match self.node.raw_subscriber_of(
                &robot,
                enqueue(self.ingest_tx.clone(), Arc::clone(&self.dropped)),
            ) {
                Ok(sub) => {
                    models.insert(
                        robot.clone(),
                        Arc::new(Mutex::new(ConsoleModel::new(
                            robot.clone(),
                            Arc::clone(&self.twin),
                        ))),
                    );
                    self.watching.insert(robot.clone(), sub);
                    said.push(format!(
                        "watching robot {robot}: one click away in the strip"
                    ));
                }
                Err(e) => {
                    said.push(format!("robot {robot} not watched: {e}"));
                    self.unwatched.insert(robot);
                }
            }
        }
        said
    }

    /// The model of `robot`, if this link watches it.
    pub fn model_of(&self, robot: &str) -> Option<Arc<Mutex<ConsoleModel>>> {
        self.models
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(robot)
            .cloned()
    }

    /// Every watched robot's model, by robot name.
    pub fn models(&self) -> Vec<(String, Arc<Mutex<ConsoleModel>>)> {
        self.models
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .map(|(r, m)| (r.clone(), Arc::clone(m)))
            .collect()
    }

    /// Samples dropped because the ingest queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Nodes alive now.
    pub fn alive(&self) -> std::collections::BTreeSet<String> {
        self.alive.names().into_iter().collect()
    }

    /// Every robot's newest authority state heard on this network (what the ACL lets this
    /// identity hear), for the header's strip.
    pub fn fleet(&self) -> std::collections::BTreeMap<String, spirit_core::net::RobotAuthority> {
        self.fleet.snapshot()
    }

    /// Per robot, the node names more than one process holds (two robots given one name), this
    /// link's own robot from its own liveliness subscription.
    pub fn same_name(
        &self,
    ) -> std::collections::BTreeMap<String, std::collections::BTreeMap<String, usize>> {
        let mut same = self.robots.same_name();
        let own = self.alive.same_name();
        if own.is_empty() {
            same.remove(self.node.robot());
        } else {
            same.insert(self.node.robot().to_string(), own);
        }
        same
    }

    /// The robots with nodes alive on this network, and their nodes (what the ACL lets this
    /// identity hear).
    pub fn robots(&self) -> std::collections::BTreeMap<String, std::collections::BTreeSet<String>> {
        self.robots.snapshot()
    }

    /// Publishes the pedal; a supervisor link refuses (and the router's ACL would too).
    pub fn publish_pedal(&self, request: PedalRequest, pressed: bool) -> Result<(), String> {
        let Some(p) = &self.pedal else {
            return Err("supervisor console: the pedal is not published".into());
        };
        p.put(&pedal_to_wire(wall_clock_ns(), request, pressed))
            .map_err(|e| format!("publishing cmd/pedal: {e}"))
    }

    /// Starts recording every topic of `robot` (the one shown) to `path` (MCAP).
    pub fn start_recording(&mut self, robot: &str, path: &Path) -> Result<(), String> {
        if self.recorder.is_some() {
            return Err("already recording".into());
        }
        let r = RecorderNode::start_for(&self.node, robot, path, RecorderOptions::default())
            .map_err(|e| format!("recording to {}: {e}", path.display()))?;
        self.recorder = Some(r);
        self.recording_path = Some(path.to_path_buf());
        Ok(())
    }

    /// Stops recording; returns what was written.
    pub fn stop_recording(&mut self) -> Result<Option<RecordingStats>, String> {
        self.recording_path = None;
        match self.recorder.take() {
            Some(r) => r.stop().map(Some).map_err(|e| format!("recording: {e}")),
            None => Ok(None),
        }
    }

    /// The file being recorded, if any.
    pub fn recording_path(&self) -> Option<&Path> {
        self.recording_path.as_deref()
    }
}

/// zenoh's callback: queue the sample for the ingest thread, count it when the queue is full
/// (never block zenoh).
fn enqueue(tx: SyncSender<RawSample>, dropped: Arc<AtomicU64>) -> impl Fn(RawSample) + Send + Sync {
    move |s| {
        if let Err(TrySendError::Full(_)) = tx.try_send(s) {
            dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Drop for LiveLink {
    fn drop(&mut self) {
        if let Some(r) = self.recorder.take()
            && let Err(e) = r.stop()
        {
            tracing::error!("closing the recording: {e}");
        }
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.ingest.take() {
            let _ = h.join();
        }
    }
}

fn ingest_loop(rx: &Receiver<RawSample>, models: &Models, wake: &Wake, stop: &AtomicBool) {
    // Samples of one drain, by robot: each robot's model is locked once per drain.
    let mut by_robot: std::collections::BTreeMap<String, Vec<RawSample>> =
        std::collections::BTreeMap::new();
    while !stop.load(Ordering::Relaxed) {
        let first = match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(s) => s,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => return,
        };
        for s in std::iter::once(first).chain(rx.try_iter().take(4096)) {
            if let Some(r) = s.robot() {
                if let Some(v) = by_robot.get_mut(r) {
                    v.push(s);
                } else {
                    let r = r.to_string();
                    by_robot.insert(r, vec![s]);
                }
            }
        }
        let mut urgent = false;
        let mut any = false;
        for (robot, samples) in &mut by_robot {
            if samples.is_empty() {
                continue;
            }
            let model = models
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .get(robot)
                .cloned();
            let Some(model) = model else {
                samples.clear();
                continue;
            };
            // Drain what is queued under one lock: fewer lock round trips at 1 kHz.
            let mut m = lock(&model);
            for s in samples.drain(..) {
                let changed = m.ingest(&s);
                // Only an authority change is drawn at once (the operator must see guidance
                // go off without waiting); clouds and estimates come at the paced rate.
                urgent |= changed == Changed::Authority;
                any |= changed != Changed::Nothing;
            }
        }
        if urgent || any {
            wake.request(urgent);
        }
    }
}

/// Logs a recording's end into the model.
pub fn log_recording(model: &mut ConsoleModel, stats: &RecordingStats) {
    model.log(
        wall_clock_ns(),
        EventKind::Recording,
        format!(
            "recording stopped: {} — {} messages, {} bytes{}",
            stats.path.display(),
            stats.messages,
            stats.bytes,
            if stats.dropped_queue_full > 0 {
                format!(", {} dropped (queue full)", stats.dropped_queue_full)
            } else {
                String::new()
            }
        ),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    fn causes_after(requests: impl Fn(&Wake)) -> usize {
        let wake = Wake::default();
        let ctx = egui::Context::default();
        let _ = wake.ctx.set(ctx.clone());
        requests(&wake);
        let mut n = 0;
        let mut out = ctx.run_ui(egui::RawInput::default(), |ui| {
            n = ui.ctx().repaint_causes().len();
        });
        out.textures_delta.clear();
        n
    }

    #[test]
    fn a_burst_of_samples_leaves_at_most_two_repaint_requests_per_frame() {
        // 1 kHz robot state for 10 s with no frame in between (a hidden window): egui would
        // keep 10 000 causes without the latch.
        let n = causes_after(|w| {
            for i in 0..10_000 {
                w.request(i % 100 == 0);
            }
        });
        assert!(n <= 2, "{n} repaint causes kept");
        assert!(
            causes_after(|w| w.request(false)) >= 1,
            "a sample still wakes the GUI"
        );
    }
}
