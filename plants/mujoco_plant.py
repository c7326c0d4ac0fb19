#!/usr/bin/env python3
"""A MuJoCo plant for the formation agents: an rclpy node (`/mujoco_plant`) that integrates the
bodies with MuJoCo (a physics engine this project did not write) and speaks only standard
per-robot topics.

* Builds one free body per agent from a resolved scenario file (`formation check FILE
  --resolved OUT.yaml` writes one; `formation launch --plant mujoco` does it for you): mass,
  principal inertia, radius (a sphere geom), the initial pose; the obstacles are static sphere
  geoms; gravity along -z. Contacts stay on: a collision is a physical event here, and the
  monitor sees the penetration.
* Subscribes to `/agent_<i>/wrench` (geometry_msgs/WrenchStamped, world frame, at the body's
  centre of mass) and applies each agent's newest wrench at every physics step (zero-order hold).
  A wrench with a NaN or infinite number is refused and counted (the last good one stays); one
  above the scenario's `max_force` / `max_torque` is scaled down to the bound and counted. A
  wrench more than `--max-u-age` ticks older than the plant's tick (its agent is late, stuck or
  gone) is replaced by the fail-safe wrench, as world_node does: gravity compensation and
  damping, `-k v + m g e3` (the body brakes and hovers), counted per agent.
* Publishes, at every control tick k (t = k * control_period), `/agent_<i>/odom`
  (nav_msgs/Odometry: frame `world` (ENU, REP 103), child frame `agent_<i>`, twist in the child
  frame as REP 105 defines it), `/agent_<i>/pose` (geometry_msgs/PoseStamped, the same pose
  alone, as a motion-capture system gives it) and `/clock` (rosgraph_msgs/Clock, the simulated
  time).
* Realtime: tick k+1 is published at wall time start + (k+1) * period; after a tick more than
  a period late the schedule starts again from then (no burst of catch-up steps). Until every
  agent has sent a first wrench, tick 0 is published again every period (the agents start on
  it).
* Ends after the run's last tick (t_final), with a summary line on stderr.

Topic names are remappable with `--ros-args -r`. Exit status: 0 done, 2 bad input, 3 failed
(no agent within the start-up timeout), 130 interrupted. docs/plants.md has the details.
"""

import argparse
import math
import signal
import sys
import time
from pathlib import Path

EXIT_OK, EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130


class BadInput(Exception):
    """A scenario or argument that cannot be used; the message says what and where."""


# ---------------------------------------------------------------------------------------------
# Geometry (DESIGN.md: R = Rx(phi) Ry(theta) Rz(psi), quaternion qx(phi) qy(theta) qz(psi))
# ---------------------------------------------------------------------------------------------

def quat_mul(a, b):
    """Hamilton product of two (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


def quat_of_euler(phi, theta, psi):
    """The (w, x, y, z) quaternion of R = Rx(phi) Ry(theta) Rz(psi)."""
    qx = (math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0)
    qy = (math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0)
    qz = (math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2))
    return quat_mul(quat_mul(qx, qy), qz)


# ---------------------------------------------------------------------------------------------
# Scenario (resolved form: every agent carries its own numbers)
# ---------------------------------------------------------------------------------------------

def _number(path, where, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BadInput(f"{path}: {where}: expected a finite number, found {value!r}"
                       f" (give the resolved scenario: formation check FILE --resolved OUT.yaml)")
    return float(value)


def _vector(path, where, value, n):
    if not isinstance(value, list) or len(value) != n:
        raise BadInput(f"{path}: {where}: expected a list of {n} numbers, found {value!r}"
                       f" (give the resolved scenario: formation check FILE --resolved OUT.yaml)")
    return [_number(path, f"{where}[{k}]", v) for k, v in enumerate(value)]


def _get(path, where, table, key):
    if not isinstance(table, dict) or key not in table or table[key] is None:
        raise BadInput(f"{path}: {where}.{key}: missing"
                       f" (give the resolved scenario: formation check FILE --resolved OUT.yaml)")
    return table[key]


def load_scenario(path):
    """What the plant needs from a resolved scenario file, checked."""
    import yaml
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except OSError as e:
        raise BadInput(f"cannot read the scenario {path}: {e.strerror}") from e
    except yaml.YAMLError as e:
        raise BadInput(f"{path}: not YAML: {e}") from e
    if not isinstance(doc, dict):
        raise BadInput(f"{path}: expected a mapping at the top level")
    sim = _get(path, "", doc, "simulation")
    out = {
        "name": str(doc.get("name", Path(path).stem)),
        "t_final": _number(path, "simulation.t_final", _get(path, "simulation", sim, "t_final")),
        "period": _number(path, "simulation.control_period",
                          _get(path, "simulation", sim, "control_period")),
        "physics_step": _number(path, "simulation.physics_step",
                                _get(path, "simulation", sim, "physics_step")),
        "gravity": _number(path, "simulation.gravity", _get(path, "simulation", sim, "gravity")),
        "agents": [],
        "obstacles": [],
    }
    if out["period"] <= 0 or out["physics_step"] <= 0 or out["physics_step"] > out["period"]:
        raise BadInput(f"{path}: simulation: need 0 < physics_step <= control_period, found "
                       f"physics_step {out['physics_step']}, control_period {out['period']}")
    agents = _get(path, "", doc, "agents")
    if not isinstance(agents, list) or not agents:
        raise BadInput(f"{path}: agents: expected a non-empty list")
    for n, a in enumerate(agents):
        w = f"agents[{n}]"
        agent = {
            "id": int(_number(path, f"{w}.id", _get(path, w, a, "id"))),
            "position": _vector(path, f"{w}.position", _get(path, w, a, "position"), 3),
            "orientation": _vector(path, f"{w}.orientation", a.get("orientation", [0, 0, 0]), 3),
            "radius": _number(path, f"{w}.radius", _get(path, w, a, "radius")),
            "mass": _number(path, f"{w}.mass", _get(path, w, a, "mass")),
            "inertia": _vector(path, f"{w}.inertia", _get(path, w, a, "inertia"), 3),
            "max_force": a.get("max_force"),
            "max_torque": a.get("max_torque"),
            "k": _number(path, f"{w}.k", _get(path, w, a, "k")),
        }
        for bound in ("max_force", "max_torque"):
            if agent[bound] is not None:
                agent[bound] = _number(path, f"{w}.{bound}", agent[bound])
        if agent["mass"] <= 0 or agent["radius"] <= 0 or min(agent["inertia"]) <= 0:
            raise BadInput(f"{path}: {w}: mass, radius and inertia must be positive")
        out["agents"].append(agent)
    for n, o in enumerate(doc.get("obstacles") or []):
        w = f"obstacles[{n}]"
        out["obstacles"].append({
            "center": _vector(path, f"{w}.center", _get(path, w, o, "center"), 3),
            "radius": _number(path, f"{w}.radius", _get(path, w, o, "radius")),
        })
    return out


def mjcf(s, integrator):
    """The MJCF model of scenario `s`: one free body per agent (body frame = principal axes at
    the centre of mass), static sphere geoms for the obstacles."""
    f = lambda v: " ".join(repr(float(x)) for x in v)  # noqa: E731 (exact decimal round trip)
    bodies = []
    for a in s["agents"]:
        q = quat_of_euler(*a["orientation"])
        bodies.append(
            f'<body name="agent_{a["id"]}" pos="{f(a["position"])}" quat="{f(q)}">'
            f'<freejoint name="agent_{a["id"]}"/>'
            f'<inertial pos="0 0 0" mass="{a["mass"]!r}" diaginertia="{f(a["inertia"])}"/>'
            f'<geom type="sphere" size="{a["radius"]!r}" mass="0" rgba="0.2 0.5 0.9 1"/>'
            f'</body>')
    obstacles = [
        f'<geom name="obstacle_{n + 1}" type="sphere" pos="{f(o["center"])}" '
        f'size="{o["radius"]!r}" rgba="0.8 0.3 0.2 1"/>'
        for n, o in enumerate(s["obstacles"])
    ]
    return (f'<mujoco model="{s["name"]}">'
            f'<compiler angle="radian" inertiafromgeom="false"/>'
            f'<option timestep="{s["physics_step"]!r}" gravity="0 0 {-s["gravity"]!r}" '
            f'integrator="{integrator}"/>'
            f'<worldbody>{"".join(obstacles)}{"".join(bodies)}</worldbody></mujoco>')


# ---------------------------------------------------------------------------------------------
# The plant
# ---------------------------------------------------------------------------------------------

class Plant:
    """The MuJoCo model and data, and the held wrenches; no ROS in here."""

    def __init__(self, s, integrator):
        import mujoco
        import numpy as np
        self.mj, self.np = mujoco, np
        self.s = s
        self.model = mujoco.MjModel.from_xml_string(mjcf(s, integrator))
        self.data = mujoco.MjData(self.model)
        self.body = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"agent_{a['id']}")
                     for a in s["agents"]]
        joint = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"agent_{a['id']}")
                 for a in s["agents"]]
        self.qpos = [int(self.model.jnt_qposadr[j]) for j in joint]
        self.qvel = [int(self.model.jnt_dofadr[j]) for j in joint]
        self.substeps = max(1, round(s["period"] / s["physics_step"]))
        mujoco.mj_forward(self.model, self.data)
        self.wrench = [np.zeros(6) for _ in s["agents"]]
        # The tick each held wrench was computed for (None: none yet).
        self.wrench_tick = [None] * len(s["agents"])
        self.received = [0] * len(s["agents"])
        self.fail_safe_ticks = [0] * len(s["agents"])
        # (tick, agent index, newest wrench tick or None) when a body goes onto the fail-safe
        # wrench, and (tick, agent index, None) when it comes off it: for the log.
        self.events = []
        self.on_fail_safe = [False] * len(s["agents"])
        self.refused = 0
        self.clipped = 0

    def set_wrench(self, i, u, tick):
        """Agent i's newest wrench [fx fy fz tx ty tz] (world frame), computed for `tick`:
        held from now on."""
        np = self.np
        u = np.asarray(u, dtype=float)
        if not np.all(np.isfinite(u)):
            self.refused += 1
            return
        a = self.s["agents"][i]
        for part, bound in ((slice(0, 3), a["max_force"]), (slice(3, 6), a["max_torque"])):
            norm = float(np.linalg.norm(u[part]))
            if bound is not None and norm > bound:
                u[part] *= bound / norm
                self.clipped += 1
        self.wrench[i] = u
        self.wrench_tick[i] = tick
        self.received[i] += 1

    def fail_safe(self, i):
        """Gravity compensation and damping, `-k v + m g e3` (world frame): brake and hover."""
        np = self.np
        a = self.s["agents"][i]
        qv = self.qvel[i]
        rot = np.zeros(9)
        self.mj.mju_quat2Mat(rot, self.data.qpos[self.qpos[i] + 3:self.qpos[i] + 7])
        v = self.data.qvel[qv:qv + 3]
        omega_world = rot.reshape(3, 3) @ self.data.qvel[qv + 3:qv + 6]
        f = -a["k"] * v + np.array([0.0, 0.0, a["mass"] * self.s["gravity"]])
        return np.concatenate([f, -a["k"] * omega_world])

    def step_period(self, k, max_u_age):
        """One control period from tick k: `substeps` physics steps with the held wrenches
        (the fail-safe wrench for a body whose wrench is more than `max_u_age` ticks old)."""
        for i, b in enumerate(self.body):
            held = self.wrench_tick[i]
            stale = held is None or k - held > max_u_age
            if stale != self.on_fail_safe[i]:
                self.on_fail_safe[i] = stale
                self.events.append((k, i, held if stale else None))
            if stale:
                self.fail_safe_ticks[i] += 1
                self.data.xfrc_applied[b, :] = self.fail_safe(i)
            else:
                self.data.xfrc_applied[b, :] = self.wrench[i]
        for _ in range(self.substeps):
            self.mj.mj_step(self.model, self.data)

    def state(self, i):
        """Body i: position, (w, x, y, z) quaternion, and the twist in the body frame (REP 105)."""
        np = self.np
        qp, qv = self.qpos[i], self.qvel[i]
        p = self.data.qpos[qp:qp + 3].copy()
        q = self.data.qpos[qp + 3:qp + 7].copy()
        q /= np.linalg.norm(q)
        v_world = self.data.qvel[qv:qv + 3]
        omega_body = self.data.qvel[qv + 3:qv + 6].copy()  # a free joint's angular dofs: body frame
        rot = np.zeros(9)
        self.mj.mju_quat2Mat(rot, q)
        v_body = rot.reshape(3, 3).T @ v_world
        return p, q, v_body, omega_body


def parse_args(argv):
    ap = argparse.ArgumentParser(
        prog="mujoco_plant.py",
        description="MuJoCo plant for the formation agents (rclpy node /mujoco_plant): "
                    "wrenches in, odometry and /clock out, on the wall clock.")
    ap.add_argument("--scenario", required=True,
                    help="resolved scenario file (formation check FILE --resolved OUT.yaml)")
    ap.add_argument("--domain", type=int, default=None,
                    help="ROS domain id (default: ROS_DOMAIN_ID, else 0)")
    ap.add_argument("--integrator", default="RK4",
                    choices=["Euler", "RK4", "implicit", "implicitfast"],
                    help="MuJoCo integrator (default RK4, as world_node's order)")
    ap.add_argument("--max-u-age", type=int, default=5,
                    help="ticks a wrench is held before the fail-safe wrench replaces it "
                         "(default 5, as world_node)")
    ap.add_argument("--odom-readers", type=int, default=1,
                    help="wait until every /agent_<i>/odom has this many readers (default 1)")
    ap.add_argument("--pose-readers", type=int, default=0,
                    help="wait until every /agent_<i>/pose has this many readers (default 0)")
    ap.add_argument("--startup-timeout", type=float, default=60.0,
                    help="seconds to wait for the readers and for every agent's first wrench")
    # Testing only: bad odometry on purpose, to show what the agents and the monitor do.
    ap.add_argument("--inject-fault", action="append", default=[], type=parse_fault,
                    help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def parse_fault(text):
    """`KIND:AGENT@TICK[+TICKS]`: nan-pose (a NaN position), stamp-back (the stamp of 10 ticks
    earlier), silent (no odometry of that body for TICKS ticks)."""
    try:
        kind, rest = text.split(":", 1)
        agent, at = rest.split("@", 1)
        tick, _, span = at.partition("+")
        fault = (kind, int(agent), int(tick), int(span or 1))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected KIND:AGENT@TICK[+TICKS]")
    if kind not in ("nan-pose", "stamp-back", "silent"):
        raise argparse.ArgumentTypeError(f"{text!r}: unknown fault {kind!r} "
                                         "(nan-pose, stamp-back, silent)")
    return fault


STOP = []


def _on_signal(sig, _frame):
    STOP.append(sig)


def main(argv=None):
    import rclpy
    argv = sys.argv[1:] if argv is None else argv
    # `--ros-args ...` goes to rclpy (remapping), the rest to argparse.
    ros = []
    if "--ros-args" in argv:
        k = argv.index("--ros-args")
        argv, ros = argv[:k], argv[k:]
    args = parse_args(argv)
    try:
        s = load_scenario(args.scenario)
        plant = Plant(s, args.integrator)
    except BadInput as e:
        print(f"mujoco_plant: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as e:  # MuJoCo refusing the model
        print(f"mujoco_plant: {args.scenario}: MuJoCo cannot build the model: {e}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _on_signal)
    init = {"args": ["mujoco_plant"] + ros}
    if args.domain is not None:
        init["domain_id"] = args.domain
    rclpy.init(**init)
    try:
        return run(plant, s, args)
    finally:
        rclpy.try_shutdown()


def run(plant, s, args):
    import rclpy
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    node = Node("mujoco_plant")
    log = node.get_logger()
    ids = [a["id"] for a in s["agents"]]
    # Rclpy's default profile (reliable, volatile, keep-last 10), as world_node's odometry.
    odom_pubs = [node.create_publisher(Odometry, f"/agent_{i}/odom", 10) for i in ids]
    pose_pubs = [node.create_publisher(PoseStamped, f"/agent_{i}/pose", 10) for i in ids]
    clock_pub = node.create_publisher(Clock, "/clock", 10)
    # Best effort: only the newest wrench counts; matches the agents' reliable writers.
    newest = QoSProfile(depth=16, reliability=ReliabilityPolicy.BEST_EFFORT)
    last_stamp = [-1] * len(ids)

    period_ns = round(s["period"] * 1e9)

    def on_wrench(i):
        def cb(m):
            stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            if stamp < last_stamp[i]:
                return  # an older wrench than the one held (reordered): not applied
            last_stamp[i] = stamp
            f, t = m.wrench.force, m.wrench.torque
            plant.set_wrench(i, [f.x, f.y, f.z, t.x, t.y, t.z], round(stamp / period_ns))
        return cb

    subs = [node.create_subscription(WrenchStamped, f"/agent_{i}/wrench", on_wrench(n), newest)
            for n, i in enumerate(ids)]

    def drain():
        # The executor runs one callback per spin_once, and a spin_once costs about a
        # millisecond: with many agents the later subscriptions starved (measured: 8 agents,
        # agent_8's wrench more than 5 ticks old on 41 ticks). After each wake-up every
        # subscription is emptied here (rclpy's own take, as its executor does).
        for n, sub in enumerate(subs):
            while True:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    break
                sub.callback(got[0])

    def spin_until(deadline):
        # The plant applies a wrench only at a period boundary, so it sleeps to the deadline and
        # takes what came once, there. Waking the executor for every sample instead (a
        # spin_once per wrench, 8 a tick with 8 agents) held every body on the fail-safe
        # wrench for 150-790 of 4000 ticks on a slow 2-core machine (ring8; none since). One
        # spin_once a boundary still serves the node's services and graph events.
        while not STOP:
            left = deadline - time.monotonic()
            if left <= 0:
                break
            time.sleep(min(left, 0.05))
        if STOP:
            return
        rclpy.spin_once(node, timeout_sec=0)
        drain()

    def stamp_of(k):
        ns = round(k * s["period"] * 1e9)
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def fault(kind, agent, k):
        return any(f[0] == kind and f[1] == agent and f[2] <= k < f[2] + f[3]
                   for f in args.inject_fault)

    def publish(k):
        stamp = stamp_of(k)
        clock_pub.publish(Clock(clock=stamp))
        for n, i in enumerate(ids):
            if fault("silent", i, k):
                continue
            p, q, v, w = plant.state(n)
            if fault("nan-pose", i, k):
                p = p.copy()
                p[0] = math.nan
            m = Odometry()
            m.header.stamp = stamp_of(k - 10) if fault("stamp-back", i, k) else stamp
            m.header.frame_id = "world"
            m.child_frame_id = f"agent_{i}"
            pose = m.pose.pose
            pose.position.x, pose.position.y, pose.position.z = (float(x) for x in p)
            pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z = (
                float(x) for x in q)
            tw = m.twist.twist
            tw.linear.x, tw.linear.y, tw.linear.z = (float(x) for x in v)
            tw.angular.x, tw.angular.y, tw.angular.z = (float(x) for x in w)
            odom_pubs[n].publish(m)
            pose_pubs[n].publish(PoseStamped(header=m.header, pose=pose))

    ticks = round(s["t_final"] / s["period"])
    t_start = time.monotonic()
    # Start-up: the readers of every odometry and pose topic, then every agent's first wrench.
    wanted = [(f"/agent_{i}/{leaf}", n) for i in ids
              for leaf, n in (("odom", args.odom_readers), ("pose", args.pose_readers))]
    while not STOP:
        lacking = [f"{topic} ({node.count_subscribers(topic)} of {n} readers)"
                   for topic, n in wanted if node.count_subscribers(topic) < n]
        if not lacking:
            break
        if time.monotonic() - t_start > args.startup_timeout:
            log.error(f"start-up timed out after {args.startup_timeout:.0f} s: " + "; ".join(lacking))
            return EXIT_FAILED
        spin_until(time.monotonic() + 0.1)
    log.info(f"scenario {s['name']!r}: {len(ids)} bodies, {ticks} ticks of {s['period']} s, "
             f"{plant.substeps} MuJoCo steps of {s['physics_step']} s ({args.integrator}) each")
    period = s["period"]
    while not STOP and not all(plant.received):
        publish(0)
        if time.monotonic() - t_start > args.startup_timeout:
            silent = [f"/agent_{i}/wrench" for n, i in enumerate(ids) if not plant.received[n]]
            log.error(f"no wrench within {args.startup_timeout:.0f} s on: " + ", ".join(silent))
            return EXIT_FAILED
        spin_until(time.monotonic() + period)
    # The run, on the wall clock.
    t0 = time.monotonic()
    late, worst = 0, 0.0
    for k in range(1, ticks + 1):
        if STOP:
            break
        spin_until(t0 + k * period)
        behind = time.monotonic() - (t0 + k * period)
        if behind > period:
            # Late by more than a period (this process was not scheduled): step once and
            # start the schedule again from now. Catching up instead, several periods back to
            # back, left the agents no time to answer: every body went onto the fail-safe
            # wrench for ~22 ticks (measured, ring8 on the 2-core machine). Simulated time then
            # runs that much behind the wall clock.
            late += 1
            worst = max(worst, behind)
            t0 += behind
        plant.step_period(k - 1, args.max_u_age)
        publish(k)
        for tick, n, held in plant.events:
            if held is None and tick > 0 and plant.fail_safe_ticks[n]:
                log.info(f"tick {tick}: agent_{ids[n]}'s wrench is back")
            elif held is not None or tick > 0:
                log.warning(f"tick {tick}: agent_{ids[n]}: no wrench younger than "
                            f"{args.max_u_age} ticks (newest: tick {held}): fail-safe wrench")
        plant.events.clear()
    wall = time.monotonic() - t0
    fail_safe = ", ".join(f"agent_{i} {c}" for i, c in zip(ids, plant.fail_safe_ticks) if c)
    summary = (f"{k if STOP else ticks} of {ticks} ticks in {wall:.2f} s; wrenches applied "
               f"{sum(plant.received)}, refused (not finite) {plant.refused}, scaled to the "
               f"actuator bound {plant.clipped}; fail-safe wrench (no wrench younger than "
               f"{args.max_u_age} ticks) on {fail_safe or 'no'} ticks; {late} ticks more than "
               f"a period late (worst {worst * 1e3:.1f} ms)")
    if fail_safe:
        log.warning(f"bodies held on the fail-safe wrench: {fail_safe} ticks")
    if STOP:
        log.info(f"stopped by signal {STOP[0]} after {summary}")
        return EXIT_INTERRUPTED
    log.info(f"done: {summary}")
    # A moment for the last samples to reach the readers before the participant goes.
    spin_until(time.monotonic() + 0.3)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
