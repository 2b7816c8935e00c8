//! Models that change while the server runs: a reload (SIGHUP, the `models_watch_s` poll, the
//! `ReloadModels` rpc) reads every configured model file, validates each that changed (decodes,
//! a supported feature spec, a finite test step) and swaps in a new registry at once. A frame
//! holds the registry it started with to its end; a track moves to a new version at its next
//! frame by re-warming from its ring. A bad file leaves the old model serving.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use arc_swap::ArcSwap;

use super::config::ModelEntry;
use super::metrics::Metrics;
use super::registry::{Registry, ServedModel, read, version_of};

/// What a reload did with one model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// A new version passed validation and serves now.
    Loaded,
    /// The file has the version that serves (or a built-in model: never reloaded).
    Unchanged,
    /// The file could not be read or failed validation: the old version goes on serving.
    Rejected,
}

impl Outcome {
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Loaded => "loaded",
            Outcome::Unchanged => "unchanged",
            Outcome::Rejected => "rejected",
        }
    }
}

/// One model's reload.
#[derive(Debug, Clone)]
pub struct ModelReload {
    pub model: String,
    pub outcome: Outcome,
    /// The version serving after the reload.
    pub version: String,
    /// Why a file was rejected (empty otherwise).
    pub message: String,
}

/// The registry that serves now, swapped whole by a reload.
#[derive(Debug)]
pub struct Models {
    current: ArcSwap<Registry>,
    /// One reload at a time (two triggers at once would validate the same file twice).
    reloading: Mutex<Rejected>,
}

/// The versions last rejected, by model: the watch's next polls do not log or count them again.
type Rejected = HashMap<String, (String, String)>;

impl Models {
    pub fn new(registry: Registry, metrics: &Metrics) -> Models {
        for m in registry.all() {
            metrics
                .model_version
                .with_label_values(&[m.name.as_str(), &m.version])
                .set(1);
        }
        Models {
            current: ArcSwap::from_pointee(registry),
            reloading: Mutex::new(HashMap::new()),
        }
    }

    /// The registry serving now; a frame keeps it to its end.
    pub fn current(&self) -> Arc<Registry> {
        self.current.load_full()
    }

    /// Reloads the model files of `entries` (the configured models). Blocking: model files are
    /// read and optimized here, so async callers run it on a blocking thread.
    pub fn reload(
        &self,
        entries: &[ModelEntry],
        metrics: &Metrics,
        trigger: &str,
    ) -> Vec<ModelReload> {
        let mut rejected = match self.reloading.lock() {
            Ok(g) => g,
            Err(poisoned) => poisoned.into_inner(),
        };
        let old = self.current();
        let mut next: Vec<Arc<ServedModel>> = Vec::new();
        let mut report = Vec::new();
        for entry in entries {
            let Some(serving) = old.get(Some(&entry.name)).cloned() else {
                continue;
            };
            let (outcome, model, message) = match &entry.path {
                None => (Outcome::Unchanged, serving, String::new()),
                Some(path) => match read(path) {
                    Err(e) => {
                        let key = format!("unreadable: {e}");
                        let new = note_rejected(&mut rejected, &entry.name, &key, &key);
                        if new {
                            count_rejected(metrics, &entry.name, &key, trigger);
                        }
                        (Outcome::Rejected, serving, key)
                    }
                    Ok(bytes) => {
                        let version = version_of(&bytes);
                        if version == *serving.version {
                            rejected.remove(&entry.name);
                            (Outcome::Unchanged, serving, String::new())
                        } else if let Some((v, m)) = rejected.get(&entry.name)
                            && *v == version
                        {
                            (Outcome::Rejected, serving, m.clone())
                        } else {
                            let source = path.display().to_string();
                            match ServedModel::from_bytes(&entry.name, &source, &bytes, Some(path))
                            {
                                Ok(m) => {
                                    rejected.remove(&entry.name);
                                    (Outcome::Loaded, Arc::new(m), String::new())
                                }
                                Err(e) => {
                                    let msg = e.to_string();
                                    note_rejected(&mut rejected, &entry.name, &version, &msg);
                                    count_rejected(metrics, &entry.name, &msg, trigger);
                                    (Outcome::Rejected, serving, msg)
                                }
                            }
                        }
                    }
                },
            };
            if outcome == Outcome::Loaded {
                let old_version = old.get(Some(&entry.name)).map(|m| m.version.clone());
                if let Some(v) = &old_version {
                    // Only this model's series changes: the others keep theirs.
                    let _ = metrics
                        .model_version
                        .remove_label_values(&[entry.name.as_str(), v]);
                }
                metrics
                    .model_version
                    .with_label_values(&[entry.name.as_str(), &model.version])
                    .set(1);
                metrics
                    .model_reloads
                    .with_label_values(&[entry.name.as_str(), "loaded"])
                    .inc();
                tracing::info!(model = %entry.name, from = ?old_version, to = %model.version, trigger, "model reloaded");
            }
            report.push(ModelReload {
                model: entry.name.clone(),
                outcome,
                version: model.version.to_string(),
                message,
            });
            next.push(model);
        }
        if report.iter().any(|r| r.outcome == Outcome::Loaded) {
            match Registry::from_shared(next, old.default_name()) {
                Ok(registry) => self.current.store(Arc::new(registry)),
                // The names are the old registry's: this cannot miss its default.
                Err(e) => tracing::error!(error = %e, "reload: the new registry is incomplete"),
            }
        }
        report
    }
}

/// Remembers a rejected version; true when it was not the one rejected last time.
fn note_rejected(rejected: &mut Rejected, model: &str, version: &str, msg: &str) -> bool {
    let new = rejected.get(model).is_none_or(|(v, _)| v != version);
    rejected.insert(model.into(), (version.into(), msg.into()));
    new
}

fn count_rejected(metrics: &Metrics, model: &str, msg: &str, trigger: &str) {
    metrics
        .model_reloads
        .with_label_values(&[model, "rejected"])
        .inc();
    tracing::warn!(
        model,
        error = msg,
        trigger,
        "model file rejected: the old version serves on"
    );
}
