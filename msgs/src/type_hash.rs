//! RIHS01 type hashes (REP 2011) of the wire types, the way `rosidl` computes them.
//!
//! ROS 2 (Iron and later) describes every interface type by a `type_description_interfaces`
//! `TypeDescription`: the type's own field list and, sorted by name, that of every type it
//! refers to, directly or not. Each field has a `FieldType` (`type_id`, `capacity`,
//! `string_capacity`, `nested_type_name`). The hash is `RIHS01_` and the SHA-256 of that
//! description written as Python's `json.dumps(..., separators=(", ", ": "))` writes it,
//! default values left out (`rosidl_generator_type_description.calculate_type_hash`).
//! An endpoint announces its type's hash in its DDS USER_DATA as `typehash=<hash>;`
//! (`rmw_dds_common::encode_type_hash_for_user_data_qos`); `ros2 topic info -v` prints it.
//!
//! The field lists come from the Rust types ([`crate::schema::layouts`]), whose agreement
//! with the `.msg` files is tested in `tests/interface_package.rs`. What a Rust type cannot
//! say is written down in [`OVERRIDES`], in `.msg` notation: a `byte` field (a u8 in Rust,
//! `FIELD_TYPE_BYTE` to rosidl), a bounded sequence (`[<=1]`), a bounded string
//! (`string<=256`). The few ros2-client types the project's processes also put on the wire
//! (`/rosout`, `/parameter_events`, `ros_discovery_info`) are described by private mirrors
//! here. A service's request and response are described as messages
//! (`rcl_interfaces/srv/GetParameters_Request`): in Jazzy, rmw_fastrtps gives a service's
//! request reader and response writer (and a client's) the hash of that message type.
//!
//! The unit tests compare the hashes with those of the ROS 2 Jazzy packages' `share/*.json`;
//! `tests/python/test_type_hash.py` compares the `formation_msgs` ones with what rosidl
//! computes from `msg/*.msg`.

use crate::schema::{layouts, Layout, SchemaError};
use crate::{
    builtin_interfaces, diagnostic_msgs, formation_msgs, geometry_msgs, nav_msgs, rcl_interfaces,
    rosgraph_msgs, sensor_msgs, std_msgs, visualization_msgs, RosMessage, RosService,
};
use serde::de::DeserializeOwned;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// `type_description_interfaces/FieldType`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldType {
    /// `FIELD_TYPE_*`: the element type, plus 48 for an array, 96 for a bounded sequence,
    /// 144 for an unbounded sequence.
    pub type_id: u8,
    /// Array length or sequence bound (0: none).
    pub capacity: u64,
    /// Bound of a bounded string (0: none).
    pub string_capacity: u64,
    /// `package/msg/Type` of a nested type, else empty.
    pub nested_type_name: String,
}

/// `type_description_interfaces/Field` (without the default value, which the hash leaves out).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// The field's name.
    pub name: String,
    /// Its type.
    pub field_type: FieldType,
}

/// `type_description_interfaces/IndividualTypeDescription`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IndividualTypeDescription {
    /// `package/msg/Type` (`package/srv/Service_Request` for a service part).
    pub type_name: String,
    /// Its fields, in order.
    pub fields: Vec<Field>,
}

/// `type_description_interfaces/TypeDescription`: a type and every type it refers to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TypeDescription {
    /// The type itself.
    pub type_description: IndividualTypeDescription,
    /// Every type it refers to, directly or not, sorted by name.
    pub referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

impl TypeDescription {
    /// The JSON text rosidl hashes: `json.dumps` with `separators=(", ", ": ")`, keys in
    /// message order, ASCII only, no default values.
    pub fn to_json(&self) -> String {
        let mut out = String::from("{\"type_description\": ");
        individual_json(&self.type_description, &mut out);
        out.push_str(", \"referenced_type_descriptions\": [");
        for (i, t) in self.referenced_type_descriptions.iter().enumerate() {
            if i > 0 {
                out.push_str(", ");
            }
            individual_json(t, &mut out);
        }
        out.push_str("]}");
        out
    }

    /// `RIHS01_` and the lowercase hex SHA-256 of [`TypeDescription::to_json`].
    pub fn hash(&self) -> String {
        let digest = Sha256::digest(self.to_json().as_bytes());
        let mut out = String::from("RIHS01_");
        for b in digest {
            let _ = write!(out, "{b:02x}");
        }
        out
    }
}

fn json_string(s: &str, out: &mut String) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if c.is_ascii() && !c.is_ascii_control() => out.push(c),
            c => {
                let mut units = [0u16; 2];
                for u in c.encode_utf16(&mut units) {
                    let _ = write!(out, "\\u{u:04x}");
                }
            }
        }
    }
    out.push('"');
}

fn individual_json(t: &IndividualTypeDescription, out: &mut String) {
    out.push_str("{\"type_name\": ");
    json_string(&t.type_name, out);
    out.push_str(", \"fields\": [");
    for (i, f) in t.fields.iter().enumerate() {
        if i > 0 {
            out.push_str(", ");
        }
        out.push_str("{\"name\": ");
        json_string(&f.name, out);
        let ft = &f.field_type;
        let _ = write!(
            out,
            ", \"type\": {{\"type_id\": {}, \"capacity\": {}, \"string_capacity\": {}, \"nested_type_name\": ",
            ft.type_id, ft.capacity, ft.string_capacity
        );
        json_string(&ft.nested_type_name, out);
        out.push_str("}}");
    }
    out.push_str("]}");
}

/// Fields whose ROS type the Rust type cannot show, in `.msg` notation:
/// `(package/msg/Type, field, type)`.
pub const OVERRIDES: &[(&str, &str, &str)] = &[
    ("diagnostic_msgs/msg/DiagnosticStatus", "level", "byte"),
    (
        "rcl_interfaces/msg/ParameterValue",
        "byte_array_value",
        "byte[]",
    ),
    (
        "rcl_interfaces/msg/ParameterDescriptor",
        "floating_point_range",
        "FloatingPointRange[<=1]",
    ),
    (
        "rcl_interfaces/msg/ParameterDescriptor",
        "integer_range",
        "IntegerRange[<=1]",
    ),
    (
        "rmw_dds_common/msg/NodeEntitiesInfo",
        "node_namespace",
        "string<=256",
    ),
    (
        "rmw_dds_common/msg/NodeEntitiesInfo",
        "node_name",
        "string<=256",
    ),
];

/// Mirrors of the ros2-client types the processes publish besides the project's own, for
/// their field lists only (`rcl_interfaces/msg/Log` on `/rosout`,
/// `rcl_interfaces/msg/ParameterEvent` on `/parameter_events`,
/// `rmw_dds_common/msg/ParticipantEntitiesInfo` on `ros_discovery_info`).
mod mirrors {
    use crate::builtin_interfaces::Time;
    use crate::rcl_interfaces::Parameter;
    use serde::Deserialize;

    macro_rules! mirror {
        ($ty:ident, $pkg:literal) => {
            impl crate::RosMessage for $ty {
                const PACKAGE: &'static str = $pkg;
                const NAME: &'static str = stringify!($ty);
            }
        };
    }

    /// `rcl_interfaces/msg/Log`.
    #[derive(Debug, Clone, serde::Serialize, Deserialize)]
    pub struct Log {
        pub stamp: Time,
        pub level: u8,
        pub name: String,
        pub msg: String,
        pub file: String,
        pub function: String,
        pub line: u32,
    }
    mirror!(Log, "rcl_interfaces");

    /// `rcl_interfaces/msg/ParameterEvent`.
    #[derive(Debug, Clone, serde::Serialize, Deserialize)]
    pub struct ParameterEvent {
        pub stamp: Time,
        pub node: String,
        pub new_parameters: Vec<Parameter>,
        pub changed_parameters: Vec<Parameter>,
        pub deleted_parameters: Vec<Parameter>,
    }
    mirror!(ParameterEvent, "rcl_interfaces");

    /// `rmw_dds_common/msg/Gid`.
    #[derive(Debug, Clone, serde::Serialize, Deserialize)]
    pub struct Gid {
        pub data: [u8; 16],
    }
    mirror!(Gid, "rmw_dds_common");

    /// `rmw_dds_common/msg/NodeEntitiesInfo` (the names are `string<=256`).
    #[derive(Debug, Clone, serde::Serialize, Deserialize)]
    pub struct NodeEntitiesInfo {
        pub node_namespace: String,
        pub node_name: String,
        pub reader_gid_seq: Vec<Gid>,
        pub writer_gid_seq: Vec<Gid>,
    }
    mirror!(NodeEntitiesInfo, "rmw_dds_common");

    /// `rmw_dds_common/msg/ParticipantEntitiesInfo`.
    #[derive(Debug, Clone, serde::Serialize, Deserialize)]
    pub struct ParticipantEntitiesInfo {
        pub gid: Gid,
        pub node_entities_info_seq: Vec<NodeEntitiesInfo>,
    }
    mirror!(ParticipantEntitiesInfo, "rmw_dds_common");
}

/// Every type known here: its field layouts (Rust names) and the ROS names of the Rust
/// structs.
struct Catalog {
    /// ROS name -> (Rust struct name, the layouts of it and everything nested in it).
    roots: BTreeMap<String, (&'static str, Vec<Layout>)>,
    /// Rust struct name -> ROS name.
    ros_names: BTreeMap<&'static str, String>,
}

impl Catalog {
    fn add<T: DeserializeOwned>(&mut self, ros_name: String) -> Result<(), SchemaError> {
        let found = layouts::<T>()?;
        let Some(rust) = found.first().map(|l| l.name) else {
            return Err(SchemaError(format!("{ros_name}: no layout")));
        };
        if let Some(other) = self.ros_names.insert(rust, ros_name.clone()) {
            if other != ros_name {
                return Err(SchemaError(format!(
                    "Rust struct {rust} is both {other} and {ros_name}"
                )));
            }
        }
        self.roots.insert(ros_name, (rust, found));
        Ok(())
    }

    fn message<M: RosMessage>(&mut self) -> Result<(), SchemaError> {
        self.add::<M>(M::ros_type_name())
    }

    fn service<S: RosService>(&mut self) -> Result<(), SchemaError> {
        let base = S::ros_type_name();
        self.add::<S::Request>(format!("{base}_Request"))?;
        self.add::<S::Response>(format!("{base}_Response"))
    }

    fn build() -> Result<Catalog, SchemaError> {
        use builtin_interfaces as bi;
        use diagnostic_msgs as dm;
        use formation_msgs as fm;
        use geometry_msgs as gm;
        use rcl_interfaces as rcl;
        use visualization_msgs as vm;
        let mut c = Catalog {
            roots: BTreeMap::new(),
            ros_names: BTreeMap::new(),
        };
        c.message::<bi::Time>()?;
        c.message::<bi::Duration>()?;
        c.message::<std_msgs::Header>()?;
        c.message::<std_msgs::ColorRGBA>()?;
        c.message::<gm::Vector3>()?;
        c.message::<gm::Point>()?;
        c.message::<gm::Quaternion>()?;
        c.message::<gm::Pose>()?;
        c.message::<gm::PoseStamped>()?;
        c.message::<gm::Transform>()?;
        c.message::<gm::TransformStamped>()?;
        c.message::<gm::Twist>()?;
        c.message::<gm::Wrench>()?;
        c.message::<gm::WrenchStamped>()?;
        c.message::<gm::PoseWithCovariance>()?;
        c.message::<gm::TwistWithCovariance>()?;
        c.message::<nav_msgs::Odometry>()?;
        c.message::<rosgraph_msgs::Clock>()?;
        c.message::<crate::tf2_msgs::TFMessage>()?;
        c.message::<vm::UVCoordinate>()?;
        c.message::<vm::MeshFile>()?;
        c.message::<vm::Marker>()?;
        c.message::<vm::MarkerArray>()?;
        c.message::<sensor_msgs::CompressedImage>()?;
        c.message::<dm::KeyValue>()?;
        c.message::<dm::DiagnosticStatus>()?;
        c.message::<dm::DiagnosticArray>()?;
        c.message::<rcl::ParameterValue>()?;
        c.message::<rcl::Parameter>()?;
        c.message::<rcl::FloatingPointRange>()?;
        c.message::<rcl::IntegerRange>()?;
        c.message::<rcl::ParameterDescriptor>()?;
        c.message::<rcl::SetParametersResult>()?;
        c.message::<rcl::ListParametersResult>()?;
        c.service::<rcl::ListParameters>()?;
        c.service::<rcl::GetParameters>()?;
        c.service::<rcl::GetParameterTypes>()?;
        c.service::<rcl::DescribeParameters>()?;
        c.service::<rcl::SetParameters>()?;
        c.service::<rcl::SetParametersAtomically>()?;
        c.message::<mirrors::Log>()?;
        c.message::<mirrors::ParameterEvent>()?;
        c.message::<mirrors::Gid>()?;
        c.message::<mirrors::NodeEntitiesInfo>()?;
        c.message::<mirrors::ParticipantEntitiesInfo>()?;
        c.message::<fm::AgentState>()?;
        c.message::<fm::AgentStates>()?;
        c.message::<fm::GradientTerm>()?;
        c.message::<fm::GradientTerms>()?;
        c.message::<fm::NodeStatus>()?;
        c.message::<fm::SafetyAction>()?;
        c.message::<fm::SafetyReport>()?;
        Ok(c)
    }

    fn ros_name(&self, rust: &str) -> Result<&str, SchemaError> {
        self.ros_names
            .get(rust)
            .map(String::as_str)
            .ok_or_else(|| SchemaError(format!("{rust}: not a known message type")))
    }

    fn individual(&self, layout: &Layout) -> Result<IndividualTypeDescription, SchemaError> {
        let type_name = self.ros_name(layout.name)?.to_string();
        let mut fields = Vec::with_capacity(layout.fields.len());
        for (ty, name) in &layout.fields {
            let ty = OVERRIDES
                .iter()
                .find(|(t, f, _)| *t == type_name && f == name)
                .map_or(ty.as_str(), |(_, _, msg_type)| msg_type);
            let field_type = field_type(ty, |nested| self.ros_name(nested).map(str::to_string))
                .map_err(|e| SchemaError(format!("{type_name}.{name}: {e}")))?;
            fields.push(Field {
                name: name.clone(),
                field_type,
            });
        }
        if fields.is_empty() {
            // rosidl gives an empty message this one member.
            fields.push(Field {
                name: "structure_needs_at_least_one_member".into(),
                field_type: field_type("uint8", |_| Ok(String::new()))?,
            });
        }
        Ok(IndividualTypeDescription { type_name, fields })
    }

    fn description(&self, ros_name: &str) -> Result<TypeDescription, SchemaError> {
        let (_, found) = self
            .roots
            .get(ros_name)
            .ok_or_else(|| SchemaError(format!("{ros_name}: not a known type")))?;
        let Some((own, nested)) = found.split_first() else {
            return Err(SchemaError(format!("{ros_name}: no layout")));
        };
        let mut referenced = nested
            .iter()
            .map(|l| self.individual(l))
            .collect::<Result<Vec<_>, _>>()?;
        referenced.sort_by(|a, b| a.type_name.cmp(&b.type_name));
        Ok(TypeDescription {
            type_description: self.individual(own)?,
            referenced_type_descriptions: referenced,
        })
    }
}

/// The `FieldType` of a `.msg` field type (`float64[6]`, `GradientTerm[]`, `byte`,
/// `string<=256`, `FloatingPointRange[<=1]`); `nested` gives the full name of a message
/// type.
pub fn field_type(
    ty: &str,
    nested: impl Fn(&str) -> Result<String, SchemaError>,
) -> Result<FieldType, SchemaError> {
    let bad = || SchemaError(format!("cannot read the field type {ty:?}"));
    let (base, offset, capacity) = match ty.split_once('[') {
        None => (ty, 0, 0),
        Some((base, rest)) => {
            let inner = rest.strip_suffix(']').ok_or_else(bad)?;
            if inner.is_empty() {
                (base, 144, 0)
            } else if let Some(n) = inner.strip_prefix("<=") {
                (base, 96, n.parse().map_err(|_| bad())?)
            } else {
                (base, 48, inner.parse().map_err(|_| bad())?)
            }
        }
    };
    let (element, string_capacity) = match base.split_once("<=") {
        Some((s, n)) => (s, n.parse().map_err(|_| bad())?),
        None => (base, 0),
    };
    let (id, nested_type_name) = match (element, string_capacity) {
        ("string", 0) => (17, String::new()),
        ("wstring", 0) => (18, String::new()),
        ("string", _) => (21, String::new()),
        ("wstring", _) => (22, String::new()),
        (_, 0) => match element {
            "int8" => (2, String::new()),
            "uint8" => (3, String::new()),
            "int16" => (4, String::new()),
            "uint16" => (5, String::new()),
            "int32" => (6, String::new()),
            "uint32" => (7, String::new()),
            "int64" => (8, String::new()),
            "uint64" => (9, String::new()),
            "float32" => (10, String::new()),
            "float64" => (11, String::new()),
            "char" => (13, String::new()),
            "bool" => (15, String::new()),
            "byte" => (16, String::new()),
            name => (1, nested(name)?),
        },
        _ => return Err(bad()),
    };
    Ok(FieldType {
        type_id: id + offset,
        capacity,
        string_capacity,
        nested_type_name,
    })
}

/// The `TypeDescription` of a known type, by its ROS name (`nav_msgs/msg/Odometry`,
/// `rcl_interfaces/srv/GetParameters_Request`).
pub fn description(ros_type_name: &str) -> Result<TypeDescription, SchemaError> {
    Catalog::build()?.description(ros_type_name)
}

/// The RIHS01 hash of a message type.
pub fn message_hash<M: RosMessage>() -> Result<String, SchemaError> {
    Ok(description(&M::ros_type_name())?.hash())
}

/// `(ROS name, RIHS01 hash)` of every type the project's endpoints carry: the standard and
/// `formation_msgs` messages, the parameter services' requests and responses, and the
/// ros2-client types (`/rosout`, `/parameter_events`, `ros_discovery_info`); sorted by name.
pub fn all_hashes() -> Result<Vec<(String, String)>, SchemaError> {
    let c = Catalog::build()?;
    c.roots
        .keys()
        .map(|name| Ok((name.clone(), c.description(name)?.hash())))
        .collect()
}

/// The DDS type name of a ROS type: `nav_msgs/msg/Odometry` -> `nav_msgs::msg::dds_::Odometry_`.
pub fn dds_type_name(ros_type_name: &str) -> String {
    match ros_type_name.rsplit_once('/') {
        Some((prefix, name)) => format!("{}::dds_::{name}_", prefix.replace('/', "::")),
        None => format!("{ros_type_name}_"),
    }
}

/// The USER_DATA QoS an endpoint announces its type hash in: `typehash=<hash>;`.
pub fn user_data(hash: &str) -> Vec<u8> {
    format!("typehash={hash};").into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// From the ROS 2 Jazzy packages' `share/<package>/<msg|srv>/<Type>.json` (`type_hashes`),
    /// as installed by the PyPI wheels of tests/python/requirements.txt. `tf2_msgs` has no
    /// wheel: its hash is checked against rosidl by tests/python/test_type_hash.py.
    const JAZZY: &[(&str, &str)] = &[
        (
            "builtin_interfaces/msg/Time",
            "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
        ),
        (
            "builtin_interfaces/msg/Duration",
            "RIHS01_e8d009f659816f758b75334ee1a9ca5b5c0b859843261f14c7f937349599d93b",
        ),
        (
            "std_msgs/msg/Header",
            "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
        ),
        (
            "std_msgs/msg/ColorRGBA",
            "RIHS01_77a7a5b9ae477306097665106e0413ba74440245b1f3d0c6d6405fe5c7813fe8",
        ),
        (
            "geometry_msgs/msg/Vector3",
            "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d",
        ),
        (
            "geometry_msgs/msg/Point",
            "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881",
        ),
        (
            "geometry_msgs/msg/Quaternion",
            "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684",
        ),
        (
            "geometry_msgs/msg/Pose",
            "RIHS01_d501954e9476cea2996984e812054b68026ae0bfae789d9a10b23daf35cc90fa",
        ),
        (
            "geometry_msgs/msg/PoseStamped",
            "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
        ),
        (
            "geometry_msgs/msg/Transform",
            "RIHS01_beb83fbe698636351461f6f35d1abb20010c43d55374d81bd041f1ba2581fddc",
        ),
        (
            "geometry_msgs/msg/TransformStamped",
            "RIHS01_0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206",
        ),
        (
            "geometry_msgs/msg/Twist",
            "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
        ),
        (
            "geometry_msgs/msg/Wrench",
            "RIHS01_018e8519d57c16adbe97c9fe1460ef21fec7e31bc541de3d653a35895677ce52",
        ),
        (
            "geometry_msgs/msg/WrenchStamped",
            "RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77",
        ),
        (
            "geometry_msgs/msg/PoseWithCovariance",
            "RIHS01_9a7c0fd234b7f45c6098745ecccd773ca1085670e64107135397aee31c02e1bb",
        ),
        (
            "geometry_msgs/msg/TwistWithCovariance",
            "RIHS01_49f574f033f095d8b6cd1beaca5ca7925e296e84af1716d16c89d38b059c8c18",
        ),
        (
            "nav_msgs/msg/Odometry",
            "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
        ),
        (
            "rosgraph_msgs/msg/Clock",
            "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
        ),
        (
            "visualization_msgs/msg/UVCoordinate",
            "RIHS01_f27f7ed21fe360c6066944f856b801a0c0d1e94e815b6886444b42d90b196a26",
        ),
        (
            "visualization_msgs/msg/MeshFile",
            "RIHS01_7710ece15a148fb7c9b546364cfb215bb06098087bd6394fe5b73a493508f8c4",
        ),
        (
            "visualization_msgs/msg/Marker",
            "RIHS01_45b13ccf791f225962bf74e746f9644518855d783a6f42ba0cc14fde2b4f3ce0",
        ),
        (
            "visualization_msgs/msg/MarkerArray",
            "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
        ),
        (
            "sensor_msgs/msg/CompressedImage",
            "RIHS01_15640771531571185e2efc8a100baf923961a4d15d5569652e6cb6691e8e371a",
        ),
        (
            "diagnostic_msgs/msg/KeyValue",
            "RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42",
        ),
        (
            "diagnostic_msgs/msg/DiagnosticStatus",
            "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4",
        ),
        (
            "diagnostic_msgs/msg/DiagnosticArray",
            "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
        ),
        (
            "rcl_interfaces/msg/ParameterValue",
            "RIHS01_115fc089a387e23c7ecd3525c9189c379109119d6ab82e8dfbde0fdf6a7f9b68",
        ),
        (
            "rcl_interfaces/msg/Parameter",
            "RIHS01_ddfe6442cffc462317adb5c92536a7b6dd55858c5c3e1e328165a6b73c2831af",
        ),
        (
            "rcl_interfaces/msg/FloatingPointRange",
            "RIHS01_e6af23a23c177fee5f3075c8b1e435162a9b63c863d78c06017460b49684262d",
        ),
        (
            "rcl_interfaces/msg/IntegerRange",
            "RIHS01_f7b7fdc0f65f07702e099218e13288c3963bcb9345bde78b560e6cd19800fc5a",
        ),
        (
            "rcl_interfaces/msg/ParameterDescriptor",
            "RIHS01_52175dbfda6c51153101d33d2a9da05743f66f02d5ab2ca9ec4709b46b73d704",
        ),
        (
            "rcl_interfaces/msg/SetParametersResult",
            "RIHS01_cfcc0fb0371ee5159b403960ef4300f8f9d2f1fd6117c8666b7f9654d528a9b1",
        ),
        (
            "rcl_interfaces/msg/ListParametersResult",
            "RIHS01_237ae3428413dcbcfb452b510c42355f3a2b021dc091afa3e18526d57022f1cd",
        ),
        (
            "rcl_interfaces/msg/Log",
            "RIHS01_e28ce254ca8abc06abf92773b74602cdbf116ed34fbaf294fb9f81da9f318eac",
        ),
        (
            "rcl_interfaces/msg/ParameterEvent",
            "RIHS01_043e627780fcad87a22d225bc2a037361dba713fca6a6b9f4b869a5aa0393204",
        ),
        (
            "rmw_dds_common/msg/Gid",
            "RIHS01_ab6f21cfbb0a6dbb837161e1110c2051a2850ed9f9c53944d7115d9bcebedf71",
        ),
        (
            "rmw_dds_common/msg/NodeEntitiesInfo",
            "RIHS01_8ffef65ee2d088c63b1e8fcd31e800ba9fc8dbe0ee15ca60d1676de5218087a7",
        ),
        (
            "rmw_dds_common/msg/ParticipantEntitiesInfo",
            "RIHS01_91a0593bacdcc50ea9bdcf849a938b128412cc1ea821245c663bcd26f83c295e",
        ),
        (
            "rcl_interfaces/srv/ListParameters_Request",
            "RIHS01_a1b0b5d6b967a5b8ac5bc8563c3ea678f349e312a6a4967227c5a96bc5ce38df",
        ),
        (
            "rcl_interfaces/srv/ListParameters_Response",
            "RIHS01_31b937b82de3612426be79f231e386259f97e8dc843e3f2845288b4bfa296bdd",
        ),
        (
            "rcl_interfaces/srv/GetParameters_Request",
            "RIHS01_135a9e1c3d7cebef792f6687d7ddf99949b21a0bd9a320d863a9110a3f5cf4d6",
        ),
        (
            "rcl_interfaces/srv/GetParameters_Response",
            "RIHS01_9fa773b46e39cc5d02db6224d8fd520bb9caeeffc2b27c96c1e59431baba9f2a",
        ),
        (
            "rcl_interfaces/srv/GetParameterTypes_Request",
            "RIHS01_87d7ec5ef545d4daa289d500025d31fb2437bc8b8365ca367161c4dac4be33fd",
        ),
        (
            "rcl_interfaces/srv/GetParameterTypes_Response",
            "RIHS01_ac1335dce67c478e669434f6ac2fbff34fcd529580f272d3006785ba8b54e47f",
        ),
        (
            "rcl_interfaces/srv/DescribeParameters_Request",
            "RIHS01_05dd1c2bc87dec2627105c8070d6f9725c781a4f2ab852975bf105462b82b644",
        ),
        (
            "rcl_interfaces/srv/DescribeParameters_Response",
            "RIHS01_ad6747319613c6131589e062e095b469a46cc764f7d0f12a001a49e6cd893995",
        ),
        (
            "rcl_interfaces/srv/SetParameters_Request",
            "RIHS01_130d46386b7e84ea9ecf60608a4d83cbe5e5cb7c6cc5b712b7a4e3a6c254e932",
        ),
        (
            "rcl_interfaces/srv/SetParameters_Response",
            "RIHS01_7a0e8140a0b8d98308fa81a5403a766e610af29a239caf54b7553227906fc266",
        ),
        (
            "rcl_interfaces/srv/SetParametersAtomically_Request",
            "RIHS01_db0bd950ed5ed867a0e90b225e44dea382d762c0762ff3e0ee842190042a59e5",
        ),
        (
            "rcl_interfaces/srv/SetParametersAtomically_Response",
            "RIHS01_31b1a38c5b0b9d893ee24da45f69638f4561c78461d82d52750f429b534502b8",
        ),
    ];

    #[test]
    fn standard_types_hash_like_ros2_jazzy() {
        let ours: BTreeMap<String, String> = all_hashes().unwrap().into_iter().collect();
        let mut wrong = Vec::new();
        for (name, want) in JAZZY {
            match ours.get(*name) {
                Some(got) if got == want => {}
                got => wrong.push(format!("{name}: {got:?}, Jazzy {want}")),
            }
        }
        assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    }

    #[test]
    fn every_known_type_is_hashed() {
        let all = all_hashes().unwrap();
        // Every standard type of JAZZY, plus TFMessage and the seven formation_msgs types.
        assert_eq!(all.len(), JAZZY.len() + 1 + 7);
        for (name, hash) in &all {
            assert!(
                hash.starts_with("RIHS01_") && hash.len() == 7 + 64,
                "{name}: {hash}"
            );
        }
    }

    /// The description of a small type, field by field, as it appears in Jazzy's
    /// `geometry_msgs/msg/Pose.json` (`type_description_msg`, default values removed).
    #[test]
    fn pose_description_json_is_rosidl_s() {
        let json = description("geometry_msgs/msg/Pose").unwrap().to_json();
        let f = |name: &str, id: u8, nested: &str| {
            format!("{{\"name\": \"{name}\", \"type\": {{\"type_id\": {id}, \"capacity\": 0, \"string_capacity\": 0, \"nested_type_name\": \"{nested}\"}}}}")
        };
        let xyz = [f("x", 11, ""), f("y", 11, ""), f("z", 11, "")].join(", ");
        let want = format!(
            "{{\"type_description\": {{\"type_name\": \"geometry_msgs/msg/Pose\", \"fields\": [{}, {}]}}, \
             \"referenced_type_descriptions\": [{{\"type_name\": \"geometry_msgs/msg/Point\", \"fields\": [{xyz}]}}, \
             {{\"type_name\": \"geometry_msgs/msg/Quaternion\", \"fields\": [{xyz}, {}]}}]}}",
            f("position", 1, "geometry_msgs/msg/Point"),
            f("orientation", 1, "geometry_msgs/msg/Quaternion"),
            f("w", 11, ""),
        );
        assert_eq!(json, want);
    }

    #[test]
    fn field_types_in_msg_notation() {
        let none = |n: &str| Err(SchemaError(format!("no {n}")));
        let ft = |t: &str| field_type(t, |n| Ok(format!("p/msg/{n}"))).unwrap();
        let id = |t: &str| ft(t).type_id;
        assert_eq!(id("float64"), 11);
        assert_eq!((id("float64[6]"), ft("float64[6]").capacity), (59, 6));
        assert_eq!(id("uint8[12]"), 51);
        assert_eq!(id("byte[]"), 160);
        assert_eq!(id("string[]"), 161);
        let bounded = ft("Range[<=1]");
        assert_eq!(
            (
                bounded.type_id,
                bounded.capacity,
                bounded.nested_type_name.as_str()
            ),
            (97, 1, "p/msg/Range")
        );
        let s = ft("string<=256");
        assert_eq!((s.type_id, s.string_capacity), (21, 256));
        assert_eq!(id("GradientTerm[]"), 145);
        assert!(field_type("Unknown", none).is_err());
        assert!(field_type("float64[x]", none).is_err());
        assert!(field_type("float64[3", none).is_err());
    }

    #[test]
    fn formation_msgs_refer_to_their_nested_types() {
        let d = description("formation_msgs/msg/AgentStates").unwrap();
        let names: Vec<&str> = d
            .referenced_type_descriptions
            .iter()
            .map(|t| t.type_name.as_str())
            .collect();
        assert_eq!(
            names,
            [
                "builtin_interfaces/msg/Time",
                "formation_msgs/msg/AgentState",
                "std_msgs/msg/Header"
            ]
        );
        let controller = &d.referenced_type_descriptions[1].fields[6];
        assert_eq!(controller.name, "controller");
        assert_eq!(
            (
                controller.field_type.type_id,
                controller.field_type.capacity
            ),
            (51, 12)
        );
    }

    #[test]
    fn dds_names_and_user_data() {
        assert_eq!(
            dds_type_name("nav_msgs/msg/Odometry"),
            "nav_msgs::msg::dds_::Odometry_"
        );
        assert_eq!(
            dds_type_name("rcl_interfaces/srv/GetParameters_Request"),
            "rcl_interfaces::srv::dds_::GetParameters_Request_"
        );
        assert_eq!(user_data("RIHS01_ab"), b"typehash=RIHS01_ab;".to_vec());
    }

    #[test]
    fn json_strings_are_escaped_like_python() {
        let mut out = String::new();
        json_string("a\"b\\c\u{e9}\u{1F600}", &mut out);
        assert_eq!(out, "\"a\\\"b\\\\c\\u00e9\\ud83d\\ude00\"");
    }
}
