//! What the pairs decide, and doing it: a promotion (the candidate's file over the served one,
//! a reload, the replaced version kept and watched), a rollback (the replaced version's file
//! back, a reload), or leaving things as they are; each an audit record.

use std::path::Path;
use std::sync::Arc;

use super::{Role, ShadowRun, ShadowScore, ShadowSettings, lock};
use crate::server::reload::Outcome;
use crate::server::state::AppState;

/// A decision of the sequential test.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// The candidate is better by the margin, its regions no worse: it serves.
    Promote,
    /// The same, with `promote = false`: reported, nothing changes.
    Passed,
    /// The candidate is not better by the margin (the test's interval lies below it), or no
    /// decision came in ten times `min_outcomes`.
    Reject,
    /// The replaced version is better than the one that replaced it: it serves again.
    Rollback,
    /// The promoted version held for `rollback_outcomes` pairs.
    Keep,
}

impl Decision {
    pub fn name(self) -> &'static str {
        match self {
            Decision::Promote => "promoted",
            Decision::Passed => "passed",
            Decision::Reject => "rejected",
            Decision::Rollback => "rolled_back",
            Decision::Keep => "kept",
        }
    }
}

/// What the pairs of `score` call for, if anything yet.
pub fn decide(s: &ShadowSettings, role: Role, score: &ShadowScore) -> Option<Decision> {
    let n = score.test.n;
    let (lo, hi) = score.test.interval(s.alpha);
    match role {
        Role::Candidate => {
            if n < s.min_outcomes {
                return None;
            }
            let calibrated =
                score.calibration_error(1) <= score.calibration_error(0) + s.calibration_slack;
            if lo > 0.5 && calibrated {
                Some(if s.promote {
                    Decision::Promote
                } else {
                    Decision::Passed
                })
            } else if hi < 0.5 || n >= s.min_outcomes.saturating_mul(10) {
                Some(Decision::Reject)
            } else {
                None
            }
        }
        // Anytime-valid: the replaced version may come back as soon as the test says so.
        Role::Replaced => {
            if lo > 0.5 {
                Some(Decision::Rollback)
            } else if n >= s.rollback_outcomes {
                Some(Decision::Keep)
            } else {
                None
            }
        }
    }
}

/// Does `d` for `run`, off the frame's thread (a reload reads and optimizes a model).
pub fn act(state: &Arc<AppState>, run: Arc<ShadowRun>, d: Decision) {
    let score = run.score();
    match d {
        Decision::Passed | Decision::Reject | Decision::Keep => {
            audit(state, d.name(), &run, &score, "");
        }
        Decision::Promote | Decision::Rollback => {
            let state = state.clone();
            let spawned = std::thread::Builder::new()
                .name("tpose-shadow".into())
                .spawn(move || swap(&state, run, d, &score));
            if let Err(e) = spawned {
                tracing::error!(error = %e, "shadow: cannot start the promotion");
            }
        }
    }
}

/// Writes the run's model over the served file, reloads, and (after a promotion) starts the
/// replaced version as the new one's shadow.
fn swap(state: &Arc<AppState>, run: Arc<ShadowRun>, d: Decision, score: &ShadowScore) {
    let Some(shadow) = state.shadow.as_ref() else {
        return;
    };
    let _one = lock(&shadow.acting);
    let registry = state.registry();
    let Some(path) = shadow.served_path(&registry) else {
        audit(
            state,
            "promotion_failed",
            &run,
            score,
            "the served model is built in: serve it from a file to let a shadow replace it",
        );
        return;
    };
    let replaced = registry.get(Some(&run.of)).cloned();
    let old_bytes = crate::server::registry::read(&path);
    if let Err(e) = write_atomic(&path, &run.bytes) {
        audit(
            state,
            "promotion_failed",
            &run,
            score,
            &format!("writing {}: {e}", path.display()),
        );
        return;
    }
    let report = state.reload_models(&format!("shadow {}", d.name()));
    let loaded = report.iter().any(|r| {
        r.model == run.of && r.outcome == Outcome::Loaded && *r.version == *run.model.version
    });
    if !loaded {
        audit(
            state,
            "promotion_failed",
            &run,
            score,
            "the reload did not load the written file",
        );
        return;
    }
    audit(state, d.name(), &run, score, "");
    if d == Decision::Promote
        && let (Some(old), Ok(bytes)) = (replaced, old_bytes)
        && let Some(now) = state.registry().get(Some(&run.of)).cloned()
    {
        // The replaced version is kept beside the served file and watched as the new one's
        // shadow: the same test, the roles swapped.
        let kept = path.with_extension("replaced.onnx");
        if let Err(e) = write_atomic(&kept, &bytes) {
            tracing::warn!(error = %e, path = %kept.display(), "shadow: cannot keep the replaced version's file");
        }
        let watch = ShadowRun::new(old, bytes.into(), &now, Role::Replaced);
        shadow.run.store(Some(Arc::new(watch)));
    }
}

/// `bytes` to `target` through a temporary file beside it, synced, renamed over it: a reader
/// (another replica's watch) never sees half a file.
fn write_atomic(target: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let dir = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = target
        .file_name()
        .map_or_else(|| "model.onnx".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.shadow-{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, target).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// The decision as a log line, a metric and a record on the deployment log.
fn audit(state: &AppState, decision: &str, run: &ShadowRun, score: &ShadowScore, message: &str) {
    let s = state.shadow.as_ref().map(|s| &s.settings);
    let alpha = s.map_or(0.05, |s| s.alpha);
    let (lo, hi) = score.test.interval(alpha);
    let (e_served, e_shadow) = score.test.means().unwrap_or((f64::NAN, f64::NAN));
    let unix_s = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64());
    let record = serde_json::json!({
        "decision": decision,
        "model": run.of,
        "served_version": &*run.incumbent,
        "shadow_version": &*run.model.version,
        "role": run.role.name(),
        "outcomes": score.test.n,
        "served_error_m": e_served,
        "shadow_error_m": e_shadow,
        "interval": [lo, hi],
        "alpha": alpha,
        "margin": s.map_or(0.0, |s| super::margin(s, run.role)),
        "calibration_error_points": {"served": score.calibration_error(0), "shadow": score.calibration_error(1)},
        "message": message,
        "replica": state.replica,
        "unix_s": unix_s,
    });
    tracing::info!(
        decision,
        model = %run.of,
        served_version = %run.incumbent,
        shadow_version = %run.model.version,
        outcomes = score.test.n,
        served_error_m = e_served,
        shadow_error_m = e_shadow,
        message,
        "shadow decision"
    );
    state
        .metrics
        .shadow
        .decisions
        .with_label_values(&[run.of.as_str(), decision])
        .inc();
    if let Some(log) = &state.log {
        log.record_decision(record.to_string(), unix_s);
    }
    if let Some(sh) = &state.shadow {
        *lock(&sh.last) = Some(record.to_string());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(gain: f64, n: usize) -> ShadowScore {
        let mut s = ShadowScore::default();
        for i in 0..n {
            let a = 0.4 + 0.3 * ((i % 7) as f64 / 7.0);
            s.test.push(a, a * (1.0 - gain), 0.02, 5.0, 0.05);
            s.inside[0] = [
                s.inside[0][0] + u64::from(i % 5 < 2),
                s.inside[0][1] + u64::from(i % 7 < 6),
            ];
            s.inside[1] = s.inside[0];
        }
        s
    }

    #[test]
    fn candidates_wait_for_evidence_then_pass_or_fail_and_replaced_ones_come_back_when_better() {
        let s = ShadowSettings {
            min_outcomes: 1000,
            rollback_outcomes: 5000,
            ..ShadowSettings::default()
        };
        assert_eq!(
            decide(&s, Role::Candidate, &score(0.2, 500)),
            None,
            "too few"
        );
        assert_eq!(
            decide(&s, Role::Candidate, &score(0.2, 2000)),
            Some(Decision::Promote)
        );
        let report_only = ShadowSettings {
            promote: false,
            ..s.clone()
        };
        assert_eq!(
            decide(&report_only, Role::Candidate, &score(0.2, 2000)),
            Some(Decision::Passed)
        );
        assert_eq!(
            decide(&s, Role::Candidate, &score(-0.2, 2000)),
            Some(Decision::Reject)
        );
        // Better, but with regions far off: not promoted.
        let mut miscalibrated = score(0.2, 2000);
        miscalibrated.inside[1] = [0, 0];
        assert_ne!(
            decide(&s, Role::Candidate, &miscalibrated),
            Some(Decision::Promote)
        );
        // The replaced version: back as soon as it is better, kept after the window.
        assert_eq!(
            decide(&s, Role::Replaced, &score(0.2, 2000)),
            Some(Decision::Rollback)
        );
        assert_eq!(decide(&s, Role::Replaced, &score(-0.2, 2000)), None);
        assert_eq!(
            decide(&s, Role::Replaced, &score(-0.2, 6000)),
            Some(Decision::Keep)
        );
    }
}
