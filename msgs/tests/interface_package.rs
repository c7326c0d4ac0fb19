//! The ROS 2 interface package in `msgs/` (`msg/*.msg`) and the Rust types agree field by field,
//! and the standard types match their ROS 2 Jazzy definitions.

use formation_msgs::formation_msgs::{
    AgentState, AgentStates, GradientTerm, GradientTerms, NodeStatus, SafetyAction, SafetyReport,
};
use formation_msgs::schema::{fields, msg_fields};
use formation_msgs::{
    builtin_interfaces, diagnostic_msgs as dm, geometry_msgs as gm, nav_msgs,
    rcl_interfaces as rcl, rosgraph_msgs, sensor_msgs, std_msgs, tf2_msgs,
    visualization_msgs as vm, RosMessage, RosService,
};
use serde::Serialize;
use std::path::Path;

fn check<T: Serialize + RosMessage>(value: &T, msg_text: &str) {
    let rust = fields(value).unwrap_or_else(|e| panic!("{}: {e}", T::ros_type_name()));
    let msg = msg_fields(msg_text);
    assert_eq!(
        rust,
        msg,
        "{}: Rust fields (left) differ from the .msg definition (right)",
        T::ros_type_name()
    );
}

/// Like [`check`], for a request or response of a service (`part` = "request" / "response").
fn check_srv_part<T: Serialize>(value: &T, srv: &str, part: &str, text: &str) {
    let rust = fields(value).unwrap_or_else(|e| panic!("{srv} {part}: {e}"));
    let msg = msg_fields(text);
    assert_eq!(
        rust, msg,
        "{srv} {part}: Rust fields (left) differ from the .srv definition (right)"
    );
}

/// A `.srv` text (`request --- response`) against a service's two Rust types.
fn check_srv<S: RosService>(req: &S::Request, resp: &S::Response, srv_text: &str) {
    let (a, b) = srv_text.split_once("---").expect("a .srv has ---");
    let name = S::ros_type_name();
    check_srv_part(req, &name, "request", a);
    check_srv_part(resp, &name, "response", b);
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
    check(
        &AgentStates {
            header: header(),
            states: vec![AgentState {
                header: header(),
                ..Default::default()
            }],
            ..Default::default()
        },
        &pkg_file("msg/AgentStates.msg"),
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
    check(&SafetyAction::default(), &pkg_file("msg/SafetyAction.msg"));
    check(
        &SafetyReport {
            header: header(),
            actions: vec![SafetyAction::default()],
            ..Default::default()
        },
        &pkg_file("msg/SafetyReport.msg"),
    );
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
            ("CLOCK_UNSET".to_string(), NodeStatus::CLOCK_UNSET),
            ("CLOCK_LOCKSTEP".to_string(), NodeStatus::CLOCK_LOCKSTEP),
            ("CLOCK_REALTIME".to_string(), NodeStatus::CLOCK_REALTIME),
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
            "AgentStates.msg",
            "GradientTerm.msg",
            "GradientTerms.msg",
            "NodeStatus.msg",
            "SafetyAction.msg",
            "SafetyReport.msg"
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

/// The visualisation, diagnostics and tf types against Jazzy (`byte` written as `uint8`, its
/// wire form).
#[test]
fn visualisation_and_diagnostics_messages_match_ros2_jazzy() {
    check(
        &builtin_interfaces::Duration::default(),
        "int32 sec\nuint32 nanosec",
    );
    check(
        &std_msgs::ColorRGBA::default(),
        "float32 r\nfloat32 g\nfloat32 b\nfloat32 a",
    );
    check(
        &gm::Transform::default(),
        "Vector3 translation\nQuaternion rotation",
    );
    check(
        &gm::TransformStamped::default(),
        "std_msgs/Header header\nstring child_frame_id\nTransform transform",
    );
    check(
        &tf2_msgs::TFMessage {
            transforms: vec![gm::TransformStamped::default()],
        },
        "geometry_msgs/TransformStamped[] transforms",
    );
    check(
        &sensor_msgs::CompressedImage {
            data: vec![0],
            ..Default::default()
        },
        "std_msgs/Header header\nstring format\nuint8[] data",
    );
    check(&vm::UVCoordinate::default(), "float32 u\nfloat32 v");
    check(
        &vm::MeshFile {
            data: vec![0],
            ..Default::default()
        },
        "string filename\nuint8[] data",
    );
    let marker = vm::Marker {
        points: vec![gm::Point::default()],
        colors: vec![std_msgs::ColorRGBA::default()],
        uv_coordinates: vec![vm::UVCoordinate::default()],
        ..Default::default()
    };
    check(
        &marker,
        "int32 ARROW=0\nint32 DELETEALL=3\n\
         std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
         geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
         builtin_interfaces/Duration lifetime\nbool frame_locked\n\
         geometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\n\
         string texture_resource\nsensor_msgs/CompressedImage texture\n\
         UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n\
         MeshFile mesh_file\nbool mesh_use_embedded_materials",
    );
    check(
        &vm::MarkerArray {
            markers: vec![marker],
        },
        "Marker[] markers",
    );
    check(&dm::KeyValue::default(), "string key\nstring value");
    let status = dm::DiagnosticStatus {
        values: vec![dm::KeyValue::default()],
        ..Default::default()
    };
    check(
        &status,
        "byte OK=0\nuint8 level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values",
    );
    check(
        &dm::DiagnosticArray {
            header: header(),
            status: vec![status],
        },
        "std_msgs/Header header\nDiagnosticStatus[] status",
    );
}

/// The parameter messages and services against Jazzy's `rcl_interfaces`.
#[test]
fn parameter_interfaces_match_ros2_jazzy() {
    let value = rcl::ParameterValue {
        byte_array_value: vec![0],
        bool_array_value: vec![false],
        integer_array_value: vec![0],
        double_array_value: vec![0.0],
        string_array_value: vec![String::new()],
        ..Default::default()
    };
    check(
        &value,
        "uint8 type\nbool bool_value\nint64 integer_value\nfloat64 double_value\n\
         string string_value\nuint8[] byte_array_value\nbool[] bool_array_value\n\
         int64[] integer_array_value\nfloat64[] double_array_value\nstring[] string_array_value",
    );
    let param = rcl::Parameter {
        name: "k".into(),
        value: value.clone(),
    };
    check(&param, "string name\nParameterValue value");
    check(
        &rcl::FloatingPointRange::default(),
        "float64 from_value\nfloat64 to_value\nfloat64 step",
    );
    check(
        &rcl::IntegerRange::default(),
        "int64 from_value\nint64 to_value\nuint64 step",
    );
    let descriptor = rcl::ParameterDescriptor {
        floating_point_range: vec![rcl::FloatingPointRange::default()],
        integer_range: vec![rcl::IntegerRange::default()],
        ..Default::default()
    };
    check(
        &descriptor,
        "string name\nuint8 type\nstring description\nstring additional_constraints\n\
         bool read_only false\nbool dynamic_typing false\n\
         FloatingPointRange[] floating_point_range\nIntegerRange[] integer_range",
    );
    let set_result = rcl::SetParametersResult::default();
    check(&set_result, "bool successful\nstring reason");
    let names = vec!["k".to_string()];
    let list_result = rcl::ListParametersResult {
        names: names.clone(),
        prefixes: names.clone(),
    };
    check(&list_result, "string[] names\nstring[] prefixes");
    check_srv::<rcl::ListParameters>(
        &rcl::ListParametersRequest {
            prefixes: names.clone(),
            depth: 0,
        },
        &rcl::ListParametersResponse {
            result: list_result,
        },
        "uint64 DEPTH_RECURSIVE=0\nstring[] prefixes\nuint64 depth\n---\nListParametersResult result",
    );
    check_srv::<rcl::GetParameters>(
        &rcl::GetParametersRequest {
            names: names.clone(),
        },
        &rcl::GetParametersResponse {
            values: vec![value],
        },
        "string[] names\n---\nParameterValue[] values",
    );
    check_srv::<rcl::GetParameterTypes>(
        &rcl::GetParameterTypesRequest {
            names: names.clone(),
        },
        &rcl::GetParameterTypesResponse { types: vec![3] },
        "string[] names\n---\nuint8[] types",
    );
    check_srv::<rcl::DescribeParameters>(
        &rcl::DescribeParametersRequest {
            names: names.clone(),
        },
        &rcl::DescribeParametersResponse {
            descriptors: vec![descriptor],
        },
        "string[] names\n---\nParameterDescriptor[] descriptors",
    );
    check_srv::<rcl::SetParameters>(
        &rcl::SetParametersRequest {
            parameters: vec![param.clone()],
        },
        &rcl::SetParametersResponse {
            results: vec![set_result.clone()],
        },
        "Parameter[] parameters\n---\nSetParametersResult[] results",
    );
    check_srv::<rcl::SetParametersAtomically>(
        &rcl::SetParametersAtomicallyRequest {
            parameters: vec![param],
        },
        &rcl::SetParametersAtomicallyResponse { result: set_result },
        "Parameter[] parameters\n---\nSetParametersResult result",
    );
    assert_eq!(
        rcl::GetParameters::ros_type_name(),
        "rcl_interfaces/srv/GetParameters"
    );
}
