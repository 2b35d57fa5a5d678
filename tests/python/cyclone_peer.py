"""A foreign ROS 2 peer for the node's interop test: Eclipse Cyclone DDS (its Python binding)
publishes a simulated drive read from a rosbag2 bag (by rosbags) with ROS 2 type names, and
receives the node's grids and markers.

    python cyclone_peer.py BAG OUT_JSON [--node /genmapping_node] [--period 1.0] [--wait 120]

CYCLONEDDS_URI must pin it to loopback (the test sets it). Writes OUT_JSON with the divider
grids (stamp, size, cells) and the marker arrays (stamp, ns, id, type, action, points).
"""

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int8, int32, sequence, uint8, uint16, uint32
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration
from rosbags.highlevel import AnyReader


def ros(name):
    """The DDS type name of ROS type pkg/msg/Name."""
    pkg, _, base = name.split("/")
    return f"{pkg}::msg::dds_::{base}_"


@dataclass
class Time(IdlStruct, typename=ros("builtin_interfaces/msg/Time")):
    sec: int32
    nanosec: uint32


@dataclass
class Duration(IdlStruct, typename=ros("builtin_interfaces/msg/Duration")):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename=ros("std_msgs/msg/Header")):
    stamp: Time
    frame_id: str


@dataclass
class ColorRGBA(IdlStruct, typename=ros("std_msgs/msg/ColorRGBA")):
    r: float32
    g: float32
    b: float32
    a: float32


@dataclass
class Point(IdlStruct, typename=ros("geometry_msgs/msg/Point")):
    x: float64
    y: float64
    z: float64


@dataclass
class Vector3(IdlStruct, typename=ros("geometry_msgs/msg/Vector3")):
    x: float64
    y: float64
    z: float64


@dataclass
class Quaternion(IdlStruct, typename=ros("geometry_msgs/msg/Quaternion")):
    x: float64
    y: float64
    z: float64
    w: float64


@dataclass
class Pose(IdlStruct, typename=ros("geometry_msgs/msg/Pose")):
    position: Point
    orientation: Quaternion


@dataclass
class Transform(IdlStruct, typename=ros("geometry_msgs/msg/Transform")):
    translation: Vector3
    rotation: Quaternion


@dataclass
class TransformStamped(IdlStruct, typename=ros("geometry_msgs/msg/TransformStamped")):
    header: Header
    child_frame_id: str
    transform: Transform


@dataclass
class TFMessage(IdlStruct, typename=ros("tf2_msgs/msg/TFMessage")):
    transforms: sequence[TransformStamped]


@dataclass
class Image(IdlStruct, typename=ros("sensor_msgs/msg/Image")):
    header: Header
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class RegionOfInterest(IdlStruct, typename=ros("sensor_msgs/msg/RegionOfInterest")):
    x_offset: uint32
    y_offset: uint32
    height: uint32
    width: uint32
    do_rectify: bool


@dataclass
class CameraInfo(IdlStruct, typename=ros("sensor_msgs/msg/CameraInfo")):
    header: Header
    height: uint32
    width: uint32
    distortion_model: str
    d: sequence[float64]
    k: array[float64, 9]
    r: array[float64, 9]
    p: array[float64, 12]
    binning_x: uint32
    binning_y: uint32
    roi: RegionOfInterest


@dataclass
class NavSatStatus(IdlStruct, typename=ros("sensor_msgs/msg/NavSatStatus")):
    status: int8
    service: uint16


@dataclass
class NavSatFix(IdlStruct, typename=ros("sensor_msgs/msg/NavSatFix")):
    header: Header
    status: NavSatStatus
    latitude: float64
    longitude: float64
    altitude: float64
    position_covariance: array[float64, 9]
    position_covariance_type: uint8


@dataclass
class CompressedImage(IdlStruct, typename=ros("sensor_msgs/msg/CompressedImage")):
    header: Header
    format: str
    data: sequence[uint8]


@dataclass
class MapMetaData(IdlStruct, typename=ros("nav_msgs/msg/MapMetaData")):
    map_load_time: Time
    resolution: float32
    width: uint32
    height: uint32
    origin: Pose


@dataclass
class OccupancyGrid(IdlStruct, typename=ros("nav_msgs/msg/OccupancyGrid")):
    header: Header
    info: MapMetaData
    data: sequence[int8]


@dataclass
class UVCoordinate(IdlStruct, typename=ros("visualization_msgs/msg/UVCoordinate")):
    u: float32
    v: float32


@dataclass
class MeshFile(IdlStruct, typename=ros("visualization_msgs/msg/MeshFile")):
    filename: str
    data: sequence[uint8]


@dataclass
class Marker(IdlStruct, typename=ros("visualization_msgs/msg/Marker")):
    header: Header
    ns: str
    id: int32
    type: int32
    action: int32
    pose: Pose
    scale: Vector3
    color: ColorRGBA
    lifetime: Duration
    frame_locked: bool
    points: sequence[Point]
    colors: sequence[ColorRGBA]
    texture_resource: str
    texture: CompressedImage
    uv_coordinates: sequence[UVCoordinate]
    text: str
    mesh_resource: str
    mesh_file: MeshFile
    mesh_use_embedded_materials: bool


@dataclass
class MarkerArray(IdlStruct, typename=ros("visualization_msgs/msg/MarkerArray")):
    markers: sequence[Marker]


def header(h):
    return Header(stamp=Time(sec=h.stamp.sec, nanosec=h.stamp.nanosec), frame_id=h.frame_id)


def vec(v, cls):
    return cls(**{f: float(getattr(v, f)) for f in cls.__annotations__})


def convert(msg, msgtype):
    """A rosbags message as this module's IdlStruct."""
    if msgtype == "sensor_msgs/msg/Image":
        return Image(
            header=header(msg.header),
            height=msg.height,
            width=msg.width,
            encoding=msg.encoding,
            is_bigendian=msg.is_bigendian,
            step=msg.step,
            data=msg.data.tobytes(),
        )
    if msgtype == "sensor_msgs/msg/CameraInfo":
        roi = msg.roi
        return CameraInfo(
            header=header(msg.header),
            height=msg.height,
            width=msg.width,
            distortion_model=msg.distortion_model,
            d=[float(x) for x in msg.d],
            k=[float(x) for x in msg.k],
            r=[float(x) for x in msg.r],
            p=[float(x) for x in msg.p],
            binning_x=msg.binning_x,
            binning_y=msg.binning_y,
            roi=RegionOfInterest(
                x_offset=roi.x_offset,
                y_offset=roi.y_offset,
                height=roi.height,
                width=roi.width,
                do_rectify=bool(roi.do_rectify),
            ),
        )
    if msgtype == "sensor_msgs/msg/NavSatFix":
        return NavSatFix(
            header=header(msg.header),
            status=NavSatStatus(status=msg.status.status, service=msg.status.service),
            latitude=msg.latitude,
            longitude=msg.longitude,
            altitude=msg.altitude,
            position_covariance=[float(x) for x in msg.position_covariance],
            position_covariance_type=msg.position_covariance_type,
        )
    if msgtype == "tf2_msgs/msg/TFMessage":
        return TFMessage(
            transforms=[
                TransformStamped(
                    header=header(t.header),
                    child_frame_id=t.child_frame_id,
                    transform=Transform(
                        translation=vec(t.transform.translation, Vector3),
                        rotation=vec(t.transform.rotation, Quaternion),
                    ),
                )
                for t in msg.transforms
            ]
        )
    return None


def wait_matched(writers, seconds):
    """Waits until every writer has a matched reader (discovery done), or the time is up."""
    end = time.time() + seconds
    while time.time() < end:
        if all(len(w.get_matched_subscriptions()) > 0 for w in writers):
            return True
        time.sleep(0.1)
    return False


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bag")
    ap.add_argument("out")
    ap.add_argument("--node", default="/genmapping_node")
    ap.add_argument("--period", type=float, default=1.0)
    ap.add_argument("--wait", type=float, default=120.0)
    args = ap.parse_args()

    sensor = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(5))
    latched = Qos(
        Policy.Reliability.Reliable(duration(seconds=1)),
        Policy.Durability.TransientLocal,
        Policy.History.KeepLast(1),
    )
    tf_qos = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(100))
    dp = DomainParticipant(0)

    types = {
        "sensor_msgs/msg/Image": Image,
        "sensor_msgs/msg/CameraInfo": CameraInfo,
        "sensor_msgs/msg/NavSatFix": NavSatFix,
        "tf2_msgs/msg/TFMessage": TFMessage,
    }
    writers = {}
    frames = {}  # stamp -> [(topic, message)]
    static = None
    with AnyReader([Path(args.bag)]) as reader:
        for conn in reader.connections:
            cls = types.get(conn.msgtype)
            if cls is None:
                continue
            if conn.topic == "/tf_static":
                qos = latched
            elif conn.topic == "/tf":
                qos = tf_qos
            else:
                qos = sensor
            writers[conn.topic] = DataWriter(dp, Topic(dp, "rt" + conn.topic, cls), qos=qos)
        for conn, _t, raw in reader.messages():
            if conn.topic not in writers:
                continue
            msg = convert(reader.deserialize(raw, conn.msgtype), conn.msgtype)
            if conn.topic == "/tf_static":
                static = msg
                continue
            stamp = (
                msg.transforms[0].header.stamp
                if isinstance(msg, TFMessage)
                else msg.header.stamp
            )
            frames.setdefault((stamp.sec, stamp.nanosec), []).append((conn.topic, msg))

    grid_topic = Topic(dp, f"rt{args.node}/map/divider", OccupancyGrid)
    marker_topic = Topic(dp, f"rt{args.node}/map/markers", MarkerArray)
    grids = DataReader(dp, grid_topic, qos=latched)
    markers = DataReader(dp, marker_topic, qos=latched)

    if not wait_matched(list(writers.values()), args.wait):
        print("cyclone_peer: the node's subscriptions never matched", file=sys.stderr)
        return 1
    writers["/tf_static"].write(static)
    time.sleep(0.5)

    got_grids, got_markers = {}, {}

    def drain():
        for g in grids.take(N=100):
            key = g.header.stamp.sec * 10**9 + g.header.stamp.nanosec
            got_grids[key] = {
                "stamp_ns": key,
                "frame_id": g.header.frame_id,
                "width": g.info.width,
                "height": g.info.height,
                "data": list(g.data),
            }
        for a in markers.take(N=100):
            key = (
                a.markers[0].header.stamp.sec * 10**9 + a.markers[0].header.stamp.nanosec
                if a.markers
                else None
            )
            got_markers.setdefault(key, []).append(
                [
                    {
                        "ns": m.ns,
                        "id": m.id,
                        "type": m.type,
                        "action": m.action,
                        "points": [[p.x, p.y] for p in m.points],
                    }
                    for m in a.markers
                ]
            )

    keys = sorted(frames)
    t0 = time.time()
    for k in keys:
        # Calibration, TF and GPS first, and a moment for them to land: messages on different
        # topics have no order on the wire, and a frame whose camera_info is not in yet is
        # mapped without that camera.
        for topic, msg in frames[k]:
            if not topic.endswith("image_raw"):
                writers[topic].write(msg)
        time.sleep(0.3)
        for topic, msg in frames[k]:
            if topic.endswith("image_raw"):
                writers[topic].write(msg)
        drain()
        time.sleep(max(0.0, args.period - (time.time() - t0) % args.period))
    last = keys[-1][0] * 10**9 + keys[-1][1]
    end = time.time() + args.wait
    while last not in got_grids and time.time() < end:
        drain()
        time.sleep(0.1)
    time.sleep(1.0)
    drain()
    with open(args.out, "w") as f:
        json.dump(
            {
                "sent_frames": [k[0] * 10**9 + k[1] for k in keys],
                "grids": [got_grids[k] for k in sorted(got_grids)],
                "markers": {str(k): v for k, v in got_markers.items()},
            },
            f,
        )
    return 0 if last in got_grids else 2


if __name__ == "__main__":
    sys.exit(main())
