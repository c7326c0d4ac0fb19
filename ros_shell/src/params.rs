//! ROS 2 parameters of a node, and the six parameter services every ROS 2 node offers
//! (`~/list_parameters`, `~/get_parameters`, `~/get_parameter_types`, `~/describe_parameters`,
//! `~/set_parameters`, `~/set_parameters_atomically`), served on ros2-client's service API
//! with the `rcl_interfaces` types of `formation_msgs` (ros2-client's own parameter services
//! need its Spinner, which the nodes do not run: see docs/distributed.md).
//!
//! Each parameter has a [`Kind`] that says who may change it:
//!
//! * [`Kind::Scenario`]: a mirror of the scenario file (gains, masses, rates of the run). The
//!   file is the one source of the physics and the controller, shared by every node of a run,
//!   so an override at start-up must equal it (else the node refuses to start, naming both
//!   values) and `set_parameters` refuses any change.
//! * [`Kind::Startup`]: node settings (timeouts, `use_sim_time`): a flag or an override at
//!   start-up sets them (validated); read-only while running.
//! * [`Kind::Runtime`]: settings that are safe to change during a run, because nothing the
//!   controller computes depends on them (the visualisation rates of `/world`): validated and
//!   applied at once.
//!
//! `set_parameters` answers every refused change with `successful = false` and a reason.
//!
//! Why one file of this size: the store, its three kinds of parameter and the six services that
//! expose it are one contract (what `ros2 param` may read and change); see
//! docs/decisions/0001-poll-loop.md for why ros2-client's own services do not serve it.

use crate::ros_args::Override;
use anyhow::{anyhow, Result};
use formation_msgs::rcl_interfaces::{
    self as rcl, parameter_type as pt, ListParametersRequest, ListParametersResult, Parameter,
    ParameterDescriptor, ParameterValue, SetParametersResult,
};
use std::collections::BTreeMap;
use std::fmt;

/// A parameter value (the `rcl_interfaces/ParameterValue` variants).
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
    ByteArray(Vec<u8>),
    BoolArray(Vec<bool>),
    IntegerArray(Vec<i64>),
    DoubleArray(Vec<f64>),
    StringArray(Vec<String>),
}

impl Value {
    /// The `rcl_interfaces/ParameterType` constant.
    pub fn type_id(&self) -> u8 {
        match self {
            Value::Bool(_) => pt::BOOL,
            Value::Integer(_) => pt::INTEGER,
            Value::Double(_) => pt::DOUBLE,
            Value::String(_) => pt::STRING,
            Value::ByteArray(_) => pt::BYTE_ARRAY,
            Value::BoolArray(_) => pt::BOOL_ARRAY,
            Value::IntegerArray(_) => pt::INTEGER_ARRAY,
            Value::DoubleArray(_) => pt::DOUBLE_ARRAY,
            Value::StringArray(_) => pt::STRING_ARRAY,
        }
    }

    /// The wire form.
    pub fn to_msg(&self) -> ParameterValue {
        let mut m = ParameterValue {
            r#type: self.type_id(),
            ..Default::default()
        };
        match self {
            Value::Bool(b) => m.bool_value = *b,
            Value::Integer(i) => m.integer_value = *i,
            Value::Double(d) => m.double_value = *d,
            Value::String(s) => m.string_value = s.clone(),
            Value::ByteArray(v) => m.byte_array_value = v.clone(),
            Value::BoolArray(v) => m.bool_array_value = v.clone(),
            Value::IntegerArray(v) => m.integer_array_value = v.clone(),
            Value::DoubleArray(v) => m.double_array_value = v.clone(),
            Value::StringArray(v) => m.string_array_value = v.clone(),
        }
        m
    }

    /// From the wire form; `None` for `PARAMETER_NOT_SET` or an unknown type.
    pub fn from_msg(m: &ParameterValue) -> Option<Value> {
        Some(match m.r#type {
            pt::BOOL => Value::Bool(m.bool_value),
            pt::INTEGER => Value::Integer(m.integer_value),
            pt::DOUBLE => Value::Double(m.double_value),
            pt::STRING => Value::String(m.string_value.clone()),
            pt::BYTE_ARRAY => Value::ByteArray(m.byte_array_value.clone()),
            pt::BOOL_ARRAY => Value::BoolArray(m.bool_array_value.clone()),
            pt::INTEGER_ARRAY => Value::IntegerArray(m.integer_array_value.clone()),
            pt::DOUBLE_ARRAY => Value::DoubleArray(m.double_array_value.clone()),
            pt::STRING_ARRAY => Value::StringArray(m.string_array_value.clone()),
            _ => return None,
        })
    }

    /// A YAML value of a parameter file or `-p` (scalars and homogeneous sequences).
    pub fn from_yaml(v: &serde_yaml_ng::Value) -> Result<Value, String> {
        use serde_yaml_ng::Value as Y;
        let scalar = |v: &Y| -> Result<Value, String> {
            match v {
                Y::Bool(b) => Ok(Value::Bool(*b)),
                Y::Number(n) => {
                    if let Some(i) = n.as_i64() {
                        Ok(Value::Integer(i))
                    } else {
                        n.as_f64()
                            .map(Value::Double)
                            .ok_or_else(|| format!("{n} is out of range"))
                    }
                }
                Y::String(s) => Ok(Value::String(s.clone())),
                Y::Null => Err("no value".into()),
                other => Err(format!("{other:?} is not a parameter value")),
            }
        };
        match v {
            Y::Sequence(items) => {
                let vals: Vec<Value> = items.iter().map(scalar).collect::<Result<_, _>>()?;
                let all = |t: u8| vals.iter().all(|v| v.type_id() == t);
                if vals.is_empty() {
                    // The type of an empty list is unknowable; rcl rejects it too.
                    return Err("an empty list has no parameter type".into());
                }
                if all(pt::BOOL) {
                    Ok(Value::BoolArray(
                        vals.iter()
                            .map(|v| matches!(v, Value::Bool(true)))
                            .collect(),
                    ))
                } else if all(pt::INTEGER) {
                    Ok(Value::IntegerArray(
                        vals.iter()
                            .map(|v| match v {
                                Value::Integer(i) => *i,
                                _ => 0,
                            })
                            .collect(),
                    ))
                } else if vals.iter().all(|v| v.as_f64().is_some()) {
                    Ok(Value::DoubleArray(
                        vals.iter().map(|v| v.as_f64().unwrap()).collect(),
                    ))
                } else if all(pt::STRING) {
                    Ok(Value::StringArray(
                        vals.iter()
                            .map(|v| match v {
                                Value::String(s) => s.clone(),
                                _ => String::new(),
                            })
                            .collect(),
                    ))
                } else {
                    Err("a list must hold values of one type".into())
                }
            }
            other => scalar(other),
        }
    }

    /// The value of `-p NAME:=VALUE`: YAML (`true`, `60`, `60.0`, `[1, 2]`), else the text as a
    /// string; an empty value is the empty string.
    pub fn from_yaml_text(text: &str) -> Result<Value> {
        if text.trim().is_empty() {
            return Ok(Value::String(String::new()));
        }
        match serde_yaml_ng::from_str::<serde_yaml_ng::Value>(text) {
            Ok(serde_yaml_ng::Value::Mapping(_)) | Err(_) => Ok(Value::String(text.to_string())),
            Ok(y) => Value::from_yaml(&y).map_err(|e| anyhow!("{e}")),
        }
    }

    /// A double, or an integer read as a double.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Double(d) => Some(*d),
            Value::Integer(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// This value as type `ty`, where that loses nothing: integers are accepted for doubles
    /// (`-p k:=60` for a double `k`), integer arrays for double arrays.
    fn coerce(&self, ty: u8) -> Option<Value> {
        if self.type_id() == ty {
            return Some(self.clone());
        }
        match (self, ty) {
            (Value::Integer(i), pt::DOUBLE) => Some(Value::Double(*i as f64)),
            (Value::IntegerArray(v), pt::DOUBLE_ARRAY) => {
                Some(Value::DoubleArray(v.iter().map(|&i| i as f64).collect()))
            }
            _ => None,
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fn list<T: fmt::Display>(f: &mut fmt::Formatter<'_>, v: &[T]) -> fmt::Result {
            f.write_str("[")?;
            for (i, x) in v.iter().enumerate() {
                if i > 0 {
                    f.write_str(", ")?;
                }
                write!(f, "{x}")?;
            }
            f.write_str("]")
        }
        match self {
            Value::Bool(b) => write!(f, "{b}"),
            Value::Integer(i) => write!(f, "{i}"),
            Value::Double(d) => write!(f, "{d:?}"),
            Value::String(s) => write!(f, "{s:?}"),
            Value::ByteArray(v) => list(f, v),
            Value::BoolArray(v) => list(f, v),
            Value::IntegerArray(v) => list(f, v),
            Value::DoubleArray(v) => {
                let s: Vec<String> = v.iter().map(|d| format!("{d:?}")).collect();
                list(f, &s)
            }
            Value::StringArray(v) => {
                let s: Vec<String> = v.iter().map(|d| format!("{d:?}")).collect();
                list(f, &s)
            }
        }
    }
}

/// Who may change a parameter (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A mirror of the scenario file: an override must equal it; read-only.
    Scenario,
    /// Set at start-up (flag or override); read-only while running.
    Startup,
    /// Changeable while running.
    Runtime,
}

/// Extra validation of a value (beyond its type and range).
pub type Check = fn(&Value) -> Result<(), String>;

/// One declared parameter.
#[derive(Debug, Clone)]
pub struct Param {
    pub name: String,
    pub value: Value,
    pub description: String,
    /// Free text for `ParameterDescriptor.additional_constraints`.
    pub constraints: String,
    pub kind: Kind,
    /// Inclusive range of a double or integer parameter.
    pub range: Option<(f64, f64)>,
    pub check: Option<Check>,
}

impl Param {
    fn new(kind: Kind, name: &str, value: Value, description: &str) -> Param {
        Param {
            name: name.to_string(),
            value,
            description: description.to_string(),
            constraints: String::new(),
            kind,
            range: None,
            check: None,
        }
    }
    /// A mirror of the scenario file.
    pub fn scenario(name: &str, value: Value, description: &str) -> Param {
        let mut p = Param::new(Kind::Scenario, name, value, description);
        p.constraints =
            "seeded from the scenario file; read-only (edit the scenario: every node of a run reads the same file)"
                .into();
        p
    }
    /// A start-up setting.
    pub fn startup(name: &str, value: Value, description: &str) -> Param {
        let mut p = Param::new(Kind::Startup, name, value, description);
        p.constraints =
            "set at start-up (flag, --ros-args -p, --params-file); read-only while running".into();
        p
    }
    /// A setting that may change while running.
    pub fn runtime(name: &str, value: Value, description: &str) -> Param {
        Param::new(Kind::Runtime, name, value, description)
    }
    /// An inclusive range (doubles and integers).
    pub fn range(mut self, lo: f64, hi: f64) -> Param {
        self.range = Some((lo, hi));
        let r = format!("in [{lo}, {hi}]");
        self.constraints = if self.constraints.is_empty() {
            r
        } else {
            format!("{r}; {}", self.constraints)
        };
        self
    }
    /// An extra check, with its description for `additional_constraints`.
    pub fn check(mut self, check: Check, what: &str) -> Param {
        self.check = Some(check);
        self.constraints = if self.constraints.is_empty() {
            what.to_string()
        } else {
            format!("{what}; {}", self.constraints)
        };
        self
    }

    fn descriptor(&self) -> ParameterDescriptor {
        let ty = self.value.type_id();
        let mut d = ParameterDescriptor {
            name: self.name.clone(),
            r#type: ty,
            description: self.description.clone(),
            additional_constraints: self.constraints.clone(),
            read_only: self.kind != Kind::Runtime,
            dynamic_typing: false,
            ..Default::default()
        };
        if let Some((lo, hi)) = self.range {
            if ty == pt::DOUBLE {
                d.floating_point_range = vec![rcl::FloatingPointRange {
                    from_value: lo,
                    to_value: hi,
                    step: 0.0,
                }];
            } else if ty == pt::INTEGER {
                d.integer_range = vec![rcl::IntegerRange {
                    from_value: lo as i64,
                    to_value: hi as i64,
                    step: 0,
                }];
            }
        }
        d
    }

    /// `v` converted to this parameter's type and checked, or why not.
    fn validate(&self, v: &Value) -> Result<Value, String> {
        let ty = self.value.type_id();
        let v = v.coerce(ty).ok_or_else(|| {
            format!(
                "wrong type: {} is a {}, not a {}",
                self.name,
                pt::name(ty),
                pt::name(v.type_id())
            )
        })?;
        if let (Some((lo, hi)), Some(x)) = (self.range, v.as_f64()) {
            if !(lo..=hi).contains(&x) {
                return Err(format!("{} = {v} is outside [{lo}, {hi}]", self.name));
            }
        }
        if let Some(check) = self.check {
            check(&v).map_err(|e| format!("{}: {e}", self.name))?;
        }
        Ok(v)
    }
}

/// `use_sim_time` may only be true: every stamp the nodes publish is simulation time (the
/// tick's time, the same as `/clock`), whatever the clock mode.
pub fn use_sim_time() -> Param {
    Param::startup(
        "use_sim_time",
        Value::Bool(true),
        "Every stamp this node publishes is simulation time (tick * control_period, as on /clock)",
    )
    .check(
        |v| match v {
            Value::Bool(true) => Ok(()),
            _ => Err("must be true: the formation nodes keep simulation time by construction (their stamps are tick times, the same as /clock), in both clock modes".into()),
        },
        "must be true",
    )
}

/// The parameters of one node.
#[derive(Debug, Clone)]
pub struct ParamStore {
    node: String,
    params: BTreeMap<String, Param>,
    generation: u64,
}

impl ParamStore {
    /// An empty store for node `fqn` (used in messages).
    pub fn new(fqn: &str) -> ParamStore {
        ParamStore {
            node: fqn.to_string(),
            params: BTreeMap::new(),
            generation: 0,
        }
    }

    pub fn node(&self) -> &str {
        &self.node
    }

    /// Declares (or re-declares) a parameter.
    pub fn declare(&mut self, p: Param) {
        self.params.insert(p.name.clone(), p);
    }

    /// Every parameter, by name.
    pub fn iter(&self) -> impl Iterator<Item = &Param> {
        self.params.values()
    }

    /// Applies start-up overrides (parameter files, then `-p`). An override of an undeclared
    /// parameter is ignored (returned, for a warning), as rcl does; an invalid one, or one that
    /// contradicts the scenario, is an error that names the parameter, both values and where
    /// the override came from.
    pub fn apply_overrides(&mut self, overrides: &[Override]) -> Result<Vec<String>, String> {
        let mut ignored = Vec::new();
        for o in overrides {
            let Some(p) = self.params.get_mut(&o.name) else {
                ignored.push(format!(
                    "{}:={} ({}): {} has no such parameter; ignored",
                    o.name, o.value, o.source, self.node
                ));
                continue;
            };
            let v = p
                .validate(&o.value)
                .map_err(|e| format!("{}:={} ({}): {e}", o.name, o.value, o.source))?;
            if p.kind == Kind::Scenario && v != p.value {
                return Err(format!(
                    "{}:={} ({}) differs from the scenario's {}: {} takes it from the scenario \
                     file, which every node of a run shares; edit the file instead",
                    o.name, v, o.source, p.value, self.node
                ));
            }
            p.value = v;
        }
        self.generation += 1;
        Ok(ignored)
    }

    /// The value of a parameter.
    pub fn get(&self, name: &str) -> Option<&Value> {
        self.params.get(name).map(|p| &p.value)
    }

    /// A declared double (or integer) parameter.
    ///
    /// # Panics
    /// If `name` is not declared with a number type (a programming error).
    pub fn f64(&self, name: &str) -> f64 {
        self.get(name)
            .and_then(Value::as_f64)
            .unwrap_or_else(|| panic!("{}: no number parameter {name}", self.node))
    }

    /// A declared integer parameter (panics like [`ParamStore::f64`]).
    pub fn i64(&self, name: &str) -> i64 {
        match self.get(name) {
            Some(Value::Integer(i)) => *i,
            _ => panic!("{}: no integer parameter {name}", self.node),
        }
    }

    /// Incremented whenever a value changes (so loops can cache what they derive).
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// `~/list_parameters`, with rclcpp's prefix and depth rules.
    pub fn list(&self, req: &ListParametersRequest) -> ListParametersResult {
        let depth = req.depth;
        let dots = |s: &str| s.matches('.').count() as u64;
        let mut out = ListParametersResult::default();
        for name in self.params.keys() {
            let all = req.prefixes.is_empty()
                && (depth == ListParametersRequest::DEPTH_RECURSIVE || dots(name) < depth);
            let by_prefix = req.prefixes.iter().any(|p| {
                name == p
                    || name.strip_prefix(&format!("{p}.")).is_some_and(|rest| {
                        depth == ListParametersRequest::DEPTH_RECURSIVE || dots(rest) < depth
                    })
            });
            if all || by_prefix {
                out.names.push(name.clone());
                if let Some((pre, _)) = name.rsplit_once('.') {
                    if !out.prefixes.iter().any(|p| p == pre) {
                        out.prefixes.push(pre.to_string());
                    }
                }
            }
        }
        out
    }

    /// `~/get_parameters`: `PARAMETER_NOT_SET` for an unknown name (as rclpy).
    pub fn get_values(&self, names: &[String]) -> Vec<ParameterValue> {
        names
            .iter()
            .map(|n| {
                self.params
                    .get(n)
                    .map(|p| p.value.to_msg())
                    .unwrap_or_default()
            })
            .collect()
    }

    /// `~/get_parameter_types`: `PARAMETER_NOT_SET` for an unknown name.
    pub fn types(&self, names: &[String]) -> Vec<u8> {
        names
            .iter()
            .map(|n| {
                self.params
                    .get(n)
                    .map_or(pt::NOT_SET, |p| p.value.type_id())
            })
            .collect()
    }

    /// `~/describe_parameters`: a `PARAMETER_NOT_SET` descriptor for an unknown name.
    pub fn describe(&self, names: &[String]) -> Vec<ParameterDescriptor> {
        names
            .iter()
            .map(|n| match self.params.get(n) {
                Some(p) => p.descriptor(),
                None => ParameterDescriptor {
                    name: n.clone(),
                    description: format!("{} has no parameter {n}", self.node),
                    ..Default::default()
                },
            })
            .collect()
    }

    /// Whether one change may be made now, and the value it would set.
    fn check_set(&self, p: &Parameter) -> Result<Value, String> {
        let Some(param) = self.params.get(&p.name) else {
            return Err(format!("{} has no parameter {}", self.node, p.name));
        };
        let Some(v) = Value::from_msg(&p.value) else {
            return Err(format!(
                "{}: parameters of {} cannot be undeclared",
                p.name, self.node
            ));
        };
        match param.kind {
            Kind::Scenario => Err(format!(
                "{} is read-only: it is seeded from the scenario file (every node of a run shares \
                 it, and a lockstep run must reproduce `formation simulate`); edit the scenario \
                 and start a new run",
                p.name
            )),
            Kind::Startup => Err(format!(
                "{} is read-only while the node runs: set it at start-up (--ros-args -p {}:=VALUE \
                 or a --params-file)",
                p.name, p.name
            )),
            Kind::Runtime => param.validate(&v),
        }
    }

    /// `~/set_parameters`: each change on its own.
    pub fn set(&mut self, params: &[Parameter]) -> Vec<SetParametersResult> {
        params
            .iter()
            .map(|p| match self.check_set(p) {
                Ok(v) => {
                    log::info!("{}: parameter {} set to {v}", self.node, p.name);
                    self.params.get_mut(&p.name).unwrap().value = v;
                    self.generation += 1;
                    SetParametersResult {
                        successful: true,
                        reason: String::new(),
                    }
                }
                Err(reason) => SetParametersResult {
                    successful: false,
                    reason,
                },
            })
            .collect()
    }

    /// `~/set_parameters_atomically`: all changes or none.
    pub fn set_atomically(&mut self, params: &[Parameter]) -> SetParametersResult {
        let mut values = Vec::new();
        for p in params {
            match self.check_set(p) {
                Ok(v) => values.push((p.name.clone(), v)),
                Err(reason) => {
                    return SetParametersResult {
                        successful: false,
                        reason,
                    }
                }
            }
        }
        for (name, v) in values {
            log::info!("{}: parameter {name} set to {v}", self.node);
            self.params.get_mut(&name).unwrap().value = v;
        }
        self.generation += 1;
        SetParametersResult {
            successful: true,
            reason: String::new(),
        }
    }
}

pub mod server {
    //! The six parameter services of a node on ros2-client's service API.
    use super::ParamStore;
    use crate::qos;
    use anyhow::{anyhow, Result};
    use formation_msgs::rcl_interfaces as rcl;
    use formation_msgs::RosService;
    use ros2_client::dds::rustdds::mio1;
    use ros2_client::{Message, Name, Node, Server, ServiceMapping, ServiceTypeName};
    use serde::{de::DeserializeOwned, Deserialize, Serialize};

    /// A serde type as a ros2-client [`Message`] (the orphan rule keeps `formation_msgs`
    /// free of ros2-client).
    #[derive(Debug, Clone, Serialize, Deserialize)]
    #[serde(transparent)]
    pub struct Wire<T>(pub T);
    impl<T: Serialize + DeserializeOwned> Message for Wire<T> {}

    type Srv<S> = Server<Wire<<S as RosService>::Request>, Wire<<S as RosService>::Response>>;

    /// The servers, registered with a mio poll.
    pub struct ParamServer {
        list: Srv<rcl::ListParameters>,
        get: Srv<rcl::GetParameters>,
        types: Srv<rcl::GetParameterTypes>,
        describe: Srv<rcl::DescribeParameters>,
        set: Srv<rcl::SetParameters>,
        set_atomically: Srv<rcl::SetParametersAtomically>,
    }

    fn server<S: RosService>(node: &mut Node, fqn: &str, leaf: &str) -> Result<Srv<S>> {
        let name = Name::new(fqn, leaf).map_err(|e| anyhow!("service name {fqn}/{leaf}: {e:?}"))?;
        // Enhanced: the RPC-over-DDS mapping of rmw_fastrtps (Jazzy's default RMW) and of
        // ros2-client's own clients.
        node.create_server(
            ServiceMapping::Enhanced,
            &name,
            &ServiceTypeName::new(S::PACKAGE, S::NAME),
            qos::services(),
            qos::services(),
        )
        .map_err(|e| anyhow!("cannot create service {fqn}/{leaf}: {e:?}"))
    }

    impl ParamServer {
        /// The services `<fqn>/list_parameters` etc. on `node`, woken through `registry`
        /// with tokens `first_token ..= first_token + 5`.
        pub fn new(
            node: &mut Node,
            fqn: &str,
            registry: &mio1::Registry,
            first_token: usize,
        ) -> Result<ParamServer> {
            let mut s = ParamServer {
                list: server::<rcl::ListParameters>(node, fqn, "list_parameters")?,
                get: server::<rcl::GetParameters>(node, fqn, "get_parameters")?,
                types: server::<rcl::GetParameterTypes>(node, fqn, "get_parameter_types")?,
                describe: server::<rcl::DescribeParameters>(node, fqn, "describe_parameters")?,
                set: server::<rcl::SetParameters>(node, fqn, "set_parameters")?,
                set_atomically: server::<rcl::SetParametersAtomically>(
                    node,
                    fqn,
                    "set_parameters_atomically",
                )?,
            };
            let r = mio1::Interest::READABLE;
            let t = |i| mio1::Token(first_token + i);
            registry.register(&mut s.list, t(0), r)?;
            registry.register(&mut s.get, t(1), r)?;
            registry.register(&mut s.types, t(2), r)?;
            registry.register(&mut s.describe, t(3), r)?;
            registry.register(&mut s.set, t(4), r)?;
            registry.register(&mut s.set_atomically, t(5), r)?;
            Ok(s)
        }

        /// Answers every pending request; returns how many.
        pub fn serve(&self, store: &mut ParamStore) -> usize {
            let mut n = 0;
            n += answer(&self.list, |q| rcl::ListParametersResponse {
                result: store.list(q),
            });
            n += answer(&self.get, |q| rcl::GetParametersResponse {
                values: store.get_values(&q.names),
            });
            n += answer(&self.types, |q| rcl::GetParameterTypesResponse {
                types: store.types(&q.names),
            });
            n += answer(&self.describe, |q| rcl::DescribeParametersResponse {
                descriptors: store.describe(&q.names),
            });
            n += answer(&self.set, |q| rcl::SetParametersResponse {
                results: store.set(&q.parameters),
            });
            n += answer(&self.set_atomically, |q| {
                rcl::SetParametersAtomicallyResponse {
                    result: store.set_atomically(&q.parameters),
                }
            });
            n
        }
    }

    fn answer<Q, R>(srv: &Server<Wire<Q>, Wire<R>>, mut f: impl FnMut(&Q) -> R) -> usize
    where
        Q: Serialize + DeserializeOwned + Clone + 'static,
        R: Serialize + DeserializeOwned + 'static,
    {
        let mut n = 0;
        loop {
            match srv.receive_request() {
                Ok(Some((id, Wire(q)))) => {
                    n += 1;
                    if let Err(e) = srv.send_response(id, Wire(f(&q))) {
                        log::warn!("parameter service: cannot send a response: {e:?}");
                    }
                }
                Ok(None) => return n,
                Err(e) => {
                    log::warn!("parameter service: bad request: {e:?}");
                    return n;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros_args::Source;

    fn store() -> ParamStore {
        let mut s = ParamStore::new("/agent_2");
        s.declare(use_sim_time());
        s.declare(Param::scenario("k", Value::Double(60.0), "damping gain"));
        s.declare(Param::startup("tick_timeout", Value::Double(10.0), "s").range(0.001, 3600.0));
        s.declare(Param::runtime("markers_rate", Value::Double(10.0), "Hz").range(0.0, 1000.0));
        s.declare(Param::scenario("a.b", Value::Integer(1), "nested"));
        s
    }

    fn o(name: &str, v: Value) -> Override {
        Override {
            name: name.into(),
            value: v,
            source: Source::Arg,
        }
    }

    fn set(name: &str, v: Value) -> Parameter {
        Parameter {
            name: name.into(),
            value: v.to_msg(),
        }
    }

    #[test]
    fn overrides_follow_the_kind_of_each_parameter() {
        let mut s = store();
        // equal to the scenario (an integer for a double is fine), a start-up setting, unknown
        let ignored = s
            .apply_overrides(&[
                o("k", Value::Integer(60)),
                o("tick_timeout", Value::Integer(5)),
                o("nope", Value::Bool(true)),
            ])
            .unwrap();
        assert_eq!(s.f64("tick_timeout"), 5.0);
        assert_eq!(ignored.len(), 1);
        assert!(ignored[0].contains("nope"), "{ignored:?}");
        let e = s
            .apply_overrides(&[o("k", Value::Double(80.0))])
            .unwrap_err();
        assert!(e.contains("differs from the scenario's 60.0"), "{e}");
        let e = s
            .apply_overrides(&[o("use_sim_time", Value::Bool(false))])
            .unwrap_err();
        assert!(e.contains("must be true"), "{e}");
        let e = s
            .apply_overrides(&[o("tick_timeout", Value::String("x".into()))])
            .unwrap_err();
        assert!(e.contains("wrong type"), "{e}");
        let e = s
            .apply_overrides(&[o("tick_timeout", Value::Double(0.0))])
            .unwrap_err();
        assert!(e.contains("outside"), "{e}");
    }

    #[test]
    fn set_parameters_accepts_only_runtime_settings() {
        let mut s = store();
        let g = s.generation();
        let r = s.set(&[
            set("markers_rate", Value::Integer(5)),
            set("k", Value::Double(61.0)),
            set("tick_timeout", Value::Double(3.0)),
            set("markers_rate", Value::Double(-1.0)),
            set("nope", Value::Bool(true)),
        ]);
        assert!(r[0].successful, "{r:?}");
        assert_eq!(s.f64("markers_rate"), 5.0);
        assert!(s.generation() > g);
        assert!(
            !r[1].successful && r[1].reason.contains("scenario"),
            "{r:?}"
        );
        assert!(
            !r[2].successful && r[2].reason.contains("start-up"),
            "{r:?}"
        );
        assert!(!r[3].successful && r[3].reason.contains("outside"), "{r:?}");
        assert!(
            !r[4].successful && r[4].reason.contains("no parameter"),
            "{r:?}"
        );
        let r = s.set_atomically(&[
            set("markers_rate", Value::Double(2.0)),
            set("k", Value::Double(1.0)),
        ]);
        assert!(!r.successful);
        assert_eq!(s.f64("markers_rate"), 5.0, "nothing applied");
        let mut undeclare = set("markers_rate", Value::Double(1.0));
        undeclare.value.r#type = pt::NOT_SET;
        assert!(!s.set(&[undeclare])[0].successful);
    }

    #[test]
    fn list_get_types_and_describe() {
        let s = store();
        let all = s.list(&ListParametersRequest::default());
        assert_eq!(
            all.names,
            ["a.b", "k", "markers_rate", "tick_timeout", "use_sim_time"]
        );
        assert_eq!(all.prefixes, ["a"]);
        let top = s.list(&ListParametersRequest {
            prefixes: vec![],
            depth: 1,
        });
        assert!(!top.names.contains(&"a.b".to_string()));
        let a = s.list(&ListParametersRequest {
            prefixes: vec!["a".into()],
            depth: 0,
        });
        assert_eq!(a.names, ["a.b"]);
        let names: Vec<String> = ["k", "nope", "use_sim_time"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let v = s.get_values(&names);
        assert_eq!(v[0].r#type, pt::DOUBLE);
        assert_eq!(v[0].double_value, 60.0);
        assert_eq!(v[1].r#type, pt::NOT_SET);
        assert!(v[2].bool_value);
        assert_eq!(s.types(&names), vec![pt::DOUBLE, pt::NOT_SET, pt::BOOL]);
        let d = s.describe(&["markers_rate".to_string(), "k".to_string()]);
        assert!(!d[0].read_only);
        assert_eq!(d[0].floating_point_range[0].to_value, 1000.0);
        assert!(d[1].read_only);
        assert!(d[1].additional_constraints.contains("scenario"));
    }

    #[test]
    fn values_from_yaml_text_and_back() {
        for (text, v) in [
            ("true", Value::Bool(true)),
            ("60", Value::Integer(60)),
            ("60.0", Value::Double(60.0)),
            ("1e-3", Value::Double(1e-3)),
            ("hello", Value::String("hello".into())),
            ("'60'", Value::String("60".into())),
            ("[1, 2]", Value::IntegerArray(vec![1, 2])),
            ("[1, 2.5]", Value::DoubleArray(vec![1.0, 2.5])),
            ("[a, b]", Value::StringArray(vec!["a".into(), "b".into()])),
            ("[true, false]", Value::BoolArray(vec![true, false])),
            ("", Value::String(String::new())),
            ("a: 1", Value::String("a: 1".into())),
        ] {
            let got = Value::from_yaml_text(text).unwrap();
            assert_eq!(got, v, "{text:?}");
            assert_eq!(Value::from_msg(&got.to_msg()), Some(got));
        }
        assert!(Value::from_yaml_text("[]").is_err());
        assert!(Value::from_yaml_text("[1, a]").is_err());
    }
}
