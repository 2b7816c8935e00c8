//! The prediction options the bridge sends with every frame: the `[options]` table of its
//! configuration, and what a bag's replay sends (no gRPC client needed to name them).

use serde::{Deserialize, Serialize};

/// Prediction options sent with every frame (the server's defaults where left out).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
pub struct Options {
    pub model: Option<String>,
    pub horizon_s: Option<f64>,
    pub samples: Option<u32>,
    /// sampled | mean | paper.
    pub mode: Option<String>,
    pub seed: Option<u64>,
}
