//! The `[shadow]` table: a candidate model scored beside a served one on live traffic, and
//! when it may replace it (or the replaced one come back).

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use tpose_config::{Error, Result, check};

use crate::server::auth::Tokens;
use crate::server::config::ModelEntry;

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
pub struct ShadowSettings {
    /// The candidate's ONNX file (what `tpose-train adapt` leaves as `passed.onnx`), read at
    /// start and at every reload (SIGHUP, `ReloadModels`, the `models_watch_s` poll); a new
    /// version there replaces the shadow. None: no shadow.
    pub candidate: Option<PathBuf>,
    /// The served model it shadows (empty: the default model); it must be served from a file.
    pub model: String,
    /// The share of the cores (`inference_threads`) the shadow's work may take, over time (a
    /// token bucket of core-seconds, `super::budget`); past it, or while other work waits for
    /// the cores, a frame runs none (counted in `tpose_shadow_skipped_total`).
    pub max_share: f64,
    /// Paired outcomes (a predicted step scored for both) before a decision.
    pub min_outcomes: u64,
    /// Relative gain in live error the shadow must show (0.02: 2 % lower).
    pub margin: f64,
    /// The sequential test's level: the chance of promoting a shadow that is not better by the
    /// margin, over the whole run (`tpose_core::online::paired`).
    pub alpha: f64,
    /// Points of calibration error (|in 1σ − 39.3| + |in 2σ − 86.5|) the shadow may add.
    pub calibration_slack: f64,
    /// A paired difference is clipped to ±clip_m (m) before the test.
    pub clip_m: f64,
    /// Promote a shadow that passes by itself (its file written over the served one, then a
    /// reload); false: score and report only.
    pub promote: bool,
    /// After a promotion the replaced version is scored in shadow of the new one for this many
    /// paired outcomes, and comes back (a rollback) if the same test finds it better.
    pub rollback_outcomes: u64,
    /// Only these clients' outcomes count (empty: every client's). With several tenants, name
    /// the ones whose poses are trusted: a client can only move its own state, and the
    /// promotion would move everyone's.
    pub clients: Vec<String>,
}

impl Default for ShadowSettings {
    fn default() -> Self {
        ShadowSettings {
            candidate: None,
            model: String::new(),
            max_share: 0.25,
            min_outcomes: 20_000,
            margin: 0.02,
            alpha: 0.05,
            calibration_slack: 2.0,
            clip_m: 5.0,
            promote: true,
            rollback_outcomes: 20_000,
            clients: Vec::new(),
        }
    }
}

impl ShadowSettings {
    /// Checks every value, the clients against `tokens`, and that the shadowed model (of
    /// `models`, `default` when none is named) is served from a file a promotion can replace.
    pub fn validate(&self, tokens: &Tokens, models: &[ModelEntry], default: &str) -> Result<()> {
        if self
            .candidate
            .as_ref()
            .is_some_and(|p| p.as_os_str().is_empty())
        {
            return Err(Error::invalid(
                "shadow.candidate",
                "is empty (leave it out: no shadow)",
            ));
        }
        check::number("shadow.max_share", self.max_share, 0.0, 1.0)?;
        check::count("shadow.min_outcomes", self.min_outcomes, 1, 1 << 40)?;
        check::number("shadow.margin", self.margin, 0.0, 0.5)?;
        check::number("shadow.alpha", self.alpha, 1e-9, 0.5)?;
        check::number(
            "shadow.calibration_slack",
            self.calibration_slack,
            0.0,
            200.0,
        )?;
        check::number("shadow.clip_m", self.clip_m, 0.01, 1000.0)?;
        check::count(
            "shadow.rollback_outcomes",
            self.rollback_outcomes,
            1,
            1 << 40,
        )?;
        if let Some(c) = self
            .clients
            .iter()
            .find(|c| !tokens.is_empty() && !tokens.knows(c))
        {
            return Err(Error::invalid(
                "shadow.clients",
                format!("names `{c}`, which is no configured client"),
            ));
        }
        if self.candidate.is_none() {
            return Ok(());
        }
        let name = if self.model.is_empty() {
            default
        } else {
            &self.model
        };
        match models.iter().find(|m| m.name == name) {
            None => Err(Error::invalid(
                "shadow.model",
                format!("`{name}` is not among models"),
            )),
            Some(m) if m.path.is_none() => Err(Error::invalid(
                "shadow.model",
                format!("`{name}` is built in: a shadow replaces a model file (give it a path)"),
            )),
            Some(_) => Ok(()),
        }
    }
}
