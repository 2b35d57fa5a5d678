#!/usr/bin/env python3
"""Contact sheet of replays: every frame's prediction under each weights file, and its truth.

Usage: docs/real_sheet.py OUT.png RENDERS_DIR... [--per-row N] [--shrink K] [--title TEXT]

Each RENDERS_DIR is the `--png` folder of one `genmapping replay` of the same bag (one per
weights file, in the order given); the truth panel comes from the first. For every frame the
sheet shows the prediction panel of each replay and then the ground-truth panel, each shrunk
K times (default 4), N frames to a row (default 8). Needs Python with numpy and Pillow
(tests/setup.sh makes such a .venv).
"""
import argparse
import os
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

# `genmapping replay --png` lays out IPM, [prior], prediction, truth and polylines side by
# side on this background colour (bin/genmapping/render.rs); the sheet uses the same.
GAP = 10
BG = (30, 30, 30)
LABEL_H = 14


def panel_spans(im):
    """The [start, end) pixel columns of each panel of a replay mosaic, left to right."""
    # The gaps are the columns of the mosaic's background colour from top to bottom; panels
    # always hold the IPM image or a class colour somewhere in each column.
    gap = (np.asarray(im) == BG).all(axis=(0, 2))
    spans, start = [], None
    for x, g in enumerate(list(gap) + [True]):
        if not g and start is None:
            start = x
        elif g and start is not None:
            spans.append((start, x))
            start = None
    return spans


def panels(path):
    """The prediction and truth panels of one replay PNG."""
    im = Image.open(path).convert("RGB")
    spans = panel_spans(im)
    if len(spans) < 4:
        sys.exit(f"{path}: {len(spans)} panels, not a replay mosaic with ground truth")
    crop = lambda k: im.crop((spans[k][0], 0, spans[k][1], im.height))
    return crop(-3), crop(-2)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("renders", nargs="+")
    ap.add_argument("--per-row", type=int, default=8)
    ap.add_argument("--shrink", type=int, default=4)
    ap.add_argument("--title", default="")
    a = ap.parse_args()
    if a.per_row < 1 or a.shrink < 1:
        sys.exit("real_sheet: --per-row and --shrink take whole numbers of at least 1")
    dirs = [Path(d) for d in a.renders]
    frames = sorted(p.name for p in dirs[0].glob("frame_*.png"))
    if not frames:
        sys.exit(f"{dirs[0]}: no frame_*.png")
    for d in dirs[1:]:
        missing = [f for f in frames if not (d / f).is_file()]
        if missing:
            sys.exit(f"{d}: lacks {missing[0]} (and {len(missing) - 1} more)")
    tiles = []
    for f in frames:
        preds = [panels(d / f)[0] for d in dirs]
        truth = panels(dirs[0] / f)[1]
        row = [p.resize((p.width // a.shrink, p.height // a.shrink), Image.BOX) for p in preds + [truth]]
        tw = sum(p.width for p in row) + 2 * (len(row) - 1)
        tile = Image.new("RGB", (tw, row[0].height + LABEL_H), BG)
        x = 0
        for p in row:
            tile.paste(p, (x, LABEL_H))
            x += p.width + 2
        ImageDraw.Draw(tile).text((2, 1), f"frame {int(f[6:10])}", fill=(220, 220, 220))
        tiles.append(tile)
    tw, th = tiles[0].size
    cols = min(a.per_row, len(tiles))
    rows = -(-len(tiles) // cols)
    top = LABEL_H + 4 if a.title else 0
    sheet = Image.new("RGB", (cols * (tw + GAP) - GAP, top + rows * (th + GAP) - GAP), BG)
    if a.title:
        ImageDraw.Draw(sheet).text((2, 2), a.title, fill=(240, 240, 240))
    for i, t in enumerate(tiles):
        sheet.paste(t, ((i % cols) * (tw + GAP), top + (i // cols) * (th + GAP)))
    # A palette image keeps the sheet small; the panels hold few distinct colours once shrunk.
    # Written beside the target and renamed, so an interrupted run leaves the old sheet whole.
    tmp = Path(a.out + ".partial")
    sheet.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(tmp, format="PNG", optimize=True)
    os.replace(tmp, a.out)
    print(f"{a.out}: {len(tiles)} frames, {sheet.width}×{sheet.height}")


if __name__ == "__main__":
    try:
        main()
    except (OSError, ValueError) as e:
        # An unreadable or foreign PNG (Pillow's errors are of these kinds), or an unwritable OUT.
        sys.exit(f"real_sheet: {e}")
