#!/usr/bin/env python3
"""Read a rosbag2 bag with rosbags' AnyReader and print everything in it as JSON.

The independent check of genmapping::bag's writer (tests/tests/bag_rosbags_reads_ours.rs):
every message is deserialized by rosbags from the bag's own schemas, and printed as

    {"topics": [{"name", "type", "count", "digest", "qos": [ {history, depth, ...} ]}],
     "messages": [{"topic", "log_time", "value": <message as plain JSON>}]}

in the order AnyReader yields them (log time). Message values use the field names of the .msg
definitions; uint8[] arrays are lists of ints, so they compare directly with serde's JSON of
the Rust types.

Usage: read_bag.py BAG_DIR
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

HERE = Path(__file__).resolve().parent
MSG_DIR = HERE.parent.parent / 'genmapping_msgs' / 'msg'


def plain(value):
    """A rosbags message (dataclass), numpy array or scalar as JSON-ready data."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if dataclasses.is_dataclass(value):
        # rosbags also declares __msgtype__ and the constants as fields; ROS field names are
        # lowercase, constants uppercase.
        return {
            f.name: plain(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not f.name.startswith('__') and not f.name.isupper()
        }
    return value


def qos_dict(q) -> dict:
    return {
        'history': q.history.name.lower(),
        'depth': q.depth,
        'reliability': q.reliability.name.lower(),
        'durability': q.durability.name.lower(),
        'liveliness': q.liveliness.name.lower(),
    }


def main() -> int:
    bag = Path(sys.argv[1])
    typestore = get_typestore(Stores.ROS2_JAZZY)
    own: dict = {}
    for path in sorted(MSG_DIR.glob('*.msg')):
        own.update(get_types_from_msg(path.read_text(), f'genmapping_msgs/msg/{path.stem}'))
    typestore.register(own)
    out = {'topics': [], 'messages': []}
    with AnyReader([bag], default_typestore=typestore) as reader:
        for c in reader.connections:
            out['topics'].append({
                'name': c.topic,
                'type': c.msgtype,
                'count': c.msgcount,
                'digest': c.digest,
                'qos': [qos_dict(q) for q in c.ext.offered_qos_profiles],
            })
        for connection, timestamp, rawdata in reader.messages():
            msg = reader.deserialize(rawdata, connection.msgtype)
            out['messages'].append(
                {'topic': connection.topic, 'log_time': timestamp, 'value': plain(msg)},
            )
    json.dump(out, sys.stdout)
    return 0


if __name__ == '__main__':
    sys.exit(main())
