#!/usr/bin/env python3
"""Writes genmapping_node/tests/data/argoverse2/: a tiny SYNTHETIC Argoverse 2 sensor log.

Nothing here is Argoverse data: the values are made up, only the layout, file names, column
names and types follow the AV2 sensor dataset (av2-api, src/av2/datasets/sensor/README.md and
src/av2/map/README.md). Run once from the repository root with pyarrow and Pillow installed:

    python3 tests/python/make_av2_fixtures.py

The scene (city frame, metres):
- ego driving straight along +x at 10 m/s, yaw 0, from x = 10 at T0; its origin (rear axle
  centre) 0.33 m above the road at z = 0; poses at 10 Hz for 2 s;
- a straight road along x: lane A y in [-3.5, 0] (left mark DASHED_WHITE, right SOLID_WHITE),
  lane B y in [0, 3.5] (right mark DASHED_WHITE, the same points as A's left, left mark NONE);
  one drivable-area rectangle y in [-5.5, 5.5]; one pedestrian crossing x in [30, 34];
- 7 ring cameras at 64x48 (ring_front_center portrait 48x64): frames at T0 + 0.1 s + k * 0.5 s
  for k = 0, 1, 2, ring_front_center newest, the others 2 ms apart, ring_rear_left 20 ms older;
  one more ring_front_center image at T0 + 1.6 s without the other cameras (a frame to skip).

Feather tables use pyarrow's default LZ4 compression, egovehicle_SE3_sensor.feather ZSTD, so a
reader has to handle both codecs.
"""

import io
import json
import math
from pathlib import Path

import pyarrow as pa
import pyarrow.feather as feather
from PIL import Image

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "genmapping_node" / "tests" / "data" / "argoverse2"
LOG_ID = "5a1e1e55-0000-4000-8000-00000000a2f0"
LOG = OUT / LOG_ID
T0 = 315968112000000000  # ns; AV2 stamps are GPS-epoch-like values of this size
SPEED = 10.0
EGO_Z = 0.33

# (name, yaw of the optical axis in the ego frame, degrees, x, y of the mount, stamp offset ns)
CAMERAS = [
    ("ring_front_center", 0.0, 1.63, 0.0, 0),
    ("ring_front_left", 45.0, 1.55, 0.2, -2_000_000),
    ("ring_front_right", -45.0, 1.55, -0.2, -4_000_000),
    ("ring_side_left", 99.0, 1.31, 0.27, -6_000_000),
    ("ring_side_right", -99.0, 1.31, -0.27, -8_000_000),
    ("ring_rear_left", 153.0, 1.10, 0.12, -20_000_000),
    ("ring_rear_right", -153.0, 1.10, -0.12, -10_000_000),
]
FRAME_STAMPS = [T0 + 100_000_000 + k * 500_000_000 for k in range(3)]
EXTRA_FRONT_STAMP = T0 + 1_600_000_000


def quat_wxyz(m):
    """Unit quaternion (w, x, y, z) of a rotation matrix (w >= 0)."""
    w = math.sqrt(max(0.0, 1.0 + m[0][0] + m[1][1] + m[2][2])) / 2.0
    x = math.sqrt(max(0.0, 1.0 + m[0][0] - m[1][1] - m[2][2])) / 2.0
    y = math.sqrt(max(0.0, 1.0 - m[0][0] + m[1][1] - m[2][2])) / 2.0
    z = math.sqrt(max(0.0, 1.0 - m[0][0] - m[1][1] + m[2][2])) / 2.0
    x = math.copysign(x, m[2][1] - m[1][2])
    y = math.copysign(y, m[0][2] - m[2][0])
    z = math.copysign(z, m[1][0] - m[0][1])
    return w, x, y, z


def ego_from_optical(yaw_deg):
    """Rotation of an optical frame (z forward, x right, y down) looking along yaw, level."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    rz = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    # Columns: optical x = ego -y, optical y = ego -z, optical z = ego +x (at yaw 0).
    r0 = [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]
    return [[sum(rz[i][k] * r0[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def jpeg(width, height, shade):
    img = Image.new("RGB", (width, height), (shade, 128, 255 - shade))
    buf = io.BytesIO()
    img.save(buf, format="JPEG", quality=60)
    return buf.getvalue()


def pt(x, y):
    return {"x": x, "y": y, "z": 0.0}


def main():
    (LOG / "calibration").mkdir(parents=True, exist_ok=True)
    (LOG / "map").mkdir(parents=True, exist_ok=True)

    # Intrinsics: a ~2048-pixel AV2 camera scaled to 64 pixels (factor 1/32).
    rows = []
    for name, *_ in CAMERAS:
        portrait = name == "ring_front_center"
        w, h = (48, 64) if portrait else (64, 48)
        f = 55.4 if portrait else 52.7
        rows.append((name, f, f, (w - 1) / 2.0, (h - 1) / 2.0, -0.24, -0.21, 0.33, h, w))
    cols = ["sensor_name", "fx_px", "fy_px", "cx_px", "cy_px", "k1", "k2", "k3", "height_px", "width_px"]
    table = pa.table({c: [r[i] for r in rows] for i, c in enumerate(cols)})
    feather.write_feather(table, LOG / "calibration" / "intrinsics.feather")

    ext = {k: [] for k in ["sensor_name", "qw", "qx", "qy", "qz", "tx_m", "ty_m", "tz_m"]}
    for name, yaw, x, y, _ in CAMERAS:
        qw, qx, qy, qz = quat_wxyz(ego_from_optical(yaw))
        for k, v in zip(ext, [name, qw, qx, qy, qz, x, y, 1.43]):
            ext[k].append(v)
    # A non-camera sensor, as in real logs: the converter must ignore it.
    for k, v in zip(ext, ["up_lidar", 1.0, 0.0, 0.0, 0.0, 1.35, 0.0, 1.64]):
        ext[k].append(v)
    feather.write_feather(
        pa.table(ext), LOG / "calibration" / "egovehicle_SE3_sensor.feather", compression="zstd"
    )

    stamps = [T0 + k * 100_000_000 for k in range(21)]
    poses = pa.table(
        {
            "timestamp_ns": pa.array(stamps, pa.int64()),
            "qw": [1.0] * len(stamps),
            "qx": [0.0] * len(stamps),
            "qy": [0.0] * len(stamps),
            "qz": [0.0] * len(stamps),
            "tx_m": [10.0 + SPEED * (t - T0) * 1e-9 for t in stamps],
            "ty_m": [0.0] * len(stamps),
            "tz_m": [EGO_Z] * len(stamps),
        }
    )
    feather.write_feather(poses, LOG / "city_SE3_egovehicle.feather")

    xs = [-50.0, 50.0, 150.0]
    lanes = {
        "101": {
            "id": 101,
            "is_intersection": False,
            "lane_type": "VEHICLE",
            "left_lane_boundary": [pt(x, 0.0) for x in xs],
            "right_lane_boundary": [pt(x, -3.5) for x in xs],
            "left_lane_mark_type": "DASHED_WHITE",
            "right_lane_mark_type": "SOLID_WHITE",
            "left_neighbor_id": 102,
            "right_neighbor_id": None,
            "predecessors": [],
            "successors": [],
        },
        "102": {
            "id": 102,
            "is_intersection": False,
            "lane_type": "VEHICLE",
            "left_lane_boundary": [pt(x, 3.5) for x in xs],
            "right_lane_boundary": [pt(x, 0.0) for x in xs],
            "left_lane_mark_type": "NONE",
            "right_lane_mark_type": "DASHED_WHITE",
            "left_neighbor_id": None,
            "right_neighbor_id": 101,
            "predecessors": [],
            "successors": [],
        },
    }
    vector_map = {
        "pedestrian_crossings": {
            "201": {"id": 201, "edge1": [pt(30.0, -5.5), pt(30.0, 5.5)], "edge2": [pt(34.0, -5.5), pt(34.0, 5.5)]}
        },
        "lane_segments": lanes,
        "drivable_areas": {
            "301": {
                "id": 301,
                "area_boundary": [pt(-50.0, -5.5), pt(150.0, -5.5), pt(150.0, 5.5), pt(-50.0, 5.5)],
            }
        },
    }
    map_path = LOG / "map" / f"log_map_archive_{LOG_ID}____PIT_city_00000.json"
    map_path.write_text(json.dumps(vector_map, indent=1) + "\n")

    for i, (name, _, _, _, offset) in enumerate(CAMERAS):
        folder = LOG / "sensors" / "cameras" / name
        folder.mkdir(parents=True, exist_ok=True)
        portrait = name == "ring_front_center"
        w, h = (48, 64) if portrait else (64, 48)
        extra = [EXTRA_FRONT_STAMP] if portrait else []
        for t in [s + offset for s in FRAME_STAMPS] + extra:
            (folder / f"{t}.jpg").write_bytes(jpeg(w, h, 30 * i))

    total = sum(p.stat().st_size for p in OUT.rglob("*") if p.is_file())
    print(f"wrote {LOG} ({total} bytes)")


if __name__ == "__main__":
    main()
