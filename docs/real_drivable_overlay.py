#!/usr/bin/env python3
"""The drivable-area raster a nuScenes conversion scores against, tinted over the IPM image.

Usage: docs/real_drivable_overlay.py OUT.png DATASET RENDERS_DIR FRAME... [--shrink K]

DATASET is the output of `genmapping nuscenes` for a scene whose truth is the semantic-prior
raster (each frame then has `drivable.png`), RENDERS_DIR the `--png` folder of a `genmapping
replay` of that scene's bag, FRAME the frame indices to show. For each frame the picture puts
the IPM image and the same image with the raster's drivable cells tinted blue side by side,
forward up and left on the left, so the outline the boundary class is drawn from can be read
against what the cameras see (kerbs, sidewalks, islands). Needs Python with numpy and Pillow
(tests/setup.sh makes such a .venv).
"""
import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

# The replay mosaic's layout and colours, read as the contact sheet reads them.
from real_sheet import BG, GAP, LABEL_H, panel_spans

# As `genmapping render` tints its drivable-area panel.
TINT = np.array([40, 110, 255], dtype=float)


def ipm_panel(path):
    """The first panel (the IPM image) of one replay PNG."""
    im = Image.open(path).convert("RGB")
    spans = panel_spans(im)
    if not spans:
        sys.exit(f"{path}: no panel found")
    start, end = spans[0]
    return np.asarray(im)[:, start:end]


def drivable_panel(path, shape):
    """`drivable.png` (grid layout: row 0 at y_min, column 0 at x_min) turned as the replay
    draws its panels (forward up, left on the left) and scaled to `shape`."""
    d = np.asarray(Image.open(path).convert("L"))
    turned = d[::-1, ::-1].T
    h, w = shape
    if h % turned.shape[0] or w % turned.shape[1] or h // turned.shape[0] != w // turned.shape[1]:
        sys.exit(f"{path}: {d.shape[1]}×{d.shape[0]} does not tile a {w}×{h} panel")
    s = h // turned.shape[0]
    return np.kron(turned, np.ones((s, s), dtype=turned.dtype))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("dataset")
    ap.add_argument("renders")
    ap.add_argument("frames", nargs="+", type=int)
    ap.add_argument("--shrink", type=int, default=1)
    a = ap.parse_args()
    tiles = []
    for k in a.frames:
        render = Path(a.renders) / f"frame_{k:04d}.png"
        drivable = Path(a.dataset) / "frames" / f"{k:06d}" / "drivable.png"
        for p in (render, drivable):
            if not p.is_file():
                sys.exit(f"{p}: not found")
        ipm = ipm_panel(render).astype(float)
        mask = drivable_panel(drivable, ipm.shape[:2]) == 1
        tinted = ipm.copy()
        tinted[mask] = 0.55 * tinted[mask] + 0.45 * TINT
        pair = np.concatenate([ipm, np.full((ipm.shape[0], GAP, 3), BG), tinted], axis=1)
        im = Image.fromarray(pair.clip(0, 255).astype(np.uint8))
        if a.shrink > 1:
            im = im.resize((im.width // a.shrink, im.height // a.shrink), Image.BILINEAR)
        tile = Image.new("RGB", (im.width, im.height + LABEL_H), BG)
        tile.paste(im, (0, LABEL_H))
        ImageDraw.Draw(tile).text((2, 1), f"frame {k}: IPM | drivable raster", fill=(230, 230, 230))
        tiles.append(tile)
    w = sum(t.width for t in tiles) + GAP * (len(tiles) - 1)
    sheet = Image.new("RGB", (w, max(t.height for t in tiles)), BG)
    x = 0
    for t in tiles:
        sheet.paste(t, (x, 0))
        x += t.width + GAP
    sheet.save(a.out)


if __name__ == "__main__":
    main()
