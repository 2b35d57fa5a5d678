#!/usr/bin/env bash
# Soak run: the node fed a drive at 12 Hz per camera over loopback DDS for MINUTES minutes
# (default 30), its resident memory sampled every minute. Passes when the RSS at the last
# minute is within 2 % of the RSS at minute 5 (README "Limits and failure behaviour").
#
# Usage: tests/soak.sh [MINUTES] [CSV]   (CSV default: soak.csv; columns minute,rss_kib,maps)
# Runs in its own loopback-only network namespace (unshare -n, or -rn without root).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
minutes=${1:-30}
csv=$(realpath -m "${2:-soak.csv}")
if [ "${GENMAPPING_SOAK_INSIDE:-}" != 1 ]; then
  cargo build -q -p tests --bins
  cargo build -q -p genmapping_node --bin genmapping
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  # 5 s of a procedural drive, six 800×450 JPEG cameras at 12 Hz; the player loops it.
  target/debug/genmapping sim --rig params/rigs/nuscenes.yaml --world procedural --seed 7 \
    --frames 60 --frame-period 0.0833333 --image-size 800x450 --compressed \
    --out "$work/data" --bag "$work/bag" > /dev/null
  setup='ip link set lo up && ip link set lo multicast on && (ip route add 224.0.0.0/4 dev lo 2>/dev/null || true)'
  for flags in "-n" "-rn"; do
    if unshare $flags true 2>/dev/null; then
      exec env GENMAPPING_SOAK_INSIDE=1 GENMAPPING_SOAK_BAG="$work/bag" \
        unshare $flags sh -c "$setup && exec \"\$0\" \"\$@\"" "$0" "$minutes" "$csv"
    fi
  done
  echo "soak: cannot create a network namespace (unshare -n / -rn)" >&2
  exit 1
fi

# Inside the namespace.
log=$(dirname "$csv")/soak-node.log
# Debug logs of the worker only: one line per mapped frame, counted below.
RUST_LOG=warn,rustdds=error,genmapping::frontend::worker=debug target/debug/node_under_test --ros-args \
  --params-file params/genmapping.yaml -p 'dds.interfaces:=[lo]' -p image_transport:=compressed \
  > "$log" 2>&1 &
node=$!
target/debug/dds_play "$GENMAPPING_SOAK_BAG" --rate 1 --wait 60 --loop $((minutes * 60)) \
  > "$(dirname "$csv")/soak-play.log" 2>&1 &
play=$!
trap 'kill $play 2>/dev/null; kill -TERM $node 2>/dev/null; wait' EXIT
echo "minute,rss_kib,maps" > "$csv.tmp"
for m in $(seq 1 "$minutes"); do
  sleep 60
  if ! kill -0 $node 2>/dev/null; then
    echo "soak: the node exited at minute $m (log: $log)" >&2
    exit 1
  fi
  rss=$(awk '/^VmRSS:/ {print $2}' /proc/$node/status)
  maps=$(grep -c "mapped frame" "$log" || true)
  echo "$m,$rss,$maps" >> "$csv.tmp"
  echo "minute $m: RSS $rss KiB, $maps frames mapped"
done
mv "$csv.tmp" "$csv"
ref=$((minutes < 5 ? 1 : 5))
at5=$(awk -F, -v r=$ref '$1 == r {print $2}' "$csv")
last=$(tail -n 1 "$csv" | cut -d, -f2)
awk -v a="$at5" -v b="$last" -v m="$minutes" -v r=$ref 'BEGIN {
  d = (b - a) / a * 100
  printf "soak: RSS %d KiB at minute %d, %d KiB at minute %d (%+.2f %%)\n", a, r, b, m, d
  exit (d > 2 || d < -2) }'
