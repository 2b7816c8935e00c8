//! Resampling raw observations onto a fixed time grid (multiples of Δt from t = 0), with yaw
//! interpolated on the circle, and the heading of people whose tracker gives none.

use crate::pose::{lerp_angle, wrap_angle};
use crate::track::Observation;

/// Grid times within 1e-6·Δt of an observation count as on it (frame numbers × 0.04 s are inexact).
const GRID_EPS: f64 = 1e-6;

/// The grid indices k with k·Δt in [t0, t1], or `None` if no grid point falls inside.
pub fn grid_span(t0: f64, t1: f64, dt: f64) -> Option<(i64, i64)> {
    let k0 = (t0 / dt - GRID_EPS).ceil() as i64;
    let k1 = (t1 / dt + GRID_EPS).floor() as i64;
    (k0 <= k1).then_some((k0, k1))
}

/// Linear interpolation of `obs` (strictly increasing in time) at every grid point they span.
/// Yaw is interpolated along the shorter arc when both neighbours have one.
pub fn resample(obs: &[Observation], dt: f64) -> Vec<Observation> {
    let (Some(first), Some(last)) = (obs.first(), obs.last()) else {
        return Vec::new();
    };
    let Some((k0, k1)) = grid_span(first.t, last.t, dt) else {
        return Vec::new();
    };
    let mut out = Vec::with_capacity((k1 - k0 + 1) as usize);
    let mut j = 0; // obs[j] is the last observation at or before the grid time
    for k in k0..=k1 {
        let t = k as f64 * dt;
        while j + 1 < obs.len() && obs[j + 1].t <= t + GRID_EPS * dt {
            j += 1;
        }
        let a = &obs[j];
        let b = obs.get(j + 1).unwrap_or(a);
        let s = if b.t > a.t {
            ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let yaw = match (a.yaw, b.yaw) {
            (Some(ya), Some(yb)) => Some(lerp_angle(ya, yb, s)),
            _ => None,
        };
        out.push(Observation {
            t,
            x: a.x + (b.x - a.x) * s,
            y: a.y + (b.y - a.y) * s,
            yaw,
        });
    }
    out
}

/// Heading from motion, as the paper's STRANDS tracker gave it: the direction of the last step
/// whose length is at least `min_step` metres. A person standing still (shorter steps) keeps the
/// last heading; the steps before the first real move take that move's heading; a track that
/// never moves faces yaw 0.
pub fn heading_from_motion(xy: &[(f64, f64)], min_step: f64) -> Vec<f64> {
    let mut yaw: Vec<Option<f64>> = Vec::with_capacity(xy.len());
    let mut last: Option<f64> = None;
    for (i, p) in xy.iter().enumerate() {
        if i > 0 {
            let q = xy[i - 1];
            let (dx, dy) = (p.0 - q.0, p.1 - q.1);
            if dx.hypot(dy) >= min_step {
                last = Some(wrap_angle(dy.atan2(dx)));
            }
        }
        yaw.push(last);
    }
    let first_move = yaw.iter().flatten().next().copied().unwrap_or(0.0);
    yaw.into_iter().map(|y| y.unwrap_or(first_move)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::angle_distance;
    use std::f64::consts::PI;

    fn ob(t: f64, x: f64, yaw: f64) -> Observation {
        Observation {
            t,
            x,
            y: 0.0,
            yaw: Some(yaw),
        }
    }

    #[test]
    fn resampling_interpolates_yaw_across_the_wrap() {
        // 170° at t=0.1 to -170° at t=1.1: the short way passes through ±180°, not through 0.
        let obs = [
            ob(0.1, 0.0, 170f64.to_radians()),
            ob(1.1, 1.0, -170f64.to_radians()),
        ];
        let r = resample(&obs, 0.5);
        assert_eq!(r.len(), 2, "grid points 0.5 and 1.0");
        assert!((r[0].t - 0.5).abs() < 1e-12 && (r[1].t - 1.0).abs() < 1e-12);
        assert!((r[0].x - 0.4).abs() < 1e-12);
        let y0 = r[0].yaw.unwrap_or(f64::NAN).to_degrees();
        let y1 = r[1].yaw.unwrap_or(f64::NAN).to_degrees();
        assert!((y0 - 178.0).abs() < 1e-9, "{y0}");
        assert!((y1 + 172.0).abs() < 1e-9, "{y1}");
        assert!(angle_distance(r[0].yaw.unwrap_or(0.0), PI) < 3f64.to_radians());
    }

    #[test]
    fn resampling_on_grid_is_identity() {
        // Frame numbers × 0.04 s are not exact in binary; the grid must still hit every frame.
        let obs: Vec<_> = (0..20)
            .map(|i| ob((780 + 10 * i) as f64 / 25.0, i as f64, 0.0))
            .collect();
        let r = resample(&obs, 0.4);
        assert_eq!(r.len(), 20);
        for (a, b) in obs.iter().zip(&r) {
            assert!((a.t - b.t).abs() < 1e-9 && (a.x - b.x).abs() < 1e-9);
        }
    }

    #[test]
    fn resampling_without_yaw_keeps_none() {
        let obs = [
            Observation {
                t: 0.0,
                x: 0.0,
                y: 0.0,
                yaw: None,
            },
            Observation {
                t: 1.0,
                x: 1.0,
                y: 2.0,
                yaw: None,
            },
        ];
        let r = resample(&obs, 0.25);
        assert_eq!(r.len(), 5);
        assert!(r.iter().all(|o| o.yaw.is_none()));
        assert!((r[2].y - 1.0).abs() < 1e-12);
    }

    #[test]
    fn standing_person_keeps_last_heading() {
        // Walk +y, stand still (jitter below the threshold), then walk -x.
        let xy = [
            (0.0, 0.0),
            (0.0, 0.5),
            (0.0, 1.0),
            (0.01, 1.0),
            (0.0, 1.01),
            (0.01, 1.0),
            (-0.5, 1.0),
        ];
        let yaw = heading_from_motion(&xy, 0.05);
        let deg: Vec<f64> = yaw.iter().map(|y| y.to_degrees()).collect();
        assert!(
            (deg[0] - 90.0).abs() < 1e-9,
            "back-filled from the first move"
        );
        for d in &deg[1..6] {
            assert!((d - 90.0).abs() < 1e-9, "{deg:?}");
        }
        assert!((deg[6].abs() - 180.0).abs() < 1e-9, "{deg:?}");
    }

    #[test]
    fn a_person_who_never_moves_faces_zero() {
        let xy = [(1.0, 1.0), (1.0, 1.001), (1.0, 1.0)];
        assert_eq!(heading_from_motion(&xy, 0.05), vec![0.0; 3]);
    }
}
