//! The predicted people as a `foxglove.SceneUpdate` (the Foxglove SDK's own schema), which
//! Foxglove and Lichtblick draw with no layout work: per person an entity named by its track id,
//! a cylinder at the observed pose with its id above it, the mean path as a line and each step's
//! 1σ and 2σ regions as ellipses (the paths' steps, on the message's `stamp + i · dt`). Each
//! update first deletes every entity, so people who left the frame leave the scene.

use foxglove::schemas::{
    Color, CylinderPrimitive, LinePrimitive, Point3, Pose as FgPose, Quaternion as FgQuaternion,
    SceneEntity, SceneEntityDeletion, SceneUpdate, TextPrimitive, Timestamp, Vector3 as FgVector3,
    line_primitive, scene_entity_deletion,
};
use tpose_api as api;

use crate::answer::{PERSON_DIAMETER_M, PERSON_HEIGHT_M};
use crate::markers::ellipse;
use crate::msg::Time;

/// The topic of the scene in a predictions bag.
pub const SCENE_TOPIC: &str = "/tpose/scene";

fn timestamp(t: Time) -> Timestamp {
    Timestamp::new(u32::try_from(t.sec).unwrap_or(0), t.nanosec)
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

/// The scene of one answered frame, in `frame_id`, at `stamp`.
pub fn scene(stamp: Time, frame_id: &str, people: &[Person]) -> SceneUpdate {
    let ts = timestamp(stamp);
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
                    let pts = ellipse(s, r)
                        .into_iter()
                        .map(|q| Point3 {
                            x: q.x,
                            y: q.y,
                            z: 0.0,
                        })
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
