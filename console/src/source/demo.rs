//! [`EmbeddedDemo`]: the runtime's whole simulated system (`spirit demo`'s zenoh run) beside the
//! console, on loopback; the console joins it through its listen endpoint like any outside
//! client.
//!
//! Two runners, one system: [`EmbeddedDemo::spawn`] runs it as a child process (what
//! `spirit-console --demo` does), so the robot stack keeps its own scheduling priority while the
//! console lowers its own and the console's CPU time is its own; [`EmbeddedDemo::start`] runs it
//! as a thread of this process (tests). The child reads its options as JSON from its command
//! line, stops when its standard input closes (the console quit or died: no orphaned robot),
//! and prints its summary as one JSON line on standard output.

use std::io::{BufRead as _, Read as _, Write as _};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use spirit_core::authority::AuthorityRule;
use spirit_core::eval::DemoSummary;
use spirit_core::perception::PoseEstimator;
use spirit_core::runtime::{
    DemoSetup, LiveOptions, PerceptionSource, free_loopback_port, run_zenoh,
};
use spirit_core::sim::{Scenario, ScenarioConfig};
use spirit_core::twin::DigitalTwin;

/// The flag that makes `spirit-console` run the embedded system instead of a window (hidden:
/// only the console passes it to itself).
pub const CHILD_FLAG: &str = "--embedded-system-child";

/// What the embedded system runs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DemoOptions {
    /// The scenario (its four tasks repeat until the duration).
    pub scenario: Scenario,
    /// Longest run (s).
    pub duration_s: f64,
    /// Seed.
    pub seed: u64,
    /// The estimator and its β (`--beta`, `--models`, `--icp-refine`).
    pub perception: PerceptionSource,
    /// SCHED_FIFO for the 1 kHz loops where permitted.
    pub realtime: bool,
    /// Endpoints the demo listens on besides the console's own (the console's `--listen`).
    pub extra_listen: Vec<String>,
    /// How guidance returns (dwell and ramp, or the paper's rule).
    pub rule: AuthorityRule,
    /// The dead-sensor watchdog's tolerance (ns; `None`: off).
    #[serde(default = "default_frame_tolerance")]
    pub frame_tolerance_ns: Option<i64>,
    /// Run the simulated robot as a ROS 2 robot with this config (`--demo --ros2`).
    #[serde(default)]
    pub ros2: Option<spirit_core::ros2::link::Ros2Config>,
}

impl DemoOptions {
    /// Nominal defaults for `scenario` with the classical perception and β from `beta_path`.
    pub fn new(scenario: Scenario, duration_s: f64, seed: u64, beta_path: &Path) -> Self {
        Self {
            scenario,
            duration_s,
            seed,
            perception: PerceptionSource::classical(beta_path),
            realtime: false,
            extra_listen: Vec::new(),
            rule: AuthorityRule::default(),
            frame_tolerance_ns: default_frame_tolerance(),
            ros2: None,
        }
    }
}

#[allow(
    clippy::unnecessary_wraps,
    reason = "serde's `default` must return the field's type"
)]
fn default_frame_tolerance() -> Option<i64> {
    Some(spirit_core::authority::DEFAULT_FRAME_TOLERANCE_NS)
}

/// Everything a run needs, checked before anything starts (a bad file is an error at once, in
/// the console's own terminal, not a dead child later).
fn prepare(options: &DemoOptions) -> Result<(DemoSetup, Box<dyn PoseEstimator>), String> {
    let twin = DigitalTwin::mockup().map_err(|e| format!("twin: {e}"))?;
    let (mut setup, estimator) = options
        .perception
        .prepare(twin)
        .map_err(|e| e.to_string())?;
    setup.control.authority.rule = options.rule;
    setup.control.authority.frame_tolerance_ns = options.frame_tolerance_ns;
    setup
        .control
        .authority
        .validate()
        .map_err(|e| format!("authority rule: {e}"))?;
    Ok((setup, estimator))
}

/// The files and settings the system will need, checked without building it (the child builds
/// the twin and the estimator itself; doing it twice would double the start-up).
fn check(options: &DemoOptions) -> Result<(), String> {
    options.perception.betas().map_err(|e| e.to_string())?;
    if let AuthorityRule::Smooth(s) = &options.rule {
        s.validate().map_err(|e| format!("authority rule: {e}"))?;
    }
    Ok(())
}

/// Runs the system on this thread until `stop` or the duration (the child process's body, and
/// the thread runner's).
fn run(
    options: &DemoOptions,
    endpoint: &str,
    stop: Arc<AtomicBool>,
    prepared: (DemoSetup, Box<dyn PoseEstimator>),
) -> Result<DemoSummary, String> {
    let (setup, estimator) = prepared;
    let live = LiveOptions {
        listen: std::iter::once(endpoint.to_string())
            .chain(options.extra_listen.iter().cloned())
            .collect(),
        status_every_s: None,
        perception_threads: 1,
        realtime: options.realtime,
        wake: spirit_core::runtime::LoopWake::default(),
        record: None,
        repeat: true,
        stop: Some(stop),
        ros2: options.ros2.clone(),
    };
    let config = ScenarioConfig::new(
        options.scenario,
        (options.duration_s * 1e9) as i64,
        options.seed,
    );
    run_zenoh(&setup, &config, estimator, &live)
}

enum Runner {
    Thread {
        stop: Arc<AtomicBool>,
        thread: Option<JoinHandle<Result<DemoSummary, String>>>,
    },
    Process {
        child: Child,
        stdin: Option<ChildStdin>,
    },
}

/// A running embedded system.
pub struct EmbeddedDemo {
    endpoint: String,
    runner: Runner,
}

/// How long a child may take to stop after its input closed before it is killed.
const CHILD_STOP_TIMEOUT: Duration = Duration::from_secs(10);

impl EmbeddedDemo {
    /// Starts the system as a thread of this process.
    pub fn start(options: &DemoOptions) -> Result<Self, String> {
        let prepared = prepare(options)?;
        let endpoint = loopback_endpoint()?;
        let stop = Arc::new(AtomicBool::new(false));
        let (o, e, s) = (options.clone(), endpoint.clone(), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("demo".into())
            .spawn(move || run(&o, &e, s, prepared))
            .map_err(|e| format!("demo thread: {e}"))?;
        Ok(Self {
            endpoint,
            runner: Runner::Thread {
                stop,
                thread: Some(thread),
            },
        })
    }

    /// Starts the system as a child process: `program CHILD_FLAG <options as JSON>` (the
    /// console's own executable). The options are checked here first, so a bad β file or
    /// model folder is refused before anything runs.
    pub fn spawn(options: &DemoOptions, program: &Path) -> Result<Self, String> {
        check(options)?;
        let endpoint = loopback_endpoint()?;
        let request = ChildRequest {
            endpoint: endpoint.clone(),
            options: options.clone(),
        };
        let json = serde_json::to_string(&request).map_err(|e| format!("demo options: {e}"))?;
        let mut child = Command::new(program)
            .arg(CHILD_FLAG)
            .arg(json)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("starting the embedded system ({}): {e}", program.display()))?;
        let stdin = child.stdin.take();
        Ok(Self {
            endpoint,
            runner: Runner::Process { child, stdin },
        })
    }

    /// Where to connect.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// The child's process id (`None` for the thread runner).
    pub fn child_pid(&self) -> Option<u32> {
        match &self.runner {
            Runner::Process { child, .. } => Some(child.id()),
            Runner::Thread { .. } => None,
        }
    }

    /// Whether the system is still running.
    pub fn is_running(&mut self) -> bool {
        match &mut self.runner {
            Runner::Thread { thread, .. } => thread.as_ref().is_some_and(|t| !t.is_finished()),
            Runner::Process { child, .. } => matches!(child.try_wait(), Ok(None)),
        }
    }

    /// Stops it and returns its summary (the `spirit demo --json` object).
    pub fn stop(mut self) -> Result<serde_json::Value, String> {
        self.stop_inner()
    }

    fn stop_inner(&mut self) -> Result<serde_json::Value, String> {
        match &mut self.runner {
            Runner::Thread { stop, thread } => {
                stop.store(true, Ordering::Relaxed);
                let summary = thread
                    .take()
                    .ok_or("demo already stopped")?
                    .join()
                    .map_err(|_| "demo thread panicked".to_string())??;
                serde_json::to_value(&summary).map_err(|e| format!("demo summary: {e}"))
            }
            Runner::Process { child, stdin } => {
                // Closing its input is the child's signal to stop.
                drop(stdin.take());
                let started = Instant::now();
                let status = loop {
                    match child.try_wait() {
                        Ok(Some(status)) => break status,
                        Ok(None) if started.elapsed() < CHILD_STOP_TIMEOUT => {
                            std::thread::sleep(Duration::from_millis(20));
                        }
                        Ok(None) => {
                            let _ = child.kill();
                            let _ = child.wait();
                            return Err(format!(
                                "the embedded system did not stop within {} s and was killed",
                                CHILD_STOP_TIMEOUT.as_secs()
                            ));
                        }
                        Err(e) => return Err(format!("waiting for the embedded system: {e}")),
                    }
                };
                let mut out = String::new();
                if let Some(mut stdout) = child.stdout.take() {
                    stdout
                        .read_to_string(&mut out)
                        .map_err(|e| format!("reading the embedded system's summary: {e}"))?;
                }
                if !status.success() {
                    return Err(format!("the embedded system exited with {status}"));
                }
                let line = out.lines().next_back().unwrap_or_default();
                serde_json::from_str(line).map_err(|e| {
                    format!("the embedded system's summary is not JSON ({e}): {line:?}")
                })
            }
        }
    }
}

impl Drop for EmbeddedDemo {
    fn drop(&mut self) {
        let running = match &self.runner {
            Runner::Thread { thread, .. } => thread.is_some(),
            Runner::Process { stdin, .. } => stdin.is_some(),
        };
        if running {
            let _ = self.stop_inner();
        }
    }
}

fn loopback_endpoint() -> Result<String, String> {
    let port = free_loopback_port().map_err(|e| format!("no free loopback port: {e}"))?;
    Ok(format!("tcp/127.0.0.1:{port}"))
}

/// What the console hands its child.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct ChildRequest {
    endpoint: String,
    options: DemoOptions,
}

/// The child process's main: runs the system described by `request` (JSON) until its standard
/// input closes or the duration passes, then prints the summary as one JSON line. Errors go to
/// standard error and the exit code.
pub fn child_main(request: &str) -> Result<(), String> {
    let request: ChildRequest = serde_json::from_str(request)
        .map_err(|e| format!("{CHILD_FLAG}: not a request from the console: {e}"))?;
    let prepared = prepare(&request.options)?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = Arc::clone(&stop);
    // The parent's end of the pipe closing (quit, crash, kill) stops the robot: never orphaned.
    std::thread::Builder::new()
        .name("parent-watch".into())
        .spawn(move || {
            let stdin = std::io::stdin();
            for line in stdin.lock().lines() {
                if line.is_err() {
                    break;
                }
            }
            s.store(true, Ordering::Relaxed);
        })
        .map_err(|e| format!("watch thread: {e}"))?;
    let summary = run(&request.options, &request.endpoint, stop, prepared)?;
    let json = serde_json::to_string(&summary).map_err(|e| format!("summary: {e}"))?;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{json}") {
        // The console was killed: nobody is left to read the summary, and that is no error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
            tracing::info!("the console has gone; its embedded system stopped with it");
            Ok(())
        }
        r => r.map_err(|e| format!("writing the summary: {e}")),
    }
}
