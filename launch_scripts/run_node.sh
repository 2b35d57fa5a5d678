#!/usr/bin/env bash
# Starts genmapping_node without ROS tooling: builds it if needed, then runs it with the shipped
# parameters. Extra arguments go inside --ros-args, e.g.
#   launch_scripts/run_node.sh -p dds.interfaces:=[lo] -r /gps/fix:=/ublox/fix
# Environment: ROS_DOMAIN_ID (default 0), PARAMS (default params/genmapping.yaml),
# PROFILE (release or dev, default release).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
params="${PARAMS:-params/genmapping.yaml}"
profile="${PROFILE:-release}"
dir=$([ "$profile" = dev ] && echo debug || echo "$profile")
bin="target/$dir/genmapping_node"
if [ ! -x "$bin" ] || [ -n "$(find genmapping_node/src genmapping_msgs/src -newer "$bin" -print -quit)" ]; then
    cargo build --profile "$profile" -p genmapping_node --bin genmapping_node
fi
exec "$bin" --ros-args --params-file "$params" "$@"
