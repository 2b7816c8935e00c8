//! The loaded models, by name: one optimized tract plan each, shared by every session.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::builtin::builtin;
use super::config::ServerConfig;
use tpose_core::error::{Error, Result};
use tpose_core::model::kernels;
use tpose_core::model::{ModelMeta, StepModel, TractModel};

/// A model ready to serve: its metadata and the step that runs it (tract's plan of the file;
/// any [`StepModel`] can serve, which is how the tests put faults inside inference).
pub struct ServedModel {
    pub name: String,
    pub meta: ModelMeta,
    pub step: Arc<dyn StepModel>,
}

impl ServedModel {
    /// A loaded ONNX model.
    pub fn tract(name: &str, model: TractModel) -> Self {
        ServedModel {
            name: name.into(),
            meta: model.meta.clone(),
            step: Arc::new(model),
        }
    }

    pub fn meta(&self) -> &ModelMeta {
        &self.meta
    }
}

impl std::fmt::Debug for ServedModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServedModel")
            .field("name", &self.name)
            .field("layers", &self.meta.layers)
            .field("hidden", &self.meta.hidden)
            .finish_non_exhaustive()
    }
}

/// All models, and which one answers when a request names none.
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
        let mut models = BTreeMap::new();
        for m in &cfg.models {
            let model = match (&m.path, builtin(&m.name)) {
                (Some(path), _) => TractModel::load(path)?,
                (None, Some(bytes)) => {
                    TractModel::from_bytes(&format!("built-in {}", m.name), bytes)?
                }
                (None, None) => {
                    return Err(Error::InvalidArgument(format!(
                        "model `{}` has no path and is not built in",
                        m.name
                    )));
                }
            };
            models.insert(m.name.clone(), Arc::new(ServedModel::tract(&m.name, model)));
        }
        Ok(Registry {
            models,
            default: cfg.default_model_name().to_string(),
        })
    }

    /// A registry of already loaded models (tests, embedding).
    pub fn from_models(models: Vec<ServedModel>, default: &str) -> Result<Registry> {
        let models: BTreeMap<_, _> = models
            .into_iter()
            .map(|m| (m.name.clone(), Arc::new(m)))
            .collect();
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
