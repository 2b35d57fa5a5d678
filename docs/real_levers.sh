#!/usr/bin/env bash
# The real-roads lever table of README "Experiments": each row fine-tunes the stage-1 weights
# (params/weights/genmapping_lite_stage1.bpk) for one epoch over 400 training frames
# (procedural 1–30 and Karlsruhe 101, plain or `sim --randomize`), then scores it on real
# frames without a prior and on the floor test's synthetic drive.
#
# Usage: docs/real_levers.sh WORK_DIR NUSCENES_DATASET OPENLANE_DATASET
#   (the datasets as `genmapping nuscenes` / `genmapping openlane` write them)
# Levers are chosen on NUSCENES frames 0–19 and OPENLANE frame 0; 20–39 and frame 1 are
# reported. A finished row is not retrained; ROWS=NAME,NAME runs only those. About 5 min a row
# on 2 cores.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
work=${1:?usage: $0 WORK_DIR NUSCENES_DATASET OPENLANE_DATASET}
nusc=${2:?NUSCENES_DATASET}
ol=${3:?OPENLANE_DATASET}
gm=${GENMAPPING:-target/debug/genmapping}   # cargo build --bin genmapping
init=params/weights/genmapping_lite_stage1.bpk
mkdir -p "$work"

sim() { # look seed world frames dir
  # look: plain|rand, then +islands (procedural worlds get raised islands; +halfislands: the
  # odd seeds only), +edges (varied curbs and sidewalks), +furniture (poles, trees,
  # barriers), +oblique (side roads at 30–150°, tight bends), +city (tall buildings right
  # behind the sidewalks), +heavy (buses and trucks among the cars), +lots (procedural
  # worlds get parking lots behind the sidewalks), +wide (procedural main roads of one to four
  # lanes each way, the ego in any lane), +yawDEG (the ego turned off its heading by up to DEG),
  # +native (the cameras at the nuScenes rig's own 1600×900 instead of 800×450), +karl6 (see
  # sets)
  local flag=() size=800x450
  case "$1" in rand*) flag=(--randomize) ;; esac
  case "$1" in
    *+halfislands*) [ "$3" = procedural ] && [ $(($2 % 2)) = 1 ] && flag+=(--islands) ;;
    *+islands*) [ "$3" = procedural ] && flag+=(--islands) ;;
  esac
  case "$1" in *+edges*) flag+=(--edges) ;; esac
  case "$1" in *+furniture*) flag+=(--furniture) ;; esac
  case "$1" in *+city*) flag+=(--city) ;; esac
  case "$1" in *+heavy*) flag+=(--heavy) ;; esac
  case "$1" in *+lots*) [ "$3" = procedural ] && flag+=(--lots) ;; esac
  case "$1" in *+wide*) [ "$3" = procedural ] && flag+=(--wide) ;; esac
  case "$1" in *+oblique*) [ "$3" = procedural ] && flag+=(--oblique) ;; esac
  case "$1" in *+yaw*) flag+=(--yaw-jitter "${1##*+yaw}") ;; esac
  case "$1" in *+native*) size=1600x900 ;; esac
  [ -f "$5/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world "$3" \
    --seed "$2" --frames "$4" --image-size "$size" --out "$5" "${flag[@]}" > /dev/null
}
sets() { # look
  # +karl6: the same budget, but 240 of its frames from six Karlsruhe routes (seeds 101–106)
  # and the rest from procedural worlds 1–15, for more of the Lanelet2 map's real geometry.
  local out=() procs=30 karls=(101)
  case "$1" in *+karl6*) procs=15 karls=(101 102 103 104 105 106) ;; esac
  for s in $(seq 1 "$procs"); do sim "$1" "$s" procedural 12 "$work/$1-proc-$s"; out+=("$work/$1-proc-$s"); done
  for s in "${karls[@]}"; do sim "$1" "$s" lanelet2 40 "$work/$1-karl-$s"; out+=("$work/$1-karl-$s"); done
  (IFS=,; echo "${out[*]}")
}
val="$work/val-5000"
[ -f "$val/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world procedural \
  --seed 5000 --frames 12 --image-size 800x450 --out "$val" > /dev/null
floor="$work/floor-9001"
[ -f "$floor/manifest.json" ] || "$gm" sim --rig params/rigs/nuscenes.yaml --world procedural \
  --seed 9001 --frames 12 --image-size 800x450 --out "$floor" > /dev/null

row() { # name look config [train args…]
  local name=$1 look=$2 config=$3; shift 3
  want "$name" || return 0
  if [ ! -f "$work/$name.csv" ]; then
    "$gm" train --config "$config" --data "$(sets "$look")" --val-data "$val" --epochs 1 \
      --batch 2 --seed 1 --lr 1e-4 --min-lr 1e-5 --init "$init" --out "$work/$name.bpk" --force "$@" \
      > "$work/$name.log" 2>&1
  fi
  score "$name" "$config" "$work/$name.bpk"
}
want() { # name: ROWS=a,b runs only those rows (all when unset)
  [ -z "${ROWS:-}" ] || [[ ",$ROWS," == *",$1,"* ]]
}
score() { # name config weights
  local name=$1 w=(--config "$2" --weights "$3") cells=() k=0
  for spec in "$nusc 0..20 2" "$nusc 20..40 2" "$ol 0..1 0" "$ol 1..2 0"; do
    set -- $spec
    k=$((k + 1))
    "$gm" eval --data "$1" --frames "$2" --no-osm "${w[@]}" --json "$work/$name-$k.json" --force > /dev/null
    cells+=("$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1]))["iou"]; f=lambda v: "n/a" if v is None else "%.3f" % v; print(f(d["boundary"]) if sys.argv[2]=="2" else f(d["divider"])+" / "+f(d["boundary"]))' "$work/$name-$k.json" "$3")")
  done
  # Every real frame pooled: Σ intersection / Σ union per class over the four parts.
  cells+=("$(python3 -c '
import json, sys
tot = {}
for p in sys.argv[1:]:
    for c, (i, u) in json.load(open(p))["cells"].items():
        a = tot.setdefault(c, [0, 0]); a[0] += i; a[1] += u
print(" / ".join("%.3f" % (tot[c][0] / tot[c][1]) if c in tot and tot[c][1] else "n/a" for c in ("divider", "boundary")))' \
    "$work/$name"-[1-4].json)")
  "$gm" eval --data "$floor" "${w[@]}" --json "$work/$name-floor.json" --force > /dev/null
  cells+=("$(python3 -c 'import json,sys; print("%.3f" % json.load(open(sys.argv[1]))["miou"])' "$work/$name-floor.json")")
  echo "| $name | ${cells[0]} | ${cells[1]} | ${cells[2]} | ${cells[3]} | ${cells[4]} | ${cells[5]} |"
}
echo "| row | scene 0–19 | 20–39 | OpenLane 0 | OpenLane 1 | all real: divider / boundary | synthetic mIoU |"
echo "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"
! want stage1 || score stage1 lite "$init"
row plain plain lite
row plain-osmdrop plain lite --osm-dropout 0.5
row plain-photo-osmdrop plain lite --photometric --osm-dropout 0.5
row plain-photo-osmdrop0.8 plain lite --photometric --osm-dropout 0.8
row plain-photo-osmdrop1 plain lite --photometric --osm-dropout 1.0
row rand rand lite
row rand-photo rand lite --photometric
row rand-photo-osmdrop rand lite --photometric --osm-dropout 0.5
cfg="$work/lite_local.yaml"
sed 's/^name: lite$/name: lite_local/' params/models/lite.yaml > "$cfg"
echo "ipm_normalization: local" >> "$cfg"
row rand-photo-osmdrop-local rand "$cfg" --photometric --osm-dropout 0.5
row plain-yaw45-photo-osmdrop plain+yaw45 lite --photometric --osm-dropout 0.5
row plain-yaw90-photo-osmdrop plain+yaw90 lite --photometric --osm-dropout 0.5
row plain-islands-photo-osmdrop plain+islands lite --photometric --osm-dropout 0.5
row plain-halfislands-photo-osmdrop plain+halfislands lite --photometric --osm-dropout 0.5
row plain-edges-photo-osmdrop plain+edges lite --photometric --osm-dropout 0.5
row plain-furniture-photo-osmdrop plain+furniture lite --photometric --osm-dropout 0.5
row plain-oblique-photo-osmdrop plain+oblique lite --photometric --osm-dropout 0.5
row plain-islands-edges-photo-osmdrop plain+islands+edges lite --photometric --osm-dropout 0.5
row plain-allfour-photo-osmdrop plain+islands+oblique+edges+furniture lite \
  --photometric --osm-dropout 0.5
row plain-city-photo-osmdrop plain+city lite --photometric --osm-dropout 0.5
row plain-islands-city-photo-osmdrop plain+islands+city lite --photometric --osm-dropout 0.5
row plain-heavy-photo-osmdrop plain+heavy lite --photometric --osm-dropout 0.5
row plain-lots-photo-osmdrop plain+lots lite --photometric --osm-dropout 0.5
row plain-islands-lots-photo-osmdrop plain+islands+lots lite --photometric --osm-dropout 0.5
row plain-wide-photo-osmdrop plain+wide lite --photometric --osm-dropout 0.5
row plain-islands-wide-photo-osmdrop plain+islands+wide lite --photometric --osm-dropout 0.5
row plain-islands-wide-karl6-photo-osmdrop plain+islands+wide+karl6 lite --photometric --osm-dropout 0.5
row plain-islands-wide-yaw15-photo-osmdrop plain+islands+wide+yaw15 lite --photometric --osm-dropout 0.5
row plain-islands-wide-native-photo-osmdrop plain+islands+wide+native lite --photometric --osm-dropout 0.5
# The drivable-area head: the network also predicts the drivable area, and the pipeline draws
# its outline as boundary. Sets rendered before `sim` wrote drivable.png train without it.
cfg="$work/lite_drivable.yaml"
sed 's/^name: lite$/name: lite_drivable/' params/models/lite.yaml > "$cfg"
echo "drivable_head: true" >> "$cfg"
row plain-islands-wide-photo-osmdrop-drivable plain+islands+wide "$cfg" --photometric --osm-dropout 0.5
