"""An independent raster of OSM ways around a fix, compared with the node's ~/debug/osm_prior.

Written from the conventions alone (REP-103 ENU, yaw counter-clockwise from east, base_link x
forward / y left, nav_msgs/OccupancyGrid row-major from its origin), sharing no code with the
node: the same code on both sides could not catch a yaw, axis or row-order error.

    osm_raster.py --osm ways.osm --lat LAT --lon LON --yaw RAD --grid grid.json --got cells.bin

grid.json holds the received grid's info (width, height, resolution, origin_x, origin_y);
cells.bin its data as int8. Prints JSON: precision and recall of the node's road cells (100)
against this raster within --tolerance cells, and the cell counts.
"""

import argparse
import json
import math
import sys
import xml.etree.ElementTree as ET

import numpy as np

WGS84_A = 6378137.0
WGS84_E2 = 6.69437999014e-3


def read_ways(path):
    """[(lat, lon) polyline] of every way in an OSM XML file."""
    root = ET.parse(path).getroot()
    nodes = {
        n.get("id"): (float(n.get("lat")), float(n.get("lon")))
        for n in root.iter("node")
    }
    ways = []
    for w in root.iter("way"):
        pts = [nodes[nd.get("ref")] for nd in w.iter("nd") if nd.get("ref") in nodes]
        if len(pts) >= 2:
            ways.append(pts)
    return ways


def to_ego(lat, lon, lat0, lon0, yaw):
    """Local tangent plane at the fix (radii of curvature of WGS84), then into base_link."""
    phi = math.radians(lat0)
    s2 = math.sin(phi) ** 2
    meridian = WGS84_A * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s2) ** 1.5
    normal = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s2)
    east = np.radians(lon - lon0) * normal * math.cos(phi)
    north = np.radians(lat - lat0) * meridian
    c, s = math.cos(yaw), math.sin(yaw)
    return c * east + s * north, -s * east + c * north


def raster(ways, lat0, lon0, yaw, g, thickness):
    w, h, res = g["width"], g["height"], g["resolution"]
    xs = g["origin_x"] + (np.arange(w) + 0.5) * res
    ys = g["origin_y"] + (np.arange(h) + 0.5) * res
    cx, cy = np.meshgrid(xs, ys)  # rows along y, columns along x: row-major data
    half = thickness * res / 2.0
    lo_x, hi_x = xs[0] - half - res, xs[-1] + half + res
    lo_y, hi_y = ys[0] - half - res, ys[-1] + half + res
    road = np.zeros((h, w), dtype=bool)
    for pts in ways:
        arr = np.array(pts)
        ex, ey = to_ego(arr[:, 0], arr[:, 1], lat0, lon0, yaw)
        for i in range(len(ex) - 1):
            ax, ay, bx, by = ex[i], ey[i], ex[i + 1], ey[i + 1]
            if max(ax, bx) < lo_x or min(ax, bx) > hi_x or max(ay, by) < lo_y or min(ay, by) > hi_y:
                continue
            dx, dy = bx - ax, by - ay
            L2 = dx * dx + dy * dy
            if L2 == 0.0:
                t = np.zeros_like(cx)
            else:
                t = np.clip(((cx - ax) * dx + (cy - ay) * dy) / L2, 0.0, 1.0)
            d2 = (cx - (ax + t * dx)) ** 2 + (cy - (ay + t * dy)) ** 2
            road |= d2 <= half * half
    return road


def dilate(mask, r):
    out = mask.copy()
    h, w = mask.shape
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dx * dx + dy * dy > r * r or (dx == 0 and dy == 0):
                continue
            src = mask[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)]
            out[max(0, dy):h - max(0, -dy), max(0, dx):w - max(0, -dx)] |= src
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--osm", required=True)
    ap.add_argument("--lat", type=float, required=True)
    ap.add_argument("--lon", type=float, required=True)
    ap.add_argument("--yaw", type=float, required=True)
    ap.add_argument("--grid", required=True)
    ap.add_argument("--got", required=True)
    ap.add_argument("--thickness", type=float, default=5.0)
    ap.add_argument("--tolerance", type=int, default=2)
    a = ap.parse_args()
    with open(a.grid) as f:
        g = json.load(f)
    got = np.fromfile(a.got, dtype=np.int8)
    if got.size != g["width"] * g["height"]:
        sys.exit(f"{a.got}: {got.size} cells, the grid has {g['width'] * g['height']}")
    got = got.reshape(g["height"], g["width"])
    want = raster(read_ways(a.osm), a.lat, a.lon, a.yaw, g, a.thickness)
    got_road = got == 100
    near_want = dilate(want, a.tolerance)
    near_got = dilate(got_road, a.tolerance)
    n_got, n_want = int(got_road.sum()), int(want.sum())
    print(json.dumps({
        "precision": float((got_road & near_want).sum() / n_got) if n_got else 0.0,
        "recall": float((want & near_got).sum() / n_want) if n_want else 0.0,
        "road_cells_got": n_got,
        "road_cells_want": n_want,
        "unknown_cells_got": int((got == -1).sum()),
    }))


if __name__ == "__main__":
    main()
