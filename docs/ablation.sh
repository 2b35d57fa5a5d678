#!/usr/bin/env bash
# The paper's ablation (its Table of principal branch, Tri-EM, forward augmentation, CVML) on
# our data. Every row is a training run on the default weights' data, seeds and
# budget (stage 1 of params/weights/train_default.sh: 5 epochs of a 6-epoch schedule, about
# 75 min here),
# evaluated on the procedural test world of docs/experiments.sh (seed 9002, 40 frames) through
# the nuScenes rig and the Argoverse 2 rig.
#   1. principal branch alone (params/models/lite_principal.yaml), no BiDA, no CVML
#   2. + Tri-EM (the OSM and perspective branches: lite), no BiDA, no CVML
#   3. + forward augmentation (BiDA), no CVML
#   4. + CVML: stage 1 of the default weights (params/weights/genmapping_lite_stage1.bpk)
#
# Usage: docs/ablation.sh TRAIN_DATA_DIR [WORK_DIR]   (default /tmp/genmapping-ablation)
# A run that was interrupted resumes from its last epoch when the script is run again; a
# finished one is not retrained. SMOKE=1 trains one step per epoch, to check the script.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
data=${1:?usage: $0 TRAIN_DATA_DIR [WORK_DIR]}
work=${2:-/tmp/genmapping-ablation}
gm=${GENMAPPING:-target/debug/genmapping}   # cargo build --bin genmapping
mkdir -p "$work"
smoke=()
if [ -n "${SMOKE:-}" ]; then smoke=(--steps-per-epoch 1); fi

epochs_done() { # state.json
  python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["epoch"])' "$1"
}
train() { # name config [train args…]
  local name=$1 config=$2; shift 2
  local out="$work/$name.bpk" resume=()
  if [ -f "$work/$name.state.json" ]; then
    if [ "$(epochs_done "$work/$name.state.json")" -ge 5 ]; then return 0; fi
    resume=(--resume)
  fi
  CONFIG=$config OUT=$out GENMAPPING=$gm STAGE=1 \
    params/weights/train_default.sh "$data" "${resume[@]}" "$@" "${smoke[@]}"
}
train principal params/models/lite_principal.yaml --no-augment --cvml-weight 0
train tri_em lite --no-augment --cvml-weight 0
train bida lite --cvml-weight 0

sim() { # rig dir
  [ -f "$2/manifest.json" ] || "$gm" sim --rig "params/rigs/$1.yaml" --world procedural \
    --seed 9002 --frames 40 --image-size 800x450 --out "$2" > /dev/null
}
sim nuscenes "$work/nusc-proc"
sim argoverse2 "$work/av2-proc"
ev() { # name config weights
  for set in nusc-proc av2-proc; do
    "$gm" eval --config "$2" --weights "$3" --data "$work/$set" \
      --json "$work/$1-$set.json" --force > /dev/null
  done
}
ev principal params/models/lite_principal.yaml "$work/principal.bpk"
ev tri_em lite "$work/tri_em.bpk"
ev bida lite "$work/bida.bpk"
ev cvml lite params/weights/genmapping_lite_stage1.bpk

python3 - "$work" <<'PY'
import json, sys
w = sys.argv[1]
def j(name):
    with open(f"{w}/{name}.json") as f:
        return json.load(f)
def row(cells):
    return "| " + " | ".join(cells) + " |"
print("Ablation (procedural seed 9002, OSM prior on where the network has the branch), mIoU:\n")
print(row(["principal", "Tri-EM", "forward aug.", "CVML", "nuScenes rig", "Argoverse 2 rig", "ratio"]))
print(row(["---"] * 4 + ["---:"] * 3))
for name, on in [("principal", 1), ("tri_em", 2), ("bida", 3), ("cvml", 4)]:
    a, b = j(f"{name}-nusc-proc")["miou"], j(f"{name}-av2-proc")["miou"]
    marks = ["✓" if i < on else "" for i in range(4)]
    print(row(marks + [f"{a:.3f}", f"{b:.3f}", f"{b / a:.3f}" if a > 0 else "–"]))
PY
