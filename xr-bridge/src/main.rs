//! `spirit-xr-bridge`: joins a running spirit system over zenoh (read-only, role `xr`) and
//! serves the scene and telemetry to WebXR / HoloLens 2 clients over HTTPS + WebSocket.
//!
//! ```text
//! spirit demo --listen tcp/127.0.0.1:7447 &
//! spirit-xr-bridge --connect tcp/127.0.0.1:7447 --listen 0.0.0.0:8443
//! ```

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, bail};
use clap::Parser;
use spirit_core::net::{NetArgs, TlsArgs, ZenohMode};
use spirit_core::twin::DigitalTwin;
use spirit_xr_bridge::foxglove_endpoint::FoxgloveEndpoint;
use spirit_xr_bridge::foxglove_gate;
use spirit_xr_bridge::hub::{Hub, open_node};
use spirit_xr_bridge::scene::BridgeScene;
use spirit_xr_bridge::server::{ServerState, serve};
use spirit_xr_bridge::session::{SessionLimits, SessionStats};
use spirit_xr_bridge::tls;
use spirit_xr_bridge::token::{Token, TokenSet};

/// Streams spirit's scene and telemetry to XR clients (HoloLens 2, WebXR browsers).
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// zenoh endpoint(s) of the system to join, e.g. the `--listen` endpoint of `spirit demo`
    /// or `spirit-console --demo`, or a router (repeatable).
    #[arg(
        long,
        value_name = "ENDPOINT",
        required_unless_present = "zenoh_config"
    )]
    connect: Vec<String>,
    /// Address to serve HTTPS and WebSocket on.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8443")]
    listen: SocketAddr,
    /// Robot name (`spirit/<robot>/…`): the robot of `/ws` and of the Foxglove endpoint.
    #[arg(long, default_value = "demo")]
    robot: String,
    /// Another robot to serve (repeatable), each with its own hub: clients pick it with
    /// `/robots/<name>/ws` or `/ws?robot=<name>` (the page: `#robot=<name>&token=…`).
    #[arg(long, value_name = "NAME")]
    also_robot: Vec<String>,
    /// The access token file: one token per line (`#` comments); one is generated (random, 0600)
    /// on first run if missing. SIGHUP re-reads it: add a line to rotate, remove one to revoke
    /// (its sessions are closed). [default: STATE_DIR/token]
    #[arg(long, value_name = "FILE")]
    token_file: Option<PathBuf>,
    /// TLS certificate chain (PEM); without it a self-signed one is generated in STATE_DIR.
    #[arg(long, value_name = "FILE", requires = "key")]
    cert: Option<PathBuf>,
    /// TLS private key (PEM) of --cert.
    #[arg(long, value_name = "FILE", requires = "cert")]
    key: Option<PathBuf>,
    /// Where the generated certificate and token live.
    /// [default: $XDG_STATE_HOME/spirit-xr-bridge or ~/.local/state/spirit-xr-bridge]
    #[arg(long, value_name = "DIR")]
    state_dir: Option<PathBuf>,
    /// Host names / IP addresses the generated certificate is valid for, besides localhost,
    /// 127.0.0.1 and the listen address (repeatable).
    #[arg(long, value_name = "NAME")]
    cert_host: Vec<String>,
    /// Most points per cloud any client gets.
    #[arg(long, default_value_t = 100_000)]
    max_points: u32,
    /// Highest cloud rate any client gets (Hz).
    #[arg(long, default_value_t = 30.0)]
    max_cloud_rate: f32,
    /// Each client's bandwidth cap (Mbit/s, every message counted at the socket over any second):
    /// clouds are sized to fit it, and one that would overrun it is skipped. 0.1 to 10000.
    #[arg(long, default_value_t = spirit_xr_bridge::session::DEFAULT_MAX_MBPS)]
    max_mbps: f64,
    /// Highest camera rate any client gets (Hz).
    #[arg(long, default_value_t = 10.0)]
    max_camera_rate: f32,
    /// Most clients at once.
    #[arg(long, default_value_t = 32)]
    max_clients: u64,
    /// σ multiple of the covariance glyphs.
    #[arg(long, default_value_t = 3.0)]
    k_sigma: f64,
    /// Also serve the topics to the Foxglove app (foxglove.sdk.v1 WebSocket) on this address
    /// [default when given without a value: 127.0.0.1:8765]: plain `ws://` on loopback; on any
    /// other address behind TLS and the bridge's token (`wss://HOST:PORT/?token=T`).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    foxglove: Option<SocketAddr>,
    /// zenoh session mode [default: client: through a router; peer only when asked].
    #[arg(long, value_enum)]
    mode: Option<ZenohMode>,
    /// A zenoh JSON5 configuration file; the flags override it.
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// User to authenticate to a router with (normally `xr`); needs --password-file.
    #[arg(long, requires = "password_file")]
    user: Option<String>,
    /// File whose first line is the password for --user.
    #[arg(long, value_name = "FILE", requires = "user")]
    password_file: Option<PathBuf>,
    /// TLS to a TLS router (`--connect tls/HOST:PORT`): `--tls-ca`, and for mutual TLS
    /// `--tls-cert`/`--tls-key` (the `xr` identity's certificate from `spirit certs`).
    #[command(flatten)]
    tls: TlsArgs,
}

fn state_dir(args: &Args) -> anyhow::Result<PathBuf> {
    if let Some(d) = &args.state_dir {
        return Ok(d.clone());
    }
    if let Some(d) = std::env::var_os("XDG_STATE_HOME").filter(|d| !d.is_empty()) {
        return Ok(PathBuf::from(d).join("spirit-xr-bridge"));
    }
    let home = std::env::var_os("HOME").context("no HOME: pass --state-dir")?;
    Ok(PathBuf::from(home).join(".local/state/spirit-xr-bridge"))
}

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,zenoh=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if args.max_points == 0
        || !positive(f64::from(args.max_cloud_rate))
        || !positive(f64::from(args.max_camera_rate))
        || !positive(args.k_sigma)
    {
        bail!("--max-points, --max-cloud-rate, --max-camera-rate and --k-sigma must be positive");
    }
    if !(args.max_mbps.is_finite() && (0.1..=10_000.0).contains(&args.max_mbps)) {
        bail!(
            "--max-mbps must lie in 0.1–10000 Mbit/s per client, got {}",
            args.max_mbps
        );
    }
    let dir = state_dir(&args)?;
    let tls_config = if let (Some(cert), Some(key)) = (&args.cert, &args.key) {
        tls::load(cert, key)?
    } else {
        let mut hosts = vec!["localhost".to_string(), "127.0.0.1".to_string()];
        if !args.listen.ip().is_unspecified() {
            hosts.push(args.listen.ip().to_string());
        }
        hosts.extend(args.cert_host.iter().cloned());
        hosts.dedup();
        let (config, path, created) = tls::load_or_generate(&dir, &hosts)?;
        if created {
            eprintln!(
                "generated a self-signed certificate for {hosts:?}: {} (trust it on the headset, or pass --cert/--key)",
                path.display()
            );
        }
        config
    };
    let token_path = args.token_file.clone().unwrap_or_else(|| dir.join("token"));
    let (tokens, created) = Token::load_or_generate(&token_path).map_err(anyhow::Error::msg)?;
    let tokens = TokenSet::new(tokens);
    if created {
        eprintln!("generated an access token in {}", token_path.display());
    }

    let net = NetArgs {
        mode: args.mode,
        connect: args.connect.clone(),
        listen: Vec::new(),
        no_multicast_scouting: true,
        zenoh_config: args.zenoh_config.clone(),
        user: args.user.clone(),
        password_file: args.password_file.clone(),
        tls: args.tls.clone(),
    };
    let twin = DigitalTwin::mockup().context("building the twin")?;
    let scene = BridgeScene::new(&twin, args.k_sigma).map_err(anyhow::Error::msg)?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .thread_name("xr-server")
        .build()
        .context("tokio runtime")?;
    // On loopback the Foxglove server listens itself (plain ws, no token: as the Foxglove app
    // expects on one machine); beyond loopback it listens on loopback behind the gate (TLS and
    // the bridge's token).
    let (foxglove, gate) = match args.foxglove {
        Some(addr) if addr.ip().is_loopback() => {
            let f = runtime
                .block_on(FoxgloveEndpoint::start(addr, &args.robot))
                .map_err(anyhow::Error::msg)?;
            println!("foxglove ws://{}:{}", addr.ip(), f.port());
            (Some(f), None)
        }
        Some(addr) => {
            let inner = SocketAddr::from(([127, 0, 0, 1], 0));
            let f = runtime
                .block_on(FoxgloveEndpoint::start(inner, &args.robot))
                .map_err(anyhow::Error::msg)?;
            let upstream = SocketAddr::from(([127, 0, 0, 1], f.port()));
            (Some(f), Some((addr, upstream)))
        }
        None => (None, None),
    };
    let hub = Hub::start(&args.robot, scene, foxglove).map_err(anyhow::Error::msg)?;
    let node = open_node(&net, &args.robot).map_err(anyhow::Error::msg)?;
    let _subscriber = hub.subscribe(&node).map_err(anyhow::Error::msg)?;
    // Every other robot: its own hub (scene, slots, counters) on the same zenoh node.
    let mut others = std::collections::BTreeMap::new();
    let mut other_hubs = Vec::new();
    for robot in &args.also_robot {
        if *robot == args.robot || others.contains_key(robot) {
            anyhow::bail!("--also-robot {robot}: that robot is already served");
        }
        let scene = BridgeScene::new(&twin, args.k_sigma).map_err(anyhow::Error::msg)?;
        let hub = Hub::start(robot, scene, None).map_err(anyhow::Error::msg)?;
        let subscriber = hub
            .subscribe(&node)
            .map_err(|e| anyhow::anyhow!("--also-robot {robot}: {e}"))?;
        others.insert(robot.clone(), hub.channels());
        other_hubs.push((hub, subscriber));
    }

    let state = ServerState {
        channels: hub.channels(),
        others: Arc::new(others),
        tokens: tokens.clone(),
        limits: SessionLimits {
            max_point_budget: args.max_points,
            max_cloud_rate_hz: args.max_cloud_rate,
            max_camera_rate_hz: args.max_camera_rate,
            max_bits_per_s: args.max_mbps * 1e6,
            ..SessionLimits::default()
        },
        stats: Arc::new(SessionStats::default()),
        max_clients: args.max_clients,
    };
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(args.listen)
            .await
            .with_context(|| format!("listening on {}", args.listen))?;
        let local = listener.local_addr()?;
        let host = if local.ip().is_unspecified() {
            "localhost".to_string()
        } else {
            local.ip().to_string()
        };
        let token = tokens.first().map(|t| t.as_str().to_string()).unwrap_or_default();
        println!("serving https://{host}:{}/#token={token}", local.port());
        for robot in &args.also_robot {
            println!(
                "serving robot {robot} at https://{host}:{}/#robot={robot}&token={token}",
                local.port()
            );
        }
        // SIGHUP re-reads the token file: rotation (a second line) and revocation (a line
        // removed: its sessions are closed) without a restart.
        let mut hangup = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::hangup())
            .context("installing the SIGHUP handler")?;
        let reload_path = token_path.clone();
        let gate_tokens = tokens.clone();
        tokio::spawn(async move {
            while hangup.recv().await.is_some() {
                match tokens.reload(&reload_path) {
                    Ok(n) => tracing::info!(tokens = n, path = %reload_path.display(), "token file reloaded"),
                    Err(e) => tracing::warn!(error = %e, "token file not reloaded; the tokens in force stay"),
                }
            }
        });
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        if let Some((addr, upstream)) = gate {
            let listener = tokio::net::TcpListener::bind(addr)
                .await
                .with_context(|| format!("listening for Foxglove on {addr}"))?;
            let bound = listener.local_addr()?;
            let (gate_host, port) = if bound.ip().is_unspecified() {
                ("localhost".to_string(), bound.port())
            } else {
                (bound.ip().to_string(), bound.port())
            };
            println!(
                "foxglove wss://{gate_host}:{port}/?token={} (TLS and the token in front of the Foxglove server)",
                gate_tokens.first().map(|t| t.as_str().to_string()).unwrap_or_default()
            );
            tokio::spawn(foxglove_gate::serve(
                listener,
                Arc::clone(&tls_config),
                gate_tokens,
                upstream,
                Arc::new(foxglove_gate::GateStats::default()),
                stop_rx.clone(),
            ));
        }
        let server = tokio::spawn(serve(listener, tls_config, state, stop_rx));
        tokio::signal::ctrl_c()
            .await
            .context("waiting for Ctrl-C")?;
        eprintln!("stopping");
        let _ = stop_tx.send(true);
        let _ = server.await;
        anyhow::Ok(())
    })?;
    drop(other_hubs);
    drop(node);
    drop(hub);
    Ok(())
}
