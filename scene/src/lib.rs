//! The predicted people as a `foxglove.SceneUpdate` (the Foxglove SDK's own schema), which
//! Foxglove and Lichtblick draw with no layout work: per person an entity named by its track id,
//! a cylinder at the observed pose with its id above it, the mean path as a line and each step's
//! 1σ and 2σ regions as ellipses. Each update first deletes every entity, so people who left the
//! frame leave the scene. One definition for the bridge's bags, the deployment log's scene files
//! and the server's live view.

#![forbid(unsafe_code)]

use std::collections::BTreeMap;

pub use foxglove;
use foxglove::schemas::{
    Color, CylinderPrimitive, LinePrimitive, Point3, Pose as FgPose, Quaternion as FgQuaternion,
    SceneEntity, SceneEntityDeletion, SceneUpdate, TextPrimitive, Timestamp, Vector3 as FgVector3,
    line_primitive, scene_entity_deletion,
};
use tpose_api as api;

/// The topic of the scene in a predictions bag.
pub const SCENE_TOPIC: &str = "/tpose/scene";

/// A person's footprint and height, as drawn.
pub const PERSON_DIAMETER_M: f64 = 0.5;
pub const PERSON_HEIGHT_M: f64 = 1.7;

/// Points on each region ellipse.
pub const ELLIPSE_POINTS: usize = 24;

/// `t` seconds since the epoch as a Foxglove time (0 before the epoch or past 2106).
pub fn timestamp(t: f64) -> Timestamp {
    if !(t.is_finite() && t >= 0.0 && t < f64::from(u32::MAX)) {
        return Timestamp::new(0, 0);
    }
    let sec = t.floor();
    let nanos = ((t - sec) * 1e9).round().min(999_999_999.0);
    Timestamp::new(sec as u32, nanos as u32)
}

/// `n` points evenly spaced in angle around the ellipse `(p − mean)ᵀ cov⁻¹ (p − mean) = r²` of
/// step `s`, and the first again (closed).
pub fn ellipse_points(s: &api::PredictedStep, r: f64, n: usize) -> Vec<(f64, f64)> {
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
            (s.x + ct * u - st * v, s.y + st * u + ct * v)
        })
        .collect()
}

fn at(x: f64, y: f64, z: f64, yaw: f64) -> FgPose {
    let (s, c) = (yaw / 2.0).sin_cos();
    FgPose {
        position: Some(FgVector3 { x, y, z }),
        orientation: Some(FgQuaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }),
    }
}

fn line(
    kind: line_primitive::Type,
    points: Vec<Point3>,
    color: Color,
    thickness: f64,
) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: Some(at(0.0, 0.0, 0.0, 0.0)),
        thickness,
        scale_invariant: false,
        points,
        color: Some(color),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn blue(a: f64) -> Color {
    Color {
        r: 0.1,
        g: 0.4,
        b: 1.0,
        a,
    }
}

/// One person of a frame: its track id, observed pose and its steps on the stamp's grid.
#[derive(Debug, Clone)]
pub struct Person<'a> {
    pub track_id: &'a str,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    pub steps: &'a [api::PredictedStep],
}

/// The people of one answered frame: each predicted pose with its steps.
pub fn people<'a>(req: &'a api::TrackRequest, answer: &'a api::TrackResponse) -> Vec<Person<'a>> {
    let poses: BTreeMap<&str, &api::Observation> =
        req.poses.iter().map(|o| (o.track_id.as_str(), o)).collect();
    answer
        .results
        .iter()
        .filter_map(|r| match (&r.result, poses.get(r.track_id.as_str())) {
            (Some(api::track_result::Result::Prediction(p)), Some(o)) => Some(Person {
                track_id: &r.track_id,
                x: o.x,
                y: o.y,
                yaw: o
                    .yaw
                    .unwrap_or_else(|| p.steps.first().map_or(0.0, |s| s.yaw)),
                steps: &p.steps,
            }),
            _ => None,
        })
        .collect()
}

/// The scene of one answered frame, in `frame_id`, at `stamp`.
pub fn scene(stamp: Timestamp, frame_id: &str, people: &[Person]) -> SceneUpdate {
    let ts = stamp;
    let entities = people
        .iter()
        .map(|p| {
            let mean: Vec<Point3> = std::iter::once(Point3 {
                x: p.x,
                y: p.y,
                z: 0.0,
            })
            .chain(p.steps.iter().map(|s| Point3 {
                x: s.x,
                y: s.y,
                z: 0.0,
            }))
            .collect();
            let mut lines = vec![line(line_primitive::Type::LineStrip, mean, blue(1.0), 0.05)];
            for s in p.steps {
                for (r, a) in [(s.region_radius_1sigma, 0.6), (s.region_radius_2sigma, 0.3)] {
                    let pts = ellipse_points(s, r, ELLIPSE_POINTS)
                        .into_iter()
                        .map(|(x, y)| Point3 { x, y, z: 0.0 })
                        .collect();
                    lines.push(line(line_primitive::Type::LineLoop, pts, blue(a), 0.02));
                }
            }
            SceneEntity {
                timestamp: Some(ts),
                frame_id: frame_id.into(),
                id: p.track_id.into(),
                lifetime: None,
                frame_locked: false,
                cylinders: vec![CylinderPrimitive {
                    pose: Some(at(p.x, p.y, PERSON_HEIGHT_M / 2.0, p.yaw)),
                    size: Some(FgVector3 {
                        x: PERSON_DIAMETER_M,
                        y: PERSON_DIAMETER_M,
                        z: PERSON_HEIGHT_M,
                    }),
                    bottom_scale: 1.0,
                    top_scale: 1.0,
                    color: Some(Color {
                        r: 1.0,
                        g: 0.6,
                        b: 0.1,
                        a: 0.8,
                    }),
                }],
                texts: vec![TextPrimitive {
                    pose: Some(at(p.x, p.y, PERSON_HEIGHT_M + 0.2, 0.0)),
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: Some(Color {
                        r: 1.0,
                        g: 1.0,
                        b: 1.0,
                        a: 1.0,
                    }),
                    text: p.track_id.into(),
                }],
                lines,
                ..SceneEntity::default()
            }
        })
        .collect();
    SceneUpdate {
        deletions: vec![SceneEntityDeletion {
            timestamp: Some(ts),
            r#type: scene_entity_deletion::Type::All as i32,
            id: String::new(),
        }],
        entities,
    }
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
        for (x, y) in ellipse_points(&s, 2.0, ELLIPSE_POINTS) {
            let (dx, dy) = (x - s.x, y - s.y);
            let m2 = (s.cov_yy * dx * dx - 2.0 * s.cov_xy * dx * dy + s.cov_xx * dy * dy) / det;
            assert!((m2.sqrt() - 2.0).abs() < 1e-9, "{}", m2.sqrt());
        }
    }

    #[test]
    fn timestamps_split_seconds_and_refuse_what_does_not_fit() {
        assert_eq!(timestamp(12.25), Timestamp::new(12, 250_000_000));
        assert_eq!(timestamp(-1.0), Timestamp::new(0, 0));
        assert_eq!(timestamp(f64::NAN), Timestamp::new(0, 0));
    }
}
