//! `tpose-server`: the gRPC prediction service. With no arguments it serves the shipped default
//! model on 127.0.0.1:50051 (metrics on 127.0.0.1:9090). `tpose-server healthcheck` asks a running
//! server's grpc.health.v1 and exits 0 when it is SERVING (for container health checks).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tpose::server::config::ServerConfig;
use tpose::server::registry::Registry;
use tpose::server::state::AppState;

#[derive(Parser, Debug)]
#[command(
    name = "tpose-server",
    version,
    about = "T-Pose-LSTM prediction service (gRPC)"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// Configuration file (default: ./tpose.toml if present).
    #[arg(long)]
    config: Option<PathBuf>,
    /// gRPC address (key `listen`).
    #[arg(long)]
    listen: Option<String>,
    /// Metrics address, "" for none (key `metrics_listen`).
    #[arg(long)]
    metrics_listen: Option<String>,
    /// A model to serve: NAME=PATH.onnx, or NAME of a built-in model (default, default-l3);
    /// repeatable, replaces the configured list.
    #[arg(long = "model")]
    models: Vec<String>,
    /// Any other key: KEY=VALUE with dotted keys, e.g. limits.max_samples=50 (repeatable).
    #[arg(long = "set")]
    set: Vec<String>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Exit 0 if the server at ADDR reports SERVING on grpc.health.v1, 1 otherwise.
    Healthcheck {
        #[arg(default_value = "127.0.0.1:50051")]
        addr: String,
        #[command(flatten)]
        tls: ClientTls,
    },
    /// Print the SHA-256 of a bearer token read from stdin, as `[auth]` clients hold it
    /// (`openssl rand -hex 32 | tee token | tpose-server hash-token`).
    HashToken,
}

/// TLS for the health check of a server with `[tls]`.
#[derive(clap::Args, Debug)]
struct ClientTls {
    /// CA certificate (PEM) that signed the server's: connect with TLS.
    #[arg(long)]
    ca: Option<PathBuf>,
    /// The name the server's certificate carries (default: ADDR's host).
    #[arg(long, requires = "ca")]
    domain: Option<String>,
    /// A client certificate (PEM), for a server that asks for one (`tls.client_ca`).
    #[arg(long, requires_all = ["ca", "key"])]
    cert: Option<PathBuf>,
    /// Its private key (PEM).
    #[arg(long, requires = "cert")]
    key: Option<PathBuf>,
}

impl ClientTls {
    /// The endpoint for `addr`, with TLS when a CA was given.
    fn endpoint(&self, addr: &str) -> Result<tonic::transport::Endpoint, String> {
        use tonic::transport::{Certificate, ClientTlsConfig, Endpoint, Identity};
        let read = |p: &PathBuf| std::fs::read(p).map_err(|e| format!("{}: {e}", p.display()));
        let Some(ca) = &self.ca else {
            return Endpoint::from_shared(format!("http://{addr}")).map_err(|e| e.to_string());
        };
        let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
        let mut tls = ClientTlsConfig::new()
            .ca_certificate(Certificate::from_pem(read(ca)?))
            .domain_name(self.domain.clone().unwrap_or_else(|| host.to_string()));
        if let (Some(c), Some(k)) = (&self.cert, &self.key) {
            tls = tls.identity(Identity::from_pem(read(c)?, read(k)?));
        }
        Endpoint::from_shared(format!("https://{addr}"))
            .and_then(|e| e.tls_config(tls))
            .map_err(|e| e.to_string())
    }
}

fn overrides(cli: &Cli) -> Result<Vec<(String, String)>, String> {
    let mut o = Vec::new();
    if let Some(l) = &cli.listen {
        o.push(("listen".to_string(), l.clone()));
    }
    if let Some(l) = &cli.metrics_listen {
        o.push(("metrics_listen".to_string(), l.clone()));
    }
    for (i, m) in cli.models.iter().enumerate() {
        // NAME=PATH serves a file; a bare NAME, the built-in model of that name.
        match m.split_once('=') {
            Some((name, path)) => {
                o.push((format!("models[{i}].name"), name.to_string()));
                o.push((format!("models[{i}].path"), path.to_string()));
            }
            None => o.push((format!("models[{i}].name"), m.clone())),
        }
    }
    for s in &cli.set {
        let (k, v) = s
            .split_once('=')
            .ok_or_else(|| format!("--set `{s}`: expected KEY=VALUE"))?;
        o.push((k.to_string(), v.to_string()));
    }
    Ok(o)
}

async fn healthcheck(addr: &str, tls: &ClientTls) -> ExitCode {
    let ch = match tls.endpoint(addr) {
        Ok(e) => e,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    // Bounded throughout: a port that takes the connection and never answers (a TLS port asked
    // in plaintext waits for a handshake) fails the check instead of hanging it.
    let ch = match ch
        .connect_timeout(std::time::Duration::from_secs(2))
        .timeout(std::time::Duration::from_secs(3))
        .connect()
        .await
    {
        Ok(ch) => ch,
        Err(e) => {
            eprintln!("cannot connect to {addr}: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut c = tonic_health::pb::health_client::HealthClient::new(ch);
    match c
        .check(tonic_health::pb::HealthCheckRequest {
            service: String::new(),
        })
        .await
    {
        Ok(r)
            if r.get_ref().status
                == tonic_health::pb::health_check_response::ServingStatus::Serving as i32 =>
        {
            ExitCode::SUCCESS
        }
        Ok(r) => {
            eprintln!("status {:?}", r.get_ref().status);
            ExitCode::FAILURE
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

/// mimalloc instead of the system allocator: tract allocates each op's output afresh every
/// step, and glibc hands blocks of this size back to the kernel and faults them in again each
/// time (a [1024, 128] matmul of the model took 690 µs with it, 355 µs with mimalloc).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main]
async fn main() -> ExitCode {
    let cli = Cli::parse();
    match &cli.command {
        Some(Command::Healthcheck { addr, tls }) => return healthcheck(addr, tls).await,
        Some(Command::HashToken) => {
            let mut token = String::new();
            if std::io::stdin().read_line(&mut token).is_err() || token.trim().is_empty() {
                eprintln!("error: no token on stdin");
                return ExitCode::from(2);
            }
            println!("{}", tpose::server::auth::sha256_hex(&token));
            return ExitCode::SUCCESS;
        }
        None => {}
    }
    let cfg = match overrides(&cli)
        .map_err(tpose_config::Error::Parse)
        .and_then(|o| ServerConfig::load(cli.config.as_deref(), &o))
    {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    if cfg.log_format == "json" {
        tracing_subscriber::fmt()
            .json()
            .with_env_filter(filter)
            .init();
    } else {
        // Colour only on a terminal: a log file or a container's log gets plain text.
        tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stdout()))
            .init();
    }
    // Before the models load and the first frames allocate.
    if let Err(e) = tpose::server::process::huge_pages(cfg.huge_pages) {
        tracing::warn!("huge_pages = {}: not applied: {e}", cfg.huge_pages);
    }
    let registry = match Registry::load(&cfg) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let listener = match tokio::net::TcpListener::bind(&cfg.listen).await {
        Ok(l) => l,
        Err(e) => {
            eprintln!("error: cannot listen on {}: {e}", cfg.listen);
            return ExitCode::from(2);
        }
    };
    let state = match AppState::new(cfg, registry) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // SIGHUP reloads the model files (as ReloadModels does).
    #[cfg(unix)]
    tokio::spawn(tpose::server::reload_on_sighup(state.clone()));
    match tpose::server::serve(listener, state, shutdown_signal()).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
