//! Shadow scoring: a candidate model takes in the same frames of the same tracks as a served
//! model and predicts beside it (its mean rollout, one row a track and step), never answering
//! anyone. Each served prediction carries the shadow's ([`Pending::attach_shadow`]), so both
//! are scored against the same truths by the same bookkeeping, step by step, as pairs.
//!
//! From the pairs a sequential test (`tpose_core::online::paired`, an anytime-valid confidence
//! sequence) decides: after `min_outcomes`, a shadow whose live error beats the served model's
//! by the margin at level α, with its fitted regions no worse calibrated, is **promoted** (its
//! file written over the served one, then a reload: no stream ends, tracks re-warm from their
//! rings). The replaced version then runs as the new one's shadow for `rollback_outcomes`
//! pairs, and is put back (a **rollback**) if the same test finds it better. Every decision is
//! an audit record: a log line, `tpose_shadow_decisions_total`, and a JSON record on the
//! deployment log's `/tpose/decisions` channel.
//!
//! Bounds: one shadow at a time; per track one more LSTM state; per prediction one more path;
//! the test's state is nine numbers. A frame runs no shadow work while other work waits for
//! the cores or when it would add more than `max_share` of the frame's rows.
//!
//! [`Pending::attach_shadow`]: tpose_core::online::pending::Pending::attach_shadow

pub mod budget;
pub mod metrics;
mod promote;
pub mod settings;

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use arc_swap::ArcSwapOption;
use tpose_core::online::paired::PairedTest;
use tpose_core::online::pending::ShadowOutcome;

use super::registry::{Registry, ServedModel, read, version_of};
use super::state::AppState;
pub use settings::ShadowSettings;

/// What a shadow is there for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// A candidate that may be promoted.
    Candidate,
    /// The version a promotion replaced, watched for a rollback.
    Replaced,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Candidate => "candidate",
            Role::Replaced => "replaced",
        }
    }
}

/// A shadow running against one served version.
#[derive(Debug)]
pub struct ShadowRun {
    pub model: Arc<ServedModel>,
    /// Its file's bytes (what a promotion or rollback writes).
    pub bytes: Arc<[u8]>,
    /// The served model's name, and the version it is compared with.
    pub of: String,
    pub incumbent: Arc<str>,
    pub role: Role,
    score: Mutex<ShadowScore>,
    /// Set once a decision is taken: the run does no more work.
    decided: AtomicBool,
}

/// The pairs a run has seen.
#[derive(Debug, Clone, Default)]
pub struct ShadowScore {
    pub test: PairedTest,
    /// Truths inside the fitted 1σ / 2σ regions: `[served, shadow][region]`.
    pub inside: [[u64; 2]; 2],
}

/// The 1σ / 2σ shares of a 2-D Gaussian, in points.
const NOMINAL: [f64; 2] = [39.35, 86.47];

impl ShadowScore {
    /// |in 1σ − 39.3| + |in 2σ − 86.5| (points) of the served model (0) or the shadow (1).
    pub fn calibration_error(&self, who: usize) -> f64 {
        let n = self.test.n.max(1) as f64;
        (0..2)
            .map(|r| (100.0 * self.inside[who][r] as f64 / n - NOMINAL[r]).abs())
            .sum()
    }
}

/// One predicted step scored for the served model and its shadow.
#[derive(Debug, Clone)]
pub struct Pair {
    pub served_version: Arc<str>,
    pub shadow_version: Arc<str>,
    pub step: usize,
    /// The served model's own mean's error (m) and whether the truth fell in its fitted regions.
    pub served_error: f64,
    pub served_inside: [bool; 2],
    pub shadow: ShadowOutcome,
}

/// The server's shadow: its settings and the run (if any).
#[derive(Debug)]
pub struct Shadow {
    pub settings: ShadowSettings,
    /// Its share of the cores (`shadow.max_share`).
    pub budget: budget::CoreBudget,
    run: ArcSwapOption<ShadowRun>,
    /// (served version, candidate version) pairs already run or rejected: not loaded again.
    seen: Mutex<HashSet<String>>,
    /// One promotion or rollback at a time.
    acting: Mutex<()>,
    /// The last decision's audit record (JSON), for GetModelInfo.
    last: Mutex<Option<String>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    match m.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    }
}

impl ShadowRun {
    fn new(model: Arc<ServedModel>, bytes: Arc<[u8]>, of: &ServedModel, role: Role) -> ShadowRun {
        ShadowRun {
            model,
            bytes,
            of: of.name.clone(),
            incumbent: of.version.clone(),
            role,
            score: Mutex::new(ShadowScore::default()),
            decided: AtomicBool::new(false),
        }
    }

    pub fn score(&self) -> ShadowScore {
        lock(&self.score).clone()
    }

    pub fn decided(&self) -> bool {
        self.decided.load(Ordering::Acquire)
    }
}

impl Shadow {
    /// The shadow of `settings` (None without a candidate file).
    pub fn new(settings: &ShadowSettings, cores: usize) -> Option<Shadow> {
        settings.candidate.as_ref()?;
        Some(Shadow {
            settings: settings.clone(),
            budget: budget::CoreBudget::new(settings.max_share, cores, std::time::Instant::now()),
            run: ArcSwapOption::empty(),
            seen: Mutex::new(HashSet::new()),
            acting: Mutex::new(()),
            last: Mutex::new(None),
        })
    }

    /// The run now, decided or not.
    pub fn current(&self) -> Option<Arc<ShadowRun>> {
        self.run.load_full()
    }

    /// The run that shadows `model` at `version` now, if it still works.
    pub fn active_for(&self, model: &str, version: &str) -> Option<Arc<ShadowRun>> {
        self.current()
            .filter(|r| r.of == model && &*r.incumbent == version && !r.decided())
    }

    /// The served model the shadow is of: `settings.model`, or the default.
    fn served<'a>(&self, registry: &'a Registry) -> Option<&'a Arc<ServedModel>> {
        let name = (!self.settings.model.is_empty()).then_some(self.settings.model.as_str());
        registry.get(name)
    }

    /// Loads a new candidate version from the candidate file (at start and every reload): one
    /// that is neither serving nor already run, that validates, and has the served model's step.
    pub fn refresh(&self, registry: &Registry) {
        let Some(path) = &self.settings.candidate else {
            return;
        };
        let Some(served) = self.served(registry) else {
            return;
        };
        // A run still deciding against the version that serves goes on; one whose served
        // version was replaced meanwhile (a reload from outside) is stale and gives way.
        if self
            .current()
            .is_some_and(|r| !r.decided() && r.incumbent == served.version)
        {
            return;
        }
        let Ok(bytes) = read(path) else { return };
        let version = version_of(&bytes);
        let pair = format!("{}:{version}", served.version);
        if version == *served.version || !lock(&self.seen).insert(pair) {
            return;
        }
        match load(&served.name, path, &bytes, served) {
            Ok(model) => {
                tracing::info!(model = %served.name, served_version = %served.version, shadow_version = %version, "shadow: candidate loaded");
                let run = ShadowRun::new(Arc::new(model), bytes.into(), served, Role::Candidate);
                self.run.store(Some(Arc::new(run)));
            }
            Err(e) => {
                tracing::warn!(model = %served.name, shadow_version = %version, error = %e, "shadow: candidate rejected");
            }
        }
    }

    /// Counts a frame's pairs (trusted clients' only) and takes the decision they call for.
    pub fn apply(&self, state: &Arc<AppState>, client: &str, pairs: Vec<Pair>) {
        if pairs.is_empty()
            || !(self.settings.clients.is_empty()
                || self.settings.clients.iter().any(|c| c == client))
        {
            return;
        }
        let Some(run) = self.current() else { return };
        if run.decided() {
            return;
        }
        let s = &self.settings;
        let m = &state.metrics.shadow;
        let mut score = lock(&run.score);
        for p in &pairs {
            if p.shadow_version != run.model.version || p.served_version != run.incumbent {
                continue;
            }
            score.test.push(
                p.served_error,
                p.shadow.error,
                margin(s, run.role),
                s.clip_m,
                s.alpha,
            );
            for r in 0..2 {
                score.inside[0][r] += u64::from(p.served_inside[r]);
                score.inside[1][r] += u64::from(p.shadow.inside[r]);
            }
            let step = (p.step + 1).to_string();
            let base = [&*run.of, &*p.served_version, &*p.shadow_version, &step];
            m.outcomes.with_label_values(&base).inc();
            for (who, e, inside) in [
                ("served", p.served_error, p.served_inside),
                ("shadow", p.shadow.error, p.shadow.inside),
            ] {
                let labels = [base[0], base[1], base[2], base[3], who];
                m.error_sum.with_label_values(&labels).inc_by(e);
                for (r, region) in ["1sigma", "2sigma"].into_iter().enumerate() {
                    if inside[r] {
                        let l = [base[0], base[1], base[2], base[3], who, region];
                        m.inside.with_label_values(&l).inc();
                    }
                }
            }
        }
        let decision = promote::decide(s, run.role, &score);
        drop(score);
        if let Some(d) = decision
            && !run.decided.swap(true, Ordering::AcqRel)
        {
            promote::act(state, run, d);
        }
    }

    /// What GetModelInfo says of the shadow of served model `model`.
    pub fn info(&self, model: &str) -> Option<tpose_api::ShadowInfo> {
        let run = self.current().filter(|r| r.of == model)?;
        let score = run.score();
        let (lo, hi) = score.test.interval(self.settings.alpha);
        let (e_served, e_shadow) = score.test.means().unwrap_or((0.0, 0.0));
        Some(tpose_api::ShadowInfo {
            version: run.model.version.to_string(),
            role: run.role.name().into(),
            served_version: run.incumbent.to_string(),
            outcomes: score.test.n,
            error_served: e_served,
            error_shadow: e_shadow,
            interval_low: lo,
            interval_high: hi,
            calibration_error_served: score.calibration_error(0),
            calibration_error_shadow: score.calibration_error(1),
            decided: run.decided(),
            last_decision: self.last_decision().unwrap_or_default(),
        })
    }

    /// The last decision's audit record (JSON).
    pub fn last_decision(&self) -> Option<String> {
        lock(&self.last).clone()
    }

    /// Where a promotion writes: the served model's file.
    fn served_path(&self, registry: &Registry) -> Option<PathBuf> {
        self.served(registry).and_then(|m| m.path.clone())
    }
}

/// A replaced version comes back only when it is better at all (no margin to beat).
fn margin(s: &ShadowSettings, role: Role) -> f64 {
    match role {
        Role::Candidate => s.margin,
        Role::Replaced => 0.0,
    }
}

/// Validates a shadow's bytes as a served model would be, with the served model's step.
fn load(
    name: &str,
    path: &std::path::Path,
    bytes: &[u8],
    served: &ServedModel,
) -> Result<ServedModel, String> {
    let m = ServedModel::from_bytes(name, &path.display().to_string(), bytes, Some(path))
        .map_err(|e| e.to_string())?;
    if (m.meta().dt - served.meta().dt).abs() > 1e-9 {
        return Err(format!(
            "its step is {} s, the served model's {} s",
            m.meta().dt,
            served.meta().dt
        ));
    }
    Ok(m)
}
