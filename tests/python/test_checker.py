"""The independent checker (tests/checker/check_run.py, docs/checker.md): a hand-computed tiny
run, a real `formation simulate` run it must agree with, and tampered copies of that run it
must reject.

The tampered copies live in a TemporaryDirectory (removed at the end), not under pytest's
tmp_path: conftest.py registers tmp_path's tree for tests/run.sh's final check, and a folder
made to disagree on purpose must not be in it."""

import copy
import json
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
CHECKER = REPO / "tests" / "checker" / "check_run.py"
BIN = REPO / "target" / "release" / "formation"
sys.path.insert(0, str(CHECKER.parent))

import check_run  # noqa: E402

# ---------------------------------------------------------------------------------------------
# (a) A synthetic run computed by hand.
#
# Workspace r_w = 10. Agent 1: r = 0.5, d = 5. Agent 2: r = 0.5, d = 4. One obstacle at
# (0, 2, 0), r_o = 1. Edge 1-2 with p_des = (-2, 0, 0), q_des = (0, 0.2, 0).
# control_period 0.01 s, physics_step 0.005 s: one substep between the two rows, at t = 0.005.
#
# Agent 1 flies along x at 100 m/s: p1 = (-0.5, 0, 0) at t = 0, (0.5, 0, 0) at t = 0.01, so
# (0, 0, 0) at the substep (the cubic Hermite through two points with equal slopes is the line).
# Agent 2 rests at (3, 0, 0). Pitch: theta_1 = 0.1, theta_2 = -0.2, no rotation, no torque.
#
# agent collision: ||p1 - p2|| = 3.5, 3.0 (substep), 2.5  ->  min 2.5 - (0.5 + 0.5) = 1.5
# obstacle:        ||p1 - p_o|| = sqrt(0.25 + 4) = 2.0616 at both rows, 2.0 at the substep
#                  -> rows: sqrt(4.25) - 1.5 = 0.561553, substeps: 2 - 1.5 = 0.5
#                  (agent 2: ||(3, -2, 0)|| = 3.6056 - 1.5 = 2.1056, larger)
# boundary:        agent 1: 10 - 0.5 - 0.5 = 9.0 at most; agent 2: 10 - 3 - 0.5 = 6.5  -> 6.5
# connectivity:    min(d1, d2) = 4 (not d1 = 5): 4 - 3.5 = 0.5 at t = 0 (with d1: 1.5)
# singularity:     max |theta| = 0.2
# final error:     x1 - x2 = (-2.5, 0, 0, 0, 0.3, 0), minus x_des = (-0.5, 0, 0, 0, 0.1, 0):
#                  sqrt(0.25 + 0.01) = sqrt(0.26) = 0.509902 > tolerance 1e-3: not held
# gamma at t = 0:  (-1.5, 0, 0, 0, 0.1, 0): 2.25 + 0.01 = 2.26; final: 0.26 (both agents)

SCENARIO = """\
name: tiny
workspace: {radius: 10.0}
obstacles: [{center: [0.0, 2.0, 0.0], radius: 1.0}]
agents:
  - {id: 1, position: [-0.5, 0, 0], orientation: [0, 0.1, 0], radius: 0.5, sensing_radius: 5.0}
  - {id: 2, position: [3.0, 0, 0], orientation: [0, -0.2, 0], radius: 0.5, sensing_radius: 4.0}
edges:
  - {i: 1, j: 2, p_des: [-2.0, 0, 0], q_des: [0, 0.2, 0]}
simulation: {t_final: 0.01, control_period: 0.01, physics_step: 0.005, tolerance: 1.0e-3}
"""

FIELDS = ["px", "py", "pz", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz",
          "gamma", "beta", "fx", "fy", "fz", "tx", "ty", "tz"]


def tiny_rows():
    a1 = lambda x, g: [x, 0, 0, 0, 0.1, 0, 100, 0, 0, 0, 0, 0, g, 1, 0, 0, 0, 0, 0, 0]
    a2 = lambda g: [3, 0, 0, 0, -0.2, 0, 0, 0, 0, 0, 0, 0, g, 1, 0, 0, 0, 0, 0, 0]
    return [[0.0] + a1(-0.5, 2.26) + a2(2.26), [0.01] + a1(0.5, 0.26) + a2(0.26)]


TINY_SUMMARY = {
    "scenario": "tiny", "mode": "in_process", "clock": "lockstep", "t_final": 0.01, "ticks": 1,
    "all_specs_held": False,
    "specs": {
        "formation": {"held": False, "max_final_error": math.sqrt(0.26)},
        "agent_collision": {"held": True, "min_margin": 1.5},
        "obstacle_collision": {"held": True, "min_margin": 0.5},
        "workspace_boundary": {"held": True, "min_margin": 6.5},
        "connectivity": {"held": True, "min_margin": 0.5},
        "singularity": {"held": True, "max_abs_theta": 0.2},
    },
    "edges": [{"i": 1, "j": 2, "final_error": math.sqrt(0.26)}],
    "agents": [{"id": 1, "final_gamma": 0.26}, {"id": 2, "final_gamma": 0.26}],
    "violations": [],
}


def write_tiny(d: Path, summary=None) -> Path:
    d.mkdir(parents=True, exist_ok=True)
    (d / "scenario.yaml").write_text(SCENARIO)
    header = ["t"] + [f"a{i}_{f}" for i in (1, 2) for f in FIELDS]
    lines = [",".join(header)] + [",".join(repr(float(x)) for x in r) for r in tiny_rows()]
    (d / "trajectory.csv").write_text("\n".join(lines) + "\n")
    (d / "summary.json").write_text(json.dumps(summary or TINY_SUMMARY))
    return d


def disagreements(res):
    return [r.spec for r in res.rows if not r.ok]


def test_the_tiny_run_recomputed_by_hand():
    with tempfile.TemporaryDirectory() as t:
        d = write_tiny(Path(t) / "tiny")
        sc = check_run.load_scenario(str(d / "scenario.yaml"))
        tr = check_run.load_trajectory(str(d / "trajectory.csv"), [1, 2])
        rc = check_run.recompute(sc, tr)
        assert rc.sub_min["agent_collision"] == pytest.approx(1.5, abs=1e-12)
        assert rc.tick_min["obstacle_collision"] == pytest.approx(math.sqrt(4.25) - 1.5, abs=1e-12)
        assert rc.sub_min["obstacle_collision"] == pytest.approx(0.5, abs=1e-12)
        assert rc.where["obstacle_collision"] == ("agent 1 / obstacle 1", pytest.approx(0.005))
        assert rc.sub_min["workspace_boundary"] == pytest.approx(6.5, abs=1e-12)
        assert rc.sub_min["connectivity"] == pytest.approx(0.5, abs=1e-12)  # min(d1, d2) = 4
        assert rc.sub_theta == pytest.approx(0.2, abs=1e-12)
        assert rc.edge_errors[(1, 2)] == pytest.approx(math.sqrt(0.26), abs=1e-12)
        assert rc.gamma == {1: pytest.approx(0.26), 2: pytest.approx(0.26)}
        assert rc.bridged == 1 and rc.unreproduced == 0
        res = check_run.check_run(str(d))
        assert res.ok, disagreements(res)


@pytest.mark.parametrize("value, ok", [
    (0.5, True),                              # the substep minimum (world_node checks substeps)
    (math.sqrt(4.25) - 1.5, True),            # the tick minimum (monitor_node checks ticks)
    (0.5 - 1e-3, False),                      # below anything the trajectory reaches
    (math.sqrt(4.25) - 1.5 + 1e-3, False),    # above the ticks' minimum: a tick was missed
])
def test_the_tiny_run_obstacle_margin_band(value, ok):
    s = copy.deepcopy(TINY_SUMMARY)
    s["specs"]["obstacle_collision"]["min_margin"] = value
    with tempfile.TemporaryDirectory() as t:
        res = check_run.check_run(str(write_tiny(Path(t) / "tiny", s)))
    assert res.ok is ok, disagreements(res)
    if not ok:
        assert disagreements(res) == ["obstacle_collision.min_margin"]


def test_the_tiny_run_connectivity_uses_the_smaller_sensing_radius():
    s = copy.deepcopy(TINY_SUMMARY)
    s["specs"]["connectivity"]["min_margin"] = 1.5  # d_1 - ||p_1 - p_2||: the wrong d
    with tempfile.TemporaryDirectory() as t:
        res = check_run.check_run(str(write_tiny(Path(t) / "tiny", s)))
    assert disagreements(res) == ["connectivity.min_margin"]


def test_the_tiny_run_verdicts_are_compared():
    s = copy.deepcopy(TINY_SUMMARY)
    s["specs"]["formation"]["held"] = True
    s["all_specs_held"] = True
    with tempfile.TemporaryDirectory() as t:
        res = check_run.check_run(str(write_tiny(Path(t) / "tiny", s)))
    assert disagreements(res) == ["formation.held", "all_specs_held"]


# ---------------------------------------------------------------------------------------------
# (b) A real run, (c) tampered copies of it.


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    if not BIN.is_file():
        pytest.fail(f"{BIN} is not built (cargo build --release)")
    out = tmp_path_factory.mktemp("checker") / "paper"
    p = subprocess.run([str(BIN), "simulate", str(REPO / "config/paper.yaml"), "--out", str(out),
                        "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return out


def run_cli(*dirs):
    return subprocess.run([sys.executable, str(CHECKER), *map(str, dirs)],
                          capture_output=True, text=True, timeout=300)


def test_a_real_run_agrees(paper_run):
    res = check_run.check_run(str(paper_run))
    assert res.ok, disagreements(res)
    assert res.bridged == 3000 and res.unreproduced == 0
    # the boundary minimum falls between ticks (docs/plants.md): summary.json has the substep one
    row = next(r for r in res.rows if r.spec == "workspace_boundary.min_margin")
    assert "substeps" in row.note and abs(row.diff) <= check_run.TOL_NUM
    p = run_cli(paper_run)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 run(s) checked, 0 skipped" in p.stdout


def tampered(src: Path, dst: Path, edit) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("figures"))
    s = json.loads((dst / "summary.json").read_text())
    edit(s)
    (dst / "summary.json").write_text(json.dumps(s))
    return dst


def test_a_changed_margin_and_a_flipped_verdict_are_disagreements(paper_run):
    def margin(s):
        s["specs"]["obstacle_collision"]["min_margin"] += 1e-3

    def flip(s):
        s["specs"]["connectivity"]["held"] = not s["specs"]["connectivity"]["held"]

    with tempfile.TemporaryDirectory() as t:
        a = tampered(paper_run, Path(t) / "margin", margin)
        b = tampered(paper_run, Path(t) / "flipped", flip)
        assert disagreements(check_run.check_run(str(a))) == ["obstacle_collision.min_margin"]
        assert disagreements(check_run.check_run(str(b))) == ["connectivity.held"]
        p = run_cli(paper_run, a, b)
    assert p.returncode == 1, p.stdout + p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("DISAGREE")]
    assert len(lines) == 2, p.stderr
    # each names the run, the spec and both values
    assert str(a) in lines[0] and "obstacle_collision.min_margin" in lines[0]
    assert "summary.json 0.415213562" in lines[0] and "checker 0.414213562" in lines[0]
    assert str(b) in lines[1] and "connectivity.held" in lines[1]
    assert "summary.json NOT held" in lines[1] and "checker held" in lines[1]


def test_the_registry_counts_checked_and_skipped_runs(paper_run):
    with tempfile.TemporaryDirectory() as t:
        t = Path(t)
        failed = t / "scratch" / "failed"  # a run a test made fail: no summary.json
        failed.mkdir(parents=True)
        (failed / "trajectory.csv").write_text("t\n")
        reg = t / "runs.txt"
        reg.write_text(f"run\t{paper_run}\ndir\t{t / 'scratch'}\nrun\t{paper_run}\n")
        p = subprocess.run([sys.executable, str(CHECKER), "--quiet", "--registry", str(reg)],
                           capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1 run(s) checked, 1 skipped" in p.stdout, p.stdout
