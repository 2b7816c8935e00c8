//! The MarkerArray of a frame's answer: per person the mean path as a line strip and each
//! step's 1σ / 2σ region as an ellipse, for RViz and Foxglove.

use tpose_api as api;

use crate::answer::track_number;
use crate::msg::output::{ADD, LINE_STRIP, Marker, MarkerArray};
use crate::msg::{ColorRgba, Header, Point, Pose, Vector3};

/// Points on each region ellipse.
const ELLIPSE_POINTS: usize = 24;

/// The mean path as a line, and each step's 1σ and 2σ region as an ellipse.
pub fn markers(
    m: &mut MarkerArray,
    header: &Header,
    track_id: &str,
    start: Pose,
    steps: &[api::PredictedStep],
) {
    let id = track_number(track_id);
    let line = |ns: &str, id: i32, points: Vec<Point>, color: ColorRgba, width: f64| Marker {
        header: header.clone(),
        ns: ns.into(),
        id,
        r#type: LINE_STRIP,
        action: ADD,
        pose: Pose::default(),
        scale: Vector3 {
            x: width,
            y: 0.0,
            z: 0.0,
        },
        color,
        points,
        ..Marker::default()
    };
    let mean: Vec<Point> = std::iter::once(start.position)
        .chain(steps.iter().map(|s| Point {
            x: s.x,
            y: s.y,
            z: 0.0,
        }))
        .collect();
    let blue = |a: f32| ColorRgba {
        r: 0.1,
        g: 0.4,
        b: 1.0,
        a,
    };
    m.markers
        .push(line("tpose/mean", id, mean, blue(1.0), 0.05));
    let n = steps.len() as i32;
    for (k, s) in steps.iter().enumerate() {
        for (ns, r, a) in [
            ("tpose/1sigma", s.region_radius_1sigma, 0.6),
            ("tpose/2sigma", s.region_radius_2sigma, 0.3),
        ] {
            let pts = ellipse(s, r);
            m.markers.push(line(
                ns,
                id.wrapping_mul(n).wrapping_add(k as i32),
                pts,
                blue(a),
                0.02,
            ));
        }
    }
}

/// The ellipse `(p − mean)ᵀ cov⁻¹ (p − mean) = r²`, closed.
pub fn ellipse(s: &api::PredictedStep, r: f64) -> Vec<Point> {
    ellipse_points(s, r, ELLIPSE_POINTS)
}

/// `n` points evenly spaced in angle around that ellipse, and the first again (closed).
pub fn ellipse_points(s: &api::PredictedStep, r: f64, n: usize) -> Vec<Point> {
    let (a, b, c) = (s.cov_xx, s.cov_xy, s.cov_yy);
    let mid = (a + c) / 2.0;
    let d = (((a - c) / 2.0).powi(2) + b * b).sqrt();
    let (l1, l2) = ((mid + d).max(0.0), (mid - d).max(0.0));
    let theta = 0.5 * (2.0 * b).atan2(a - c);
    let (st, ct) = theta.sin_cos();
    (0..=n)
        .map(|i| {
            let phi = std::f64::consts::TAU * i as f64 / n.max(1) as f64;
            let (u, v) = (r * l1.sqrt() * phi.cos(), r * l2.sqrt() * phi.sin());
            Point {
                x: s.x + ct * u - st * v,
                y: s.y + st * u + ct * v,
                z: 0.0,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipse_points_lie_at_the_stated_mahalanobis_radius() {
        let s = api::PredictedStep {
            x: 1.0,
            y: -2.0,
            cov_xx: 0.3,
            cov_xy: 0.1,
            cov_yy: 0.05,
            ..Default::default()
        };
        let det = s.cov_xx * s.cov_yy - s.cov_xy * s.cov_xy;
        for p in ellipse(&s, 2.0) {
            let (dx, dy) = (p.x - s.x, p.y - s.y);
            let m2 = (s.cov_yy * dx * dx - 2.0 * s.cov_xy * dx * dy + s.cov_xx * dy * dy) / det;
            assert!((m2.sqrt() - 2.0).abs() < 1e-9, "{}", m2.sqrt());
        }
    }
}
