//! From the server's answer to what ROS 2 planners and viewers read: `PredictedObjects` (each
//! person a pedestrian with the mean path and, when asked, every sample as a path),
//! `PredictedPoses` (each step's pose with its covariance) and a `MarkerArray` (mean paths and
//! the fitted 1σ / 2σ regions as ellipses). Every output carries the input's stamp and frame.

use sha2::{Digest, Sha256};
use tpose_api::{self as api, track_result::Result as R};

use crate::grid;
use crate::msg::output::{
    CYLINDER, DELETEALL, Marker, MarkerArray, ObjectClassification, PEDESTRIAN, PointCloud2,
    PredictedObject, PredictedObjectKinematics, PredictedObjects, PredictedPath, PredictedPoses,
    Shape, Uuid,
};
use crate::msg::{
    Covariance, Duration, Header, Point, Pose, PoseWithCovariance, PoseWithCovarianceStamped,
    Quaternion, Time, TwistStamped, Vector3,
};
use crate::session::{InputFrame, Session};

/// A pedestrian's shape for planners: a cylinder 0.5 m across, 1.7 m tall.
pub use tpose_scene::{PERSON_DIAMETER_M, PERSON_HEIGHT_M};

/// The outputs of one answered frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Outputs {
    pub objects: PredictedObjects,
    pub poses: Vec<PredictedPoses>,
    pub markers: MarkerArray,
    /// The people's 2σ regions as points, when a cloud is configured ([`crate::cloud`]).
    pub cloud: Option<PointCloud2>,
    /// The people as a Foxglove scene, when asked for ([`crate::scene`]; bags only).
    pub scene: Option<foxglove::schemas::SceneUpdate>,
}

/// What a frame's outputs hold besides the mean paths.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OutputOptions {
    /// Each sample as a path of PredictedObjects too.
    pub samples_as_paths: bool,
    /// A cloud of the 2σ regions up to this horizon (s); none when `None`.
    pub cloud_horizon_s: Option<f64>,
    /// The Foxglove scene too.
    pub scene: bool,
}

/// A stable UUID for a track id (the first 16 bytes of its SHA-256).
pub fn track_uuid(track_id: &str) -> Uuid {
    let d = Sha256::digest(track_id.as_bytes());
    let mut uuid = [0u8; 16];
    uuid.copy_from_slice(&d[..16]);
    Uuid { uuid }
}

/// CoHAN's `int32 id`: the tracker's number when it fits, else 31 bits of the UUID.
pub fn track_number(track_id: &str) -> i32 {
    track_id.parse::<i32>().unwrap_or_else(|_| {
        let u = track_uuid(track_id).uuid;
        i32::from_le_bytes([u[0], u[1], u[2], u[3] & 0x7f])
    })
}

fn pose(x: f64, y: f64, yaw: f64) -> Pose {
    Pose {
        position: Point { x, y, z: 0.0 },
        orientation: Quaternion::from_yaw(yaw),
    }
}

/// A step's covariance as ROS's 6×6 (x, y, z, roll, pitch, yaw), row-major.
fn covariance(s: &api::PredictedStep) -> Covariance {
    let mut c = [0.0; 36];
    c[0] = s.cov_xx;
    c[1] = s.cov_xy;
    c[6] = s.cov_xy;
    c[7] = s.cov_yy;
    c[35] = s.yaw_spread * s.yaw_spread;
    Covariance(c)
}

fn duration(s: f64) -> Duration {
    Time::from_secs(s).unwrap_or_default()
}

/// The outputs for `frame` answered by `answer`; tracks answered with an error are left out.
/// Paths and markers hold the server's steps moved onto `stamp + i · dt` ([`grid`]), where a
/// path says its poses are; `PredictedPoses` keeps the server's steps, each with its own stamp.
/// `session` (the one that made the frame's request) gives each track's observed velocity.
pub fn outputs(
    frame: &InputFrame,
    answer: &api::TrackResponse,
    options: OutputOptions,
    session: &Session,
) -> Outputs {
    let samples_as_paths = options.samples_as_paths;
    let header = Header {
        stamp: frame.time,
        frame_id: frame.frame_id.clone(),
    };
    let mut out = Outputs {
        objects: PredictedObjects {
            header: header.clone(),
            objects: Vec::new(),
        },
        poses: Vec::new(),
        markers: MarkerArray {
            markers: vec![Marker {
                header: header.clone(),
                action: DELETEALL,
                ..Marker::default()
            }],
        },
        cloud: None,
        scene: None,
    };
    let mut regions = Vec::new();
    let mut people = Vec::new();
    for r in &answer.results {
        let Some(R::Prediction(p)) = &r.result else {
            continue;
        };
        let Some(now) = frame.persons.iter().find(|q| q.id == r.track_id) else {
            continue;
        };
        let yaw0 = now
            .yaw
            .or_else(|| p.steps.first().map(|s| s.yaw))
            .unwrap_or(0.0);
        let start = pose(now.x, now.y, yaw0);
        let stamp = frame.stamp();
        let mean = grid::on_stamp_grid(stamp, (now.x, now.y, yaw0), &p.steps, p.dt);
        // The observed velocity; on a track's first frame, the mean's first step.
        let [vx, vy] = session.velocity(&r.track_id).unwrap_or_else(|| {
            mean.first()
                .map_or([0.0; 2], |s| [(s.x - now.x) / p.dt, (s.y - now.y) / p.dt])
        });
        let velocity = Vector3 {
            x: vx,
            y: vy,
            z: 0.0,
        };
        // Paths begin at the observed pose, one step of dt apart, as Autoware's do.
        let path = |steps: &mut dyn Iterator<Item = Pose>| -> Vec<Pose> {
            std::iter::once(start).chain(steps).collect()
        };
        let mut paths = vec![PredictedPath {
            path: path(&mut mean.iter().map(|s| pose(s.x, s.y, s.yaw))),
            time_step: duration(p.dt),
            confidence: 1.0,
        }];
        if samples_as_paths && !p.samples.is_empty() {
            let c = 1.0 / p.samples.len() as f32;
            paths.extend(p.samples.iter().map(|s| {
                let poses = grid::poses_on_stamp_grid(stamp, (now.x, now.y, yaw0), &s.poses, p.dt);
                PredictedPath {
                    path: path(&mut poses.into_iter().map(|(x, y, yaw)| pose(x, y, yaw))),
                    time_step: duration(p.dt),
                    confidence: c,
                }
            }));
        }
        out.objects.objects.push(PredictedObject {
            object_id: track_uuid(&r.track_id),
            existence_probability: 1.0,
            classification: vec![ObjectClassification {
                label: PEDESTRIAN,
                probability: 1.0,
            }],
            kinematics: PredictedObjectKinematics {
                initial_pose_with_covariance: PoseWithCovariance {
                    pose: start,
                    covariance: Covariance::default(),
                },
                initial_twist_with_covariance: crate::msg::TwistWithCovariance {
                    twist: crate::msg::Twist {
                        linear: velocity,
                        angular: Vector3::default(),
                    },
                    covariance: Covariance::default(),
                },
                predicted_paths: paths,
                ..PredictedObjectKinematics::default()
            },
            shape: Shape {
                r#type: CYLINDER,
                footprint: Default::default(),
                dimensions: Vector3 {
                    x: PERSON_DIAMETER_M,
                    y: PERSON_DIAMETER_M,
                    z: PERSON_HEIGHT_M,
                },
            },
        });
        out.poses.push(PredictedPoses {
            id: track_number(&r.track_id),
            poses: p
                .steps
                .iter()
                .map(|s| PoseWithCovarianceStamped {
                    header: Header {
                        stamp: Time::from_secs(s.t).unwrap_or_default(),
                        frame_id: frame.frame_id.clone(),
                    },
                    pose: PoseWithCovariance {
                        pose: pose(s.x, s.y, s.yaw),
                        covariance: covariance(s),
                    },
                })
                .collect(),
            start_velocity: TwistStamped {
                header: header.clone(),
                twist: crate::msg::Twist {
                    linear: velocity,
                    angular: Vector3::default(),
                },
            },
        });
        crate::markers::markers(&mut out.markers, &header, &r.track_id, start, &mean);
        people.push((r.track_id.as_str(), (now.x, now.y, yaw0)));
        regions.push(mean);
    }
    if options.scene {
        let people: Vec<crate::scene::Person> = people
            .iter()
            .zip(&regions)
            .map(|(&(track_id, (x, y, yaw)), steps)| crate::scene::Person {
                track_id,
                x,
                y,
                yaw,
                steps,
            })
            .collect();
        out.scene = Some(crate::scene::scene(frame.time, &frame.frame_id, &people));
    }
    out.cloud = options
        .cloud_horizon_s
        .map(|h| crate::cloud::cloud(&header, frame.stamp(), &regions, h));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_stable_and_numbers_kept_when_they_fit() {
        assert_eq!(track_uuid("7"), track_uuid("7"));
        assert_ne!(track_uuid("7"), track_uuid("8"));
        assert_eq!(track_number("42"), 42);
        assert!(track_number("alice") >= 0);
    }
}
