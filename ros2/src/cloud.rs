//! The predicted people as a `sensor_msgs/PointCloud2` for Nav2's obstacle layer, which marks
//! any cloud as it stands: per person and step up to a horizon, points over the step's 2σ
//! region (its centre and rings at a third, two thirds and all of the radius), at half a
//! person's height, in the tracker's frame. The steps are those of the paths (on the message's
//! own `stamp + i · dt`, [`crate::grid`]).

use tpose_api as api;

use crate::markers::ellipse_points;
use crate::msg::Header;
use crate::msg::output::{FLOAT32, PointCloud2, PointField};

/// Points on each ring of a region.
pub const RING_POINTS: usize = 8;
/// Rings, as fractions of the 2σ radius, besides the centre.
const RINGS: [f64; 3] = [1.0 / 3.0, 2.0 / 3.0, 1.0];
/// Points per person and step.
pub const POINTS_PER_STEP: usize = 1 + RINGS.len() * RING_POINTS;
/// The points' height (m): a person's middle, inside an obstacle layer's default heights.
pub const POINT_Z_M: f32 = 0.85;

/// The points of one step's 2σ region: its mean, then each ring's points on the ellipse of
/// that fraction of the 2σ radius ([`ellipse_points`], the markers' ellipse).
pub fn region_points(s: &api::PredictedStep) -> Vec<[f64; 2]> {
    let r = s.region_radius_2sigma.max(0.0);
    let mut out = vec![[s.x, s.y]];
    for f in RINGS {
        let ring = ellipse_points(s, f * r, RING_POINTS);
        out.extend(ring.iter().take(RING_POINTS).map(|p| [p.x, p.y]));
    }
    out
}

/// The cloud of every person's steps (on the stamp's grid) that lie at most `horizon_s` after
/// `stamp`; x, y, z as float32, little-endian, one row.
pub fn cloud(
    header: &Header,
    stamp: f64,
    people: &[Vec<api::PredictedStep>],
    horizon_s: f64,
) -> PointCloud2 {
    let mut data = Vec::new();
    let mut n = 0u32;
    for steps in people {
        for s in steps.iter().filter(|s| s.t - stamp <= horizon_s + 1e-9) {
            for [x, y] in region_points(s) {
                for v in [x as f32, y as f32, POINT_Z_M] {
                    data.extend_from_slice(&v.to_le_bytes());
                }
                n += 1;
            }
        }
    }
    let field = |name: &str, offset| PointField {
        name: name.into(),
        offset,
        datatype: FLOAT32,
        count: 1,
    };
    PointCloud2 {
        header: header.clone(),
        height: 1,
        width: n,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        is_bigendian: false,
        point_step: 12,
        row_step: 12 * n,
        data,
        is_dense: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_point_lies_inside_the_2sigma_region_and_the_outer_ring_on_it() {
        let s = api::PredictedStep {
            x: 1.0,
            y: -2.0,
            cov_xx: 0.3,
            cov_xy: 0.1,
            cov_yy: 0.05,
            region_radius_2sigma: 2.1,
            ..Default::default()
        };
        let det = s.cov_xx * s.cov_yy - s.cov_xy * s.cov_xy;
        let pts = region_points(&s);
        assert_eq!(pts.len(), POINTS_PER_STEP);
        let m: Vec<f64> = pts
            .iter()
            .map(|p| {
                let (dx, dy) = (p[0] - s.x, p[1] - s.y);
                ((s.cov_yy * dx * dx - 2.0 * s.cov_xy * dx * dy + s.cov_xx * dy * dy) / det).sqrt()
            })
            .collect();
        assert!(m.iter().all(|&d| d <= 2.1 + 1e-9), "{m:?}");
        assert!(
            m[POINTS_PER_STEP - RING_POINTS..]
                .iter()
                .all(|&d| (d - 2.1).abs() < 1e-9)
        );
    }

    #[test]
    fn the_cloud_holds_the_steps_within_the_horizon() {
        let step = |t| api::PredictedStep {
            t,
            cov_xx: 0.1,
            cov_yy: 0.1,
            region_radius_2sigma: 2.0,
            ..Default::default()
        };
        let people = vec![
            (1..=12)
                .map(|k| step(10.0 + 0.4 * k as f64))
                .collect::<Vec<_>>();
            2
        ];
        let c = cloud(&Header::default(), 10.0, &people, 2.0);
        assert_eq!(c.width as usize, 2 * 5 * POINTS_PER_STEP);
        assert_eq!(c.data.len(), 12 * c.width as usize);
        assert_eq!(c.row_step, 12 * c.width);
    }
}
