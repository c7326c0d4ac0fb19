"""launch_scripts/formation.launch.py without ROS 2 installed: it compiles, it imports with stub
`launch` / `launch_ros` modules, the node actions it generates have the right executables,
arguments, names, namespaces and parameters, and (as root, in a private network namespace) the
command lines launch_ros would build from them run the scenario to the end, reproducing
`formation simulate` bit for bit.

launch_ros (Humble and later) runs a Node action as
    EXECUTABLE ARGUMENTS... --ros-args -r __node:=NAME -r __ns:=NS --params-file FILE
where FILE holds the `parameters=[{...}]` dictionaries under the node's full name.
"""

import importlib.util
import os
import py_compile
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LAUNCH_FILE = REPO / "launch_scripts" / "formation.launch.py"
IN_CI = os.environ.get("CI") == "true"


# ------------------------------------------------------------------ stub launch / launch_ros


class Recorded:
    """An action or substitution that remembers how it was made."""

    def __init__(self, *args, **kwargs):
        self.args = args
        self.kwargs = kwargs


class LaunchDescription(Recorded):
    @property
    def entities(self):
        return self.args[0]


class DeclareLaunchArgument(Recorded):
    @property
    def name(self):
        return self.args[0]


class OpaqueFunction(Recorded):
    pass


class Shutdown(Recorded):
    pass


class LaunchConfiguration(Recorded):
    def perform(self, context):
        return context.launch_configurations[self.args[0]]


class EnvironmentVariable(Recorded):
    pass


class Node(Recorded):
    def command(self, params_dir):
        """The command line launch_ros would run for this node (see the module docs)."""
        k = self.kwargs
        name, ns = k["name"], k.get("namespace", "/")
        full = ("" if ns == "/" else ns) + "/" + name
        cmd = [k["executable"]] + list(k.get("arguments", [])) + ["--ros-args"]
        cmd += ["-r", f"__node:={name}", "-r", f"__ns:={ns}"]
        for i, p in enumerate(k.get("parameters", [])):
            f = Path(params_dir) / f"launch_params_{name}_{i}.yaml"
            lines = [f"{full}:", "  ros__parameters:"]
            lines += [f"    {key}: {str(v).lower() if isinstance(v, bool) else v}"
                      for key, v in p.items()]
            f.write_text("\n".join(lines) + "\n")
            cmd += ["--params-file", str(f)]
        return cmd


def stub_modules():
    launch = types.ModuleType("launch")
    launch.LaunchDescription = LaunchDescription
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = DeclareLaunchArgument
    actions.OpaqueFunction = OpaqueFunction
    actions.Shutdown = Shutdown
    subs = types.ModuleType("launch.substitutions")
    subs.LaunchConfiguration = LaunchConfiguration
    subs.EnvironmentVariable = EnvironmentVariable
    launch.actions, launch.substitutions = actions, subs
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = Node
    launch_ros.actions = ros_actions
    return {"launch": launch, "launch.actions": actions, "launch.substitutions": subs,
            "launch_ros": launch_ros, "launch_ros.actions": ros_actions}


@pytest.fixture
def launch_module(monkeypatch):
    for name, mod in stub_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("formation_launch", LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class Context:
    def __init__(self, **cfg):
        self.launch_configurations = cfg


def generated_nodes(mod, **cfg):
    ld = mod.generate_launch_description()
    opaque = [e for e in ld.entities if isinstance(e, OpaqueFunction)]
    assert len(opaque) == 1
    defaults = {"scenario": str(REPO / "config" / "paper.yaml"), "clock": "lockstep",
                "domain": "0", "out": "out/ros2_launch",
                "bin_dir": str(REPO / "target" / "release")}
    defaults.update(cfg)
    return opaque[0].kwargs["function"](Context(**defaults))


def fake_bin_dir(tmp_path):
    d = tmp_path / "bin"
    d.mkdir()
    for b in ("world_node", "agent_node"):
        (d / b).write_text("#!/bin/sh\n")
        (d / b).chmod(0o755)
    return d


# ------------------------------------------------------------------ tests


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / "launch.pyc"), doraise=True)


def test_launch_arguments_are_scenario_clock_domain_out_bin_dir(launch_module):
    ld = launch_module.generate_launch_description()
    args = {e.name: e for e in ld.entities if isinstance(e, DeclareLaunchArgument)}
    assert list(args) == ["scenario", "clock", "domain", "out", "bin_dir"]
    assert args["scenario"].kwargs["default_value"] == str(REPO / "config" / "paper.yaml")
    assert args["clock"].kwargs["default_value"] == "lockstep"
    assert args["clock"].kwargs["choices"] == ["lockstep", "realtime"]
    dom = args["domain"].kwargs["default_value"]
    assert isinstance(dom, EnvironmentVariable) and dom.args == ("ROS_DOMAIN_ID",)
    assert all(a.kwargs.get("description") for a in args.values())


def test_node_actions_for_the_paper_scenario(launch_module, tmp_path):
    bins = fake_bin_dir(tmp_path)
    nodes = generated_nodes(launch_module, clock="realtime", domain="7",
                            out=str(tmp_path / "out"), bin_dir=str(bins))
    assert [n.kwargs["name"] for n in nodes] == ["world", "agent_1", "agent_2", "agent_3",
                                                 "agent_4"]
    scenario = str(REPO / "config" / "paper.yaml")
    common = ["--scenario", scenario, "--clock", "realtime", "--domain", "7"]
    world, agents = nodes[0], nodes[1:]
    assert world.kwargs["executable"] == str(bins / "world_node")
    assert world.kwargs["arguments"] == common + ["--out", str(tmp_path / "out")]
    assert isinstance(world.kwargs["on_exit"][0], Shutdown)
    for i, a in enumerate(agents, start=1):
        assert a.kwargs["executable"] == str(bins / "agent_node")
        assert a.kwargs["arguments"] == common + ["--id", str(i)]
        assert "on_exit" not in a.kwargs
    for n in nodes:
        assert n.kwargs["namespace"] == "/"
        assert n.kwargs["parameters"] == [{"use_sim_time": True}]
        assert n.kwargs["additional_env"] == {"ROS_DOMAIN_ID": "7"}
        assert n.kwargs.get("package") is None  # a path, not an ament package


def test_agents_follow_the_scenario_file(launch_module, tmp_path):
    bins = fake_bin_dir(tmp_path)
    nodes = generated_nodes(launch_module, scenario=str(REPO / "config" / "ring8.yaml"),
                            bin_dir=str(bins))
    assert [n.kwargs["name"] for n in nodes] == ["world"] + [f"agent_{i}" for i in range(1, 9)]


def test_bad_arguments_are_refused_with_a_reason(launch_module, tmp_path):
    bins = fake_bin_dir(tmp_path)
    for cfg, needle in [({"clock": "fast"}, "clock:=fast"), ({"domain": "300"}, "domain:=300"),
                        ({"bin_dir": str(tmp_path / "nope")}, "not found")]:
        with pytest.raises(RuntimeError, match=needle):
            generated_nodes(launch_module, **{"bin_dir": str(bins), **cfg})


def _netns_ok():
    return os.geteuid() == 0 and shutil.which("unshare") and shutil.which("ip") and all(
        (REPO / "target" / "release" / b).is_file()
        for b in ("formation", "world_node", "agent_node"))


def test_the_generated_command_lines_run_the_scenario(launch_module, tmp_path):
    if not _netns_ok():
        msg = "needs root, unshare, ip and the release binaries"
        if IN_CI:
            pytest.fail(msg + " (CI=true: this must not be skipped)")
        pytest.skip(msg)
    out = tmp_path / "out"
    nodes = generated_nodes(launch_module, out=str(out), domain="3")
    lines = []
    for n in nodes:
        cmd = " ".join(f"'{c}'" for c in n.command(tmp_path))
        env = " ".join(f"{k}={v}" for k, v in n.kwargs["additional_env"].items())
        log = tmp_path / f"{n.kwargs['name']}.log"
        lines.append(f"env {env} {cmd} >'{log}' 2>&1 & P=\"$P $!\"")
    script = ("ip link set lo up && ip link set lo multicast on && "
              "ip route add 224.0.0.0/4 dev lo\nP=''\n" + "\n".join(lines) +
              "\nfor p in $P; do wait $p || echo \"exit $p $?\"; done\n")
    p = subprocess.run(["unshare", "-n", "sh", "-c", script], capture_output=True, text=True,
                       timeout=180)
    world_log = (tmp_path / "world.log").read_text()
    assert p.returncode == 0 and "exit" not in p.stdout, p.stdout + p.stderr + world_log
    assert "/world: parameter use_sim_time = true (--params-file" in world_log, world_log
    summary = (out / "summary.json").read_text()
    assert '"all_specs_held": true' in summary
    sim = tmp_path / "sim"
    subprocess.run([str(REPO / "target/release/formation"), "simulate",
                    str(REPO / "config/paper.yaml"), "--out", str(sim), "--quiet"],
                   check=True, timeout=120, capture_output=True)
    assert (out / "trajectory.csv").read_bytes() == (sim / "trajectory.csv").read_bytes()
