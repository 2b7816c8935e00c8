//! What the bridge publishes: `autoware_perception_msgs/PredictedObjects` (what Autoware's
//! planners read), `agent_path_prediction/PredictedPoses` (CoHAN's per-step poses with
//! covariance), `visualization_msgs/MarkerArray` (RViz, Foxglove) and, optionally,
//! `sensor_msgs/PointCloud2` (the people's predicted 2σ regions, for Nav2's obstacle layer).

use serde::{Deserialize, Serialize};

use super::{
    AccelWithCovariance, ColorRgba, Duration, Header, Point, Polygon, Pose, PoseWithCovariance,
    PoseWithCovarianceStamped, RosType, TwistStamped, TwistWithCovariance, Vector3,
};

/// `unique_identifier_msgs/UUID`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Uuid {
    pub uuid: [u8; 16],
}

/// `autoware_perception_msgs/ObjectClassification`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectClassification {
    pub label: u8,
    pub probability: f32,
}

/// `ObjectClassification.PEDESTRIAN`.
pub const PEDESTRIAN: u8 = 7;

/// `autoware_perception_msgs/PredictedPath`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictedPath {
    pub path: Vec<Pose>,
    pub time_step: Duration,
    pub confidence: f32,
}

/// `autoware_perception_msgs/PredictedObjectKinematics`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictedObjectKinematics {
    pub initial_pose_with_covariance: PoseWithCovariance,
    pub initial_twist_with_covariance: TwistWithCovariance,
    pub initial_acceleration_with_covariance: AccelWithCovariance,
    pub predicted_paths: Vec<PredictedPath>,
}

/// `autoware_perception_msgs/Shape`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Shape {
    pub r#type: u8,
    pub footprint: Polygon,
    pub dimensions: Vector3,
}

/// `Shape.CYLINDER`.
pub const CYLINDER: u8 = 1;

/// `autoware_perception_msgs/PredictedObject`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictedObject {
    pub object_id: Uuid,
    pub existence_probability: f32,
    pub classification: Vec<ObjectClassification>,
    pub kinematics: PredictedObjectKinematics,
    pub shape: Shape,
}

/// `autoware_perception_msgs/PredictedObjects`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictedObjects {
    pub header: Header,
    pub objects: Vec<PredictedObject>,
}

impl RosType for PredictedObjects {
    const PACKAGE: &'static str = "autoware_perception_msgs";
    const NAME: &'static str = "PredictedObjects";
}

/// `agent_path_prediction/PredictedPoses` (CoHAN): one person's predicted poses, each with its
/// covariance and time stamp.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PredictedPoses {
    pub id: i32,
    pub poses: Vec<PoseWithCovarianceStamped>,
    pub start_velocity: TwistStamped,
}

impl RosType for PredictedPoses {
    const PACKAGE: &'static str = "agent_path_prediction";
    const NAME: &'static str = "PredictedPoses";
}

/// `sensor_msgs/CompressedImage` (a Marker's texture; empty here).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/UVCoordinate`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    pub u: f32,
    pub v: f32,
}

/// `visualization_msgs/MeshFile`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    pub data: Vec<u8>,
}

/// `visualization_msgs/Marker` as of Humble (Jazzy's is the same).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    pub r#type: i32,
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRgba,
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    pub colors: Vec<ColorRgba>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UvCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

/// `Marker.LINE_STRIP`, `Marker.ADD`, `Marker.DELETEALL`.
pub const LINE_STRIP: i32 = 4;
pub const ADD: i32 = 0;
pub const DELETEALL: i32 = 3;

/// `visualization_msgs/MarkerArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

impl RosType for MarkerArray {
    const PACKAGE: &'static str = "visualization_msgs";
    const NAME: &'static str = "MarkerArray";
}

/// `sensor_msgs/PointField`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

/// `PointField.FLOAT32`.
pub const FLOAT32: u8 = 7;

/// `sensor_msgs/PointCloud2`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PointCloud2 {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    pub data: Vec<u8>,
    pub is_dense: bool,
}

impl RosType for PointCloud2 {
    const PACKAGE: &'static str = "sensor_msgs";
    const NAME: &'static str = "PointCloud2";
}
