#!/usr/bin/env bash
# Starts the world node (/world) of a distributed run by hand, in this terminal.
#   launch_scripts/world.sh SCENARIO OUT_DIR [--clock lockstep|realtime] [world_node options]
# It waits (up to --startup-timeout, default 60 s) until every agent of the scenario is READY,
# runs, and writes OUT_DIR/summary.json, summary.txt, trajectory.csv. Start the agents with
# agent.sh, in any order, on this machine or others on the same network and ROS_DOMAIN_ID.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 SCENARIO OUT_DIR [--clock lockstep|realtime] [world_node options]" >&2
  exit 2
fi
source "$(dirname "$0")/common.sh"
scenario="$1"; out="$2"; shift 2
exec "$BIN_DIR/world_node" --scenario "$scenario" --out "$out" "$@"
