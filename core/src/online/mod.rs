//! Online correction at a site: what the server learns from its own predictions' outcomes, with
//! no I/O and no clock (the server passes in outcomes, `tpose-train eval --online` replays a data
//! set through the same functions).
//!
//! - [`calibration`]: each region's radius scale, by quantile tracking (conformal PID's P part).
//! - [`experts`]: the served mean as a weighted mix of the model's mean, constant velocity and
//!   the gated baseline, by Hedge with fixed share.
//! - [`cell`]: both for one (mode, predicted step, speed class): what is served and its update.
//! - [`paired`]: a time-uniform confidence sequence on paired errors (shadow promotion).
//! - [`pending`]: a served prediction waiting for its truth, compact; its [`pending::Outcome`]s
//!   (realized errors, Mahalanobis distance, inside or not: the one implementation, live and
//!   offline).
//! - [`serve`]: a forecast corrected by the cells (mean shifted, samples with it, radii scaled).
//! - [`book`]: the cells of every scope (client or site) and model version, bounded, with a
//!   serialisable snapshot.
//! - [`replay`]: a data set's tracks in time order through a model, corrected and scored online.
//! - [`scores`]: what a replay measured (per step, per speed class, pooled; the learning curve).

pub mod book;
pub mod calibration;
pub mod cell;
pub mod experts;
pub mod paired;
pub mod pending;
pub mod replay;
pub mod scores;
pub mod serve;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::region::{GAUSSIAN2_1SIGMA, GAUSSIAN2_2SIGMA};
use crate::rollout::RolloutMode;

/// The predictors the served mean mixes, in the order of every weight array.
pub const EXPERTS: [&str; 3] = ["model", "cv", "gated"];

/// The rollout modes, as scopes of calibration: their covariances differ (the samples' spread,
/// or the model's accumulated Gaussian), so their radii need different scales.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    Sampled,
    Paper,
    Mean,
}

impl ModeKind {
    pub fn of(mode: RolloutMode) -> Self {
        match mode {
            RolloutMode::Sampled { .. } => ModeKind::Sampled,
            RolloutMode::Paper { .. } => ModeKind::Paper,
            RolloutMode::Mean => ModeKind::Mean,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            ModeKind::Sampled => "sampled",
            ModeKind::Paper => "paper",
            ModeKind::Mean => "mean",
        }
    }
}

/// How the online correction learns. Defaults tuned on the sites' validation parts
/// (`models/online.sh`), never on their test parts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OnlineConfig {
    /// Target shares of true positions inside the 1σ and 2σ regions.
    pub level_1sigma: f64,
    pub level_2sigma: f64,
    /// Step of a radius scale's logarithm per outcome (quantile tracking's learning rate),
    /// after the first outcomes: a cell's `n`-th outcome steps by
    /// `max(scale_rate, scale_rate_start / √(n + 1))`, large while it knows nothing of the site,
    /// small once it does (a fluctuating scale costs area for the same coverage).
    pub scale_rate: f64,
    pub scale_rate_start: f64,
    /// Bounds of a radius scale: the served radius stays within these multiples of the fitted.
    pub min_scale: f64,
    pub max_scale: f64,
    /// Step of the predictors' log-weights per outcome, on errors normalised by `loss_scale_m`.
    pub weight_rate: f64,
    /// Fixed share: the part of the weight spread evenly after each update, so a weight never
    /// falls below `weight_share / 3` and the mix can follow a site that changes.
    pub weight_share: f64,
    /// Metres that count as a loss of one (larger errors are clipped).
    pub loss_scale_m: f64,
    /// The weights a cell starts from (model, constant velocity, gated baseline).
    pub prior_model: f64,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            level_1sigma: GAUSSIAN2_1SIGMA,
            level_2sigma: GAUSSIAN2_2SIGMA,
            scale_rate: 0.005,
            // Tuned on the validation parts (`tpose-train eval --online --site-part val` with the
            // leave-one-out models): 0.25 held ETH/UCY's standing people's 1σ region at 72 %
            // (they need a scale below it), 4 and a start of 0.1 held L-CAS's 2σ at 54 % (its
            // errors need 7× the fitted radii, learnt from a few hundred predictions).
            scale_rate_start: 0.4,
            min_scale: 0.05,
            max_scale: 16.0,
            weight_rate: 0.5,
            weight_share: 0.005,
            loss_scale_m: 2.0,
            prior_model: 1.0,
        }
    }
}

impl OnlineConfig {
    /// The two target levels, 1σ then 2σ.
    pub fn levels(&self) -> [f64; 2] {
        [self.level_1sigma, self.level_2sigma]
    }

    /// The scale's step at a cell's `n`-th outcome (0-based).
    pub fn scale_step(&self, n: u64) -> f64 {
        (self.scale_rate_start / ((n + 1) as f64).sqrt()).max(self.scale_rate)
    }

    /// The weights a new cell serves.
    pub fn prior(&self) -> [f64; 3] {
        let rest = (1.0 - self.prior_model) / 2.0;
        [self.prior_model, rest, rest]
    }

    /// Checks every field's range; the error is the field's name and what it must be.
    pub fn check(&self) -> std::result::Result<(), (&'static str, &'static str)> {
        let bad = |field: &'static str, why: &'static str| Err((field, why));
        let open01 = |v: f64| v.is_finite() && v > 0.0 && v < 1.0;
        if !open01(self.level_1sigma) {
            return bad("level_1sigma", "must lie strictly between 0 and 1");
        }
        if !open01(self.level_2sigma) || self.level_2sigma <= self.level_1sigma {
            return bad(
                "level_2sigma",
                "must lie strictly between level_1sigma and 1",
            );
        }
        if !(self.scale_rate.is_finite() && self.scale_rate > 0.0 && self.scale_rate <= 1.0) {
            return bad("scale_rate", "must lie in (0, 1]");
        }
        if !(self.scale_rate_start.is_finite()
            && self.scale_rate_start >= self.scale_rate
            && self.scale_rate_start <= 1.0)
        {
            return bad("scale_rate_start", "must lie in [scale_rate, 1]");
        }
        if !(self.min_scale.is_finite() && self.min_scale > 0.0 && self.min_scale <= 1.0) {
            return bad("min_scale", "must lie in (0, 1]");
        }
        if !(self.max_scale.is_finite() && (1.0..=100.0).contains(&self.max_scale)) {
            return bad("max_scale", "must lie in [1, 100]");
        }
        if !(self.weight_rate.is_finite() && (0.0..=10.0).contains(&self.weight_rate)) {
            return bad("weight_rate", "must lie in [0, 10]");
        }
        if !(self.weight_share.is_finite() && (0.0..1.0).contains(&self.weight_share)) {
            return bad("weight_share", "must lie in [0, 1)");
        }
        if !(self.loss_scale_m.is_finite() && self.loss_scale_m >= 0.01 && self.loss_scale_m <= 1e3)
        {
            return bad("loss_scale_m", "must lie in [0.01, 1000]");
        }
        if !(self.prior_model.is_finite() && (0.0..=1.0).contains(&self.prior_model)) {
            return bad("prior_model", "must lie in [0, 1]");
        }
        Ok(())
    }

    /// [`OnlineConfig::check`] as the core's error.
    pub fn validate(&self) -> Result<()> {
        self.check()
            .map_err(|(field, why)| Error::InvalidArgument(format!("online {field} {why}")))
    }
}
