//! The configuration of a training run ([`TrainConfig`]) and the checks it must pass.

use super::Augment;
use tpose_core::error::{Error, Result};
use tpose_core::features::{PositionMode, Variant};

/// Everything that decides a training run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainConfig {
    pub variant: Variant,
    pub position_mode: PositionMode,
    pub utc_offset_s: i32,
    pub layers: usize,
    pub hidden: usize,
    pub batch: usize,
    /// Phase 1: fixed length `seq_len`, this many epochs at `lr`.
    pub epochs: usize,
    pub lr: f64,
    /// Phase 2: lengths drawn from [min_len, seq_len], this many epochs at `lr2`.
    pub epochs2: usize,
    pub lr2: f64,
    pub lr_decay: f64,
    pub seq_len: usize,
    pub min_len: usize,
    pub weight_decay: f64,
    pub grad_clip: f64,
    /// Start of consecutive training slices, in steps (1: every slice).
    pub stride: usize,
    pub seed: u64,
    /// Epochs without a better validation ADE before stopping.
    pub patience: usize,
    /// Validation windows.
    pub val_obs: usize,
    pub val_pred: usize,
    /// At most this many validation windows (evenly spaced) per epoch; 0: all.
    pub val_windows: usize,
    /// Rotate each training slice by a random angle about its first pose (augmentation, not in
    /// the paper): scenes differ in their main directions, and people walk alike in all of them.
    #[serde(default)]
    pub rotate: bool,
    /// Mirror each training slice with probability ½ ([`Augment`]).
    #[serde(default)]
    pub mirror: bool,
    /// Run each training slice backwards in time with probability ½ ([`Augment`]).
    #[serde(default)]
    pub reverse: bool,
    /// Walk each training slice faster or slower, by a factor log-uniform in
    /// [1 / (1 + s), 1 + s] ([`Augment`]); 0: off.
    #[serde(default)]
    pub speed_jitter: f64,
    /// Add position noise of σ uniform in [0, s] m per slice, headings derived again
    /// ([`Augment`]); 0: off.
    #[serde(default)]
    pub position_noise: f64,
    /// The base of the model's correction: the mean of the last this many displacements
    /// ([`tpose_core::features::FeatureSpec::base_displacement`]); 1 (constant velocity) unless the
    /// data jitter.
    #[serde(default = "tpose_core::features::default_base_window")]
    pub base_window: usize,
    /// The jitter gate on the base window ([`tpose_core::features::base`]): the mean only for
    /// histories whose changes of displacement correlate below this. None: always the mean.
    #[serde(default)]
    pub base_gate: Option<f64>,
    /// Normalise with the statistics of the training set turned every way
    /// ([`tpose_core::features::FeatureSpec::isotropic`]): for `rotate`, and for scenes whose main
    /// directions differ.
    #[serde(default)]
    pub isotropic_norm: bool,
    /// Rollout training (not in the paper; `rollout_loss`): the last this many positions of
    /// every slice predicted by feeding the model its own predictions, their mean distance to
    /// the truth added to the loss with weight `rollout_weight`. 0: teacher forcing only.
    #[serde(default)]
    pub rollout_steps: usize,
    #[serde(default)]
    pub rollout_weight: f64,
    /// Validate, stop early on and export an exponential moving average of the weights with
    /// this decay per batch ([`super::WeightAverage`]); 0: the weights as trained.
    #[serde(default)]
    pub weight_average: f64,
    /// Each training scene's share of an epoch ∝ its slice count to this power
    /// ([`super::SceneBalance`]); 1: every slice once.
    #[serde(default = "default_scene_balance")]
    pub scene_balance: f64,
    /// Slices an epoch visits, drawn by the scene balance (0: every slice once).
    #[serde(default)]
    pub epoch_slices: usize,
}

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
        TrainConfig {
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
            rollout_weight: 0.0,
            weight_average: 0.0,
            scene_balance: 1.0,
            epoch_slices: 0,
        }
    }
}
