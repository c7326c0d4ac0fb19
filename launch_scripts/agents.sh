#!/usr/bin/env bash
# Starts every agent of a scenario (or the ids given) in the background of this terminal,
# each logging to LOG_DIR/agent_<id>.log; Ctrl-C stops them all.
#   launch_scripts/agents.sh SCENARIO LOG_DIR [--ids "1 2"] [--clock lockstep|realtime] [agent_node options]
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 SCENARIO LOG_DIR [--ids \"1 2 ...\"] [agent_node options]" >&2
  exit 2
fi
source "$(dirname "$0")/common.sh"
scenario="$1"; logs="$2"; shift 2
ids=""
if [ "${1:-}" = "--ids" ]; then ids="$2"; shift 2; fi
if [ -z "$ids" ]; then
  # The agent ids of the scenario: `- id: N` entries of its `agents:` list.
  ids="$(sed -n '/^agents:/,/^[a-z_]*:/ s/^ *- *{\{0,1\} *id: *\([0-9][0-9]*\).*/\1/p' "$scenario" | tr '\n' ' ')"
fi
mkdir -p "$logs"
pids=()
trap 'kill "${pids[@]}" 2>/dev/null; wait' INT TERM
for id in $ids; do
  "$BIN_DIR/agent_node" --scenario "$scenario" --id "$id" "$@" >"$logs/agent_$id.log" 2>&1 &
  pids+=("$!")
  echo "started /agent_$id (pid $!), log $logs/agent_$id.log"
done
status=0
for p in "${pids[@]}"; do wait "$p" || status=$?; done
exit $status
