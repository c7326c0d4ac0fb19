"""Interop with real ROS 2 Jazzy: rclpy 7.1.6 (Fast DDS 2.14, Jazzy's default RMW) and a second,
independent DDS (Cyclone DDS) observe `formation launch config/paper.yaml` and check what
ROS 2 users see: the graph, the types, the values, the parameters.

Each run happens inside its own network namespace (`unshare -n`, loopback with multicast), with
tests/python/interop_probe.py (the rclpy node) and the launcher in the same namespace:

* a realtime run (30 s): the graph, the parameter services, the rates, the values;
* a lockstep run (3000 ticks as fast as possible): the values, exactly, tick by tick, and the
  run still reproduces `formation simulate` bit for bit with the tools attached.

Needs root, `unshare`, `ip`, the release binaries (`cargo build --release`), and the venv of
tests/python/requirements.txt. Where any of these is missing the module is skipped with the
reason, except under CI=true, where it fails.

/tf (tf2_msgs/msg/TFMessage) has no Python package on PyPI: it is checked by its type name in
rclpy's graph and decoded with Cyclone DDS from a hand-written IDL of the Jazzy definition.
"""

import csv
import json
import math
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).resolve().parent / "interop_probe.py"
from guards import run_missing, run_probe, skip_or_fail
AGENTS = [1, 2, 3, 4]
NODES = ["/world"] + [f"/agent_{i}" for i in AGENTS]


skip_or_fail(run_missing(REPO, ("formation", "world_node", "agent_node"),
                         ("rclpy", "nav_msgs.msg", "geometry_msgs.msg", "rosgraph_msgs.msg",
                          "visualization_msgs.msg", "diagnostic_msgs.msg", "rcl_interfaces.msg",
                          "cyclonedds.domain", "yaml")),
             "rclpy interop tests")

import yaml  # noqa: E402  (after the check above)

EXPECTED_TYPES = {
    **{f"/agent_{i}/state": "formation_msgs/msg/AgentState" for i in AGENTS},
    **{f"/agent_{i}/gradient_terms": "formation_msgs/msg/GradientTerms" for i in AGENTS},
    **{f"/agent_{i}/incoming_terms": "formation_msgs/msg/GradientTerms" for i in AGENTS},
    **{f"/agent_{i}/wrench": "geometry_msgs/msg/WrenchStamped" for i in AGENTS},
    **{f"/agent_{i}/status": "formation_msgs/msg/NodeStatus" for i in AGENTS},
    **{f"/agent_{i}/odom": "nav_msgs/msg/Odometry" for i in AGENTS},
    "/world/status": "formation_msgs/msg/NodeStatus",
    "/world/states": "formation_msgs/msg/AgentStates",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/world/markers": "visualization_msgs/msg/MarkerArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "/safety_reports": "formation_msgs/msg/SafetyReport",
    "/rosout": "rcl_interfaces/msg/Log",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
}
PARAM_SERVICES = {
    "describe_parameters": "rcl_interfaces/srv/DescribeParameters",
    "get_parameter_types": "rcl_interfaces/srv/GetParameterTypes",
    "get_parameters": "rcl_interfaces/srv/GetParameters",
    "list_parameters": "rcl_interfaces/srv/ListParameters",
    "set_parameters": "rcl_interfaces/srv/SetParameters",
    "set_parameters_atomically": "rcl_interfaces/srv/SetParametersAtomically",
}
WORLD_PARAMS = {
    "agents", "clock", "control_period", "control_rate", "diagnostics_rate", "domain_id",
    "gravity", "kappa", "law", "markers_rate", "max_rate", "max_u_age", "max_wrench",
    "physics_step", "safety_decay", "safety_delay", "scenario",
    "scenario_name", "start_delay", "startup_timeout", "t_final", "tf_rate", "tick_timeout",
    "tolerance",
    "use_sim_time", "workspace_radius",
}
AGENT_PARAMS = {
    "clock", "control_period", "control_rate", "domain_id", "gravity", "id", "inertia", "k",
    "kappa", "law", "mass", "max_state_age", "max_terms_age", "neighbors", "radius", "safety_decay",
    "safety_delay", "scenario", "scenario_name", "sensing_radius", "startup_timeout",
    "tick_timeout", "use_sim_time",
}
PT_BOOL, PT_INTEGER, PT_DOUBLE, PT_STRING = 1, 2, 3, 4
PT_INTEGER_ARRAY, PT_DOUBLE_ARRAY = 7, 8


class Run:
    """One probed run: what the probe saw, trajectory.csv, the scenario, summary.json."""

    def __init__(self, mode, out, probe):
        self.mode = mode
        self.out = out
        self.p = probe
        self.scenario = yaml.safe_load((out / "scenario.yaml").read_text())
        self.summary = json.loads((out / "summary.json").read_text())
        with open(out / "trajectory.csv") as f:
            r = csv.reader(f)
            self.cols = next(r)
            self.rows = [[float(x) if x else math.nan for x in row] for row in r]
        self.col = {c: k for k, c in enumerate(self.cols)}
        self.period_ns = round(self.scenario["simulation"]["control_period"] * 1e9)
        self.ticks = len(self.rows) - 1

    def row(self, stamp_ns):
        assert stamp_ns % self.period_ns == 0, f"stamp {stamp_ns} ns is not a tick time"
        return self.rows[stamp_ns // self.period_ns]

    def v(self, row, agent, name):
        return row[self.col[f"a{agent}_{name}"]]

    def agent(self, i):
        return next(a for a in self.scenario["agents"] if a["id"] == i)


def _discovery_failure(data):
    """Why the probe's rclpy node evidently did not discover the whole run, or None."""
    if data["mode"] == "realtime" and data["graph_complete_after_s"] is None:
        return "the graph never showed every node and topic"
    for kind in ("odom", "wrench"):
        empty = [i for i, v in data[kind].items() if not v]
        if empty:
            return f"no {kind} at all from agents {empty}"
    if not data["clock"] or data["clock"][0][0] != 0:
        return "the first /clock never arrived"
    return None


# Probe runs at most, when rclpy evidently missed the run's endpoints (`_discovery_failure`).
PROBE_RUNS = 6


def _probe(mode, tmp, attempt=1):
    out = tmp / f"run-{mode}-{attempt}"
    result = tmp / f"probe-{mode}-{attempt}.json"
    data, detail = run_probe(PROBE, REPO, out, result, ["--mode", mode], timeout=300,
                             what=f"the {mode} probe")
    why = _discovery_failure(data)
    if why and attempt < PROBE_RUNS:
        # docs/ros2.md, 'Known issue': Fast DDS (rclpy) now and then misses some of the run's
        # RustDDS endpoints for the whole run, while the run itself is fine (7 of 16 probe runs
        # on this machine on December 16, 2026, three in a row once). Only that cause is
        # retried, up to PROBE_RUNS runs in all; every assertion applies to the last one.
        print(f"WARNING: {mode} probe, attempt {attempt}: {why}; running the probe again")
        return _probe(mode, tmp, attempt=attempt + 1)
    print(f"{mode}: " + "; ".join(data["logs"][-1:]))
    return Run(mode, out, data)


@pytest.fixture(scope="module")
def rt(tmp_path_factory):
    return _probe("realtime", tmp_path_factory.mktemp("interop"))


@pytest.fixture(scope="module")
def ls(tmp_path_factory):
    return _probe("lockstep", tmp_path_factory.mktemp("interop"))


@pytest.fixture(params=["realtime", "lockstep"])
def run(request):
    return request.getfixturevalue({"realtime": "rt", "lockstep": "ls"}[request.param])


def quaternion(phi, theta, psi):
    """qx(phi) qy(theta) qz(psi) as (x, y, z, w)."""
    cx, sx = math.cos(phi / 2), math.sin(phi / 2)
    cy, sy = math.cos(theta / 2), math.sin(theta / 2)
    cz, sz = math.cos(psi / 2), math.sin(psi / 2)
    w1, x1, y1, z1 = cx * cy, sx * cy, cx * sy, sx * sy
    return (x1 * cz + y1 * sz, y1 * cz - x1 * sz, z1 * cz + w1 * sz, w1 * cz - z1 * sz)


def rotation(phi, theta, psi):
    """R = Rx(phi) Ry(theta) Rz(psi), rows."""
    sx, cx = math.sin(phi), math.cos(phi)
    sy, cy = math.sin(theta), math.cos(theta)
    sz, cz = math.sin(psi), math.cos(psi)
    return [[cy * cz, -cy * sz, sy],
            [cx * sz + sx * sy * cz, cx * cz - sx * sy * sz, -sx * cy],
            [sx * sz - cx * sy * cz, sx * cz + cx * sy * sz, cx * cy]]


def close(a, b, tol):
    return all(abs(x - y) <= tol * (1 + abs(y)) for x, y in zip(a, b))


def rate_hz(arrivals, t_lo=None, t_hi=None):
    """Messages per second of wall time between the first and last arrival (optionally only
    the arrivals in [t_lo, t_hi])."""
    t = [x for x in arrivals if (t_lo is None or x >= t_lo) and (t_hi is None or x <= t_hi)]
    return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 2 else 0.0


# ------------------------------------------------------------------------- the run itself


def test_run_completed_with_all_six_specs_held(run):
    assert run.summary["all_specs_held"] is True
    assert run.summary["clock"] == run.mode
    assert run.summary["processes"] == 5


def test_lockstep_with_tools_attached_still_reproduces_the_simulator_bit_for_bit(ls, tmp_path):
    sim = tmp_path / "sim"
    subprocess.run([str(REPO / "target/release/formation"), "simulate",
                    str(REPO / "config/paper.yaml"), "--out", str(sim), "--quiet"],
                   check=True, timeout=120, capture_output=True)
    assert (ls.out / "trajectory.csv").read_bytes() == (sim / "trajectory.csv").read_bytes()


# ------------------------------------------------------------------------- the graph


def test_graph_holds_world_and_every_agent_node(rt):
    g = rt.p["graph"]
    assert g is not None, "no graph snapshot"
    missing = set(NODES) - set(g["nodes"])
    assert not missing, f"nodes missing from the graph: {missing}; graph: {g['nodes']}"
    print(f"ros2 node list: {g['nodes']}")


def test_every_topic_has_its_expected_ros_type(rt):
    topics = dict((t, ty) for t, ty in rt.p["graph"]["topics"])
    for t, ty in EXPECTED_TYPES.items():
        assert t in topics, f"{t} is not in the graph"
        assert topics[t] == [ty], f"{t}: {topics[t]}, expected {ty}"
    extra = set(topics) - set(EXPECTED_TYPES)
    assert not extra, f"unexpected topics: {extra}"


def test_every_topic_has_exactly_one_type(rt):
    multi = {t: ty for t, ty in rt.p["graph"]["topics"] if len(ty) != 1}
    assert not multi, f"topics with more than one type: {multi}"
    clock = dict((t, ty) for t, ty in rt.p["graph"]["topics"])["/clock"]
    assert clock == ["rosgraph_msgs/msg/Clock"], clock


def test_every_node_offers_the_six_parameter_services(rt):
    for n in NODES:
        srv = dict((s, ty) for s, ty in rt.p["graph"]["by_node"][n]["services"])
        for leaf, ty in PARAM_SERVICES.items():
            assert srv.get(f"{n}/{leaf}") == [ty], f"{n}/{leaf}: {srv.get(f'{n}/{leaf}')}"


def test_publishers_and_subscribers_by_node(rt):
    by = rt.p["graph"]["by_node"]
    wp = {t for t, _ in by["/world"]["publishers"]}
    assert {"/clock", "/tf", "/world/markers", "/diagnostics", "/world/status",
            "/world/states"} <= wp, wp
    assert {f"/agent_{i}/{x}" for i in AGENTS for x in ("state", "odom")} <= wp, wp
    ws = {t for t, _ in by["/world"]["subscribers"]}
    assert {f"/agent_{i}/{x}" for i in AGENTS for x in ("wrench", "status")} <= ws, ws
    ap = {t for t, _ in by["/agent_2"]["publishers"]}
    assert {"/agent_2/wrench", "/agent_2/gradient_terms", "/agent_2/status"} <= ap, ap
    sub = {t for t, _ in by["/agent_2"]["subscribers"]}
    assert {"/world/states", "/agent_2/incoming_terms"} <= sub, sub
    # No node of the run subscribes /clock (ros2-client's Spinner would, as a second type).
    for n in NODES:
        assert "/clock" not in {t for t, _ in by[n]["subscribers"]}, n


# ------------------------------------------------------------------------- values, rclpy


def test_odom_received_with_rclpy_default_qos_matches_trajectory(run):
    for i in AGENTS:
        got = run.p["odom"][str(i)]
        ticks = {m[0] // run.period_ns for m in got}
        frac = len(ticks) / (run.ticks + 1)
        # realtime: nearly every tick; lockstep (held to 100 ticks/s by the probe's max_rate) may
        # still lose some in this Python subscriber's keep-last-10 queue (it never slows the run:
        # see the lockstep check).
        assert frac > (0.8 if run.mode == "realtime" else 0.1), f"agent {i}: {frac:.2f}"
        assert run.ticks in ticks, f"agent {i}: the final state (tick {run.ticks}) never arrived"
        assert 0 in ticks, f"agent {i}: the initial state (tick 0) never arrived"
        for m in got:
            stamp, _, frame, child, px, py, pz, qx, qy, qz, qw = m[:11]
            lin, ang = m[11:14], m[14:17]
            row = run.row(stamp)
            assert (frame, child) == ("world", f"agent_{i}")
            assert [px, py, pz] == [run.v(row, i, c) for c in ("px", "py", "pz")], stamp
            e = [run.v(row, i, c) for c in ("phi", "theta", "psi")]
            assert close([qx, qy, qz, qw], quaternion(*e), 1e-12), stamp
            r = rotation(*e)
            for got_v, names in ((lin, ("vx", "vy", "vz")), (ang, ("wx", "wy", "wz"))):
                v = [run.v(row, i, c) for c in names]
                body = [sum(r[k][j] * v[k] for k in range(3)) for j in range(3)]  # R^T v
                assert close(got_v, body, 1e-9), (stamp, got_v, body)
    print(f"{run.mode}: odom checked, {sum(len(v) for v in run.p['odom'].values())} messages")


def test_wrench_received_with_rclpy_default_qos_matches_trajectory(run):
    for i in AGENTS:
        got = [m for m in run.p["wrench"][str(i)] if m[0] // run.period_ns < run.ticks]
        assert len(got) > (0.8 if run.mode == "realtime" else 0.1) * run.ticks, (i, len(got))
        matched = 0
        for stamp, _, frame, *u in got:
            assert frame == "world"
            k = stamp // run.period_ns
            assert stamp % run.period_ns == 0
            cols = [f"{c}" for c in ("fx", "fy", "fz", "tx", "ty", "tz")]
            if run.mode == "lockstep":
                # u_i(k) is exactly what the world applied over tick k.
                assert u == [run.v(run.rows[k], i, c) for c in cols], (i, k)
                matched += 1
            else:
                # realtime: the world holds the newest u for the ticks it is the newest.
                if any(u == [run.v(run.rows[j], i, c) for c in cols]
                       for j in range(k, min(k + 6, run.ticks))):
                    matched += 1
        assert matched >= (1.0 if run.mode == "lockstep" else 0.8) * len(got), (i, matched)
        if run.mode == "realtime":
            print(f"realtime: /agent_{i}/wrench: {matched} of {len(got)} received wrenches are "
                  "the u the world applied over one of the next 6 ticks")


def test_clock_carries_the_tick_times(run):
    c = [ns for ns, _ in run.p["clock"]]
    assert all(ns % run.period_ns == 0 for ns in c)
    assert all(a < b for a, b in zip(c, c[1:])), "/clock went backwards"
    assert c[-1] == run.ticks * run.period_ns == 30_000_000_000
    assert c[0] == 0, "the first /clock (t = 0) never arrived"
    if run.mode == "realtime":
        assert len(c) > 0.8 * run.ticks
        hz = rate_hz([t for _, t in run.p["clock"]])
        print(f"ros2 topic hz /clock (realtime): {hz:.1f}")
        assert 60 < hz < 140, hz


def test_rclpy_sim_time_follows_clock(run):
    # The probe node runs with use_sim_time = true: rclpy's TimeSource reads /clock.
    assert run.p["probe_sim_time_ns"] == 30_000_000_000


def test_realtime_rates(rt):
    arr = {
        "/agent_1/odom": [m[1] for m in rt.p["odom"]["1"]],
        "/agent_1/wrench": [m[1] for m in rt.p["wrench"]["1"]],
        "/tf": [t for t, _ in rt.p["tf"]],
        "/diagnostics": [m[1] for m in rt.p["diagnostics"]],
    }
    rates = {k: rate_hz(v) for k, v in arr.items()}
    for k in ("/agent_1/odom", "/agent_1/wrench", "/tf"):
        assert 60 < rates[k] < 140, (k, rates[k])
    assert 6 < rates["/diagnostics"] < 14, rates
    print("rates (realtime, wall): " + ", ".join(f"{k} {v:.1f} Hz" for k, v in rates.items()))


# ------------------------------------------------------------------------- /tf via Cyclone DDS


def test_tf_type_in_graph_and_decoded_with_cyclonedds_matches_trajectory(run):
    if run.mode == "realtime":
        topics = dict((t, ty) for t, ty in run.p["graph"]["topics"])
        assert topics["/tf"] == ["tf2_msgs/msg/TFMessage"]
    tf = run.p["tf"]
    assert len(tf) > 0.95 * (run.ticks + 1), len(tf)
    assert tf[0][1][0][0] == 0, "the first /tf (t = 0) never arrived"
    for _, transforms in tf:
        assert [t[2] for t in transforms] == [f"agent_{i}" for i in AGENTS]
        for stamp, frame, child, tx, ty, tz, qx, qy, qz, qw in transforms:
            i = int(child.split("_")[1])
            row = run.row(stamp)
            assert frame == "world"
            assert [tx, ty, tz] == [run.v(row, i, c) for c in ("px", "py", "pz")]
            e = [run.v(row, i, c) for c in ("phi", "theta", "psi")]
            assert close([qx, qy, qz, qw], quaternion(*e), 1e-12)
    print(f"{run.mode}: {len(tf)} /tf messages decoded with Cyclone DDS")


def test_agent_state_decoded_with_the_interface_package_layout(run):
    # /agent_1/state decoded by Cyclone DDS with an IDL generated from msgs/msg/AgentState.msg.
    st = run.p["states"]
    assert len(st) > 0.9 * run.ticks, len(st)
    for tick, stamp, frame, ident, x, v in st:
        row = run.rows[tick]
        assert (frame, ident, stamp) == ("world", 1, tick * run.period_ns)
        assert x == [run.v(row, 1, c) for c in ("px", "py", "pz", "phi", "theta", "psi")]
        assert v == [run.v(row, 1, c) for c in ("vx", "vy", "vz", "wx", "wy", "wz")]


# ------------------------------------------------------------------------- markers, diagnostics


def edge_error(run, row, e):
    xi = [run.v(row, e["i"], c) for c in ("px", "py", "pz", "phi", "theta", "psi")]
    xj = [run.v(row, e["j"], c) for c in ("px", "py", "pz", "phi", "theta", "psi")]
    des = list(e["p_des"]) + list(e["q_des"])
    return math.sqrt(sum((a - b - d) ** 2 for a, b, d in zip(xi, xj, des)))


def test_markers_show_workspace_obstacles_bodies_ranges_and_edges(run):
    arrays = [a for a in run.p["markers"] if a[2]]
    assert len(arrays) > (10 if run.mode == "realtime" else 150), len(arrays)
    assert arrays[0][0] == 0, "the first marker array (t = 0) never arrived"
    assert any(m["action"] == 3 for m in arrays[0][2]), "no DELETEALL in the first array"
    tol = run.scenario["simulation"]["tolerance"]
    for stamp, _, markers in arrays:
        row = run.row(stamp)
        byns = {}
        for m in markers:
            if m["action"] == 3:  # DELETEALL, first message only
                continue
            assert m["frame"] == "world" and m["stamp"] == stamp
            byns.setdefault(m["ns"], []).append(m)
        assert {k: len(v) for k, v in byns.items()} == {
            "workspace": 1, "obstacles": 2, "agents": 4, "sensing": 4, "labels": 4, "edges": 1}
        assert byns["workspace"][0]["scale"] == [20.0] * 3
        for m, o in zip(byns["obstacles"], run.scenario["obstacles"]):
            assert m["p"] == o["center"] and m["scale"] == [2 * o["radius"]] * 3
        for m in byns["agents"]:
            i = m["id"]
            assert m["type"] == 2  # SPHERE
            assert m["p"] == [run.v(row, i, c) for c in ("px", "py", "pz")]
            assert m["scale"] == [2 * run.agent(i)["radius"]] * 3
        for m in byns["sensing"]:
            assert m["scale"] == [2 * run.agent(m["id"])["sensing_radius"]] * 3
        assert sorted(m["text"] for m in byns["labels"]) == [f"agent_{i}" for i in AGENTS]
        edges = byns["edges"][0]
        assert edges["type"] == 5 and len(edges["points"]) == len(edges["colors"]) == 8
        for k, e in enumerate(run.scenario["edges"]):
            pi, pj = edges["points"][2 * k], edges["points"][2 * k + 1]
            assert pi == [run.v(row, e["i"], c) for c in ("px", "py", "pz")]
            assert pj == [run.v(row, e["j"], c) for c in ("px", "py", "pz")]
            err = edge_error(run, row, e)
            lo = math.log10(tol)
            t = min(max((math.log10(max(err, 1e-300)) - lo) / -lo, 0.0), 1.0)
            assert abs(edges["colors"][2 * k][0] - t) < 1e-5, (stamp, k, err)
    final = arrays[-1]
    assert final[0] == run.ticks * run.period_ns
    assert all(c[0] == 0.0 and c[1] == 1.0 for c in
               next(m for m in final[2] if m["ns"] == "edges")["colors"]), "edges not green"


def test_markers_rate_follows_its_parameter_while_running(rt):
    p = rt.p["params"]
    t_set, t_done = p["set_world_at"], p["set_world_done_at"]
    stamps = lambda lo, hi: [a[0] for a in rt.p["markers"] if lo <= a[1] <= hi and a[0]]
    before = stamps(0, t_set)
    after = stamps(t_done + 0.5, 1e9)
    gaps_before = {b - a for a, b in zip(before, before[1:])}
    gaps_after = {b - a for a, b in zip(after, after[1:])}
    assert gaps_before <= {100_000_000, 200_000_000}, gaps_before  # 10 Hz (a drop: 2 periods)
    assert gaps_after <= {200_000_000, 400_000_000}, gaps_after  # 5 Hz after the set
    assert 200_000_000 in gaps_after


def test_diagnostics_carry_the_six_spec_margins_live(run):
    keys = ["agent_collision", "obstacle_collision", "workspace_boundary", "connectivity",
            "singularity"]
    diags = run.p["diagnostics"]
    assert len(diags) > (100 if run.mode == "realtime" else 150), len(diags)
    assert diags[0][0] == 0, "the first diagnostics (t = 0) never arrived"
    for stamp, _, status in diags:
        row = run.row(stamp)
        by = {s["name"]: s for s in status}
        assert set(by) == {f"formation: {k}" for k in ["formation"] + keys} | {"formation: run"}
        for k in keys:
            s = by[f"formation: {k}"]
            assert s["level"] == 0, s  # OK: the paper's run holds every spec
            # the same number as the margin column of trajectory.csv at that tick
            assert float(s["values"]["margin"]) == row[run.col[f"m_{k}"]], (stamp, k)
            assert float(s["values"]["min_margin"]) <= float(s["values"]["margin"])
        f = by["formation: formation"]["values"]
        errs = [edge_error(run, row, e) for e in run.scenario["edges"]]
        assert math.isclose(float(f["max_edge_error"]), max(errs), rel_tol=1e-9, abs_tol=1e-15)
    last = {s["name"]: s for s in diags[-1][2]}
    assert diags[-1][0] == 30_000_000_000
    assert last["formation: formation"]["values"]["held"] == "true"
    for k in keys:
        worst = float(last[f"formation: {k}"]["values"]["min_margin"])
        spec = run.summary["specs"][k]
        if k == "singularity":  # summary.json: max |theta|; the margin is pi/2 - max |theta|
            assert math.isclose(worst, math.pi / 2 - spec["max_abs_theta"], rel_tol=1e-12), k
        else:
            assert worst == spec["min_margin"], k


# ------------------------------------------------------------------------- parameters


def test_parameter_client_lists_every_node(rt):
    p = rt.p["params"]
    assert "error" not in p, p
    for n in NODES:
        assert p[n]["services_ready"], f"{n}: parameter services not found"
        names = set(p[n]["list"]["names"])
        expected = WORLD_PARAMS if n == "/world" else AGENT_PARAMS
        assert names == expected, f"{n}: {sorted(names ^ expected)}"
    print("ros2 param list /agent_2: " + " ".join(p["/agent_2"]["list"]["names"]))


def test_parameter_client_reads_values_seeded_from_the_scenario(rt):
    p = rt.p["params"]
    sim = rt.scenario["simulation"]
    w = p["/world"]["get"]
    assert w["use_sim_time"] == [PT_BOOL, True]
    assert w["control_period"] == [PT_DOUBLE, sim["control_period"]]
    assert w["control_rate"] == [PT_DOUBLE, 1 / sim["control_period"]]
    assert w["physics_step"] == [PT_DOUBLE, sim["physics_step"]]
    assert w["kappa"] == [PT_DOUBLE, rt.scenario["controller"]["kappa"]]
    assert w["agents"] == [PT_INTEGER_ARRAY, AGENTS]
    assert w["clock"] == [PT_STRING, "realtime"]
    assert w["tf_rate"] == [PT_DOUBLE, 100.0]
    for i in AGENTS:
        g = p[f"/agent_{i}"]["get"]
        a = rt.agent(i)
        assert g["use_sim_time"] == [PT_BOOL, True]
        assert g["id"] == [PT_INTEGER, i]
        assert g["k"] == [PT_DOUBLE, a["k"]], "ros2 param get /agent_%d k" % i
        assert g["mass"] == [PT_DOUBLE, a["mass"]]
        assert g["inertia"] == [PT_DOUBLE_ARRAY, a["inertia"]]
        assert g["radius"] == [PT_DOUBLE, a["radius"]]
        assert g["sensing_radius"] == [PT_DOUBLE, a["sensing_radius"]]
        nb = sorted({e["j"] for e in rt.scenario["edges"] if e["i"] == i}
                    | {e["i"] for e in rt.scenario["edges"] if e["j"] == i})
        assert g["neighbors"] == [PT_INTEGER_ARRAY, nb]
        assert p[f"/agent_{i}"]["get_unknown"] == [[0, None]]  # PARAMETER_NOT_SET
    print(f"ros2 param get /agent_2 k: {p['/agent_2']['get']['k'][1]}")


def test_parameter_client_describes_and_types(rt):
    p = rt.p["params"]
    for n in NODES:
        for name, (ty, _) in p[n]["get"].items():
            assert p[n]["types"][name] == ty, (n, name)
            assert p[n]["describe"][name]["type"] == ty, (n, name)
            assert p[n]["describe"][name]["description"], (n, name)
    d = p["/agent_2"]["describe"]
    assert d["k"]["read_only"] and "scenario" in d["k"]["additional_constraints"]
    wd = p["/world"]["describe"]
    for r in ("tf_rate", "markers_rate", "diagnostics_rate"):
        assert not wd[r]["read_only"] and wd[r]["floating_point_range"] == [[0.0, 1000.0]], r


def test_set_parameters_refuses_unsafe_changes_with_reasons(rt):
    p = rt.p["params"]
    k, tick_timeout, use_sim_time, unknown = p["set_agent_2"]
    assert not k[0] and "seeded from the scenario" in k[1], k
    assert not tick_timeout[0] and "start-up" in tick_timeout[1], tick_timeout
    assert not use_sim_time[0], use_sim_time
    assert not unknown[0] and "no parameter no_such" in unknown[1], unknown
    assert p["get_agent_2_after"] == [PT_DOUBLE, 60.0]
    neg, wrong_type = p["set_world_bad"]
    assert not neg[0] and "outside [0, 1000]" in neg[1], neg
    assert not wrong_type[0] and "wrong type" in wrong_type[1], wrong_type
    ok, reason = p["set_world_atomically"]
    assert not ok and "physics_step" in reason, reason
    assert p["get_world_diagnostics_rate"] == [PT_DOUBLE, 10.0], "atomic set half-applied"


def test_set_parameters_accepts_a_runtime_safe_change(rt):
    p = rt.p["params"]
    assert p["set_world_markers_rate"] == [[True, ""]]
    assert p["get_world_after"] == [PT_DOUBLE, 5.0]
