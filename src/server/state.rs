//! What every handler shares: configuration, models, metrics, the session permits, the cores'
//! scheduler, and the shutdown signals.

use std::sync::Arc;

use tokio::sync::Semaphore;
use tokio_util::sync::CancellationToken;

use super::auth::Tokens;
use super::batch::Batcher;
use super::config::ServerConfig;
use super::error::{Error, Result};
use super::metrics::Metrics;
use super::quota::QuotaBook;
use super::registry::Registry;
use super::reload::Models;
use super::schedule::FairCores;
use tpose_core::model::StepPool;

/// Shared server state, by concern.
#[derive(Debug)]
pub struct AppState {
    pub cfg: ServerConfig,
    /// This replica's name (GetModelInfo, `x-tpose-replica`, the log).
    pub replica: String,
    /// The models serving now (a reload swaps them; a frame keeps the ones it started with).
    pub models: Models,
    pub metrics: Arc<Metrics>,
    /// Who may come in, and what each may hold.
    pub admission: Admission,
    /// Where the model work runs.
    pub compute: Compute,
    /// The two stages of shutdown.
    pub stop: Stop,
    /// The deployment log (`log.dir`), when on.
    pub log: Option<tpose_deploylog::DeployLog>,
    /// The online correction (`online.enabled`).
    pub online: Option<super::online::Online>,
    /// A candidate scored beside a served model (`[shadow]`), when configured.
    pub shadow: Option<super::shadow::Shadow>,
    /// The live view (`[foxglove]`), when on; `serve` binds it.
    pub live: Option<super::live_view::LiveView>,
}

/// Identity, the server-wide permits and the clients' quotas.
#[derive(Debug)]
pub struct Admission {
    /// The bearer tokens accepted (empty: authentication off).
    pub tokens: Arc<Tokens>,
    /// One permit per open Track stream (`limits.max_sessions`); the permit lives in the stream.
    pub sessions: Arc<Semaphore>,
    /// One permit per Predict call in flight (`limits.max_predicts_in_flight`).
    pub predicts: Arc<Semaphore>,
    /// What each client holds against its quota.
    pub quotas: QuotaBook,
}

/// The cores and what shares them.
#[derive(Debug)]
pub struct Compute {
    /// The `inference_threads` cores, shared fairly between clients part by part.
    pub cores: FairCores,
    /// The rollouts of a client's frames that are ready together, batched.
    pub batcher: Batcher,
    /// The threads that take parts of a frame's steps while cores are idle.
    pub pool: StepPool,
}

/// Shutdown, in two stages.
#[derive(Debug)]
pub struct Stop {
    /// Cancelled at shutdown: streams end with UNAVAILABLE after their in-flight frame.
    pub shutdown: CancellationToken,
    /// Cancelled when the shutdown grace is over: frames still in the model stop at their next
    /// part. Each session's own token (cancelled when its stream ends) is a child of it.
    pub abandon: CancellationToken,
}

impl AppState {
    /// The registry serving now.
    pub fn registry(&self) -> Arc<Registry> {
        self.models.current()
    }

    /// Reloads the configured model files (blocking: see [`Models::reload`]).
    /// A new candidate in the shadow's file is loaded at the same time.
    pub fn reload_models(&self, trigger: &str) -> Vec<super::reload::ModelReload> {
        let report = self.models.reload(&self.cfg.models, &self.metrics, trigger);
        if let Some(s) = &self.shadow {
            s.refresh(&self.registry());
        }
        report
    }

    pub fn new(cfg: ServerConfig, registry: Registry) -> Result<Arc<AppState>> {
        let replica = if cfg.replica_id.is_empty() {
            format!("tpose-{}", std::process::id())
        } else {
            cfg.replica_id.clone()
        };
        let pool = StepPool::new(cfg.inference_threads, cfg.pin_threads)
            .map_err(|e| Error::Internal(e.to_string()))?;
        let tokens = Arc::new(cfg.auth.tokens()?);
        let metrics = Arc::new(Metrics::new());
        let models = Models::new(registry, &metrics);
        let log = if cfg.log.enabled() {
            let log = tpose_deploylog::DeployLog::start(&cfg.log, &replica, metrics.log_counters())
                .map_err(|e| Error::Log {
                    dir: cfg.log.dir.clone(),
                    message: e.to_string(),
                })?;
            Some(log)
        } else {
            None
        };
        let online = super::online::Online::start(&cfg.online)?;
        let shadow = super::shadow::Shadow::new(&cfg.shadow, cfg.inference_threads);
        if let Some(s) = &shadow {
            s.refresh(&models.current());
        }
        Ok(Arc::new(AppState {
            log,
            online,
            shadow,
            live: super::live_view::LiveView::new(&cfg.foxglove),
            models,
            admission: Admission {
                tokens,
                quotas: QuotaBook::new(cfg.quotas.clone(), metrics.clone()),
                sessions: Arc::new(Semaphore::new(cfg.limits.max_sessions)),
                predicts: Arc::new(Semaphore::new(cfg.limits.max_predicts_in_flight)),
            },
            compute: Compute {
                cores: FairCores::new(cfg.inference_threads),
                batcher: Batcher::default(),
                pool,
            },
            stop: Stop {
                shutdown: CancellationToken::new(),
                abandon: CancellationToken::new(),
            },
            metrics,
            replica,
            cfg,
        }))
    }
}
