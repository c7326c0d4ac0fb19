"""What a ROS 2 user sees who opens a console on a running run (issue 16, items 1 and 2):

* a subscriber that joins the latched control topics five seconds into a realtime run gets, as
  its first sample, the current one (less than 0.2 s old; a status topic: the node's current
  status), not the
  history of the first second;
* `/rosout` carries every node's log records as `rcl_interfaces/msg/Log`, with rcl's logger
  names, rcutils severities, file, function and line;
* `--ros-args --log-level` sets what a node publishes on `/rosout`.

Each run happens inside its own network namespace (`unshare -n`, loopback with multicast), with
tests/python/late_join_probe.py (the rclpy and Cyclone DDS side) in the same namespace. Needs
root, `unshare`, `ip`, the release binaries and the venv of tests/python/requirements.txt;
skipped with the reason where any is missing, except under CI=true, where it fails.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from guards import NETNS, run_missing, run_probe, skip_or_fail

REPO = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).resolve().parent / "late_join_probe.py"
AGENTS = [1, 2, 3, 4]
READY, RUNNING = 1, 2  # formation_msgs/msg/NodeStatus


skip_or_fail(run_missing(REPO, ("formation", "world_node", "agent_node"),
                         ("rclpy", "geometry_msgs.msg", "rcl_interfaces.msg", "rosgraph_msgs.msg",
                          "cyclonedds.domain", "yaml")),
             "late-joiner and /rosout tests")

import yaml  # noqa: E402  (after the check above)


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("late_join")
    doc = yaml.safe_load((REPO / "config" / "paper.yaml").read_text())
    doc["simulation"]["t_final"] = 8.0  # long enough to join at 5 s and see a few seconds more
    scenario = tmp / "paper8.yaml"
    scenario.write_text(yaml.safe_dump(doc))
    data, detail = run_probe(PROBE, REPO, tmp / "run", tmp / "probe.json",
                             ["--scenario", str(scenario)])
    assert data["joined_at"] is not None, f"/clock never reached 5 s{detail}"
    data["detail"] = detail
    return data


def test_a_late_joiner_first_gets_a_current_sample_of_every_latched_topic(probe):
    first = probe["first"]
    joined = probe["joined_at"] / 1e9
    for topic in ("/agent_2/wrench", "/agent_2/gradient_terms", "/world/states",
                  "/agent_2/state"):
        assert topic in first, f"{topic}: no sample after joining at {joined:.2f} s{probe['detail']}"
        f = first[topic]
        age = (f["arrived"] - f["stamp"]) / 1e9
        print(f"{topic}: first sample stamped {f['stamp'] / 1e9:.2f} s, "
              f"{age * 1e3:.0f} ms old when it arrived (joined at {joined:.2f} s)")
        assert age < 0.2, f"{topic}: the first sample is {age:.2f} s old (stamp {f['stamp']})"
    # The status each node last published before the join (an agent says READY once it has
    # the world and its neighbours and stays so until DONE; the world RUNNING from tick 0),
    # not the STARTING of its first second.
    for topic, state in (("/agent_2/status", READY), ("/world/status", RUNNING)):
        assert topic in first, f"{topic}: no sample after joining{probe['detail']}"
        assert first[topic]["state"] == state, \
            f"{topic}: first sample has state {first[topic]['state']}, expected {state}"


def test_rosout_carries_every_nodes_records_with_rcl_fields(probe):
    logs = probe["logs"]
    names = {r["name"] for r in logs}
    for n in ["world"] + [f"agent_{i}" for i in AGENTS]:
        assert n in names, f"no /rosout record from {n}; names seen: {sorted(names)}"
    for r in logs:
        assert r["level"] in (10, 20, 30, 40, 50), r
        assert r["file"].endswith(".rs") and r["line"] > 0, r
        assert "::" in r["function"] or r["function"].endswith("_node"), r
        assert r["msg"], r
        assert r["stamp"] > 1_600_000_000 * 10**9, f"not a wall-clock stamp: {r}"
    levels = {r["level"] for r in logs}
    assert 20 in levels, f"no INFO record on /rosout: {levels}"
    # The world's first words, logged before its node existed (the parameter overrides are
    # read before the participant is created), are on /rosout too, first.
    world = [r for r in logs if r["name"] == "world"]
    print(f"/rosout: {len(logs)} records; world's first: {[r['msg'] for r in world[:1]]}")
    assert world and world[0]["msg"].startswith("/world: parameter start_delay = 3.0"), world[:3]
    assert len(world) >= 3, world


def _world_alone(tmp, ros_args, seconds=4.0):
    """world_node on its own in a namespace (no agents: it waits, then gives up), with an rclpy
    /rosout subscriber beside it; the Log records of /world."""
    tmp.mkdir(parents=True, exist_ok=True)
    script = tmp / "rosout_levels.py"
    script.write_text(f"""
import json, subprocess, sys, time
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import Log
w = subprocess.Popen([{str(REPO / 'target/release/world_node')!r}, '--scenario',
                      {str(REPO / 'config/paper.yaml')!r}, '--out', {str(tmp / 'w')!r},
                      '--startup-timeout', '2', '--ros-args'] + {ros_args!r},
                     stdout=subprocess.DEVNULL, stderr=open({str(tmp / 'world.log')!r}, 'w'))
rclpy.init()
n = Node('levels_probe')
got = []
n.create_subscription(Log, '/rosout', lambda m: got.append([m.name, m.level, m.msg]),
                      QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL))
seen_world = False
t0 = time.monotonic()
while time.monotonic() - t0 < {seconds} + 4 and (w.poll() is None or time.monotonic() - t0 < 2):
    rclpy.spin_once(n, timeout_sec=0.01)
    if not seen_world and 'world' in n.get_node_names():
        seen_world = True
end = time.monotonic() + 1.0
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.01)
    if 'world' in n.get_node_names():
        seen_world = True
if w.poll() is None:
    w.kill()
print(json.dumps({{'seen_world': seen_world, 'logs': [g for g in got if g[0] == 'world']}}))
""")
    p = subprocess.run(["unshare", "-n", "sh", "-c", NETNS, sys.executable, str(script)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr[-2000:]
    got = json.loads(p.stdout.strip().splitlines()[-1])
    # A node that was never discovered would publish nothing too: it must have been seen.
    assert got["seen_world"], f"the probe never saw /world ({ros_args})"
    return got["logs"]


def test_log_level_sets_what_a_node_publishes_on_rosout(tmp_path):
    default = _world_alone(tmp_path / "default", [])
    warn = _world_alone(tmp_path / "warn", ["--log-level", "warn"])
    print(f"default: {len(default)} records {sorted({l for _, l, _ in default})}; "
          f"--log-level warn: {len(warn)} records {sorted({l for _, l, _ in warn})}")
    assert any(level == 20 for _, level, _ in default), default
    assert warn, "--log-level warn: not even the start-up failure was published"
    assert all(level >= 30 for _, level, _ in warn), warn
    off = _world_alone(tmp_path / "off", ["--disable-rosout-logs"])
    assert off == [], off
