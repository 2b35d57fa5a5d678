#!/usr/bin/env bash
# Regenerates the training data of the default weights and trains them in two stages.
# Usage: params/weights/train_default.sh DATA_DIR [--resume] [MORE TRAIN ARGS…]
#
# Stage 1 (about 75 min on 2 cores): the synthetic recipe, from random weights, into
# genmapping_lite_stage1.bpk: 5 epochs of a 6-epoch cosine schedule from 2.5e-4.
# Stage 2 (about 20 min): the real-roads recipe, a fine-tune of stage 1 on the same seeds with
# the procedural worlds rendered with raised islands and wide roads (`sim --islands --wide`),
# photometric augmentation of every camera image and the OSM prior left out of half the
# samples, 2 epochs from 1e-4, into genmapping_lite.bpk (the embedded default). Stage 2 starts
# from the committed stage-1 weights, so it can be rerun alone: STAGE=2.
#
# CONFIG=baseline trains the camera-baked baseline the same way into baseline_stage1.bpk and
# baseline.bpk (README "Experiments"); CONFIG=FILE with OUT=W.bpk trains any other
# configuration (docs/ablation.sh runs STAGE=1 only). STAGE=1 or STAGE=2 runs one stage
# (STAGE1=W.bpk names the weights stage 2 starts from); --resume and MORE TRAIN ARGS go to
# the stage(s) run.
# Seeds: training worlds 1–60 (procedural) and 101–102 (Karlsruhe Lanelet2), validation world
# 5000. Test sets (floor test, README tables) use seeds ≥ 9000, never seen here; the real
# frames of README "Real roads" are never trained on.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
data=${1:?usage: $0 DATA_DIR [--resume] [MORE TRAIN ARGS…]}
shift
gm=${GENMAPPING:-target/debug/genmapping}
config=${CONFIG:-lite}
stage=${STAGE:-both}
case "$config" in
  lite) out=${OUT:-params/weights/genmapping_lite.bpk} ;;
  baseline) out=${OUT:-params/weights/baseline.bpk} ;;
  *) out=${OUT:?OUT=W.bpk is needed with CONFIG=$config} ;;
esac
# With STAGE=1 alone the stage-1 weights are the output.
if [ "$stage" = 1 ]; then stage1=$out; else stage1=${STAGE1:-${out%.bpk}_stage1.bpk}; fi
mkdir -p "$data"
# Stage 1 renders plain worlds. Stage 2 renders the worlds of SIM_FLAGS (default "--islands
# --wide"; any of --islands --oblique --edges --furniture --city --heavy --lots --wide
# --yaw-jitter DEG, or SIM_FLAGS= for plain worlds) into folders of their own; --islands, --oblique, --lots and
# --wide change the procedural worlds only. ISLANDS=1 is SIM_FLAGS=--islands. The README's
# world experiments are `SIM_FLAGS=... STAGE=2 OUT=W.bpk
# STAGE1=params/weights/genmapping_lite_stage1.bpk`.
if [ "${ISLANDS:-0}" = 1 ]; then SIM_FLAGS=--islands; fi
read -r -a look2 <<< "${SIM_FLAGS---islands --wide}"
# Stage 1 can take another look and more train flags too (README "Real roads", the one-stage
# row: SIM_FLAGS1="--islands --wide" TRAIN_FLAGS1="--photometric --osm-dropout 0.5" STAGE=1
# OUT=W.bpk); unset, stage 1 is the synthetic recipe above.
read -r -a look1 <<< "${SIM_FLAGS1-}"
read -r -a train1 <<< "${TRAIN_FLAGS1-}"
tag() { local t="" f; for f in "$@"; do t+="-${f#--}"; done; echo "$t"; }
render() { # LOOK…: renders the training worlds in that look, prints their folders joined by commas
  local look=("$@") klook=() sets=() f seed d
  for f in "${look[@]}"; do
    case "$f" in --islands | --oblique | --lots | --wide) ;; *) klook+=("$f") ;; esac
  done
  for seed in $(seq 1 60); do
    d="$data/proc$(tag "${look[@]}")-$seed"
    [ -f "$d/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world procedural \
      --seed "$seed" --frames 12 --image-size 800x450 --out "$d" "${look[@]}" >&2
    sets+=("$d")
  done
  for seed in 101 102; do
    d="$data/karlsruhe$(tag "${klook[@]}")-$seed"
    [ -f "$d/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world lanelet2 \
      --seed "$seed" --frames 40 --image-size 800x450 --out "$d" "${klook[@]}" >&2
    sets+=("$d")
  done
  (IFS=,; echo "${sets[*]}")
}
val="$data/val-5000"
[ -f "$val/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world procedural \
  --seed 5000 --frames 12 --image-size 800x450 --out "$val"
resume=0
if [ "${1:-}" = "--resume" ]; then resume=1; shift; fi
if [ "$stage" != 2 ]; then
  # A fresh run replaces the weights it rebuilds; --resume continues them instead.
  r=(--force); if [ $resume = 1 ]; then r=(--resume "$stage1"); fi
  all=$(render "${look1[@]}")
  "$gm" train --config "$config" --data "$all" --val-data "$val" \
    --epochs 6 --stop-after 5 --batch 2 --seed 1 "${train1[@]}" --out "$stage1" "${r[@]}" "$@"
fi
if [ "$stage" != 1 ]; then
  r=(--init "$stage1" --force)
  if [ $resume = 1 ] && [ -f "${out%.bpk}.state.json" ]; then r=(--resume "$out"); fi
  all=$(render "${look2[@]}")
  "$gm" train --config "$config" --data "$all" --val-data "$val" \
    --epochs 2 --batch 2 --seed 1 --lr 1e-4 --min-lr 1e-5 --photometric --osm-dropout 0.5 \
    --out "$out" "${r[@]}" "$@"
fi
