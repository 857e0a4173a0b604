//! [`run_zenoh`]: every node a zenoh session of its own in one process, on loopback, on the wall
//! clock — the embedded demo. Nodes: `sim` (robot physics at 1 kHz), `sensor` (depth frames),
//! `haptic` (device + scripted operator at 1 kHz), `perceive` (one estimate per cloud),
//! `authority` (the 1 kHz control loop). Peer links form a full mesh on `tcp/127.0.0.1`; there is
//! no router, so no ACL applies here (DESIGN §4) — deployments use `spirit router`.

use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;

use super::control::{ControlInputs, ReceivedEstimate};
use super::failure::FailureKind;
use super::lockstep::{PerceptionLog, TICK_NS, is_correct};
use super::perceive::{PoseEstimator, perceive};
use super::recorder_node::RecorderNode;
use super::scenario::{DemoSummary, Monitor, Quantiles, RunFigures, ScenarioConfig};
use super::setup::{DemoSetup, RunNodes};
use crate::msg::cloud::{cloud_from_foxglove, cloud_to_foxglove};
use crate::msg::convert::{
    authority_event_to_wire, authority_state_to_wire, estimate_from_wire, haptic_state_from_wire,
    haptic_state_to_wire, pedal_from_wire, robot_state_from_wire, robot_state_to_wire,
    wrench_from_wire, wrench_to_wire,
};
use crate::msg::schema::WireMessage;
use crate::msg::v1;
use crate::net::{NetArgs, NetError, Node, Topic, TypedPublisher, wall_clock_ns};
use crate::record::RecorderOptions;

/// The robot name in key expressions of the demo: `spirit/demo/…`.
pub const DEMO_ROBOT: &str = "demo";

/// Options of a zenoh run besides the scenario.
#[derive(Debug, Clone, Default)]
pub struct LiveOptions {
    /// Extra endpoints the `sim` node listens on, for outside clients (consoles, routers, tools).
    pub listen: Vec<String>,
    /// Print a one-line status to stderr this often (s).
    pub status_every_s: Option<f64>,
    /// Threads for perception and the sensor's ray casting (0 counts as 1).
    pub perception_threads: usize,
    /// Run the three 1 kHz loops with SCHED_FIFO priority (where permitted).
    pub realtime: bool,
    /// Record every topic to this MCAP file (a sixth node, `recorder`).
    pub record: Option<std::path::PathBuf>,
}

/// Picks a free TCP port on 127.0.0.1 (bind to :0 and release; zenoh cannot report the port it
/// bound without its unstable API, TOOLCHAIN.md).
pub fn free_loopback_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

/// A publisher that counts what it sent.
struct Counted<M> {
    publisher: TypedPublisher<M>,
    key: String,
    sent: Arc<AtomicU64>,
}

impl<M: WireMessage> Counted<M> {
    fn put(&self, m: &M) {
        match self.publisher.put(m) {
            Ok(()) => {
                self.sent.fetch_add(1, Ordering::Relaxed);
            }
            Err(e) => tracing::warn!(key = %self.key, error = %e, "publish failed"),
        }
    }
}

/// Per-key publication counters shared by the nodes.
#[derive(Default, Clone)]
struct Counters(Arc<Mutex<BTreeMap<String, Arc<AtomicU64>>>>);

impl Counters {
    fn publisher<M: WireMessage>(&self, node: &Node, topic: Topic) -> Result<Counted<M>, NetError> {
        let key = topic.key(DEMO_ROBOT);
        let sent = Arc::clone(
            self.0
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .entry(key.clone())
                .or_default(),
        );
        Ok(Counted {
            publisher: node.publisher::<M>(topic)?,
            key,
            sent,
        })
    }

    fn snapshot(&self) -> BTreeMap<String, u64> {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .map(|(k, v)| (k.clone(), v.load(Ordering::Relaxed)))
            .collect()
    }
}

/// Sleeps until `deadline` and returns how late it woke (µs).
fn sleep_until(deadline: Instant) -> f64 {
    let now = Instant::now();
    if deadline > now {
        thread::sleep(deadline - now);
    }
    Instant::now()
        .saturating_duration_since(deadline)
        .as_secs_f64()
        * 1e6
}

/// Asks for real-time (SCHED_FIFO) scheduling of the calling 1 kHz loop thread. Needs
/// CAP_SYS_NICE or root; without it the loop runs at normal priority and this is logged once.
fn realtime_priority(loop_name: &str) {
    use thread_priority::{
        RealtimeThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_thread_priority_and_policy, thread_native_id,
    };
    let priority = ThreadPriority::Crossplatform(80u8.try_into().unwrap_or_default());
    let policy = ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo);
    if let Err(e) = set_thread_priority_and_policy(thread_native_id(), priority, policy) {
        tracing::warn!(loop_name, error = ?e, "no real-time priority for the control loop; jitter will be higher");
    }
}

/// State the nodes share inside the process only for measurement and the sensor's pose (the
/// camera is part of the robot); everything the control path uses travels over zenoh.
struct Shared {
    stop: AtomicBool,
    world_from_sensor: Mutex<Isometry3<f64>>,
    /// Capture stamp → true `world_from_sensor` (the simulator's ground truth, for scoring).
    truth: Mutex<VecDeque<(i64, Isometry3<f64>)>>,
    status: Mutex<String>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Runs `config` with every node on zenoh until the tasks are done or the duration passes.
pub fn run_zenoh(
    setup: &DemoSetup,
    config: &ScenarioConfig,
    mut estimator: Box<dyn PoseEstimator>,
    options: &LiveOptions,
) -> Result<DemoSummary, String> {
    let names = ["sim", "sensor", "haptic", "perceive", "authority"];
    let ports = names
        .iter()
        .map(|_| free_loopback_port())
        .collect::<std::io::Result<Vec<_>>>()
        .map_err(|e| format!("no free loopback port: {e}"))?;
    let mut nodes = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let mut args = NetArgs::loopback(Some(format!("tcp/127.0.0.1:{}", ports[i])), None);
        args.connect = ports[..i]
            .iter()
            .map(|p| format!("tcp/127.0.0.1:{p}"))
            .collect();
        if i == 0 {
            args.listen.extend(options.listen.iter().cloned());
        }
        nodes.push(Node::open(&args, DEMO_ROBOT, name).map_err(|e| format!("node {name}: {e}"))?);
    }
    let recorder = match &options.record {
        Some(path) => {
            let mut args = NetArgs::loopback(None, None);
            args.connect = ports.iter().map(|p| format!("tcp/127.0.0.1:{p}")).collect();
            let node = Node::open(&args, DEMO_ROBOT, "recorder")
                .map_err(|e| format!("node recorder: {e}"))?;
            let recorder = RecorderNode::start(&node, path, RecorderOptions::default())
                .map_err(|e| e.to_string())?;
            Some((recorder, node))
        }
        None => None,
    };
    let mut nodes = nodes.into_iter();
    let (
        Some(sim_node),
        Some(sensor_node),
        Some(haptic_node),
        Some(perceive_node),
        Some(authority_node),
    ) = (
        nodes.next(),
        nodes.next(),
        nodes.next(),
        nodes.next(),
        nodes.next(),
    )
    else {
        return Err("opening nodes".into());
    };
    // Perception and ray casting share one worker so the 1 kHz loops keep a core on a 2-core
    // machine (measured: with rayon's default pool the loop's p99 lateness was 3 ms).
    let workers = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .num_threads(options.perception_threads.max(1))
            .thread_name(|i| format!("perception-{i}"))
            .build()
            .map_err(|e| format!("perception worker pool: {e}"))?,
    );
    let realtime = options.realtime;
    let start_ns = wall_clock_ns();
    let schedule = Arc::new(config.schedule.clone());
    let shared = Arc::new(Shared {
        stop: AtomicBool::new(false),
        world_from_sensor: Mutex::new(Isometry3::identity()),
        truth: Mutex::new(VecDeque::new()),
        status: Mutex::new(String::new()),
    });
    let counters = Counters::default();
    let net = |e: NetError| e.to_string();

    let RunNodes {
        mut robot,
        mut sensor,
        mut haptic,
        mut control,
    } = setup.nodes(config, &schedule, start_ns)?;

    // sim: physics at 1 kHz, commanded by cmd/wrench.
    *lock(&shared.world_from_sensor) = robot.world_from_sensor();
    let robot_pub = counters
        .publisher::<v1::RobotState>(&sim_node, Topic::RobotState)
        .map_err(net)?;
    let wrench_sub = sim_node
        .latest::<v1::Wrench>(Topic::CmdWrench)
        .map_err(net)?;
    let duration_ns = config.duration_ns;
    let sim_shared = Arc::clone(&shared);
    let sim = thread::Builder::new()
        .name("sim".into())
        .spawn(move || {
            if realtime {
                realtime_priority("sim");
            }
            let t0 = Instant::now();
            let mut k: u32 = 0;
            let mut last_cmd = 0;
            while !sim_shared.stop.load(Ordering::Relaxed) {
                k += 1;
                sleep_until(t0 + Duration::from_millis(u64::from(k)));
                let now = wall_clock_ns();
                if let Some((m, received)) = wrench_sub.newer_than(last_cmd) {
                    last_cmd = received;
                    if let Ok((_, w)) = wrench_from_wire(&m) {
                        robot.command(received, w);
                    }
                }
                robot.step(now, TICK_NS as f64 * 1e-9);
                *lock(&sim_shared.world_from_sensor) = robot.world_from_sensor();
                robot_pub.put(&robot_state_to_wire(&robot.snapshot()));
                if robot.task().is_complete() || now - start_ns >= duration_ns {
                    sim_shared.stop.store(true, Ordering::Relaxed);
                }
            }
            (robot.task().results().to_vec(), sim_node)
        })
        .map_err(|e| e.to_string())?;

    // sensor: frames at the configured rate from the robot's camera.
    let cloud_pub = counters
        .publisher::<foxglove::messages::PointCloud>(&sensor_node, Topic::SensorPoints)
        .map_err(net)?;
    let sensor_shared = Arc::clone(&shared);
    let sensor_workers = Arc::clone(&workers);
    let period = config.sensor_period_ns();
    let sensor = thread::Builder::new()
        .name("sensor".into())
        .spawn(move || {
            let t0 = Instant::now();
            let mut k: u64 = 0;
            while !sensor_shared.stop.load(Ordering::Relaxed) {
                sleep_until(t0 + Duration::from_nanos(k * period as u64));
                k += 1;
                let now = wall_clock_ns();
                let pose = *lock(&sensor_shared.world_from_sensor);
                match sensor_workers.install(|| sensor.capture(now, &pose)) {
                    Ok(Some(cloud)) => {
                        let mut truth = lock(&sensor_shared.truth);
                        truth.push_back((now, pose));
                        if truth.len() > 64 {
                            truth.pop_front();
                        }
                        drop(truth);
                        cloud_pub.put(&cloud_to_foxglove(&cloud));
                    }
                    Ok(None) => {}
                    Err(e) => tracing::warn!(error = %e, "sensor capture failed"),
                }
            }
            sensor_node
        })
        .map_err(|e| e.to_string())?;

    // haptic: the operator at 1 kHz, feeling haptic/feedback.
    let haptic_pub = counters
        .publisher::<v1::HapticState>(&haptic_node, Topic::HapticState)
        .map_err(net)?;
    let haptic_robot_sub = haptic_node
        .latest::<v1::RobotState>(Topic::RobotState)
        .map_err(net)?;
    let feedback_sub = haptic_node
        .latest::<v1::Wrench>(Topic::HapticFeedback)
        .map_err(net)?;
    let haptic_shared = Arc::clone(&shared);
    let haptic = thread::Builder::new()
        .name("haptic".into())
        .spawn(move || {
            if realtime {
                realtime_priority("haptic");
            }
            let t0 = Instant::now();
            let mut k: u32 = 0;
            while !haptic_shared.stop.load(Ordering::Relaxed) {
                k += 1;
                sleep_until(t0 + Duration::from_millis(u64::from(k)));
                let now = wall_clock_ns();
                let goal = haptic_robot_sub
                    .get()
                    .and_then(|(m, _)| robot_state_from_wire(&m).ok())
                    .and_then(|r| r.task_goal);
                if let Some((w, _)) = feedback_sub.get()
                    && let Ok((_, w)) = wrench_from_wire(&w)
                {
                    haptic.feedback(w);
                }
                haptic.step(now, goal.as_ref(), TICK_NS as f64 * 1e-9);
                haptic_pub.put(&haptic_state_to_wire(&haptic.snapshot()));
            }
            haptic_node
        })
        .map_err(|e| e.to_string())?;

    // perceive: one estimate per new cloud, for the robot's current mode.
    let estimate_pub = counters
        .publisher::<v1::Estimate>(&perceive_node, Topic::PerceptionEstimate)
        .map_err(net)?;
    let cloud_sub = perceive_node
        .latest::<foxglove::messages::PointCloud>(Topic::SensorPoints)
        .map_err(net)?;
    let perceive_robot_sub = perceive_node
        .latest::<v1::RobotState>(Topic::RobotState)
        .map_err(net)?;
    let perceive_shared = Arc::clone(&shared);
    let monitor_schedule = Arc::clone(&schedule);
    let perceive_thread = thread::Builder::new()
        .name("perceive".into())
        .spawn(move || {
            let mut last = 0;
            let mut log = PerceptionLog::default();
            while !perceive_shared.stop.load(Ordering::Relaxed) {
                let Some((m, received)) = cloud_sub.newer_than(last) else {
                    thread::sleep(Duration::from_micros(500));
                    continue;
                };
                last = received;
                let mode = perceive_robot_sub
                    .get()
                    .and_then(|(r, _)| robot_state_from_wire(&r).ok())
                    .and_then(|r| r.mode);
                let (Ok(cloud), Some(mode)) = (cloud_from_foxglove(&m), mode) else {
                    continue;
                };
                let out = workers.install(|| perceive(estimator.as_mut(), mode, &cloud));
                let noisy = schedule.active(cloud.stamp_ns() - start_ns).map(|w| w.kind)
                    == Some(FailureKind::NoiseBurst);
                log.add(&out, noisy);
                estimate_pub.put(&out.to_wire(estimator.method(), wall_clock_ns()));
            }
            (log, perceive_node)
        })
        .map_err(|e| e.to_string())?;

    // authority: the control loop at 1 kHz.
    let staleness_ns = control.params().authority.staleness_ns;
    let wrench_pub = counters
        .publisher::<v1::Wrench>(&authority_node, Topic::CmdWrench)
        .map_err(net)?;
    let state_pub = counters
        .publisher::<v1::AuthorityState>(&authority_node, Topic::AuthorityState)
        .map_err(net)?;
    let events_pub = counters
        .publisher::<v1::AuthorityEvent>(&authority_node, Topic::AuthorityEvents)
        .map_err(net)?;
    let feedback_pub = counters
        .publisher::<v1::Wrench>(&authority_node, Topic::HapticFeedback)
        .map_err(net)?;
    let estimate_sub = authority_node
        .latest::<v1::Estimate>(Topic::PerceptionEstimate)
        .map_err(net)?;
    let robot_sub = authority_node
        .latest::<v1::RobotState>(Topic::RobotState)
        .map_err(net)?;
    let hand_sub = authority_node
        .latest::<v1::HapticState>(Topic::HapticState)
        .map_err(net)?;
    let pedal_sub = authority_node
        .latest::<v1::Pedal>(Topic::CmdPedal)
        .map_err(net)?;
    let grace = period + 200_000_000;
    let world_from_partition = setup.world_from_partition;
    let authority_shared = Arc::clone(&shared);
    let authority = thread::Builder::new()
        .name("authority".into())
        .spawn(move || {
            if realtime {
                realtime_priority("authority");
            }
            let mut monitor = Monitor::new(start_ns, Arc::clone(&monitor_schedule), grace);
            let mut jitter = Histogram::default();
            let mut est_latency = Histogram::default();
            let mut estimate: Option<ReceivedEstimate> = None;
            let mut estimate_correct = None;
            let (mut last_est, mut last_hand) = (0, 0);
            let t0 = Instant::now();
            let mut k: u64 = 0;
            while !authority_shared.stop.load(Ordering::Relaxed) {
                k += 1;
                jitter.add(sleep_until(t0 + Duration::from_millis(k)));
                let now = wall_clock_ns();
                let mut published_ns = None;
                if let Some((m, received)) = estimate_sub.newer_than(last_est) {
                    last_est = received;
                    if let Ok((input, pose)) = estimate_from_wire(&m) {
                        published_ns =
                            Some(input.stamp_ns + i64::try_from(m.latency_ns).unwrap_or(0));
                        estimate_correct = if input.perception_error.is_none() {
                            lock(&authority_shared.truth)
                                .iter()
                                .find(|(t, _)| *t == input.stamp_ns)
                                .map(|(_, world_from_sensor)| {
                                    let truth = world_from_partition[input.mode.index()].inverse()
                                        * world_from_sensor;
                                    is_correct(&pose, &truth)
                                })
                        } else {
                            None
                        };
                        estimate = Some(ReceivedEstimate {
                            input,
                            partition_from_sensor: pose,
                        });
                    }
                }
                if let Some((m, received)) = hand_sub.newer_than(last_hand) {
                    last_hand = received;
                    if let Ok(h) = haptic_state_from_wire(&m) {
                        control.haptic(h);
                    }
                }
                let robot = robot_sub
                    .get()
                    .and_then(|(m, _)| robot_state_from_wire(&m).ok());
                let pedal = pedal_sub.get().and_then(|(m, _)| pedal_from_wire(&m).ok());
                let out = control.tick(&ControlInputs {
                    now_ns: now,
                    estimate: estimate.as_ref(),
                    robot: robot.as_ref(),
                    pedal,
                    fixture_disturbance_m: monitor_schedule.fixture_offset_m(now - start_ns),
                });
                wrench_pub.put(&wrench_to_wire(now, "world", &out.wrench));
                state_pub.put(&authority_state_to_wire(now, &out.decision, out.mode));
                if let Some(p) = published_ns {
                    est_latency.add((wall_clock_ns() - p) as f64 * 1e-3);
                }
                for e in &out.events {
                    events_pub.put(&authority_event_to_wire(e));
                }
                feedback_pub.put(&wrench_to_wire(now, "world", &out.feedback));
                monitor.observe(now, &out, estimate_correct);
                if k.is_multiple_of(250) {
                    *lock(&authority_shared.status) = format!(
                        "t {:5.1} s  mode {:<11}  α {}  tr Σ {:9.2e} / β {:9.2e}  {}",
                        (now - start_ns) as f64 * 1e-9,
                        out.mode.map_or("done", |m| m.name()),
                        if out.decision.alpha < 1.0 {
                            "½ assist"
                        } else {
                            "1 teleop"
                        },
                        out.decision.metric.unwrap_or(f64::NAN),
                        out.decision.beta.unwrap_or(f64::NAN),
                        crate::msg::convert::reason_text(&out.decision.reason).0,
                    );
                }
            }
            (monitor, jitter, est_latency, authority_node)
        })
        .map_err(|e| e.to_string())?;

    let mut last_status = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        thread::sleep(Duration::from_millis(50));
        if let Some(every) = options.status_every_s
            && last_status.elapsed().as_secs_f64() >= every
        {
            last_status = Instant::now();
            eprintln!("{}", lock(&shared.status));
        }
    }
    let joined = |name: &str| format!("node thread {name} panicked");
    let (tasks, _sim_node) = sim.join().map_err(|_| joined("sim"))?;
    let _sensor_node = sensor.join().map_err(|_| joined("sensor"))?;
    let _haptic_node = haptic.join().map_err(|_| joined("haptic"))?;
    let (log, _perceive_node) = perceive_thread.join().map_err(|_| joined("perceive"))?;
    let (monitor, jitter, est_latency, _authority_node) =
        authority.join().map_err(|_| joined("authority"))?;
    let end_ns = wall_clock_ns();
    let recording = match recorder {
        Some((r, _node)) => Some(r.stop().map_err(|e| format!("recording: {e}"))?),
        None => None,
    };
    let figures = RunFigures {
        recording,
        tasks,
        detection_bound_ms: (period + TICK_NS) as f64 * 1e-6 + log.compute_max_ms(),
        detection_bound_dead_sensor_ms: (staleness_ns + TICK_NS) as f64 * 1e-6,
        perception: Some(log.figures()),
        loop_jitter_us: Some(jitter.quantiles()),
        estimate_to_state_ms: Some(est_latency.quantiles().scaled(1e-3)),
        messages_published: counters.snapshot(),
        transport: "zenoh",
    };
    Ok(monitor.finish(config, end_ns, figures))
}

/// A fixed-size histogram of microseconds (1 µs bins up to 50 ms, one overflow bin): quantiles
/// of a 10-minute run without a growing buffer.
struct Histogram {
    bins: Vec<u64>,
    max: f64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self {
            bins: vec![0; 50_001],
            max: 0.0,
        }
    }
}

impl Histogram {
    fn add(&mut self, us: f64) {
        let us = us.max(0.0);
        self.max = self.max.max(us);
        let i = (us as usize).min(self.bins.len() - 1);
        self.bins[i] += 1;
    }

    fn quantiles(&self) -> Quantiles {
        let n: u64 = self.bins.iter().sum();
        let at = |f: f64| {
            if n == 0 {
                return f64::NAN;
            }
            let target = ((n - 1) as f64 * f).round() as u64;
            let mut seen = 0;
            for (i, c) in self.bins.iter().enumerate() {
                seen += c;
                if seen > target {
                    return i as f64;
                }
            }
            self.max
        };
        Quantiles {
            p50: at(0.5),
            p99: at(0.99),
            max: self.max,
        }
    }
}
