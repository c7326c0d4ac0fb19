#!/usr/bin/env bash
# Runs `formation launch` inside a private network namespace (root only): its DDS traffic
# stays in the namespace, so it can neither disturb nor be disturbed by any other DDS program.
# This is how the tests run.
#   sudo launch_scripts/netns_run.sh SCENARIO --out DIR [formation launch options]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
BIN_DIR="${FORMATION_BIN_DIR:-$here/../target/release}"
exec unshare -n sh -c 'ip link set lo up && ip link set lo multicast on &&
  ip route add 224.0.0.0/4 dev lo && exec "$0" launch "$@"' "$BIN_DIR/formation" "$@"
