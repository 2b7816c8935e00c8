//! The server's online correction (issue: a site no model was trained on): the core's
//! [`OnlineBook`] behind one lock, the scope each client learns in, and the state file.
//!
//! Trust: a session learns only from the outcomes of its own tracks, into its own scope (its
//! client's, or the site the configuration pools it into), and every prediction it is served
//! reads only that scope: a client sending fabricated poses moves its own regions and mean,
//! nobody else's. The book's bounds (scopes, versions, cells) cap what a client can allocate.

pub mod metrics;
pub mod settings;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use tpose_core::online::ModeKind;
use tpose_core::online::OnlineConfig;
use tpose_core::online::book::{OnlineBook, Snapshot};
use tpose_core::online::cell::Served;

use super::error::{Error, Result};
pub use settings::OnlineSettings;

/// The online state of a running server.
#[derive(Debug)]
pub struct Online {
    book: Mutex<OnlineBook>,
    /// Client name → its site's scope.
    sites: HashMap<String, Arc<str>>,
    state_file: Option<PathBuf>,
}

impl Online {
    /// The correction of `s` (None when it is off), its state read from `s.state_file` if that
    /// exists.
    pub fn start(s: &OnlineSettings) -> Result<Option<Online>> {
        if !s.enabled {
            return Ok(None);
        }
        let book = match &s.state_file {
            Some(path) if path.exists() => read_state(path, s.learning, s.max_scopes)?,
            _ => OnlineBook::new(s.learning, s.max_scopes),
        };
        let sites = s
            .sites
            .iter()
            .flat_map(|(site, clients)| {
                let scope: Arc<str> = format!("site:{site}").into();
                clients.iter().map(move |c| (c.clone(), scope.clone()))
            })
            .collect();
        Ok(Some(Online {
            book: Mutex::new(book),
            sites,
            state_file: s.state_file.clone(),
        }))
    }

    /// The scope `client` learns in and is served from.
    pub fn scope_of(&self, client: &str) -> Arc<str> {
        self.sites
            .get(client)
            .cloned()
            .unwrap_or_else(|| client.into())
    }

    /// The book, locked. A panic while it was held leaves cells that were each updated whole
    /// (every update writes plain numbers), so the lock is taken back rather than poisoned.
    pub fn book(&self) -> MutexGuard<'_, OnlineBook> {
        self.book.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// What `scope` serves for each of `asks`: (class, steps) of predictions of `version` in
    /// `mode`; one lock for the frame.
    pub fn served(
        &self,
        scope: &str,
        version: &str,
        mode: ModeKind,
        asks: &[(u8, usize)],
    ) -> Vec<Vec<Served>> {
        let book = self.book();
        asks.iter()
            .map(|&(class, steps)| book.served(scope, version, (mode, class), steps))
            .collect()
    }

    /// The state, for reading (one scope, or all).
    pub fn snapshot(&self, scope: Option<&str>) -> Snapshot {
        self.book().snapshot(scope)
    }

    /// Writes the state file (if one is configured) atomically: a temporary file beside it,
    /// then a rename, so a crash leaves the old state or the new one.
    pub fn save(&self) -> Result<()> {
        let Some(path) = &self.state_file else {
            return Ok(());
        };
        let snap = self.snapshot(None);
        let io = |e: std::io::Error| {
            Error::Internal(format!("online.state_file {}: {e}", path.display()))
        };
        let bytes = serde_json::to_vec(&snap).map_err(|e| Error::Internal(e.to_string()))?;
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, bytes).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)
    }
}

fn read_state(path: &Path, cfg: OnlineConfig, max_scopes: usize) -> Result<OnlineBook> {
    let bad = |m: String| {
        Error::ConfigFile(format!(
            "online.state_file {}: {m} (move it away to start afresh)",
            path.display()
        ))
    };
    let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    let snap: Snapshot = serde_json::from_slice(&bytes).map_err(|e| bad(e.to_string()))?;
    OnlineBook::restore(cfg, max_scopes, snap).map_err(|e| bad(e.to_string()))
}

/// The cells of `snap` that belong to model `version`, as GetModelInfo shows them.
pub fn info_cells(snap: &Snapshot, version: &str) -> Vec<tpose_api::OnlineCell> {
    let mut out = Vec::new();
    for s in &snap.scopes {
        for v in s.versions.iter().filter(|v| v.version == version) {
            for e in &v.cells {
                let (c, n) = (&e.cell, e.cell.outcomes.max(1) as f64);
                let served = c.served();
                out.push(tpose_api::OnlineCell {
                    scope: s.scope.clone(),
                    model_version: v.version.clone(),
                    mode: e.key.mode.name().into(),
                    step: u32::from(e.key.step) + 1,
                    speed_class: u32::from(e.key.class),
                    region_scale_1sigma: served.scale[0],
                    region_scale_2sigma: served.scale[1],
                    weight_model: served.weights[0],
                    weight_cv: served.weights[1],
                    weight_gated: served.weights[2],
                    outcomes: c.outcomes,
                    inside_1sigma: c.inside[0] as f64 / n,
                    inside_2sigma: c.inside[1] as f64 / n,
                    error_served: c.error_sum[0] / n,
                    error_model: c.error_sum[1] / n,
                    error_cv: c.error_sum[2] / n,
                    error_gated: c.error_sum[3] / n,
                });
            }
        }
    }
    out
}
