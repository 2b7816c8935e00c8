//! The loaded models, by name: one optimized tract plan each, shared by every session, each
//! with its version (the short sha256 of its file) and the time it was loaded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::SystemTime;

use super::builtin::builtin;
use super::config::{ModelEntry, ServerConfig};
use tpose_core::error::{Error, Result};
use tpose_core::model::kernels;
use tpose_core::model::{ModelMeta, StepModel, TractModel};
pub use tpose_core::model::{VERSION_HEX, version_of};

/// A model ready to serve: its metadata and the step that runs it (tract's plan of the file;
/// any [`StepModel`] can serve, which is how the tests put faults inside inference).
pub struct ServedModel {
    pub name: String,
    pub meta: ModelMeta,
    pub step: Arc<dyn StepModel>,
    /// The first [`VERSION_HEX`] hex digits of the sha256 of the model's bytes.
    pub version: Arc<str>,
    pub loaded_at: SystemTime,
    /// The file it was read from (`None`: built in, or given by the embedding program).
    pub path: Option<PathBuf>,
}

impl ServedModel {
    /// A loaded ONNX model whose bytes had version `version`.
    pub fn tract(name: &str, model: TractModel, version: &str, path: Option<PathBuf>) -> Self {
        ServedModel {
            name: name.into(),
            meta: model.meta.clone(),
            step: Arc::new(model),
            version: version.into(),
            loaded_at: SystemTime::now(),
            path,
        }
    }

    /// Any step model (tests, embedding), versioned by its name.
    pub fn custom(name: &str, meta: ModelMeta, step: Arc<dyn StepModel>) -> Self {
        ServedModel {
            name: name.into(),
            meta,
            step,
            version: version_of(name.as_bytes()).into(),
            loaded_at: SystemTime::now(),
            path: None,
        }
    }

    /// Reads, decodes and test-steps the model of `entry` (see [`ServedModel::from_bytes`]).
    pub fn load(entry: &ModelEntry) -> Result<ServedModel> {
        match (&entry.path, builtin(&entry.name)) {
            (Some(path), _) => {
                let bytes = read(path)?;
                Self::from_bytes(&entry.name, &path.display().to_string(), &bytes, Some(path))
            }
            (None, Some(bytes)) => Self::from_bytes(
                &entry.name,
                &format!("built-in {}", entry.name),
                bytes,
                None,
            ),
            (None, None) => Err(Error::InvalidArgument(format!(
                "model `{}` has no path and is not built in",
                entry.name
            ))),
        }
    }

    /// Decodes a model (its feature spec must be one this build supports) and runs one test
    /// prediction through it, which must be finite: what a file must pass before it serves.
    pub fn from_bytes(
        name: &str,
        source: &str,
        bytes: &[u8],
        path: Option<&Path>,
    ) -> Result<ServedModel> {
        let model = TractModel::from_bytes(source, bytes)?;
        let served = ServedModel::tract(name, model, &version_of(bytes), path.map(Into::into));
        served.test_step().map_err(|msg| Error::Model {
            path: source.into(),
            msg,
        })?;
        Ok(served)
    }

    /// One prediction from a straight walk of as many poses as the model needs: its state and
    /// parameters must be finite.
    pub fn test_step(&self) -> std::result::Result<(), String> {
        let (spec, dt) = (&self.meta.features, self.meta.dt);
        let walk: Vec<tpose_core::pose::Pose> = (0..spec.min_history())
            .map(|i| tpose_core::pose::Pose::new(i as f64 * dt, 0.1 * i as f64, 0.0, 0.0))
            .collect();
        let states = tpose_core::rollout::advance(&*self.step, spec, vec![None], &[&walk])
            .map_err(|e| format!("the test step failed: {e}"))?;
        let finite = states.iter().all(|w| {
            w.h.iter()
                .chain(&w.c)
                .chain(&w.params)
                .all(|v| v.is_finite())
        });
        if finite {
            Ok(())
        } else {
            Err("the test step gave a non-finite state".into())
        }
    }

    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }
}

/// A model file's bytes.
pub fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

impl std::fmt::Debug for ServedModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServedModel")
            .field("name", &self.name)
            .field("version", &self.version)
            .field("layers", &self.meta.layers)
            .field("hidden", &self.meta.hidden)
            .finish_non_exhaustive()
    }
}

/// All models, and which one answers when a request names none. A registry never changes: a
/// reload builds a new one ([`super::reload`]).
#[derive(Debug, Clone)]
pub struct Registry {
    models: BTreeMap<String, Arc<ServedModel>>,
    default: String,
}

impl Registry {
    /// Loads (and test-steps) every configured model; any failure stops the server's start.
    pub fn load(cfg: &ServerConfig) -> Result<Registry> {
        // Before the first model: tract fixes its kernels at its first call.
        let isa = kernels::choose(kernels::Kernels::parse(&cfg.kernels)?);
        tracing::info!(kernels = %cfg.kernels, tract_cpu_isa = ?isa, "tract kernels");
        let mut models = Vec::new();
        for m in &cfg.models {
            let served = ServedModel::load(m)?;
            tracing::info!(model = %m.name, version = %served.version, "model loaded");
            models.push(served);
        }
        Registry::from_models(models, cfg.default_model_name())
    }

    /// A registry of already loaded models (tests, embedding).
    pub fn from_models(models: Vec<ServedModel>, default: &str) -> Result<Registry> {
        Self::from_shared(models.into_iter().map(Arc::new).collect(), default)
    }

    /// A registry of models shared with another one (a reload keeps what did not change).
    pub fn from_shared(models: Vec<Arc<ServedModel>>, default: &str) -> Result<Registry> {
        let models: BTreeMap<_, _> = models.into_iter().map(|m| (m.name.clone(), m)).collect();
        if !models.contains_key(default) {
            return Err(Error::InvalidArgument(format!(
                "default model `{default}` is not loaded"
            )));
        }
        Ok(Registry {
            models,
            default: default.into(),
        })
    }

    /// The model called `name`, or the default for `None`.
    pub fn get(&self, name: Option<&str>) -> Option<&Arc<ServedModel>> {
        self.models.get(name.unwrap_or(&self.default))
    }

    pub fn default_name(&self) -> &str {
        &self.default
    }

    pub fn all(&self) -> impl Iterator<Item = &Arc<ServedModel>> {
        self.models.values()
    }
}
