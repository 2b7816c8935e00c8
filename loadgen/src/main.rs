//! `tpose-load`: offers a `tpose.v1` server (this one or a peer) N streams × M tracks at R Hz,
//! replaying real ETH/UCY tracks, and prints frames/s, predictions/s, latency quantiles and errors
//! (markdown, or JSON lines). `--levels` sweeps the number of tracks until p99 passes `--max-p99`.
//!
//!   tpose-load --addr http://127.0.0.1:50051 --streams 20 --tracks 10 --rate 2.5 --seconds 10
//!   tpose-load --levels 50,100,200,300 --tracks 10 --rate 2.5
//!   tpose-load --clients 400 --tokens-file tokens.txt --streams 400 --tracks 5 --rate 2.5

use std::process::ExitCode;
use std::sync::Arc;

use clap::Parser;
use tpose_load::{LoadReport, LoadSpec, replay_tracks, run};

#[derive(Parser, Debug)]
#[command(
    name = "tpose-load",
    version,
    about = "Load generator for the tpose.v1 Track API"
)]
struct Cli {
    #[arg(long, default_value = "http://127.0.0.1:50051")]
    addr: String,
    /// Streams (sessions) at once; with --levels: derived from the level and --tracks.
    #[arg(long, default_value_t = 1)]
    streams: usize,
    /// Tracks per stream (people per frame).
    #[arg(long, default_value_t = 10)]
    tracks: usize,
    /// Frames per second per stream; 0: back to back.
    #[arg(long, default_value_t = 2.5)]
    rate: f64,
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    #[arg(long, default_value_t = 20)]
    samples: u32,
    #[arg(long, default_value_t = 12)]
    horizon: u32,
    /// Sweep: total tracks per level (streams = level / --tracks, rounded up).
    #[arg(long, value_delimiter = ',')]
    levels: Vec<usize>,
    /// Stop a sweep after the first level whose p99 (ms) is at or above this, or has errors.
    #[arg(long, default_value_t = 100.0)]
    max_p99: f64,
    /// JSON lines instead of a markdown table.
    #[arg(long)]
    json: bool,
    /// Keep the streams (and their tracks) open this long after the load (s).
    #[arg(long, default_value_t = 0.0)]
    hold: f64,
    /// A label for the rows (e.g. the server's name).
    #[arg(long, default_value = "")]
    label: String,
    /// Bearer token for a server with `[auth]` (also `$TPOSE_LOAD_TOKEN`), every client's.
    #[arg(long, env = "TPOSE_LOAD_TOKEN", conflicts_with = "tokens_file")]
    token: Option<String>,
    /// Clients (identities) the streams are spread over: stream s is client s mod N's (a
    /// fleet: one client per robot).
    #[arg(long, default_value_t = 1)]
    clients: usize,
    /// Client i sends the token on line i of this file (at least --clients lines).
    #[arg(long, value_name = "FILE")]
    tokens_file: Option<std::path::PathBuf>,
    /// Open a stream that fails again and re-warm its tracks (reported as reconnects, and
    /// tracks_lost: re-warmed tracks that still answered WARMING_UP).
    #[arg(long)]
    reconnect: bool,
}

/// The first `clients` tokens of `file`, one a line (trimmed; blank lines are not tokens).
fn read_tokens(file: &std::path::Path, clients: usize) -> Result<Vec<String>, String> {
    let text = std::fs::read_to_string(file).map_err(|e| e.to_string())?;
    let tokens: Vec<String> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .take(clients)
        .map(String::from)
        .collect();
    if tokens.len() < clients {
        return Err(format!(
            "{} tokens for {clients} clients (one a line)",
            tokens.len()
        ));
    }
    Ok(tokens)
}

fn row(label: &str, r: &LoadReport) -> String {
    format!(
        "| {label} | {} | {} | {:.1} | {:.1} | {:.0} | {:.1} | {:.1} | {:.1} | {} |",
        r.tracks,
        r.streams,
        r.offered_frames_per_s,
        r.frames_per_s,
        r.predictions_per_s,
        r.p50_ms,
        r.p95_ms,
        r.p99_ms,
        r.stream_errors + r.track_errors
    )
}

#[tokio::main]
async fn main() -> ExitCode {
    let cli = Cli::parse();
    if cli.tracks == 0 || cli.seconds <= 0.0 || !cli.rate.is_finite() || cli.rate < 0.0 {
        eprintln!("error: --tracks ≥ 1, --seconds > 0 and --rate ≥ 0 are needed");
        return ExitCode::from(2);
    }
    if cli.clients == 0 {
        eprintln!("error: --clients ≥ 1 is needed");
        return ExitCode::from(2);
    }
    let tokens = match (&cli.token, &cli.tokens_file) {
        (Some(t), _) => vec![t.clone()],
        (None, Some(f)) => match read_tokens(f, cli.clients) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("error: --tokens-file {}: {e}", f.display());
                return ExitCode::from(2);
            }
        },
        (None, None) => Vec::new(),
    };
    let root = tpose_core::data_root().join("eth-ucy");
    let tracks = match replay_tracks(&[root.join("zara1/test"), root.join("univ/test")], 20) {
        Ok(t) if !t.is_empty() => Arc::new(t),
        Ok(_) => {
            eprintln!("error: no tracks under {}", root.display());
            return ExitCode::FAILURE;
        }
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::FAILURE;
        }
    };
    let levels: Vec<(usize, usize)> = if cli.levels.is_empty() {
        vec![(cli.streams, cli.tracks)]
    } else {
        cli.levels
            .iter()
            .map(|&l| (l.div_ceil(cli.tracks), cli.tracks))
            .collect()
    };
    if !cli.json {
        println!(
            "| server | tracks | streams | offered frames/s | frames/s | predictions/s | p50 (ms) | p95 (ms) | p99 (ms) | errors |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|");
    }
    let mut sustained = 0;
    for (streams, per) in levels {
        let spec = LoadSpec {
            addr: cli.addr.clone(),
            streams,
            tracks_per_stream: per,
            rate_hz: cli.rate,
            seconds: cli.seconds,
            samples: cli.samples,
            horizon_steps: cli.horizon,
            dt: 0.4,
            hold_s: cli.hold,
            clients: cli.clients,
            tokens: tokens.clone(),
            reconnect: cli.reconnect,
        };
        let r = run(spec, tracks.clone()).await;
        if cli.json {
            match serde_json::to_string(&r) {
                Ok(s) => println!("{s}"),
                Err(e) => eprintln!("error: {e}"),
            }
        } else {
            println!("{}", row(&cli.label, &r));
        }
        // Saturated: fewer frames than offered (a stream waits for its answers) also fails.
        let kept_up = cli.rate == 0.0 || r.frames_per_s >= 0.95 * r.offered_frames_per_s;
        if r.p99_ms < cli.max_p99 && r.stream_errors + r.track_errors == 0 && kept_up {
            sustained = r.tracks;
        } else if !cli.levels.is_empty() {
            break;
        }
    }
    if !cli.levels.is_empty() && !cli.json {
        println!(
            "\nsustained with p99 < {} ms: {sustained} tracks at {} Hz",
            cli.max_p99, cli.rate
        );
    }
    ExitCode::SUCCESS
}
