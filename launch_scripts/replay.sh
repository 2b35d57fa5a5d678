#!/usr/bin/env bash
# Runs the mapping pipeline over a recorded bag and writes every output topic into a new bag,
# without ROS tooling (genmapping replay; see its --help). Example:
#   launch_scripts/replay.sh recordings/drive_0 --out out/drive_0_maps --fast
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
if [ $# -lt 1 ] || [ "$1" = -h ] || [ "$1" = --help ]; then
    echo "usage: launch_scripts/replay.sh IN_BAG --out OUT_BAGDIR [--png DIR] [--rate R|--fast]" >&2
    exit 2
fi
profile="${PROFILE:-release}"
dir=$([ "$profile" = dev ] && echo debug || echo "$profile")
bin="target/$dir/genmapping"
if [ ! -x "$bin" ] || [ -n "$(find genmapping_node/src genmapping_msgs/src -newer "$bin" -print -quit)" ]; then
    cargo build --profile "$profile" -p genmapping_node --bin genmapping
fi
exec "$bin" replay "$@"
