//! `tpose-ros2`: the ROS 2 bridge. `tpose-ros2` (or `tpose-ros2 run`) bridges the tracker topic
//! live; `tpose-ros2 bag IN.mcap --topic T` replays a robot bag through the server into a
//! predictions bag beside it.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use clap::{Parser, Subcommand};
use tpose_ros2::bridge::{Counters, run};
use tpose_ros2::config::BridgeConfig;

#[derive(Parser, Debug)]
#[command(version, about = "ROS 2 bridge to a tpose server")]
struct Cli {
    /// Configuration file (TOML; default tpose-ros2.toml if present).
    #[arg(long, global = true)]
    config: Option<PathBuf>,
    /// key=value over the configuration, e.g. --set server=http://10.0.0.5:50051.
    #[arg(long = "set", global = true, value_parser = key_value)]
    overrides: Vec<(String, String)>,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Bridge the tracker topic live (the default).
    Run,
    /// Replay a rosbag2 MCAP file's tracker topic through the server into a new bag.
    Bag {
        input: PathBuf,
        /// The tracker topic in the bag.
        #[arg(long)]
        topic: String,
        /// Default: beside the input, `<stem>.predictions.mcap`.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// A tpose deployment log (folder or file) as a Foxglove scene: every logged stream's
    /// frames answered again by the server, each answer a foxglove.SceneUpdate on /tpose/scene.
    Scene {
        log: PathBuf,
        /// The MCAP file to write.
        #[arg(long)]
        out: PathBuf,
        /// The scene's coordinate frame (the frame the robot's tracker sent its poses in).
        #[arg(long, default_value = "map")]
        frame_id: String,
    },
}

fn key_value(s: &str) -> Result<(String, String), String> {
    s.split_once('=')
        .map(|(k, v)| (k.trim().to_string(), v.to_string()))
        .ok_or_else(|| format!("`{s}` is not key=value"))
}

fn main() -> std::process::ExitCode {
    use std::io::IsTerminal;
    // rustdds warns of every datagram over 1500 bytes it sends (a frame's answer with a few
    // people is one): hundreds a minute of noise; its errors still show.
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                tracing_subscriber::EnvFilter::new(
                    "info,rustdds=warn,rustdds::network::udp_sender=error,ros2_client=warn",
                )
            }),
        )
        .with_writer(std::io::stderr)
        // Colour only on a terminal: a log file or a container's log gets plain text.
        .with_ansi(std::io::stderr().is_terminal())
        .init();
    let cli = Cli::parse();
    match main_result(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tpose-ros2: {e}");
            std::process::ExitCode::from(2)
        }
    }
}

fn main_result(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    let cfg = BridgeConfig::load(cli.config.as_deref(), &cli.overrides)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    match cli.command.unwrap_or(Command::Run) {
        Command::Run => {
            let counters = Arc::new(Counters::default());
            rt.block_on(run(cfg, counters.clone(), shutdown()))?;
            tracing::info!(
                received = counters.received.load(Ordering::Relaxed),
                answered = counters.answered.load(Ordering::Relaxed),
                dropped = counters.dropped.load(Ordering::Relaxed),
                failed = counters.failed.load(Ordering::Relaxed),
                reconnects = counters.reconnects.load(Ordering::Relaxed),
                "bridge stopped"
            );
        }
        Command::Bag { input, topic, out } => {
            let out = out.unwrap_or_else(|| {
                let stem = input
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default();
                input.with_file_name(format!("{stem}.predictions.mcap"))
            });
            let report = rt.block_on(tpose_ros2::replay::replay(&cfg, &input, &topic, &out))?;
            println!("{}", serde_json::to_string(&report)?);
            eprintln!("predictions: {}", out.display());
        }
        Command::Scene { log, out, frame_id } => {
            let report = rt.block_on(tpose_ros2::log_scene::log_scene(
                &cfg, &log, &out, &frame_id,
            ))?;
            println!("{}", serde_json::to_string(&report)?);
            eprintln!("scene: {}", out.display());
        }
    }
    Ok(())
}

async fn shutdown() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {},
        () = term => {},
    }
}
