//! The `.msg` texts of every type here, for bags: rosbag2 stores each channel's type as its
//! definition followed by every type it uses (`MSG: pkg/Name` sections), the `ros2msg` schema
//! encoding that `mcap-ros2-support`, Foxglove and `ros2 bag` read.

/// `(full name, fields)`; types are written fully qualified, so no section depends on a package
/// context.
const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec"),
    ("builtin_interfaces/Duration", "int32 sec\nuint32 nanosec"),
    (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id",
    ),
    (
        "std_msgs/ColorRGBA",
        "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    ),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z"),
    ("geometry_msgs/Point32", "float32 x\nfloat32 y\nfloat32 z"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z"),
    (
        "geometry_msgs/Quaternion",
        "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    ),
    (
        "geometry_msgs/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    ),
    (
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose pose\nfloat64[36] covariance",
    ),
    (
        "geometry_msgs/PoseWithCovarianceStamped",
        "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose",
    ),
    (
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    ),
    (
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist twist\nfloat64[36] covariance",
    ),
    (
        "geometry_msgs/TwistStamped",
        "std_msgs/Header header\ngeometry_msgs/Twist twist",
    ),
    (
        "geometry_msgs/Accel",
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
    ),
    (
        "geometry_msgs/AccelWithCovariance",
        "geometry_msgs/Accel accel\nfloat64[36] covariance",
    ),
    ("geometry_msgs/Polygon", "geometry_msgs/Point32[] points"),
    (
        "spencer_tracking_msgs/TrackedPerson",
        "uint64 track_id\nbool is_occluded\nbool is_matched\nuint64 detection_id\n\
         builtin_interfaces/Duration age\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist",
    ),
    (
        "spencer_tracking_msgs/TrackedPersons",
        "std_msgs/Header header\nspencer_tracking_msgs/TrackedPerson[] tracks",
    ),
    (
        "people_msgs/Person",
        "string name\ngeometry_msgs/Point position\ngeometry_msgs/Point velocity\n\
         float64 reliability\nstring[] tagnames\nstring[] tags",
    ),
    (
        "people_msgs/People",
        "std_msgs/Header header\npeople_msgs/Person[] people",
    ),
    ("unique_identifier_msgs/UUID", "uint8[16] uuid"),
    (
        "autoware_perception_msgs/ObjectClassification",
        "uint8 UNKNOWN=0\nuint8 PEDESTRIAN=7\nuint8 label\nfloat32 probability",
    ),
    (
        "autoware_perception_msgs/PredictedPath",
        "geometry_msgs/Pose[] path\nbuiltin_interfaces/Duration time_step\nfloat32 confidence",
    ),
    (
        "autoware_perception_msgs/PredictedObjectKinematics",
        "geometry_msgs/PoseWithCovariance initial_pose_with_covariance\n\
         geometry_msgs/TwistWithCovariance initial_twist_with_covariance\n\
         geometry_msgs/AccelWithCovariance initial_acceleration_with_covariance\n\
         autoware_perception_msgs/PredictedPath[] predicted_paths",
    ),
    (
        "autoware_perception_msgs/Shape",
        "uint8 BOUNDING_BOX=0\nuint8 CYLINDER=1\nuint8 POLYGON=2\nuint8 type\n\
         geometry_msgs/Polygon footprint\ngeometry_msgs/Vector3 dimensions",
    ),
    (
        "autoware_perception_msgs/PredictedObject",
        "unique_identifier_msgs/UUID object_id\nfloat32 existence_probability\n\
         autoware_perception_msgs/ObjectClassification[] classification\n\
         autoware_perception_msgs/PredictedObjectKinematics kinematics\n\
         autoware_perception_msgs/Shape shape",
    ),
    (
        "autoware_perception_msgs/PredictedObjects",
        "std_msgs/Header header\nautoware_perception_msgs/PredictedObject[] objects",
    ),
    (
        "agent_path_prediction/PredictedPoses",
        "int32 id\ngeometry_msgs/PoseWithCovarianceStamped[] poses\n\
         geometry_msgs/TwistStamped start_velocity",
    ),
    (
        "sensor_msgs/CompressedImage",
        "std_msgs/Header header\nstring format\nuint8[] data",
    ),
    (
        "sensor_msgs/PointField",
        "uint8 FLOAT32=7\nstring name\nuint32 offset\nuint8 datatype\nuint32 count",
    ),
    (
        "sensor_msgs/PointCloud2",
        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n\
         bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense",
    ),
    ("visualization_msgs/UVCoordinate", "float32 u\nfloat32 v"),
    (
        "visualization_msgs/MeshFile",
        "string filename\nuint8[] data",
    ),
    (
        "visualization_msgs/Marker",
        "int32 LINE_STRIP=4\nint32 ADD=0\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\n\
         int32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\n\
         std_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\n\
         geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n\
         sensor_msgs/CompressedImage texture\nvisualization_msgs/UVCoordinate[] uv_coordinates\n\
         string text\nstring mesh_resource\nvisualization_msgs/MeshFile mesh_file\n\
         bool mesh_use_embedded_materials",
    ),
    (
        "visualization_msgs/MarkerArray",
        "visualization_msgs/Marker[] markers",
    ),
];

fn fields(name: &str) -> Option<&'static str> {
    DEFINITIONS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, f)| *f)
}

/// The types a definition's fields use (`pkg/Name`, arrays stripped), in order.
fn uses(fields: &str) -> Vec<&str> {
    fields
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .filter(|t| t.contains('/'))
        .map(|t| t.split('[').next().unwrap_or(t))
        .collect()
}

/// The schema text of `pkg/msg/Name` (or `pkg/Name`): its fields, then each type it uses
/// (depth first, once), as rosbag2 writes it. `None` for a type not defined here.
pub fn schema(name: &str) -> Option<String> {
    let short = name.replace("/msg/", "/");
    let root = fields(&short)?;
    let mut out = root.to_string();
    let mut seen = vec![short.clone()];
    let mut todo: Vec<&str> = uses(root).into_iter().rev().collect();
    while let Some(t) = todo.pop() {
        if seen.iter().any(|s| s == t) {
            continue;
        }
        seen.push(t.to_string());
        let f = fields(t)?;
        out.push_str("\n================================================================================\nMSG: ");
        out.push_str(t);
        out.push('\n');
        out.push_str(f);
        todo.extend(uses(f).into_iter().rev());
    }
    out.push('\n');
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_used_type_is_defined_and_sections_appear_once() {
        for (name, f) in DEFINITIONS {
            for t in uses(f) {
                assert!(fields(t).is_some(), "{name} uses undefined {t}");
            }
            let s = schema(name).unwrap_or_default();
            assert!(!s.is_empty(), "{name}");
        }
        let s = schema("autoware_perception_msgs/msg/PredictedObjects").unwrap_or_default();
        assert_eq!(s.matches("MSG: geometry_msgs/Vector3\n").count(), 1);
        assert!(s.contains("MSG: unique_identifier_msgs/UUID\nuint8[16] uuid"));
        assert!(s.starts_with("std_msgs/Header header\n"));
    }
}
