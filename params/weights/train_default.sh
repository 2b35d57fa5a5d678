#!/usr/bin/env bash
# Regenerates the training data of the default weights and trains them (issue #5).
# Usage: params/weights/train_default.sh DATA_DIR [--resume] [MORE TRAIN ARGS…]
# CONFIG=baseline trains the camera-baked baseline on the same data, seeds and schedule into
# params/weights/baseline.bpk (README "Experiments"); CONFIG=FILE with OUT=W.bpk trains any
# other configuration (docs/ablation.sh). The budget: 5 epochs of a 6-epoch cosine schedule.
# Seeds: training worlds 1–60 (procedural) and 101–102 (Karlsruhe Lanelet2), validation world
# 5000. Test sets (floor test, README tables) use seeds ≥ 9000, never seen here.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
data=${1:?usage: $0 DATA_DIR [--resume] [MORE TRAIN ARGS…]}
shift
gm=${GENMAPPING:-target/debug/genmapping}
config=${CONFIG:-lite}
case "$config" in
  lite) out=${OUT:-params/weights/genmapping_lite.bpk} ;;
  baseline) out=${OUT:-params/weights/baseline.bpk} ;;
  *) out=${OUT:?OUT=W.bpk is needed with CONFIG=$config} ;;
esac
mkdir -p "$data"
sets=()
for seed in $(seq 1 60); do
  d="$data/proc-$seed"
  [ -f "$d/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world procedural \
    --seed "$seed" --frames 12 --image-size 800x450 --out "$d"
  sets+=("$d")
done
for seed in 101 102; do
  d="$data/karlsruhe-$seed"
  [ -f "$d/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world lanelet2 \
    --seed "$seed" --frames 40 --image-size 800x450 --out "$d"
  sets+=("$d")
done
val="$data/val-5000"
[ -f "$val/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world procedural \
  --seed 5000 --frames 12 --image-size 800x450 --out "$val"
resume=()
if [ "${1:-}" = "--resume" ]; then resume=(--resume "$out"); shift; fi
"$gm" train --config "$config" --data "$(IFS=,; echo "${sets[*]}")" --val-data "$val" \
  --epochs 6 --stop-after 5 --batch 2 --seed 1 --out "$out" "${resume[@]}" "$@"
