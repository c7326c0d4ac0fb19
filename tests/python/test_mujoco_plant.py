"""The MuJoCo plant (plants/mujoco_plant.py): its physics and frames checked directly, then
`formation launch --plant mujoco` on three scenarios, judged by monitor_node, compared with the
in-process run of the same scenario (world_node's integrator, `formation simulate`).

The runs happen in private network namespaces (`unshare -n`), realtime (30-40 s each). Needs
root, `unshare`, `ip`, the release binaries and the venv of tests/python/requirements.txt
(mujoco included). Where any of these is missing the module is skipped with the reason, except
under CI=true, where it fails.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
from guards import IN_CI, namespace_missing, skip_or_fail
NETNS = ('ip link set lo up && ip link set lo multicast on && '
         'ip route add 224.0.0.0/4 dev lo && exec "$0" "$@"')
FORMATION = REPO / "target" / "release" / "formation"

sys.path.insert(0, str(REPO / "plants"))


def _missing():
    why = []
    for mod in ("mujoco", "numpy", "yaml", "rclpy"):
        try:
            __import__(mod)
        except Exception as e:  # ImportError, or a broken native library
            why.append(f"cannot import {mod}: {e}")
    if not FORMATION.is_file():
        why.append("target/release/formation not built (cargo build --release)")
    return why


skip_or_fail(_missing(), "MuJoCo plant tests")

import mujoco  # noqa: E402  (after the check above)
import numpy as np  # noqa: E402

import mujoco_plant as mp  # noqa: E402


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    """The paper scenario, resolved by `formation check --resolved`, loaded by the plant."""
    path = tmp_path_factory.mktemp("plant") / "paper.resolved.yaml"
    subprocess.run([str(FORMATION), "check", str(REPO / "config/paper.yaml"), "--resolved",
                    str(path)], check=True, capture_output=True)
    return path, mp.load_scenario(path)


def rotation(phi, theta, psi):
    """R = Rx(phi) Ry(theta) Rz(psi) (DESIGN.md), by hand."""
    c, s = math.cos, math.sin
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
    return rx @ ry @ rz


def test_the_initial_quaternion_is_the_papers_rotation():
    for q in [(0.3, -0.4, 2.9), (-2.0, 1.2, -0.7), (math.pi / 2, 0.0, 0.0)]:
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, np.array(mp.quat_of_euler(*q)))
        assert np.allclose(m.reshape(3, 3), rotation(*q), atol=1e-12), q


def test_bodies_carry_the_scenarios_mass_inertia_radius_and_pose(paper):
    _, s = paper
    p = mp.Plant(s, "RK4")
    for n, a in enumerate(s["agents"]):
        b = p.body[n]
        assert p.model.body_mass[b] == pytest.approx(a["mass"])
        assert np.allclose(p.model.body_inertia[b], a["inertia"])
        pos, q, v, w = p.state(n)
        assert np.allclose(pos, a["position"]) and np.allclose(q, mp.quat_of_euler(*a["orientation"]))
        assert not v.any() and not w.any()
    assert p.model.ngeom == len(s["agents"]) + len(s["obstacles"])
    assert p.substeps == 10 and p.model.opt.timestep == pytest.approx(0.001)


def test_free_fall_hover_and_the_held_wrench(paper):
    _, s = paper
    p = mp.Plant(s, "RK4")
    m, g = s["agents"][0]["mass"], s["gravity"]
    p.set_wrench(0, [0, 0, m * g, 0, 0, 0], 0)   # hovers
    p.set_wrench(1, [0, 0, 0, 0, 0, 0], 0)       # falls
    p.set_wrench(2, [m, 0, m * g, 0, 0, 0], 0)   # accelerates at 1 m/s^2 along x
    p.set_wrench(3, [0, 0, m * g, 0, 0, 0], 0)
    for k in range(50):                          # 0.5 s, every wrench young (age 0)
        for i in range(4):
            p.wrench_tick[i] = k
        p.step_period(k, 5)
    z0 = [a["position"][2] for a in s["agents"]]
    assert p.state(0)[0][2] == pytest.approx(z0[0], abs=1e-9)
    assert p.state(1)[0][2] == pytest.approx(z0[1] - g * 0.5 ** 2 / 2, abs=1e-6)
    assert p.state(2)[0][0] == pytest.approx(s["agents"][2]["position"][0] + 0.5 ** 2 / 2, abs=1e-6)
    assert p.fail_safe_ticks == [0, 0, 0, 0]


def test_the_twist_is_in_the_body_frame_as_rep_105_says(paper):
    _, s = paper
    s = dict(s, agents=[dict(a) for a in s["agents"]])
    s["agents"][0]["orientation"] = [1.1, 0.3, -2.0]
    p = mp.Plant(s, "RK4")
    m, g = s["agents"][0]["mass"], s["gravity"]
    p.set_wrench(0, [3.0, -1.0, m * g + 2.0, 0.4, -0.2, 1.0], 0)
    for k in range(20):
        p.wrench_tick[0] = k
        p.step_period(k, 5)
    _, _, v, w = p.state(0)
    local = np.zeros(6)  # MuJoCo's own body-frame velocity: [angular, linear]
    mujoco.mj_objectVelocity(p.model, p.data, mujoco.mjtObj.mjOBJ_BODY, p.body[0], local, 1)
    assert np.allclose(w, local[:3], atol=1e-12) and np.allclose(v, local[3:], atol=1e-12)
    assert np.linalg.norm(w) > 0.01 and np.linalg.norm(v) > 0.01


def test_bad_wrenches_are_refused_or_bounded_and_a_silent_agent_gets_the_fail_safe(paper):
    _, s = paper
    s = dict(s, agents=[dict(a) for a in s["agents"]])
    s["agents"][1]["max_force"] = 300.0
    p = mp.Plant(s, "RK4")
    m, g = s["agents"][0]["mass"], s["gravity"]
    p.set_wrench(0, [0, 0, m * g, 0, 0, 0], 0)
    p.set_wrench(0, [math.nan, 0, 0, 0, 0, 0], 1)
    assert p.refused == 1 and p.wrench[0][2] == pytest.approx(m * g), "the good wrench stays"
    p.set_wrench(1, [0, 0, 1000.0, 0, 0, 0], 0)
    assert p.clipped == 1 and np.linalg.norm(p.wrench[1][:3]) == pytest.approx(300.0)
    # agent 3 never sends: fail-safe from the first step; agent 1's wrench of tick 0 is held
    # for 5 ticks, then replaced
    p.data.qvel[p.qvel[0]:p.qvel[0] + 3] = [1.0, 0.0, 0.0]
    for k in range(8):
        p.step_period(k, 5)
    assert p.fail_safe_ticks[0] == 2 and p.fail_safe_ticks[2] == 8
    u = p.fail_safe(0)
    k0 = s["agents"][0]["k"]
    assert u[2] == pytest.approx(m * g - k0 * p.data.qvel[p.qvel[0] + 2])
    assert u[0] == pytest.approx(-k0 * p.data.qvel[p.qvel[0]]) and u[0] < 0, "it brakes"


def test_an_unresolved_or_broken_scenario_is_refused_naming_the_field(tmp_path):
    e = pytest.raises(mp.BadInput, mp.load_scenario, REPO / "config/paper.yaml")
    assert "formation check FILE --resolved" in str(e.value), e.value
    broken = tmp_path / "broken.yaml"
    broken.write_text("simulation: {t_final: 1, control_period: 0.01, physics_step: 0.001, "
                      "gravity: 9.81}\nagents:\n- {id: 1, position: [0, 0], radius: 0.2, "
                      "mass: 1, inertia: [1, 1, 1], k: 1}\n")
    e = pytest.raises(mp.BadInput, mp.load_scenario, broken)
    assert "agents[0].position: expected a list of 3 numbers" in str(e.value), e.value
    e = pytest.raises(mp.BadInput, mp.load_scenario, tmp_path / "none.yaml")
    assert "cannot read the scenario" in str(e.value), e.value


def test_the_plant_exits_2_on_bad_input(tmp_path):
    p = subprocess.run([sys.executable, str(REPO / "plants/mujoco_plant.py"), "--scenario",
                        str(REPO / "config/paper.yaml")], capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2, p.stderr
    assert "mujoco_plant:" in p.stderr and "--resolved" in p.stderr, p.stderr


# ---------------------------------------------------------------------------------------------
# The distributed runs
# ---------------------------------------------------------------------------------------------

def _root_missing():
    why = namespace_missing()
    for b in ("agent_node", "monitor_node"):
        if not (REPO / "target" / "release" / b).is_file():
            why.append(f"target/release/{b} not built")
    return why


ROOT_MISSING = _root_missing()
needs_root = pytest.mark.skipif(bool(ROOT_MISSING) and not IN_CI,
                                reason="; ".join(ROOT_MISSING) or "-")

# The margins of a MuJoCo run may differ from the in-process run's by this much [m, rad], and
# the settling times by SETTLING_TOL: a sanity band, not a measurement (docs/plants.md has the
# measured table). The integrators differ (MuJoCo's RK4 vs world_node's), but mostly the
# realtime loop does: a u comes some time within its period, now and then a tick late, and the
# path, and the formation's place in space (not fixed by the formation, only its shape), drift
# with that. Measured on this machine: margins within 2e-5..3e-2 and settling within 0.4 s on a
# quiet start; a run whose first ticks were disturbed (agents' first wrenches 30-40 ms late)
# settled 1.4 s later and moved a margin by 6 cm. A frame or sign error in the plant moves them
# by metres, or never settles.
MARGIN_TOL = 0.2
SETTLING_TOL = 3.0  # [s]
MARGINS = {"agent_collision": "min_margin", "obstacle_collision": "min_margin",
           "workspace_boundary": "min_margin", "connectivity": "min_margin",
           "singularity": "max_abs_theta"}


@pytest.mark.parametrize("name,source", [("paper", "odometry"), ("heterogeneous", "odometry"),
                                         ("ring8", "odometry"), ("paper", "pose")])
@needs_root
def test_mujoco_runs_converge_with_every_spec_held_as_the_world_integrator_does(name, source,
                                                                               tmp_path):
    """With the pose source (velocities estimated) the run must converge with every spec held
    too; its settling times are longer (printed, not compared: docs/plants.md)."""
    assert not ROOT_MISSING, ROOT_MISSING
    scenario = REPO / "config" / f"{name}.yaml"
    ref = tmp_path / "simulate"
    subprocess.run([str(FORMATION), "simulate", str(scenario), "--out", str(ref), "-q"],
                   check=True, capture_output=True, timeout=300)
    out = tmp_path / "mujoco"
    cmd = ["unshare", "-n", "sh", "-c", NETNS, str(FORMATION), "launch", str(scenario),
           "--plant", "mujoco", "--state-source", source, "--python", sys.executable,
           "--out", str(out), "-q"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    logs = "\n".join(f"--- {f.name}\n{f.read_text()[-1500:]}"
                     for f in sorted((out / "logs").glob("*.log")))
    assert p.returncode == 0, f"formation launch --plant mujoco exited {p.returncode}\n{p.stderr}\n{logs}"
    got = json.loads((out / "summary.json").read_text())
    want = json.loads((ref / "summary.json").read_text())
    obs = got["observed"]
    assert got["all_specs_held"] and obs["complete"], obs
    assert obs["missing_ticks"] == 0 and obs["refused_stale"] == 0, obs
    assert obs["refused_not_finite"] == 0 and obs["refused_not_unit"] == 0, obs
    assert got["ticks"] == want["ticks"] and got["clock"] == "realtime"
    assert got["specs"]["formation"]["max_final_error"] < got["specs"]["formation"]["tolerance"]
    rows = [f"{name} ({source}): spec, simulate (world_node's integrator), MuJoCo, difference"]
    for spec, key in MARGINS.items():
        a, b = want["specs"][spec][key], got["specs"][spec][key]
        if a is None or b is None:  # no obstacle in the scenario
            assert a is None and b is None, (spec, a, b)
            continue
        rows.append(f"  {spec:20s} {a:10.6f} {b:10.6f} {b - a:+.2e}")
        assert abs(a - b) <= MARGIN_TOL, (spec, a, b)
    for e, f in zip(want["edges"], got["edges"]):
        assert (e["i"], e["j"]) == (f["i"], f["j"])
        rows.append(f"  settling {e['i']}-{e['j']}        {e['settling_time']:10.2f} "
                    f"{f['settling_time']:10.2f} {f['settling_time'] - e['settling_time']:+.2f}")
        if source == "odometry":
            assert abs(e["settling_time"] - f["settling_time"]) <= SETTLING_TOL, (e, f)
    # No agent computed from a NaN or an undefined potential (the fail-safe wrench): a NaN
    # velocity estimate once did that from t = 11.5 s on the pose source.
    for i in [a["id"] for a in got["agents"]]:
        extra = _stats(out / "logs" / f"agent_{i}.log")["extra"]
        assert extra["fail_safe_ticks"] == 0 and extra["source_refused"] == 0, (i, extra)
    done = [line for line in (out / "logs" / "mujoco_plant.log").read_text().splitlines()
            if "done:" in line]
    assert done, "the plant did not finish its run"
    # How often a body was on the fail-safe wrench depends on the machine's load: printed,
    # not asserted.
    rows.append("  plant: " + done[-1].split("done: ", 1)[1])
    print("\n".join(rows))


def _stats(log):
    """The `STATS {...}` line of a node's log."""
    for line in reversed(log.read_text().splitlines()):
        if line.startswith("STATS "):
            return json.loads(line[len("STATS "):])
    raise AssertionError(f"no STATS line in {log}")


@needs_root
def test_bad_odometry_is_refused_and_a_silent_body_makes_the_others_brake(tmp_path):
    """The plant sends a NaN pose of body 2 at tick 200, a stamp 10 ticks back for body 2 at
    tick 300, and nothing of body 3 for ticks 400-429 (12 s of the paper scenario: a run whose
    start is disturbed can take 10 s to settle)."""
    assert not ROOT_MISSING, ROOT_MISSING
    import yaml
    resolved = tmp_path / "paper.resolved.yaml"
    subprocess.run([str(FORMATION), "check", str(REPO / "config/paper.yaml"), "--resolved",
                    str(resolved)], check=True, capture_output=True)
    doc = yaml.safe_load(resolved.read_text())
    doc["simulation"]["t_final"] = 12.0
    short = tmp_path / "paper12.yaml"
    short.write_text(yaml.safe_dump(doc))
    out = tmp_path / "run"
    faults = ["nan-pose:2@200", "stamp-back:2@300", "silent:3@400+30"]
    cmd = ["unshare", "-n", "sh", "-c", NETNS, str(FORMATION), "launch", str(short),
           "--plant", "mujoco", "--python", sys.executable, "--out", str(out), "-q"]
    cmd += [f"--plant-arg=--inject-fault={f}" for f in faults]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    logs = out / "logs"
    assert p.returncode == 0, f"exit {p.returncode}\n{p.stderr}\n" + "\n".join(
        f"--- {f.name}\n{f.read_text()[-1500:]}" for f in sorted(logs.glob("*.log")))
    obs = json.loads((out / "summary.json").read_text())["observed"]
    # The monitor reads reliably: it sees every bad sample once; ticks 200 and 300 lack body
    # 2's state (refused), ticks 400-429 body 3's.
    assert obs["refused_not_finite"] == 1 and obs["refused_stale"] == 1, obs
    assert obs["missing_ticks"] == 2 + 30 and obs["complete"], obs
    refused = {i: _stats(logs / f"agent_{i}.log")["extra"]["source_refused"] for i in (1, 2, 3, 4)}
    stalled = {i: _stats(logs / f"agent_{i}.log")["extra"]["stalled_ticks"] for i in (1, 2, 3, 4)}
    print(f"source_refused per agent {refused}; stalled (braked) ticks per agent {stalled}")
    # Best-effort readers may lose a sample, never invent one: at most 2 each, 4 of 8 at least.
    assert all(r <= 2 for r in refused.values()) and sum(refused.values()) >= 4, refused
    # Bodies 1, 2, 4 brake once body 3's state is more than 5 ticks old (ticks 405-429);
    # agent 3, whose own state stops, answers nothing and the plant holds its body on the
    # fail-safe wrench after 5 ticks.
    assert all(15 <= stalled[i] <= 30 for i in (1, 2, 4)), stalled
    assert stalled[3] == 0, stalled
    plant = (logs / "mujoco_plant.log").read_text()
    assert "tick 405: agent_3: no wrench younger than 5 ticks (newest: tick 399)" in plant, plant[-2000:]
    assert "agent_3's wrench is back" in plant, plant[-2000:]
    for i in (1, 2, 4):
        log = (logs / f"agent_{i}.log").read_text()
        assert "no recent state of /agent_3: braking" in log, log[-2000:]
        assert "every body's state is recent again" in log, log[-2000:]
