#!/usr/bin/env bash
# Starts one agent node (/agent_<ID>) of a distributed run by hand, in this terminal.
#   launch_scripts/agent.sh SCENARIO ID [--clock lockstep|realtime] [agent_node options]
# Use the same scenario file and --clock as the world. The agent exits when the world
# announces the end of the run.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 SCENARIO ID [--clock lockstep|realtime] [agent_node options]" >&2
  exit 2
fi
source "$(dirname "$0")/common.sh"
scenario="$1"; id="$2"; shift 2
exec "$BIN_DIR/agent_node" --scenario "$scenario" --id "$id" "$@"
