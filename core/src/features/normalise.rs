//! The normalisation of the features: per-dimension statistics fitted on training tracks only
//! (and their rotation-invariant form for training on randomly turned slices), which travel with
//! the model.

use super::{FeatureSpec, PositionMode, Variant};
use crate::track::Track;

impl FeatureSpec {
    /// Fits the normalisation to every pose of the training tracks (never validation or test).
    /// A dimension that never varies (one day of data: t_day) keeps std 1.
    pub fn fit(mut self, tracks: &[Track]) -> Self {
        let dim = self.dim();
        let (mut n, mut sum, mut sq) = (0usize, vec![0.0; dim], vec![0.0; dim]);
        for tr in tracks {
            for end in 1..=tr.poses.len() {
                if let Some((raw, _)) = self.raw_array(&tr.poses[..end]) {
                    n += 1;
                    for d in 0..dim {
                        sum[d] += raw[d];
                        sq[d] += raw[d] * raw[d];
                    }
                }
            }
        }
        if n > 0 {
            let nf = n as f64;
            self.mean = sum.iter().map(|s| s / nf).collect();
            self.std = sq
                .iter()
                .zip(&self.mean)
                .map(|(q, m)| {
                    let var = (q / nf - m * m).max(0.0);
                    if var.sqrt() > 1e-6 { var.sqrt() } else { 1.0 }
                })
                .collect();
        }
        self
    }

    /// The statistics of the same training set turned by uniformly random angles (what
    /// `--rotate` trains on): in relative mode (dx, dy) get mean 0 and their pooled root mean
    /// square as std, and the yaw quaternion (qz, qw) the moments of a uniform yaw. Other modes
    /// and dimensions are left as fitted.
    pub fn isotropic(mut self) -> Self {
        if self.position_mode != PositionMode::Relative {
            return self;
        }
        let second = |d: usize| self.std[d].powi(2) + self.mean[d].powi(2);
        let rms = (0.5 * (second(0) + second(1))).sqrt();
        if rms > 1e-6 {
            self.mean[..2].copy_from_slice(&[0.0, 0.0]);
            self.std[..2].copy_from_slice(&[rms, rms]);
        }
        if self.variant != Variant::TwoD {
            // yaw ~ U(−π, π]: E[sin(yaw/2)] = 0, E[sin²] = 1/2; E[cos(yaw/2)] = 2/π.
            let pi = std::f64::consts::PI;
            self.mean[2..4].copy_from_slice(&[0.0, 2.0 / pi]);
            self.std[2..4].copy_from_slice(&[0.5f64.sqrt(), (0.5 - 4.0 / (pi * pi)).sqrt()]);
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;

    #[test]
    fn normalisation_comes_from_the_tracks_it_is_fitted_on() {
        let tr = Track {
            id: "a".into(),
            poses: (0..5)
                .map(|i| Pose::new(i as f64, 2.0 * i as f64, 7.0, 0.0))
                .collect(),
        };
        let spec = FeatureSpec::new(Variant::TwoD, PositionMode::Absolute, 0)
            .fit(std::slice::from_ref(&tr));
        assert!((spec.mean[0] - 4.0).abs() < 1e-12 && (spec.mean[1] - 7.0).abs() < 1e-12);
        assert!((spec.std[0] - 8f64.sqrt()).abs() < 1e-12);
        assert_eq!(spec.std[1], 1.0, "a constant dimension keeps std 1");
        let enc = spec.encode_history(&tr.poses);
        assert_eq!(
            enc.len(),
            4,
            "a prediction needs two poses: features from the second on"
        );
        assert!(
            enc[1][0].abs() < 1e-6 && enc[1][1].abs() < 1e-6,
            "pose 2 is at the mean"
        );
        let rel = FeatureSpec::new(Variant::TPose, PositionMode::Relative, 0)
            .fit(std::slice::from_ref(&tr));
        assert_eq!(
            rel.encode_history(&tr.poses).len(),
            4,
            "relative mode needs one pose before"
        );
        assert!(rel.validate().is_ok());
    }

    #[test]
    fn isotropic_statistics_are_those_of_every_direction() {
        // Walking +x with uneven steps and a sway in y.
        let steps = [(0.4, 0.1), (0.6, -0.1), (0.4, 0.1), (0.6, -0.1), (0.5, 0.1)];
        let mut poses = vec![Pose::new(0.0, 0.0, 0.0, 0.0)];
        for (i, (dx, dy)) in steps.iter().enumerate() {
            let p = poses[i];
            poses.push(Pose::new(p.t + 1.0, p.x + dx, p.y + dy, 0.0));
        }
        let tr = Track {
            id: "a".into(),
            poses,
        };
        let spec = FeatureSpec::new(Variant::Pose, PositionMode::Relative, 0)
            .fit(std::slice::from_ref(&tr));
        let iso = spec.clone().isotropic();
        assert_eq!(&iso.mean[..2], &[0.0, 0.0]);
        // The root mean square of one axis of a displacement turned every way: E[dx² + dy²] / 2.
        let want = (steps.iter().map(|(x, y)| x * x + y * y).sum::<f64>() / 10.0).sqrt();
        assert!(
            (iso.std[0] - want).abs() < 1e-12 && iso.std[0] == iso.std[1],
            "{iso:?}"
        );
        assert!((iso.mean[3] - 2.0 / std::f64::consts::PI).abs() < 1e-12);
        assert!(iso.validate().is_ok());
        let abs = FeatureSpec::new(Variant::Pose, PositionMode::Absolute, 0);
        assert_eq!(
            abs.clone().isotropic(),
            abs,
            "absolute positions keep their statistics"
        );
    }
}
