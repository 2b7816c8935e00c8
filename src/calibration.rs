//! Calibrated probability regions of the sampled prediction (split-conformal): per predicted
//! step, the radii of the ellipses around the samples' mean that held 39.3 % and 86.5 % of the
//! true positions on a model's validation split.
//!
//! Why not a Gaussian: people's position errors are heavier-tailed than any one Gaussian per
//! window (most steps are near-straight, a few turn), so a covariance scaled to hold 86.5 % in
//! its 2σ ellipse holds about 60 %, not 39.3 %, in its 1σ one. The samples' covariance keeps the
//! shape of the regions; these radii say how far out each probability level lies.

use crate::error::{Error, Result};
use crate::metrics::{GAUSSIAN2_1SIGMA, GAUSSIAN2_2SIGMA};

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

/// The fitted radii of every validated step; stored in the model's metadata.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RegionCalibration {
    /// Sampled trajectories per window when fitted (the samples' covariance is noisier with
    /// fewer, so the radii hold for this many).
    pub samples: usize,
    /// Validation windows fitted on.
    pub windows: usize,
    /// Per predicted step, the 1σ region's radius.
    pub inner: Vec<f64>,
    /// Per predicted step, the 2σ region's radius.
    pub outer: Vec<f64>,
}

impl RegionCalibration {
    /// Fits the radii from the squared Mahalanobis distances of the true positions,
    /// `d2[step][window]`. Each radius is the conformal quantile (the ⌈(n + 1)·p⌉-th smallest
    /// distance), which holds at least the share p of new windows from the same distribution.
    pub fn fit(d2: &[Vec<f64>], samples: usize) -> Result<RegionCalibration> {
        let windows = d2.first().map_or(0, Vec::len);
        if windows == 0 || d2.iter().any(|s| s.len() != windows) {
            return Err(Error::InvalidArgument(
                "no validation windows to fit the probability regions on".into(),
            ));
        }
        let (mut inner, mut outer) = (Vec::new(), Vec::new());
        for (h, step) in d2.iter().enumerate() {
            let mut sorted = step.clone();
            sorted.sort_by(f64::total_cmp);
            let at = |p: f64| {
                let k = ((windows as f64 + 1.0) * p).ceil() as usize;
                sorted[k.clamp(1, windows) - 1].max(0.0).sqrt()
            };
            let (r1, r2) = (at(GAUSSIAN2_1SIGMA), at(GAUSSIAN2_2SIGMA));
            if !(r1.is_finite() && r2.is_finite()) {
                return Err(Error::InvalidArgument(format!(
                    "step {}: the samples have no spread in too many validation windows",
                    h + 1
                )));
            }
            inner.push(r1);
            outer.push(r2);
        }
        Ok(RegionCalibration {
            samples,
            windows,
            inner,
            outer,
        })
    }

    /// The radii of predicted step `step` (0-based); steps past the validated horizon keep the
    /// last one's.
    pub fn radii(&self, step: usize) -> RegionRadii {
        let at = |v: &[f64]| v.get(step).or(v.last()).copied();
        match (at(&self.inner), at(&self.outer)) {
            (Some(inner), Some(outer)) => RegionRadii { inner, outer },
            _ => RegionRadii::GAUSSIAN,
        }
    }

    /// Checks a calibration read from a file.
    pub fn validate(&self) -> Result<()> {
        let ok = |v: &[f64]| !v.is_empty() && v.iter().all(|r| r.is_finite() && *r >= 0.0);
        if self.inner.len() != self.outer.len() || !ok(&self.inner) || !ok(&self.outer) {
            return Err(Error::InvalidArgument(
                "region radii must be one finite, non-negative pair per step".into(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radii_are_the_conformal_quantiles() {
        // 99 windows with d² = 1, 2, …, 99: the 39.3 % quantile is the ⌈100·0.393⌉ = 40th.
        let step: Vec<f64> = (1..=99).map(f64::from).collect();
        let c = RegionCalibration::fit(&[step.clone(), step], 20).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.windows, 99);
        assert!((c.inner[0] - 40f64.sqrt()).abs() < 1e-12);
        assert!((c.outer[1] - 87f64.sqrt()).abs() < 1e-12);
        // Past the fitted horizon the last step's radii hold.
        assert_eq!(c.radii(5), c.radii(1));
        assert!(c.validate().is_ok());
    }

    #[test]
    fn a_calibrated_gaussian_gets_gaussian_radii() {
        // d² of a 2-D standard normal is exponential with mean 2: quantiles −2 ln(1 − p).
        let n = 20_000;
        let d2: Vec<f64> = (0..n)
            .map(|i| -2.0 * (1.0 - (i as f64 + 0.5) / n as f64).ln())
            .collect();
        let r = RegionCalibration::fit(&[d2], 20)
            .unwrap_or_else(|e| panic!("{e}"))
            .radii(0);
        assert!(
            (r.inner - 1.0).abs() < 0.01 && (r.outer - 2.0).abs() < 0.01,
            "{r:?}"
        );
    }

    #[test]
    fn no_windows_or_ragged_steps_are_refused() {
        assert!(RegionCalibration::fit(&[], 20).is_err());
        assert!(RegionCalibration::fit(&[vec![1.0], vec![]], 20).is_err());
        let bad = RegionCalibration {
            samples: 20,
            windows: 1,
            inner: vec![1.0, f64::NAN],
            outer: vec![2.0, 2.0],
        };
        assert!(bad.validate().is_err());
    }
}
