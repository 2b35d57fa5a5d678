#!/usr/bin/env python3
"""Write the wire-compatibility fixtures of genmapping_msgs with rosbags as the reference.

For every message type the Rust crate implements, this builds one message with deterministic,
non-trivial values (odd-length and non-ASCII strings so that alignment padding is exercised,
non-empty and nested sequences, negative numbers), serializes it with rosbags' CDR encoder
and writes

    <out>/cdr/<pkg>__<Type>.cdr    the serialized message, CDR_LE (encapsulation header included)
    <out>/cdr/<pkg>__<Type>.be.cdr the same message as CDR_BE
    <out>/cdr/<pkg>__<Type>.json   the same values, in the JSON shape serde reads into the Rust type
    <out>/msg_defs/<pkg>__<Type>.msg  rosbags' field list of each standard type, in .msg syntax

The package's own messages are registered in rosbags from genmapping_msgs/msg/*.msg, so the
.cdr of those is what any rosidl-generated C++/Python peer would put on the wire.

Usage: make_cdr_fixtures.py [OUT_DIR]   (default: tests/fixtures next to this script)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from importlib.metadata import version

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

HERE = Path(__file__).resolve().parent
WORKSPACE = HERE.parent.parent
MSG_DIR = WORKSPACE / 'genmapping_msgs' / 'msg'
OWN_PACKAGE = 'genmapping_msgs'

# rosbags' Nodetype values (rosbags.typesys.base.Nodetype), compared as ints.
BASE, NAME, ARRAY, SEQUENCE = 1, 2, 3, 4

NUMPY_DTYPES = {
    'bool': np.bool_,
    'byte': np.uint8,
    'char': np.uint8,
    'int8': np.int8,
    'uint8': np.uint8,
    'int16': np.int16,
    'uint16': np.uint16,
    'int32': np.int32,
    'uint32': np.uint32,
    'int64': np.int64,
    'uint64': np.uint64,
    'float32': np.float32,
    'float64': np.float64,
}


def stamp(sec: int, nanosec: int) -> dict:
    return {'sec': sec, 'nanosec': nanosec}


def header(sec: int, nanosec: int, frame_id: str) -> dict:
    return {'stamp': stamp(sec, nanosec), 'frame_id': frame_id}


def quat(x: float, y: float, z: float, w: float) -> dict:
    return {'x': x, 'y': y, 'z': z, 'w': w}


def vec3(x: float, y: float, z: float) -> dict:
    return {'x': x, 'y': y, 'z': z}


def color(r: float, g: float, b: float, a: float) -> dict:
    return {'r': r, 'g': g, 'b': b, 'a': a}


def pose() -> dict:
    return {'position': vec3(-30.0, -15.0, 0.25), 'orientation': quat(0.0, 0.0, 0.6, 0.8)}


def compressed_image() -> dict:
    # A JPEG start-of-image marker and a few bytes: odd length, values above 127.
    return {
        'header': header(1700000000, 123456789, 'cam_front'),
        'format': 'jpeg',
        'data': [0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x10, 0x4A],
    }


def transform_stamped(child: str, x: float) -> dict:
    return {
        'header': header(1700000001, 5, 'base_link'),
        'child_frame_id': child,
        'transform': {
            'translation': vec3(x, -0.0125, 1.5),
            'rotation': quat(-0.5, 0.5, -0.5, 0.5),
        },
    }


def key_value(key: str, value: str) -> dict:
    return {'key': key, 'value': value}


def diagnostic_status(level: int, name: str) -> dict:
    return {
        'level': level,
        'name': name,
        'message': 'ok, 6 cameras',
        'hardware_id': '',
        'values': [key_value('fps', '9.8'), key_value('frame', 'base_link')],
    }


def map_element(class_id: int, ident: int, closed: bool, n: int) -> dict:
    return {
        'class_id': class_id,
        'id': ident,
        'confidence': 0.875,
        'closed': closed,
        'points': [vec3(-29.5 + 2.25 * i, 7.5 - 0.5 * i, 0.0) for i in range(n)],
    }


def marker(ident: int, text: str) -> dict:
    return {
        'header': header(1700000002, 999999999, 'base_link'),
        'ns': 'divider',
        'id': ident,
        'type': 4,
        'action': 0,
        'pose': pose(),
        'scale': vec3(0.15, 0.0, 0.0),
        'color': color(1.0, 0.5, 0.25, 0.75),
        'lifetime': {'sec': -1, 'nanosec': 500000000},
        'frame_locked': True,
        'points': [vec3(1.0, 2.0, 3.0), vec3(-4.5, 5.5, -6.5), vec3(7.0, -8.0, 9.0)],
        'colors': [color(0.0, 1.0, 0.0, 1.0)],
        'texture_resource': 'file:///t.png',
        'texture': compressed_image(),
        'uv_coordinates': [{'u': 0.5, 'v': 0.25}, {'u': -1.5, 'v': 2.0}],
        'text': text,
        'mesh_resource': 'package://m/x.dae',
        'mesh_file': {'filename': 'a.stl', 'data': [1, 2, 3]},
        'mesh_use_embedded_materials': True,
    }


# One message per type: fixture stem -> (ROS type name, values).
MESSAGES: dict[str, tuple[str, dict]] = {}


def add(msgtype: str, values: dict) -> None:
    pkg, _, name = msgtype.split('/')
    MESSAGES[f'{pkg}__{name}'] = (msgtype, values)


add('builtin_interfaces/msg/Time', stamp(-7, 999999999))
add('builtin_interfaces/msg/Duration', stamp(-2, 250000000))
add('std_msgs/msg/Header', header(1700000000, 42, 'cam'))
add('std_msgs/msg/ColorRGBA', color(0.1, -0.2, 0.3, 1.0))
add('sensor_msgs/msg/RegionOfInterest', {
    'x_offset': 3, 'y_offset': 5, 'height': 450, 'width': 801, 'do_rectify': True})
add('sensor_msgs/msg/CameraInfo', {
    'header': header(1700000000, 7, 'CAM_FRONT_LEFT'),
    'height': 900,
    'width': 1600,
    'distortion_model': 'plumb_bob',
    'd': [-0.25, 0.125, 0.001, -0.0005, 0.0],
    'k': [1266.5, 0.0, 816.25, 0.0, 1266.5, 491.5, 0.0, 0.0, 1.0],
    'r': [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
    'p': [1266.5, 0.0, 816.25, -3.5, 0.0, 1266.5, 491.5, 0.0, 0.0, 0.0, 1.0, 0.0],
    'binning_x': 1,
    'binning_y': 2,
    'roi': {'x_offset': 0, 'y_offset': 1, 'height': 2, 'width': 3, 'do_rectify': False},
})
add('sensor_msgs/msg/Image', {
    'header': header(1700000000, 1, 'cam_front_optical'),
    'height': 2,
    'width': 3,
    'encoding': 'rgb8',
    'is_bigendian': 0,
    'step': 9,
    'data': [(i * 37 + 11) % 256 for i in range(18)],
})
add('sensor_msgs/msg/CompressedImage', compressed_image())
add('sensor_msgs/msg/NavSatStatus', {'status': -2, 'service': 9})
add('sensor_msgs/msg/NavSatFix', {
    'header': header(1700000003, 250, 'gps'),
    'status': {'status': -1, 'service': 1},
    'latitude': 60.169856,
    'longitude': 24.938379,
    'altitude': -12.75,
    'position_covariance': [0.25, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 4.0],
    'position_covariance_type': 2,
})
add('geometry_msgs/msg/Point', vec3(1.5, -2.25, 1e-3))
add('geometry_msgs/msg/Point32', vec3(0.5, -1.25, 3.0))
add('geometry_msgs/msg/Vector3', vec3(-9.81, 0.0, 123456.789))
add('geometry_msgs/msg/Quaternion', quat(0.0, 0.0, -0.6, 0.8))
add('geometry_msgs/msg/Pose', pose())
add('geometry_msgs/msg/Transform', transform_stamped('x', 1.0)['transform'])
add('geometry_msgs/msg/TransformStamped', transform_stamped('cam_front_optical', 1.7))
add('tf2_msgs/msg/TFMessage', {
    'transforms': [transform_stamped('cam', 1.25), transform_stamped('gps_antenna', -0.5)]})
add('nav_msgs/msg/MapMetaData', {
    'map_load_time': stamp(1700000004, 3),
    'resolution': 0.15,
    'width': 4,
    'height': 3,
    'origin': pose(),
})
add('nav_msgs/msg/OccupancyGrid', {
    'header': header(1700000004, 3, 'base_link'),
    'info': {
        'map_load_time': stamp(1700000004, 3),
        'resolution': 0.15,
        'width': 4,
        'height': 3,
        'origin': pose(),
    },
    'data': [-1, 0, 100, 50, -1, 7, 99, 1, 0, 0, -1, 13],
})
add('visualization_msgs/msg/UVCoordinate', {'u': 0.25, 'v': -0.75})
add('visualization_msgs/msg/MeshFile', {'filename': 'mesh.dae', 'data': [0, 255, 128, 7, 9]})
add('visualization_msgs/msg/Marker', marker(17, 'divider #17, Töölö'))
add('visualization_msgs/msg/MarkerArray', {'markers': [marker(1, 'a'), marker(-2, 'bcd')]})
add('diagnostic_msgs/msg/KeyValue', key_value('latency_ms', '87.125'))
add('diagnostic_msgs/msg/DiagnosticStatus', diagnostic_status(1, 'genmapping_node: cameras'))
add('diagnostic_msgs/msg/DiagnosticArray', {
    'header': header(1700000005, 77, ''),
    'status': [diagnostic_status(0, 'genmapping_node: model'),
               diagnostic_status(3, 'genmapping_node: gps')],
})
add('genmapping_msgs/msg/MapElement', map_element(3, 4242, True, 4))
add('genmapping_msgs/msg/MapElementArray', {
    'header': header(1700000006, 123, 'base_link'),
    'elements': [map_element(1, 7, False, 3), map_element(2, 8, True, 5),
                 map_element(3, 9, False, 1)],
})
add('genmapping_msgs/msg/Timing', {
    'header': header(1700000006, 123, 'base_link'),
    'decode_ms': 3.25,
    'ipm_ms': 1.5,
    'model_ms': 61.125,
    'vectorize_ms': 2.0,
    'publish_ms': 0.375,
    'total_ms': 68.25,
    'latency_ms': 95.5,
})


def make_typestore():
    """The Jazzy typestore plus genmapping_msgs, registered from the package's .msg files."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    own = {}
    for path in sorted(MSG_DIR.glob('*.msg')):
        own.update(get_types_from_msg(path.read_text(), f'{OWN_PACKAGE}/msg/{path.stem}'))
    typestore.register(own)
    return typestore


def to_ros(typestore, msgtype: str, values: dict):
    """Builds the rosbags message object of `msgtype` from plain values."""
    _, fields = typestore.fielddefs[msgtype]
    unknown = set(values) - {name for name, _ in fields}
    if unknown:
        raise ValueError(f'{msgtype}: no such fields {sorted(unknown)}')
    kwargs = {name: field_to_ros(typestore, desc, values[name]) for name, desc in fields}
    return typestore.types[msgtype](**kwargs)


def field_to_ros(typestore, desc, value):
    nodetype, rest = desc
    nodetype = int(nodetype)
    if nodetype == BASE:
        return value
    if nodetype == NAME:
        return to_ros(typestore, rest, value)
    (subtype, subrest), _length = rest
    if int(subtype) == BASE and subrest[0] != 'string':
        # rosbags wants numpy arrays for sequences and arrays of numbers.
        return np.array(value, dtype=NUMPY_DTYPES[subrest[0]])
    return [field_to_ros(typestore, (subtype, subrest), item) for item in value]


def type_text(desc) -> str:
    """The .msg spelling of a rosbags field description."""
    nodetype, rest = desc
    nodetype = int(nodetype)
    if nodetype == BASE:
        name, bound = rest
        return f'{name}<={bound}' if bound else name
    if nodetype == NAME:
        return rest.replace('/msg/', '/')
    sub, length = rest
    if nodetype == ARRAY:
        return f'{type_text(sub)}[{length}]'
    return f'{type_text(sub)}[<={length}]' if length else f'{type_text(sub)}[]'


def msg_def_text(typestore, msgtype: str) -> str:
    consts, fields = typestore.fielddefs[msgtype]
    lines = [
        f'# {msgtype} as defined by rosbags {version("rosbags")} (Stores.ROS2_JAZZY).',
        '# Generated by tests/python/make_cdr_fixtures.py; do not edit.',
    ]
    for name, typ, value in consts:
        lines.append(f'{typ} {name}={value}')
    for name, desc in fields:
        lines.append(f'{type_text(desc)} {name}')
    return '\n'.join(lines) + '\n'


def main() -> int:
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE.parent / 'fixtures'
    cdr_dir = out / 'cdr'
    defs_dir = out / 'msg_defs'
    cdr_dir.mkdir(parents=True, exist_ok=True)
    defs_dir.mkdir(parents=True, exist_ok=True)
    typestore = make_typestore()
    for stem, (msgtype, values) in MESSAGES.items():
        msg = to_ros(typestore, msgtype, values)
        data = bytes(typestore.serialize_cdr(msg, msgtype))
        # Read it back: a fixture that rosbags itself cannot decode would prove nothing.
        back = typestore.deserialize_cdr(data, msgtype)
        if bytes(typestore.serialize_cdr(back, msgtype)) != data:
            raise RuntimeError(f'{msgtype}: rosbags does not round-trip its own bytes')
        (cdr_dir / f'{stem}.cdr').write_bytes(data)
        # Big-endian peers are rare but legal; the Rust decoder must read them too.
        data_be = bytes(typestore.serialize_cdr(msg, msgtype, little_endian=False))
        back_be = typestore.deserialize_cdr(data_be, msgtype)
        if bytes(typestore.serialize_cdr(back_be, msgtype)) != data:
            raise RuntimeError(f'{msgtype}: rosbags big-endian bytes decode differently')
        (cdr_dir / f'{stem}.be.cdr').write_bytes(data_be)
        text = json.dumps(values, indent=1, ensure_ascii=False) + '\n'
        (cdr_dir / f'{stem}.json').write_text(text, encoding='utf-8')
        if not msgtype.startswith(f'{OWN_PACKAGE}/'):
            (defs_dir / f'{stem}.msg').write_text(msg_def_text(typestore, msgtype))
    print(f'wrote {len(MESSAGES)} messages to {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
