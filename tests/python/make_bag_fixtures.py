#!/usr/bin/env python3
"""Write small rosbag2 bags with rosbags, the foreign writer that genmapping::bag must read.

    <out>/rosbags_mcap/   rosbag2 version 9, StoragePlugin.MCAP, uncompressed chunks
    <out>/rosbags_zstd/   the same messages, MCAP with zstd-compressed chunks
                          (CompressionMode.STORAGE)
    <out>/rosbags_db3/    the same messages, StoragePlugin.SQLITE3

Every bag holds the same messages, whose values follow the formulas below; the Rust test
tests/tests/bag_rosbags_fixtures.rs asserts them by the same formulas:

    /cam_front/image_raw  sensor_msgs/msg/Image, 3 msgs, i = 0..2: stamp (100 + i, 1000 * i),
                          frame 'cam_front', 6 rows x 8 cols rgb8, step 24,
                          data[k] = (7 * i + k) % 256; log time 1_000_000_000 + i * 100_000_000
    /tf                   tf2_msgs/msg/TFMessage, 2 msgs, i = 0..1: one transform
                          map -> base_link, stamp (100 + i, 0), translation (i + 0.5, -2.25, 0),
                          rotation (0, 0, 0.6, 0.8); log time 1_050_000_000 + i * 100_000_000
    /gps/fix              sensor_msgs/msg/NavSatFix, 1 msg: stamp (100, 5), frame 'gps',
                          status (0, 1), lat 60.1699, lon 24.9384, alt 12.5,
                          covariance [0.25 * k for k in 0..9], type 2; log time 1_020_000_000

Usage: make_bag_fixtures.py [OUT_DIR]   (default: tests/fixtures/bags)
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

HERE = Path(__file__).resolve().parent
WORKSPACE = HERE.parent.parent


def messages(ts):
    """(topic, msgtype, log time ns, message) in log-time order."""
    Time = ts.types['builtin_interfaces/msg/Time']
    Header = ts.types['std_msgs/msg/Header']
    Image = ts.types['sensor_msgs/msg/Image']
    TFMessage = ts.types['tf2_msgs/msg/TFMessage']
    TransformStamped = ts.types['geometry_msgs/msg/TransformStamped']
    Transform = ts.types['geometry_msgs/msg/Transform']
    Vector3 = ts.types['geometry_msgs/msg/Vector3']
    Quaternion = ts.types['geometry_msgs/msg/Quaternion']
    NavSatFix = ts.types['sensor_msgs/msg/NavSatFix']
    NavSatStatus = ts.types['sensor_msgs/msg/NavSatStatus']

    out = []
    for i in range(3):
        data = np.array([(7 * i + k) % 256 for k in range(6 * 24)], dtype=np.uint8)
        img = Image(
            header=Header(stamp=Time(sec=100 + i, nanosec=1000 * i), frame_id='cam_front'),
            height=6, width=8, encoding='rgb8', is_bigendian=0, step=24, data=data,
        )
        out.append(('/cam_front/image_raw', Image.__msgtype__, 1_000_000_000 + i * 100_000_000, img))
    for i in range(2):
        tf = TFMessage(transforms=[
            TransformStamped(
                header=Header(stamp=Time(sec=100 + i, nanosec=0), frame_id='map'),
                child_frame_id='base_link',
                transform=Transform(
                    translation=Vector3(x=i + 0.5, y=-2.25, z=0.0),
                    rotation=Quaternion(x=0.0, y=0.0, z=0.6, w=0.8),
                ),
            ),
        ])
        out.append(('/tf', TFMessage.__msgtype__, 1_050_000_000 + i * 100_000_000, tf))
    fix = NavSatFix(
        header=Header(stamp=Time(sec=100, nanosec=5), frame_id='gps'),
        status=NavSatStatus(status=0, service=1),
        latitude=60.1699, longitude=24.9384, altitude=12.5,
        position_covariance=np.array([0.25 * k for k in range(9)], dtype=np.float64),
        position_covariance_type=2,
    )
    out.append(('/gps/fix', NavSatFix.__msgtype__, 1_020_000_000, fix))
    out.sort(key=lambda m: m[2])
    return out


def write(path: Path, plugin, compression=None) -> None:
    ts = get_typestore(Stores.ROS2_JAZZY)
    if path.exists():
        shutil.rmtree(path)
    writer = Writer(path, version=9, storage_plugin=plugin)
    if compression is not None:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for topic, msgtype, stamp, msg in messages(ts):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], stamp, ts.serialize_cdr(msg, msgtype))


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else WORKSPACE / 'tests/fixtures/bags'
    out.mkdir(parents=True, exist_ok=True)
    write(out / 'rosbags_mcap', StoragePlugin.MCAP)
    write(out / 'rosbags_zstd', StoragePlugin.MCAP, compression='zstd')
    write(out / 'rosbags_db3', StoragePlugin.SQLITE3)
    return 0


if __name__ == '__main__':
    sys.exit(main())
