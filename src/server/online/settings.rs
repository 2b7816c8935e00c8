//! The `[online]` table: whether the server corrects itself from its outcomes, how it learns
//! (`[online.learning]`, the core's [`OnlineConfig`]), which clients pool into a site, and where
//! the state survives a restart.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use tpose_config::{Error, Result, check};
use tpose_core::online::OnlineConfig;

use crate::server::auth::Tokens;

/// Scopes of online state held at most by default: the least recently used is evicted.
pub const DEFAULT_MAX_SCOPES: usize = 1024;

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
pub struct OnlineSettings {
    /// false: the fitted radii and the model's own mean, nothing learnt (the server before).
    pub enabled: bool,
    pub learning: OnlineConfig,
    /// Scopes (clients, sites) whose state is held; past it the least recently used goes.
    pub max_scopes: usize,
    /// A JSON file the state is saved to every `save_interval_s` and at shutdown, and read
    /// at start (same model versions go on where they were); empty: not kept.
    pub state_file: Option<PathBuf>,
    pub save_interval_s: f64,
    /// Sites pooling clients: `building-a = ["robot-1", "robot-2"]`. Their state is one, scope
    /// `site:building-a`; every other client learns alone (anonymous clients share one).
    pub sites: BTreeMap<String, Vec<String>>,
}

impl Default for OnlineSettings {
    fn default() -> Self {
        OnlineSettings {
            enabled: true,
            learning: OnlineConfig::default(),
            max_scopes: DEFAULT_MAX_SCOPES,
            state_file: None,
            save_interval_s: 60.0,
            sites: BTreeMap::new(),
        }
    }
}

impl OnlineSettings {
    /// Checks every value, and that the sites name configured clients (with authentication on,
    /// `tokens`); the error names the key.
    pub fn validate(&self, tokens: &Tokens) -> Result<()> {
        self.learning
            .check()
            .map_err(|(field, why)| Error::invalid(format!("online.learning.{field}"), why))?;
        check::count("online.max_scopes", self.max_scopes as u64, 1, 1 << 20)?;
        check::number(
            "online.save_interval_s",
            self.save_interval_s,
            1.0,
            check::MAX_SECONDS,
        )?;
        if let Some(p) = &self.state_file {
            if p.as_os_str().is_empty() {
                return Err(Error::invalid(
                    "online.state_file",
                    "is empty (leave it out: not kept)",
                ));
            }
            if p.is_dir() {
                return Err(Error::invalid(
                    "online.state_file",
                    format!("{} is a folder, not a file", p.display()),
                ));
            }
            // Saved beside itself (a temporary file, then a rename): its folder must exist.
            let folder = p.parent().filter(|f| !f.as_os_str().is_empty());
            if folder.is_some_and(|f| !f.is_dir()) {
                return Err(Error::invalid(
                    "online.state_file",
                    format!("{}: its folder does not exist", p.display()),
                ));
            }
        }
        let mut seen: BTreeMap<&str, &str> = BTreeMap::new();
        for (site, clients) in &self.sites {
            if site.is_empty() || site.len() > 64 {
                return Err(Error::invalid(
                    "online.sites",
                    "site names must be 1..=64 bytes",
                ));
            }
            for c in clients {
                if !tokens.is_empty() && !tokens.knows(c) {
                    return Err(Error::invalid(
                        "online.sites",
                        format!("names `{c}`, which is no configured client"),
                    ));
                }
                if let Some(other) = seen.insert(c, site) {
                    return Err(Error::invalid(
                        "online.sites",
                        format!("client `{c}` is in two sites, `{other}` and `{site}`"),
                    ));
                }
            }
        }
        Ok(())
    }
}
