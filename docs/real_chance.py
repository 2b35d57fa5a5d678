"""How far above chance the node's maps of real frames are (README "Experiments", Real roads).

Reads a map bag written by `genmapping replay BAG --out MAP_BAG --debug-ipm` and the input bag
BAG (its `/ground_truth/semantic`), and prints per labelled class, pooled over the frames:
- IoU of the node's map, the IoU expected of the same number of cells per frame spread at
  random over the cells the cameras see (chance), and the IoU of calling every seen cell that
  class (where the truth covers much of the grid, this trivial map scores well);
- for boundary, the precision within d metres (the share of predicted cells within d of a true
  boundary cell) of the node, of a plain gradient detector on the same IPM images (the top-K
  Sobel magnitudes, K = the node's cell count in that frame) and of random cells; and the
  detector against the truth mirrored, which must fall to the random level if the truth is
  registered with the images at all;
- the same precision within 0.5 m in rings of range from the ego, the detector taking as many
  cells in each ring as the node has there;
- how much boundary IoU the IPM's local edge evidence buys at all: the detector and random
  cells told how many true boundary cells each frame has, taking that many (1x) or a multiple
  of it, up to 4x (more cells than that only spreads them over the grid); and the node's own
  boundary probability told the same, which no threshold on the published layer can beat;
- per class, the share of the node's cells and of the true ones whose line runs within 15°,
  15–45° or beyond 45° of the ego's heading (the grid's x axis; the direction from the
  structure tensor of the class mask), and how much a frame's cells overlap those of a frame
  ten or more frames away (mean IoU over such pairs; n/a for a shorter drive): a map drawn
  from a template rather than from the images runs along the heading and looks alike from
  frame to frame.

Usage: .venv/bin/python docs/real_chance.py MAP_BAG BAG   (tests/setup.sh makes .venv)
Only numpy and rosbags, so the test venv runs it.
"""

import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader, AnyReaderError

CLASSES = {1: "divider", 2: "ped_crossing", 3: "boundary"}
TOLERANCES_M = (0.5, 1.0, 2.0)
RING_TOLERANCE_M = TOLERANCES_M[0]
RINGS_M = ((0.0, 8.0), (8.0, 15.0), (15.0, 22.0), (22.0, float("inf")))
# Cells the edge-evidence bound takes per frame, as multiples of the true boundary count.
COUNT_MULTIPLES = (0.5, 1.0, 2.0, 4.0)
# Bins of line direction against the heading, degrees.
DIRECTION_BINS = (15.0, 45.0)
# Frames at least this far apart are "elsewhere" for the template overlap (5 s of key frames).
DISTANT_FRAMES = 10


def read(bag, topic):
    """The messages of one topic, in log order."""
    with AnyReader([Path(bag)]) as r:
        cons = [c for c in r.connections if c.topic == topic]
        if not cons:
            sys.exit(f"{bag}: no topic {topic}")
        return [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages(connections=cons)]


def grid(msg):
    return np.array(msg.data, dtype=np.int16).reshape(msg.info.height, msg.info.width)


def ranges(msg):
    """Distance from the grid frame's origin (the ego) of every cell centre, metres."""
    info = msg.info
    rows, cols = np.mgrid[0 : info.height, 0 : info.width]
    x = info.origin.position.x + (cols + 0.5) * info.resolution
    y = info.origin.position.y + (rows + 0.5) * info.resolution
    return np.hypot(x, y)


def shifted(m, dr, dc):
    """m moved by (dr, dc) cells, False where it moved in from outside."""
    out = np.zeros_like(m)
    h, w = m.shape
    out[max(dr, 0) : h + min(dr, 0), max(dc, 0) : w + min(dc, 0)] = m[
        max(-dr, 0) : h + min(-dr, 0), max(-dc, 0) : w + min(-dc, 0)
    ]
    return out


def dilate(m, radius):
    """Cells within `radius` cells of a set cell (a disk)."""
    out = m.copy()
    r = int(radius)
    for dr in range(-r, r + 1):
        for dc in range(-r, r + 1):
            if (dr or dc) and dr * dr + dc * dc <= radius * radius:
                out |= shifted(m, dr, dc)
    return out


def erode(m, radius):
    return ~dilate(~m, radius)


def blur(img, passes=3):
    """A Gaussian-like smoothing (repeated 1-2-1 box) that keeps edges of a few cells."""
    for _ in range(passes):
        p = np.pad(img, 1, mode="edge")
        img = (p[:-2, 1:-1] + 2 * p[1:-1, 1:-1] + p[2:, 1:-1]) / 4
        p = np.pad(img, 1, mode="edge")
        img = (p[1:-1, :-2] + 2 * p[1:-1, 1:-1] + p[1:-1, 2:]) / 4
    return img


def sobel(img):
    """The Sobel derivatives along columns (x) and rows (y)."""
    p = np.pad(img, 1, mode="edge")
    gx = (p[:-2, 2:] + 2 * p[1:-1, 2:] + p[2:, 2:]) - (p[:-2, :-2] + 2 * p[1:-1, :-2] + p[2:, :-2])
    gy = (p[2:, :-2] + 2 * p[2:, 1:-1] + p[2:, 2:]) - (p[:-2, :-2] + 2 * p[:-2, 1:-1] + p[:-2, 2:])
    return gx, gy


def gradient(img):
    return np.hypot(*sobel(img))


def directions(mask):
    """Degrees (0–90) between the line through each cell and the grid's x axis (the heading)."""
    gx, gy = sobel(blur(mask.astype(np.float64), passes=8))
    # The structure tensor, smoothed over a line's width, gives the dominant gradient
    # direction; the line runs across it.
    jxx, jyy, jxy = (blur(v, passes=18) for v in (gx * gx, gy * gy, gx * gy))
    gradient_deg = np.degrees(np.abs(0.5 * np.arctan2(2 * jxy, jxx - jyy)))
    return np.abs(90.0 - gradient_deg)


def direction_shares(masks):
    """Share of the set cells of `masks` in each bin of DIRECTION_BINS (and beyond)."""
    counts = np.zeros(len(DIRECTION_BINS) + 1)
    for m in masks:
        if m.any():
            counts += np.bincount(np.digitize(directions(m)[m], DIRECTION_BINS), minlength=len(counts))
    return counts / max(1.0, counts.sum())


def distant_overlap(masks):
    """Mean IoU of the masks of frames DISTANT_FRAMES or more apart; None with no such pair."""
    v = [
        np.sum(masks[i] & masks[j]) / max(1, np.sum(masks[i] | masks[j]))
        for i in range(len(masks))
        for j in range(i + DISTANT_FRAMES, len(masks))
    ]
    return float(np.mean(v)) if v else None


def top(values, mask, k):
    """The k cells of `mask` with the largest values."""
    v = np.where(mask, values, -np.inf).ravel()
    out = np.zeros(v.shape, bool)
    if k > 0:
        out[np.argpartition(v, -k)[-k:]] = True
    return out.reshape(values.shape) & mask


def node_classes(layers, truth, i):
    """Frame `i`'s class per cell as the node mapped it, background where the cameras see
    nothing or the truth is unknown; those seen, labelled cells; and the published
    probabilities (percent) of each class, in `CLASSES` order."""
    probs = [np.clip(layers[c][i], 0, 100) for c in CLASSES]
    # The published layers are softmax probabilities in percent; background is the rest.
    cls = np.argmax(np.stack([100 - sum(probs)] + probs), axis=0)
    seen = (layers[1][i] >= 0) & (truth >= 0)
    cls[~seen] = 0
    return cls, seen, probs


def main(map_bag, bag):
    layers = {
        c: [grid(m) for m in read(map_bag, f"/genmapping_node/map/{n}")]
        for c, n in CLASSES.items()
    }
    truth_msgs = read(bag, "/ground_truth/semantic")
    truth = [grid(m) for m in truth_msgs]
    ipm = [
        np.frombuffer(bytes(m.data), np.uint8).reshape(m.height, m.width, 3).astype(np.float32)
        for m in read(map_bag, "/genmapping_node/debug/ipm")
    ]
    if not (len(truth) == len(ipm) == len(layers[1])):
        sys.exit(f"frame counts: truth {len(truth)}, ipm {len(ipm)}, maps {len(layers[1])}")
    iou = {c: np.zeros(4) for c in CLASSES}  # I, U, expected I, expected U
    every = {c: np.zeros(2) for c in CLASSES}  # I, U of the map that calls every seen cell c
    names = ("node", "gradient", "random", "mirrored")
    prec = {(name, d): np.zeros(2) for name in names for d in TOLERANCES_M}
    rings = {(name, r): np.zeros(2) for name in names[:3] for r in RINGS_M}
    # The random cells of the bound come from a fixed seed, so a rerun prints the same.
    rng = np.random.default_rng(0)
    bound_names = ("node", "gradient", "random")
    bound = {(name, m): np.zeros(2) for name in bound_names for m in COUNT_MULTIPLES}
    # Ties among the published whole percents are broken at random, from a stream of its own
    # so that the random cells stay the same.
    ties = np.random.default_rng(1)
    node_masks = {c: [] for c in CLASSES}
    truth_masks = {c: [] for c in CLASSES}
    for i, g in enumerate(truth):
        cls, seen, probs = node_classes(layers, g, i)
        for c in CLASSES:
            a, b = cls == c, g == c
            node_masks[c].append(a)
            truth_masks[c].append(b)
            ei = a.sum() * (b & seen).sum() / max(1, seen.sum())
            iou[c] += (np.sum(a & b), np.sum(a | b), ei, a.sum() + b.sum() - ei)
            every[c] += (np.sum(seen & b), np.sum(seen | b))
        b = g == 3
        if not b.any():
            continue
        # The rim of the unseen region is an edge of its own: the detector looks inside it.
        inner = erode(seen, 4)
        node = (cls == 3) & seen
        magnitude = gradient(blur(ipm[i].mean(axis=2)))
        detector = top(magnitude, inner, int(node.sum()))
        resolution = truth_msgs[i].info.resolution
        near = {d: dilate(b, d / resolution) for d in TOLERANCES_M}
        r_m = ranges(truth_msgs[i])
        for lo, hi in RINGS_M:
            ring = (r_m >= lo) & (r_m < hi)
            ring_node = node & ring
            ring_detector = top(magnitude, inner & ring, int(ring_node.sum()))
            for name, cells in (
                ("node", ring_node),
                ("gradient", ring_detector),
                ("random", inner & ring),
            ):
                rings[(name, (lo, hi))] += (np.sum(cells & near[RING_TOLERANCE_M]), cells.sum())
        true_count = int((b & inner).sum())
        probability = probs[2] + ties.random(b.shape)
        for name, values in (
            ("node", probability),
            ("gradient", magnitude),
            ("random", rng.random(b.shape)),
        ):
            for m in COUNT_MULTIPLES:
                # Both sides are labelled cells (`inner` lies inside the seen, labelled ones).
                cells = top(values, inner, int(m * true_count))
                bound[(name, m)] += (np.sum(cells & b), np.sum(cells | b))
        for d in TOLERANCES_M:
            # The mirrored truth's neighbourhood is the truth's, mirrored (the disk is symmetric).
            mirrored = near[d][::-1, ::-1]
            for name, cells, ref in (
                ("node", node, near[d]),
                ("gradient", detector, near[d]),
                ("random", inner, near[d]),
                ("mirrored", detector, mirrored),
            ):
                prec[(name, d)] += (np.sum(cells & ref), cells.sum())
    print(f"{len(truth)} frames")
    for c, name in CLASSES.items():
        i_, u, ei, eu = iou[c]
        if u > 0 and (i_ > 0 or any((g == c).any() for g in truth)):
            e = every[c][0] / max(1, every[c][1])
            print(f"{name}: IoU {i_ / u:.3f}, chance {ei / eu:.3f}, every seen cell {e:.3f}")
    for d in TOLERANCES_M:
        row = ", ".join(f"{n} {prec[(n, d)][0] / max(1, prec[(n, d)][1]):.3f}" for n in names)
        print(f"boundary precision within {d} m: {row}")
    for lo, hi in RINGS_M:
        if rings[("random", (lo, hi))][1] == 0:
            continue
        hits = {n: rings[(n, (lo, hi))] for n in names[:3]}
        row = ", ".join(f"{n} {h[0] / max(1, h[1]):.3f}" for n, h in hits.items())
        print(f"boundary precision within {RING_TOLERANCE_M} m at {lo:g}-{hi:g} m: {row}")
    if bound[("random", 1.0)][1] > 0:
        for name in bound_names:
            row = ", ".join(
                f"{m:g}x {bound[(name, m)][0] / max(1, bound[(name, m)][1]):.3f}"
                for m in COUNT_MULTIPLES
            )
            print(f"boundary IoU given the true count, {name}: {row}")
    lo, hi = DIRECTION_BINS
    bins = (f"<{lo:g}", f"{lo:g}-{hi:g}", f">{hi:g}")
    fmt = lambda v: "n/a" if v is None else f"{v:.3f}"
    for c, name in CLASSES.items():
        labelled = any(m.any() for m in truth_masks[c])
        for who, masks in (("node", node_masks[c]), ("truth", truth_masks[c])):
            if who == "truth" and not labelled:
                continue
            shares = " ".join(f"{b} {v:.2f}" for b, v in zip(bins, direction_shares(masks)))
            print(f"{name} line directions from the heading (deg), {who}: {shares}")
        row = f"node {fmt(distant_overlap(node_masks[c]))}"
        if labelled:
            row += f", truth {fmt(distant_overlap(truth_masks[c]))}"
        print(f"{name} IoU between frames {DISTANT_FRAMES}+ apart: {row}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    try:
        main(sys.argv[1], sys.argv[2])
    except (AnyReaderError, OSError, ValueError) as e:
        # A missing or foreign bag, or a grid whose size does not match its data.
        sys.exit(f"real_chance: {e}")
