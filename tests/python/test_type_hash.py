"""Type hashes: every endpoint of a distributed run announces the RIHS01 hash of its type
(REP 2011), the one rosidl computes, so that `ros2 topic info -v` shows it instead of INVALID.

What each endpoint should announce:

* the `formation_msgs` types: computed here with the rosidl Python packages (rosidl_adapter:
  .msg -> .idl; rosidl_generator_type_description: the hash) from `msgs/msg/*.msg`;
* the standard types: the hashes of the ROS 2 Jazzy packages' `share/<pkg>/<msg|srv>/*.json`
  installed by the venv's wheels; `tf2_msgs/msg/TFMessage` has no wheel, so rosidl computes it
  from Jazzy's definition (`geometry_msgs/TransformStamped[] transforms`);
* the parameter services' request readers and response writers: the hash of the request and
  of the response message (`rcl_interfaces/srv/GetParameters_Request`, ...), which is what
  Jazzy's rmw_fastrtps announces for them.

What they do announce: an rclpy node (Fast DDS 2.14) beside a short lockstep run of
config/paper.yaml, in a private network namespace (`unshare -n`, like test_interop.py), reads
`topic_type_hash` of every publisher and subscription of every topic of the graph, of the
parameter services' request and reply topics and of `ros_discovery_info` (rclpy's own endpoints
left out), while the run goes on (about 10 s).

Needs root, `unshare`, `ip`, the release binaries (`cargo build --release`) and the venv of
tests/python/requirements.txt; skipped with the reason where one is missing, failed under CI.
"""

import argparse
import contextlib
import io
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SHARE = Path(sys.prefix) / "share"
PROBE_NAME = "type_hash_probe"
AGENTS = [1, 2, 3, 4]  # config/paper.yaml
NODES = ["/world"] + [f"/agent_{i}" for i in AGENTS]
PARAM_SERVICES = ["describe_parameters", "get_parameter_types", "get_parameters",
                  "list_parameters", "set_parameters", "set_parameters_atomically"]
# What the probe must have seen for the run to count as discovered (Fast DDS now and then
# misses a RustDDS participant's endpoints for a whole run: docs/ros2.md, "Known issue").
REQUIRED_TOPICS = ({f"/agent_{i}/{leaf}" for i in AGENTS
                    for leaf in ("state", "gradient_terms", "incoming_terms", "wrench",
                                 "status", "odom")}
                   | {"/world/status", "/world/states", "/clock", "/tf", "/world/markers",
                      "/diagnostics", "/parameter_events"})
PROBE_RUNS = 3


# ------------------------------------------------------------------ the probe (in the netns)


def probe(repo, out, result, start_delay=5.0, join_after=1.5, timeout=60.0):
    """Starts a lockstep run, joins it with an rclpy node, and records the type hash every
    endpoint of the run announces (topics and service request/reply topics) into `result`."""
    import rclpy
    from rclpy.node import Node

    formation = str(Path(repo) / "target" / "release" / "formation")
    log = open(str(out) + ".launcher.log", "w")
    launcher = subprocess.Popen(
        [formation, "launch", str(Path(repo) / "config" / "paper.yaml"), "--out", str(out),
         "--clock", "lockstep", "--quiet",
         # tick 0 waits this long after the handshake: the window in which the graph is read
         "--param", f"world:start_delay:={start_delay}"],
        stdout=log, stderr=subprocess.STDOUT)
    time.sleep(join_after)
    rclpy.init()
    node = Node(PROBE_NAME)
    seen = {}  # (dds topic, kind, gid) -> endpoint
    own = set()  # GUID prefixes of this process's participant (its endpoints are left out)

    def record(dds_topic, kind, infos):
        for i in infos:
            gid = bytes(i.endpoint_gid)
            if i.node_name == PROBE_NAME:
                own.add(gid[:12])
                continue
            # the first sighting: once the run ends, rclpy forgets which node had the endpoint
            seen.setdefault((dds_topic, kind, gid.hex()), {
                "topic": dds_topic, "kind": kind, "type": i.topic_type, "prefix": gid[:12],
                "hash": str(i.topic_type_hash), "node": f"{i.node_namespace}|{i.node_name}"})

    def look():
        for topic, _types in node.get_topic_names_and_types():
            record("rt" + topic, "publisher", node.get_publishers_info_by_topic(topic))
            record("rt" + topic, "subscription", node.get_subscriptions_info_by_topic(topic))
        for n in NODES:
            for leaf in PARAM_SERVICES:
                rq, rr = f"rq{n}/{leaf}Request", f"rr{n}/{leaf}Reply"
                record(rq, "subscription",
                       node.get_subscriptions_info_by_topic(rq, no_mangle=True))
                record(rr, "publisher", node.get_publishers_info_by_topic(rr, no_mangle=True))
        record("ros_discovery_info", "publisher",
               node.get_publishers_info_by_topic("ros_discovery_info", no_mangle=True))

    t0 = time.monotonic()
    while launcher.poll() is None:
        if time.monotonic() - t0 > timeout:
            launcher.kill()
            break
        rclpy.spin_once(node, timeout_sec=0.05)
        look()
        time.sleep(0.25)
    # ros_discovery_info is not a ROS topic: rclpy names no node for it, its own writer too
    ours = [dict(e, prefix=e["prefix"].hex()) for e in seen.values() if e["prefix"] not in own]
    Path(result).write_text(json.dumps({"launcher_exit": launcher.returncode,
                                        "endpoints": ours, "own_prefixes": len(own),
                                        "seconds": time.monotonic() - t0}))
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--repo", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--result", required=True)
    a = ap.parse_args()
    probe(a.repo, a.out, a.result)
    sys.exit(0)


# ------------------------------------------------------------------ the tests

from guards import run_missing, run_probe, skip_or_fail  # noqa: E402


def _missing():
    why = run_missing(REPO, ("formation",),
                      ("rclpy", "rosidl_adapter.msg", "rosidl_generator_type_description"))
    if not (SHARE / "nav_msgs" / "msg" / "Odometry.json").is_file():
        why.append(f"no ROS 2 type descriptions in {SHARE}")
    return why


skip_or_fail(_missing(), "type hash tests")


def rosidl_hashes(package, msg_dir, includes):
    """{type name: RIHS01 hash} of every `msg_dir/*.msg` of `package`, computed by rosidl;
    `includes`: the packages they refer to (their share/*.json)."""
    from rosidl_adapter.msg import convert_msg_to_idl
    from rosidl_generator_type_description import generate_type_hash

    tmp = Path(tempfile.mkdtemp(prefix=f"{package}-"))
    (tmp / "idl" / "msg").mkdir(parents=True)
    tuples = []
    for msg in sorted(Path(msg_dir).glob("*.msg")):
        with contextlib.redirect_stdout(io.StringIO()):  # it prints what it reads and writes
            convert_msg_to_idl(Path(msg_dir).parent.absolute(), package,
                               Path("msg") / msg.name, tmp / "idl" / "msg")
        tuples.append(f"{tmp / 'idl'}:msg/{msg.stem}.idl")
    args = tmp / "args.json"
    args.write_text(json.dumps({
        "package_name": package, "output_dir": str(tmp / "out"), "idl_tuples": tuples,
        "include_paths": [f"{p}:{SHARE / p}" for p in includes]}))
    hashes = {}
    for f in generate_type_hash(str(args)):
        own = json.loads(Path(f).read_text())["type_hashes"][0]
        hashes[own["type_name"]] = own["hash_string"]
    return hashes


@pytest.fixture(scope="module")
def expected(tmp_path_factory):
    """{type name: hash} of every type the run may use."""
    want = {}
    for f in SHARE.glob("*/*/*.json"):
        if f.parent.name not in ("msg", "srv"):
            continue
        for h in json.loads(f.read_text()).get("type_hashes", []):
            assert want.setdefault(h["type_name"], h["hash_string"]) == h["hash_string"], f
    formation = rosidl_hashes("formation_msgs", REPO / "msgs" / "msg",
                              ["std_msgs", "builtin_interfaces"])
    assert len(formation) == len(list((REPO / "msgs" / "msg").glob("*.msg")))
    want.update(formation)
    tf2 = tmp_path_factory.mktemp("tf2_msgs") / "msg"
    tf2.mkdir()
    (tf2 / "TFMessage.msg").write_text("geometry_msgs/TransformStamped[] transforms\n")
    want.update(rosidl_hashes("tf2_msgs", tf2,
                              ["geometry_msgs", "std_msgs", "builtin_interfaces"]))
    return want


def _run(tmp, attempt=1):
    out, result = tmp / f"run-{attempt}", tmp / f"probe-{attempt}.json"
    data, detail = run_probe(Path(__file__).resolve(), REPO, out, result, timeout=120)
    topics = {e["topic"][2:] for e in data["endpoints"] if e["topic"].startswith("rt/")}
    missing = REQUIRED_TOPICS - topics
    if missing and attempt < PROBE_RUNS:
        print(f"WARNING: attempt {attempt}: rclpy saw no endpoint of {sorted(missing)}; again")
        return _run(tmp, attempt + 1)
    print(f"probe: {len(data['endpoints'])} endpoints in {data['seconds']:.1f} s "
          f"(attempt {attempt})")
    return data


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("type_hash"))


def test_formation_msgs_hashes_are_computed_from_every_msg_file(expected):
    for msg in (REPO / "msgs" / "msg").glob("*.msg"):
        assert expected[f"formation_msgs/msg/{msg.stem}"].startswith("RIHS01_"), msg


def test_the_run_has_every_topic_and_service_endpoint(run):
    topics = {e["topic"] for e in run["endpoints"]}
    missing = {"rt" + t for t in REQUIRED_TOPICS} - topics
    assert not missing, f"rclpy saw no endpoint of {sorted(missing)}"
    for n in NODES:
        for leaf in PARAM_SERVICES:
            for t in (f"rq{n}/{leaf}Request", f"rr{n}/{leaf}Reply"):
                assert t in topics, f"no endpoint of {t}"
    assert run["own_prefixes"] == 1, "the probe's own endpoints were not told apart"
    participants = {e["prefix"] for e in run["endpoints"] if e["topic"] == "ros_discovery_info"}
    assert len(participants) >= len(NODES), f"ros_discovery_info writers: {len(participants)}"


def test_no_endpoint_of_the_run_announces_an_invalid_hash(run):
    invalid = sorted({(e["topic"], e["kind"], e["node"]) for e in run["endpoints"]
                      if e["hash"] == "INVALID"})
    assert not invalid, f"{len(invalid)} endpoints without a type hash: {invalid[:20]}"


def ros_type(name):
    """`pkg/msg/Name` of a type name as rclpy lists it: ROS form for ROS topics, DDS form
    (`pkg::srv::dds_::Name_`) for the topics asked for unmangled (services, ros_discovery_info)."""
    if "::dds_::" in name and name.endswith("_"):
        return name[:-1].replace("::dds_::", "::").replace("::", "/")
    return name


def test_every_endpoint_announces_the_hash_rosidl_computes(run, expected):
    wrong, checked = [], {}
    for e in run["endpoints"]:
        e["type"] = ros_type(e["type"])
        want = expected.get(e["type"])
        if want is None or e["hash"] != want:
            wrong.append(f"{e['topic']} ({e['kind']}, {e['type']}): {e['hash']}, want {want}")
        checked[e["type"]] = e["hash"]
    assert not wrong, "\n".join(wrong)
    for t in sorted(checked):
        print(f"{t}: {checked[t]}")
    # the project's own types are all on the wire
    for msg in (REPO / "msgs" / "msg").glob("*.msg"):
        if msg.stem in ("AgentState", "AgentStates", "GradientTerms", "NodeStatus",
                        "SafetyReport"):
            assert f"formation_msgs/msg/{msg.stem}" in checked, msg.stem
