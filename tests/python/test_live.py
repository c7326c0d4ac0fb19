"""`--live HOST:PORT` seen by a real WebSocket client (the Foxglove WebSocket protocol,
subprotocol `foxglove.websocket.v1`), as Foxglove, Lichtblick or PlotJuggler would see it.

* `formation simulate config/paper.yaml --live` (paced at real time): the client reads the
  `advertise` op, subscribes to every channel at once, and the first message of every channel
  must arrive within 1 s of subscribing; every payload is decoded with the `ros2msg` schema
  text it was advertised with (the `mcap-ros2-support` decoder builds its CDR decoder from it)
  and checked: /tf frames `agent_1..4`, finite states, time increasing, log time = stamp,
  diagnostics carrying the six specs, and the run paced near real time.
* `formation launch --live` (distributed; world_node serves the view), a 3 s copy of the
  paper scenario, inside a private network namespace: this file runs itself there as a probe
  (`python test_live.py --probe-launch ...`), with the launcher and the client in the same
  namespace, and the same checks plus the processes' statuses.

Needs the release binaries and the venv of tests/python/requirements.txt (websockets, mcap,
mcap-ros2-support); the distributed test also needs root, `unshare` and `ip` (skipped with the
reason by hand, failed under CI=true).
"""

import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "target" / "release" / "formation"
SCENARIO = ROOT / "config" / "paper.yaml"
NETNS = ('ip link set lo up && ip link set lo multicast on && '
         'ip route add 224.0.0.0/4 dev lo && exec "$0" "$@"')
AGENTS = [1, 2, 3, 4]
PERIOD_NS = 10_000_000  # control_period of paper.yaml
SUBPROTOCOL = "foxglove.websocket.v1"

PER_TICK = {
    **{f"/agent_{i}/state": "formation_msgs/msg/AgentState" for i in AGENTS},
    **{f"/agent_{i}/odom": "nav_msgs/msg/Odometry" for i in AGENTS},
    **{f"/agent_{i}/wrench": "geometry_msgs/msg/WrenchStamped" for i in AGENTS},
    "/clock": "rosgraph_msgs/msg/Clock",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/world/markers": "visualization_msgs/msg/MarkerArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}
# In-process the gradient terms are computed anyway and shown too.
SIMULATE = {**PER_TICK, **{f"/agent_{i}/gradient_terms": "formation_msgs/msg/GradientTerms"
                           for i in AGENTS}}
# Distributed: the statuses of every process (published a few times; a new subscriber gets
# the newest at once); the terms only with --record (docs/live.md).
LAUNCH = {**PER_TICK, "/world/status": "formation_msgs/msg/NodeStatus",
          **{f"/agent_{i}/status": "formation_msgs/msg/NodeStatus" for i in AGENTS}}


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stamp_ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def stamp_of(topic, m):
    if topic == "/clock":
        return m.clock
    if topic == "/tf":
        return m.transforms[0].header.stamp
    if topic == "/world/markers":
        return m.markers[0].header.stamp
    return m.header.stamp


# --------------------------------------------------------------------------------------------
# the client and the checks (plain functions returning problems, so that the probe inside a
# network namespace can run them too)


def watch(port, expected, proc, connect_s=20.0, advertise_s=15.0, collect_s=1.5):
    """Connects, waits for every expected channel, subscribes to all of them, and collects.
    Returns (problems, facts)."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory
    from websockets.sync.client import connect

    problems, facts = [], {}
    deadline = time.monotonic() + connect_s
    ws = None
    while ws is None:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                         open_timeout=2, close_timeout=1, max_size=None)
        except OSError:
            if time.monotonic() > deadline or proc.poll() is not None:
                return [f"cannot connect to 127.0.0.1:{port} (process exit {proc.poll()})"], facts
            time.sleep(0.1)
    with ws:
        facts["subprotocol"] = ws.subprotocol
        channels, ops = {}, set()
        deadline = time.monotonic() + advertise_s
        while not set(expected) <= {c["topic"] for c in channels.values()}:
            left = deadline - time.monotonic()
            if left <= 0:
                missing = sorted(set(expected) - {c["topic"] for c in channels.values()})
                return [f"never advertised: {missing}"], facts
            try:
                msg = ws.recv(timeout=left)
            except TimeoutError:
                continue
            if isinstance(msg, str):
                op = json.loads(msg)
                ops.add(op["op"])
                if op["op"] == "advertise":
                    for c in op["channels"]:
                        channels[c["id"]] = c
        facts["ops"] = sorted(ops)
        if "serverInfo" not in ops:
            problems.append("no serverInfo op before the channels")
        by_topic = {c["topic"]: c for c in channels.values()}
        for topic, ty in expected.items():
            c = by_topic[topic]
            if (c["encoding"], c["schemaEncoding"], c["schemaName"]) != ("cdr", "ros2msg", ty):
                problems.append(f"{topic}: advertised as {c['encoding']}/{c['schemaEncoding']}/"
                                f"{c['schemaName']}")
        # Subscribe to EVERY channel (expected or not), one subscription id per channel.
        subs = {i: cid for i, cid in enumerate(sorted(channels))}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": cid} for i, cid in subs.items()]}))
        t_sub = time.monotonic()
        first, messages, times = {}, {}, []
        while time.monotonic() < t_sub + collect_s or len(first) < len(subs):
            if time.monotonic() > t_sub + max(collect_s, 3.0):
                break
            try:
                msg = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            if isinstance(msg, str):
                continue
            if msg[0] == 0x01:  # message data
                sub, log_time = struct.unpack_from("<IQ", msg, 1)
                topic = channels[subs[sub]]["topic"]
                first.setdefault(topic, time.monotonic() - t_sub)
                messages.setdefault(topic, []).append((log_time, bytes(msg[13:])))
            elif msg[0] == 0x02:  # server time
                times.append((time.monotonic(), struct.unpack_from("<Q", msg, 1)[0]))
    for c in channels.values():
        delay = first.get(c["topic"])
        if delay is None or delay > 1.0:
            problems.append(f"{c['topic']}: first message after {delay} s (limit 1 s)")
    facts["first_s"] = first
    facts["counts"] = {t: len(v) for t, v in messages.items()}
    facts["server_times"] = len(times)

    # Decode every payload with the schema text it was advertised with.
    factory = DecoderFactory()
    decoded = {}
    for topic, msgs in messages.items():
        c = by_topic[topic]
        schema = Schema(id=c["id"], name=c["schemaName"], encoding=c["schemaEncoding"],
                        data=c["schema"].encode())
        decode = factory.decoder_for(c["encoding"], schema)
        out = decoded.setdefault(topic, [])
        for log_time, raw in msgs:
            if raw[:4] != b"\x00\x01\x00\x00":
                problems.append(f"{topic}: not CDR little endian")
                break
            try:
                out.append((log_time, decode(raw)))
            except Exception as e:  # the decoder's own error types vary
                problems.append(f"{topic}: cannot decode: {e}")
                break
    problems += check_values(decoded, expected)
    # Pacing: simulated time against wall time over the collection.
    clock = [t for t, _ in decoded.get("/clock", [])]
    if len(clock) > 1:
        facts["sim_span_s"] = (clock[-1] - clock[0]) / 1e9
    if len(times) > 1:
        facts["rate"] = (times[-1][1] - times[0][1]) / 1e9 / (times[-1][0] - times[0][0])
    return problems, facts


def check_values(decoded, expected):
    problems = []
    for topic, msgs in decoded.items():
        last = None
        for log_time, m in msgs:
            if topic in expected and not topic.endswith("/status"):
                if stamp_ns(stamp_of(topic, m)) != log_time:
                    problems.append(f"{topic}: log time {log_time} is not the stamp")
                    break
                if log_time % PERIOD_NS:
                    problems.append(f"{topic}: stamp {log_time} is not on a tick")
                    break
            # The first message may be the newest one kept for new subscribers; after it,
            # time only increases.
            if last is not None and log_time <= last and not topic.endswith("/status"):
                problems.append(f"{topic}: time went from {last} to {log_time}")
                break
            last = log_time
    for _, m in decoded.get("/tf", []):
        frames = sorted(t.child_frame_id for t in m.transforms)
        if frames != [f"agent_{i}" for i in AGENTS]:
            problems.append(f"/tf frames {frames}")
            break
        for t in m.transforms:
            p, q = t.transform.translation, t.transform.rotation
            if t.header.frame_id != "world" or not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
                problems.append(f"/tf {t.child_frame_id}: {t.header.frame_id} {p}")
            if abs(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2 - 1.0) > 1e-9:
                problems.append(f"/tf {t.child_frame_id}: quaternion not of unit norm")
    for i in AGENTS:
        states = decoded.get(f"/agent_{i}/state", [])
        if not states:
            problems.append(f"/agent_{i}/state: nothing decoded")
        for _, m in states:
            if m.id != i or stamp_ns(m.header.stamp) != m.tick * PERIOD_NS:
                problems.append(f"/agent_{i}/state: id {m.id} tick {m.tick}")
                break
            if not all(math.isfinite(v) for v in list(m.x) + list(m.v)) or abs(m.x[2]) > 10:
                problems.append(f"/agent_{i}/state: {list(m.x)} {list(m.v)}")
                break
        for _, m in decoded.get(f"/agent_{i}/wrench", []):
            f = m.wrench.force
            if not all(math.isfinite(v) for v in (f.x, f.y, f.z)):
                problems.append(f"/agent_{i}/wrench: {f}")
                break
        for _, m in decoded.get(f"/agent_{i}/odom", []):
            if m.child_frame_id != f"agent_{i}" or m.header.frame_id != "world":
                problems.append(f"/agent_{i}/odom frames {m.header.frame_id} {m.child_frame_id}")
                break
    diags = decoded.get("/diagnostics", [])
    if diags:
        names = {s.name for s in diags[-1][1].status}
        for spec in ("agent_collision", "obstacle_collision", "workspace_boundary",
                     "connectivity", "singularity", "formation"):
            if f"formation: {spec}" not in names:
                problems.append(f"/diagnostics without {spec}: {sorted(names)}")
        for s in diags[-1][1].status:
            v = {kv.key: kv.value for kv in s.values}
            if "margin" in v and not float(v["margin"]) > 0:
                problems.append(f"/diagnostics {s.name}: margin {v['margin']}")
    markers = decoded.get("/world/markers", [])
    if markers:
        ns = {m.ns for m in markers[-1][1].markers}
        if not {"agents", "obstacles", "edges", "workspace"} <= ns:
            problems.append(f"/world/markers namespaces {sorted(ns)}")
    for _, m in decoded.get("/world/status", []):
        if m.state not in (0, 1, 2, 3):
            problems.append(f"/world/status state {m.state}")
    return problems


def stop(proc):
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


# --------------------------------------------------------------------------------------------
# the probe of the distributed run (runs inside the network namespace)


def probe_launch(out: Path, result: Path):
    import yaml

    s = yaml.safe_load(SCENARIO.read_text())
    s["simulation"]["t_final"] = 3.0
    s["name"] = "paper_3s"
    short = out.parent / "paper_3s.yaml"
    short.write_text(yaml.safe_dump(s))
    port = free_port()
    cmd = [str(BIN), "launch", str(short), "--out", str(out), "--quiet",
           "--live", f"127.0.0.1:{port}"]
    log = open(str(out) + ".launcher.log", "w")
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)
    try:
        problems, facts = watch(port, LAUNCH, proc, collect_s=1.5)
        code = proc.wait(timeout=60)
    finally:
        stop(proc)
    facts["wall_s"] = time.monotonic() - t0
    facts["exit"] = code
    result.write_text(json.dumps({"problems": problems, "facts": facts}))


# --------------------------------------------------------------------------------------------
# the tests

if __name__ != "__main__":
    import pytest
    from guards import namespace_missing, skip_or_fail

    def test_simulate_live_serves_every_channel(tmp_path):
        if not BIN.is_file():
            pytest.fail(f"{BIN} is missing: cargo build --release first (tests/run.sh does)")
        port = free_port()
        proc = subprocess.Popen(
            [str(BIN), "simulate", str(SCENARIO), "--out", str(tmp_path), "--quiet",
             "--live", f"127.0.0.1:{port}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        try:
            problems, facts = watch(port, SIMULATE, proc)
            running = proc.poll() is None
        finally:
            stop(proc)
        print(json.dumps(facts, indent=1, sort_keys=True))
        assert facts.get("subprotocol") == SUBPROTOCOL
        assert not problems, "\n".join(problems)
        # Paced at real time (--live-rate 1 by default): 30 s of simulation are not over
        # after a few seconds, and 1.5 s of watching covered about 1.5 s of simulation.
        assert running, "the paced run ended early"
        assert 0.7 <= facts["sim_span_s"] <= 2.5, facts["sim_span_s"]
        assert 0.6 <= facts["rate"] <= 1.3, facts["rate"]

    def test_simulate_live_refuses_a_bad_address():
        p = subprocess.run([str(BIN), "simulate", str(SCENARIO), "--live", "nowhere"],
                           capture_output=True, text=True, timeout=30, cwd=ROOT)
        assert p.returncode == 2 and "HOST:PORT" in p.stderr, p.stderr

    def test_launch_live_refuses_mujoco():
        p = subprocess.run([str(BIN), "launch", str(SCENARIO), "--plant", "mujoco", "--live"],
                           capture_output=True, text=True, timeout=30, cwd=ROOT)
        assert p.returncode == 2 and "world_node" in p.stderr, p.stderr

    def test_launch_live_serves_the_distributed_run(tmp_path):
        skip_or_fail(namespace_missing(), "the distributed live view")
        out, result = tmp_path / "run", tmp_path / "probe.json"
        p = subprocess.run(["unshare", "-n", "sh", "-c", NETNS, sys.executable, __file__,
                            "--probe-launch", str(out), str(result)],
                           capture_output=True, text=True, timeout=120, cwd=ROOT)
        log = Path(str(out) + ".launcher.log")
        detail = (f"\n--- probe\n{p.stdout[-2000:]}{p.stderr[-3000:]}\n--- launcher\n"
                  f"{log.read_text()[-3000:] if log.exists() else ''}")
        assert p.returncode == 0 and result.exists(), f"the probe failed{detail}"
        data = json.loads(result.read_text())
        print(json.dumps(data["facts"], indent=1, sort_keys=True))
        assert not data["problems"], "\n".join(data["problems"]) + detail
        # 3 s do not converge (exit 1, "formation" not held); every safety spec holds.
        assert data["facts"]["exit"] in (0, 1), detail
        summary = json.loads((out / "summary.json").read_text())
        assert summary["ticks"] == 300 and summary["mode"] == "distributed"
        for spec, v in summary["specs"].items():
            assert v["held"] or spec == "formation", (spec, v)
        # Paced: 3 s of simulation took at least ~3 s of wall time.
        assert data["facts"]["wall_s"] >= 2.9, data["facts"]
        assert 0.6 <= data["facts"]["rate"] <= 1.3, data["facts"]

if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--probe-launch":
        probe_launch(Path(sys.argv[2]), Path(sys.argv[3]))
    else:
        sys.exit(f"usage: {sys.argv[0]} --probe-launch OUT RESULT")
