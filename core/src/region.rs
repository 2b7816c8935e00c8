//! The probability regions of the sampled prediction, as a model carries and the server serves them (split-conformal): per speed class
//! of the person and per predicted step, the radii of the ellipses around the samples' mean that
//! held 39.3 % and 86.5 % of the true positions on a model's validation split.
//!
//! Why not a Gaussian: pooled over people, the errors are heavier-tailed than the predicted
//! Gaussians, so a covariance scaled to hold 86.5 % in its 2σ ellipse holds about 60 %, not
//! 39.3 %, in its 1σ one. Most of that is a mixture: for people standing still the samples
//! spread far wider than they move (2σ radius about 0.6 on validation), while for walkers the
//! errors are close to Gaussian (2σ radius 2.0-2.6). Radii per speed class fit both, and do not
//! depend on a scene's mix of standing and walking people.
//!
//! Histories the jitter gate smooths ([`crate::features::base`]) get classes of their own: the
//! mean of the base window averages the samples' noise too, so their spread grows more slowly
//! than their error (on the eth fold's validation split, smoothed walkers' 1σ radius is about
//! 1.25 against 0.41-0.90 for the others).

use nalgebra::{Matrix2, Vector2};

use crate::error::{Error, Result};
use crate::pose::Pose;

/// Share of a calibrated 2-D Gaussian inside its 1σ ellipse: 1 − e^(−1/2).
pub const GAUSSIAN2_1SIGMA: f64 = 0.393_469_340_287_366_6;
/// Share inside the 2σ ellipse: 1 − e^(−2).
pub const GAUSSIAN2_2SIGMA: f64 = 0.864_664_716_763_387_3;

/// Upper edges (m/s) of the speed classes: standing (under the 0.2 m/s standstill speed), slow,
/// walking, fast (the last class has no edge).
pub const SPEED_EDGES: [f64; 3] = [0.2, 0.8, 1.3];

/// A class with fewer validation windows than this takes the radii of all windows.
pub const MIN_CLASS_WINDOWS: usize = 100;

/// Upper edges (m/s) of the classes of smoothed histories: standing, moving. Fewer, because the
/// validation splits have few such windows.
pub const SMOOTHED_SPEED_EDGES: [f64; 1] = [0.2];

/// Smoothed histories get classes of their own only with at least this many validation windows
/// (a class of them with fewer takes the radii of all smoothed windows).
pub const MIN_SMOOTHED_WINDOWS: usize = 50;

/// Radii, in Mahalanobis units of a step's covariance, of its 1σ region (meant to hold 39.3 % of
/// true positions) and its 2σ region (86.5 %).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionRadii {
    pub inner: f64,
    pub outer: f64,
}

impl RegionRadii {
    /// The ellipses of a calibrated Gaussian: 1σ and 2σ.
    pub const GAUSSIAN: RegionRadii = RegionRadii {
        inner: 1.0,
        outer: 2.0,
    };
}

/// The radii of one speed class, per predicted step.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RegionClass {
    /// Speeds below this (m/s) belong here; `None`: every speed above the previous class's.
    pub max_speed: Option<f64>,
    /// Validation windows of the class (below [`MIN_CLASS_WINDOWS`] it holds the pooled radii).
    pub windows: usize,
    pub inner: Vec<f64>,
    pub outer: Vec<f64>,
}

/// The fitted radii of every class and validated step; stored in the model's metadata.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RegionCalibration {
    /// Sampled trajectories per window when fitted (the samples' covariance is noisier with
    /// fewer, so the radii hold for this many).
    pub samples: usize,
    /// Validation windows fitted on.
    pub windows: usize,
    /// By increasing speed; the last has no upper edge.
    pub classes: Vec<RegionClass>,
    /// The classes of histories the jitter gate smooths, by increasing speed; empty: those
    /// histories take `classes` (models without a gate, or too few smoothed windows).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub smoothed: Vec<RegionClass>,
}

/// The squared Mahalanobis distance `eᵀ Σ⁻¹ e` of an error `e` under a position covariance
/// `Σ`: what a region's radius is measured in. A singular `Σ` puts every error but zero
/// infinitely far (the one definition, used offline by the metrics and live by the server).
pub fn mahalanobis2(cov: Matrix2<f64>, e: Vector2<f64>) -> f64 {
    match cov.try_inverse() {
        Some(inv) if cov.determinant() > 0.0 => (e.transpose() * inv * e)[(0, 0)],
        _ if e.norm() == 0.0 => 0.0,
        _ => f64::INFINITY,
    }
}

/// The speed class of a person last seen at `speed` under a model without fitted regions: by
/// [`SPEED_EDGES`].
pub fn speed_class(speed: f64) -> u8 {
    SPEED_EDGES.iter().take_while(|&&e| speed >= e).count() as u8
}

/// Whether an error at squared Mahalanobis distance `d2` lies inside the region of `radius`.
pub fn inside(d2: f64, radius: f64) -> bool {
    d2 <= radius * radius
}

/// The speed (m/s) a history ends with: its last displacement over its last time step.
pub fn last_speed(history: &[Pose]) -> f64 {
    match history {
        [.., a, b] if b.t > a.t => b.distance(a) / (b.t - a.t),
        _ => 0.0,
    }
}

impl RegionCalibration {
    /// The radii of predicted step `step` (0-based) of a person last seen moving at `speed`,
    /// whose history the jitter gate smoothed or not; steps past the validated horizon keep the
    /// last one's.
    pub fn radii(&self, step: usize, speed: f64, smoothed: bool) -> RegionRadii {
        let classes = if smoothed && !self.smoothed.is_empty() {
            &self.smoothed
        } else {
            &self.classes
        };
        let class = classes
            .iter()
            .find(|c| c.max_speed.is_none_or(|m| speed < m))
            .or(classes.last());
        let at = |v: &[f64]| v.get(step).or(v.last()).copied();
        match class.map(|c| (at(&c.inner), at(&c.outer))) {
            Some((Some(inner), Some(outer))) => RegionRadii { inner, outer },
            _ => RegionRadii::GAUSSIAN,
        }
    }

    /// The index of the class [`RegionCalibration::radii`] picks: the unsmoothed classes
    /// first, then the smoothed ones (the scope of online calibration, [`crate::online`]).
    pub fn class_index(&self, speed: f64, smoothed: bool) -> u8 {
        let (classes, offset) = if smoothed && !self.smoothed.is_empty() {
            (&self.smoothed, self.classes.len())
        } else {
            (&self.classes, 0)
        };
        let i = classes
            .iter()
            .position(|c| c.max_speed.is_none_or(|m| speed < m))
            .unwrap_or(classes.len().saturating_sub(1));
        (offset + i).min(u8::MAX as usize) as u8
    }

    /// Checks a calibration read from a file.
    pub fn validate(&self) -> Result<()> {
        let ok = |v: &[f64]| !v.is_empty() && v.iter().all(|r| r.is_finite() && *r >= 0.0);
        let set_ok = |classes: &[RegionClass]| {
            !classes.is_empty()
                && classes.last().is_some_and(|c| c.max_speed.is_none())
                && classes.iter().all(|c| {
                    c.inner.len() == c.outer.len()
                        && ok(&c.inner)
                        && ok(&c.outer)
                        && c.max_speed.is_none_or(|m| m.is_finite())
                })
        };
        if !set_ok(&self.classes) || !(self.smoothed.is_empty() || set_ok(&self.smoothed)) {
            return Err(Error::InvalidArgument(
                "region radii must be one finite, non-negative pair per step in every speed \
                 class, the last class without an upper speed"
                    .into(),
            ));
        }
        Ok(())
    }
}
