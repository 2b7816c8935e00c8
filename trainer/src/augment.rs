//! Augmentation of training slices (not in the paper): each slice is turned, mirrored, run
//! backwards in time, walked faster or slower or observed with noise at random, so that the
//! model learns how people walk rather than one scene's main directions, handedness, pace or
//! annotation noise. Only displacements change
//! their meaning under them, so they suit relative and heading positions, not absolute ones.

use std::f64::consts::PI;

use rand::Rng;
use rand_distr::{Distribution, Normal};

use tpose_core::pose::{Pose, wrap_angle};
use tpose_core::resample::heading_from_motion;

/// Which transforms a training slice may get (all off: the slice as recorded).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Augment {
    /// Turn by an angle drawn uniformly from [−π, π).
    pub rotate: bool,
    /// Mirror (about the line through the first pose along x) with probability ½.
    pub mirror: bool,
    /// Run backwards in time with probability ½ (the yaw turned by π: facing the new direction).
    pub reverse: bool,
    /// Scale positions about the first pose by a factor drawn log-uniformly from
    /// [1 / (1 + s), 1 + s]: the same path walked faster or slower. 0: off.
    pub speed_jitter: f64,
    /// With probability ½ add Gaussian noise to every position, its σ (m) drawn uniformly from
    /// [0, s] per slice,
    /// and derive the headings from the noisy motion again (as the loaders derive those of
    /// files without headings, with steps under `heading_min_step` m keeping the last one).
    /// Scenes are annotated with more or less jitter; a model that has seen both learns to
    /// smooth a jittery history. 0: off.
    pub position_noise: f64,
    pub heading_min_step: f64,
}

impl Augment {
    /// Whether any transform is on.
    pub fn is_active(&self) -> bool {
        self.rotate
            || self.mirror
            || self.reverse
            || self.speed_jitter > 0.0
            || self.position_noise > 0.0
    }

    /// Whether it moves positions about the first pose, which absolute positions (one site's
    /// map) cannot follow.
    pub fn moves_positions(&self) -> bool {
        self.rotate || self.mirror || self.speed_jitter > 0.0
    }

    /// `seq` transformed by one random draw of every transform that is on. The draws come in a
    /// fixed order (rotation first, as when rotation was the only one), so a seed gives the same
    /// slices every time.
    pub fn apply(&self, seq: &[Pose], rng: &mut impl Rng) -> Vec<Pose> {
        let mut out = seq.to_vec();
        if self.rotate {
            out = rotated(&out, rng.random_range(-PI..PI));
        }
        if self.mirror && rng.random_bool(0.5) {
            out = mirrored(&out);
        }
        if self.reverse && rng.random_bool(0.5) {
            out = reversed(&out);
        }
        if self.speed_jitter > 0.0 {
            let m = (1.0 + self.speed_jitter).ln();
            out = scaled(&out, rng.random_range(-m..=m).exp());
        }
        // Half the slices stay as recorded, so that a clean history keeps meaning "no smoothing".
        if self.position_noise > 0.0 && rng.random_bool(0.5) {
            let sigma = rng.random_range(0.0..=self.position_noise);
            out = noisy(&out, sigma, self.heading_min_step, rng);
        }
        out
    }
}

/// `seq` rotated by `angle` about its first pose: positions and headings alike.
pub fn rotated(seq: &[Pose], angle: f64) -> Vec<Pose> {
    let Some(o) = seq.first() else {
        return Vec::new();
    };
    let (s, c) = angle.sin_cos();
    seq.iter()
        .map(|p| {
            let (dx, dy) = (p.x - o.x, p.y - o.y);
            Pose::new(
                p.t,
                o.x + c * dx - s * dy,
                o.y + s * dx + c * dy,
                wrap_angle(p.yaw + angle),
            )
        })
        .collect()
}

/// `seq` mirrored about the line through its first pose parallel to x: y and yaw change sign.
pub fn mirrored(seq: &[Pose]) -> Vec<Pose> {
    let Some(o) = seq.first() else {
        return Vec::new();
    };
    seq.iter()
        .map(|p| Pose::new(p.t, p.x, 2.0 * o.y - p.y, wrap_angle(-p.yaw)))
        .collect()
}

/// `seq` run backwards: the last pose first, at the same time steps, each yaw turned by π. It
/// starts where the slice ended, so a caller that needs the first pose fixed gets a slice of
/// the same shape elsewhere; positions are only read relative to each other.
pub fn reversed(seq: &[Pose]) -> Vec<Pose> {
    let (Some(first), Some(last)) = (seq.first(), seq.last()) else {
        return Vec::new();
    };
    seq.iter()
        .rev()
        .map(|p| Pose::new(first.t + (last.t - p.t), p.x, p.y, wrap_angle(p.yaw + PI)))
        .collect()
}

/// `seq` with every position's offset from the first pose multiplied by `factor`.
pub fn scaled(seq: &[Pose], factor: f64) -> Vec<Pose> {
    let Some(o) = seq.first() else {
        return Vec::new();
    };
    seq.iter()
        .map(|p| {
            Pose::new(
                p.t,
                o.x + factor * (p.x - o.x),
                o.y + factor * (p.y - o.y),
                p.yaw,
            )
        })
        .collect()
}

/// `seq` with N(0, σ²) added to each coordinate of each position and the headings derived from
/// the noisy motion ([`heading_from_motion`]).
pub fn noisy(seq: &[Pose], sigma: f64, min_step: f64, rng: &mut impl Rng) -> Vec<Pose> {
    let Ok(normal) = Normal::new(0.0, sigma) else {
        return seq.to_vec();
    };
    let xy: Vec<(f64, f64)> = seq
        .iter()
        .map(|p| (p.x + normal.sample(rng), p.y + normal.sample(rng)))
        .collect();
    let yaw = heading_from_motion(&xy, min_step);
    seq.iter()
        .zip(xy)
        .zip(yaw)
        .map(|((p, (x, y)), yaw)| Pose::new(p.t, x, y, yaw))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    fn slice() -> Vec<Pose> {
        vec![
            Pose::new(0.0, 1.0, 1.0, 0.0),
            Pose::new(0.4, 2.0, 1.0, 0.0),
            Pose::new(0.8, 2.0, 3.0, 1.5),
        ]
    }

    fn d(a: &Pose, b: &Pose) -> f64 {
        (a.x - b.x).hypot(a.y - b.y)
    }

    #[test]
    fn rotation_keeps_shape_and_turns_headings() {
        let seq = slice();
        let r = rotated(&seq, std::f64::consts::FRAC_PI_2);
        assert_eq!((r[0].x, r[0].y), (1.0, 1.0));
        assert!((r[1].x - 1.0).abs() < 1e-12 && (r[1].y - 2.0).abs() < 1e-12);
        assert!((d(&r[1], &r[2]) - d(&seq[1], &seq[2])).abs() < 1e-12);
        assert!((r[2].yaw - wrap_angle(1.5 + std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        assert_eq!(r[2].t, 0.8);
    }

    #[test]
    fn mirror_reverse_and_scale_do_what_they_say() {
        let seq = slice();
        let m = mirrored(&seq);
        assert_eq!((m[2].x, m[2].y, m[2].yaw), (2.0, -1.0, -1.5));
        let r = reversed(&seq);
        let times: Vec<f64> = r.iter().map(|p| p.t).collect();
        assert_eq!(times, [0.0, 0.4, 0.8]);
        assert_eq!((r[0].x, r[0].y), (2.0, 3.0));
        assert!((r[2].yaw - wrap_angle(PI)).abs() < 1e-12);
        let s = scaled(&seq, 1.5);
        assert_eq!((s[0].x, s[0].y), (1.0, 1.0));
        assert!((d(&s[1], &s[2]) - 1.5 * d(&seq[1], &seq[2])).abs() < 1e-12);
    }

    #[test]
    fn rotation_alone_draws_as_before_and_a_seed_repeats() {
        // The rotation-only draw must stay one `random_range(-π..π)` per slice, so models
        // trained with `--rotate` before this module existed retrain to the same weights.
        let aug = Augment {
            rotate: true,
            ..Augment::default()
        };
        let (mut a, mut b) = (StdRng::seed_from_u64(7), StdRng::seed_from_u64(7));
        let want = rotated(&slice(), b.random_range(-PI..PI));
        assert_eq!(aug.apply(&slice(), &mut a), want);
        let all = Augment {
            rotate: true,
            mirror: true,
            reverse: true,
            speed_jitter: 0.3,
            position_noise: 0.1,
            heading_min_step: 0.08,
        };
        let (mut a, mut b) = (StdRng::seed_from_u64(3), StdRng::seed_from_u64(3));
        assert_eq!(all.apply(&slice(), &mut a), all.apply(&slice(), &mut b));
        assert!(!Augment::default().is_active());
    }

    #[test]
    fn noise_moves_positions_by_about_sigma_and_headings_follow() {
        let seq: Vec<Pose> = (0..400)
            .map(|i| Pose::new(0.4 * i as f64, 0.5 * i as f64, 0.0, 0.0))
            .collect();
        let mut rng = StdRng::seed_from_u64(1);
        let n = noisy(&seq, 0.05, 0.08, &mut rng);
        let rms = (n
            .iter()
            .zip(&seq)
            .map(|(a, b)| d(a, b).powi(2))
            .sum::<f64>()
            / seq.len() as f64)
            .sqrt();
        // Two coordinates of σ 0.05: an rms offset of 0.05·√2.
        assert!((rms - 0.05 * 2f64.sqrt()).abs() < 0.01, "rms {rms}");
        let turned = n.windows(2).filter(|w| w[1].yaw.abs() > 0.01).count();
        assert!(
            turned > 100,
            "headings derived from the noisy motion: {turned}"
        );
        assert_eq!(noisy(&seq, 0.0, 0.08, &mut rng), seq);
    }
}
