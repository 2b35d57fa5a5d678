#!/usr/bin/env bash
# README "Real roads", the heading table: the floor test's synthetic drive (procedural seed
# 9001, 12 frames, nuScenes rig, with its prior) rendered with the ego turned off its heading
# per frame, uniformly within ±5°, ±15° and ±30°, and scored with each weights file given.
#
# Usage: docs/heading_robustness.sh WORK_DIR CONFIG WEIGHTS…   (e.g. lite params/weights/genmapping_lite.bpk)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
work=${1:?usage: $0 WORK_DIR CONFIG WEIGHTS…}
config=${2:?CONFIG}
shift 2
[ $# -gt 0 ] || { echo "usage: $0 WORK_DIR CONFIG WEIGHTS…" >&2; exit 2; }
gm=${GENMAPPING:-target/debug/genmapping}   # cargo build --bin genmapping
export RUST_LOG=${RUST_LOG:-warn}   # the tools' progress logs, not the table
mkdir -p "$work"
drive() { # jitter_deg dir
  local flag=()
  [ "$1" = 0 ] || flag=(--yaw-jitter "$1")
  [ -f "$2/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world procedural \
    --seed 9001 --frames 12 --image-size 800x450 --out "$2" "${flag[@]}" > /dev/null
}
echo "| weights | aligned | ±5° | ±15° | ±30° |"
echo "| --- | ---: | ---: | ---: | ---: |"
for w in "$@"; do
  cells=()
  for j in 0 5 15 30; do
    d="$work/floor-9001-yaw$j"
    drive "$j" "$d"
    json="$work/$(basename "${w%.bpk}")-yaw$j.json"
    "$gm" eval --data "$d" --config "$config" --weights "$w" --json "$json" --force > /dev/null
    cells+=("$(python3 -c 'import json,sys; print("%.3f" % json.load(open(sys.argv[1]))["miou"])' "$json")")
  done
  echo "| $w | ${cells[0]} | ${cells[1]} | ${cells[2]} | ${cells[3]} |"
done
