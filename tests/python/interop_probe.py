"""A real ROS 2 Jazzy node (rclpy 7.1.6 on Fast DDS 2.14) and a second, independent DDS
(Eclipse Cyclone DDS, Python binding) beside a distributed formation run.

Run by tests/python/test_interop.py inside a private network namespace (loopback with
multicast): it creates its subscriptions, starts `formation launch SCENARIO --out DIR`, and
while the run goes on records

* the ROS graph as rclpy sees it (nodes, topics with their types, services, who publishes what),
* every `/agent_<i>/odom`, `/agent_<i>/wrench`, `/clock`, `/world/markers` and `/diagnostics`
  message an rclpy subscriber with rclpy's default QoS (reliable, volatile, keep-last 10)
  receives, with its arrival time,
* `/tf` and `/agent_1/state`, which have no Python message package in the venv, through Cyclone
  DDS: `/tf` with a hand-written IDL of `tf2_msgs/msg/TFMessage`, `/agent_1/state` with an IDL
  generated at run time from `msgs/msg/AgentState.msg` (so the interface package's layout is
  checked against what the Rust node puts on the wire),
* (realtime) what rclpy's parameter client gets from every node: list, get, describe, types,
  and set (one refused change per kind, one accepted change of a runtime-safe parameter),
* rclpy's own sim-time clock (the probe runs with use_sim_time = true, so it follows `/clock`).

It writes everything to one JSON file; the tests compare it with the run's trajectory.csv.
It only observes: the assertions are in test_interop.py.

usage: interop_probe.py --repo ROOT --mode lockstep|realtime --out DIR --result FILE.json
"""

import argparse
import json
import os
import re
import subprocess
import sys
import time
import types
from dataclasses import dataclass

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile

from builtin_interfaces.msg import Time as RosTime  # noqa: F401  (imported for the type support)
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as idl
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

AGENTS = [1, 2, 3, 4]  # config/paper.yaml
NODES = ["/world"] + [f"/agent_{i}" for i in AGENTS]


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


# ---------------------------------------------------------------- Cyclone DDS types


def idl_struct(name, typename, fields):
    """A Cyclone IDL struct class built at run time (field order = wire order)."""
    cls = types.new_class(
        name, (IdlStruct,), {"typename": typename},
        lambda body: body.update({"__annotations__": dict(fields)}),
    )
    return dataclass(cls)


Time = idl_struct("Time", "builtin_interfaces::msg::dds_::Time_",
                  [("sec", idl.int32), ("nanosec", idl.uint32)])
Header = idl_struct("Header", "std_msgs::msg::dds_::Header_",
                    [("stamp", Time), ("frame_id", str)])
Vector3 = idl_struct("Vector3", "geometry_msgs::msg::dds_::Vector3_",
                     [("x", idl.float64), ("y", idl.float64), ("z", idl.float64)])
Quaternion = idl_struct("Quaternion", "geometry_msgs::msg::dds_::Quaternion_",
                        [("x", idl.float64), ("y", idl.float64), ("z", idl.float64),
                         ("w", idl.float64)])
# tf2_msgs/msg/TFMessage by hand (Jazzy: geometry_msgs/TransformStamped[] transforms).
Transform = idl_struct("Transform", "geometry_msgs::msg::dds_::Transform_",
                       [("translation", Vector3), ("rotation", Quaternion)])
TransformStamped = idl_struct("TransformStamped", "geometry_msgs::msg::dds_::TransformStamped_",
                              [("header", Header), ("child_frame_id", str),
                               ("transform", Transform)])
TFMessage = idl_struct("TFMessage", "tf2_msgs::msg::dds_::TFMessage_",
                       [("transforms", idl.sequence[TransformStamped])])

PRIMITIVES = {
    "bool": bool, "byte": idl.uint8, "char": idl.uint8, "int8": idl.int8, "uint8": idl.uint8,
    "int16": idl.int16, "uint16": idl.uint16, "int32": idl.int32, "uint32": idl.uint32,
    "int64": idl.int64, "uint64": idl.uint64, "float32": idl.float32, "float64": idl.float64,
    "string": str,
}
KNOWN = {"std_msgs/Header": Header, "Header": Header, "builtin_interfaces/Time": Time}


def struct_from_msg(package, name, msg_dir):
    """The IDL struct of `msg_dir/<name>.msg` (constants and comments skipped)."""
    fields = []
    with open(os.path.join(msg_dir, f"{name}.msg")) as f:
        for raw in f:
            line = raw.split("#", 1)[0].strip()
            if not line:
                continue
            ty, rest = line.split(None, 1)
            if "=" in rest:
                continue  # constant
            field = rest.split()[0]
            m = re.fullmatch(r"([\w/]+)(\[(\d*)\])?", ty)
            base, is_array, size = m.group(1), m.group(2), m.group(3)
            if base in PRIMITIVES:
                t = PRIMITIVES[base]
            elif base in KNOWN:
                t = KNOWN[base]
            else:  # a message of the same package
                t = struct_from_msg(package, base.split("/")[-1], msg_dir)
            if is_array and size:
                t = idl.array[t, int(size)]
            elif is_array:
                t = idl.sequence[t]
            fields.append((field, t))
    cls = idl_struct(name, f"{package}::msg::dds_::{name}_", fields)
    KNOWN[f"{package}/{name}"] = cls
    return cls


# ---------------------------------------------------------------- rclpy side


class Probe(Node):
    def __init__(self):
        super().__init__(
            "interop_probe",
            parameter_overrides=[Parameter("use_sim_time", Parameter.Type.BOOL, True)],
        )
        qos = QoSProfile(depth=10)  # rclpy's default: reliable, volatile, keep-last 10
        self.t0 = time.monotonic()
        self.odom = {i: [] for i in AGENTS}
        self.wrench = {i: [] for i in AGENTS}
        self.clock = []
        self.markers = []
        self.diagnostics = []
        self.subs = []
        for i in AGENTS:
            self.subs.append(self.create_subscription(
                Odometry, f"/agent_{i}/odom", lambda m, i=i: self.on_odom(i, m), qos))
            self.subs.append(self.create_subscription(
                WrenchStamped, f"/agent_{i}/wrench", lambda m, i=i: self.on_wrench(i, m), qos))
        self.subs.append(self.create_subscription(Clock, "/clock", self.on_clock, qos))
        self.subs.append(self.create_subscription(
            MarkerArray, "/world/markers", self.on_markers, qos))
        self.subs.append(self.create_subscription(
            DiagnosticArray, "/diagnostics", self.on_diagnostics, qos))

    def now(self):
        return time.monotonic() - self.t0

    def on_odom(self, i, m):
        p, q = m.pose.pose.position, m.pose.pose.orientation
        lin, ang = m.twist.twist.linear, m.twist.twist.angular
        self.odom[i].append([ns(m.header.stamp), self.now(), m.header.frame_id, m.child_frame_id,
                             p.x, p.y, p.z, q.x, q.y, q.z, q.w,
                             lin.x, lin.y, lin.z, ang.x, ang.y, ang.z])

    def on_wrench(self, i, m):
        f, t = m.wrench.force, m.wrench.torque
        self.wrench[i].append([ns(m.header.stamp), self.now(), m.header.frame_id,
                               f.x, f.y, f.z, t.x, t.y, t.z])

    def on_clock(self, m):
        self.clock.append([ns(m.clock), self.now()])

    def on_markers(self, m):
        out = []
        for mk in m.markers:
            p, q = mk.pose.position, mk.pose.orientation
            out.append({
                "ns": mk.ns, "id": mk.id, "type": mk.type, "action": mk.action,
                "frame": mk.header.frame_id, "stamp": ns(mk.header.stamp),
                "p": [p.x, p.y, p.z], "q": [q.x, q.y, q.z, q.w],
                "scale": [mk.scale.x, mk.scale.y, mk.scale.z],
                "color": [mk.color.r, mk.color.g, mk.color.b, mk.color.a],
                "points": [[pt.x, pt.y, pt.z] for pt in mk.points],
                "colors": [[c.r, c.g, c.b, c.a] for c in mk.colors],
                "text": mk.text,
            })
        stamp = out[0]["stamp"] if out else None
        self.markers.append([stamp, self.now(), out])

    def on_diagnostics(self, m):
        st = [{"name": s.name, "level": int.from_bytes(s.level, "little")
               if isinstance(s.level, bytes) else int(s.level),
               "message": s.message, "hardware_id": s.hardware_id,
               "values": {kv.key: kv.value for kv in s.values}} for s in m.status]
        self.diagnostics.append([ns(m.header.stamp), self.now(), st])

    def graph(self):
        nodes = sorted(("/" + n) if ns_ == "/" else f"{ns_}/{n}"
                       for n, ns_ in self.get_node_names_and_namespaces())
        by_node = {}
        for n in NODES:
            base = n.rsplit("/", 1)[1]
            try:
                by_node[n] = {
                    "publishers": sorted(
                        [t, ty] for t, ty in self.get_publisher_names_and_types_by_node(base, "/")),
                    "subscribers": sorted(
                        [t, ty] for t, ty in self.get_subscriber_names_and_types_by_node(base, "/")),
                    "services": sorted(
                        [t, ty] for t, ty in self.get_service_names_and_types_by_node(base, "/")),
                }
            except Exception as e:  # node not (yet) in the graph
                by_node[n] = {"error": str(e)}
        return {
            "nodes": nodes,
            "topics": sorted([t, ty] for t, ty in self.get_topic_names_and_types()),
            "services": sorted([t, ty] for t, ty in self.get_service_names_and_types()),
            "by_node": by_node,
        }


def by_node_complete(n, info):
    """Whether rclpy's per-node view of node `n` shows every endpoint it has."""
    pubs = {t for t, _ in info.get("publishers", [])}
    subs = {t for t, _ in info.get("subscribers", [])}
    if len(info.get("services", [])) < 6:
        return False
    if n == "/world":
        return ({f"/agent_{i}/{x}" for i in AGENTS for x in ("state", "odom")}
                | {"/clock", "/tf", "/world/markers", "/diagnostics", "/world/status",
                   "/world/states"}) <= pubs \
            and {f"/agent_{i}/{x}" for i in AGENTS for x in ("wrench", "status")} <= subs
    i = n.rsplit("_", 1)[1]
    return {f"/agent_{i}/{x}" for x in ("wrench", "gradient_terms", "status")} <= pubs \
        and "/world/states" in subs


def wait(node, fut, timeout=10.0):
    rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout)
    if not fut.done():
        raise TimeoutError("no answer")
    return fut.result()


def value_of(v):
    """An rcl_interfaces/ParameterValue as (type, python value)."""
    t = v.type
    field = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
             5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
             8: "double_array_value", 9: "string_array_value"}.get(t)
    if field is None:
        return [t, None]
    x = getattr(v, field)
    if not isinstance(x, (bool, int, float, str)):
        x = list(x)
        x = [int(b) if isinstance(b, bytes) else b for b in x]
    return [t, x]


def parameters(node, log):
    """What rclpy's parameter client gets from every node."""
    out = {}
    for n in NODES:
        c = AsyncParameterClient(node, n)
        r = {}
        t0 = time.monotonic()
        r["services_ready"] = c.wait_for_services(timeout_sec=15.0)
        r["wait_s"] = time.monotonic() - t0
        if not r["services_ready"]:
            out[n] = r
            continue
        res = wait(node, c.list_parameters()).result
        names = list(res.names)
        r["list"] = {"names": names, "prefixes": list(res.prefixes)}
        vals = wait(node, c.get_parameters(names)).values
        r["get"] = {k: value_of(v) for k, v in zip(names, vals)}
        r["get_unknown"] = [value_of(v) for v in wait(node, c.get_parameters(["no_such"])).values]
        r["types"] = dict(zip(names, [int(t) for t in wait(node, c.get_parameter_types(names)).types]))
        r["describe"] = {
            d.name: {"type": d.type, "description": d.description,
                     "additional_constraints": d.additional_constraints,
                     "read_only": d.read_only,
                     "floating_point_range": [[x.from_value, x.to_value]
                                              for x in d.floating_point_range]}
            for d in wait(node, c.describe_parameters(names)).descriptors
        }
        out[n] = r
        log(f"parameters of {n}: {len(names)} in {r['wait_s']:.2f} s")
    # Changes: refused (scenario, start-up, type, unknown) and accepted (runtime-safe).
    c2 = AsyncParameterClient(node, "/agent_2")
    refused = wait(node, c2.set_parameters([
        Parameter("k", Parameter.Type.DOUBLE, 61.0),
        Parameter("tick_timeout", Parameter.Type.DOUBLE, 3.0),
        Parameter("use_sim_time", Parameter.Type.BOOL, False),
        Parameter("no_such", Parameter.Type.BOOL, True),
    ])).results
    out["set_agent_2"] = [[r.successful, r.reason] for r in refused]
    out["get_agent_2_after"] = value_of(wait(node, c2.get_parameters(["k"])).values[0])
    cw = AsyncParameterClient(node, "/world")
    bad = wait(node, cw.set_parameters([Parameter("markers_rate", Parameter.Type.DOUBLE, -1.0),
                                        Parameter("markers_rate", Parameter.Type.STRING, "x")]))
    out["set_world_bad"] = [[r.successful, r.reason] for r in bad.results]
    t_set = node.now()
    ok = wait(node, cw.set_parameters([Parameter("markers_rate", Parameter.Type.DOUBLE, 5.0)]))
    out["set_world_markers_rate"] = [[r.successful, r.reason] for r in ok.results]
    out["set_world_at"] = t_set
    out["set_world_done_at"] = node.now()
    out["get_world_after"] = value_of(wait(node, cw.get_parameters(["markers_rate"])).values[0])
    atomic = wait(node, cw.set_parameters_atomically([
        Parameter("diagnostics_rate", Parameter.Type.DOUBLE, 2.0),
        Parameter("physics_step", Parameter.Type.DOUBLE, 0.002)])).result
    out["set_world_atomically"] = [atomic.successful, atomic.reason]
    out["get_world_diagnostics_rate"] = value_of(
        wait(node, cw.get_parameters(["diagnostics_rate"])).values[0])
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repo", required=True)
    ap.add_argument("--mode", choices=["lockstep", "realtime"], required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--result", required=True)
    ap.add_argument("--domain", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=150.0)
    ap.add_argument("--start-delay", type=float, default=6.0)
    ap.add_argument("--join-after", type=float, default=1.5)
    a = ap.parse_args()
    logs = []

    def log(msg):
        logs.append(msg)
        print(f"interop_probe: {msg}", file=sys.stderr, flush=True)

    os.environ["ROS_DOMAIN_ID"] = str(a.domain)
    # The run starts first, and this node joins it `--join-after` seconds later, once the
    # processes' start-up bursts of endpoint announcements are over: Fast DDS running while
    # RustDDS participants announce their endpoints sometimes acknowledges the announcements
    # and never lists them (docs/ros2.md, "Known issue"). Tick 0 waits `--start-delay` after
    # the run's handshake, so this node still sees the whole run.
    formation = os.path.join(a.repo, "target", "release", "formation")
    scenario = os.path.join(a.repo, "config", "paper.yaml")
    err = open(os.path.join(a.out + ".launcher.log"), "w")
    launcher = subprocess.Popen(
        [formation, "launch", scenario, "--out", a.out, "--clock", a.mode,
         "--domain", str(a.domain), "--quiet",
         # tick 0 waits after the handshake, so that this node, joining later, has discovered
         # the run before it starts
         "--param", f"world:start_delay:={a.start_delay}",
         # rclpy, busy with its graph queries when a run starts, drops samples from its
         # keep-last-10 queues: an unthrottled lockstep run (~1300 ticks/s) overwrote the first
         # ticks (and at 400 ticks/s still did, in 2 of 5 CI runs); at the realtime rate it
         # keeps up
         "--param", "world:max_rate:=100"],
        stdout=err, stderr=subprocess.STDOUT)
    time.sleep(a.join_after)
    rclpy.init()
    node = Probe()
    # Cyclone DDS, a second DDS implementation, for the types without a Python package.
    dp = DomainParticipant(a.domain)
    rq = Qos(Policy.Reliability.Reliable(duration(seconds=1)),
             Policy.History.KeepLast(100000), Policy.Durability.Volatile)
    tf_reader = DataReader(dp, Topic(dp, "rt/tf", TFMessage), qos=rq)
    AgentState = struct_from_msg("formation_msgs", "AgentState",
                                 os.path.join(a.repo, "msgs", "msg"))
    state_reader = DataReader(dp, Topic(dp, "rt/agent_1/state", AgentState), qos=rq)
    tf, states = [], []

    def drain_cyclone():
        for s in tf_reader.take(N=100000):
            if not isinstance(s, TFMessage):
                continue  # an invalid sample: the writer went away
            tf.append([node.now(), [[ns(t.header.stamp), t.header.frame_id, t.child_frame_id,
                                     t.transform.translation.x, t.transform.translation.y,
                                     t.transform.translation.z, t.transform.rotation.x,
                                     t.transform.rotation.y, t.transform.rotation.z,
                                     t.transform.rotation.w] for t in s.transforms]])
        for s in state_reader.take(N=100000):
            if not isinstance(s, AgentState):
                continue
            states.append([s.tick, ns(s.header.stamp), s.header.frame_id, s.id, list(s.x),
                           list(s.v)])

    log(f"started {a.mode} run, pid {launcher.pid}")
    result = {"mode": a.mode, "graph": None, "graph_complete_after_s": None, "params": None}
    t_start = time.monotonic()
    graph_done = params_done = False
    last_graph = 0.0
    expected_topics = {f"/agent_{i}/{leaf}" for i in AGENTS
                       for leaf in ("state", "gradient_terms", "incoming_terms", "wrench",
                                    "status", "odom")}
    expected_topics |= {"/world/status", "/world/states", "/clock", "/tf", "/world/markers",
                        "/diagnostics"}
    while launcher.poll() is None:
        if time.monotonic() - t_start > a.timeout:
            launcher.kill()
            log("the run did not finish in time; killed")
            break
        rclpy.spin_once(node, timeout_sec=0.005)
        drain_cyclone()
        running = len(node.clock) > 0
        if a.mode == "realtime" and running and not graph_done \
                and time.monotonic() - last_graph > 0.2:
            # The per-node view (publishers/subscribers/services by node) comes from the nodes'
            # ros_discovery_info samples, which can lag the endpoints by a second or so.
            last_graph = time.monotonic()
            g = node.graph()
            have = {t for t, _ in g["topics"]}
            if (set(NODES) <= set(g["nodes"]) and expected_topics <= have
                    and all(by_node_complete(n, g["by_node"][n]) for n in NODES)) \
                    or time.monotonic() - t_start > 20:
                result["graph"] = g
                result["graph_complete_after_s"] = time.monotonic() - t_start
                graph_done = True
                log(f"graph after {result['graph_complete_after_s']:.2f} s: "
                    f"{len(g['nodes'])} nodes, {len(g['topics'])} topics")
        if a.mode == "realtime" and graph_done and not params_done:
            params_done = True
            try:
                result["params"] = parameters(node, log)
            except Exception as e:  # reported, and the tests fail on it
                result["params"] = {"error": repr(e)}
                log(f"parameter client failed: {e!r}")
    # what is still in flight
    t_end = time.monotonic()
    while time.monotonic() - t_end < 0.5:
        rclpy.spin_once(node, timeout_sec=0.01)
        drain_cyclone()
    if a.mode == "lockstep":
        result["graph"] = None
    result.update({
        "launcher_exit": launcher.returncode,
        "odom": node.odom, "wrench": node.wrench, "clock": node.clock,
        "markers": node.markers, "diagnostics": node.diagnostics,
        "tf": tf, "states": states,
        "probe_sim_time_ns": node.get_clock().now().nanoseconds,
        "logs": logs,
    })
    with open(a.result, "w") as f:
        json.dump(result, f)
    log(f"wrote {a.result}: {sum(map(len, node.odom.values()))} odom, "
        f"{sum(map(len, node.wrench.values()))} wrench, {len(node.clock)} clock, "
        f"{len(tf)} tf, {len(node.markers)} markers, {len(node.diagnostics)} diagnostics, "
        f"{len(states)} states")
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
