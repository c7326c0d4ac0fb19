//! The `ros2msg` schemas of the recording: every message definition a recorded type needs, and
//! their concatenation the way rosbag2 writes it.
//!
//! The standard definitions in `record/msg/<package>/<Type>.msg` are the ROS 2 Jazzy files,
//! verbatim (comments and constants included); the `formation_msgs` ones are read straight from
//! the interface package in `msgs/msg/`. A unit test checks every definition against the field
//! list of its Rust wire type, so the two cannot drift apart.
//!
//! The complete definition of a type ([`full_text`]) follows rosbag2's
//! `LocalMessageDefinitionSource::get_full_text`: the type's own `.msg` text first; then, depth
//! first and each type once, every dependency (field types that are not primitives, a type
//! without a package taking the package of the file it appears in) in sorted order, each
//! preceded by `\n`, a line of 80 `=` and a line `MSG: package/Type`.

use anyhow::{anyhow, Result};
use std::collections::{BTreeSet, HashSet};

macro_rules! std_def {
    ($pkg:literal, $name:literal) => {
        (
            concat!($pkg, "/", $name),
            include_str!(concat!("../msg/", $pkg, "/", $name, ".msg")),
        )
    };
}

/// `(package/Type, .msg text)` of every type the recorder can describe.
pub const DEFINITIONS: &[(&str, &str)] = &[
    std_def!("builtin_interfaces", "Time"),
    std_def!("builtin_interfaces", "Duration"),
    std_def!("std_msgs", "Header"),
    std_def!("std_msgs", "ColorRGBA"),
    std_def!("geometry_msgs", "Vector3"),
    std_def!("geometry_msgs", "Point"),
    std_def!("geometry_msgs", "Quaternion"),
    std_def!("geometry_msgs", "Pose"),
    std_def!("geometry_msgs", "PoseStamped"),
    std_def!("geometry_msgs", "PoseWithCovariance"),
    std_def!("geometry_msgs", "Twist"),
    std_def!("geometry_msgs", "TwistWithCovariance"),
    std_def!("geometry_msgs", "Wrench"),
    std_def!("geometry_msgs", "WrenchStamped"),
    std_def!("geometry_msgs", "Transform"),
    std_def!("geometry_msgs", "TransformStamped"),
    std_def!("nav_msgs", "Odometry"),
    std_def!("rosgraph_msgs", "Clock"),
    std_def!("tf2_msgs", "TFMessage"),
    std_def!("sensor_msgs", "CompressedImage"),
    std_def!("visualization_msgs", "Marker"),
    std_def!("visualization_msgs", "MarkerArray"),
    std_def!("visualization_msgs", "UVCoordinate"),
    std_def!("visualization_msgs", "MeshFile"),
    std_def!("diagnostic_msgs", "DiagnosticArray"),
    std_def!("diagnostic_msgs", "DiagnosticStatus"),
    std_def!("diagnostic_msgs", "KeyValue"),
    (
        "formation_msgs/AgentState",
        include_str!("../../msgs/msg/AgentState.msg"),
    ),
    (
        "formation_msgs/AgentStates",
        include_str!("../../msgs/msg/AgentStates.msg"),
    ),
    (
        "formation_msgs/GradientTerm",
        include_str!("../../msgs/msg/GradientTerm.msg"),
    ),
    (
        "formation_msgs/GradientTerms",
        include_str!("../../msgs/msg/GradientTerms.msg"),
    ),
    (
        "formation_msgs/NodeStatus",
        include_str!("../../msgs/msg/NodeStatus.msg"),
    ),
];

/// The ROS 2 primitive types (no definition of their own).
const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// The `.msg` text of `package/Type` (also accepts `package/msg/Type`).
pub fn msg_text(type_name: &str) -> Option<&'static str> {
    let key = short_name(type_name);
    DEFINITIONS
        .iter()
        .find(|(n, _)| *n == key)
        .map(|(_, text)| *text)
}

/// `package/msg/Type` -> `package/Type`.
fn short_name(type_name: &str) -> String {
    match type_name.split('/').collect::<Vec<_>>()[..] {
        [pkg, "msg", name] => format!("{pkg}/{name}"),
        _ => type_name.to_string(),
    }
}

/// The field type of one `.msg` line (`None` for comments and blank lines), array and bound
/// suffixes removed: `geometry_msgs/Point[] points` -> `geometry_msgs/Point`,
/// `uint8 ARROW=0` -> `uint8`.
fn field_type(line: &str) -> Option<&str> {
    let line = line.trim_start();
    let end = line
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '/'))
        .unwrap_or(line.len());
    let ty = &line[..end];
    // A type is followed by an optional array suffix and then whitespace.
    let rest = &line[end..];
    let rest = match rest.strip_prefix('[') {
        Some(r) => &r[r.find(']')? + 1..],
        None => rest,
    };
    (!ty.is_empty() && rest.starts_with(char::is_whitespace)).then_some(ty)
}

/// The non-primitive types a `.msg` text refers to, as `package/Type`, sorted (rosbag2's
/// `parse_msg_dependencies`).
pub fn dependencies(text: &str, package: &str) -> BTreeSet<String> {
    text.lines()
        .filter_map(field_type)
        .filter(|t| !PRIMITIVES.contains(t))
        .map(|t| {
            if t.contains('/') {
                t.to_string()
            } else {
                format!("{package}/{t}")
            }
        })
        .collect()
}

/// The delimiter line before each dependency.
pub const DELIMITER: &str =
    "================================================================================";

/// The complete `ros2msg` definition of `package/msg/Type` (or `package/Type`), as rosbag2
/// writes it into the MCAP schema record.
pub fn full_text(type_name: &str) -> Result<String> {
    fn append(name: &str, seen: &mut HashSet<String>, depth: u32) -> Result<String> {
        if depth == 0 {
            return Err(anyhow!("{name}: message definitions nested too deeply"));
        }
        let text = msg_text(name)
            .ok_or_else(|| anyhow!("no .msg definition of {name} is known to the recorder"))?;
        let package = name.split('/').next().unwrap_or_default();
        let mut out = text.to_string();
        for dep in dependencies(text, package) {
            if seen.insert(dep.clone()) {
                out.push('\n');
                out.push_str(DELIMITER);
                out.push_str("\nMSG: ");
                out.push_str(&dep);
                out.push('\n');
                out.push_str(&append(&dep, seen, depth - 1)?);
            }
        }
        Ok(out)
    }
    append(&short_name(type_name), &mut HashSet::new(), 50)
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_msgs::formation_msgs::{AgentState, GradientTerm, GradientTerms, NodeStatus};
    use formation_msgs::schema::{fields, msg_fields};
    use formation_msgs::{
        builtin_interfaces, geometry_msgs as gm, nav_msgs, rosgraph_msgs, std_msgs, RosMessage,
    };
    use serde::Serialize;

    fn agrees<T: Serialize + RosMessage>(value: &T) {
        let name = T::ros_type_name();
        let text = msg_text(&name).unwrap_or_else(|| panic!("no definition of {name}"));
        assert_eq!(
            fields(value).unwrap(),
            msg_fields(text),
            "{name}: the Rust type (left) and the recorded .msg definition (right) differ"
        );
    }

    fn header() -> std_msgs::Header {
        std_msgs::Header {
            stamp: builtin_interfaces::Time { sec: 1, nanosec: 2 },
            frame_id: "world".into(),
        }
    }

    #[test]
    fn every_wire_type_agrees_with_its_recorded_definition() {
        agrees(&builtin_interfaces::Time::default());
        agrees(&header());
        agrees(&gm::Vector3::default());
        agrees(&gm::Point::default());
        agrees(&gm::Quaternion::default());
        agrees(&gm::Pose::default());
        agrees(&gm::PoseStamped::default());
        agrees(&gm::Twist::default());
        agrees(&gm::Wrench::default());
        agrees(&gm::WrenchStamped::default());
        agrees(&gm::PoseWithCovariance::default());
        agrees(&gm::TwistWithCovariance::default());
        agrees(&nav_msgs::Odometry::default());
        agrees(&rosgraph_msgs::Clock::default());
        agrees(&AgentState {
            header: header(),
            ..Default::default()
        });
        agrees(&GradientTerm::default());
        agrees(&GradientTerms {
            terms: vec![GradientTerm::default()],
            ..Default::default()
        });
        agrees(&NodeStatus::default());
    }

    /// The tool topics' types (`/tf`, `/world/markers`, `/diagnostics`); sequences need one
    /// element to show their element type.
    #[test]
    fn tool_types_agree_with_their_recorded_definitions() {
        use formation_msgs::{
            diagnostic_msgs as dm, sensor_msgs, tf2_msgs, visualization_msgs as vm,
        };
        agrees(&builtin_interfaces::Duration::default());
        agrees(&std_msgs::ColorRGBA::default());
        agrees(&gm::Transform::default());
        agrees(&gm::TransformStamped::default());
        agrees(&tf2_msgs::TFMessage {
            transforms: vec![gm::TransformStamped::default()],
        });
        agrees(&sensor_msgs::CompressedImage {
            data: vec![0],
            ..Default::default()
        });
        agrees(&vm::UVCoordinate::default());
        let mesh = vm::MeshFile {
            data: vec![0],
            ..Default::default()
        };
        agrees(&mesh);
        let marker = vm::Marker {
            points: vec![gm::Point::default()],
            colors: vec![std_msgs::ColorRGBA::default()],
            uv_coordinates: vec![vm::UVCoordinate::default()],
            ..Default::default()
        };
        agrees(&marker);
        agrees(&vm::MarkerArray {
            markers: vec![marker],
        });
        agrees(&dm::KeyValue::default());
        let status = dm::DiagnosticStatus {
            values: vec![dm::KeyValue::default()],
            ..Default::default()
        };
        agrees(&status);
        agrees(&dm::DiagnosticArray {
            header: header(),
            status: vec![status],
        });
    }

    #[test]
    fn every_dependency_of_every_definition_is_known() {
        for (name, _) in DEFINITIONS {
            let text = full_text(name).unwrap_or_else(|e| panic!("{e}"));
            assert!(text.starts_with(msg_text(name).unwrap()));
        }
        assert!(full_text("unknown_msgs/msg/Nothing").is_err());
    }

    #[test]
    fn dependencies_are_parsed_like_rosbag2() {
        let deps = dependencies(
            msg_text("visualization_msgs/Marker").unwrap(),
            "visualization_msgs",
        );
        let want: BTreeSet<String> = [
            "builtin_interfaces/Duration",
            "geometry_msgs/Point",
            "geometry_msgs/Pose",
            "geometry_msgs/Vector3",
            "sensor_msgs/CompressedImage",
            "std_msgs/ColorRGBA",
            "std_msgs/Header",
            "visualization_msgs/MeshFile",
            "visualization_msgs/UVCoordinate",
        ]
        .into_iter()
        .map(String::from)
        .collect();
        assert_eq!(deps, want);
        // Constants, comments, bounded and unbounded arrays.
        let d = dependencies(
            "uint8 A=1\n# Foo bar\n  Bar[3] b\nx/Y[<=2] y\nint32[] z\n",
            "p",
        );
        assert_eq!(
            d.into_iter().collect::<Vec<_>>(),
            vec!["p/Bar".to_string(), "x/Y".to_string()]
        );
    }

    #[test]
    fn odometry_definition_has_the_rosbag2_layout() {
        let text = full_text("nav_msgs/msg/Odometry").unwrap();
        let order: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix("MSG: "))
            .collect();
        assert_eq!(
            order,
            [
                "geometry_msgs/PoseWithCovariance",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
                "geometry_msgs/TwistWithCovariance",
                "geometry_msgs/Twist",
                "geometry_msgs/Vector3",
                "std_msgs/Header",
                "builtin_interfaces/Time",
            ]
        );
        // Each block: the previous text, a newline, the 80 '=' line, the MSG line.
        let blocks: Vec<&str> = text.split(&format!("\n{DELIMITER}\nMSG: ")).collect();
        assert_eq!(blocks.len(), 10);
        assert_eq!(blocks[0], msg_text("nav_msgs/Odometry").unwrap());
        assert_eq!(
            blocks[9],
            format!(
                "builtin_interfaces/Time\n{}",
                msg_text("builtin_interfaces/Time").unwrap()
            )
        );
        assert_eq!(DELIMITER.len(), 80);
    }
}
