//! [`run_zenoh`]: every node a zenoh session of its own in one process, on loopback, on the wall
//! clock — the embedded demo. Nodes: `sim` (robot physics at 1 kHz), `sensor` (depth frames),
//! `haptic` (device + scripted operator at 1 kHz), `perceive` (one estimate per cloud),
//! `authority` (the 1 kHz control loop); their loops are in `loops.rs`. Peer links form a full
//! mesh on `tcp/127.0.0.1`; there is no router, so no ACL applies here (DESIGN §4) — deployments
//! use `spirit router`.

use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use nalgebra::Isometry3;

use super::lock;
use super::lockstep::{PerceptionLog, TICK_NS, is_correct};
use super::loops::{
    AuthorityHooks, FrameTruth, LoopContext, authority_loop, haptic_loop, perceive_loop,
    sensor_loop, sim_loop, status_line,
};
use super::recorder_node::RecorderNode;
use super::ros2_link::Ros2Link;
use super::ros2_robot::{RosRobotPorts, RosSensorPort};
use super::setup::{DemoSetup, RunNodes};
use super::workers::{perception_workers, sensor_workers};
use crate::eval::{DemoSummary, Monitor, Quantiles, RunFigures, dead_sensor_bound_ms};
use crate::net::{NetArgs, Node, wall_clock_ns};
use crate::perception::PoseEstimator;
use crate::record::RecorderOptions;
use crate::report::{BOUNDS_METADATA, SESSION_METADATA, SessionBounds, SessionInfo};
use crate::sim::FailureKind;
use crate::sim::ScenarioConfig;

/// The robot name in key expressions of the demo: `spirit/demo/…`.
pub const DEMO_ROBOT: &str = "demo";

/// Options of a zenoh run besides the scenario.
#[derive(Debug, Clone, Default)]
pub struct LiveOptions {
    /// Extra endpoints the `sim` node listens on, for outside clients (consoles, routers, tools).
    pub listen: Vec<String>,
    /// Print a one-line status to stderr this often (s).
    pub status_every_s: Option<f64>,
    /// Threads for perception (0 counts as 1); the sensor's ray casting has one of its own.
    pub perception_threads: usize,
    /// Run the three 1 kHz loops with SCHED_FIFO priority (where permitted).
    pub realtime: bool,
    /// How the 1 kHz loops wait without SCHED_FIFO.
    pub wake: super::LoopWake,
    /// Record every topic to this MCAP file (a sixth node, `recorder`).
    pub record: Option<std::path::PathBuf>,
    /// Start the four tasks again when they are done, until the duration (long runs).
    pub repeat: bool,
    /// Set from outside to end the run early (an embedding console closing).
    pub stop: Option<Arc<std::sync::atomic::AtomicBool>>,
    /// Run the simulated robot as a ROS 2 robot with this config (`spirit demo --ros2`): the
    /// simulator and its sensor publish TF, joints, mode and PointCloud2 on rmw_zenoh keys and
    /// obey spirit's WrenchStamped; a sixth node, `ros2` ([`super::Ros2Link`]), turns them into
    /// spirit's topics and shows spirit's streams to ROS.
    pub ros2: Option<crate::ros2::link::Ros2Config>,
}

/// Picks a free TCP port on 127.0.0.1 for a zenoh listener. zenoh cannot report the port it
/// bound without its unstable API (TOOLCHAIN.md), so the port is chosen first and bound later.
/// It is taken *below* the kernel's ephemeral range: a port handed out by `bind(:0)` can be
/// reused as the local port of an outgoing connection (another node connecting) before our
/// listener binds it — seen once in CI as "address already in use".
pub fn free_loopback_port() -> std::io::Result<u16> {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    let low = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|r| {
            r.split_whitespace()
                .next()
                .and_then(|v| v.parse::<u32>().ok())
        })
        .unwrap_or(32768)
        .clamp(2048, 65535);
    let span = (low - 1024).min(12_000);
    // Processes start at different offsets so parallel test binaries rarely probe the same ports.
    let offset = std::process::id().wrapping_mul(7919);
    for _ in 0..span {
        let k = NEXT.fetch_add(1, Ordering::Relaxed);
        let port = low - 1 - (offset.wrapping_add(k.wrapping_mul(97)) % span);
        let Ok(port) = u16::try_from(port) else {
            continue;
        };
        if std::net::TcpListener::bind(("127.0.0.1", port)).is_ok() {
            return Ok(port);
        }
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::AddrNotAvailable,
        format!("no free port below the ephemeral range (starts at {low})"),
    ))
}

/// What the demo's nodes share inside the process: the camera pose (the sensor is part of the
/// robot) and, for scoring only, the truth of each frame and the status line. Everything the
/// control path uses travels over zenoh.
struct Shared {
    camera: Mutex<Isometry3<f64>>,
    truth: FrameTruth,
    status: Mutex<String>,
}

/// The embedded demo's nodes (their liveliness names), in the order they open; with `ros2`, the
/// simulated robot speaks ROS 2 and a `ros2` link node joins.
pub fn demo_node_names(ros2: bool) -> &'static [&'static str] {
    const NAMES: [&str; 6] = ["sim", "sensor", "haptic", "perceive", "authority", "ros2"];
    if ros2 { &NAMES } else { &NAMES[..5] }
}

/// Runs `config` with every node on zenoh until the tasks are done or the duration passes.
pub fn run_zenoh(
    setup: &DemoSetup,
    config: &ScenarioConfig,
    mut estimator: Box<dyn PoseEstimator>,
    options: &LiveOptions,
) -> Result<DemoSummary, String> {
    let names = demo_node_names(options.ros2.is_some());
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
    // The ROS robot's ports and the link that reads them, before any loop starts.
    let (ros_robot, ros_sensor, ros_link) = match &options.ros2 {
        Some(config) => {
            let link_node = nodes.next().ok_or("opening the ros2 node")?;
            let robot = RosRobotPorts::open(&sim_node, config).map_err(|e| format!("ros2: {e}"))?;
            let sensor =
                RosSensorPort::open(&sensor_node, config).map_err(|e| format!("ros2: {e}"))?;
            let link = Ros2Link::start(&link_node, config).map_err(|e| format!("ros2: {e}"))?;
            (Some(robot), Some(sensor), Some((link, link_node)))
        }
        None => (None, None, None),
    };
    let sensor_pool = sensor_workers().map_err(|e| format!("sensor worker pool: {e}"))?;
    let perception_pool = perception_workers(options.perception_threads)
        .map_err(|e| format!("perception worker pool: {e}"))?;
    let ctx = LoopContext {
        realtime: options.realtime,
        wake: options.wake,
        ..LoopContext::default()
    };
    let start_ns = wall_clock_ns();
    let RunNodes {
        mut robot,
        mut sensor,
        mut haptic,
        mut control,
        schedule,
    } = setup.nodes(config, start_ns)?;
    let shared = Arc::new(Shared {
        camera: Mutex::new(robot.world_from_sensor()),
        truth: Mutex::new(VecDeque::new()),
        status: Mutex::new(String::new()),
    });
    let spawn = |name: &str| thread::Builder::new().name(name.into());
    let failed = |name: &'static str| move |e: crate::net::NetError| format!("node {name}: {e}");

    let repeat = options.repeat;
    let (c, sh, end) = (
        ctx.clone(),
        Arc::clone(&shared),
        start_ns + config.duration_ns,
    );
    let sim = spawn("sim")
        .spawn(move || {
            let r = sim_loop(
                &sim_node,
                &mut robot,
                &sh.camera,
                Some(end),
                repeat,
                ros_robot.as_ref(),
                &c,
            );
            c.stop.store(true, Ordering::Relaxed);
            r.map(|()| robot.all_results()).map_err(failed("sim"))
        })
        .map_err(|e| e.to_string())?;

    let period = config.sensor_period_ns();
    let (c, sh) = (ctx.clone(), Arc::clone(&shared));
    let sensor = spawn("sensor")
        .spawn(move || {
            sensor_loop(
                &sensor_node,
                &mut sensor,
                &sh.camera,
                period,
                &sensor_pool,
                Some(&sh.truth),
                ros_sensor.as_ref(),
                &c,
            )
            .map_err(failed("sensor"))
        })
        .map_err(|e| e.to_string())?;

    let c = ctx.clone();
    let haptic = spawn("haptic")
        .spawn(move || haptic_loop(&haptic_node, &mut haptic, &c).map_err(failed("haptic")))
        .map_err(|e| e.to_string())?;

    let (c, sc) = (ctx.clone(), Arc::clone(&schedule));
    let perceive_thread = spawn("perceive")
        .spawn(move || {
            let mut log = PerceptionLog::default();
            perceive_loop(
                &perceive_node,
                estimator.as_mut(),
                &perception_pool,
                &c,
                &mut |out, queued_ms| {
                    let noisy = sc.active(out.stamp_ns - start_ns).map(|w| w.kind)
                        == Some(FailureKind::NoiseBurst);
                    log.add(out, noisy);
                    log.queued_ms.push(queued_ms);
                },
            )
            .map(|()| log)
            .map_err(failed("perceive"))
        })
        .map_err(|e| e.to_string())?;

    let staleness_ns = control.params().authority.staleness_ns;
    let frame_tolerance_ns = control.params().authority.frame_tolerance_ns;
    let grace = period + 200_000_000;
    // What `spirit report` needs to time detections: the truth about the failures.
    if let Some((r, _)) = &recorder {
        let info = SessionInfo {
            robot: DEMO_ROBOT.into(),
            start_ns,
            scenario: config.scenario,
            variant: config.variant,
            seed: config.seed,
            failure_windows: schedule.windows.clone(),
            grace_ns: grace,
        };
        r.annotate(SESSION_METADATA, info.to_metadata());
    }
    let world_from_partition = setup.world_from_partition;
    let (c, sh, sc) = (ctx.clone(), Arc::clone(&shared), Arc::clone(&schedule));
    let authority = spawn("authority")
        .spawn(move || {
            let mut monitor = Monitor::new(start_ns, Arc::clone(&sc), grace);
            let mut ticks: u64 = 0;
            let figures = authority_loop(
                &authority_node,
                &mut control,
                &c,
                &mut AuthorityHooks {
                    disturbance: &|now| sc.fixture_offset_m(now - start_ns),
                    judge: &|input, pose| {
                        lock(&sh.truth)
                            .iter()
                            .find(|(t, _)| *t == input.stamp_ns)
                            .map(|(_, world_from_sensor)| {
                                let truth = world_from_partition[input.mode.index()].inverse()
                                    * world_from_sensor;
                                is_correct(pose, &truth)
                            })
                    },
                    observe: &mut |now, out, correct| {
                        monitor.observe(now, out, correct);
                        ticks += 1;
                        if ticks.is_multiple_of(250) {
                            *lock(&sh.status) = status_line(now - start_ns, out);
                        }
                    },
                },
            );
            c.stop.store(true, Ordering::Relaxed);
            figures.map(|f| (monitor, f)).map_err(failed("authority"))
        })
        .map_err(|e| e.to_string())?;

    let mut last_status = Instant::now();
    while !ctx.stop.load(Ordering::Relaxed) {
        thread::sleep(Duration::from_millis(50));
        if options
            .stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
        {
            ctx.stop.store(true, Ordering::Relaxed);
        }
        if let Some(every) = options.status_every_s
            && last_status.elapsed().as_secs_f64() >= every
        {
            last_status = Instant::now();
            eprintln!("{}", lock(&shared.status));
        }
    }
    let joined = |name: &str| format!("node thread {name} panicked");
    let tasks = sim.join().map_err(|_| joined("sim"))??;
    let capture_ms = sensor.join().map_err(|_| joined("sensor"))??;
    haptic.join().map_err(|_| joined("haptic"))??;
    let mut log = perceive_thread.join().map_err(|_| joined("perceive"))??;
    log.capture_ms = capture_ms;
    let (monitor, loop_figures) = authority.join().map_err(|_| joined("authority"))??;
    let end_ns = wall_clock_ns();
    let ros2 = ros_link.map(|(link, _node)| link.stop());
    let bounds = SessionBounds {
        noise_burst_ms: (period + TICK_NS) as f64 * 1e-6 + log.compute_max_ms(),
        dead_sensor_ms: dead_sensor_bound_ms(
            staleness_ns,
            frame_tolerance_ns,
            period,
            log.capture_ms.iter().copied().fold(0.0, f64::max),
            TICK_NS,
        ),
    };
    let recording = match recorder {
        Some((r, _node)) => {
            r.annotate(BOUNDS_METADATA, bounds.to_metadata());
            Some(r.stop().map_err(|e| format!("recording: {e}"))?)
        }
        None => None,
    };
    let figures = RunFigures {
        recording,
        detection_bound_ms: bounds.noise_burst_ms,
        detection_bound_dead_sensor_ms: bounds.dead_sensor_ms,
        perception: Some(log.figures()),
        loop_jitter_us: Some(loop_figures.lateness_us.quantiles()),
        loop_timing: Some(loop_figures.loop_timing),
        estimate_to_state_ms: Some(loop_figures.estimate_to_state_us.quantiles().scaled(1e-3)),
        estimate_age_ms: Some(Quantiles::of_unsorted(loop_figures.estimate_age_ms)),
        messages_published: ctx.counters.snapshot(),
        transport: if ros2.is_some() {
            "zenoh+ros2"
        } else {
            "zenoh"
        },
        ros2,
    };
    Ok(monitor.finish(config, end_ns, &tasks, figures))
}
