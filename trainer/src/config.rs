//! The configuration of a training run ([`TrainConfig`]) and the checks it must pass.

use super::Augment;
use tpose_core::error::{Error, Result};
use tpose_core::features::{PositionMode, Variant};

/// Everything that decides a training run. Its fields are also the flags of `tpose-train
/// train` (their help is the first line of each doc), with [`DEFAULTS`] as the one source of
/// the defaults of both.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, clap::Args)]
pub struct TrainConfig {
    /// 2d | pose | tpose.
    #[arg(long, default_value_t = DEFAULTS.variant, value_parser = Variant::parse)]
    pub variant: Variant,
    /// relative | absolute | heading.
    #[arg(long, default_value_t = DEFAULTS.position_mode, value_parser = PositionMode::parse)]
    pub position_mode: PositionMode,
    /// The site's local time minus UTC (s); the command line gives it in hours.
    #[arg(skip = DEFAULTS.utc_offset_s)]
    pub utc_offset_s: i32,
    /// LSTM layers.
    #[arg(long, default_value_t = DEFAULTS.layers)]
    pub layers: usize,
    /// Units per LSTM layer.
    #[arg(long, default_value_t = DEFAULTS.hidden)]
    pub hidden: usize,
    /// Slices per batch.
    #[arg(long, default_value_t = DEFAULTS.batch)]
    pub batch: usize,
    /// Phase 1 epochs (fixed length `seq_len`).
    #[arg(long, default_value_t = DEFAULTS.epochs)]
    pub epochs: usize,
    /// Phase 1 learning rate (the paper's 0.005 was unstable here; see the model cards).
    #[arg(long, default_value_t = DEFAULTS.lr)]
    pub lr: f64,
    /// Phase 2 epochs (lengths drawn from [min-len, seq-len]).
    #[arg(long, default_value_t = DEFAULTS.epochs2)]
    pub epochs2: usize,
    /// Phase 2 learning rate (the paper: 0.003).
    #[arg(long, default_value_t = DEFAULTS.lr2)]
    pub lr2: f64,
    /// The learning rate's decay per epoch.
    #[arg(long, default_value_t = DEFAULTS.lr_decay)]
    pub lr_decay: f64,
    /// Steps per training slice (phase 1), the longest in phase 2.
    #[arg(long, default_value_t = DEFAULTS.seq_len)]
    pub seq_len: usize,
    /// The shortest training slice of phase 2.
    #[arg(long, default_value_t = DEFAULTS.min_len)]
    pub min_len: usize,
    /// λ of the L2 term on the weights (RMSprop weight decay).
    #[arg(long, default_value_t = DEFAULTS.weight_decay)]
    pub weight_decay: f64,
    /// The gradient's norm is clipped to this.
    #[arg(skip = DEFAULTS.grad_clip)]
    pub grad_clip: f64,
    /// Steps between the starts of training slices (1: every slice).
    #[arg(long, default_value_t = DEFAULTS.stride)]
    pub stride: usize,
    /// The seed of weights, batches and augmentation.
    #[arg(long, default_value_t = DEFAULTS.seed)]
    pub seed: u64,
    /// Epochs without a better validation ADE before stopping.
    #[arg(long, default_value_t = DEFAULTS.patience)]
    pub patience: usize,
    /// Observed steps of a validation window.
    #[arg(long, default_value_t = DEFAULTS.val_obs)]
    pub val_obs: usize,
    /// Predicted steps of a validation window.
    #[arg(long, default_value_t = DEFAULTS.val_pred)]
    pub val_pred: usize,
    /// At most this many validation windows (evenly spaced) per epoch (0: all).
    #[arg(long, default_value_t = DEFAULTS.val_windows)]
    pub val_windows: usize,
    /// Rotate each training slice by a random angle about its first pose (augmentation, not in
    /// the paper): scenes differ in their main directions, and people walk alike in all of them.
    #[serde(default)]
    #[arg(long)]
    pub rotate: bool,
    /// Mirror each training slice with probability ½ (augmentation, [`Augment`]).
    #[serde(default)]
    #[arg(long)]
    pub mirror: bool,
    /// Run each training slice backwards in time with probability ½ (augmentation).
    #[serde(default)]
    #[arg(long)]
    pub reverse: bool,
    /// Walk each training slice faster or slower by a factor log-uniform in [1/(1+S), 1+S]
    /// (augmentation); 0: off.
    #[serde(default)]
    #[arg(long, default_value_t = DEFAULTS.speed_jitter)]
    pub speed_jitter: f64,
    /// Add Gaussian position noise, σ uniform in [0, S] m per slice, headings derived again
    /// (augmentation); 0: off.
    #[serde(default)]
    #[arg(long, default_value_t = DEFAULTS.position_noise)]
    pub position_noise: f64,
    /// Base of the model's correction: the mean of the last K displacements (1: constant
    /// velocity; more for data whose positions jitter, e.g. 6 for L-CAS).
    #[serde(default = "tpose_core::features::default_base_window")]
    #[arg(long, default_value_t = DEFAULTS.base_window)]
    pub base_window: usize,
    /// Jitter gate on the base window: use its mean only for histories whose successive
    /// changes of displacement correlate below R (jitter anticorrelates them; e.g. -0.1).
    #[serde(default)]
    #[arg(long, allow_hyphen_values = true, value_name = "R")]
    pub base_gate: Option<f64>,
    /// Normalise (dx, dy, qz, qw) with the statistics of the training set turned every way:
    /// for --rotate, and for scenes whose main directions differ.
    #[serde(default)]
    #[arg(long)]
    pub isotropic_norm: bool,
    /// Rollout training: score the last N positions of every slice predicted from the model's
    /// own predictions, as the server rolls out (0: teacher forcing only, the paper's).
    #[serde(default)]
    #[arg(long, default_value_t = DEFAULTS.rollout_steps)]
    pub rollout_steps: usize,
    /// Weight of the rollout's mean distance (m) in the loss.
    #[serde(default)]
    #[arg(long, default_value_t = DEFAULTS.rollout_weight)]
    pub rollout_weight: f64,
    /// Validate, stop early on and export a moving average of the weights with this decay per
    /// batch (e.g. 0.99; 0: the weights as trained, the paper's).
    #[serde(default)]
    #[arg(long, default_value_t = DEFAULTS.weight_average)]
    pub weight_average: f64,
    /// Each training scene's (file's) share of an epoch ∝ its slice count to this power:
    /// 1 every slice once, 0 every scene alike.
    #[serde(default = "default_scene_balance")]
    #[arg(long, default_value_t = DEFAULTS.scene_balance)]
    pub scene_balance: f64,
    /// Slices per epoch, drawn by the scene balance (0: every slice once).
    #[serde(default)]
    #[arg(long, default_value_t = DEFAULTS.epoch_slices)]
    pub epoch_slices: usize,
}

/// The defaults of a training run, once: [`TrainConfig::default`] and the command line's.
pub const DEFAULTS: TrainConfig = TrainConfig {
    variant: Variant::Pose,
    position_mode: PositionMode::Relative,
    utc_offset_s: 0,
    layers: 3,
    hidden: 128,
    batch: 128,
    epochs: 20,
    lr: 0.001,
    epochs2: 10,
    lr2: 0.0006,
    lr_decay: 0.98,
    seq_len: 20,
    min_len: 8,
    weight_decay: 0.005,
    grad_clip: 10.0,
    stride: 1,
    seed: 0,
    patience: 6,
    val_obs: 8,
    val_pred: 12,
    val_windows: 3000,
    rotate: false,
    mirror: false,
    reverse: false,
    speed_jitter: 0.0,
    position_noise: 0.0,
    base_window: 1,
    base_gate: None,
    isotropic_norm: false,
    rollout_steps: 0,
    rollout_weight: 10.0,
    weight_average: 0.0,
    scene_balance: 1.0,
    epoch_slices: 0,
};

fn default_scene_balance() -> f64 {
    1.0
}

impl TrainConfig {
    /// Refuses a configuration that cannot train, naming the flag; `absolute_time`: whether
    /// the training data has wall-clock time stamps.
    pub fn validate(&self, absolute_time: bool) -> Result<()> {
        if self.min_len == 0 || self.min_len > self.seq_len || self.batch == 0 || self.layers == 0 {
            return Err(Error::InvalidArgument(
                "need 0 < min_len ≤ seq_len, batch > 0, layers > 0".into(),
            ));
        }
        if self.augment(0.0).moves_positions() && self.position_mode == PositionMode::Absolute {
            return Err(Error::InvalidArgument(
                "--rotate, --mirror and --speed-jitter move slices about their start, which absolute positions cannot follow"
                    .into(),
            ));
        }
        if !(1..=tpose_core::features::MAX_BASE_WINDOW).contains(&self.base_window) {
            return Err(Error::InvalidArgument(format!(
                "--base-window {} is outside 1-{}",
                self.base_window,
                tpose_core::features::MAX_BASE_WINDOW
            )));
        }
        if let Some(g) = self.base_gate
            && (self.base_window < 2 || !(-1.0..=1.0).contains(&g))
        {
            return Err(Error::InvalidArgument(format!(
                "--base-gate {g} needs --base-window above 1 (it is {}) and a correlation in [-1, 1]",
                self.base_window
            )));
        }
        for (flag, v, unit) in [
            ("--position-noise", self.position_noise, " m"),
            ("--speed-jitter", self.speed_jitter, ""),
            ("--scene-balance", self.scene_balance, ""),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::InvalidArgument(format!(
                    "{flag} {v} is outside [0, 1]{unit}"
                )));
            }
        }
        if !(0.0..1.0).contains(&self.weight_average) {
            return Err(Error::InvalidArgument(format!(
                "--weight-average {} is outside [0, 1)",
                self.weight_average
            )));
        }
        if self.rollout_steps > 0 && self.position_mode == PositionMode::Heading {
            return Err(Error::InvalidArgument(
                "rollout training needs relative or absolute positions, not heading".into(),
            ));
        }
        if self.variant == Variant::TPose && !absolute_time {
            return Err(Error::InvalidArgument(
                "variant tpose needs wall-clock time stamps (atc, or csv with unix times)".into(),
            ));
        }
        Ok(())
    }

    /// The augmentation of training slices this configuration asks for.
    /// `heading_min_step`: the loaders' standstill step at this data's Δt.
    pub fn augment(&self, heading_min_step: f64) -> Augment {
        Augment {
            rotate: self.rotate,
            mirror: self.mirror,
            reverse: self.reverse,
            speed_jitter: self.speed_jitter,
            position_noise: self.position_noise,
            heading_min_step,
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        DEFAULTS
    }
}
