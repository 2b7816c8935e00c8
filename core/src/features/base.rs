//! The base the model's predicted displacement is added to: the last displacement (constant
//! velocity), the mean of the last K (base window, version 2), or that mean only for histories
//! whose positions jitter (the jitter gate, version 3), judged from the observed poses alone.
//!
//! Why a gate: annotation jitter differs between scenes. On biwi_hotel the mean of the last 4
//! displacements predicts 24 % better than the last one, on crowds_zara02 17 % worse (ADE,
//! train and val parts), and a model trained on other scenes cannot tell which kind of history
//! it reads. Measurement noise
//! on a walk makes successive changes of displacement anticorrelated (each noisy position
//! pushes one displacement out and the next one back, correlation −½), while real turns and
//! speed changes make them positively correlated; so the lag-one correlation of the changes of
//! displacement over the last [`GATE_POSES`] poses says which base fits a history.

use super::FeatureSpec;
use crate::pose::Pose;

/// Poses the jitter gate reads: the benchmark's 8 observed poses (7 displacements, 6 changes,
/// 5 products of successive changes).
pub const GATE_POSES: usize = 8;

/// The lag-one correlation of the changes of displacement of `poses` (oldest first; the last
/// [`GATE_POSES`]): Σ a_i·a_{i+1} / Σ |a_i|², with a_i the i-th change of displacement. `None`
/// with fewer than 4 poses (no two successive changes) or when the poses move at constant
/// velocity (no change at all).
pub fn jitter_correlation(poses: &[Pose]) -> Option<f64> {
    let p = &poses[poses.len().saturating_sub(GATE_POSES)..];
    if p.len() < 4 {
        return None;
    }
    // The change of displacement at pose i: x_{i+1} − 2 x_i + x_{i−1} (no allocation: the
    // server runs this for every track of every frame).
    let change = |i: usize| {
        let (a, b, c) = (&p[i - 1], &p[i], &p[i + 1]);
        (c.x - 2.0 * b.x + a.x, c.y - 2.0 * b.y + a.y)
    };
    let (mut power, mut lagged) = (0.0, 0.0);
    let mut before: Option<(f64, f64)> = None;
    for i in 1..p.len() - 1 {
        let a = change(i);
        power += a.0 * a.0 + a.1 * a.1;
        if let Some(b) = before {
            lagged += a.0 * b.0 + a.1 * b.1;
        }
        before = Some(a);
    }
    if power < 1e-12 {
        return None;
    }
    Some(lagged / power)
}

/// The mean of the last `k` displacements of `ctx` (as many as it has; at least the last one),
/// or zero with fewer than two poses.
pub fn mean_displacement(ctx: &[Pose], k: usize) -> (f64, f64) {
    let k = k.min(ctx.len().saturating_sub(1)).max(1);
    match (ctx.len().checked_sub(k + 1).map(|i| &ctx[i]), ctx.last()) {
        (Some(first), Some(cur)) => ((cur.x - first.x) / k as f64, (cur.y - first.y) / k as f64),
        _ => (0.0, 0.0),
    }
}

/// Whether the jitter gate `gate` smooths a history: its [`jitter_correlation`] is below it.
/// Histories the correlation says nothing about (too short, or no change) are not smoothed.
pub fn gate_smooths(gate: f64, history: &[Pose]) -> bool {
    jitter_correlation(history).is_some_and(|r| r < gate)
}

/// Whether a base window of `window` displacements behind `gate` (none: always) smooths the
/// predictions after `history`.
pub fn window_smooths(window: usize, gate: Option<f64>, history: &[Pose]) -> bool {
    window > 1 && gate.is_none_or(|g| gate_smooths(g, history))
}

/// The base of the step after `history` (observed poses, oldest first), decided on `history`
/// itself: the mean of its last `window` displacements where [`window_smooths`], else the last
/// displacement. The `cvK@R` baseline repeats it; a model adds its correction to it.
pub fn gated_displacement(history: &[Pose], window: usize, gate: Option<f64>) -> (f64, f64) {
    let k = if window_smooths(window, gate, history) {
        window
    } else {
        1
    };
    mean_displacement(history, k)
}

impl FeatureSpec {
    /// Whether the base of predictions made after `observed` (a track's observed poses, oldest
    /// first; the spec reads the last [`FeatureSpec::reads`]) is the mean of the base window
    /// rather than the last displacement. Decided on observed poses only and kept for the
    /// whole rollout that starts there.
    pub fn smooths(&self, observed: &[Pose]) -> bool {
        window_smooths(self.base_window, self.base_gate, observed)
    }

    /// The base of the step after the observed poses `ctx` (oldest first): the training target's
    /// and the warm-up's, [`FeatureSpec::base_displacement`] with the gate decided on `ctx`.
    pub fn observed_base(&self, ctx: &[Pose]) -> (f64, f64) {
        gated_displacement(ctx, self.base_window, self.base_gate)
    }

    /// The displacement the model's (Δx, Δy) is added to for the step after the last pose of
    /// `ctx` (oldest first): the mean of its last `base_window` displacements when `smooth`
    /// ([`FeatureSpec::smooths`]), otherwise the last one (constant velocity).
    pub fn base_displacement(&self, ctx: &[Pose], smooth: bool) -> (f64, f64) {
        mean_displacement(ctx, if smooth { self.base_window } else { 1 })
    }

    /// Poses of a track's history the spec reads at any step: its features' context, the base
    /// window's displacements and, with a jitter gate, [`GATE_POSES`].
    pub fn reads(&self) -> usize {
        let gate = if self.base_gate.is_some() {
            GATE_POSES
        } else {
            0
        };
        self.min_history().max(gate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walk(offsets: &[(f64, f64)]) -> Vec<Pose> {
        offsets
            .iter()
            .enumerate()
            .map(|(i, &(ox, oy))| Pose::new(0.4 * i as f64, 0.5 * i as f64 + ox, oy, 0.0))
            .collect()
    }

    #[test]
    fn jitter_anticorrelates_and_turns_do_not() {
        // A straight walk with alternating position noise: every change reverses the last.
        let jittery = walk(&[
            (0.0, 0.05),
            (0.0, -0.05),
            (0.0, 0.05),
            (0.0, -0.05),
            (0.0, 0.05),
        ]);
        let r = jitter_correlation(&jittery).unwrap_or(0.0);
        assert!(r < -0.6, "alternating noise gives {r}");
        // A steady left turn: the displacement changes the same way every step.
        let turn: Vec<(f64, f64)> = (0..8).map(|i| (0.0, 0.02 * (i * i) as f64)).collect();
        let r = jitter_correlation(&walk(&turn)).unwrap_or(-1.0);
        assert!(r > 0.8, "a steady turn gives {r}");
        // Constant velocity and too-short histories say nothing.
        assert_eq!(jitter_correlation(&walk(&[(0.0, 0.0); 8])), None);
        assert_eq!(jitter_correlation(&jittery[..3]), None);
    }

    #[test]
    fn the_gate_reads_only_the_last_eight_poses() {
        let mut noisy = walk(&[(0.0, 0.1), (0.0, -0.1), (0.0, 0.1), (0.0, -0.1)]);
        let clean_turn = walk(
            &(0..12)
                .map(|i| (0.0, 0.02 * (i * i) as f64))
                .collect::<Vec<_>>(),
        );
        noisy.extend(
            clean_turn
                .iter()
                .map(|p| Pose::new(p.t + 1.6, p.x + 2.0, p.y, 0.0)),
        );
        let last8 = &noisy[noisy.len() - GATE_POSES..];
        assert_eq!(jitter_correlation(&noisy), jitter_correlation(last8));
        assert!(!gate_smooths(-0.1, &noisy));
    }

    #[test]
    fn the_base_follows_the_gate() {
        use crate::features::{PositionMode, Variant};
        let jittery = walk(&[
            (0.0, 0.0),
            (0.0, 0.1),
            (0.0, -0.1),
            (0.0, 0.1),
            (0.0, -0.1),
            (0.0, 0.1),
            (0.0, -0.1),
            (0.0, 0.1),
        ]);
        let spec = FeatureSpec::new(Variant::Pose, PositionMode::Relative, 0)
            .with_base_window(4)
            .with_base_gate(Some(-0.1));
        assert!(spec.smooths(&jittery));
        let (bx, by) = spec.base_displacement(&jittery, true);
        assert!((bx - 0.5).abs() < 1e-12 && by.abs() < 0.1, "{bx} {by}");
        let (lx, ly) = spec.base_displacement(&jittery, false);
        assert!(
            (lx - 0.5).abs() < 1e-12 && (ly - 0.2).abs() < 1e-12,
            "{lx} {ly}"
        );
        let plain = FeatureSpec::new(Variant::Pose, PositionMode::Relative, 0).with_base_window(4);
        assert!(
            plain.smooths(&walk(&[(0.0, 0.0); 8])),
            "no gate: the base window always"
        );
        assert!(
            !spec.smooths(&walk(&[(0.0, 0.0); 8])),
            "gate: constant velocity stays"
        );
        assert_eq!((spec.min_history(), spec.reads()), (2, GATE_POSES));
        assert_eq!((plain.min_history(), plain.reads()), (5, 5));
    }
}
