#!/usr/bin/env bash
# Regenerates the experiment tables of README "Experiments" for the weights built
# into the binary (or WEIGHTS=FILE): generalization across rigs and worlds, with and without
# the OSM prior, and robustness to the seven image corruptions; and the same generalization
# table for the camera-baked baseline (params/weights/baseline.bpk, or BASELINE=FILE).
#
# Usage: docs/experiments.sh [WORK_DIR]     (default /tmp/genmapping-experiments)
# Test worlds: procedural seed 9002 and Karlsruhe (Lanelet2) seed 9102, 40 frames each, never
# used in training (params/weights/train_default.sh uses 1–60, 101, 102, 5000).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
work=${1:-/tmp/genmapping-experiments}
gm=${GENMAPPING:-target/debug/genmapping}   # cargo build --bin genmapping
weights=()
if [ -n "${WEIGHTS:-}" ]; then weights=(--weights "$WEIGHTS"); fi
baseline=${BASELINE:-params/weights/baseline.bpk}
mkdir -p "$work"

sim() { # rig world seed dir
  [ -f "$4/manifest.json" ] || "$gm" sim --rig "params/rigs/$1.yaml" --world "$2" --seed "$3" \
    --frames 40 --image-size 800x450 --out "$4" > /dev/null
}
sim nuscenes procedural 9002 "$work/nusc-proc"
sim argoverse2 procedural 9002 "$work/av2-proc"
sim nuscenes lanelet2 9102 "$work/nusc-karl"
sim argoverse2 lanelet2 9102 "$work/av2-karl"

ev() { # name data [eval args…]
  local name=$1 data=$2; shift 2
  "$gm" eval --data "$data" "${weights[@]}" --json "$work/$name.json" --force "$@" > /dev/null
}
for set in nusc-proc av2-proc nusc-karl av2-karl; do
  ev "$set" "$work/$set"
  ev "$set-noosm" "$work/$set" --no-osm
done
for set in nusc-proc av2-proc nusc-karl av2-karl; do
  "$gm" eval --config baseline --weights "$baseline" --data "$work/$set" \
    --json "$work/base-$set.json" --force > /dev/null
  "$gm" eval --config baseline --weights "$baseline" --data "$work/$set" --no-osm \
    --json "$work/base-$set-noosm.json" --force > /dev/null
done
for c in brightness camera_crash fog frame_lost color_quant snow motion_blur; do
  for level in easy hard; do
    ev "corrupt-$c-$level" "$work/nusc-proc" --corruption "$c:$level"
  done
done

python3 - "$work" <<'PY'
import json, sys
w = sys.argv[1]
def j(name):
    with open(f"{w}/{name}.json") as f:
        return json.load(f)
def row(cells):
    return "| " + " | ".join(cells) + " |"
print("Generalization (trained on the nuScenes rig, procedural + Karlsruhe worlds), mIoU:\n")
print(row(["world", "prior", "model", "nuScenes rig", "Argoverse 2 rig", "ratio AV2 / nuScenes", "nuScenes mAP", "AV2 mAP"]))
print(row(["---"] * 3 + ["---:"] * 5))
for world, key in [("procedural (seed 9002)", "proc"), ("Karlsruhe Lanelet2 (seed 9102)", "karl")]:
    for prior, suffix in [("OSM", ""), ("none", "-noosm")]:
        for model, pre in [("GenMapping lite", ""), ("camera-baked baseline", "base-")]:
            a, b = j(f"{pre}nusc-{key}{suffix}"), j(f"{pre}av2-{key}{suffix}")
            print(row([world, prior, model, f"{a['miou']:.3f}", f"{b['miou']:.3f}",
                       f"{b['miou'] / a['miou']:.3f}" if a['miou'] > 0 else "–",
                       f"{a['map']:.3f}", f"{b['map']:.3f}"]))
print("\nRobustness (nuScenes rig, procedural seed 9002, OSM prior on), mIoU:\n")
clean = j("nusc-proc")["miou"]
print(row(["corruption", "easy", "hard"]))
print(row(["---", "---:", "---:"]))
print(row(["none", f"{clean:.3f}", f"{clean:.3f}"]))
for c in ["brightness", "camera_crash", "fog", "frame_lost", "color_quant", "snow", "motion_blur"]:
    print(row([c] + [f"{j(f'corrupt-{c}-{l}')['miou']:.3f}" for l in ("easy", "hard")]))
PY
