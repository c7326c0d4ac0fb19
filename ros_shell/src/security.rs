//! DDS Security (authentication, encryption, access control) from the standard ROS 2
//! variables; see `docs/security.md`.
//!
//! * `ROS_SECURITY_ENABLE=true` turns it on (unset, empty or `false`: off; anything else is an
//!   error, so a typo never means "insecure").
//! * `ROS_SECURITY_KEYSTORE`: the keystore folder (`launch_scripts/make_keystore.sh` makes one).
//! * `ROS_SECURITY_ENCLAVE`: the enclave, an absolute name such as `/agent_1`; default: the
//!   node's fully qualified name (`/world`, `/agent_<id>`), so each node finds its own
//!   credentials without a per-process variable. Its folder is
//!   `$ROS_SECURITY_KEYSTORE/enclaves/<enclave>`, the sros2 layout.
//! * `ROS_SECURITY_STRATEGY=Enforce|Permissive`: when the enclave's files are missing, fail
//!   (`Enforce`) or run without security, with a warning (`Permissive`). Unset means `Enforce`
//!   here (rcl's default is `Permissive`): asking for security and quietly getting none is the
//!   worse failure.
//!
//! The enclave folder holds the file names ros2-client's `ContextOptions::enable_security`
//! (RustDDS `with_ros_default_names`) reads: [`ENCLAVE_FILES`].
//!
//! Without the `security` cargo feature, `ROS_SECURITY_ENABLE=true` is an error
//! ([`BUILT_WITH_SECURITY`]): a binary that cannot secure its traffic never runs insecure.

use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

/// Whether this build has DDS Security (the `security` feature of ros_shell).
pub const BUILT_WITH_SECURITY: bool = cfg!(feature = "security");

/// The start of the error when security is asked for but not built in (the tests look for it).
pub const NOT_BUILT_IN: &str = "this binary was built without DDS Security";

/// The files of an enclave folder (the sros2 / rmw_dds_common names).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// What to do when the enclave's files are missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    Enforce,
    Permissive,
}

/// Security asked for by the environment.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Settings {
    /// `ROS_SECURITY_KEYSTORE` (`None` if unset or empty).
    pub keystore: Option<PathBuf>,
    /// The enclave name (`/agent_1`).
    pub enclave: String,
    /// Where the name came from (for error messages).
    pub enclave_source: &'static str,
    pub strategy: Strategy,
}

/// The enclave folder to open the participant with, if security is on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Enclave {
    pub name: String,
    pub dir: PathBuf,
}

/// Reads `ROS_SECURITY_*` through `get` (`None`: unset). `Ok(None)`: security is off.
/// `default_enclave` is used when `ROS_SECURITY_ENCLAVE` is unset or empty.
pub fn settings_from(
    get: impl Fn(&str) -> Option<String>,
    default_enclave: &str,
) -> Result<Option<Settings>> {
    let var = |k: &str| {
        get(k)
            .map(|v| v.trim().to_string())
            .filter(|v| !v.is_empty())
    };
    match var("ROS_SECURITY_ENABLE").as_deref() {
        None | Some("false") => return Ok(None),
        Some("true") => {}
        Some(v) => bail!(
            "ROS_SECURITY_ENABLE={v:?} is not valid: use `true` to enable DDS Security, or \
             `false` (or leave it unset) to run without it"
        ),
    }
    let strategy = match var("ROS_SECURITY_STRATEGY").as_deref() {
        None | Some("Enforce") => Strategy::Enforce,
        Some("Permissive") => Strategy::Permissive,
        Some(v) => bail!(
            "ROS_SECURITY_STRATEGY={v:?} is not valid: use `Enforce` (the default here: fail \
             without credentials) or `Permissive` (run without security when the enclave's \
             files are missing)"
        ),
    };
    let (enclave, enclave_source) = match var("ROS_SECURITY_ENCLAVE") {
        Some(e) => (e, "ROS_SECURITY_ENCLAVE"),
        None => (
            default_enclave.to_string(),
            "the node's name, since ROS_SECURITY_ENCLAVE is unset",
        ),
    };
    let bad_component = |c: &str| c.is_empty() || c == "." || c == "..";
    let bad_enclave = enclave != "/"
        && (!enclave.starts_with('/') || enclave.split('/').skip(1).any(bad_component));
    if bad_enclave {
        bail!(
            "ROS_SECURITY_ENCLAVE={enclave:?} is not a valid enclave name: it must be absolute, \
             like /world or /agent_1 (its files are then in \
             $ROS_SECURITY_KEYSTORE/enclaves/world or .../enclaves/agent_1)"
        );
    }
    Ok(Some(Settings {
        keystore: var("ROS_SECURITY_KEYSTORE").map(PathBuf::from),
        enclave,
        enclave_source,
        strategy,
    }))
}

/// The enclave folder of `s`, its files checked. `Ok(None)`: `Permissive` and something is
/// missing (a warning is logged): run without security.
pub fn enclave_of(s: &Settings) -> Result<Option<Enclave>> {
    match check(s) {
        Ok(e) => Ok(Some(e)),
        Err(e) if s.strategy == Strategy::Permissive => {
            log::warn!(
                "{}: {e:#}; ROS_SECURITY_STRATEGY=Permissive, so this node runs WITHOUT DDS \
                 Security (no authentication, no encryption)",
                s.enclave
            );
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

fn check(s: &Settings) -> Result<Enclave> {
    let Some(ks) = &s.keystore else {
        bail!(
            "ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set: set it to a keystore \
             folder (make one with launch_scripts/make_keystore.sh), or unset \
             ROS_SECURITY_ENABLE to run without security"
        );
    };
    if !ks.is_dir() {
        bail!(
            "ROS_SECURITY_KEYSTORE={}: no such folder (make a keystore with \
             launch_scripts/make_keystore.sh SCENARIO {})",
            ks.display(),
            ks.display()
        );
    }
    let enclaves = ks.join("enclaves");
    let dir = enclaves.join(s.enclave.trim_start_matches('/'));
    let missing: Vec<&str> = ENCLAVE_FILES
        .iter()
        .copied()
        .filter(|f| !dir.join(f).is_file())
        .collect();
    if !missing.is_empty() {
        let how = s.enclave_source;
        bail!(
            "enclave {} (from {how}) in ROS_SECURITY_KEYSTORE={}: {} missing {}; \
             enclaves in this keystore: {}",
            s.enclave,
            ks.display(),
            if dir.is_dir() {
                format!("{}: files", dir.display())
            } else {
                format!("no folder {}, so every file is", dir.display())
            },
            missing.join(", "),
            list_enclaves(&enclaves)
        );
    }
    let key = dir.join("key.pem");
    let text = std::fs::read_to_string(&key).unwrap_or_default();
    if !text.contains("-----BEGIN PRIVATE KEY-----") {
        bail!(
            "{}: not an unencrypted PKCS#8 PEM key (`-----BEGIN PRIVATE KEY-----`), the only \
             kind RustDDS 0.15 reads (it cannot decrypt a password-protected key); convert it \
             with `openssl pkcs8 -topk8 -nocrypt -in OLD -out key.pem`",
            key.display()
        );
    }
    Ok(Enclave {
        name: s.enclave.clone(),
        dir,
    })
}

/// The enclave names under `enclaves` (folders holding a `cert.pem`), for error messages.
fn list_enclaves(enclaves: &Path) -> String {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                if p.join("cert.pem").is_file() {
                    let rel = p.strip_prefix(root).unwrap_or(&p);
                    out.push(format!("/{}", rel.display()));
                }
                walk(root, &p, out);
            }
        }
    }
    let mut v = Vec::new();
    walk(enclaves, enclaves, &mut v);
    v.sort();
    if v.is_empty() {
        "none".to_string()
    } else {
        v.join(", ")
    }
}

/// The enclave to use for a node named `fqn`, from the environment; an error if security is
/// asked for and cannot be had (a bad variable, a missing file, or a build without the
/// `security` feature).
pub fn enclave_from_env(fqn: &str) -> Result<Option<Enclave>> {
    let Some(s) = settings_from(|k| std::env::var(k).ok(), fqn)? else {
        return Ok(None);
    };
    if !BUILT_WITH_SECURITY {
        bail!(
            "ROS_SECURITY_ENABLE=true, but {NOT_BUILT_IN} (the `security` feature of ros_shell): \
             rebuild with `cargo build --release --workspace --features ros_shell/security` \
             (needs libssl-dev and pkg-config), or unset ROS_SECURITY_ENABLE to run without \
             security"
        );
    }
    enclave_of(&s)
}

/// `opts` with DDS Security turned on when the environment asks for it (see the module
/// docs), and a note for error messages (empty when off).
pub fn context_options(
    opts: ros2_client::ContextOptions,
    fqn: &str,
) -> Result<(ros2_client::ContextOptions, String)> {
    match enclave_from_env(fqn)? {
        None => Ok((opts, String::new())),
        Some(e) => {
            log::info!(
                "{fqn}: DDS Security on, enclave {} ({})",
                e.name,
                e.dir.display()
            );
            let note = format!(
                " with DDS Security (enclave {}, {})",
                e.name,
                e.dir.display()
            );
            Ok((with_security(opts, &e.dir)?, note))
        }
    }
}

#[cfg(feature = "security")]
fn with_security(
    opts: ros2_client::ContextOptions,
    dir: &Path,
) -> Result<ros2_client::ContextOptions> {
    // key.pem is unencrypted PKCS#8 (checked above): RustDDS ignores the password.
    Ok(opts.enable_security(dir, String::new()))
}

#[cfg(not(feature = "security"))]
fn with_security(
    _opts: ros2_client::ContextOptions,
    _dir: &Path,
) -> Result<ros2_client::ContextOptions> {
    bail!("{NOT_BUILT_IN}") // enclave_from_env has already said so, with the remedy
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn off_unless_true() {
        assert_eq!(settings_from(env(&[]), "/world").unwrap(), None);
        let off = env(&[("ROS_SECURITY_ENABLE", "false")]);
        assert_eq!(settings_from(off, "/world").unwrap(), None);
        let e = settings_from(env(&[("ROS_SECURITY_ENABLE", "1")]), "/world").unwrap_err();
        assert!(format!("{e}").contains("ROS_SECURITY_ENABLE=\"1\""), "{e}");
    }

    #[test]
    fn enclave_defaults_to_the_node_and_strategy_to_enforce() {
        let s = settings_from(
            env(&[
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_KEYSTORE", "/k"),
            ]),
            "/agent_3",
        )
        .unwrap()
        .unwrap();
        assert_eq!(s.enclave, "/agent_3");
        assert_eq!(s.strategy, Strategy::Enforce);
        assert_eq!(s.keystore.as_deref(), Some(Path::new("/k")));
        let s = settings_from(
            env(&[
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_ENCLAVE", "/agent_1"),
                ("ROS_SECURITY_STRATEGY", "Permissive"),
            ]),
            "/rogue",
        )
        .unwrap()
        .unwrap();
        assert_eq!(s.enclave, "/agent_1");
        assert_eq!(s.strategy, Strategy::Permissive);
        for bad in ["agent_1", "/a/../b", "/a//b"] {
            let e = settings_from(
                env(&[
                    ("ROS_SECURITY_ENABLE", "true"),
                    ("ROS_SECURITY_ENCLAVE", bad),
                ]),
                "/x",
            )
            .unwrap_err();
            assert!(format!("{e}").contains("not a valid enclave"), "{bad}: {e}");
        }
        let e = settings_from(
            env(&[
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_STRATEGY", "enforce"),
            ]),
            "/x",
        )
        .unwrap_err();
        assert!(format!("{e}").contains("ROS_SECURITY_STRATEGY"), "{e}");
    }

    #[test]
    fn missing_files_are_named_and_permissive_runs_without() {
        let ks = std::env::temp_dir().join(format!("ros_shell_security_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&ks);
        let world = ks.join("enclaves/world");
        std::fs::create_dir_all(&world).unwrap();
        for f in ENCLAVE_FILES {
            std::fs::write(world.join(f), "x").unwrap();
        }
        let mut s = Settings {
            keystore: Some(ks.clone()),
            enclave: "/agent_1".into(),
            enclave_source: "test",
            strategy: Strategy::Enforce,
        };
        let e = format!("{:#}", enclave_of(&s).unwrap_err());
        assert!(e.contains("enclave /agent_1"), "{e}");
        assert!(e.contains("key.pem"), "{e}");
        assert!(e.contains("enclaves in this keystore: /world"), "{e}");
        s.strategy = Strategy::Permissive;
        assert_eq!(enclave_of(&s).unwrap(), None);
        // The key must be unencrypted PKCS#8.
        s.strategy = Strategy::Enforce;
        s.enclave = "/world".into();
        let e = format!("{:#}", enclave_of(&s).unwrap_err());
        assert!(e.contains("PKCS#8"), "{e}");
        std::fs::write(
            world.join("key.pem"),
            "-----BEGIN PRIVATE KEY-----\nx\n-----END PRIVATE KEY-----\n",
        )
        .unwrap();
        let en = enclave_of(&s).unwrap().unwrap();
        assert_eq!(en.dir, world);
        s.keystore = None;
        let e = format!("{:#}", enclave_of(&s).unwrap_err());
        assert!(e.contains("ROS_SECURITY_KEYSTORE is not set"), "{e}");
        let _ = std::fs::remove_dir_all(&ks);
    }
}
