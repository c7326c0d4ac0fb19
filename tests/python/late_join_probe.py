"""A ROS 2 user who opens a console on a running formation run: `/rosout` from the start, and
subscribers that join the control-loop topics five seconds into the run.

Run by tests/python/test_late_join.py inside a private network namespace. It starts a realtime
`formation launch config/paper.yaml`, and

* from 1.5 s after the launch (after the start-up bursts of endpoint announcements; see
  docs/ros2.md, "Known issue"), an rclpy subscriber of `/rosout` with rcl's rosout QoS
  (reliable, transient-local, keep-last 1000) records every `rcl_interfaces/msg/Log`;
* an rclpy subscriber of `/clock` follows the simulated time;
* once `/clock` passes `--join-at` seconds, it joins the latched control topics the way
  `ros2 topic echo` does when every publisher offers transient-local (reliable,
  transient-local): `/agent_2/wrench` with rclpy, and `/agent_2/gradient_terms`,
  `/agent_2/status`, `/world/status`, `/world/states` and (volatile, as its writer)
  `/agent_2/state` (no Python package) with Cyclone DDS, from IDL built from msgs/msg/*.msg.
  For each it records the first sample and the simulated time when it arrived.

It writes one JSON file; the assertions are in test_late_join.py.

usage: late_join_probe.py --repo ROOT --scenario FILE --out DIR --result FILE.json
"""

import argparse
import json
import os
import subprocess
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import Log
from rosgraph_msgs.msg import Clock

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

from interop_probe import ns, struct_from_msg


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repo", required=True)
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--result", required=True)
    ap.add_argument("--join-at", type=float, default=5.0)
    ap.add_argument("--timeout", type=float, default=120.0)
    a = ap.parse_args()
    formation = os.path.join(a.repo, "target", "release", "formation")
    scenario = a.scenario
    err = open(a.out + ".launcher.log", "w")
    launcher = subprocess.Popen(
        [formation, "launch", scenario, "--out", a.out, "--clock", "realtime", "--quiet",
         "--param", "world:start_delay:=3.0"],
        stdout=err, stderr=subprocess.STDOUT)
    time.sleep(1.5)
    rclpy.init()
    node = Node("late_join_probe")
    rosout_qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL,
                            history=HistoryPolicy.KEEP_LAST, depth=1000)
    latched = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST, depth=100)
    logs, clock, first = [], [0], {}

    def on_log(m):
        logs.append({"stamp": ns(m.stamp), "level": m.level, "name": m.name, "msg": m.msg,
                     "file": m.file, "function": m.function, "line": m.line})

    def on_clock(m):
        clock[0] = ns(m.clock)

    node.create_subscription(Log, "/rosout", on_log, rosout_qos)
    node.create_subscription(Clock, "/clock", on_clock, 10)
    joined = None
    dp = DomainParticipant(0)
    msg_dir = os.path.join(a.repo, "msgs", "msg")
    readers = {}
    t0 = time.monotonic()
    while launcher.poll() is None and time.monotonic() - t0 < a.timeout:
        rclpy.spin_once(node, timeout_sec=0.005)
        if joined is None and clock[0] >= a.join_at * 1e9:
            joined = clock[0]

            def on_wrench(m, key="/agent_2/wrench"):
                if key not in first:
                    first[key] = {"stamp": ns(m.header.stamp), "arrived": clock[0]}

            node.create_subscription(WrenchStamped, "/agent_2/wrench", on_wrench, latched)
            durable = Policy.Durability.TransientLocal
            for topic, ty, durability in (
                    ("/agent_2/gradient_terms", "GradientTerms", durable),
                    ("/agent_2/status", "NodeStatus", durable),
                    ("/world/status", "NodeStatus", durable),
                    ("/world/states", "AgentStates", durable),
                    # volatile, as its writer (the world sends it only while it is read)
                    ("/agent_2/state", "AgentState", Policy.Durability.Volatile)):
                cq = Qos(Policy.Reliability.Reliable(1_000_000_000), Policy.History.KeepLast(100),
                         durability)
                cls = struct_from_msg("formation_msgs", ty, msg_dir)
                readers[topic] = DataReader(dp, Topic(dp, "rt" + topic, cls), qos=cq)
        for topic, r in readers.items():
            for s in r.take(N=100):
                if topic in first or not hasattr(s, "header"):
                    continue
                f = {"stamp": ns(s.header.stamp), "arrived": clock[0]}
                if hasattr(s, "state"):
                    f["state"] = s.state
                first[topic] = f
    if launcher.poll() is None:
        launcher.kill()
    launcher.wait()
    node.destroy_node()
    rclpy.shutdown()
    with open(a.result, "w") as f:
        json.dump({"launcher_exit": launcher.returncode, "joined_at": joined, "first": first,
                   "logs": logs}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
