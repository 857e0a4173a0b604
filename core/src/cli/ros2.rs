//! `spirit ros2`: a robot's spirit streams shown to a ROS 2 graph on rmw_zenoh (issue #17).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use spirit_core::net::{NetArgs, Node};
use spirit_core::ros2::link::Ros2Config;
use spirit_core::runtime::Ros2Link;

/// Arguments of `spirit ros2`.
#[derive(Debug, clap::Args)]
pub struct Ros2Args {
    /// The ROS side: domain, node, topics (`config/ros2/example.toml`; defaults without it).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Robot name in the key expressions `spirit/<robot>/…` (the demo's is `demo`).
    #[arg(long, default_value = "demo")]
    robot: String,
    /// Stop after this many seconds (default: until killed).
    #[arg(long)]
    duration: Option<f64>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    net: NetArgs,
}

/// The ROS 2 config of `spirit ros2` and `spirit export --ros2`: `path` (TOML, unknown keys
/// refused) or the defaults, checked.
pub fn load_config(path: Option<&std::path::Path>) -> anyhow::Result<Ros2Config> {
    let config: Ros2Config = match path {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            toml::from_str(&text).with_context(|| format!("{}", path.display()))?
        }
        None => Ros2Config::default(),
    };
    config
        .validate()
        .with_context(|| format!("ROS 2 config {path:?}"))?;
    Ok(config)
}

/// The config of the simulated ROS robot: `path`, or the built-in one.
pub fn sim_config(path: Option<&std::path::Path>) -> anyhow::Result<Ros2Config> {
    match path {
        Some(_) => load_config(path),
        None => Ok(Ros2Config::simulated_robot()),
    }
}

pub fn run(args: &Ros2Args) -> anyhow::Result<()> {
    if let Some(d) = args.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be a positive number of seconds, got {d}"
        );
    }
    let config = load_config(args.config.as_deref())?;
    let node = Node::open(&args.net, &args.robot, "ros2")?;
    let link = Ros2Link::start(&node, &config)?;
    eprintln!(
        "spirit/{}/** shown to ROS 2 domain {} as node {}{} ({} topics)",
        args.robot,
        config.domain,
        config.namespace.trim_end_matches('/'),
        format_args!("/{}", config.node),
        config.outlets().len()
    );
    let started = Instant::now();
    while args
        .duration
        .is_none_or(|d| started.elapsed().as_secs_f64() < d)
    {
        std::thread::sleep(Duration::from_millis(200));
    }
    let stats = link.stop();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&stats)?);
    } else {
        for (topic, n) in &stats.published {
            println!("{topic}: {n} published");
        }
        println!(
            "{} refused, {} dropped (queue full)",
            stats.refused.values().sum::<u64>(),
            stats.dropped_queue_full
        );
    }
    Ok(())
}
