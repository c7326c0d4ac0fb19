#!/usr/bin/env bash
# A distributed run on three private network hosts (root only): network namespaces joined by
# veth pairs to a bridge that lives in a namespace of its own (nothing is created in, or sent
# through, this machine's own network), each host on 10.213.0.<n>/24 with a multicast route,
# DDS discovery by multicast over the bridge. The world runs on host 1, agents 1-2 on host 2,
# the other agents on host 3 (the same binaries you would copy to three robots).
#
#   sudo launch_scripts/multihost_demo.sh SCENARIO OUT_DIR [--cut HOST:AT:FOR] [node options]
#
# --cut 3:2:1 pulls host 3's cable out 2 s after the start for 1 s (`ip link set vh3 down`,
# then up, on the bridge side). Node options (`--clock realtime`, `--tick-timeout 2`) go to
# every node. Logs in OUT_DIR/logs/. Everything (processes, namespaces, links) is removed on
# exit, Ctrl-C included. The tests doing the same: tests/tests/faults_network.rs.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 SCENARIO OUT_DIR [--cut HOST:AT:FOR] [node options]" >&2
  exit 2
fi
source "$(dirname "$0")/common.sh"
scenario="$(realpath "$1")"; out="$2"; shift 2
cut=""
if [ "${1:-}" = "--cut" ]; then cut="$2"; shift 2; fi
mkdir -p "$out/logs"
out="$(realpath "$out")"

holders=(); nodes=()
cleanup() {
  for p in "${nodes[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${nodes[@]}"; do wait "$p" 2>/dev/null || true; done
  for p in "${holders[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${holders[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# A namespace held open by `sleep`; its PID (in $NS) names it: /proc/$NS/ns/net.
new_ns() {
  unshare -n sleep 100000 </dev/null >/dev/null &
  NS=$!
  holders+=("$NS")
  local i=0
  until [ "$(readlink /proc/$NS/ns/net)" != "$(readlink /proc/self/ns/net)" ]; do
    sleep 0.01; i=$((i + 1)); [ $i -lt 500 ] || { echo "no namespace" >&2; exit 1; }
  done
  nsenter --net=/proc/$NS/ns/net ip link set lo up
}
in_ns() { local pid=$1; shift; nsenter --net=/proc/$pid/ns/net "$@"; }

new_ns; br=$NS
in_ns "$br" ip link add br0 type bridge stp_state 0 mcast_snooping 0
in_ns "$br" ip link set br0 multicast on up
hosts=()
for n in 1 2 3; do
  new_ns; h=$NS
  hosts+=("$h")
  in_ns "$br" ip link add vh$n type veth peer name eth0 netns "$h"
  in_ns "$br" ip link set vh$n master br0 up
  in_ns "$h" ip addr add 10.213.0.$n/24 dev eth0
  in_ns "$h" ip link set eth0 multicast on up
  in_ns "$h" ip route add 224.0.0.0/4 dev eth0
  echo "host $n: 10.213.0.$n (namespace of pid $h)"
done

ids="$(sed -n '/^agents:/,/^[a-z_]*:/ s/^ *- *{\{0,1\} *id: *\([0-9][0-9]*\).*/\1/p' "$scenario" | tr '\n' ' ')"
k=0
for id in $ids; do
  h=${hosts[1]}; [ $k -lt 2 ] || h=${hosts[2]}
  in_ns "$h" "$BIN_DIR/agent_node" --scenario "$scenario" --id "$id" "$@" \
    >"$out/logs/agent_$id.out" 2>"$out/logs/agent_$id.log" &
  nodes+=("$!")
  echo "/agent_$id on host $([ $k -lt 2 ] && echo 2 || echo 3)"
  k=$((k + 1))
done
in_ns "${hosts[0]}" "$BIN_DIR/world_node" --scenario "$scenario" --out "$out" "$@" \
  >"$out/logs/world.out" 2>"$out/logs/world.log" &
world=$!
nodes+=("$world")
echo "/world on host 1"

if [ -n "$cut" ]; then
  IFS=: read -r ch at for <<<"$cut"
  (sleep "$at"; in_ns "$br" ip link set vh$ch down; echo "host $ch cut off at +${at} s"
   sleep "$for"; in_ns "$br" ip link set vh$ch up; echo "host $ch back after ${for} s") &
  nodes+=("$!")
fi
status=0
wait "$world" || status=$?
echo "world_node exited $status"
for p in "${nodes[@]}"; do wait "$p" 2>/dev/null || true; done
grep -v '^PROGRESS' "$out/logs/world.log" | tail -n 8
exit $status
