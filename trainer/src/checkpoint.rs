//! The resumable training state written after every epoch (`--checkpoint`, `--resume`).

use std::path::Path;

use super::{EpochLog, TrainConfig, WeightAverage};
use tpose_core::error::{Error, Result};
use tpose_core::features::FeatureSpec;
use tpose_core::model::LstmWeights;

/// A resumable training state, written after every epoch.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    pub config: TrainConfig,
    pub features: FeatureSpec,
    pub weights: LstmWeights,
    pub best: LstmWeights,
    pub best_epoch: usize,
    pub best_ade: f64,
    pub log: Vec<EpochLog>,
    /// The running weight average (`--weight-average`), absent in older checkpoints.
    #[serde(default)]
    pub average: Option<WeightAverage>,
}

impl Checkpoint {
    pub fn save(&self, path: &Path) -> Result<()> {
        let json = serde_json::to_vec(self).map_err(|e| Error::InvalidArgument(e.to_string()))?;
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, json)
            .and_then(|()| std::fs::rename(&tmp, path))
            .map_err(|source| Error::Io {
                path: path.to_path_buf(),
                source,
            })
    }

    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_slice(&bytes).map_err(|e| Error::Model {
            path: path.display().to_string(),
            msg: format!("not a tpose checkpoint: {e}"),
        })
    }
}
