//! Fitting the probability regions ([`crate::region`]) on a model's validation split: per speed
//! class and predicted step, the conformal quantiles of the true positions' Mahalanobis distances.

use crate::error::{Error, Result};
use crate::region::{GAUSSIAN2_1SIGMA, GAUSSIAN2_2SIGMA};
use crate::region::{
    MIN_CLASS_WINDOWS, MIN_SMOOTHED_WINDOWS, RegionCalibration, RegionClass, SMOOTHED_SPEED_EDGES,
    SPEED_EDGES,
};

/// Per step, the conformal quantiles of the squared distances of `windows` (indices into each
/// step's row): the ⌈(n + 1)·p⌉-th smallest, which holds at least the share p of new windows from
/// the same distribution.
fn quantiles(d2: &[Vec<f64>], windows: &[usize]) -> Result<(Vec<f64>, Vec<f64>)> {
    let n = windows.len();
    let (mut inner, mut outer) = (Vec::new(), Vec::new());
    for (h, step) in d2.iter().enumerate() {
        let mut sorted: Vec<f64> = windows.iter().map(|&w| step[w]).collect();
        sorted.sort_by(f64::total_cmp);
        let at = |p: f64| {
            let k = ((n as f64 + 1.0) * p).ceil() as usize;
            sorted[k.clamp(1, n) - 1].max(0.0).sqrt()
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
    Ok((inner, outer))
}

/// The classes of `windows` split at `edges` (the last class without an upper edge); a class
/// with fewer than `min` windows takes the radii of all of `windows`.
fn speed_classes(
    d2: &[Vec<f64>],
    speeds: &[f64],
    windows: &[usize],
    edges: &[f64],
    min: usize,
) -> Result<Vec<RegionClass>> {
    let pooled = quantiles(d2, windows)?;
    let mut classes = Vec::new();
    let mut lo = f64::NEG_INFINITY;
    for max_speed in edges.iter().copied().map(Some).chain([None]) {
        let hi = max_speed.unwrap_or(f64::INFINITY);
        let mine: Vec<usize> = windows
            .iter()
            .copied()
            .filter(|&w| speeds[w] >= lo && speeds[w] < hi)
            .collect();
        let (inner, outer) = if mine.len() >= min {
            quantiles(d2, &mine)?
        } else {
            pooled.clone()
        };
        classes.push(RegionClass {
            max_speed,
            windows: mine.len(),
            inner,
            outer,
        });
        lo = hi;
    }
    Ok(classes)
}

impl RegionCalibration {
    /// Fits the radii from the squared Mahalanobis distances of the true positions,
    /// `d2[step][window]`, each window's [`crate::region::last_speed`] and whether the jitter gate smoothed it.
    pub fn fit(
        d2: &[Vec<f64>],
        speeds: &[f64],
        smoothed: &[bool],
        samples: usize,
    ) -> Result<RegionCalibration> {
        let windows = speeds.len();
        if windows == 0
            || d2.is_empty()
            || d2.iter().any(|s| s.len() != windows)
            || smoothed.len() != windows
        {
            return Err(Error::InvalidArgument(
                "no validation windows (or not one speed and gate decision per window) to fit \
                 the regions on"
                    .into(),
            ));
        }
        let (plain, smooth): (Vec<usize>, Vec<usize>) = (0..windows).partition(|&w| !smoothed[w]);
        // Too few smoothed windows for classes of their own: they join the others.
        let (plain, smooth) = if smooth.len() >= MIN_SMOOTHED_WINDOWS && !plain.is_empty() {
            (plain, smooth)
        } else {
            ((0..windows).collect(), Vec::new())
        };
        let classes = speed_classes(d2, speeds, &plain, &SPEED_EDGES, MIN_CLASS_WINDOWS)?;
        let smoothed = if smooth.is_empty() {
            Vec::new()
        } else {
            speed_classes(
                d2,
                speeds,
                &smooth,
                &SMOOTHED_SPEED_EDGES,
                MIN_SMOOTHED_WINDOWS,
            )?
        };
        Ok(RegionCalibration {
            samples,
            windows,
            classes,
            smoothed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use crate::region::last_speed;

    #[test]
    fn radii_are_the_conformal_quantiles_of_each_speed_class() {
        // 120 standing windows with d² = 0.01·(1..=120) and 120 walking ones with d² = 1..=120:
        // the 39.3 % quantile is the ⌈121·0.393⌉ = 48th of each class, the 86.5 % one the 105th.
        let mut d2 = Vec::new();
        let mut speeds = Vec::new();
        for i in 1..=120 {
            d2.push(0.01 * f64::from(i));
            speeds.push(0.05);
            d2.push(f64::from(i));
            speeds.push(1.0);
        }
        let c = RegionCalibration::fit(&[d2.clone(), d2], &speeds, &[false; 240], 20).unwrap();
        assert_eq!(c.windows, 240);
        assert_eq!(c.classes.len(), 4);
        let standing = c.radii(0, 0.0, false);
        assert!(
            (standing.inner - 0.48f64.sqrt()).abs() < 1e-12,
            "{standing:?}"
        );
        let walking = c.radii(1, 1.0, false);
        assert!((walking.inner - 48f64.sqrt()).abs() < 1e-12);
        assert!((walking.outer - 105f64.sqrt()).abs() < 1e-12);
        // Slow and fast have no windows: they take the pooled radii; past the fitted horizon the
        // last step's hold.
        assert_eq!(c.classes[1].windows, 0);
        assert_eq!(c.radii(0, 0.5, false), c.radii(0, 3.0, false));
        assert_eq!(c.radii(7, 1.0, false), c.radii(1, 1.0, false));
        assert!(c.validate().is_ok());
    }

    #[test]
    fn smoothed_histories_get_classes_of_their_own() {
        // 200 plain walkers with d² = 1..=200 and 60 smoothed ones with d² = 10·(1..=60).
        let (mut d2, mut speeds, mut smoothed) = (Vec::new(), Vec::new(), Vec::new());
        for i in 1..=200 {
            d2.push(f64::from(i));
            speeds.push(1.0);
            smoothed.push(false);
        }
        for i in 1..=60 {
            d2.push(10.0 * f64::from(i));
            speeds.push(1.0);
            smoothed.push(true);
        }
        let c = RegionCalibration::fit(&[d2.clone()], &speeds, &smoothed, 20).unwrap();
        // The plain ones' 39.35 % quantile is their ⌈201·0.3935⌉ = 80th, the smoothed ones' the
        // ⌈61·0.3935⌉ = 25th.
        assert!((c.radii(0, 1.0, false).inner - 80f64.sqrt()).abs() < 1e-12);
        assert!((c.radii(0, 1.0, true).inner - 250f64.sqrt()).abs() < 1e-12);
        assert_eq!(c.smoothed.len(), SMOOTHED_SPEED_EDGES.len() + 1);
        assert!(c.validate().is_ok());
        // With fewer than MIN_SMOOTHED_WINDOWS smoothed windows they join the others.
        let few =
            RegionCalibration::fit(&[d2[..230].to_vec()], &speeds[..230], &smoothed[..230], 20)
                .unwrap();
        assert!(few.smoothed.is_empty());
        assert_eq!(few.radii(0, 1.0, true), few.radii(0, 1.0, false));
    }

    #[test]
    fn a_calibrated_gaussian_gets_gaussian_radii() {
        // d² of a 2-D standard normal is exponential with mean 2: quantiles −2 ln(1 − p).
        let n = 20_000;
        let d2: Vec<f64> = (0..n)
            .map(|i| -2.0 * (1.0 - (i as f64 + 0.5) / n as f64).ln())
            .collect();
        let r = RegionCalibration::fit(&[d2], &vec![1.0; n], &vec![false; n], 20)
            .unwrap()
            .radii(0, 1.0, false);
        assert!(
            (r.inner - 1.0).abs() < 0.01 && (r.outer - 2.0).abs() < 0.01,
            "{r:?}"
        );
    }

    #[test]
    fn bad_input_and_broken_files_are_refused() {
        assert!(RegionCalibration::fit(&[], &[], &[], 20).is_err());
        assert!(RegionCalibration::fit(&[vec![1.0], vec![]], &[1.0], &[false], 20).is_err());
        assert!(RegionCalibration::fit(&[vec![1.0]], &[1.0], &[], 20).is_err());
        let class = |max_speed, inner: Vec<f64>| RegionClass {
            max_speed,
            windows: 1,
            outer: vec![2.0; inner.len()],
            inner,
        };
        let bad = |classes| RegionCalibration {
            samples: 20,
            windows: 1,
            classes,
            smoothed: Vec::new(),
        };
        assert!(
            bad(vec![class(None, vec![1.0, f64::NAN])])
                .validate()
                .is_err()
        );
        assert!(bad(vec![class(Some(0.2), vec![1.0])]).validate().is_err());
        assert!(bad(vec![]).validate().is_err());
        assert!(bad(vec![class(None, vec![1.0])]).validate().is_ok());
    }

    #[test]
    fn the_last_speed_of_a_history() {
        let h = [Pose::new(0.0, 0.0, 0.0, 0.0), Pose::new(0.4, 0.3, 0.4, 0.0)];
        assert!((last_speed(&h) - 1.25).abs() < 1e-12);
        assert_eq!(last_speed(&h[..1]), 0.0);
    }
}
