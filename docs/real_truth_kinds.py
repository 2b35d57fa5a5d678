#!/usr/bin/env python3
"""Where on a raster-derived boundary truth the node's road edges fall (README "Real roads").

Usage: .venv/bin/python docs/real_truth_kinds.py MAP_BAG BAG DATASET

MAP_BAG is written by `genmapping replay BAG --out MAP_BAG`, DATASET is the `genmapping
nuscenes` output of the same scene converted from the semantic-prior raster (every frame has
`drivable.png`). The true boundary cells of each frame are split by the non-drivable region
they border: enclosed (a region the drivable area surrounds inside the grid: islands, medians,
refuges, whose outline is a kerb) or open (the rest: where the raster ends at the back of a
sidewalk, at buildings, or at the grid's edge). For each kind it prints the share of the true
cells, the node's recall (true cells within one cell of a node boundary cell) and the same
recall for the node's map of the frame half the drive away, a control with the node's own
density and line structure that knows nothing of this frame. Only numpy, rosbags and Pillow,
so the test venv runs it.
"""

import json
import sys
from collections import deque
from pathlib import Path

import numpy as np
from PIL import Image

from real_chance import CLASSES, dilate, grid, node_classes, read

BOUNDARY = 3
# Cells around an enclosed region whose true boundary counts as that region's outline: the
# outline is drawn 5 cells wide, so its far side lies 3 cells out at most.
ENCLOSED_REACH = 3


def enclosed_regions(non_drivable):
    """Cells of the 4-connected non-drivable regions that do not touch the grid's border."""
    h, w = non_drivable.shape
    seen = np.zeros_like(non_drivable)
    out = np.zeros_like(non_drivable)
    for r0, c0 in zip(*np.nonzero(non_drivable)):
        if seen[r0, c0]:
            continue
        seen[r0, c0] = True
        cells, queue, border = [], deque([(r0, c0)]), False
        while queue:
            r, c = queue.popleft()
            cells.append((r, c))
            border |= r in (0, h - 1) or c in (0, w - 1)
            for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if 0 <= rr < h and 0 <= cc < w and non_drivable[rr, cc] and not seen[rr, cc]:
                    seen[rr, cc] = True
                    queue.append((rr, cc))
        if not border:
            rows, cols = zip(*cells)
            out[list(rows), list(cols)] = True
    return out


def main(map_bag, bag, dataset):
    manifest = json.loads((Path(dataset) / "manifest.json").read_text())
    dirs = [f["dir"] for f in manifest["frames"]]
    layers = {
        c: [grid(m) for m in read(map_bag, f"/genmapping_node/map/{n}")]
        for c, n in CLASSES.items()
    }
    truth = [grid(m) for m in read(bag, "/ground_truth/semantic")]
    if not (len(truth) == len(layers[BOUNDARY]) == len(dirs)):
        sys.exit(f"frame counts: truth {len(truth)}, maps {len(layers[BOUNDARY])}, dataset {len(dirs)}")

    def node_boundary(i):
        cls, seen, _ = node_classes(layers, truth[i], i)
        return cls == BOUNDARY, seen

    kinds = ("enclosed", "open")
    totals = {k: np.zeros(3) for k in kinds}  # true cells, node hits, control hits
    n = len(truth)
    for i in range(n):
        path = Path(dataset) / dirs[i] / "drivable.png"
        if not path.is_file():
            sys.exit(f"{path}: not found (is DATASET converted from the raster?)")
        drivable = np.asarray(Image.open(path).convert("L"))
        if drivable.shape != truth[i].shape:
            sys.exit(f"{path}: {drivable.shape} is not the grid's {truth[i].shape}")
        node, seen = node_boundary(i)
        control, _ = node_boundary((i + n // 2) % n)
        near = dilate(enclosed_regions(drivable == 0), ENCLOSED_REACH)
        true = (truth[i] == BOUNDARY) & seen
        hit_node, hit_control = dilate(node, 1), dilate(control, 1)
        for k, m in zip(kinds, (true & near, true & ~near)):
            totals[k] += (m.sum(), (m & hit_node).sum(), (m & hit_control).sum())
    all_true = sum(t[0] for t in totals.values())
    print(f"{n} frames, {int(all_true)} true boundary cells")
    for k, (cells, node, control) in totals.items():
        print(
            f"{k:>8}: {cells / max(all_true, 1):.2f} of the true cells; recall within one cell: "
            f"node {node / max(cells, 1):.3f}, node's map of the frame {n // 2} away "
            f"{control / max(cells, 1):.3f}"
        )


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    main(*sys.argv[1:])
