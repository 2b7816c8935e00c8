//! The one definition of the model's input features and of its per-step target, used by the
//! trainer and by the server alike so that training and serving cannot drift apart.
//!
//! Feature spec version 1, per observed pose o_t (version 2 adds only the base window below,
//! version 3, `FEATURE_SPEC_VERSION`, its jitter gate):
//! - position: `absolute` (x, y in the world frame: the paper; the model learns one site),
//!   `relative` (x_t − x_{t−1}, y_t − y_{t−1}: what transfers between scenes) or `heading` (that
//!   displacement in the body frame of o_{t−1}, forward and left, so that a scene's main walking
//!   directions are not part of the input: not in the paper, chosen by cross-scene validation);
//! - `pose` and `tpose` add the yaw as a quaternion's z and w: (sin(yaw/2), cos(yaw/2)); in
//!   `heading` mode the yaw relative to o_{t−1}'s (the turn), which is what stays rotation-free;
//! - `tpose` adds the time context of encoding `day-hours/1`: t_day = local day of week
//!   (Monday 0 … Sunday 6) and t_hms = local hours since midnight (0 ≤ t_hms < 24), the paper's
//!   calendar day and hour-minute-second, in the site's time zone (`utc_offset_s`);
//! - each dimension normalised to N(0, 1) with statistics of the training data, which travel
//!   with the model.
//!
//! The target of step t is o_{t+1} relative to what constant velocity predicts from o_{t−1}, o_t:
//! (Δx, Δy) = (x_{t+1} − x_t) − (x_t − x_{t−1}) in metres (version 2 with base window K: minus
//! the mean of the last K displacements, (x_t − x_{t−K}) / K, for data whose positions
//! jitter; version 3 with a jitter gate: that mean only for histories that look jittery,
//! [`base`]), and the quaternion (qz, qw) of the turn from o_t's yaw to o_{t+1}'s (so that (0, 1) is constant heading); in `heading` mode
//! (Δx, Δy) are in o_t's body frame ([`FeatureSpec::output_frame`]). The model predicts a Gaussian
//! of that correction in every position mode, so the predicted spread is in metres whatever the
//! input, and a model that outputs zero is constant velocity. (The paper regresses the next position itself; measured here, that one-step fit was
//! three times worse than constant velocity after the epochs this machine affords: see the model
//! cards.) Every prediction therefore needs two observed poses.

pub mod base;
pub mod normalise;
mod variant;

pub use variant::{PositionMode, Variant};

use crate::error::{Error, Result};
use crate::pose::{Pose, wrap_angle, yaw_to_quat};

/// Version of this feature definition; stored in every model and checked on load.
pub const FEATURE_SPEC_VERSION: u32 = 3;
/// Name of the time-context encoding of version 1.
pub const TIME_ENCODING: &str = "day-hours/1";

/// Everything needed to turn poses into model inputs; serialised into the model's metadata.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FeatureSpec {
    pub version: u32,
    pub variant: Variant,
    pub position_mode: PositionMode,
    pub time_encoding: String,
    /// The site's local time minus UTC, in seconds (ATC, Osaka: 32400).
    pub utc_offset_s: i32,
    /// Normalisation: feature = (raw − mean) / std, per dimension.
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// Displacements averaged into the base the model's correction is added to
    /// ([`FeatureSpec::base_displacement`]): 1, constant velocity (version 1); K > 1 (version 2),
    /// the mean of the last K, for data whose positions jitter.
    #[serde(default = "default_base_window")]
    pub base_window: usize,
    /// The jitter gate (version 3, [`base`]): the base window is used only for histories whose
    /// changes of displacement correlate below this (noise); others keep the last displacement.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_gate: Option<f64>,
}

/// The base window of version 1 files, which do not name one (also the trainer's default).
pub fn default_base_window() -> usize {
    1
}

/// The longest base window: it must fit in the observed steps of a benchmark window (8 poses).
pub const MAX_BASE_WINDOW: usize = 7;

impl FeatureSpec {
    /// A spec with identity normalisation; call [`FeatureSpec::fit`] on training tracks.
    pub fn new(variant: Variant, position_mode: PositionMode, utc_offset_s: i32) -> Self {
        let dim = dim_of(variant);
        FeatureSpec {
            version: 1,
            variant,
            position_mode,
            time_encoding: TIME_ENCODING.into(),
            utc_offset_s,
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
            base_window: 1,
            base_gate: None,
        }
    }

    /// The same spec with the mean of the last `k` displacements as the base of the correction
    /// (version 2 when `k` > 1, so that a server that does not know the field refuses the file).
    pub fn with_base_window(mut self, k: usize) -> Self {
        self.base_window = k;
        self.version = self.required_version();
        self
    }

    /// The same spec with a jitter gate on its base window ([`base`]; version 3, so that a
    /// server that does not know the gate refuses the file).
    pub fn with_base_gate(mut self, gate: Option<f64>) -> Self {
        self.base_gate = gate;
        self.version = self.required_version();
        self
    }

    /// The oldest version that describes this spec.
    fn required_version(&self) -> u32 {
        match (self.base_window, self.base_gate) {
            (_, Some(_)) => 3,
            (k, None) if k > 1 => 2,
            _ => 1,
        }
    }

    /// Length of one feature vector.
    pub fn dim(&self) -> usize {
        dim_of(self.variant)
    }

    /// Names of the feature dimensions, in order.
    pub fn names(&self) -> Vec<&'static str> {
        let pos = match self.position_mode {
            PositionMode::Absolute => ["x", "y"],
            PositionMode::Relative => ["dx", "dy"],
            PositionMode::Heading => ["forward", "left"],
        };
        let mut n = pos.to_vec();
        if self.variant != Variant::TwoD {
            match self.position_mode {
                PositionMode::Heading => n.extend(["turn_qz", "turn_qw"]),
                _ => n.extend(["qz", "qw"]),
            }
        }
        if self.variant == Variant::TPose {
            n.extend(["t_day", "t_hms"]);
        }
        n
    }

    /// Poses one feature vector reads, ending with the pose it describes: 1 (absolute),
    /// 2 (relative: a displacement) or 3 (heading: a displacement in the previous one's frame).
    pub fn context(&self) -> usize {
        match self.position_mode {
            PositionMode::Absolute => 1,
            PositionMode::Relative => 2,
            PositionMode::Heading => 3,
        }
    }

    /// Poses needed before the first prediction: a feature vector, and a displacement for the
    /// constant-velocity base the target is relative to; without a jitter gate, all of the base
    /// window's displacements. With a gate, short histories take the last displacement (the
    /// gate needs 4 poses to judge) or the mean of as many as they have, so a track is predicted
    /// from its second pose on, in training as in serving.
    pub fn min_history(&self) -> usize {
        let window = if self.base_gate.is_some() {
            1
        } else {
            self.base_window
        };
        self.context().max(window + 1).max(2)
    }

    /// Unnormalised features of the last pose of `ctx` (oldest first); `None` when `ctx` holds
    /// fewer than [`FeatureSpec::context`] poses.
    pub fn raw(&self, ctx: &[Pose]) -> Option<Vec<f64>> {
        self.raw_array(ctx).map(|(f, n)| f[..n].to_vec())
    }

    /// [`FeatureSpec::raw`] in a fixed array and its length: the serving path encodes every
    /// rollout row at every step, and this allocates nothing.
    fn raw_array(&self, ctx: &[Pose]) -> Option<([f64; MAX_DIM], usize)> {
        let n = self.context();
        let ctx = ctx.get(ctx.len().checked_sub(n)?..)?;
        let cur = ctx.last()?;
        let mut f = [0.0; MAX_DIM];
        let mut yaw = cur.yaw;
        [f[0], f[1]] = match self.position_mode {
            PositionMode::Absolute => [cur.x, cur.y],
            PositionMode::Relative => [cur.x - ctx[0].x, cur.y - ctx[0].y],
            PositionMode::Heading => {
                let (before, prev) = (&ctx[0], &ctx[1]);
                yaw = wrap_angle(cur.yaw - motion_frame(prev, cur));
                to_frame(motion_frame(before, prev), cur.x - prev.x, cur.y - prev.y)
            }
        };
        if self.variant != Variant::TwoD {
            (f[2], f[3]) = yaw_to_quat(yaw);
        }
        if self.variant == Variant::TPose {
            (f[4], f[5]) = time_context(cur.t, self.utc_offset_s);
        }
        Some((f, self.dim()))
    }

    /// Normalised features of the last pose of `ctx` written into `out` (length `dim()`), as f32
    /// for the model. Returns `false` (and leaves `out` alone) when `ctx` is too short.
    pub fn encode_into(&self, ctx: &[Pose], out: &mut [f32]) -> bool {
        let Some((raw, n)) = self.raw_array(ctx) else {
            return false;
        };
        for (((o, r), m), s) in out.iter_mut().zip(&raw[..n]).zip(&self.mean).zip(&self.std) {
            *o = ((r - m) / s) as f32;
        }
        true
    }

    /// Normalised feature vectors of a whole history: one per pose from `min_history() − 1` on
    /// (the model is fed from there, in training and serving alike).
    pub fn encode_history(&self, poses: &[Pose]) -> Vec<Vec<f32>> {
        (self.min_history() - 1..poses.len())
            .map(|i| {
                let mut v = vec![0.0; self.dim()];
                self.encode_into(&poses[..=i], &mut v);
                v
            })
            .collect()
    }

    /// The angle of the frame the model's (Δx, Δy) of the step after `cur` is in: the world's (0)
    /// or, in `heading` mode, the direction of the last displacement `prev` → `cur`
    /// ([`motion_frame`]). A prediction is rotated by it into the world.
    pub fn output_frame(&self, prev: &Pose, cur: &Pose) -> f64 {
        match self.position_mode {
            PositionMode::Heading => motion_frame(prev, cur),
            PositionMode::Absolute | PositionMode::Relative => 0.0,
        }
    }

    /// The training target of the step from the last pose `cur` of `ctx` (oldest first, at least
    /// two poses) to `next`: the next displacement against the base
    /// ([`FeatureSpec::base_displacement`]) in the [`FeatureSpec::output_frame`] of `cur`, and the
    /// quaternion of the turn to the next yaw: (Δx, Δy, qz, qw).
    pub fn target(&self, ctx: &[Pose], next: &Pose) -> [f64; 4] {
        let [.., prev, cur] = ctx else {
            return [0.0, 0.0, 0.0, 1.0];
        };
        let (qz, qw) = yaw_to_quat(wrap_angle(next.yaw - cur.yaw));
        let (bx, by) = self.observed_base(ctx);
        let [dx, dy] = to_frame(
            self.output_frame(prev, cur),
            next.x - cur.x - bx,
            next.y - cur.y - by,
        );
        [dx, dy, qz, qw]
    }

    /// Checks a spec read from a model file.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidArgument(m));
        if !(1..=FEATURE_SPEC_VERSION).contains(&self.version) {
            return bad(format!(
                "feature spec version {} is not one of the supported 1-{FEATURE_SPEC_VERSION}",
                self.version
            ));
        }
        if !(1..=MAX_BASE_WINDOW).contains(&self.base_window)
            || (self.version == 1 && self.base_window != 1)
        {
            return bad(format!(
                "feature spec version {} with base window {} (version 1: 1; versions 2 and 3: 1-{MAX_BASE_WINDOW})",
                self.version, self.base_window
            ));
        }
        match self.base_gate {
            Some(g) if self.version < 3 || self.base_window < 2 || !(-1.0..=1.0).contains(&g) => {
                return bad(format!(
                    "jitter gate {g} needs feature spec version 3 (this is {}), a base window above 1 \
                     (this is {}) and a correlation in [-1, 1]",
                    self.version, self.base_window
                ));
            }
            _ => {}
        }
        if self.variant == Variant::TPose && self.time_encoding != TIME_ENCODING {
            return bad(format!("unknown time encoding `{}`", self.time_encoding));
        }
        if self.mean.len() != self.dim() || self.std.len() != self.dim() {
            return bad(format!(
                "normalisation has {} means and {} stds for {} features",
                self.mean.len(),
                self.std.len(),
                self.dim()
            ));
        }
        if !self.mean.iter().all(|m| m.is_finite())
            || !self.std.iter().all(|s| s.is_finite() && *s > 0.0)
        {
            return bad("normalisation statistics must be finite, stds > 0".into());
        }
        Ok(())
    }
}

/// Displacements shorter than this (m) have no direction of their own: a standing person's frame
/// is their yaw (which the data derives from motion where the files have none, so it is the
/// direction they last walked in).
pub const HEADING_MIN_STEP_M: f64 = 0.05;

/// The direction of motion from `prev` to `cur`, or `cur`'s yaw when it moved less than
/// [`HEADING_MIN_STEP_M`].
pub fn motion_frame(prev: &Pose, cur: &Pose) -> f64 {
    let (dx, dy) = (cur.x - prev.x, cur.y - prev.y);
    if dx.hypot(dy) >= HEADING_MIN_STEP_M {
        dy.atan2(dx)
    } else {
        cur.yaw
    }
}

/// World vector (x, y) in the frame turned by `angle`.
fn to_frame(angle: f64, x: f64, y: f64) -> [f64; 2] {
    let (s, c) = angle.sin_cos();
    [c * x + s * y, -s * x + c * y]
}

/// The longest feature vector (`tpose`).
const MAX_DIM: usize = 6;

fn dim_of(variant: Variant) -> usize {
    match variant {
        Variant::TwoD => 2,
        Variant::Pose => 4,
        Variant::TPose => 6,
    }
}

/// Local day of week (Monday 0 … Sunday 6) and hours since local midnight of unix time `t`.
pub fn time_context(t: f64, utc_offset_s: i32) -> (f64, f64) {
    let local = t + f64::from(utc_offset_s);
    let days = (local / 86_400.0).floor();
    let hours = (local - days * 86_400.0) / 3600.0;
    // 1970-01-01 was a Thursday (day 3 when Monday is 0).
    let day = (days + 3.0).rem_euclid(7.0);
    (day, hours)
}

#[cfg(test)]
mod tests;
