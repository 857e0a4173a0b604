//! `spirit demo`: the whole simulated system in one process.

use std::path::PathBuf;

use spirit_core::eval::DemoSummary;
use spirit_core::runtime::{
    EstimatorChoice, LiveOptions, LoopWake, PerceptionSource, run_lockstep, run_zenoh,
};
use spirit_core::sim::{Scenario, ScenarioConfig, Variant};

use super::TwinSource;

/// Arguments of `spirit demo`.
#[derive(Debug, clap::Args)]
#[allow(
    clippy::struct_excessive_bools,
    reason = "each bool is an independent command-line switch"
)]
pub struct DemoArgs {
    /// What to run.
    #[arg(long, value_enum, default_value_t = Scenario::Nominal)]
    scenario: Scenario,
    /// Longest run (s); a run ends early when the four tasks are done.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Seed (operator tremor, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// set2: seeds per variant.
    #[arg(long, default_value_t = 5)]
    runs: u64,
    /// Depth sensor rate (Hz, 10–30).
    #[arg(long, default_value_t = 10.0)]
    sensor_hz: f64,
    /// Communication delay T between haptic device and robot (ms).
    #[arg(long, default_value_t = 0.0)]
    delay_ms: f64,
    #[command(flatten)]
    perception: PerceptionSource,
    /// Step every node in one thread on a simulated clock (deterministic, faster than real time)
    /// instead of running them as zenoh nodes on loopback.
    #[arg(long)]
    lockstep: bool,
    /// Extra zenoh endpoint(s) the demo listens on, so outside clients (a console, the Python
    /// zenoh client, a router) can join its network, e.g. tcp/127.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Start the four tasks again when they are done, until --duration (zenoh runs; for long
    /// runs such as the memory measurement).
    #[arg(long)]
    repeat: bool,
    /// Record every topic to this MCAP file (zenoh runs only).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Do not ask for SCHED_FIFO priority for the 1 kHz loops.
    #[arg(long)]
    no_realtime: bool,
    /// How the 1 kHz loops wait without SCHED_FIFO (refused, or `--no-realtime`): `slice` (a
    /// short scheduler slice and tight timer slack), `sleep` (plain), `spin` (slice, and spin
    /// the last 200 µs: a fifth of a core per loop).
    #[arg(long, value_enum, default_value_t = LoopWake::default())]
    loop_wake: LoopWake,
    /// Run the simulated robot as a ROS 2 robot on rmw_zenoh keys (PointCloud2, /tf, joints, mode
    /// out; WrenchStamped in) and drive the demo from those through the ROS 2 link (zenoh runs).
    #[arg(long)]
    ros2: bool,
    /// The ROS 2 config for `--ros2` (default: the built-in one, `config/ros2/sim.toml`).
    #[arg(long, value_name = "FILE.toml", requires = "ros2")]
    ros2_config: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    rule: spirit_core::runtime::AuthorityRuleArgs,
    #[command(flatten)]
    twin: TwinSource,
}

pub fn run(args: &DemoArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.duration.is_finite() && args.duration > 0.0,
        "--duration must be a positive number of seconds, got {}",
        args.duration
    );
    anyhow::ensure!(
        (10.0..=30.0).contains(&args.sensor_hz),
        "--sensor-hz must lie in 10–30 Hz, got {}",
        args.sensor_hz
    );
    anyhow::ensure!(
        args.delay_ms.is_finite() && (0.0..=2000.0).contains(&args.delay_ms),
        "--delay-ms must lie in 0–2000, got {}",
        args.delay_ms
    );
    anyhow::ensure!(
        !(args.lockstep && args.record.is_some()),
        "--record records zenoh traffic; a --lockstep run has none"
    );
    anyhow::ensure!(
        !(args.lockstep && args.ros2),
        "--ros2 runs the robot on rmw_zenoh keys; a --lockstep run has no network"
    );
    let ros2 = args
        .ros2
        .then(|| super::ros2::sim_config(args.ros2_config.as_deref()))
        .transpose()?;
    let rule = args.rule.rule().map_err(anyhow::Error::msg)?;
    let (mut setup, mut estimator) = args.perception.prepare(args.twin.load()?)?;
    eprintln!(
        "perception: {} ({})",
        args.perception.label(),
        match args.perception.choice() {
            EstimatorChoice::Learned { models, .. } => format!("experts in {}", models.display()),
            EstimatorChoice::Classical { beta } => format!("β from {}", beta.display()),
        }
    );
    setup.control.authority.rule = rule;
    setup.control.authority.frame_tolerance_ns =
        args.rule.frame_tolerance_ns().map_err(anyhow::Error::msg)?;
    let config = |variant, seed| {
        let mut c = ScenarioConfig::new(args.scenario, (args.duration * 1e9) as i64, seed);
        c.variant = variant;
        c.sensor_hz = args.sensor_hz;
        c.delay_ns = (args.delay_ms * 1e6) as i64;
        c
    };
    let start_ns = 1_700_000_000_000_000_000;
    if args.scenario == Scenario::Set2 && !args.lockstep {
        anyhow::bail!(
            "--scenario set2 runs {} seeds × 2 variants and needs --lockstep (sim clock)",
            args.runs
        );
    }
    if args.scenario == Scenario::Set2 {
        let mut runs = Vec::new();
        for variant in [Variant::VanillaVf, Variant::Spirit] {
            for seed in args.seed..args.seed + args.runs {
                let s = run_lockstep(&setup, &config(variant, seed), estimator.as_mut(), start_ns)
                    .map_err(anyhow::Error::msg)?;
                eprintln!(
                    "{variant:?} seed {seed}: done {} in {:.1} s, peak {:.1} N",
                    s.all_tasks_done, s.duration_s, s.peak_force_n
                );
                runs.push(s);
            }
        }
        if args.json {
            println!("{}", serde_json::to_string_pretty(&runs)?);
        } else {
            print_set2(&runs);
        }
        return Ok(());
    }
    let config = config(Variant::Spirit, args.seed);
    let summary = if args.lockstep {
        run_lockstep(&setup, &config, estimator.as_mut(), start_ns).map_err(anyhow::Error::msg)?
    } else {
        let options = LiveOptions {
            listen: args.listen.clone(),
            status_every_s: (!args.json).then_some(1.0),
            perception_threads: 1,
            realtime: !args.no_realtime,
            wake: args.loop_wake,
            record: args.record.clone(),
            repeat: args.repeat,
            stop: None,
            ros2,
        };
        run_zenoh(&setup, &config, estimator, &options).map_err(anyhow::Error::msg)?
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    Ok(())
}

fn print_summary(s: &DemoSummary) {
    println!(
        "scenario {:?} ({:?}), {:.1} s, transport {}",
        s.scenario, s.variant, s.duration_s, s.run.transport
    );
    for t in &s.tasks {
        println!(
            "  {:<12} {:<7} {:6.1} s",
            t.name,
            if t.success { "done" } else { "FAILED" },
            t.time_s
        );
    }
    println!(
        "failures injected {} detected {} (latency p50 {:.0} ms, max {:.0} ms; bound {:.0} ms)",
        s.failures_injected,
        s.failures_detected,
        s.detection_latency_ms.p50,
        s.detection_latency_ms.max,
        s.run.detection_bound_ms
    );
    println!(
        "false teleop switches {}, α switches {}, assist {:.0} % of ticks, peak force {:.1} N",
        s.false_teleop_switches,
        s.alpha_switches,
        100.0 * s.assist_fraction,
        s.peak_force_n
    );
    if let Some(r) = &s.run.recording {
        println!(
            "recorded {} messages ({:.1} MB payload, {} dropped) to {}",
            r.messages,
            r.bytes as f64 / 1e6,
            r.dropped_queue_full,
            r.path.display()
        );
    }
    let by_cause = s
        .flicker_by_cause
        .iter()
        .map(|(cause, n)| format!("{cause} {n}"))
        .collect::<Vec<_>>()
        .join(", ");
    println!(
        "guidance switches {:.1}/min, flicker {} ({}; {} unexplained by a failure, a task change or a caught registration failure), stale-estimate fail-safes outside failures {}",
        s.alpha_switches_per_min,
        s.flicker_switches,
        if by_cause.is_empty() {
            "none"
        } else {
            &by_cause
        },
        s.unexplained_flicker,
        s.stale_estimate_failsafes
    );
    if let (Some(hz), Some(age), Some(p)) =
        (s.sensor_rate_hz, &s.run.estimate_age_ms, &s.run.perception)
    {
        println!(
            "sensor {hz:.1} Hz; ms p50/p99: capture {:.0}/{:.0}, cloud → perception {:.0}/{:.0}, compute {:.0}/{:.0}, estimate age {:.0}/{:.0} (max {:.0})",
            p.capture_ms.p50,
            p.capture_ms.p99,
            p.queued_ms.p50,
            p.queued_ms.p99,
            p.compute_ms.p50,
            p.compute_ms.p99,
            age.p50,
            age.p99,
            age.max
        );
    }
    if let Some(p) = &s.run.perception {
        println!(
            "perception {} frames ({} failed), {:.1} ms p50; tr Σ nominal p50 {:.2e} max {:.2e}, in failures p50 {:.2e} min-side n/a",
            p.frames,
            p.failed,
            p.compute_ms.p50,
            p.trace_nominal.p50,
            p.trace_nominal.max,
            p.trace_failure.p50
        );
    }
}

fn print_set2(runs: &[DemoSummary]) {
    println!("| set 2 (sim) | vanilla-VF | SPIRIT |");
    println!("|---|---|---|");
    let of = |v: Variant| runs.iter().filter(move |r| r.variant == v);
    let mean_sd = |xs: Vec<f64>| {
        let n = xs.len().max(1) as f64;
        let m = xs.iter().sum::<f64>() / n;
        let sd = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n).sqrt();
        format!("{m:.2} ± {sd:.2}")
    };
    let rate = |v| {
        let all: Vec<_> = of(v).collect();
        100.0 * all.iter().filter(|r| r.all_tasks_done).count() as f64 / all.len().max(1) as f64
    };
    println!(
        "| success rate [%] | {:.0} | {:.0} |",
        rate(Variant::VanillaVf),
        rate(Variant::Spirit)
    );
    println!(
        "| time [s] | {} | {} |",
        mean_sd(of(Variant::VanillaVf).map(|r| r.duration_s).collect()),
        mean_sd(of(Variant::Spirit).map(|r| r.duration_s).collect())
    );
    println!(
        "| mean force [N] | {} | {} |",
        mean_sd(of(Variant::VanillaVf).map(|r| r.mean_force_n).collect()),
        mean_sd(of(Variant::Spirit).map(|r| r.mean_force_n).collect())
    );
    println!(
        "| peak force [N] | {} | {} |",
        mean_sd(of(Variant::VanillaVf).map(|r| r.peak_force_n).collect()),
        mean_sd(of(Variant::Spirit).map(|r| r.peak_force_n).collect())
    );
}
