#!/usr/bin/env python3
"""Write the rosbag2 message definitions that genmapping_node::bag puts into MCAP schemas.

For every message type of genmapping_msgs this writes

    genmapping_node/src/bag/defs/<pkg>__<Type>.msg   the full ros2msg definition text: the
        type's own fields and constants, then for each dependency a line of 80 '=', a line
        'MSG: pkg/Type' and that type's text (the layout rosbag2 stores in schema records)
    genmapping_node/src/bag/defs/rihs01.tsv          '<pkg/msg/Type>\t<RIHS01_...>' per type

The texts and hashes come from the type store of rosbags (Stores.ROS2_JAZZY), which carries
the definitions of ROS 2 Jazzy's common_interfaces and geometry2; genmapping_msgs' own types
are registered from genmapping_msgs/msg/*.msg. rosbags' text has no comments (it is generated
from parsed fields), which readers do not need: they parse fields and constants only.

Usage: make_msg_defs.py [OUT_DIR]   (default: genmapping_node/src/bag/defs)
"""

from __future__ import annotations

import sys
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

HERE = Path(__file__).resolve().parent
WORKSPACE = HERE.parent.parent
MSG_DIR = WORKSPACE / 'genmapping_msgs' / 'msg'
OWN_PACKAGE = 'genmapping_msgs'

# Every type genmapping_msgs implements (its Rust modules), as ROS 2 names.
TYPES = [
    'builtin_interfaces/msg/Duration',
    'builtin_interfaces/msg/Time',
    'diagnostic_msgs/msg/DiagnosticArray',
    'diagnostic_msgs/msg/DiagnosticStatus',
    'diagnostic_msgs/msg/KeyValue',
    'geometry_msgs/msg/Point',
    'geometry_msgs/msg/Point32',
    'geometry_msgs/msg/Pose',
    'geometry_msgs/msg/Quaternion',
    'geometry_msgs/msg/Transform',
    'geometry_msgs/msg/TransformStamped',
    'geometry_msgs/msg/Vector3',
    'nav_msgs/msg/MapMetaData',
    'nav_msgs/msg/OccupancyGrid',
    'sensor_msgs/msg/CameraInfo',
    'sensor_msgs/msg/CompressedImage',
    'sensor_msgs/msg/Image',
    'sensor_msgs/msg/NavSatFix',
    'sensor_msgs/msg/NavSatStatus',
    'sensor_msgs/msg/RegionOfInterest',
    'std_msgs/msg/ColorRGBA',
    'std_msgs/msg/Header',
    'tf2_msgs/msg/TFMessage',
    'visualization_msgs/msg/Marker',
    'visualization_msgs/msg/MarkerArray',
    'visualization_msgs/msg/MeshFile',
    'visualization_msgs/msg/UVCoordinate',
    'genmapping_msgs/msg/MapElement',
    'genmapping_msgs/msg/MapElementArray',
    'genmapping_msgs/msg/Timing',
]


def make_typestore():
    """The Jazzy typestore plus genmapping_msgs, registered from the package's .msg files."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    own: dict = {}
    for path in sorted(MSG_DIR.glob('*.msg')):
        own.update(get_types_from_msg(path.read_text(), f'{OWN_PACKAGE}/msg/{path.stem}'))
    typestore.register(own)
    return typestore


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else WORKSPACE / 'genmapping_node/src/bag/defs'
    out.mkdir(parents=True, exist_ok=True)
    typestore = make_typestore()
    hashes = []
    for msgtype in TYPES:
        text, _md5 = typestore.generate_msgdef(msgtype, ros_version=2)
        pkg, _, name = msgtype.split('/')
        (out / f'{pkg}__{name}.msg').write_text(text)
        hashes.append(f'{msgtype}\t{typestore.hash_rihs01(msgtype)}\n')
    (out / 'rihs01.tsv').write_text(''.join(hashes))
    return 0


if __name__ == '__main__':
    sys.exit(main())
