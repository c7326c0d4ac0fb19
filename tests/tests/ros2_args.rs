//! The ROS 2 command line of the node binaries (`--ros-args -r __node:=.. -p n:=v
//! --params-file F`, what `ros2 launch` passes) and `formation launch --param`.
//!
//! The parameter services themselves are exercised from a real rclpy node by
//! tests/python/test_interop.py; the launch file's command lines by
//! tests/python/test_launch_file.py.

use formation_tests::*;
use std::process::Command;
use std::time::Duration;

fn node(name: &str, args: &[&str]) -> std::process::Output {
    let mut c = Command::new(bin(name));
    c.args(args);
    run_bounded(&mut c, Duration::from_secs(30), name)
}

fn paper() -> String {
    config("paper.yaml").display().to_string()
}

#[test]
fn a_parameter_that_contradicts_the_scenario_is_refused_at_start_up() {
    let o = node(
        "agent_node",
        &[
            "--scenario",
            &paper(),
            "--id",
            "2",
            "--ros-args",
            "-p",
            "k:=80",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("k:=80.0 (-p) differs from the scenario's 60.0"),
        "{err}"
    );
}

#[test]
fn bad_ros_arguments_are_refused_with_a_reason() {
    let out = scratch("ros-args-bad");
    let out = out.display().to_string();
    let scenario = paper();
    for (args, needle) in [
        (vec!["--ros-args", "--bogus"], "unknown ROS argument"),
        (
            vec!["--ros-args", "-p", "use_sim_time:=false"],
            "use_sim_time: must be true",
        ),
        (
            vec!["--ros-args", "-p", "tick_timeout:=fast"],
            "wrong type: tick_timeout is a double",
        ),
        (
            vec!["--ros-args", "-p", "markers_rate:=-1"],
            "outside [0, 1000]",
        ),
        (
            vec!["--ros-args", "--params-file", "/nonexistent.yaml"],
            "cannot read it",
        ),
    ] {
        let mut a = vec!["--scenario", scenario.as_str(), "--out", out.as_str()];
        a.extend(args.iter());
        let o = node("world_node", &a);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn launcher_params_reach_the_nodes_and_take_effect() {
    let out = scratch("ros-args-launch");
    let o = launch(
        &config("paper.yaml"),
        &out,
        &[
            "--quiet",
            "--param",
            "use_sim_time:=true",
            "--param",
            "world:markers_rate:=2.0",
            "--param",
            "agents:tick_timeout:=5",
        ],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", text(&o));
    let world = std::fs::read_to_string(out.join("logs/world.log")).unwrap();
    assert!(
        world.contains("/world: parameter markers_rate = 2.0 (-p)"),
        "{world}"
    );
    // 30 s of simulation time at 2 Hz: ticks 0, 50, ..., 3000. (/tf, every tick by default,
    // goes out for the first second of wall time and then only while some process reads it:
    // its count depends on the machine's speed.)
    assert!(
        world.contains(" /tf, 61 /world/markers, 301 /diagnostics"),
        "{world}"
    );
    let tf: u64 = world
        .split(" /tf, 61 /world/markers")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no /tf count in {world}"));
    assert!((1..=3001).contains(&tf), "{tf} /tf messages for 3001 ticks");
    let agent = std::fs::read_to_string(out.join("logs/agent_2.log")).unwrap();
    assert!(
        agent.contains("/agent_2: parameter tick_timeout = 5.0 (-p)"),
        "{agent}"
    );
    assert!(!agent.contains("markers_rate"), "{agent}");
    assert_converged(&summary(&out), 1e-3);
}
