//! The predictor interface that baselines and the T-Pose-LSTM model both implement, so the
//! evaluator and the server treat them alike.

mod baseline;
mod by_name;
mod lstm;

pub use baseline::{ConstantPosition, ConstantVelocity, MeanVelocity};
pub use by_name::by_name;
pub use lstm::LstmPredictor;

use crate::error::Result;
use crate::forecast::Forecast;
use crate::pose::Pose;

/// What to predict.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictOptions {
    /// Steps to predict.
    pub horizon: usize,
    /// Step length (s) of the histories and of the prediction.
    pub dt: f64,
    /// Sampled trajectories to draw (0: none), for predictors that sample.
    pub samples: usize,
    /// Seed of the sampling; the same seed gives the same samples.
    pub seed: u64,
    /// The single prediction of predictors that sample: 0 the mean rollout (this project's),
    /// N the paper's (at each step the mean of N samples fed back).
    pub paper_samples: usize,
}

/// Predicts the future poses of people from their observed histories (oldest first, on the Δt grid).
pub trait Predictor: Send + Sync {
    /// A short name for tables.
    fn name(&self) -> String;

    /// The fewest observed poses a history must have.
    fn min_history(&self) -> usize {
        2
    }

    /// One forecast per history, in order; batching across histories is the predictor's business.
    fn predict(&self, histories: &[&[Pose]], opts: &PredictOptions) -> Result<Vec<Forecast>>;
}
