#!/usr/bin/env python3
"""An independent checker of a run's verdicts (issue 17, item 1; docs/checker.md).

Reads a run folder (`trajectory.csv`, `scenario.yaml`, `summary.json`), recomputes from the
trajectory every margin of the run-summary contract (../shared/DESIGN.md, section 4) with the
formulas of the paper (Problem 1, specs 1-6), and compares them, spec by spec, with what the
run's own monitor wrote into `summary.json`. Written from the paper and DESIGN.md, not from the
Rust monitor.

    python tests/checker/check_run.py OUT_DIR [OUT_DIR ...]
    python tests/checker/check_run.py --registry DIR/runs.txt     # every run a test registered

Exit status: 0 every run agrees, 1 a disagreement (one line per disagreement naming the run, the
spec and both values), 2 bad input (a folder that cannot be read).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field

import numpy as np
import yaml

# ---------------------------------------------------------------------------------------------
# Tolerances (why: docs/checker.md, "Tolerances").

#: Rounding. trajectory.csv writes every float in shortest round-trip form, so the checker reads
#: the run's exact f64 states; the only difference left is the order of float operations in a
#: norm or a sum, a few ulps of quantities below 2 r_w (tens of metres): ~1e-14. 1e-9 m (rad)
#: leaves five orders of headroom and is six orders below a change a test would care about.
TOL_NUM = 1e-9

#: Reconstruction of the physics substeps between two rows (`substeps`): positions by cubic
#: Hermite from p and v at both ends (the translation under a force held over the period is a
#: quadratic in time, which the cubic reproduces exactly), pitch by integrating the rotation
#: with the row's torque (RK4 at the physics step, as the plant does). Measured: 0 on the
#: paper run, world_node lockstep, realtime and fault runs (docs/checker.md).
TOL_INTERP = 1e-9

#: Final edge errors (m and rad together) are differences of states of order 1-10 that cancel to
#: 1e-13: they carry an absolute rounding error of a few ulps of the states (~1e-15), so they are
#: compared absolutely.
TOL_ERR = 1e-12

SPECS = (
    "formation",
    "agent_collision",
    "obstacle_collision",
    "workspace_boundary",
    "connectivity",
    "singularity",
)
MIN_SPECS = ("agent_collision", "obstacle_collision", "workspace_boundary", "connectivity")


class BadRun(Exception):
    """A run folder the checker cannot read."""


# ---------------------------------------------------------------------------------------------
# Scenario


def angle(v) -> float:
    """A scenario angle: a number (rad) or a string such as "pi/4", "-5pi/24", "3*pi/8",
    "0.5 pi", "30 deg" (the format of config/paper.yaml)."""
    if isinstance(v, (int, float)):
        return float(v)
    s = str(v).strip().replace(" ", "")
    m = re.fullmatch(r"([+-]?[0-9.eE+-]*)deg", s)
    if m:
        return float(m.group(1)) * math.pi / 180.0
    m = re.fullmatch(r"([+-]?)([0-9.]*)\*?pi(?:/([0-9.]+))?", s)
    if m:
        sign = -1.0 if m.group(1) == "-" else 1.0
        num = float(m.group(2)) if m.group(2) else 1.0
        den = float(m.group(3)) if m.group(3) else 1.0
        return sign * num * math.pi / den
    return float(s)


@dataclass
class Agent:
    id: int
    radius: float
    sensing_radius: float
    inertia: tuple = (2.0, 2.5, 3.0)  # principal moments (body frame); config/paper.yaml default


@dataclass
class Edge:
    i: int
    j: int
    x_des: np.ndarray  # [p_des; q_des] = x_i - x_j desired


@dataclass
class Scenario:
    name: str
    r_w: float
    obstacles: list  # [(center ndarray, radius)]
    agents: list  # [Agent]
    edges: list  # [Edge]
    tolerance: float
    control_period: float
    physics_step: float


def load_scenario(path: str) -> Scenario:
    with open(path) as f:
        doc = yaml.safe_load(f)
    defaults = doc.get("agent_defaults") or {}

    def pick(a, key):
        v = a.get(key)
        if v is None:
            v = defaults.get(key)
        if v is None:
            raise BadRun(f"{path}: agent {a.get('id')} has no {key}")
        return float(v)

    def inertia(a):
        v = a.get("inertia") or defaults.get("inertia") or [2.0, 2.5, 3.0]
        return tuple(float(x) for x in v)

    agents = [
        Agent(int(a["id"]), pick(a, "radius"), pick(a, "sensing_radius"), inertia(a))
        for a in doc["agents"]
    ]
    edges = []
    for e in doc.get("edges") or []:
        p = [float(x) for x in e["p_des"]]
        q = [angle(x) for x in (e.get("q_des") or [0, 0, 0])]
        edges.append(Edge(int(e["i"]), int(e["j"]), np.array(p + q)))
    obstacles = [
        (np.array([float(x) for x in o["center"]]), float(o["radius"]))
        for o in doc.get("obstacles") or []
    ]
    sim = doc.get("simulation") or {}
    return Scenario(
        name=str(doc.get("name", "")),
        r_w=float(doc["workspace"]["radius"]),
        obstacles=obstacles,
        agents=agents,
        edges=edges,
        tolerance=float(sim.get("tolerance", 1e-3)),
        control_period=float(sim.get("control_period", 0.01)),
        physics_step=float(sim.get("physics_step", 0.001)),
    )


# ---------------------------------------------------------------------------------------------
# Trajectory


@dataclass
class Trajectory:
    t: np.ndarray  # (T,)
    p: np.ndarray  # (T, N, 3) positions
    q: np.ndarray  # (T, N, 3) Euler angles phi, theta, psi (unwrapped)
    v: np.ndarray  # (T, N, 3) linear velocities
    w: np.ndarray  # (T, N, 3) angular velocities (inertial frame)
    tau: np.ndarray  # (T, N, 3) torque held over the period after each row (NaN in the last)
    gamma: np.ndarray  # (T, N) the run's own gamma column (cross-checked)
    margins: dict  # the run's own instantaneous margin columns, name -> (T,)


def load_trajectory(path: str, ids: list) -> Trajectory:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        raise BadRun(f"{path}: no rows")
    header = rows[0]
    col = {name: k for k, name in enumerate(header)}

    def num(s: str) -> float:
        return float(s) if s != "" else math.nan

    data = np.array([[num(s) for s in r] for r in rows[1:] if r], dtype=float)

    def cols(names):
        try:
            return data[:, [col[n] for n in names]]
        except KeyError as e:
            raise BadRun(f"{path}: no column {e}") from None

    def per_agent(fields):
        return np.stack([cols([f"a{i}_{x}" for x in fields]) for i in ids], axis=1)

    margins = {
        name[2:]: data[:, k] for name, k in col.items() if name.startswith("m_")
    }
    return Trajectory(
        t=data[:, col["t"]],
        p=per_agent(["px", "py", "pz"]),
        q=per_agent(["phi", "theta", "psi"]),
        v=per_agent(["vx", "vy", "vz"]),
        w=per_agent(["wx", "wy", "wz"]),
        tau=per_agent(["tx", "ty", "tz"]),
        gamma=per_agent(["gamma"])[:, :, 0],
        margins=margins,
    )


def theta_rate(q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """d theta / dt from omega = J_q(q) qdot, J_q = [e1, Rx(phi) e2, Rx(phi) Ry(theta) e3]
    (DESIGN.md section 1). Rows 2 and 3 of J_q are [0, cos phi, -sin phi cos theta] and
    [0, sin phi, cos phi cos theta]; eliminating psidot: thetadot = cos phi wy + sin phi wz."""
    phi = q[..., 0]
    return np.cos(phi) * w[..., 1] + np.sin(phi) * w[..., 2]


def rot(q: np.ndarray) -> np.ndarray:
    """R = Rx(phi) Ry(theta) Rz(psi) (DESIGN.md section 1), q (..., 3) -> (..., 3, 3)."""
    cf, sf = np.cos(q[..., 0]), np.sin(q[..., 0])
    ct, st = np.cos(q[..., 1]), np.sin(q[..., 1])
    cp, sp = np.cos(q[..., 2]), np.sin(q[..., 2])
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = ct * cp
    R[..., 0, 1] = -ct * sp
    R[..., 0, 2] = st
    R[..., 1, 0] = cf * sp + sf * st * cp
    R[..., 1, 1] = cf * cp - sf * st * sp
    R[..., 1, 2] = -sf * ct
    R[..., 2, 0] = sf * sp - cf * st * cp
    R[..., 2, 1] = sf * cp + cf * st * sp
    R[..., 2, 2] = cf * ct
    return R


def rotation_rhs(q, w, tau, inertia):
    """(qdot, omegadot) of a rigid body: I_w omegadot + omega x (I_w omega) = tau with
    I_w = R I_body R^T, and qdot = J_q(q)^-1 omega (DESIGN.md section 1), inverted by hand:
    thetadot = cos phi wy + sin phi wz, psidot = (cos phi wz - sin phi wy) / cos theta,
    phidot = wx - sin theta psidot."""
    R = rot(q)
    Rt = np.swapaxes(R, -1, -2)
    wb = np.einsum("...ij,...j->...i", Rt, w)  # omega in the body frame
    L = np.einsum("...ij,...j->...i", R, inertia * wb)  # I_w omega
    rhs = tau - np.cross(w, L)
    wdot = np.einsum("...ij,...j->...i", R, np.einsum("...ij,...j->...i", Rt, rhs) / inertia)
    cf, sf = np.cos(q[..., 0]), np.sin(q[..., 0])
    ct, st = np.cos(q[..., 1]), np.sin(q[..., 1])
    thd = cf * w[..., 1] + sf * w[..., 2]
    psd = (cf * w[..., 2] - sf * w[..., 1]) / ct
    phd = w[..., 0] - st * psd
    return np.stack([phd, thd, psd], axis=-1), wdot


def theta_by_rk4(q0, w0, tau, inertia, h, n):
    """The pitch at each physics step of one control period, integrated as the plant does it
    (classical RK4 at the physics step, the torque held); and the state at the period's end.
    q0, w0, tau (K, N, 3); inertia (N, 3). Returns theta (K, n-1, N), q_end, w_end."""
    q, w = q0.copy(), w0.copy()
    out = []
    for m in range(n):
        k1q, k1w = rotation_rhs(q, w, tau, inertia)
        k2q, k2w = rotation_rhs(q + h / 2 * k1q, w + h / 2 * k1w, tau, inertia)
        k3q, k3w = rotation_rhs(q + h / 2 * k2q, w + h / 2 * k2w, tau, inertia)
        k4q, k4w = rotation_rhs(q + h * k3q, w + h * k3w, tau, inertia)
        q = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        w = w + h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)
        if m < n - 1:
            out.append(q[..., 1])
    return np.stack(out, axis=1), q, w


#: An interval's rotation counts as reproduced when the integrated end state is within this of
#: the next row (rad, rad/s): the plant held the torque the row shows, as in lockstep.
TOL_REPRODUCED = 1e-7


def substeps(tr: Trajectory, sc: Scenario):
    """The states at every physics step between two consecutive rows one control period apart
    (docs/checker.md, "Between ticks"). Positions: cubic Hermite interpolation from p and v at
    both ends, exact for the quadratic motion under a force held over the period (no mass or
    force needed). Pitch: the rotation integrated from the row with the torque of the row (RK4
    at the physics step, as the plant integrates it) where that reproduces the next row within
    TOL_REPRODUCED, else cubic Hermite from theta and thetadot (counted: `unreproduced`).
    Returns (t (S,), p (S, N, 3), theta (S, N), periods bridged, unreproduced (period, agent)
    pairs); rows that are not one period apart (a monitor's missing ticks) are not bridged."""
    N = tr.p.shape[1]
    n = int(round(sc.control_period / sc.physics_step))
    empty = (np.zeros(0), np.zeros((0, N, 3)), np.zeros((0, N)), 0, 0)
    if n < 2 or len(tr.t) < 2:
        return empty
    dt = np.diff(tr.t)
    ok = np.abs(dt - sc.control_period) < 1e-9 * max(1.0, sc.control_period)
    k = np.nonzero(ok)[0]
    if len(k) == 0:
        return empty
    h = dt[k][:, None]  # (K, 1)
    s = (np.arange(1, n) / n)[None, :]  # (1, n-1)
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2

    def herm(y0, d0, y1, d1):
        extra = (slice(None), slice(None)) + (None,) * (y0.ndim - 1)
        return (
            h00[extra] * y0[:, None]
            + (h10 * h)[extra] * d0[:, None]
            + h01[extra] * y1[:, None]
            + (h11 * h)[extra] * d1[:, None]
        )

    p = herm(tr.p[k], tr.v[k], tr.p[k + 1], tr.v[k + 1])
    th = tr.q[..., 1]
    thd = theta_rate(tr.q, tr.w)
    theta = herm(th[k], thd[k], th[k + 1], thd[k + 1])  # (K, n-1, N)
    inertia = np.array([a.inertia for a in sc.agents])
    th_rk, q_end, w_end = theta_by_rk4(tr.q[k], tr.w[k], tr.tau[k], inertia, sc.physics_step, n)
    res = np.maximum(np.max(np.abs(q_end - tr.q[k + 1]), axis=-1),
                     np.max(np.abs(w_end - tr.w[k + 1]), axis=-1))  # (K, N)
    good = res <= TOL_REPRODUCED  # NaN: not reproduced
    theta = np.where(good[:, None, :], th_rk, theta)
    t = tr.t[k][:, None] + s * h
    S = len(k) * (n - 1)
    unrep = int(np.sum(~good & np.isfinite(tr.q[k + 1]).all(axis=-1)))
    return t.reshape(S), p.reshape(S, N, 3), theta.reshape(S, N), len(k), unrep


# ---------------------------------------------------------------------------------------------
# Margins (DESIGN.md section 4; the paper's Problem 1, specs 2-6)


def margin_series(sc: Scenario, p: np.ndarray, theta: np.ndarray) -> dict:
    """Per spec, (margin over time (T,), the name of the minimising pair at each time) from the
    positions p (T, N, 3) and pitch angles theta (T, N).

    * agent collision: min over every pair i < j of ||p_i - p_j|| - (r_i + r_j) (spec 2: all
      pairs, sensed or not);
    * obstacle: min over agents and obstacles of ||p_i - p_o|| - (r_i + r_o) (spec 3);
    * workspace boundary: min over agents of r_w - (||p_i|| + r_i) (spec 4);
    * connectivity: min over formation edges of min(d_i, d_j) - ||p_i - p_j|| (spec 5 asks
      ||p_i - p_j|| < d_i for every j in N_i(0), and N_i(0) is symmetric: the edge list with
      the reverse implied, DESIGN.md section 2; so both d_i and d_j bind);
    * singularity: max over agents of |theta_i| (spec 6), returned as pi/2 - max|theta|.
    """
    ids = [a.id for a in sc.agents]
    idx = {a: k for k, a in enumerate(ids)}
    r = np.array([a.radius for a in sc.agents])
    d = np.array([a.sensing_radius for a in sc.agents])
    out = {}

    class Labels:
        """The minimising candidate's name at each time, looked up on demand."""

        def __init__(self, names, arg):
            self.names, self.arg = names, arg

        def __getitem__(self, k):
            return self.names[int(self.arg[k])]

    def reduce(cands, labels):
        """Running minimum over candidates (each (T,)): the first minimum, NaN propagating."""
        best = arg = None
        for c, x in enumerate(cands):
            if best is None:
                best, arg = x.copy(), np.zeros(len(x), dtype=int)
                continue
            take = (x < best) | (np.isnan(x) & ~np.isnan(best))
            best = np.where(take, x, best)
            arg = np.where(take, c, arg)
        return None if best is None else (best, Labels(labels, arg))

    n = len(ids)
    pairs = [(a, b) for a in range(n) for b in range(a + 1, n)]
    out["agent_collision"] = reduce(
        (np.linalg.norm(p[:, a] - p[:, b], axis=-1) - (r[a] + r[b]) for a, b in pairs),
        [f"agents {ids[a]}-{ids[b]}" for a, b in pairs])

    obst = [(a, z) for a in range(n) for z in range(len(sc.obstacles))]
    out["obstacle_collision"] = reduce(
        (np.linalg.norm(p[:, a] - sc.obstacles[z][0], axis=-1) - (r[a] + sc.obstacles[z][1])
         for a, z in obst),
        [f"agent {ids[a]} / obstacle {z + 1}" for a, z in obst])

    out["workspace_boundary"] = reduce(
        (sc.r_w - (np.linalg.norm(p[:, a], axis=-1) + r[a]) for a in range(n)),
        [f"agent {i}" for i in ids])

    edges = [(idx[e.i], idx[e.j]) for e in sc.edges]
    out["connectivity"] = reduce(
        (min(d[a], d[b]) - np.linalg.norm(p[:, a] - p[:, b], axis=-1) for a, b in edges),
        [f"edge {e.i}-{e.j}" for e in sc.edges])

    out["singularity"] = reduce(
        (math.pi / 2 - np.abs(theta[:, a]) for a in range(n)), [f"agent {i}" for i in ids])
    return out


@dataclass
class Recomputed:
    # per min-spec: tick minimum (rows only), substep minimum (rows and substeps), where, when
    tick_min: dict = field(default_factory=dict)
    sub_min: dict = field(default_factory=dict)
    where: dict = field(default_factory=dict)
    first_violation: dict = field(default_factory=dict)  # spec -> t of the first margin <= 0
    tick_theta: float = 0.0
    sub_theta: float = 0.0
    edge_errors: dict = field(default_factory=dict)  # (i, j) -> final ||x_i - x_j - x_des||
    gamma: dict = field(default_factory=dict)  # id -> final gamma_i
    csv_columns: dict = field(default_factory=dict)  # name -> largest |run's column - ours|
    bridged: int = 0  # control periods reconstructed between rows
    unreproduced: int = 0  # (period, agent) whose rotation RK4 did not reproduce the next row
    gaps: int = 0  # consecutive rows not one period apart


def recompute(sc: Scenario, tr: Trajectory) -> Recomputed:
    rc = Recomputed()
    ids = [a.id for a in sc.agents]
    idx = {a: k for k, a in enumerate(ids)}
    tick = margin_series(sc, tr.p, tr.q[..., 1])
    ts, ps, ths, rc.bridged, rc.unreproduced = substeps(tr, sc)
    rc.gaps = len(tr.t) - 1 - rc.bridged
    sub = margin_series(sc, ps, ths) if len(ts) else None
    for spec in MIN_SPECS + ("singularity",):
        if tick[spec] is None:
            rc.tick_min[spec] = rc.sub_min[spec] = None
            continue
        m, lab = tick[spec]
        k = int(np.argmin(m))
        rc.tick_min[spec] = float(m[k])
        best, where = float(m[k]), (lab[k], float(tr.t[k]))
        # every sample in time order: the rows and the substeps between them
        all_t, all_m = tr.t, m
        if sub is not None:
            ms, labs = sub[spec]
            ks = int(np.argmin(ms))
            if ms[ks] < best:
                best, where = float(ms[ks]), (labs[ks], float(ts[ks]))
            all_t = np.concatenate([tr.t, ts])
            all_m = np.concatenate([m, ms])
        rc.sub_min[spec] = best
        rc.where[spec] = where
        bad = ~(all_m > 0)  # a non-finite state (NaN margin) violates too
        if bad.any():
            rc.first_violation[spec] = float(np.min(all_t[bad]))
    rc.tick_theta = math.pi / 2 - rc.tick_min["singularity"]
    rc.sub_theta = math.pi / 2 - rc.sub_min["singularity"]
    # the run's own margin columns, row by row (same instants, so no interpolation)
    for spec in MIN_SPECS + ("singularity",):
        if spec in tr.margins and tick[spec] is not None:
            diff = np.abs(tr.margins[spec] - tick[spec][0])
            rc.csv_columns[f"m_{spec}"] = float(np.nanmax(diff)) if diff.size else 0.0
    # formation at the final time: x = [p; q], positions and angles together
    x = np.concatenate([tr.p[-1], tr.q[-1]], axis=-1)  # (N, 6)
    gam_all = np.zeros((len(tr.t), len(ids)))
    xs = np.concatenate([tr.p, tr.q], axis=-1)  # (T, N, 6)
    for e in sc.edges:
        a, b = idx[e.i], idx[e.j]
        rc.edge_errors[(e.i, e.j)] = float(np.linalg.norm(x[a] - x[b] - e.x_des))
        sq = np.sum((xs[:, a] - xs[:, b] - e.x_des) ** 2, axis=-1)
        gam_all[:, a] += sq
        gam_all[:, b] += sq  # ||x_j - x_i - x_ji,des|| with x_ji,des = -x_ij,des: the same
    for a, i in enumerate(ids):
        rc.gamma[i] = float(gam_all[-1, a])
    rel = np.abs(tr.gamma - gam_all) / np.maximum(1.0, np.abs(gam_all))
    rc.csv_columns["gamma (relative)"] = float(np.nanmax(rel)) if rel.size else 0.0
    return rc


# ---------------------------------------------------------------------------------------------
# Comparison


@dataclass
class Row:
    spec: str
    summary: object
    checker: object
    diff: float | None
    ok: bool
    note: str = ""


def _f(v):
    return None if v is None else float(v)


def compare(sc: Scenario, rc: Recomputed, s: dict) -> list:
    """One Row per compared quantity; `ok` False is a disagreement."""
    rows = []
    specs = s.get("specs") or {}
    held = {}
    for spec in MIN_SPECS:
        got = specs.get(spec) or {}
        sv = _f(got.get("min_margin"))
        lo, hi = rc.sub_min[spec], rc.tick_min[spec]
        if lo is None:
            ok = sv is None
            rows.append(Row(f"{spec}.min_margin", sv, None, None, ok, "nothing to measure"))
            held[spec] = True
        elif math.isnan(lo) or math.isnan(hi):
            # a non-finite state: no number to report (null), and the spec is not held
            rows.append(Row(f"{spec}.min_margin", sv, lo, None, sv is None,
                            "non-finite state in the run"))
            held[spec] = False
        elif sv is None:
            rows.append(Row(f"{spec}.min_margin", None, lo, None, False, "summary has null"))
            held[spec] = lo > 0
        else:
            # A monitor that checks every physics substep finds sub_min (world_node); one that
            # checks the ticks alone finds tick_min (monitor_node); nothing in between makes
            # sense, nothing outside is possible: accept [sub_min - TOL_INTERP, tick_min + TOL_NUM].
            ok = lo - TOL_INTERP <= sv <= hi + TOL_NUM
            basis = "substeps" if abs(sv - lo) <= abs(sv - hi) else "ticks"
            ref = lo if basis == "substeps" else hi
            note = f"vs {basis}" + (f"; ticks-substeps {hi - lo:.1e}" if hi - lo > 0 else "")
            rows.append(Row(f"{spec}.min_margin", sv, ref, sv - ref, ok, note))
            # The verdict follows the reading the margin was matched to (substeps or ticks):
            # when the two readings differ in sign, the summary's verdict must still agree
            # with its own margin's basis, never with itself.
            held[spec] = (ref > 0)
        rows.append(Row(f"{spec}.held", got.get("held"), held[spec], None,
                        got.get("held") is held[spec]))
    # singularity: max |theta|
    got = specs.get("singularity") or {}
    sv = _f(got.get("max_abs_theta"))
    lo, hi = rc.tick_theta, rc.sub_theta  # ticks <= substeps
    if math.isnan(lo) or math.isnan(hi):
        rows.append(Row("singularity.max_abs_theta", sv, hi, None, sv is None,
                        "non-finite state in the run"))
        held["singularity"] = False
    elif sv is None:
        rows.append(Row("singularity.max_abs_theta", None, hi, None, False, "summary has null"))
        held["singularity"] = hi < math.pi / 2
    else:
        ok = lo - TOL_NUM <= sv <= hi + TOL_INTERP
        basis = "substeps" if abs(sv - hi) <= abs(sv - lo) else "ticks"
        ref = hi if basis == "substeps" else lo
        note = f"vs {basis}" + (f"; substeps-ticks {hi - lo:.1e}" if hi - lo > 0 else "")
        rows.append(Row("singularity.max_abs_theta", sv, ref, sv - ref, ok, note))
        held["singularity"] = ref < math.pi / 2
    rows.append(Row("singularity.held", got.get("held"), held["singularity"], None,
                    got.get("held") is held["singularity"]))
    # formation: every edge's final error, the largest, held against the tolerance
    sedges = {}
    for e in s.get("edges") or []:
        sedges[frozenset((int(e["i"]), int(e["j"])))] = _f(e.get("final_error"))
    for (i, j), err in rc.edge_errors.items():
        sv = sedges.pop(frozenset((i, j)), "missing")
        if sv is None and math.isnan(err):
            rows.append(Row(f"edge {i}-{j}.final_error", None, err, None, True,
                            "non-finite final state"))
            continue
        if sv == "missing" or sv is None:
            rows.append(Row(f"edge {i}-{j}.final_error", None, err, None, False, "not in summary"))
            continue
        d = sv - err
        rows.append(Row(f"edge {i}-{j}.final_error", sv, err, d,
                        abs(d) <= TOL_ERR + 1e-9 * abs(err)))
    for k in sedges:
        rows.append(Row(f"edge {'-'.join(map(str, sorted(k)))}.final_error", sedges[k], None,
                        None, False, "edge not in the scenario"))
    got = specs.get("formation") or {}
    mx = float(np.max(list(rc.edge_errors.values()))) if rc.edge_errors else 0.0
    sv = _f(got.get("max_final_error"))
    if math.isnan(mx):
        rows.append(Row("formation.max_final_error", sv, mx, None, sv is None,
                        "non-finite final state: expected null"))
    else:
        d = None if sv is None else sv - mx
        rows.append(Row("formation.max_final_error", sv, mx, d,
                        d is not None and abs(d) <= TOL_ERR + 1e-9 * mx))
    held["formation"] = bool(mx < sc.tolerance)
    rows.append(Row("formation.held", got.get("held"), held["formation"], None,
                    got.get("held") is held["formation"], f"tolerance {sc.tolerance:g}"))
    # gamma_i at the final time: compared as sqrt(gamma), an edge-error-like quantity
    sag = {int(a["id"]): _f(a.get("final_gamma")) for a in s.get("agents") or []}
    for i, g in rc.gamma.items():
        sv = sag.get(i)
        if sv is None and math.isnan(g):
            rows.append(Row(f"agent {i}.final_gamma", None, g, None, True,
                            "non-finite final state"))
            continue
        if sv is None:
            rows.append(Row(f"agent {i}.final_gamma", None, g, None, False, "not in summary"))
            continue
        deg = sum(1 for e in sc.edges if i in (e.i, e.j))
        tol = math.sqrt(6 * max(deg, 1)) * TOL_ERR
        ok = abs(math.sqrt(max(sv, 0.0)) - math.sqrt(g)) <= tol + 1e-9 * math.sqrt(g) and sv >= 0
        rows.append(Row(f"agent {i}.final_gamma", sv, g, sv - g, ok, "as sqrt"))
    # all six
    allh = all(held[k] for k in SPECS)
    rows.append(Row("all_specs_held", s.get("all_specs_held"), allh, None,
                    s.get("all_specs_held") is allh))
    # the first violation of each spec: listed for exactly the specs not held
    viol = {v.get("spec"): v for v in s.get("violations") or []}
    for spec in MIN_SPECS + ("singularity",):
        if spec in rc.first_violation or spec in viol:
            tc = rc.first_violation.get(spec)
            ts = _f((viol.get(spec) or {}).get("t"))
            ok = tc is not None and ts is not None and abs(ts - tc) <= sc.control_period + 1e-9
            rows.append(Row(f"{spec}.first_violation_t", ts, tc,
                            None if ok is False or ts is None or tc is None else ts - tc, ok))
    # the run's own per-tick columns (the same instants as ours)
    for name, d in rc.csv_columns.items():
        rows.append(Row(f"csv {name}", None, None, d, d <= (1e-9 if "relative" in name else TOL_NUM),
                        "largest difference per row"))
    return rows


# ---------------------------------------------------------------------------------------------
# A run folder


@dataclass
class Result:
    out: str
    rows: list
    bridged: int
    gaps: int
    unreproduced: int

    @property
    def ok(self):
        return all(r.ok for r in self.rows)


def check_run(out: str) -> Result:
    for f in ("summary.json", "trajectory.csv", "scenario.yaml"):
        if not os.path.isfile(os.path.join(out, f)):
            raise BadRun(f"{out}: no {f}")
    sc = load_scenario(os.path.join(out, "scenario.yaml"))
    tr = load_trajectory(os.path.join(out, "trajectory.csv"), [a.id for a in sc.agents])
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    with np.errstate(all="ignore"):  # a diverged run's states overflow; NaN is handled
        rc = recompute(sc, tr)
    return Result(out, compare(sc, rc, s), rc.bridged, rc.gaps, rc.unreproduced)


def fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "held" if v else "NOT held"
    if isinstance(v, float):
        return f"{v:.9g}"
    return str(v)


def print_result(res: Result, file=sys.stdout) -> None:
    print(f"== {res.out}  ({res.bridged} periods reconstructed between rows"
          + (f", {res.gaps} gaps" if res.gaps else "")
          + (f", rotation not reproduced on {res.unreproduced} agent-periods (pitch by Hermite "
             "there)" if res.unreproduced else "") + ")", file=file)
    print(f"  {'quantity':36} {'summary.json':>20} {'checker':>20} {'difference':>10}  verdict",
          file=file)
    for r in res.rows:
        d = "-" if r.diff is None else f"{r.diff:+.1e}"
        print(f"  {r.spec:36} {fmt(r.summary):>20} {fmt(r.checker):>20} {d:>10}  "
              f"{'agree' if r.ok else 'DISAGREE'}{'  (' + r.note + ')' if r.note else ''}",
              file=file)


# ---------------------------------------------------------------------------------------------
# The registry the tests write (FORMATION_CHECK_RUNS; tests/src/lib.rs, tests/python/conftest.py)


def is_run_attempt(d: str) -> bool:
    """A folder a run wrote into (with or without summary.json)."""
    return any(os.path.exists(os.path.join(d, f))
               for f in ("summary.json", "trajectory.csv", "summary.txt", "logs"))


def from_registry(path: str):
    """(run folders to check, run folders without summary.json, registered scratch folders with
    no run in them) from a registry file: lines `run<TAB>DIR` (a run's out folder: without
    summary.json it is a skipped run, e.g. one a test made fail on purpose, even if the run wrote
    nothing) or `dir<TAB>DIR` (a test's scratch folder: every folder below it that a run wrote
    into counts)."""
    with open(path) as f:
        entries = [ln.rstrip("\n").split("\t", 1) for ln in f if ln.strip()]
    entries = [(e[0], e[1]) if len(e) == 2 else ("run", e[0]) for e in entries]
    found = []  # (folder, explicitly a run)
    empty = []
    for kind, d in entries:
        if kind == "run":
            found.append(d)
    for kind, d in entries:
        if kind != "dir":
            continue
        inside = []
        if os.path.isdir(d):
            for root, dirs, _files in os.walk(d):
                dirs.sort()
                if is_run_attempt(root):
                    inside.append(root)
        found += inside
        if not inside:
            empty.append(d)
    runs, skipped, seen = [], [], set()
    for r in found:
        rp = os.path.realpath(r)
        if rp in seen:
            continue
        seen.add(rp)
        (runs if os.path.isfile(os.path.join(r, "summary.json")) else skipped).append(r)
    # a scratch folder that holds a registered run is not empty
    empty = [d for d in dict.fromkeys(empty)
             if not any(s == os.path.realpath(d) or s.startswith(os.path.realpath(d) + os.sep)
                        for s in seen)]
    return runs, skipped, empty


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="*", help="run folders")
    ap.add_argument("--registry", help="a runs.txt written by the tests (FORMATION_CHECK_RUNS)")
    ap.add_argument("--quiet", action="store_true", help="print only disagreements and totals")
    a = ap.parse_args(argv)
    runs, skipped, empty = list(a.out), [], []
    if a.registry:
        if not os.path.isfile(a.registry):
            print(f"check_run: {a.registry}: no registry (did FORMATION_CHECK_RUNS reach the "
                  "tests?)", file=sys.stderr)
            return 2
        r, skipped, empty = from_registry(a.registry)
        runs += r
    if not runs and not a.registry:
        ap.error("no run folder given")
    bad, worst, failures = 0, {}, []
    for out in runs:
        try:
            res = check_run(out)
        except (BadRun, OSError, ValueError, KeyError, yaml.YAMLError) as e:
            print(f"check_run: cannot check {out}: {e}", file=sys.stderr)
            bad += 1
            continue
        if not a.quiet or not res.ok:
            print_result(res)
        for r in res.rows:
            if r.diff is not None and not r.spec.startswith("csv"):
                key = r.spec.split(".", 1)[-1] if r.spec.startswith(("edge", "agent ")) else r.spec
                worst[key] = max(worst.get(key, 0.0), abs(r.diff))
            if not r.ok:
                failures.append(f"DISAGREE {out}: {r.spec}: summary.json {fmt(r.summary)}, "
                                f"checker {fmt(r.checker)}" + (f" ({r.note})" if r.note else ""))
    print(f"\ncheck_run: {len(runs) - bad} run(s) checked, {len(skipped)} skipped (no "
          f"summary.json: a run that failed, maybe on purpose), {bad} unreadable"
          + (f", {len(empty)} registered folder(s) without a run" if empty else ""))
    for d in skipped:
        print(f"  skipped (no summary.json): {d}")
    if worst:
        print("largest |summary.json - checker| per quantity:")
        for k in sorted(worst):
            print(f"  {k:36} {worst[k]:.1e}")
    for f in failures:
        print(f, file=sys.stderr)
    if failures:
        print(f"check_run: {len(failures)} disagreement(s)", file=sys.stderr)
        return 1
    if a.registry and len(runs) - bad == 0:
        # Registration broken (the variable did not reach the tests, the folders moved):
        # a check of nothing must not pass.
        print(f"check_run: {a.registry}: no run was checked", file=sys.stderr)
        return 1
    return 2 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
