"""A writer's periodic HEARTBEAT goes to the readers that lag, not to every reader (issue 18).

tests/python/heartbeat_probe.py starts a realtime paper run (five DDS participants) in a private
network namespace, announces a participant whose discovery readers never acknowledge anything,
and counts on loopback, for three seconds, the HEARTBEATs of the nodes' built-in discovery
writers by destination. Upstream RustDDS 0.15.1 sends each of them to every matched reader while
one lags: 5 participants x 4 writers x 10 per second to the mute one, and a copy to each of the
other participants, which answer with an ACKNACK; at 64 participants that storm was most of the
start-up traffic (docs/upstream/rustdds-heartbeat-to-all.md). With the vendored patch
(vendor/rustdds, `formation patch`) only the lagging reader gets them. Measured without the
patch: 600 to the mute participant and 3000 to the others; with it: 600 and 0.

Needs root, `unshare`, `ip` and the release binaries; skipped with the reason where any is
missing, except under CI=true, where it fails.
"""

import json
import subprocess
import sys
from pathlib import Path

from guards import run_missing, skip_or_fail

REPO = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).resolve().parent / "heartbeat_probe.py"
NETNS = ('ip link set lo up && ip link set lo multicast on && '
         'ip route add 224.0.0.0/4 dev lo && exec "$0" "$@"')

skip_or_fail(run_missing(REPO, ("formation", "world_node", "agent_node"), ("yaml",)),
             "heartbeat targeting test")

import yaml  # noqa: E402  (after the check above)


def test_periodic_heartbeats_go_only_to_the_reader_that_lags(tmp_path):
    doc = yaml.safe_load((REPO / "config" / "paper.yaml").read_text())
    doc["simulation"]["t_final"] = 9.0  # start-up, one second, three seconds of capture
    scenario = tmp_path / "paper9.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    out, result = tmp_path / "run", tmp_path / "probe.json"
    cmd = ["unshare", "-n", "sh", "-c", NETNS, sys.executable, str(PROBE), "--repo", str(REPO),
           "--scenario", str(scenario), "--out", str(out), "--result", str(result)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    log = Path(str(out) + ".launcher.log")
    detail = (f"\n--- probe stderr\n{p.stderr[-3000:]}\n--- launcher\n"
              f"{log.read_text()[-3000:] if log.exists() else ''}")
    assert p.returncode == 0 and result.exists(), f"the probe failed ({p.returncode}){detail}"
    r = json.loads(result.read_text())
    assert r["launcher_exit"] == 0, f"formation launch exited {r['launcher_exit']}{detail}"
    print(f"HEARTBEATs of the discovery writers in 3 s: {r['to_mute']} to the lagging "
          f"participant, {r['to_others']} to the others")
    # Five participants, four discovery writers each, every 100 ms while the reader lags.
    assert r["to_mute"] >= 100, f"the lagging participant got {r['to_mute']} HEARTBEATs{detail}"
    # A participant that is up to date may get one now and then (an endpoint announced in the
    # window); a copy of every one is the upstream behaviour.
    assert r["to_others"] <= r["to_mute"] // 10, (
        f"{r['to_others']} HEARTBEATs went to participants that lag in nothing "
        f"({r['to_mute']} to the one that does): every reader gets them{detail}")
