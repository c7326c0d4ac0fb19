//! The ROS 2 interface package in `msgs/` (`msg/*.msg`) and the Rust types agree field by field,
//! and the standard types match their ROS 2 Jazzy definitions.

use formation_msgs::formation_msgs::{AgentState, GradientTerm, GradientTerms, NodeStatus};
use formation_msgs::schema::fields;
use formation_msgs::{
    builtin_interfaces, geometry_msgs as gm, nav_msgs, rosgraph_msgs, std_msgs, RosMessage,
};
use serde::Serialize;
use std::path::Path;

/// `(type, name)` of every field of a `.msg` text, constants and comments skipped, package
/// prefixes removed (`std_msgs/Header` -> `Header`).
fn parse_msg(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for raw in text.lines() {
        let line = raw.split('#').next().unwrap().trim();
        if line.is_empty() {
            continue;
        }
        let mut parts = line.split_whitespace();
        let ty = parts.next().unwrap();
        let rest: String = parts.collect::<Vec<_>>().join(" ");
        if rest.contains('=') {
            continue; // constant
        }
        let name = rest
            .split_whitespace()
            .next()
            .expect("field name")
            .to_string();
        let ty = ty.rsplit('/').next().unwrap().to_string();
        out.push((ty, name));
    }
    out
}

fn check<T: Serialize + RosMessage>(value: &T, msg_text: &str) {
    let rust = fields(value).unwrap_or_else(|e| panic!("{}: {e}", T::ros_type_name()));
    let msg = parse_msg(msg_text);
    assert_eq!(
        rust,
        msg,
        "{}: Rust fields (left) differ from the .msg definition (right)",
        T::ros_type_name()
    );
}

fn pkg_file(name: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn header() -> std_msgs::Header {
    std_msgs::Header {
        stamp: builtin_interfaces::Time { sec: 1, nanosec: 2 },
        frame_id: "world".into(),
    }
}

#[test]
fn custom_messages_match_their_msg_files() {
    check(
        &AgentState {
            header: header(),
            ..Default::default()
        },
        &pkg_file("msg/AgentState.msg"),
    );
    check(&GradientTerm::default(), &pkg_file("msg/GradientTerm.msg"));
    check(
        &GradientTerms {
            header: header(),
            terms: vec![GradientTerm::default()],
            ..Default::default()
        },
        &pkg_file("msg/GradientTerms.msg"),
    );
    check(&NodeStatus::default(), &pkg_file("msg/NodeStatus.msg"));
}

#[test]
fn node_status_constants_match_the_msg_file() {
    let text = pkg_file("msg/NodeStatus.msg");
    let constants: Vec<(String, u8)> = text
        .lines()
        .map(|l| l.split('#').next().unwrap().trim())
        .filter(|l| l.contains('='))
        .map(|l| {
            let (lhs, rhs) = l.split_once('=').unwrap();
            let name = lhs.split_whitespace().nth(1).unwrap().to_string();
            (name, rhs.trim().parse().unwrap())
        })
        .collect();
    assert_eq!(
        constants,
        vec![
            ("STARTING".to_string(), NodeStatus::STARTING),
            ("READY".to_string(), NodeStatus::READY),
            ("RUNNING".to_string(), NodeStatus::RUNNING),
            ("DONE".to_string(), NodeStatus::DONE),
            ("FAILED".to_string(), NodeStatus::FAILED),
        ]
    );
}

#[test]
fn every_msg_file_is_built_and_has_a_rust_type() {
    let mut files: Vec<String> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("msg"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "AgentState.msg",
            "GradientTerm.msg",
            "GradientTerms.msg",
            "NodeStatus.msg"
        ]
    );
    let cmake = pkg_file("CMakeLists.txt");
    for f in &files {
        assert!(
            cmake.contains(&format!("\"msg/{f}\"")),
            "CMakeLists.txt does not build msg/{f}"
        );
    }
    let xml = pkg_file("package.xml");
    assert!(xml.contains("<name>formation_msgs</name>"));
    assert!(xml.contains("<member_of_group>rosidl_interface_packages</member_of_group>"));
    assert_eq!(AgentState::PACKAGE, "formation_msgs");
}

/// The standard types against the ROS 2 Jazzy definitions (comments and constants removed).
#[test]
fn standard_messages_match_ros2_jazzy() {
    check(
        &builtin_interfaces::Time::default(),
        "int32 sec\nuint32 nanosec",
    );
    check(&header(), "builtin_interfaces/Time stamp\nstring frame_id");
    check(&gm::Vector3::default(), "float64 x\nfloat64 y\nfloat64 z");
    check(&gm::Point::default(), "float64 x\nfloat64 y\nfloat64 z");
    check(
        &gm::Quaternion::default(),
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    );
    check(
        &gm::Pose::default(),
        "Point position\nQuaternion orientation",
    );
    check(
        &gm::PoseStamped::default(),
        "std_msgs/Header header\nPose pose",
    );
    check(&gm::Twist::default(), "Vector3 linear\nVector3 angular");
    check(&gm::Wrench::default(), "Vector3 force\nVector3 torque");
    check(
        &gm::WrenchStamped::default(),
        "std_msgs/Header header\nWrench wrench",
    );
    check(
        &gm::PoseWithCovariance::default(),
        "Pose pose\nfloat64[36] covariance",
    );
    check(
        &gm::TwistWithCovariance::default(),
        "Twist twist\nfloat64[36] covariance",
    );
    check(
        &nav_msgs::Odometry::default(),
        "std_msgs/Header header\nstring child_frame_id\n\
         geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist",
    );
    check(
        &rosgraph_msgs::Clock::default(),
        "builtin_interfaces/Time clock",
    );
}
