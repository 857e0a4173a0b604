//! `spirit sim | haptic | perceive | authority`: one node per process, over zenoh (DESIGN §6).
//! The same loops the embedded demo runs as threads.

use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use spirit_core::net::{NetArgs, Node, wall_clock_ns};
use spirit_core::runtime::{
    AuthorityHooks, DemoSetup, LoopContext, LoopWake, PerceptionSource, RosRobotPorts,
    RosSensorPort, RunNodes, authority_loop, haptic_loop, perceive_loop, perception_workers,
    sensor_loop, sensor_workers, sim_loop, status_line,
};
use spirit_core::sim::{Scenario, ScenarioConfig};

use super::TwinSource;

/// Flags every node process takes.
#[derive(Debug, clap::Args)]
pub struct NodeArgs {
    /// Robot name in the key expressions `spirit/<robot>/…`.
    #[arg(long, default_value = "demo")]
    robot: String,
    /// Stop after this many seconds (default: until killed; `spirit sim` also stops when the four
    /// tasks are done).
    #[arg(long)]
    duration: Option<f64>,
    /// Failures the simulated sensor injects (sim), as in `spirit demo`.
    #[arg(long, value_enum, default_value_t = Scenario::Nominal)]
    scenario: Scenario,
    /// Seed (operator tremor, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Depth sensor rate (Hz, 10–30; sim).
    #[arg(long, default_value_t = 10.0)]
    sensor_hz: f64,
    /// Communication delay T (ms; authority).
    #[arg(long, default_value_t = 0.0)]
    delay_ms: f64,
    /// perceive: the estimator; authority: the β (`--models`: the experts'); others ignore it.
    #[command(flatten)]
    perception: PerceptionSource,
    /// Do not ask for SCHED_FIFO priority for 1 kHz loops.
    #[arg(long)]
    no_realtime: bool,
    /// How 1 kHz loops wait without SCHED_FIFO: `slice`, `sleep` or `spin` (as `spirit demo`).
    #[arg(long, value_enum, default_value_t = LoopWake::default())]
    loop_wake: LoopWake,
    /// sim: publish the robot as a ROS 2 robot (PointCloud2, /tf, joints, mode on rmw_zenoh keys;
    /// spirit's WrenchStamped obeyed) instead of robot/state and sensor/points; run `spirit ros2`
    /// with the same config beside it to turn those into spirit's topics.
    #[arg(long)]
    ros2: bool,
    /// The ROS 2 config for `--ros2` (default: the built-in one, `config/ros2/sim.toml`).
    #[arg(long, value_name = "FILE.toml", requires = "ros2")]
    ros2_config: Option<std::path::PathBuf>,
    /// Print what the node published (and, for sim, the task results) as JSON at the end.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    rule: spirit_core::runtime::AuthorityRuleArgs,
    #[command(flatten)]
    twin: TwinSource,
    #[command(flatten)]
    net: NetArgs,
}

/// Which node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Robot physics + its depth sensor.
    Sim,
    /// Haptic device with the scripted operator.
    Haptic,
    /// Perception.
    Perceive,
    /// The authority loop.
    Authority,
}

pub fn run(role: Role, args: &NodeArgs) -> anyhow::Result<()> {
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be positive, got {d}"
        );
    }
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
    let beta = if role == Role::Authority {
        args.perception.betas()?
    } else {
        [1.0; 4]
    };
    let rule = args.rule.rule().map_err(anyhow::Error::msg)?;
    let mut setup = DemoSetup::new(args.twin.load()?, beta)?;
    setup.control.authority.rule = rule;
    setup.control.authority.frame_tolerance_ns =
        args.rule.frame_tolerance_ns().map_err(anyhow::Error::msg)?;
    let duration_ns = args.duration.map_or(i64::MAX / 4, |d| (d * 1e9) as i64);
    let mut config = ScenarioConfig::new(args.scenario, duration_ns, args.seed);
    config.sensor_hz = args.sensor_hz;
    config.delay_ns = (args.delay_ms * 1e6) as i64;
    let start_ns = wall_clock_ns();
    let RunNodes {
        mut robot,
        mut sensor,
        mut haptic,
        mut control,
        schedule: _,
    } = setup.nodes(&config, start_ns).map_err(anyhow::Error::msg)?;
    let name = match role {
        Role::Sim => "sim",
        Role::Haptic => "haptic",
        Role::Perceive => "perceive",
        Role::Authority => "authority",
    };
    let node = Node::open(&args.net, &args.robot, name)?;
    let ctx = LoopContext {
        realtime: !args.no_realtime,
        wake: args.loop_wake,
        ..LoopContext::default()
    };
    if let Some(d) = args.duration {
        let stop = Arc::clone(&ctx.stop);
        std::thread::Builder::new()
            .name("deadline".into())
            .spawn(move || {
                std::thread::sleep(Duration::from_secs_f64(d));
                stop.store(true, Ordering::Relaxed);
            })?;
    }
    eprintln!("spirit {name} running as spirit/{}/…", args.robot);
    anyhow::ensure!(
        !args.ros2 || role == Role::Sim,
        "--ros2 is a flag of spirit sim (the other nodes stay spirit's; `spirit ros2` links them)"
    );
    let ros2 = args
        .ros2
        .then(|| super::ros2::sim_config(args.ros2_config.as_deref()))
        .transpose()?;
    let mut tasks = None;
    match role {
        Role::Sim => {
            let ros_robot = ros2
                .as_ref()
                .map(|c| RosRobotPorts::open(&node, c))
                .transpose()?;
            let ros_sensor = ros2
                .as_ref()
                .map(|c| RosSensorPort::open(&node, c))
                .transpose()?;
            let camera = Mutex::new(robot.world_from_sensor());
            let workers = sensor_workers()?;
            std::thread::scope(|scope| -> anyhow::Result<()> {
                let sensor_thread = std::thread::Builder::new()
                    .name("sensor".into())
                    .spawn_scoped(scope, || {
                        sensor_loop(
                            &node,
                            &mut sensor,
                            &camera,
                            config.sensor_period_ns(),
                            &workers,
                            None,
                            ros_sensor.as_ref(),
                            &ctx,
                        )
                    })?;
                let r = sim_loop(
                    &node,
                    &mut robot,
                    &camera,
                    Some(start_ns + duration_ns),
                    false,
                    ros_robot.as_ref(),
                    &ctx,
                );
                ctx.stop.store(true, Ordering::Relaxed);
                r?;
                sensor_thread
                    .join()
                    .map_err(|_| anyhow::anyhow!("sensor thread panicked"))??;
                Ok(())
            })?;
            tasks = Some(robot.task().results().to_vec());
        }
        Role::Haptic => haptic_loop(&node, &mut haptic, &ctx)?,
        Role::Perceive => {
            let mut estimator = args.perception.estimator(&setup)?;
            let workers = perception_workers(1)?;
            perceive_loop(&node, estimator.as_mut(), &workers, &ctx, &mut |_, _| {})?;
        }
        Role::Authority => {
            let mut ticks: u64 = 0;
            let figures = authority_loop(
                &node,
                &mut control,
                &ctx,
                &mut AuthorityHooks {
                    disturbance: &|_| nalgebra::Vector3::zeros(),
                    judge: &|_, _| None,
                    observe: &mut |now, out, _| {
                        ticks += 1;
                        if !args.json && ticks.is_multiple_of(1000) {
                            eprintln!("{}", status_line(now - start_ns, out));
                        }
                    },
                },
            )?;
            eprintln!(
                "loop lateness p99 {:.0} µs, estimate → state p99 {:.2} ms",
                figures.lateness_us.quantiles().p99,
                figures.estimate_to_state_us.quantiles().p99 * 1e-3
            );
        }
    }
    if args.json {
        let tasks = tasks.map(|t| {
            t.iter()
                .map(|r| {
                    serde_json::json!({
                        "name": r.mode.name(),
                        "success": r.completed_ns.is_some(),
                        "time_s": r.completed_ns.map(|c| (c - r.started_ns) as f64 * 1e-9),
                    })
                })
                .collect::<Vec<_>>()
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "node": name,
                "messages_published": ctx.counters.snapshot(),
                "tasks": tasks,
            }))?
        );
    }
    Ok(())
}
