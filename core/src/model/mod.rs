//! The T-Pose-LSTM step model as the server and evaluator see it: plain weights, the metadata
//! that travels with them, the ONNX file they are written to, and tract running that file.
//!
//! One step: `e = ReLU(W_e·x + b_e)`; for each of L stacked layers sharing **one** LSTM cell
//! (the paper's triple-layer shared cell), `(h_l, c_l) = cell(input, h_l, c_l)` with input `e` for
//! the first layer and `h_{l−1}` after; `params = head(h_{L−1})` =
//! `(μx, μy, σx = exp(·), σy = exp(·), ρ = tanh(·), qz, qw)`. Gate order i, f, g, o.

mod export;
mod import;
pub mod kernels;
mod meta;
mod plans;
mod pool;
mod split;
mod step;
mod tract_step;
mod version;
mod weights;

pub use export::{export_onnx, onnx_bytes, rewrite_meta};
pub use import::import_onnx;
pub use meta::{DataFile, META_VERSION, ModelMeta, ValidationMetrics};
pub use plans::{EXACT_BATCHES, PlanChoice, Products, WHOLE_PRODUCTS_BELOW};
pub use pool::StepPool;
pub use split::{Cores, SplitStep, Unscheduled};
pub use step::{BatchState, StepModel, StepOutput};
pub use tract_step::{NodeTime, TractModel};
pub use version::{VERSION_HEX, version_of};
pub use weights::{LstmWeights, init_weights};

/// Width of the embedding and of the LSTM state.
pub const DEFAULT_HIDDEN: usize = 128;
/// Outputs of the head: μx, μy, σx, σy, ρ, qz, qw.
pub const PARAMS: usize = 7;
