"""`--record FILE.mcap` read back with independent readers.

`formation simulate` and `formation launch` (the real processes over DDS, in a private
network namespace) record the paper scenario. The files are read with the Python `mcap` reader
and the `mcap-ros2-support` decoder (which builds its CDR decoder from the `ros2msg` schema text
in the file), and the standard types are also decoded with ROS 2 Jazzy's own type support
(`rclpy.serialization`). Checked: the ros2 profile, schemas and channels, message counts per
topic (statistics record and actual), log/publish times = stamps, and every decoded value
against `trajectory.csv` (positions, angles, velocities, wrenches: exact floats; the force part
of u rebuilt from the recorded gradient terms: exact; torques and odometry: to rounding).
The distributed recording must hold, topic by topic, the same bytes as the in-process one.
"""

import csv
import math
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / "target" / "release" / "formation"
SCENARIO = ROOT / "config" / "paper.yaml"
NETNS_RUN = ROOT / "launch_scripts" / "netns_run.sh"

CDR_LE = b"\x00\x01\x00\x00"
PERIOD_NS = 10_000_000  # control_period of paper.yaml (0.01 s)

PER_AGENT_TYPES = {
    "state": "formation_msgs/msg/AgentState",
    "odom": "nav_msgs/msg/Odometry",
    "wrench": "geometry_msgs/msg/WrenchStamped",
    "gradient_terms": "formation_msgs/msg/GradientTerms",
}
STATUS_TYPE = "formation_msgs/msg/NodeStatus"
# What the world publishes for tools besides odometry and /clock, at rates of its own (ROS
# parameters): recorded when the world records them, checked when present.
TOOL_TYPES = {
    "/tf": "tf2_msgs/msg/TFMessage",
    "/world/markers": "visualization_msgs/msg/MarkerArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


# --------------------------------------------------------------------------------------------
# reading


class Recording:
    """Everything in one MCAP file, decoded."""

    def __init__(self, path: Path):
        self.path = path
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            self.header = reader.get_header()
            self.summary = reader.get_summary()
            self.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            self.attachments = {a.name: a.data for a in reader.iter_attachments()}
            # topic -> [(log_time, publish_time, decoded, raw bytes)] in log-time order
            self.messages = {}
            self.order = []  # log times in file order
            for schema, channel, message, decoded in reader.iter_decoded_messages(
                log_time_order=True
            ):
                self.messages.setdefault(channel.topic, []).append(
                    (message.log_time, message.publish_time, decoded, bytes(message.data))
                )
            for _, _, message in reader.iter_messages(log_time_order=False):
                self.order.append(message.log_time)
        self.channels = {c.topic: c for c in self.summary.channels.values()}
        self.schemas = {s.id: s for s in self.summary.schemas.values()}

    def type_of(self, topic):
        return self.schemas[self.channels[topic].schema_id].name

    def count(self, topic):
        return self.summary.statistics.channel_message_counts[self.channels[topic].id]


def read_trajectory(out: Path):
    with open(out / "trajectory.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    # float() of the shortest round-trip form is exact.
    return [{k: (float(v) if v != "" else None) for k, v in r.items()} for r in rows]


def agent_params(out: Path):
    """id -> (k, mass), and gravity, from the run's scenario.yaml (resolved by the tool)."""
    yaml = pytest.importorskip("yaml")
    s = yaml.safe_load((out / "scenario.yaml").read_text())
    d = s.get("agent_defaults", {}) or {}
    params = {}
    for a in s["agents"]:
        params[a["id"]] = (float(a.get("k", d.get("k"))), float(a.get("mass", d.get("mass"))))
    return params, float(s["simulation"]["gravity"])


def stamp_ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def run(cmd, timeout):
    p = subprocess.run(
        [str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )
    assert p.returncode == 0, f"{cmd} exited {p.returncode}\n{p.stdout}\n{p.stderr}"
    return p


# --------------------------------------------------------------------------------------------
# fixtures: one in-process and one distributed run of the paper scenario, under the printed law
# (`--law paper`): the checks rebuild every u_i from the recorded terms with Theorem 1 as printed,
# which is the commanded wrench only without the safety layer (whose work safety.csv records and
# tests/tests/distributed.rs compares byte for byte).


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    if not BIN.is_file():
        pytest.fail(f"{BIN} is missing: cargo build --release first (tests/run.sh does)")
    out = tmp_path_factory.mktemp("simulate")
    rec = out / "run.mcap"
    run([BIN, "simulate", SCENARIO, "--law", "paper", "--out", out, "--record", rec, "--quiet"],
        timeout=300)
    return out, Recording(rec)


def can_use_netns():
    return os.geteuid() == 0 and shutil.which("unshare") and shutil.which("ip")


@pytest.fixture(scope="module")
def launched(tmp_path_factory):
    if not can_use_netns():
        if os.environ.get("CI") == "true":
            pytest.fail("CI must run the distributed recording test (needs root, unshare, ip)")
        pytest.skip("the distributed run needs root, unshare and ip (private network namespace)")
    out = tmp_path_factory.mktemp("launch")
    rec = out / "run.mcap"
    run([NETNS_RUN, SCENARIO, "--law", "paper", "--out", out, "--record", rec, "--quiet"],
        timeout=600)
    return out, Recording(rec)


# --------------------------------------------------------------------------------------------
# the checks


def quaternion_from_euler(phi, theta, psi):
    """qx(phi) qy(theta) qz(psi) as (x, y, z, w): R = Rx Ry Rz."""
    sx, cx = math.sin(phi / 2), math.cos(phi / 2)
    sy, cy = math.sin(theta / 2), math.cos(theta / 2)
    sz, cz = math.sin(psi / 2), math.cos(psi / 2)
    w1, x1, y1, z1 = cx * cy, sx * cy, cx * sy, sx * sy
    return (x1 * cz + y1 * sz, y1 * cz - x1 * sz, z1 * cz + w1 * sz, w1 * cz - z1 * sz)


def rotation(phi, theta, psi):
    sx, cx = math.sin(phi), math.cos(phi)
    sy, cy = math.sin(theta), math.cos(theta)
    sz, cz = math.sin(psi), math.cos(psi)
    return [
        [cy * cz, -cy * sz, sy],
        [cx * sz + sx * sy * cz, cx * cz - sx * sy * sz, -sx * cy],
        [sx * sz - cx * sy * cz, sx * cz + cx * sy * sz, cx * cy],
    ]


def close(a, b, scale=1.0, tol=1e-12):
    return abs(a - b) <= tol * max(1.0, abs(scale))


def check_recording(rec: Recording, out: Path, mode: str):
    traj = read_trajectory(out)
    ticks = len(traj) - 1
    ids = sorted({int(k.split("_")[0][1:]) for k in traj[0] if k.startswith("a")})
    assert ids == [1, 2, 3, 4]
    assert ticks == 3000

    # The file: ros2 profile, ros2msg schemas, cdr channels.
    assert rec.header.profile == "ros2"
    for s in rec.schemas.values():
        assert s.encoding == "ros2msg", s.name
        assert "/msg/" in s.name
    for c in rec.channels.values():
        assert c.message_encoding == "cdr", c.topic
    meta = rec.metadata["formation"]
    assert meta["mode"] == mode
    assert meta["ticks"] == str(ticks)
    assert meta["agents"] == "1,2,3,4"
    assert rec.attachments["scenario.yaml"] == (out / "scenario.yaml").read_bytes()

    # Topics, types and counts: the statistics record (what `ros2 bag info` prints) and the
    # messages actually there. T+1 ticks of world topics, T of agent topics.
    expected = {"/clock": ("rosgraph_msgs/msg/Clock", ticks + 1)}
    for i in ids:
        for leaf, ty in PER_AGENT_TYPES.items():
            n = ticks + 1 if leaf in ("state", "odom") else ticks
            expected[f"/agent_{i}/{leaf}"] = (ty, n)
    status_topics = {"/world/status"} | {f"/agent_{i}/status" for i in ids}
    topics = set(rec.channels)
    if mode == "distributed":
        assert status_topics <= topics
        for t in status_topics:
            assert rec.type_of(t) == STATUS_TYPE
        topics -= status_topics
        # The world's tool topics (world_node/src/viz.rs), tapped by the recorder; each at
        # its own rate, always at t = 0 and at the final state.
        assert set(TOOL_TYPES) <= topics
    for t in set(TOOL_TYPES) & topics:
        assert rec.type_of(t) == TOOL_TYPES[t]
        assert rec.count(t) == len(rec.messages[t]) >= 2
        assert rec.messages[t][0][0] == 0 and rec.messages[t][-1][0] == ticks * PERIOD_NS, t
        topics.remove(t)
    assert topics == set(expected)
    for topic, (ty, n) in expected.items():
        assert rec.type_of(topic) == ty, topic
        assert rec.count(topic) == n, topic
        assert len(rec.messages[topic]) == n, topic
    total = sum(len(v) for v in rec.messages.values())
    assert rec.summary.statistics.message_count == total

    # Every message: CDR little endian; log time = publish time = its stamp.
    for topic, msgs in rec.messages.items():
        for log_time, publish_time, m, raw in msgs:
            assert raw[:4] == CDR_LE, topic
            assert publish_time == log_time
            if topic == "/clock":
                stamp = m.clock
            elif topic == "/tf":
                stamp = m.transforms[0].header.stamp
            elif topic == "/world/markers":
                stamp = m.markers[0].header.stamp
            else:
                stamp = m.header.stamp
            assert stamp_ns(stamp) == log_time, topic
    # Written in log-time order. Over DDS the world holds messages back 200 ticks to sort them;
    # a sample later than that (a long repair on a loaded machine) is written where it arrives.
    high, late = -1, 0
    for t in rec.order:
        late += t < high
        high = max(high, t)
    assert late == 0 if mode == "in_process" else late <= 10, f"{late} messages out of order"
    assert rec.summary.statistics.message_start_time == 0
    assert rec.summary.statistics.message_end_time == ticks * PERIOD_NS

    # /tf, when recorded: world -> agent_<i> at the agent's position and attitude.
    for _, _, m, _ in rec.messages.get("/tf", []):
        for tr in m.transforms:
            k = stamp_ns(tr.header.stamp) // PERIOD_NS
            i = int(tr.child_frame_id.split("_")[1])
            assert tr.header.frame_id == "world"
            row = traj[k]
            p = tr.transform.translation
            assert [p.x, p.y, p.z] == [row[f"a{i}_p{c}"] for c in "xyz"], (i, k)
            q = tr.transform.rotation
            want = quaternion_from_euler(row[f"a{i}_phi"], row[f"a{i}_theta"], row[f"a{i}_psi"])
            sign = 1.0 if q.w * want[3] >= 0 else -1.0
            assert all(close(a, sign * b) for a, b in zip([q.x, q.y, q.z, q.w], want)), (i, k)

    # /clock: one per tick.
    assert [stamp_ns(m.clock) for _, _, m, _ in rec.messages["/clock"]] == [
        k * PERIOD_NS for k in range(ticks + 1)
    ]

    params, gravity = agent_params(out)
    for i in ids:
        col = lambda k, c: traj[k][f"a{i}_{c}"]  # noqa: E731
        xs = ["px", "py", "pz", "phi", "theta", "psi"]
        vs = ["vx", "vy", "vz", "wx", "wy", "wz"]

        states = rec.messages[f"/agent_{i}/state"]
        for k, (_, _, m, _) in enumerate(states):
            assert m.tick == k and m.id == i and m.header.frame_id == "world"
            assert list(m.x) == [col(k, c) for c in xs], (i, k)
            assert list(m.v) == [col(k, c) for c in vs], (i, k)

        for k, (_, _, m, _) in enumerate(rec.messages[f"/agent_{i}/odom"]):
            assert m.header.frame_id == "world" and m.child_frame_id == f"agent_{i}"
            p = m.pose.pose.position
            assert [p.x, p.y, p.z] == [col(k, c) for c in xs[:3]], (i, k)
            q = m.pose.pose.orientation
            want = quaternion_from_euler(col(k, "phi"), col(k, "theta"), col(k, "psi"))
            assert all(close(a, b) for a, b in zip([q.x, q.y, q.z, q.w], want)), (i, k)
            r = rotation(col(k, "phi"), col(k, "theta"), col(k, "psi"))
            for vec, names in ((m.twist.twist.linear, vs[:3]), (m.twist.twist.angular, vs[3:])):
                world = [col(k, c) for c in names]
                body = [sum(r[a][b] * world[a] for a in range(3)) for b in range(3)]
                scale = max(abs(x) for x in world)
                assert all(
                    close(g, w, scale, 1e-12) for g, w in zip([vec.x, vec.y, vec.z], body)
                ), (i, k)
            assert list(m.pose.covariance) == [0.0] * 36

        wrenches = rec.messages[f"/agent_{i}/wrench"]
        for k, (_, _, m, _) in enumerate(wrenches):
            f, t = m.wrench.force, m.wrench.torque
            assert [f.x, f.y, f.z, t.x, t.y, t.z] == [
                col(k, c) for c in ["fx", "fy", "fz", "tx", "ty", "tz"]
            ], (i, k)

        for k, (_, _, m, _) in enumerate(rec.messages[f"/agent_{i}/gradient_terms"]):
            assert m.tick == k and m.source == i
            targets = [t.target for t in m.terms]
            assert targets == sorted(set(targets)) and i in targets
            assert all(len(t.grad) == 6 for t in m.terms)

    # u_i rebuilt from the recorded terms: u = -k v + [0, 0, m g] - J^-T sum_j grad_{x_i} P_j,
    # the terms summed in ascending source id. The force is rebuilt exactly (same operations
    # in the same order); the torque needs J^-T, to rounding.
    terms = {i: rec.messages[f"/agent_{i}/gradient_terms"] for i in ids}
    for i in ids:
        k_gain, mass = params[i]
        for k in range(ticks):
            acc = [0.0] * 6
            for j in ids:  # ascending source
                for t in terms[j][k][2].terms:
                    if t.target == i:
                        acc = [a + g for a, g in zip(acc, t.grad)]
            row = traj[k]
            v = [row[f"a{i}_{c}"] for c in ["vx", "vy", "vz", "wx", "wy", "wz"]]
            g = [0.0, 0.0, mass * gravity]
            force = [(-k_gain * v[c] + g[c]) + (-acc[c]) for c in range(3)]
            assert force == [row[f"a{i}_{c}"] for c in ["fx", "fy", "fz"]], (i, k)
            phi, theta = row[f"a{i}_phi"], row[f"a{i}_theta"]
            sp, cp, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
            inv = [[1.0, sp * st / ct, -cp * st / ct], [0.0, cp, sp], [0.0, -sp / ct, cp / ct]]
            gq = acc[3:]
            torque = [-k_gain * v[3 + c] - sum(inv[a][c] * gq[a] for a in range(3)) for c in range(3)]
            want = [row[f"a{i}_{c}"] for c in ["tx", "ty", "tz"]]
            scale = max(1.0, max(abs(x) for x in gq), max(abs(x) for x in want))
            assert all(close(a, b, scale, 1e-10) for a, b in zip(torque, want)), (i, k)


def check_with_ros2_typesupport(rec: Recording):
    """The standard messages decode with ROS 2 Jazzy's own type support to the same values:
    what `ros2 bag play` publishes is what a Jazzy node reads."""
    try:
        from geometry_msgs.msg import WrenchStamped
        from nav_msgs.msg import Odometry
        from rclpy.serialization import deserialize_message
        from rosgraph_msgs.msg import Clock
    except ImportError as e:  # the rclpy wheels are in requirements.txt
        pytest.fail(f"rclpy is not importable: {e}")
    for topic, ty in (("/clock", Clock), ("/agent_1/wrench", WrenchStamped), ("/agent_3/odom", Odometry)):
        for _, _, m, raw in rec.messages[topic][::97]:
            r = deserialize_message(raw, ty)
            if ty is Clock:
                assert (r.clock.sec, r.clock.nanosec) == (m.clock.sec, m.clock.nanosec)
            elif ty is WrenchStamped:
                assert r.header.stamp.nanosec == m.header.stamp.nanosec
                assert r.header.frame_id == m.header.frame_id
                for a in ("x", "y", "z"):
                    assert getattr(r.wrench.force, a) == getattr(m.wrench.force, a)
                    assert getattr(r.wrench.torque, a) == getattr(m.wrench.torque, a)
            else:
                assert r.child_frame_id == m.child_frame_id
                assert r.pose.pose.position.x == m.pose.pose.position.x
                assert r.pose.pose.orientation.w == m.pose.pose.orientation.w
                assert r.twist.twist.angular.z == m.twist.twist.angular.z
                assert list(r.twist.covariance) == list(m.twist.covariance)


def check_schema_text(rec: Recording):
    """The schema of a type with nested types holds every dependency, rosbag2-style."""
    odom = next(s for s in rec.schemas.values() if s.name == "nav_msgs/msg/Odometry")
    text = odom.data.decode()
    deps = [l[5:] for l in text.splitlines() if l.startswith("MSG: ")]
    assert set(deps) == {
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance",
        "geometry_msgs/Twist",
        "geometry_msgs/Vector3",
    }
    assert ("=" * 80 + "\nMSG: std_msgs/Header\n") in text
    state = next(s for s in rec.schemas.values() if s.name == "formation_msgs/msg/AgentState")
    own = (ROOT / "msgs" / "msg" / "AgentState.msg").read_text()
    assert state.data.decode().startswith(own)


# --------------------------------------------------------------------------------------------
# the tests


def test_simulate_record_matches_the_trajectory(simulated):
    out, rec = simulated
    check_recording(rec, out, "in_process")
    check_schema_text(rec)


def test_simulate_record_decodes_with_ros2_jazzy_typesupport(simulated):
    check_with_ros2_typesupport(simulated[1])


def test_launch_record_matches_the_trajectory(launched):
    out, rec = launched
    check_recording(rec, out, "distributed")
    check_schema_text(rec)
    check_with_ros2_typesupport(rec)
    # The lifecycle of every process is in the recording too.
    states = [m.state for _, _, m, _ in rec.messages["/world/status"]]
    assert states[0] == 0 and states[-1] == 3  # STARTING ... DONE
    for i in (1, 2, 3, 4):
        assert 1 in [m.state for _, _, m, _ in rec.messages[f"/agent_{i}/status"]]  # READY


def test_launch_and_simulate_record_the_same_bytes(simulated, launched):
    """Topic by topic, the distributed run carried exactly the messages the in-process
    recording holds (same CDR bytes, same times). The one exception: the last field of an
    AgentState, `controller` (12 bytes), is the DDS GUID prefix of the agent process the world
    accepts u_i from; in-process there is none (all zero)."""
    sim, net = simulated[1], launched[1]

    def comparable(topic, raw):
        return raw[:-12] if topic.endswith("/state") else raw

    for topic, msgs in sim.messages.items():
        a = [(t, comparable(topic, raw)) for t, _, _, raw in msgs]
        b = [(t, comparable(topic, raw)) for t, _, _, raw in net.messages[topic]]
        assert a == b, topic
        if topic.endswith("/state"):
            assert all(raw[-12:] == bytes(12) for _, _, _, raw in msgs), topic
            assert all(raw[-12:] != bytes(12) for _, _, _, raw in net.messages[topic]), topic
