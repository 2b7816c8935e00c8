//! Scene-balanced epochs (not in the paper): which training slices an epoch visits when the
//! scenes of the training set differ in size. ETH/UCY's students files hold about 60 % of most
//! folds' slices, so an epoch of every slice once teaches mostly one scene's habits; here each
//! scene's share of an epoch is proportional to `n^power` (1: as many as it has, the default;
//! 0: every scene alike, small scenes' slices repeated, large ones' subsampled). An epoch may
//! also be given a length: sites of very different sizes trained together (ATC's 1 Hz day
//! against ETH/UCY's minutes) then cost what a smaller set costs per epoch.

use std::collections::BTreeMap;

use rand::Rng;
use rand::seq::SliceRandom;

/// The slices of each scene and the number of them an epoch visits.
#[derive(Debug, Clone)]
pub struct SceneBalance {
    scenes: Vec<(Vec<usize>, usize)>,
    power: f64,
    resized: bool,
}

impl SceneBalance {
    /// `slice_scenes[i]`: the scene of slice `i`; `power` in [0, 1]; `epoch_slices`: an epoch's
    /// length (0: as many as there are slices).
    pub fn new<'a>(
        slice_scenes: impl IntoIterator<Item = &'a str>,
        power: f64,
        epoch_slices: usize,
    ) -> SceneBalance {
        let mut by_scene: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
        for (i, s) in slice_scenes.into_iter().enumerate() {
            by_scene.entry(s).or_default().push(i);
        }
        let all: usize = by_scene.values().map(Vec::len).sum();
        let resized = epoch_slices > 0 && epoch_slices != all;
        let total = if resized { epoch_slices } else { all };
        let weight = |n: usize| (n as f64).powf(power);
        let sum: f64 = by_scene.values().map(|v| weight(v.len())).sum();
        let scenes = by_scene
            .into_values()
            .map(|v| {
                // At least one slice of every scene, so none drops out of an epoch.
                let quota = ((total as f64 * weight(v.len()) / sum).round() as usize).max(1);
                (v, quota)
            })
            .collect();
        SceneBalance {
            scenes,
            power,
            resized,
        }
    }

    /// Whether the epochs differ from "every slice once".
    pub fn is_active(&self) -> bool {
        self.power != 1.0 || self.resized
    }

    /// How many slices each scene contributes to an epoch.
    pub fn quotas(&self) -> Vec<usize> {
        self.scenes.iter().map(|(_, q)| *q).collect()
    }

    /// One epoch's slice indices in random order: each scene's quota drawn without repeats
    /// until its slices are used up, then again from a fresh shuffle.
    pub fn epoch(&self, rng: &mut impl Rng) -> Vec<usize> {
        let mut order = Vec::with_capacity(self.scenes.iter().map(|(_, q)| q).sum());
        for (slices, quota) in &self.scenes {
            let mut pool = slices.clone();
            let mut left = *quota;
            while left > 0 {
                pool.shuffle(rng);
                let take = left.min(pool.len());
                order.extend_from_slice(&pool[..take]);
                left -= take;
            }
        }
        order.shuffle(rng);
        order
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::StdRng;

    fn scenes(counts: &[(&'static str, usize)]) -> Vec<&'static str> {
        counts
            .iter()
            .flat_map(|&(s, n)| std::iter::repeat_n(s, n))
            .collect()
    }

    #[test]
    fn power_one_visits_every_slice_once() {
        let s = scenes(&[("a", 90), ("b", 10)]);
        let b = SceneBalance::new(s.iter().copied(), 1.0, 0);
        assert!(!b.is_active());
        let mut e = b.epoch(&mut StdRng::seed_from_u64(0));
        e.sort_unstable();
        assert_eq!(e, (0..100).collect::<Vec<_>>());
    }

    #[test]
    fn power_zero_gives_every_scene_the_same_share() {
        let s = scenes(&[("a", 90), ("b", 10)]);
        let b = SceneBalance::new(s.iter().copied(), 0.0, 0);
        assert!(b.is_active());
        assert_eq!(b.quotas(), vec![50, 50]);
        let e = b.epoch(&mut StdRng::seed_from_u64(0));
        assert_eq!(e.len(), 100);
        let from_b: Vec<usize> = e.iter().copied().filter(|&i| i >= 90).collect();
        assert_eq!(from_b.len(), 50);
        // The small scene's slices are repeated evenly: each 5 times.
        for i in 90..100 {
            assert_eq!(from_b.iter().filter(|&&j| j == i).count(), 5);
        }
        // The large scene's 50 are all different slices.
        let mut from_a: Vec<usize> = e.iter().copied().filter(|&i| i < 90).collect();
        from_a.sort_unstable();
        from_a.dedup();
        assert_eq!(from_a.len(), 50);
    }

    #[test]
    fn square_root_lies_between() {
        let s = scenes(&[("a", 90), ("b", 10)]);
        let q = SceneBalance::new(s.iter().copied(), 0.5, 0).quotas();
        // 100 · √90 / (√90 + √10) = 75.
        assert_eq!(q, vec![75, 25]);
    }

    #[test]
    fn an_epoch_length_keeps_the_shares() {
        let s = scenes(&[("a", 90), ("b", 10)]);
        let b = SceneBalance::new(s.iter().copied(), 1.0, 20);
        assert!(b.is_active());
        assert_eq!(b.quotas(), vec![18, 2]);
        let e = b.epoch(&mut StdRng::seed_from_u64(0));
        assert_eq!(e.len(), 20);
        assert_eq!(e.iter().filter(|&&i| i >= 90).count(), 2);
        // The length of the set itself changes nothing.
        assert!(!SceneBalance::new(s.iter().copied(), 1.0, 100).is_active());
    }
}
