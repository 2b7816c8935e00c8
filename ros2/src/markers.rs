//! The MarkerArray of a frame's answer: per person the mean path as a line strip and each
//! step's 1σ / 2σ region as an ellipse, for RViz and Foxglove.

use tpose_api as api;

use crate::answer::track_number;
use crate::msg::output::{ADD, LINE_STRIP, Marker, MarkerArray};
use crate::msg::{ColorRgba, Header, Point, Pose, Vector3};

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
    ellipse_points(s, r, tpose_scene::ELLIPSE_POINTS)
}

/// `n` points evenly spaced in angle around that ellipse, and the first again (closed).
pub fn ellipse_points(s: &api::PredictedStep, r: f64, n: usize) -> Vec<Point> {
    tpose_scene::ellipse_points(s, r, n)
        .into_iter()
        .map(|(x, y)| Point { x, y, z: 0.0 })
        .collect()
}
