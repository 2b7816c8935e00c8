//! The server's answer on the message's own time grid. A ROS path says that pose `i` is at
//! `stamp + i · time_step`, but the server predicts on its Δt grid (multiples of Δt from t = 0),
//! so with a tracker's stamps off that grid its step `k` lies at `grid + k · Δt`, up to one Δt
//! before `stamp + k · Δt`. Each pose of a path is therefore interpolated in time between the
//! observed pose at the stamp and the server's steps (mean, covariance and region radii with
//! it); past the last step it goes on along the last step's motion, less than one Δt.

use tpose_api as api;

/// A point of the answer in time: the observed pose (no spread) or one of the server's steps.
#[derive(Debug, Clone, Copy)]
struct Knot {
    t: f64,
    x: f64,
    y: f64,
    yaw: f64,
    cov: [f64; 3],
}

fn knot(s: &api::PredictedStep) -> Knot {
    Knot {
        t: s.t,
        x: s.x,
        y: s.y,
        yaw: s.yaw,
        cov: [s.cov_xx, s.cov_xy, s.cov_yy],
    }
}

/// The observed pose at `stamp` (no spread), then the `later` knots after it.
fn from_observed(
    stamp: f64,
    (x, y, yaw): (f64, f64, f64),
    later: impl Iterator<Item = Knot>,
) -> Vec<Knot> {
    std::iter::once(Knot {
        t: stamp,
        x,
        y,
        yaw,
        cov: [0.0; 3],
    })
    .chain(later.filter(|k| k.t > stamp))
    .collect()
}

fn lerp(a: f64, b: f64, s: f64) -> f64 {
    a + (b - a) * s
}

fn lerp_angle(a: f64, b: f64, s: f64) -> f64 {
    let d = (b - a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    a + d * s
}

/// The knot at time `t`, interpolated between the two around it (or, past the last, along the
/// last two; before the first, the first).
fn at(knots: &[Knot], t: f64) -> Knot {
    let Some(last) = knots.last() else {
        return Knot {
            t,
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            cov: [0.0; 3],
        };
    };
    let j = knots
        .iter()
        .position(|k| k.t >= t)
        .unwrap_or(knots.len() - 1)
        .max(1)
        .min(knots.len() - 1);
    let (a, b) = match j.checked_sub(1).and_then(|i| knots.get(i)) {
        Some(a) => (a, &knots[j]),
        None => return Knot { t, ..*last },
    };
    let s = if b.t > a.t {
        ((t - a.t) / (b.t - a.t)).max(0.0)
    } else {
        0.0
    };
    let cov = std::array::from_fn(|i| lerp(a.cov[i], b.cov[i], s));
    // Extrapolated, a shrinking covariance could turn indefinite: then the last step's stands.
    let psd = cov[0] >= 0.0 && cov[2] >= 0.0 && cov[0] * cov[2] >= cov[1] * cov[1];
    Knot {
        t,
        x: lerp(a.x, b.x, s),
        y: lerp(a.y, b.y, s),
        yaw: lerp_angle(a.yaw, b.yaw, s),
        cov: if psd { cov } else { b.cov },
    }
}

/// `steps` (the server's, on its grid) as the steps at `stamp + i · dt`, `i = 1..=n`, starting
/// from the observed pose `(x, y, yaw)` at `stamp`. Region radii and the online fields are the
/// nearest step's at or after each time (they are per step, not quantities in space).
pub fn on_stamp_grid(
    stamp: f64,
    (x, y, yaw): (f64, f64, f64),
    steps: &[api::PredictedStep],
    dt: f64,
) -> Vec<api::PredictedStep> {
    let knots = from_observed(stamp, (x, y, yaw), steps.iter().map(knot));
    (1..=steps.len())
        .map(|i| {
            let t = stamp + i as f64 * dt;
            let k = at(&knots, t);
            let like = steps
                .iter()
                .find(|s| s.t >= t - 1e-9)
                .or(steps.last())
                .cloned()
                .unwrap_or_default();
            api::PredictedStep {
                t,
                x: k.x,
                y: k.y,
                yaw: k.yaw,
                cov_xx: k.cov[0],
                cov_xy: k.cov[1],
                cov_yy: k.cov[2],
                ..like
            }
        })
        .collect()
}

/// A sampled trajectory's poses at `stamp + i · dt`, as [`on_stamp_grid`] does for the mean.
pub fn poses_on_stamp_grid(
    stamp: f64,
    (x, y, yaw): (f64, f64, f64),
    poses: &[api::TimedPose],
    dt: f64,
) -> Vec<(f64, f64, f64)> {
    let knots = from_observed(
        stamp,
        (x, y, yaw),
        poses.iter().map(|p| Knot {
            t: p.t,
            x: p.x,
            y: p.y,
            yaw: p.yaw.unwrap_or(yaw),
            cov: [0.0; 3],
        }),
    );
    (1..=poses.len())
        .map(|i| {
            let k = at(&knots, stamp + i as f64 * dt);
            (k.x, k.y, k.yaw)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A person walking at 1 m/s along x, the server's grid 0.2 s behind the stamp.
    fn steps(grid: f64, n: usize, dt: f64) -> Vec<api::PredictedStep> {
        (1..=n)
            .map(|k| {
                let t = grid + k as f64 * dt;
                api::PredictedStep {
                    t,
                    x: t,
                    y: 0.0,
                    cov_xx: 0.01 * k as f64,
                    cov_yy: 0.01 * k as f64,
                    region_radius_2sigma: 2.0 + k as f64,
                    ..Default::default()
                }
            })
            .collect()
    }

    #[test]
    fn poses_lie_at_stamp_plus_i_steps() {
        let (stamp, dt) = (10.2, 0.4);
        let got = on_stamp_grid(stamp, (stamp, 0.0, 0.0), &steps(10.0, 12, dt), dt);
        assert_eq!(got.len(), 12);
        for (i, s) in got.iter().enumerate() {
            let t = stamp + (i + 1) as f64 * dt;
            assert!(
                (s.t - t).abs() < 1e-9 && (s.x - t).abs() < 1e-9,
                "{i}: {s:?}"
            );
            // Halfway between steps i + 1 and i + 2: their mean spread; the last goes on.
            let want = 0.01 * (i as f64 + 1.5);
            assert!((s.cov_xx - want).abs() < 1e-9, "{i}: {}", s.cov_xx);
            assert_eq!(s.region_radius_2sigma, 2.0 + (i + 2).min(12) as f64);
        }
    }

    #[test]
    fn stamps_on_the_grid_change_nothing() {
        let dt = 0.4;
        let server = steps(10.0, 12, dt);
        let got = on_stamp_grid(10.0, (10.0, 0.0, 0.0), &server, dt);
        for (a, b) in got.iter().zip(&server) {
            assert!((a.t - b.t).abs() < 1e-9 && (a.x - b.x).abs() < 1e-9);
            assert!((a.cov_xx - b.cov_xx).abs() < 1e-9);
            assert_eq!(a.region_radius_2sigma, b.region_radius_2sigma);
        }
    }

    #[test]
    fn a_shrinking_covariance_is_not_extrapolated_past_zero() {
        let mut s = steps(10.0, 2, 0.4);
        s[0].cov_xx = 1.0;
        s[1].cov_xx = 0.01;
        let got = on_stamp_grid(10.2, (10.2, 0.0, 0.0), &s, 0.4);
        assert!(got.iter().all(|g| g.cov_xx >= 0.0), "{got:?}");
    }
}
