//! The ROS 2 command-line arguments, as `ros2 launch` and `ros2 run` pass them
//! (ros2-client parses none of them itself):
//!
//! ```text
//! world_node --scenario paper.yaml --ros-args -r __node:=world -r __ns:=/ \
//!     --params-file /tmp/launch_params_x -p markers_rate:=5.0 -r /tf:=/fleet/tf --
//! ```
//!
//! * [`split`] separates the node's own arguments (for clap) from every `--ros-args ... [--]`
//!   section;
//! * [`RosArgs::parse`] reads `-r/--remap FROM:=TO` (with `__node`, `__ns`, and the
//!   node-targeted form `NODE:FROM:=TO`), `-p/--param NAME:=VALUE` (the value is YAML, as in
//!   rcl: `true`, `60`, `60.0`, `[1, 2]`, anything else a string), `--params-file FILE`
//!   (the rcl parameter file format, see [`params_file`]), the logging flags of `/rosout`
//!   (`--log-level [NAME:=]LEVEL`, `--enable/disable-rosout-logs`,
//!   `--enable/disable-external-lib-logs`: [`RosArgs::rosout_settings`]), and accepts
//!   `--enable/disable-stdout-logs` and `-e/--enclave` without applying them (stderr is each
//!   node's log file; the enclave comes from `ROS_SECURITY_ENCLAVE_OVERRIDE`). Anything else is
//!   an error, as rclcpp's `UnknownROSArgsError`.
//! * [`RosArgs::resolve`] turns a topic name into its final form for a node (namespace,
//!   `~`, remapping rules).

use crate::params::Value;
use anyhow::{anyhow, bail, Context as _, Result};
use std::ffi::OsString;
use std::path::PathBuf;

/// The node's own arguments (program name first) and the ROS arguments, in order.
pub fn split<I: IntoIterator<Item = OsString>>(argv: I) -> (Vec<OsString>, Vec<String>) {
    let mut app = Vec::new();
    let mut ros = Vec::new();
    let mut in_ros = false;
    for a in argv {
        if a == "--ros-args" {
            in_ros = true;
            continue;
        }
        if in_ros {
            if a == "--" {
                in_ros = false;
                continue;
            }
            ros.push(a.to_string_lossy().into_owned());
        } else {
            app.push(a);
        }
    }
    (app, ros)
}

/// One remapping rule `FROM:=TO`, optionally for one node only (`NODE:FROM:=TO`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Remap {
    pub node: Option<String>,
    pub from: String,
    pub to: String,
}

/// Where a parameter value came from (for messages).
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    /// `-p NAME:=VALUE`
    Arg,
    /// `--params-file FILE`
    File(PathBuf),
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Arg => f.write_str("-p"),
            Source::File(p) => write!(f, "--params-file {}", p.display()),
        }
    }
}

/// A parameter value given on the command line or in a parameter file.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub name: String,
    pub value: Value,
    pub source: Source,
}

/// The parsed ROS arguments of one process.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-r __node:=NAME`
    pub node_name: Option<String>,
    /// `-r __ns:=NS` (always absolute here)
    pub namespace: Option<String>,
    /// Topic remapping rules, in order.
    pub remaps: Vec<Remap>,
    /// `-p` values, in order.
    params: Vec<Override>,
    /// `--params-file` files, in order.
    params_files: Vec<PathBuf>,
    /// `--log-level LEVEL` (the last one), the default of every logger.
    log_level: Option<log::LevelFilter>,
    /// `--log-level NAME:=LEVEL`, in order.
    logger_levels: Vec<(String, log::LevelFilter)>,
    /// `--enable/--disable-rosout-logs` (the last one).
    rosout_logs: Option<bool>,
    /// `--enable/--disable-external-lib-logs` (the last one).
    external_lib_logs: Option<bool>,
}

/// Flags that take no value and that we accept without applying (stderr is the log file of
/// every node: `formation launch` reads its progress lines from it).
const ACCEPTED_FLAGS: &[&str] = &["--enable-stdout-logs", "--disable-stdout-logs"];

/// rcutils' severity names (case-insensitive), as `--log-level` takes them.
fn parse_level(text: &str) -> Result<log::LevelFilter> {
    Ok(match text.to_ascii_lowercase().as_str() {
        "debug" => log::LevelFilter::Debug,
        "info" | "unset" => log::LevelFilter::Info,
        "warn" => log::LevelFilter::Warn,
        "error" => log::LevelFilter::Error,
        "fatal" => log::LevelFilter::Off,
        _ => bail!(
            "--ros-args --log-level {text:?}: unknown severity (one of debug, info, warn, error, \
             fatal, unset; or NAME:=SEVERITY)"
        ),
    })
}

impl RosArgs {
    /// Parses the arguments of the `--ros-args` sections (see [`split`]).
    pub fn parse(args: &[String]) -> Result<RosArgs> {
        let mut r = RosArgs::default();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut value = |flag: &str| -> Result<&String> {
                it.next()
                    .ok_or_else(|| anyhow!("--ros-args: {flag} needs a value"))
            };
            match a.as_str() {
                "-r" | "--remap" => {
                    let rule = value(a)?;
                    r.add_remap(rule)?;
                }
                "-p" | "--param" => {
                    let p = value(a)?;
                    let (name, v) = p
                        .split_once(":=")
                        .ok_or_else(|| anyhow!("--ros-args -p {p:?}: expected NAME:=VALUE"))?;
                    if name.is_empty() {
                        bail!("--ros-args -p {p:?}: empty parameter name");
                    }
                    let value =
                        Value::from_yaml_text(v).with_context(|| format!("--ros-args -p {p:?}"))?;
                    r.params.push(Override {
                        name: name.to_string(),
                        value,
                        source: Source::Arg,
                    });
                }
                "--params-file" => {
                    let f = value(a)?;
                    r.params_files.push(PathBuf::from(f));
                }
                "--log-level" => {
                    let v = value(a)?;
                    match v.split_once(":=") {
                        Some((name, level)) => r
                            .logger_levels
                            .push((name.to_string(), parse_level(level)?)),
                        None => r.log_level = Some(parse_level(v)?),
                    }
                }
                "-e" | "--enclave" => {
                    value(a)?;
                }
                "--enable-rosout-logs" => r.rosout_logs = Some(true),
                "--disable-rosout-logs" => r.rosout_logs = Some(false),
                "--enable-external-lib-logs" => r.external_lib_logs = Some(true),
                "--disable-external-lib-logs" => r.external_lib_logs = Some(false),
                f if ACCEPTED_FLAGS.contains(&f) => {}
                other => bail!(
                    "unknown ROS argument {other:?} (known: -r/--remap, -p/--param, --params-file, \
                     --log-level, -e/--enclave, --enable/--disable-*-logs)"
                ),
            }
        }
        Ok(r)
    }

    /// What this node publishes on `/rosout` (see [`crate::rosout`]): a `--log-level` rule
    /// that names the node's logger wins over the plain `--log-level`; INFO without either.
    pub fn rosout_settings(&self, default_name: &str) -> crate::rosout::Settings {
        let logger = crate::rosout::logger_name(&self.fully_qualified_name(default_name));
        let named = self
            .logger_levels
            .iter()
            .rev()
            .find(|(name, _)| *name == logger)
            .map(|(_, level)| *level);
        crate::rosout::Settings {
            level: named.or(self.log_level).unwrap_or(log::LevelFilter::Info),
            enabled: self.rosout_logs.unwrap_or(true),
            external: self.external_lib_logs.unwrap_or(false),
        }
    }

    fn add_remap(&mut self, rule: &str) -> Result<()> {
        let (lhs, to) = rule
            .split_once(":=")
            .ok_or_else(|| anyhow!("--ros-args -r {rule:?}: expected FROM:=TO"))?;
        // `node:from:=to` targets one node; `from` itself never contains ':'.
        let (node, from) = match lhs.split_once(':') {
            Some((n, f)) => (Some(n.to_string()), f),
            None => (None, lhs),
        };
        if from.is_empty() || to.is_empty() {
            bail!("--ros-args -r {rule:?}: empty name");
        }
        match from {
            "__node" | "__name" => {
                check_base_name(to).with_context(|| format!("--ros-args -r {rule}"))?;
                if node.is_none() {
                    self.node_name = Some(to.to_string());
                }
            }
            "__ns" => {
                let ns = if to.starts_with('/') {
                    to.to_string()
                } else {
                    format!("/{to}")
                };
                let ns = if ns.len() > 1 {
                    ns.trim_end_matches('/').to_string()
                } else {
                    ns
                };
                if ns != "/" {
                    for tok in ns[1..].split('/') {
                        check_base_name(tok).with_context(|| format!("--ros-args -r {rule}"))?;
                    }
                }
                if node.is_none() {
                    self.namespace = Some(ns);
                }
            }
            _ => self.remaps.push(Remap {
                node,
                from: from.to_string(),
                to: to.to_string(),
            }),
        }
        Ok(())
    }

    /// The node's base name: `__node` if given, else `default`.
    pub fn node_name(&self, default: &str) -> String {
        self.node_name
            .clone()
            .unwrap_or_else(|| default.to_string())
    }

    /// The node's namespace: `__ns` if given, else `/`.
    pub fn namespace(&self) -> String {
        self.namespace.clone().unwrap_or_else(|| "/".to_string())
    }

    /// The fully qualified node name, `/ns/name`.
    pub fn fully_qualified_name(&self, default: &str) -> String {
        fqn(&self.namespace(), &self.node_name(default))
    }

    /// Every parameter value for the node `fqn`, in the order they apply: the parameter files
    /// (in order, each in file order), then the `-p` values. Later ones win.
    pub fn overrides(&self, fqn: &str) -> Result<Vec<Override>> {
        let mut out = Vec::new();
        for f in &self.params_files {
            let text = std::fs::read_to_string(f)
                .with_context(|| format!("--params-file {}: cannot read it", f.display()))?;
            for (name, value) in params_file::for_node(&text, fqn)
                .with_context(|| format!("--params-file {}", f.display()))?
            {
                out.push(Override {
                    name,
                    value,
                    source: Source::File(f.clone()),
                });
            }
        }
        out.extend(self.params.iter().cloned());
        Ok(out)
    }

    /// The final name of topic `name` for node `/ns/node`: `~/x` -> `/ns/node/x`, a relative
    /// name -> `/ns/name`, then the first remapping rule (for every node, or for this node by
    /// base name or full name) whose resolved `FROM` equals it.
    pub fn resolve(&self, default_node: &str, name: &str) -> String {
        let ns = self.namespace();
        let node = self.node_name(default_node);
        let full = fqn(&ns, &node);
        let expand = |n: &str| -> String {
            if let Some(rest) = n.strip_prefix('~') {
                format!("{full}{rest}")
            } else if n.starts_with('/') {
                n.to_string()
            } else if ns == "/" {
                format!("/{n}")
            } else {
                format!("{ns}/{n}")
            }
        };
        let resolved = expand(name);
        for r in &self.remaps {
            if let Some(n) = &r.node {
                if n != &node && n != &full {
                    continue;
                }
            }
            if expand(&r.from) == resolved {
                return expand(&r.to);
            }
        }
        resolved
    }
}

/// `/ns/name`
pub fn fqn(ns: &str, name: &str) -> String {
    if ns == "/" {
        format!("/{name}")
    } else {
        format!("{ns}/{name}")
    }
}

fn check_base_name(s: &str) -> Result<()> {
    let ok_start = s
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_');
    if !ok_start || !s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
        bail!(
            "{s:?} is not a valid ROS name token (letters, digits, _; not starting with a digit)"
        );
    }
    Ok(())
}

pub mod params_file {
    //! The rcl parameter file format:
    //!
    //! ```yaml
    //! /**:                      # every node (also /*, /ns/*, /**/name, name, /ns/name)
    //!   ros__parameters:
    //!     use_sim_time: true
    //! /agent_2:
    //!   ros__parameters:
    //!     tick_timeout: 5.0
    //!     nested: {a: 1}        # the parameter nested.a
    //! ```
    //!
    //! `*` matches one name token, `**` any number of them; a key without a leading `/` is
    //! taken from the root namespace. Entries apply in file order (later ones win).
    use crate::params::Value;
    use anyhow::{anyhow, bail, Result};
    use serde_yaml_ng::Value as Y;

    /// Whether the node-name pattern of a parameter file entry matches `fqn`.
    pub fn matches(pattern: &str, fqn: &str) -> bool {
        let p = if pattern.starts_with('/') {
            pattern.to_string()
        } else {
            format!("/{pattern}")
        };
        let pt: Vec<&str> = p.split('/').skip(1).collect();
        let nt: Vec<&str> = fqn.split('/').skip(1).collect();
        fn m(p: &[&str], n: &[&str]) -> bool {
            match p.first() {
                None => n.is_empty(),
                Some(&"**") => (0..=n.len()).any(|k| m(&p[1..], &n[k..])),
                Some(&"*") => !n.is_empty() && m(&p[1..], &n[1..]),
                Some(tok) => n.first() == Some(tok) && m(&p[1..], &n[1..]),
            }
        }
        m(&pt, &nt)
    }

    /// The `(name, value)` pairs that a parameter file gives node `fqn`, in file order.
    pub fn for_node(text: &str, fqn: &str) -> Result<Vec<(String, Value)>> {
        let doc: Y = serde_yaml_ng::from_str(text).map_err(|e| anyhow!("not YAML: {e}"))?;
        let Y::Mapping(nodes) = doc else {
            bail!("expected a mapping of node names at the top level");
        };
        let mut out = Vec::new();
        for (key, body) in nodes {
            let Y::String(pattern) = key else {
                bail!("a node name must be a string, not {key:?}");
            };
            if !matches(&pattern, fqn) {
                continue;
            }
            let Y::Mapping(body) = body else {
                bail!("{pattern}: expected a mapping with `ros__parameters`");
            };
            for (k, v) in body {
                match k.as_str() {
                    Some("ros__parameters") => flatten("", &v, &pattern, &mut out)?,
                    _ => bail!(
                        "{pattern}: unexpected key {k:?} (only `ros__parameters` is allowed here)"
                    ),
                }
            }
        }
        Ok(out)
    }

    fn flatten(prefix: &str, v: &Y, pattern: &str, out: &mut Vec<(String, Value)>) -> Result<()> {
        let Y::Mapping(map) = v else {
            bail!("{pattern}: `ros__parameters` must be a mapping");
        };
        for (k, v) in map {
            let key = match k {
                Y::String(s) => s.clone(),
                other => serde_yaml_ng::to_string(other)
                    .map(|s| s.trim().to_string())
                    .unwrap_or_default(),
            };
            let name = if prefix.is_empty() {
                key
            } else {
                format!("{prefix}.{key}")
            };
            if let Y::Mapping(_) = v {
                flatten(&name, v, pattern, out)?;
            } else {
                let value = Value::from_yaml(v).map_err(|e| anyhow!("{pattern}: {name}: {e}"))?;
                out.push((name, value));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn os(v: &[&str]) -> Vec<OsString> {
        v.iter().map(OsString::from).collect()
    }

    #[test]
    fn split_separates_every_ros_args_section() {
        let (app, ros) = split(os(&[
            "agent_node",
            "--id",
            "2",
            "--ros-args",
            "-r",
            "__node:=a2",
            "--",
            "--clock",
            "realtime",
            "--ros-args",
            "-p",
            "k:=60.0",
        ]));
        assert_eq!(app, os(&["agent_node", "--id", "2", "--clock", "realtime"]));
        assert_eq!(ros, vec!["-r", "__node:=a2", "-p", "k:=60.0"]);
    }

    #[test]
    fn what_ros2_launch_passes_is_understood() {
        let dir = tempfile_dir();
        let f = dir.join("params.yaml");
        std::fs::write(
            &f,
            "/**:\n  ros__parameters:\n    use_sim_time: true\n    tick_timeout: 5\n\
             /fleet/agent_2:\n  ros__parameters:\n    max_terms_age: 3\n    nested: {a: 1.5}\n\
             /agent_3:\n  ros__parameters:\n    max_terms_age: 9\n",
        )
        .unwrap();
        let args: Vec<String> = [
            "-r",
            "__node:=agent_2",
            "-r",
            "__ns:=/fleet",
            "--params-file",
            f.to_str().unwrap(),
            "-p",
            "tick_timeout:=7.5",
            "-r",
            "/tf:=/fleet/tf",
            "--log-level",
            "info",
            "--disable-stdout-logs",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let r = RosArgs::parse(&args).unwrap();
        assert_eq!(r.fully_qualified_name("agent_9"), "/fleet/agent_2");
        let o: Vec<(String, Value)> = r
            .overrides("/fleet/agent_2")
            .unwrap()
            .into_iter()
            .map(|o| (o.name, o.value))
            .collect();
        assert_eq!(
            o,
            vec![
                ("use_sim_time".to_string(), Value::Bool(true)),
                ("tick_timeout".to_string(), Value::Integer(5)),
                ("max_terms_age".to_string(), Value::Integer(3)),
                ("nested.a".to_string(), Value::Double(1.5)),
                ("tick_timeout".to_string(), Value::Double(7.5)),
            ]
        );
        assert_eq!(
            r.resolve("agent_9", "agent_2/state"),
            "/fleet/agent_2/state"
        );
        assert_eq!(r.resolve("agent_9", "/clock"), "/clock");
        assert_eq!(r.resolve("agent_9", "/tf"), "/fleet/tf");
        assert_eq!(r.resolve("agent_9", "~/x"), "/fleet/agent_2/x");
    }

    #[test]
    fn log_flags_set_what_rosout_publishes() {
        let parse =
            |a: &[&str]| RosArgs::parse(&a.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        let d = parse(&[]).unwrap().rosout_settings("world");
        assert_eq!(d, crate::rosout::Settings::default());
        assert_eq!(d.level, log::LevelFilter::Info);
        let r = parse(&["--log-level", "WARN", "--log-level", "fleet.agent_2:=debug"]).unwrap();
        assert_eq!(r.rosout_settings("world").level, log::LevelFilter::Warn);
        let named = parse(&[
            "-r",
            "__ns:=/fleet",
            "--log-level",
            "warn",
            "--log-level",
            "fleet.agent_2:=debug",
            "--disable-rosout-logs",
            "--enable-external-lib-logs",
        ])
        .unwrap()
        .rosout_settings("agent_2");
        assert_eq!(named.level, log::LevelFilter::Debug);
        assert!(!named.enabled);
        assert!(named.external);
        let e = parse(&["--log-level", "loud"]).unwrap_err().to_string();
        assert!(e.contains("\"loud\"") && e.contains("debug, info"), "{e}");
    }

    #[test]
    fn defaults_leave_names_as_they_are() {
        let r = RosArgs::parse(&[]).unwrap();
        assert_eq!(r.fully_qualified_name("world"), "/world");
        assert_eq!(r.resolve("world", "agent_1/state"), "/agent_1/state");
        assert_eq!(r.resolve("world", "/world/status"), "/world/status");
        assert!(r.overrides("/world").unwrap().is_empty());
    }

    #[test]
    fn node_targeted_remaps_apply_to_their_node_only() {
        let args: Vec<String> = ["-r", "world:/tf:=/w/tf", "-r", "agent_1:/tf:=/a/tf"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let r = RosArgs::parse(&args).unwrap();
        assert_eq!(r.resolve("world", "/tf"), "/w/tf");
        assert_eq!(r.resolve("agent_2", "/tf"), "/tf");
    }

    #[test]
    fn bad_arguments_are_errors_that_say_why() {
        for (args, needle) in [
            (vec!["--bogus"], "unknown ROS argument"),
            (vec!["-p", "k=1"], "NAME:=VALUE"),
            (vec!["-p"], "needs a value"),
            (vec!["-r", "__node:=9lives"], "not a valid ROS name"),
            (vec!["-r", "a:b"], "FROM:=TO"),
        ] {
            let a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
            let e = format!("{:#}", RosArgs::parse(&a).unwrap_err());
            assert!(e.contains(needle), "{args:?}: {e}");
        }
    }

    #[test]
    fn parameter_file_patterns() {
        use params_file::matches;
        for (p, n, m) in [
            ("/**", "/agent_1", true),
            ("/**", "/fleet/agent_1", true),
            ("/*", "/agent_1", true),
            ("/*", "/fleet/agent_1", false),
            ("agent_1", "/agent_1", true),
            ("/agent_1", "/agent_2", false),
            ("/**/agent_1", "/a/b/agent_1", true),
            ("/fleet/*", "/fleet/world", true),
        ] {
            assert_eq!(matches(p, n), m, "{p} vs {n}");
        }
        let e = params_file::for_node("/**:\n  params: {}\n", "/w").unwrap_err();
        assert!(format!("{e}").contains("ros__parameters"), "{e}");
    }

    fn tempfile_dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("ros_args_test_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }
}
