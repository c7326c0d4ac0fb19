"""`ros2 launch` for a distributed formation run: the same binaries and the same scenario as
`formation launch`, started by ROS 2's launch system (for users who have ROS 2 installed).

    ros2 launch launch_scripts/formation.launch.py
    ros2 launch launch_scripts/formation.launch.py scenario:=config/ring8.yaml clock:=realtime domain:=7
    ros2 launch launch_scripts/formation.launch.py out:=out/ros2 bin_dir:=/opt/formation/bin

Arguments:

* ``scenario``: the scenario file (default: config/paper.yaml of this checkout); the agents to
  start are read from it (one ``agent_node`` per entry of ``agents:``);
* ``clock``: ``lockstep`` (default) or ``realtime``;
* ``domain``: the DDS domain (default: ``ROS_DOMAIN_ID``, else 0); use the same one for
  ``ros2 topic`` etc.;
* ``out``: where ``/world`` writes summary.json, summary.txt and trajectory.csv
  (default: out/ros2_launch);
* ``bin_dir``: the folder of ``world_node`` and ``agent_node`` (default: ``FORMATION_BIN_DIR``,
  else target/release of this checkout).

Every node gets ``--ros-args -r __node:=<name> -r __ns:=/ --params-file <use_sim_time: true>``
from launch_ros, which the nodes parse themselves (ros2-client does not). When ``/world``
exits (the run is over, or it failed), the launch shuts down; the agents exit on the
world's DONE anyway. The exit status and files are those of ``world_node``, which prints the
summary table as its last output.

Unlike ``formation launch`` this does not validate the scenario before starting: an invalid
one makes every node exit with status 2 and the reason in its log.
"""

import os

import yaml
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
CLOCKS = ("lockstep", "realtime")


def agent_ids(scenario_path):
    """The agent ids of a scenario file, in file order."""
    with open(scenario_path) as f:
        doc = yaml.safe_load(f)
    if not isinstance(doc, dict) or not isinstance(doc.get("agents"), list):
        raise RuntimeError(f"{scenario_path}: no `agents:` list")
    return [int(a["id"]) for a in doc["agents"]]


def nodes(context, *args, **kwargs):
    """The node actions, once the launch arguments are known."""
    scenario = os.path.abspath(LaunchConfiguration("scenario").perform(context))
    clock = LaunchConfiguration("clock").perform(context)
    domain = LaunchConfiguration("domain").perform(context).strip() or "0"
    out = os.path.abspath(LaunchConfiguration("out").perform(context))
    bin_dir = os.path.abspath(LaunchConfiguration("bin_dir").perform(context))
    if clock not in CLOCKS:
        raise RuntimeError(f"clock:={clock}: expected one of {', '.join(CLOCKS)}")
    if not domain.isdigit() or int(domain) > 232:
        raise RuntimeError(f"domain:={domain}: expected a DDS domain id 0..232")
    for b in ("world_node", "agent_node"):
        if not os.path.isfile(os.path.join(bin_dir, b)):
            raise RuntimeError(
                f"{os.path.join(bin_dir, b)} not found: build with `cargo build --release` "
                "or pass bin_dir:=FOLDER")
    common = ["--scenario", scenario, "--clock", clock, "--domain", domain]
    params = [{"use_sim_time": True}]
    env = {"ROS_DOMAIN_ID": domain}
    world = Node(
        executable=os.path.join(bin_dir, "world_node"),
        name="world",
        namespace="/",
        arguments=common + ["--out", out],
        parameters=params,
        additional_env=env,
        output="screen",
        on_exit=[Shutdown(reason="/world ended the run")],
    )
    agents = [
        Node(
            executable=os.path.join(bin_dir, "agent_node"),
            name=f"agent_{i}",
            namespace="/",
            arguments=common + ["--id", str(i)],
            parameters=params,
            additional_env=env,
            output="screen",
        )
        for i in agent_ids(scenario)
    ]
    return [world] + agents


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument(
            "scenario", default_value=os.path.join(REPO, "config", "paper.yaml"),
            description="Scenario file (YAML); one agent_node per agent in it"),
        DeclareLaunchArgument(
            "clock", default_value="lockstep", choices=list(CLOCKS),
            description="lockstep: reproducible, as fast as possible; realtime: wall clock"),
        DeclareLaunchArgument(
            "domain", default_value=EnvironmentVariable("ROS_DOMAIN_ID", default_value="0"),
            description="DDS domain of every node (ROS_DOMAIN_ID)"),
        DeclareLaunchArgument(
            "out", default_value=os.path.join("out", "ros2_launch"),
            description="Output folder of /world (summary.json, trajectory.csv)"),
        DeclareLaunchArgument(
            "bin_dir",
            default_value=os.environ.get("FORMATION_BIN_DIR",
                                         os.path.join(REPO, "target", "release")),
            description="Folder holding world_node and agent_node"),
        OpaqueFunction(function=nodes),
    ])
