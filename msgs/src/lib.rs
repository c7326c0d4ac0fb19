//! Wire types of the distributed formation controller.
//!
//! Every type here is a plain serde struct whose field order is its CDR layout, with the ROS 2
//! type name it travels under ([`RosMessage`]). Standard ROS 2 types are used wherever one
//! exists (`nav_msgs/Odometry`, `geometry_msgs/WrenchStamped`, `rosgraph_msgs/Clock`, ...), so
//! stock `ros2 topic echo` decodes them. The custom ones live in [`formation_msgs`]; this crate
//! directory is also the ROS 2 interface package `formation_msgs` (`package.xml`,
//! `CMakeLists.txt`, `msg/*.msg`), and a test checks that the `.msg` files and the Rust types
//! agree field by field (see [`schema`]).
//!
//! No middleware here: the `ros_shell` crate puts these on DDS.
//!
//! Why one file of this size: one module per ROS 2 package, each a list of plain structs with
//! their ROS 2 names, read as one table of what travels on the wire.
//! They are not ros2-client's `builtin_interfaces`/`rcl_interfaces` on purpose: this crate has no
//! middleware dependency, and ros2-client's copies lack the ROS 2 names ([`RosMessage`]) and the
//! `Default` and `PartialEq` that the nodes and the tests use (docs/decisions/0001-poll-loop.md).

use serde::{de::DeserializeOwned, Serialize};

pub mod schema;
pub mod type_hash;

/// A message type with its ROS 2 name (`PACKAGE/msg/NAME`).
pub trait RosMessage:
    Serialize + DeserializeOwned + Clone + std::fmt::Debug + Send + 'static
{
    /// ROS 2 package, e.g. `"geometry_msgs"`.
    const PACKAGE: &'static str;
    /// Message name inside the package, e.g. `"WrenchStamped"`.
    const NAME: &'static str;

    /// `package/msg/Name`, the form `ros2 topic list -t` prints.
    fn ros_type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }
}

/// A ROS 2 service type (`PACKAGE/srv/NAME`) with its request and response messages.
pub trait RosService {
    /// ROS 2 package, e.g. `"rcl_interfaces"`.
    const PACKAGE: &'static str;
    /// Service name inside the package, e.g. `"GetParameters"`.
    const NAME: &'static str;
    type Request: Serialize + DeserializeOwned + Clone + std::fmt::Debug + Send + 'static;
    type Response: Serialize + DeserializeOwned + Clone + std::fmt::Debug + Send + 'static;

    /// `package/srv/Name`, the form `ros2 service list -t` prints.
    fn ros_type_name() -> String {
        format!("{}/srv/{}", Self::PACKAGE, Self::NAME)
    }
}

macro_rules! ros_message {
    ($ty:ty, $pkg:literal, $name:literal) => {
        impl $crate::RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
    };
}

/// Fixed-size `float64[N]` arrays longer than serde's built-in 32 (the 6x6 covariances).
/// Serialized as a tuple: in CDR a fixed array has no length prefix.
pub mod big_array {
    use serde::de::{Deserializer, Error, SeqAccess, Visitor};
    use serde::ser::{SerializeTuple, Serializer};
    use std::fmt;

    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for x in v {
            t.serialize_element(x)?;
        }
        t.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        struct V<const N: usize>;
        impl<'de, const N: usize> Visitor<'de> for V<N> {
            type Value = [f64; N];
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "an array of {N} float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; N], A::Error> {
                let mut out = [0.0; N];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| A::Error::invalid_length(i, &self))?;
                }
                Ok(out)
            }
        }
        d.deserialize_tuple(N, V::<N>)
    }
}

/// `builtin_interfaces`
pub mod builtin_interfaces {
    use serde::{Deserialize, Serialize};

    /// `builtin_interfaces/Time`: seconds and nanoseconds.
    #[derive(
        Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
    )]
    pub struct Time {
        pub sec: i32,
        pub nanosec: u32,
    }
    ros_message!(Time, "builtin_interfaces", "Time");

    impl Time {
        /// From integer nanoseconds since the epoch of the clock (exact).
        pub fn from_nanos(ns: u64) -> Time {
            Time {
                sec: (ns / 1_000_000_000) as i32,
                nanosec: (ns % 1_000_000_000) as u32,
            }
        }
        /// Integer nanoseconds (exact); `None` for negative times.
        pub fn to_nanos(self) -> Option<u64> {
            if self.sec < 0 {
                None
            } else {
                Some(self.sec as u64 * 1_000_000_000 + self.nanosec as u64)
            }
        }
        /// Seconds as f64 (for display).
        pub fn as_secs_f64(self) -> f64 {
            self.sec as f64 + self.nanosec as f64 * 1e-9
        }
    }
    /// `builtin_interfaces/Duration`
    #[derive(
        Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
    )]
    pub struct Duration {
        pub sec: i32,
        pub nanosec: u32,
    }
    ros_message!(Duration, "builtin_interfaces", "Duration");
}

/// `std_msgs`
pub mod std_msgs {
    use super::builtin_interfaces::Time;
    use serde::de::{self, Deserializer, Visitor};
    use serde::{Deserialize, Serialize};
    use std::borrow::Cow;

    /// `std_msgs/Header`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Header {
        pub stamp: Time,
        /// A `string` on the wire. [`WORLD`], the frame of every header this project writes,
        /// is decoded without an allocation: an agent decodes N headers a tick in
        /// `/world/states`, and a `String` each was about 4 % of all CPU at 64 agents
        /// (docs/benchmarks.md, "The cost of a sample").
        #[serde(deserialize_with = "frame_id")]
        pub frame_id: Cow<'static, str>,
    }
    ros_message!(Header, "std_msgs", "Header");

    /// The name of the inertial frame, in which the world states every pose.
    pub const WORLD: &str = "world";

    /// Decodes a frame name, borrowing [`WORLD`] instead of copying it.
    fn frame_id<'de, D: Deserializer<'de>>(d: D) -> Result<Cow<'static, str>, D::Error> {
        struct FrameId;
        impl Visitor<'_> for FrameId {
            type Value = Cow<'static, str>;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str("a frame name")
            }
            fn visit_str<E: de::Error>(self, s: &str) -> Result<Self::Value, E> {
                Ok(if s == WORLD {
                    Cow::Borrowed(WORLD)
                } else {
                    Cow::Owned(s.to_owned())
                })
            }
        }
        d.deserialize_string(FrameId)
    }

    #[cfg(test)]
    mod tests {
        use super::*;
        use serde::de::value::{Error, StrDeserializer};

        #[test]
        fn the_world_frame_is_decoded_without_a_copy_and_any_other_as_given() {
            let world = frame_id(StrDeserializer::<Error>::new("world")).unwrap();
            assert!(matches!(world, Cow::Borrowed(WORLD)));
            for other in ["map", "", "world ", "World"] {
                let got = frame_id(StrDeserializer::<Error>::new(other)).unwrap();
                assert!(
                    matches!(&got, Cow::Owned(s) if s == other),
                    "{other:?}: {got:?}"
                );
            }
        }
    }

    /// `std_msgs/ColorRGBA` (components in 0..1).
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct ColorRGBA {
        pub r: f32,
        pub g: f32,
        pub b: f32,
        pub a: f32,
    }
    ros_message!(ColorRGBA, "std_msgs", "ColorRGBA");
}

/// `geometry_msgs`
pub mod geometry_msgs {
    use super::std_msgs::Header;
    use serde::{Deserialize, Serialize};

    /// `geometry_msgs/Vector3`
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Vector3 {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }
    ros_message!(Vector3, "geometry_msgs", "Vector3");

    /// `geometry_msgs/Point`
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Point {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }
    ros_message!(Point, "geometry_msgs", "Point");

    /// `geometry_msgs/Quaternion` (the ROS default is the identity, w = 1).
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
    pub struct Quaternion {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }
    ros_message!(Quaternion, "geometry_msgs", "Quaternion");

    impl Default for Quaternion {
        fn default() -> Self {
            Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }
        }
    }

    /// `geometry_msgs/Pose`
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Pose {
        pub position: Point,
        pub orientation: Quaternion,
    }
    ros_message!(Pose, "geometry_msgs", "Pose");

    /// `geometry_msgs/PoseStamped`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct PoseStamped {
        pub header: Header,
        pub pose: Pose,
    }
    ros_message!(PoseStamped, "geometry_msgs", "PoseStamped");

    /// `geometry_msgs/Transform`
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Transform {
        pub translation: Vector3,
        pub rotation: Quaternion,
    }
    ros_message!(Transform, "geometry_msgs", "Transform");

    /// `geometry_msgs/TransformStamped`: the pose of `child_frame_id` in `header.frame_id`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct TransformStamped {
        pub header: Header,
        pub child_frame_id: String,
        pub transform: Transform,
    }
    ros_message!(TransformStamped, "geometry_msgs", "TransformStamped");

    /// `geometry_msgs/Twist`
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Twist {
        pub linear: Vector3,
        pub angular: Vector3,
    }
    ros_message!(Twist, "geometry_msgs", "Twist");

    /// `geometry_msgs/Wrench`: force [N] and torque [N m].
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Wrench {
        pub force: Vector3,
        pub torque: Vector3,
    }
    ros_message!(Wrench, "geometry_msgs", "Wrench");

    /// `geometry_msgs/WrenchStamped`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct WrenchStamped {
        pub header: Header,
        pub wrench: Wrench,
    }
    ros_message!(WrenchStamped, "geometry_msgs", "WrenchStamped");

    /// `geometry_msgs/PoseWithCovariance` (row-major 6x6 covariance of x, y, z, rot x, rot y, rot z).
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
    pub struct PoseWithCovariance {
        pub pose: Pose,
        #[serde(with = "crate::big_array")]
        pub covariance: [f64; 36],
    }
    ros_message!(PoseWithCovariance, "geometry_msgs", "PoseWithCovariance");

    impl Default for PoseWithCovariance {
        fn default() -> Self {
            PoseWithCovariance {
                pose: Pose::default(),
                covariance: [0.0; 36],
            }
        }
    }

    /// `geometry_msgs/TwistWithCovariance`
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
    pub struct TwistWithCovariance {
        pub twist: Twist,
        #[serde(with = "crate::big_array")]
        pub covariance: [f64; 36],
    }
    ros_message!(TwistWithCovariance, "geometry_msgs", "TwistWithCovariance");

    impl Default for TwistWithCovariance {
        fn default() -> Self {
            TwistWithCovariance {
                twist: Twist::default(),
                covariance: [0.0; 36],
            }
        }
    }
}

/// `nav_msgs`
pub mod nav_msgs {
    use super::geometry_msgs::{PoseWithCovariance, TwistWithCovariance};
    use super::std_msgs::Header;
    use serde::{Deserialize, Serialize};

    /// `nav_msgs/Odometry`: pose in `header.frame_id`, twist in `child_frame_id` (body frame).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Odometry {
        pub header: Header,
        pub child_frame_id: String,
        pub pose: PoseWithCovariance,
        pub twist: TwistWithCovariance,
    }
    ros_message!(Odometry, "nav_msgs", "Odometry");
}

/// `rosgraph_msgs`
pub mod rosgraph_msgs {
    use super::builtin_interfaces::Time;
    use serde::{Deserialize, Serialize};

    /// `rosgraph_msgs/Clock`: the simulation time, on `/clock`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Clock {
        pub clock: Time,
    }
    ros_message!(Clock, "rosgraph_msgs", "Clock");
}

/// `tf2_msgs`
pub mod tf2_msgs {
    use super::geometry_msgs::TransformStamped;
    use serde::{Deserialize, Serialize};

    /// `tf2_msgs/TFMessage`: what `/tf` carries.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct TFMessage {
        pub transforms: Vec<TransformStamped>,
    }
    ros_message!(TFMessage, "tf2_msgs", "TFMessage");
}

/// `visualization_msgs` (Jazzy layout: with the texture, UV and mesh-file fields).
pub mod visualization_msgs {
    use super::builtin_interfaces::Duration;
    use super::geometry_msgs::{Point, Pose, Vector3};
    use super::sensor_msgs::CompressedImage;
    use super::std_msgs::{ColorRGBA, Header};
    use serde::{Deserialize, Serialize};

    /// `visualization_msgs/UVCoordinate`
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct UVCoordinate {
        pub u: f32,
        pub v: f32,
    }
    ros_message!(UVCoordinate, "visualization_msgs", "UVCoordinate");

    /// `visualization_msgs/MeshFile`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct MeshFile {
        pub filename: String,
        pub data: Vec<u8>,
    }
    ros_message!(MeshFile, "visualization_msgs", "MeshFile");

    /// `visualization_msgs/Marker`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Marker {
        pub header: Header,
        pub ns: String,
        pub id: i32,
        pub r#type: i32,
        pub action: i32,
        pub pose: Pose,
        pub scale: Vector3,
        pub color: ColorRGBA,
        pub lifetime: Duration,
        pub frame_locked: bool,
        pub points: Vec<Point>,
        pub colors: Vec<ColorRGBA>,
        pub texture_resource: String,
        pub texture: CompressedImage,
        pub uv_coordinates: Vec<UVCoordinate>,
        pub text: String,
        pub mesh_resource: String,
        pub mesh_file: MeshFile,
        pub mesh_use_embedded_materials: bool,
    }
    ros_message!(Marker, "visualization_msgs", "Marker");

    impl Marker {
        pub const ARROW: i32 = 0;
        pub const CUBE: i32 = 1;
        pub const SPHERE: i32 = 2;
        pub const CYLINDER: i32 = 3;
        pub const LINE_STRIP: i32 = 4;
        pub const LINE_LIST: i32 = 5;
        pub const TEXT_VIEW_FACING: i32 = 9;
        pub const ADD: i32 = 0;
        pub const DELETE: i32 = 2;
        pub const DELETEALL: i32 = 3;
    }

    /// `visualization_msgs/MarkerArray`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct MarkerArray {
        pub markers: Vec<Marker>,
    }
    ros_message!(MarkerArray, "visualization_msgs", "MarkerArray");
}

/// `sensor_msgs` (only what `visualization_msgs/Marker` embeds).
pub mod sensor_msgs {
    use super::std_msgs::Header;
    use serde::{Deserialize, Serialize};

    /// `sensor_msgs/CompressedImage`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct CompressedImage {
        pub header: Header,
        pub format: String,
        pub data: Vec<u8>,
    }
    ros_message!(CompressedImage, "sensor_msgs", "CompressedImage");
}

/// `diagnostic_msgs`
pub mod diagnostic_msgs {
    use super::std_msgs::Header;
    use serde::{Deserialize, Serialize};

    /// `diagnostic_msgs/KeyValue`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct KeyValue {
        pub key: String,
        pub value: String,
    }
    ros_message!(KeyValue, "diagnostic_msgs", "KeyValue");

    /// `diagnostic_msgs/DiagnosticStatus` (`level` is a ROS `byte`: one octet on the wire).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct DiagnosticStatus {
        pub level: u8,
        pub name: String,
        pub message: String,
        pub hardware_id: String,
        pub values: Vec<KeyValue>,
    }
    ros_message!(DiagnosticStatus, "diagnostic_msgs", "DiagnosticStatus");

    impl DiagnosticStatus {
        pub const OK: u8 = 0;
        pub const WARN: u8 = 1;
        pub const ERROR: u8 = 2;
        pub const STALE: u8 = 3;
    }

    /// `diagnostic_msgs/DiagnosticArray`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct DiagnosticArray {
        pub header: Header,
        pub status: Vec<DiagnosticStatus>,
    }
    ros_message!(DiagnosticArray, "diagnostic_msgs", "DiagnosticArray");
}

/// `rcl_interfaces`: the parameter messages and services (every ROS 2 node's
/// `~/list_parameters`, `~/get_parameters`, ...).
pub mod rcl_interfaces {
    use serde::{Deserialize, Serialize};

    /// `rcl_interfaces/ParameterType` constants.
    pub mod parameter_type {
        pub const NOT_SET: u8 = 0;
        pub const BOOL: u8 = 1;
        pub const INTEGER: u8 = 2;
        pub const DOUBLE: u8 = 3;
        pub const STRING: u8 = 4;
        pub const BYTE_ARRAY: u8 = 5;
        pub const BOOL_ARRAY: u8 = 6;
        pub const INTEGER_ARRAY: u8 = 7;
        pub const DOUBLE_ARRAY: u8 = 8;
        pub const STRING_ARRAY: u8 = 9;

        /// The name `ros2 param describe` prints for a type.
        pub fn name(t: u8) -> &'static str {
            match t {
                NOT_SET => "not set",
                BOOL => "boolean",
                INTEGER => "integer",
                DOUBLE => "double",
                STRING => "string",
                BYTE_ARRAY => "byte array",
                BOOL_ARRAY => "boolean array",
                INTEGER_ARRAY => "integer array",
                DOUBLE_ARRAY => "double array",
                STRING_ARRAY => "string array",
                _ => "unknown",
            }
        }
    }

    /// `rcl_interfaces/ParameterValue`: `type` says which field holds the value.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct ParameterValue {
        pub r#type: u8,
        pub bool_value: bool,
        pub integer_value: i64,
        pub double_value: f64,
        pub string_value: String,
        pub byte_array_value: Vec<u8>,
        pub bool_array_value: Vec<bool>,
        pub integer_array_value: Vec<i64>,
        pub double_array_value: Vec<f64>,
        pub string_array_value: Vec<String>,
    }
    ros_message!(ParameterValue, "rcl_interfaces", "ParameterValue");

    /// `rcl_interfaces/Parameter`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Parameter {
        pub name: String,
        pub value: ParameterValue,
    }
    ros_message!(Parameter, "rcl_interfaces", "Parameter");

    /// `rcl_interfaces/FloatingPointRange`
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct FloatingPointRange {
        pub from_value: f64,
        pub to_value: f64,
        pub step: f64,
    }
    ros_message!(FloatingPointRange, "rcl_interfaces", "FloatingPointRange");

    /// `rcl_interfaces/IntegerRange`
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct IntegerRange {
        pub from_value: i64,
        pub to_value: i64,
        pub step: u64,
    }
    ros_message!(IntegerRange, "rcl_interfaces", "IntegerRange");

    /// `rcl_interfaces/ParameterDescriptor` (the ranges are bounded sequences `[<=1]`,
    /// which CDR encodes as plain sequences).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct ParameterDescriptor {
        pub name: String,
        pub r#type: u8,
        pub description: String,
        pub additional_constraints: String,
        pub read_only: bool,
        pub dynamic_typing: bool,
        pub floating_point_range: Vec<FloatingPointRange>,
        pub integer_range: Vec<IntegerRange>,
    }
    ros_message!(ParameterDescriptor, "rcl_interfaces", "ParameterDescriptor");

    /// `rcl_interfaces/SetParametersResult`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct SetParametersResult {
        pub successful: bool,
        pub reason: String,
    }
    ros_message!(SetParametersResult, "rcl_interfaces", "SetParametersResult");

    /// `rcl_interfaces/ListParametersResult`
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct ListParametersResult {
        pub names: Vec<String>,
        pub prefixes: Vec<String>,
    }
    ros_message!(
        ListParametersResult,
        "rcl_interfaces",
        "ListParametersResult"
    );

    macro_rules! service {
        ($srv:ident, $name:literal, $req:ident, $resp:ident) => {
            #[doc = concat!("`rcl_interfaces/srv/", $name, "`")]
            pub struct $srv;
            impl $crate::RosService for $srv {
                const PACKAGE: &'static str = "rcl_interfaces";
                const NAME: &'static str = $name;
                type Request = $req;
                type Response = $resp;
            }
        };
    }

    /// `rcl_interfaces/srv/ListParameters` request (`depth` 0 = recursive).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct ListParametersRequest {
        pub prefixes: Vec<String>,
        pub depth: u64,
    }
    impl ListParametersRequest {
        pub const DEPTH_RECURSIVE: u64 = 0;
    }
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct ListParametersResponse {
        pub result: ListParametersResult,
    }
    service!(
        ListParameters,
        "ListParameters",
        ListParametersRequest,
        ListParametersResponse
    );

    /// `rcl_interfaces/srv/GetParameters` request.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct GetParametersRequest {
        pub names: Vec<String>,
    }
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct GetParametersResponse {
        pub values: Vec<ParameterValue>,
    }
    service!(
        GetParameters,
        "GetParameters",
        GetParametersRequest,
        GetParametersResponse
    );

    /// `rcl_interfaces/srv/GetParameterTypes` request.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct GetParameterTypesRequest {
        pub names: Vec<String>,
    }
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct GetParameterTypesResponse {
        pub types: Vec<u8>,
    }
    service!(
        GetParameterTypes,
        "GetParameterTypes",
        GetParameterTypesRequest,
        GetParameterTypesResponse
    );

    /// `rcl_interfaces/srv/DescribeParameters` request.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct DescribeParametersRequest {
        pub names: Vec<String>,
    }
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct DescribeParametersResponse {
        pub descriptors: Vec<ParameterDescriptor>,
    }
    service!(
        DescribeParameters,
        "DescribeParameters",
        DescribeParametersRequest,
        DescribeParametersResponse
    );

    /// `rcl_interfaces/srv/SetParameters` request.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct SetParametersRequest {
        pub parameters: Vec<Parameter>,
    }
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct SetParametersResponse {
        pub results: Vec<SetParametersResult>,
    }
    service!(
        SetParameters,
        "SetParameters",
        SetParametersRequest,
        SetParametersResponse
    );

    /// `rcl_interfaces/srv/SetParametersAtomically` request (same as SetParameters').
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct SetParametersAtomicallyRequest {
        pub parameters: Vec<Parameter>,
    }
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct SetParametersAtomicallyResponse {
        pub result: SetParametersResult,
    }
    service!(
        SetParametersAtomically,
        "SetParametersAtomically",
        SetParametersAtomicallyRequest,
        SetParametersAtomicallyResponse
    );
}

/// The custom interface package `formation_msgs` (`msg/*.msg` beside this crate).
pub mod formation_msgs {
    use super::std_msgs::Header;
    use serde::{Deserialize, Serialize};

    /// `formation_msgs/AgentState`: the exact state of one agent at a tick (see `msg/AgentState.msg`).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct AgentState {
        pub header: Header,
        pub tick: u64,
        pub id: u32,
        /// `[px, py, pz, phi, theta, psi]`
        pub x: [f64; 6],
        /// `[vx, vy, vz, wx, wy, wz]`, angular velocity in the inertial frame
        pub v: [f64; 6],
        /// The agent's controller is in the loop (false: lost, the world holds the body on the
        /// fail-safe wrench).
        pub active: bool,
        /// GUID prefix of the process whose u_i and gradient terms are accepted (zero: none yet).
        pub controller: [u8; 12],
    }
    ros_message!(AgentState, "formation_msgs", "AgentState");

    /// `formation_msgs/AgentStates`: every agent's state at a tick, in scenario order (see
    /// `msg/AgentStates.msg`).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct AgentStates {
        pub header: Header,
        pub tick: u64,
        pub states: Vec<AgentState>,
    }
    ros_message!(AgentStates, "formation_msgs", "AgentStates");

    /// `formation_msgs/GradientTerm`: `grad_{x_target} phi_source`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct GradientTerm {
        pub target: u32,
        pub grad: [f64; 6],
    }
    ros_message!(GradientTerm, "formation_msgs", "GradientTerm");

    /// `formation_msgs/GradientTerms`: everything agent `source` computed at `tick`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct GradientTerms {
        pub header: Header,
        pub tick: u64,
        pub source: u32,
        pub terms: Vec<GradientTerm>,
    }
    ros_message!(GradientTerms, "formation_msgs", "GradientTerms");

    /// `formation_msgs/NodeStatus`: life cycle of a node (see `msg/NodeStatus.msg`).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct NodeStatus {
        pub header: Header,
        pub node: String,
        pub id: u32,
        pub state: u8,
        pub tick: u64,
        pub message: String,
        pub clock: u8,
    }
    ros_message!(NodeStatus, "formation_msgs", "NodeStatus");

    /// `formation_msgs/SafetyAction`: one tick where an agent's safety layer acted (see
    /// `msg/SafetyAction.msg`).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct SafetyAction {
        pub tick: u64,
        pub lambda_force: f64,
        pub lambda_torque: f64,
        pub force_limit: u8,
        pub force_limit_index: u32,
        pub torque_limit: u8,
        pub torque_limit_index: u32,
        pub certified: bool,
        pub saturated: bool,
    }
    ros_message!(SafetyAction, "formation_msgs", "SafetyAction");

    /// `formation_msgs/SafetyReport`: everything one agent's safety layer did in a run (see
    /// `msg/SafetyReport.msg`).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct SafetyReport {
        pub header: Header,
        pub id: u32,
        pub ticks: u64,
        pub actions: Vec<SafetyAction>,
    }
    ros_message!(SafetyReport, "formation_msgs", "SafetyReport");

    impl NodeStatus {
        pub const STARTING: u8 = 0;
        pub const READY: u8 = 1;
        pub const RUNNING: u8 = 2;
        pub const DONE: u8 = 3;
        pub const FAILED: u8 = 4;
        pub const CLOCK_UNSET: u8 = 0;
        pub const CLOCK_LOCKSTEP: u8 = 1;
        pub const CLOCK_REALTIME: u8 = 2;

        /// The constant's name for `state`, for logs.
        pub fn state_name(state: u8) -> &'static str {
            match state {
                Self::STARTING => "STARTING",
                Self::READY => "READY",
                Self::RUNNING => "RUNNING",
                Self::DONE => "DONE",
                Self::FAILED => "FAILED",
                _ => "UNKNOWN",
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::builtin_interfaces::Time;
    use super::*;

    #[test]
    fn time_nanos_round_trip_is_exact() {
        for ns in [
            0u64,
            1,
            999_999_999,
            1_000_000_000,
            30_000_000_000,
            12_345_678_901,
        ] {
            assert_eq!(Time::from_nanos(ns).to_nanos(), Some(ns));
        }
        assert_eq!(
            Time {
                sec: -1,
                nanosec: 0
            }
            .to_nanos(),
            None
        );
    }

    #[test]
    fn type_names() {
        assert_eq!(nav_msgs::Odometry::ros_type_name(), "nav_msgs/msg/Odometry");
        assert_eq!(
            formation_msgs::GradientTerms::ros_type_name(),
            "formation_msgs/msg/GradientTerms"
        );
    }
}
