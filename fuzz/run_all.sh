#!/usr/bin/env bash
# Runs every fuzz target for its time budget, JOBS at a time, and prints one line per target
# (runs, corpus size, crashes). Crashes are left in fuzz/artifacts/<target>/.
#
# Usage: fuzz/run_all.sh [JOBS] [LONG_S] [SHORT_S]   (defaults 2, 600, 120)
#        LONG="mcap db3" SHORT="" fuzz/run_all.sh      (only some targets)
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
jobs=${1:-2}
long=${2:-600}
short=${3:-120}
# The parsers of files and camera data get the long runs (README "Limits and failure behaviour").
long_targets=${LONG-mcap db3 bag_metadata image pbf osm_xml params_file ros_args}
short_targets=${SHORT-cdr camera_info tf ingest tile_cache rig network weights}
cargo +nightly fuzz build --fuzz-dir fuzz -s none
logs=fuzz/logs
mkdir -p "$logs"
run() {
  local target=$1 secs=$2
  # A scratch copy of the seeds: what the fuzzer adds to its corpus is not committed.
  local corpus
  corpus=$(mktemp -d)
  cp fuzz/corpus/"$target"/* "$corpus"/
  mkdir -p fuzz/artifacts/"$target"
  # max_len: the weights and bag targets need room for a header and some data.
  cargo +nightly fuzz run --fuzz-dir fuzz -s none "$target" "$corpus" -- \
    -max_total_time="$secs" -max_len=65536 -rss_limit_mb=2048 -timeout=30 \
    -artifact_prefix=fuzz/artifacts/"$target"/ -print_final_stats=1 \
    > "$logs/$target.log" 2>&1 || true
  local runs crashes
  runs=$(awk '/stat::number_of_executed_units/ {print $NF}' "$logs/$target.log")
  crashes=$(find fuzz/artifacts/"$target" -type f | wc -l)
  printf "%-13s %5ss %10s runs %6s inputs in corpus %3s crashes\n" "$target" "$secs" \
    "${runs:-?}" "$(ls "$corpus" | wc -l)" "$crashes"
  rm -rf "$corpus"
}
export -f run
export logs
{
  for t in $long_targets; do echo "$t $long"; done
  for t in $short_targets; do echo "$t $short"; done
} | xargs -P "$jobs" -L 1 bash -c 'run "$0" "$1"'
