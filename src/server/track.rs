//! One track's state in a session: its raw last observation, its poses on the model's Δt grid,
//! the LSTM state after the latest grid pose, and a short ring of grid poses to rebuild it.

use std::collections::VecDeque;

use tokio::time::Instant;

use tpose_core::pose::{Pose, wrap_angle};
use tpose_core::resample::resample;
use tpose_core::rollout::WarmState;
use tpose_core::track::Observation;

/// A track as the server holds it.
#[derive(Debug, Clone)]
pub struct TrackState {
    /// The model whose state `warm` is, and its version.
    pub model: String,
    pub version: std::sync::Arc<str>,
    /// The latest raw observation (stream time).
    pub last_obs: Observation,
    /// The LSTM state after the latest grid pose (once two grid poses were seen).
    pub warm: Option<WarmState>,
    /// Recent grid poses, oldest first (`ring_len` of them).
    pub ring: VecDeque<Pose>,
    /// Grid poses seen in all.
    pub grid_steps: u32,
    /// Wall time of the latest observation (for the idle TTL).
    pub seen: Instant,
    /// Its predictions whose horizons are still open (live accuracy).
    pub scores: super::accuracy::Scorebook,
    /// The shadow model's state of this track, when a shadow runs (`super::shadow`).
    pub shadow: Option<Box<ShadowTrack>>,
}

/// A shadow model's LSTM state of a track: its version and the last grid time it has seen.
#[derive(Debug, Clone)]
pub struct ShadowTrack {
    pub version: std::sync::Arc<str>,
    pub warm: WarmState,
    pub last_t: f64,
}

/// Grid poses a new observation adds: the grid points in (last observation, new], interpolated
/// as the offline loaders interpolate; yaw from motion where the client sent none (a person
/// moving less than `min_step` per step keeps the previous heading).
pub fn new_grid_poses(
    last_obs: Option<&Observation>,
    last_grid: Option<&Pose>,
    obs: &Observation,
    dt: f64,
    min_step: f64,
) -> Vec<Pose> {
    let pair: Vec<Observation> = last_obs.into_iter().copied().chain([*obs]).collect();
    let after = last_grid.map_or(f64::NEG_INFINITY, |g| g.t + 1e-6 * dt);
    let mut prev = last_grid.copied();
    resample(&pair, dt)
        .into_iter()
        .filter(|g| g.t > after)
        .map(|g| {
            let yaw = g.yaw.unwrap_or_else(|| match prev {
                Some(p) if (g.x - p.x).hypot(g.y - p.y) >= min_step => {
                    wrap_angle((g.y - p.y).atan2(g.x - p.x))
                }
                Some(p) => p.yaw,
                None => 0.0,
            });
            let pose = Pose::new(g.t, g.x, g.y, yaw);
            prev = Some(pose);
            pose
        })
        .collect()
}

impl TrackState {
    pub fn new(model: &str, version: &std::sync::Arc<str>, obs: Observation, now: Instant) -> Self {
        TrackState {
            model: model.into(),
            version: version.clone(),
            last_obs: obs,
            warm: None,
            ring: VecDeque::new(),
            grid_steps: 0,
            seen: now,
            scores: Default::default(),
            shadow: None,
        }
    }

    pub fn last_grid(&self) -> Option<&Pose> {
        self.ring.back()
    }

    /// Records grid poses in the ring.
    pub fn push_grid(&mut self, poses: &[Pose], ring_len: usize) {
        for p in poses {
            self.ring.push_back(*p);
            self.grid_steps = self.grid_steps.saturating_add(1);
        }
        while self.ring.len() > ring_len {
            self.ring.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ob(t: f64, x: f64) -> Observation {
        Observation {
            t,
            x,
            y: 0.0,
            yaw: None,
        }
    }

    #[test]
    fn a_ten_hertz_tracker_fills_a_point_four_second_grid() {
        // 10 Hz observations from t = 0.05: grid points 0.4, 0.8 appear once passed.
        let mut last: Option<Observation> = None;
        let mut grid: Vec<Pose> = Vec::new();
        for i in 0..9 {
            let o = ob(0.05 + 0.1 * i as f64, i as f64 * 0.1);
            let new = new_grid_poses(last.as_ref(), grid.last(), &o, 0.4, 0.01);
            grid.extend(new);
            last = Some(o);
        }
        let times: Vec<f64> = grid.iter().map(|p| (p.t * 10.0).round() / 10.0).collect();
        assert_eq!(times, [0.4, 0.8]);
        assert!(
            (grid[0].x - 0.35).abs() < 1e-9,
            "interpolated: {}",
            grid[0].x
        );
        assert!(grid[1].yaw.abs() < 1e-12, "moving along +x");
    }
}
