"""Robot bags by independent tools: PyPI `rosbags` writes, `mcap-ros2-support` reads.

Usage:
  ros2_bag.py write DATA_FILE FRAMES BAG_DIR [OFFSET_NS]   the first FRAMES frames of an
      ETH/UCY file as spencer_tracking_msgs/TrackedPersons on /tracked_persons in a rosbag2 bag
      (MCAP storage), stamped from the epoch ros2_peer.py uses, OFFSET_NS (default 0) later
      (ros2_peer.py's 200 ms puts them off the model's grid), yaw unknown (SPENCER's 99999).
  ros2_bag.py read BAG.mcap OUT_JSON           every message of a predictions bag decoded from the
      bag's own ros2msg schemas; writes per topic the message count, and for each
      PredictedObjects stamp the objects' mean paths (after their start pose), and the
      foxglove.SceneUpdate entities (decoded by mcap-protobuf-support from the file's schema).
Exits non-zero on failure.
"""
import json
import sys
from pathlib import Path

SPENCER = {
    "spencer_tracking_msgs/msg/TrackedPerson": """uint64 track_id
bool is_occluded
bool is_matched
uint64 detection_id
builtin_interfaces/Duration age
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
""",
    "spencer_tracking_msgs/msg/TrackedPersons": """std_msgs/Header header
spencer_tracking_msgs/TrackedPerson[] tracks
""",
}


def write(data, n, bag_dir, offset_ns=0):
    import numpy as np
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in SPENCER.items():
        ts.register(get_types_from_msg(text, name))
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Duration = T["builtin_interfaces/msg/Duration"]
    Point, Quat, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Pose"]
    PwC, Vec3 = T["geometry_msgs/msg/PoseWithCovariance"], T["geometry_msgs/msg/Vector3"]
    Twist, TwC = T["geometry_msgs/msg/Twist"], T["geometry_msgs/msg/TwistWithCovariance"]
    Person, Persons = T["spencer_tracking_msgs/msg/TrackedPerson"], T["spencer_tracking_msgs/msg/TrackedPersons"]

    by = {}
    with open(data) as f:
        for line in f:
            if line.strip():
                fr, p, x, y = line.split()
                by.setdefault(int(float(fr)), []).append((int(float(p)), float(x), float(y)))
    cov = np.zeros(36)
    cov[35] = 99999.0
    with Writer(Path(bag_dir), version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/tracked_persons", "spencer_tracking_msgs/msg/TrackedPersons", typestore=ts)
        for k in sorted(by)[:n]:
            ns = 1_700_000_000 * 10**9 + k * 40_000_000 + offset_ns
            sec, nanosec = divmod(ns, 10**9)
            tracks = [
                Person(track_id=p, is_occluded=False, is_matched=True, detection_id=p, age=Duration(sec=0, nanosec=0),
                       pose=PwC(pose=Pose(position=Point(x=x, y=y, z=0.0), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)),
                                covariance=cov.copy()),
                       twist=TwC(twist=Twist(linear=Vec3(x=0.0, y=0.0, z=0.0), angular=Vec3(x=0.0, y=0.0, z=0.0)),
                                 covariance=np.zeros(36)))
                for p, x, y in by[k]
            ]
            msg = Persons(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id="map"), tracks=tracks)
            w.write(conn, ns, ts.serialize_cdr(msg, "spencer_tracking_msgs/msg/TrackedPersons"))


def read(bag, out):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
    from mcap_ros2.decoder import DecoderFactory

    counts, paths, kinds, scenes = {}, {}, {}, {}
    with open(bag, "rb") as f:
        # The Foxglove scene decodes from the FileDescriptorSet the file carries (protobuf).
        reader = make_reader(f, decoder_factories=[DecoderFactory(), ProtobufDecoderFactory()])
        for schema, channel, message, m in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            kinds[channel.topic] = schema.name
            if schema.name == "autoware_perception_msgs/msg/PredictedObjects":
                key = f"{m.header.stamp.sec}.{m.header.stamp.nanosec:09d}"
                paths[key] = [
                    [[p.position.x, p.position.y] for p in o.kinematics.predicted_paths[0].path[1:]]
                    for o in m.objects
                    if [c.label for c in o.classification] == [7]
                ]
            if schema.name == "foxglove.SceneUpdate":
                assert [d.type for d in m.deletions] == [1], "a SceneUpdate starts by deleting ALL"
                for e in m.entities:
                    key = f"{e.timestamp.seconds}.{e.timestamp.nanos:09d}"
                    scenes.setdefault(key, []).append({
                        "id": e.id, "frame_id": e.frame_id,
                        "person": [e.cylinders[0].pose.position.x, e.cylinders[0].pose.position.y],
                        "label": e.texts[0].text,
                        "mean": [[p.x, p.y] for p in e.lines[0].points[1:]],
                        "ellipses": len(e.lines) - 1,
                    })
            if schema.name == "visualization_msgs/msg/MarkerArray":
                assert m.markers and m.markers[0].action == 3, "a MarkerArray starts with DELETEALL"
    with open(out, "w") as f:
        json.dump({"counts": counts, "types": kinds, "paths": paths, "scenes": scenes}, f)


if __name__ == "__main__":
    if sys.argv[1] == "write":
        write(sys.argv[2], int(sys.argv[3]), sys.argv[4], int(sys.argv[5]) if len(sys.argv) > 5 else 0)
    elif sys.argv[1] == "read":
        read(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
