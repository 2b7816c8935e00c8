"""An independent ROS 2 peer for the bridge: Cyclone DDS (PyPI `cyclonedds`, the DDS that ROS 2
ships) with the ROS 2 types declared here, by their ROS 2 DDS names, as rmw_cyclonedds puts them
on the wire (final structs, plain CDR).

Usage: ros2_peer.py SERVER_HOST:PORT DATA_FILE FRAMES SUMMARY_JSON

Publishes the first FRAMES frames of an ETH/UCY file as spencer_tracking_msgs/TrackedPersons on
/tracked_persons at 2.5 Hz (best effort, as trackers do), receives the bridge's PredictedObjects
on /tpose/predicted_objects and MarkerArray on /tpose/markers, and checks them against the
server's own answers to the same frames on a Track stream of its own (mean rollout: the same
answer for the same history). The stamps lie 0.2 s off the model's 0.4 s grid, as a real
tracker's do: a path's pose i must be the server's mean at stamp + i · time_step (interpolated
here, independently, between the observed pose and the server's steps), and initial_twist the
observed velocity. Reports the paths' ADE against the data's true positions at those times, for
the bridge's paths and for the server's steps read as if they lay there. Writes a summary and
exits non-zero on any mismatch.
"""
import hashlib
import json
import math
import queue
import sys
import time
from dataclasses import dataclass, field

import cyclonedds.idl.annotations as annotate
from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint8, uint32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

CDR1 = Policy.DataRepresentation(use_cdrv0_representation=True, use_xcdrv2_representation=False)


def ros(pkg, name):
    return f"{pkg}::msg::dds_::{name}_"


@dataclass
@annotate.final
class Time(IdlStruct, typename=ros("builtin_interfaces", "Time")):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
@annotate.final
class Duration(IdlStruct, typename=ros("builtin_interfaces", "Duration")):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
@annotate.final
class Header(IdlStruct, typename=ros("std_msgs", "Header")):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
@annotate.final
class Point(IdlStruct, typename=ros("geometry_msgs", "Point")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Vector3(IdlStruct, typename=ros("geometry_msgs", "Vector3")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
@annotate.final
class Point32(IdlStruct, typename=ros("geometry_msgs", "Point32")):
    x: float32 = 0.0
    y: float32 = 0.0
    z: float32 = 0.0


@dataclass
@annotate.final
class Polygon(IdlStruct, typename=ros("geometry_msgs", "Polygon")):
    points: sequence[Point32] = field(default_factory=list)


@dataclass
@annotate.final
class Quaternion(IdlStruct, typename=ros("geometry_msgs", "Quaternion")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
@annotate.final
class Pose(IdlStruct, typename=ros("geometry_msgs", "Pose")):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
@annotate.final
class PoseWithCovariance(IdlStruct, typename=ros("geometry_msgs", "PoseWithCovariance")):
    pose: Pose = field(default_factory=Pose)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@annotate.final
class Twist(IdlStruct, typename=ros("geometry_msgs", "Twist")):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
@annotate.final
class TwistWithCovariance(IdlStruct, typename=ros("geometry_msgs", "TwistWithCovariance")):
    twist: Twist = field(default_factory=Twist)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@annotate.final
class Accel(IdlStruct, typename=ros("geometry_msgs", "Accel")):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
@annotate.final
class AccelWithCovariance(IdlStruct, typename=ros("geometry_msgs", "AccelWithCovariance")):
    accel: Accel = field(default_factory=Accel)
    covariance: array[float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
@annotate.final
class TrackedPerson(IdlStruct, typename=ros("spencer_tracking_msgs", "TrackedPerson")):
    track_id: uint64 = 0
    is_occluded: bool = False
    is_matched: bool = True
    detection_id: uint64 = 0
    age: Duration = field(default_factory=Duration)
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
@annotate.final
class TrackedPersons(IdlStruct, typename=ros("spencer_tracking_msgs", "TrackedPersons")):
    header: Header = field(default_factory=Header)
    tracks: sequence[TrackedPerson] = field(default_factory=list)


@dataclass
@annotate.final
class UUID(IdlStruct, typename="unique_identifier_msgs::msg::dds_::UUID_"):
    uuid: array[uint8, 16] = field(default_factory=lambda: [0] * 16)


@dataclass
@annotate.final
class ObjectClassification(IdlStruct, typename=ros("autoware_perception_msgs", "ObjectClassification")):
    label: uint8 = 0
    probability: float32 = 0.0


@dataclass
@annotate.final
class PredictedPath(IdlStruct, typename=ros("autoware_perception_msgs", "PredictedPath")):
    path: sequence[Pose] = field(default_factory=list)
    time_step: Duration = field(default_factory=Duration)
    confidence: float32 = 0.0


@dataclass
@annotate.final
class PredictedObjectKinematics(IdlStruct, typename=ros("autoware_perception_msgs", "PredictedObjectKinematics")):
    initial_pose_with_covariance: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    initial_twist_with_covariance: TwistWithCovariance = field(default_factory=TwistWithCovariance)
    initial_acceleration_with_covariance: AccelWithCovariance = field(default_factory=AccelWithCovariance)
    predicted_paths: sequence[PredictedPath] = field(default_factory=list)


@dataclass
@annotate.final
class Shape(IdlStruct, typename=ros("autoware_perception_msgs", "Shape")):
    type: uint8 = 0
    footprint: Polygon = field(default_factory=Polygon)
    dimensions: Vector3 = field(default_factory=Vector3)


@dataclass
@annotate.final
class PredictedObject(IdlStruct, typename=ros("autoware_perception_msgs", "PredictedObject")):
    object_id: UUID = field(default_factory=UUID)
    existence_probability: float32 = 0.0
    classification: sequence[ObjectClassification] = field(default_factory=list)
    kinematics: PredictedObjectKinematics = field(default_factory=PredictedObjectKinematics)
    shape: Shape = field(default_factory=Shape)


@dataclass
@annotate.final
class PredictedObjects(IdlStruct, typename=ros("autoware_perception_msgs", "PredictedObjects")):
    header: Header = field(default_factory=Header)
    objects: sequence[PredictedObject] = field(default_factory=list)


@dataclass
@annotate.final
class ColorRGBA(IdlStruct, typename=ros("std_msgs", "ColorRGBA")):
    r: float32 = 0.0
    g: float32 = 0.0
    b: float32 = 0.0
    a: float32 = 0.0


@dataclass
@annotate.final
class CompressedImage(IdlStruct, typename=ros("sensor_msgs", "CompressedImage")):
    header: Header = field(default_factory=Header)
    format: str = ""
    data: sequence[uint8] = field(default_factory=list)


@dataclass
@annotate.final
class UVCoordinate(IdlStruct, typename=ros("visualization_msgs", "UVCoordinate")):
    u: float32 = 0.0
    v: float32 = 0.0


@dataclass
@annotate.final
class MeshFile(IdlStruct, typename=ros("visualization_msgs", "MeshFile")):
    filename: str = ""
    data: sequence[uint8] = field(default_factory=list)


@dataclass
@annotate.final
class Marker(IdlStruct, typename=ros("visualization_msgs", "Marker")):
    header: Header = field(default_factory=Header)
    ns: str = ""
    id: int32 = 0
    type: int32 = 0
    action: int32 = 0
    pose: Pose = field(default_factory=Pose)
    scale: Vector3 = field(default_factory=Vector3)
    color: ColorRGBA = field(default_factory=ColorRGBA)
    lifetime: Duration = field(default_factory=Duration)
    frame_locked: bool = False
    points: sequence[Point] = field(default_factory=list)
    colors: sequence[ColorRGBA] = field(default_factory=list)
    texture_resource: str = ""
    texture: CompressedImage = field(default_factory=CompressedImage)
    uv_coordinates: sequence[UVCoordinate] = field(default_factory=list)
    text: str = ""
    mesh_resource: str = ""
    mesh_file: MeshFile = field(default_factory=MeshFile)
    mesh_use_embedded_materials: bool = False


@dataclass
@annotate.final
class MarkerArray(IdlStruct, typename=ros("visualization_msgs", "MarkerArray")):
    markers: sequence[Marker] = field(default_factory=list)


@dataclass
@annotate.final
class PointField(IdlStruct, typename=ros("sensor_msgs", "PointField")):
    name: str = ""
    offset: uint32 = 0
    datatype: uint8 = 0
    count: uint32 = 0


@dataclass
@annotate.final
class PointCloud2(IdlStruct, typename=ros("sensor_msgs", "PointCloud2")):
    header: Header = field(default_factory=Header)
    height: uint32 = 0
    width: uint32 = 0
    fields: sequence[PointField] = field(default_factory=list)
    is_bigendian: bool = False
    point_step: uint32 = 0
    row_step: uint32 = 0
    data: sequence[uint8] = field(default_factory=list)
    is_dense: bool = False


# Stamps 0.2 s after the model's 0.4 s grid (multiples of 0.4 s from 0).
OFF_GRID_NS = 200_000_000


def positions(path):
    """Every frame's people: {frame number: {person: (x, y)}}."""
    by = {}
    with open(path) as f:
        for line in f:
            if line.strip():
                fr, p, x, y = line.split()
                by.setdefault(int(float(fr)), {})[int(float(p))] = (float(x), float(y))
    return by


def frames(by, n):
    keys = sorted(by)[:n]
    # ETH/UCY: 10 frames = 0.4 s, i.e. 40 ms a frame; stamps from a robot-like epoch start, off
    # the grid, as (sec, nanosec) and as the seconds the bridge makes of them.
    out = []
    for k in keys:
        ns = 1_700_000_000 * 10**9 + k * 40_000_000 + OFF_GRID_NS
        sec, nanosec = divmod(ns, 10**9)
        out.append(((sec, nanosec), sec + nanosec * 1e-9, k, [(p, x, y) for p, (x, y) in by[k].items()]))
    return out


def server_answers(addr, fr):
    """The server's own answers, on a stream of its own, to the frames the bridge will send:
    {stamp key: {track id: (dt, [(t, x, y) of each step])}}."""
    import grpc
    from tpose_stubs import pb, rpc

    stub = rpc.PredictorStub(grpc.insecure_channel(addr))
    opts = pb.PredictionOptions(mode=pb.ROLLOUT_MODE_MEAN, return_samples=False)
    live = set()
    reqs = []
    for _, t, _, persons in fr:
        now = {str(p) for p, _, _ in persons}
        reqs.append(pb.TrackRequest(
            options=opts, stamp=t, frame_id="map",
            poses=[pb.Observation(track_id=str(p), x=x, y=y) for p, x, y in persons],
            ended_track_ids=sorted(live - now)))
        live = now
    # One frame in flight, as the bridge sends them (frames sent ahead would be coalesced).
    q = queue.Queue()
    answers = stub.Track(iter(q.get, None))
    out = {}
    for (stamp, _, _, _), req in zip(fr, reqs):
        q.put(req)
        r = next(answers)
        out[stamp] = {
            res.track_id: (res.prediction.dt, [(s.t, s.x, s.y) for s in res.prediction.steps])
            for res in r.results if res.HasField("prediction")
        }
    q.put(None)
    return out


def on_stamp_grid(stamp, start, dt, steps):
    """The mean at stamp + i · dt, i = 1..n: linear in time between the observed pose at the
    stamp and the server's steps, along the last two past the last."""
    knots = [(stamp, start[0], start[1])] + [s for s in steps if s[0] > stamp]
    out = []
    for i in range(1, len(steps) + 1):
        t = stamp + i * dt
        j = next((j for j, k in enumerate(knots) if k[0] >= t), len(knots) - 1)
        j = min(max(j, 1), len(knots) - 1)
        (ta, xa, ya), (tb, xb, yb) = knots[j - 1], knots[j]
        u = (t - ta) / (tb - ta) if tb > ta else 0.0
        out.append((xa + (xb - xa) * u, ya + (yb - ya) * u))
    return out


# The bridge runs with cloud_topic=/tpose/people_cloud and cloud_horizon_s=2 (interop.rs).
CLOUD_HORIZON_S = 2.0
CLOUD_POINTS_PER_STEP = 25  # the centre and 3 rings of 8


def check_cloud(m, centres, t, problems):
    """The cloud of one frame: x, y, z float32; per person (in the objects' order) and step
    within the horizon, the step's centre on the path, then rings around it (each ring's
    points average to the centre), at z = 0.85 m. Returns 1 when checked."""
    import struct
    if m is None:
        problems.append(f"no PointCloud2 for stamp {t}")
        return 0
    if m.header.frame_id != "map" or [f.name for f in m.fields] != ["x", "y", "z"] or m.point_step != 12:
        problems.append(f"{t}: cloud layout {m.header.frame_id!r} {[f.name for f in m.fields]} {m.point_step}")
        return 0
    if m.width != len(centres) * CLOUD_POINTS_PER_STEP:
        problems.append(f"{t}: {m.width} points for {len(centres)} steps")
        return 0
    pts = list(struct.iter_unpack("<fff", bytes(m.data)))
    for i, (cx, cy) in enumerate(centres):
        block = pts[i * CLOUD_POINTS_PER_STEP:(i + 1) * CLOUD_POINTS_PER_STEP]
        if math.hypot(block[0][0] - cx, block[0][1] - cy) > 1e-3 or any(abs(p[2] - 0.85) > 1e-6 for p in block):
            problems.append(f"{t}: a cloud step's centre {block[0]} is not the path's {(cx, cy)}")
            return 0
        for r in range(3):
            ring = block[1 + 8 * r:9 + 8 * r]
            mx, my = sum(p[0] for p in ring) / 8, sum(p[1] for p in ring) / 8
            if math.hypot(mx - cx, my - cy) > 1e-3:
                problems.append(f"{t}: a ring is not centred on its step")
                return 0
    return 1


def uuid_of(track_id):
    return bytes(hashlib.sha256(track_id.encode()).digest()[:16])


def main():
    addr, data, n, summary_path = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    by = positions(data)
    fr = frames(by, n)
    dp = DomainParticipant(0)
    best_effort = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10), CDR1)
    reliable = Qos(Policy.Reliability.Reliable(max_blocking_time=1_000_000_000), Policy.History.KeepLast(100), CDR1)
    writer = DataWriter(dp, Topic(dp, "rt/tracked_persons", TrackedPersons), qos=best_effort)
    objects = DataReader(dp, Topic(dp, "rt/tpose/predicted_objects", PredictedObjects), qos=reliable)
    markers = DataReader(dp, Topic(dp, "rt/tpose/markers", MarkerArray), qos=reliable)
    clouds = DataReader(dp, Topic(dp, "rt/tpose/people_cloud", PointCloud2), qos=reliable)

    # Discovery: wait until the bridge's reader and writers are matched.
    deadline = time.time() + 30
    while time.time() < deadline:
        if (writer.get_matched_subscriptions() and objects.get_matched_publications()
                and markers.get_matched_publications() and clouds.get_matched_publications()):
            break
        time.sleep(0.1)
    else:
        sys.exit("discovery: the bridge was not matched within 30 s")
    time.sleep(0.5)

    got_objects, got_markers, got_clouds = {}, {}, {}

    def drain():
        for m in objects.take(N=100):
            if isinstance(m, PredictedObjects):
                got_objects[(m.header.stamp.sec, m.header.stamp.nanosec)] = m
        for m in markers.take(N=100):
            if isinstance(m, MarkerArray) and m.markers:
                h = m.markers[0].header
                got_markers[(h.stamp.sec, h.stamp.nanosec)] = m
        for m in clouds.take(N=100):
            if isinstance(m, PointCloud2):
                got_clouds[(m.header.stamp.sec, m.header.stamp.nanosec)] = m

    for (sec, nanosec), _, _, persons in fr:
        msg = TrackedPersons(
            header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id="map"),
            tracks=[TrackedPerson(
                track_id=p, detection_id=p,
                # Orientation unknown (SPENCER's convention): the server takes yaw from motion.
                pose=PoseWithCovariance(pose=Pose(position=Point(x=x, y=y)),
                                        covariance=[0.0] * 35 + [99999.0]))
                for p, x, y in persons])
        writer.write(msg)
        time.sleep(0.4)
        drain()
    end = time.time() + 5
    while time.time() < end and len(got_objects) < len(fr):
        drain()
        time.sleep(0.1)

    truth = server_answers(addr, fr)
    checked, max_err, max_twist_err, problems = 0, 0.0, 0.0, []
    cloud_checked = 0
    # ADE against the data at stamp + i · dt: the bridge's paths, and the server's steps read
    # as if step i lay at stamp + i · dt.
    ade = {"bridge": [], "steps_as_if_on_stamp": []}
    prev = {}
    for key, t, k, persons in fr:
        seen = {str(p): (x, y) for p, x, y in persons}
        seen_t = {tid: (t, x, y) for tid, (x, y) in seen.items()}
        if key not in got_objects:
            problems.append(f"no PredictedObjects for stamp {t}")
            prev = seen_t
            continue
        m = got_objects[key]
        want = truth[key]
        if m.header.frame_id != "map":
            problems.append(f"frame_id {m.header.frame_id!r}")
        if len(m.objects) != len(want):
            problems.append(f"{t}: {len(m.objects)} objects, the server predicted {len(want)} tracks")
        by_uuid = {uuid_of(tid): tid for tid in want}
        centres = []
        for o in m.objects:
            if [c.label for c in o.classification] != [7]:
                problems.append("an object is not a PEDESTRIAN")
            tid = by_uuid.get(bytes(o.object_id.uuid))
            if tid is None:
                problems.append(f"{t}: an object whose id is none of the server's tracks")
                continue
            dt, steps = want[tid]
            pp = o.kinematics.predicted_paths[0]
            step_s = pp.time_step.sec + pp.time_step.nanosec * 1e-9
            if abs(step_s - dt) > 1e-6:
                problems.append(f"time_step {step_s} s, the server's step is {dt} s")
            path = [(q.position.x, q.position.y) for q in pp.path[1:]]
            expect = on_stamp_grid(t, seen[tid], dt, steps)
            centres.extend(expect[:int(round(CLOUD_HORIZON_S / dt))])
            if len(path) != len(expect):
                problems.append(f"{t}: a path of {len(path)} poses for {len(expect)} steps")
                continue
            max_err = max([max_err] + [math.hypot(a - c, b - d) for (a, b), (c, d) in zip(path, expect)])
            if tid in prev:
                v = o.kinematics.initial_twist_with_covariance.twist.linear
                t0, x0, y0 = prev[tid]
                vx, vy = (seen[tid][0] - x0) / (t - t0), (seen[tid][1] - y0) / (t - t0)
                max_twist_err = max(max_twist_err, math.hypot(v.x - vx, v.y - vy))
            for i in range(1, len(path) + 1):
                true = by.get(k + 10 * i, {}).get(int(tid))
                if true is None:
                    break
                ade["bridge"].append(math.hypot(path[i - 1][0] - true[0], path[i - 1][1] - true[1]))
                sx, sy = steps[i - 1][1], steps[i - 1][2]
                ade["steps_as_if_on_stamp"].append(math.hypot(sx - true[0], sy - true[1]))
            checked += 1
        prev = seen_t
        cloud_checked += check_cloud(got_clouds.get(key), centres, t, problems)
        mk = got_markers.get(key)
        if mk is None:
            problems.append(f"no MarkerArray for stamp {t}")
        else:
            lines = [k for k in mk.markers if k.ns == "tpose/mean"]
            rings = [k for k in mk.markers if k.ns in ("tpose/1sigma", "tpose/2sigma")]
            if len(lines) != len(want):
                problems.append(f"{t}: {len(lines)} mean-path markers for {len(want)} tracks")
            if want and len(rings) != 2 * len(want) * len(next(iter(want.values()))[1]):
                problems.append(f"{t}: {len(rings)} ellipses")
    if cloud_checked == 0:
        problems.append("no PointCloud2 was checked")
    if checked == 0:
        problems.append("no predicted object was checked")
    if max_err > 1e-6:
        problems.append(f"paths differ from the server's mean at stamp + i · dt by up to {max_err} m")
    if max_twist_err > 1e-6:
        problems.append(f"initial_twist differs from the observed velocity by up to {max_twist_err} m/s")
    mean = {k: (sum(v) / len(v) if v else None) for k, v in ade.items()}
    if not ade["bridge"]:
        problems.append("no path could be scored against the data")
    elif mean["bridge"] >= mean["steps_as_if_on_stamp"]:
        problems.append(f"paths on the stamp's grid are no closer to the truth: {mean}")
    summary = {"frames": len(fr), "objects_messages": len(got_objects), "marker_messages": len(got_markers),
               "objects_checked": checked, "max_path_error_m": max_err,
               "max_twist_error_m_s": max_twist_err, "ade_m": mean, "ade_points": len(ade["bridge"]),
               "clouds_checked": cloud_checked,
               "problems": problems[:20]}
    with open(summary_path, "w") as f:
        json.dump(summary, f)
    print(json.dumps(summary))
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
