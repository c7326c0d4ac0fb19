//! Scenario model: the YAML file format (`ScenarioFile`, what a user writes) and the resolved
//! model (`Scenario`, what the math uses).
//!
//! Parsing is I/O free: callers hand in the text and a name for error messages.
//! A parsed scenario is not yet checked against the paper's assumptions; see [`crate::validate`].
//!
//! Why one file of this size: the file format and the model it becomes are read together (every
//! YAML field beside the model field and default it sets); validation lives in `validate/`.

use nalgebra::{Vector3, Vector6};
use serde::{Deserialize, Deserializer, Serialize};
use std::collections::HashMap;
use std::fmt;
use std::sync::OnceLock;

/// Identifier of an agent as written in the scenario file (the paper's `i`).
pub type AgentId = u32;

/// An angle in radians. In a file it is a number (radians) or a string with `pi`:
/// `"pi/4"`, `"-5pi/24"`, `"-5*pi/24"`, `"0.5 pi"`, or degrees as `"30 deg"`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(transparent)]
pub struct Angle(pub f64);

impl<'de> Deserialize<'de> for Angle {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Num(f64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Num(v) => Ok(Angle(v)),
            Raw::Text(s) => parse_angle(&s).map(Angle).map_err(serde::de::Error::custom),
        }
    }
}

/// Parses `"pi/4"`, `"-5pi/24"`, `"-5*pi/24"`, `"0.25"`, `"30 deg"` into radians.
pub fn parse_angle(text: &str) -> Result<f64, String> {
    let bad = || {
        format!(
            "cannot read angle {text:?}: write radians as a number, a multiple of pi \
             (\"pi/4\", \"-5pi/24\", \"3*pi/8\") or degrees (\"30 deg\")"
        )
    };
    let s: String = text.chars().filter(|c| !c.is_whitespace()).collect();
    let s = s.to_ascii_lowercase();
    if let Some(deg) = s.strip_suffix("deg") {
        let v: f64 = deg.parse().map_err(|_| bad())?;
        return Ok(v.to_radians());
    }
    let Some(pos) = s.find("pi") else {
        return s.parse::<f64>().map_err(|_| bad());
    };
    let (coef, rest) = (&s[..pos], &s[pos + 2..]);
    let coef = coef.strip_suffix('*').unwrap_or(coef);
    let c = match coef {
        "" | "+" => 1.0,
        "-" => -1.0,
        c => c.parse::<f64>().map_err(|_| bad())?,
    };
    let div = match rest {
        "" => 1.0,
        r => {
            let d = r.strip_prefix('/').ok_or_else(bad)?;
            d.parse::<f64>().map_err(|_| bad())?
        }
    };
    if div == 0.0 {
        return Err(bad());
    }
    Ok(c * std::f64::consts::PI / div)
}

/// The scenario file as written (YAML). Every key is checked: unknown keys are errors.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Short name, used in `summary.json` and reports.
    pub name: String,
    /// Free text shown by `formation check`.
    #[serde(default)]
    pub description: Option<String>,
    pub workspace: WorkspaceFile,
    #[serde(default)]
    pub obstacles: Vec<ObstacleFile>,
    /// Values every agent takes unless it sets its own.
    #[serde(default)]
    pub agent_defaults: AgentDefaultsFile,
    pub agents: Vec<AgentFile>,
    pub edges: Vec<EdgeFile>,
    #[serde(default)]
    pub controller: ControllerFile,
    #[serde(default)]
    pub simulation: SimulationFile,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceFile {
    /// Radius r_w of the spherical workspace centred at the origin [m].
    pub radius: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleFile {
    /// Centre p_o [m].
    pub center: [f64; 3],
    /// Radius r_o [m].
    pub radius: f64,
}

/// Per-agent physical and controller parameters; every field optional so that it can be a default.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AgentDefaultsFile {
    /// Body radius r_i [m].
    pub radius: Option<f64>,
    /// Sensing radius d_i [m].
    pub sensing_radius: Option<f64>,
    /// Mass [kg].
    pub mass: Option<f64>,
    /// Principal moments of the body inertia, diag(Ixx, Iyy, Izz) [kg m^2].
    pub inertia: Option<[f64; 3]>,
    /// Velocity gain k_i of Theorem 1 [N s/m, N m s/rad].
    pub k: Option<f64>,
    /// Actuator bound: the largest force norm ||f_i|| the body can exert [N] (unbounded if
    /// absent). Must exceed m_i g, or the body cannot hover.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_force: Option<f64>,
    /// Actuator bound: the largest torque norm ||tau_i|| [N m] (unbounded if absent).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_torque: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AgentFile {
    pub id: AgentId,
    /// Initial position p_i(0) [m].
    pub position: [f64; 3],
    /// Initial Euler angles q_i(0) = [phi, theta, psi] (R = Rx(phi) Ry(theta) Rz(psi)).
    #[serde(default = "zero_angles")]
    pub orientation: [Angle; 3],
    /// Overrides of `agent_defaults` (same meaning and units).
    pub radius: Option<f64>,
    pub sensing_radius: Option<f64>,
    pub mass: Option<f64>,
    pub inertia: Option<[f64; 3]>,
    pub k: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_force: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_torque: Option<f64>,
}

fn zero_angles() -> [Angle; 3] {
    [Angle(0.0); 3]
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct EdgeFile {
    pub i: AgentId,
    pub j: AgentId,
    /// Desired p_i - p_j [m].
    pub p_des: [f64; 3],
    /// Desired q_i - q_j [rad].
    #[serde(default = "zero_angles")]
    pub q_des: [Angle; 3],
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerFile {
    /// Exponent kappa of the navigation function varphi = gamma / (gamma^kappa + beta)^(1/kappa).
    #[serde(default = "default_kappa")]
    pub kappa: f64,
    /// Which control law the agents run: `safe` (Theorem 1 filtered by the sampled-data safety
    /// layer, the default) or `paper` (Theorem 1 exactly as printed).
    #[serde(default)]
    pub law: Law,
    /// Parameters of the sampled-data safety layer (used with `law: safe`).
    #[serde(default)]
    pub safety: SafetyParams,
}

impl Default for ControllerFile {
    fn default() -> Self {
        ControllerFile {
            kappa: default_kappa(),
            law: Law::default(),
            safety: SafetyParams::default(),
        }
    }
}

/// kappa when the file does not set it: 2, chosen by the campaign (README, "Choices the paper
/// leaves open": with the safety layer, 59% of 500 generated scenarios converge at kappa 2
/// against 40% at 1 and fewer at 3).
pub const DEFAULT_KAPPA: f64 = 2.0;

fn default_kappa() -> f64 {
    DEFAULT_KAPPA
}

/// The control law the agents run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// Theorem 1, then the sampled-data safety layer ([`crate::safety`]): u changes only where
    /// the held step could leave the safe set.
    #[default]
    Safe,
    /// Theorem 1 exactly as printed (continuous-time guarantees only).
    Paper,
}

impl Law {
    /// The name used in files and in `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Law::Safe => "safe",
            Law::Paper => "paper",
        }
    }
}

impl fmt::Display for Law {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Parameters of the sampled-data safety layer ([`crate::safety`]); the file block
/// `controller.safety` and the resolved values are the same.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyParams {
    /// Decay rate of the discrete barrier condition `h(k+1) >= (1 - decay) h(k)`, in (0, 1):
    /// the largest fraction of a safety margin one control period may use up.
    #[serde(default = "default_decay")]
    pub decay: f64,
    /// Braking deceleration [m/s^2] the layer plans with for an agent without `max_force`
    /// (with one it is `max_force / m - g`, the most the actuator gives in every direction).
    #[serde(default = "default_braking")]
    pub braking: f64,
    /// Angular braking [rad/s^2] for an agent without `max_torque` (the brake torque is this
    /// times the smallest principal moment; with `max_torque` it is `max_torque`).
    #[serde(default = "default_angular_braking")]
    pub angular_braking: f64,
    /// Bound on the latency from a state to the wrench computed from it taking effect [s],
    /// beyond the zero-order hold itself (0 in lockstep; realtime over a network: the round
    /// trip). The layer predicts its own motion and the others' over it.
    #[serde(default)]
    pub delay: f64,
}

impl Default for SafetyParams {
    fn default() -> Self {
        SafetyParams {
            decay: default_decay(),
            braking: default_braking(),
            angular_braking: default_angular_braking(),
            delay: 0.0,
        }
    }
}

fn default_decay() -> f64 {
    0.5
}
fn default_braking() -> f64 {
    2.0 * 9.81
}
fn default_angular_braking() -> f64 {
    20.0
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationFile {
    /// End time [s].
    #[serde(default = "default_t_final")]
    pub t_final: f64,
    /// Control period: u_i is computed once per period and held (zero-order hold) [s].
    #[serde(default = "default_control_period")]
    pub control_period: f64,
    /// Physics step of the RK4 integrator; must divide the control period [s].
    #[serde(default = "default_physics_step")]
    pub physics_step: f64,
    /// Formation spec: every edge error ||x_i - x_j - x_ij,des|| below this at t_final.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Gravitational acceleration along -z [m/s^2].
    #[serde(default = "default_gravity")]
    pub gravity: f64,
}

impl Default for SimulationFile {
    fn default() -> Self {
        SimulationFile {
            t_final: default_t_final(),
            control_period: default_control_period(),
            physics_step: default_physics_step(),
            tolerance: default_tolerance(),
            gravity: default_gravity(),
        }
    }
}

fn default_t_final() -> f64 {
    30.0
}
fn default_control_period() -> f64 {
    0.01
}
fn default_physics_step() -> f64 {
    0.001
}
fn default_tolerance() -> f64 {
    1e-3
}
fn default_gravity() -> f64 {
    9.81
}

/// Switches for ablation studies; every barrier is on in normal use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Barriers {
    /// Inter-agent collision factors `b_ij,a`.
    pub agent: bool,
}

impl Default for Barriers {
    fn default() -> Self {
        Barriers { agent: true }
    }
}

/// A spherical static obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    pub center: Vector3<f64>,
    pub radius: f64,
}

/// Everything the model knows about one agent.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentParams {
    pub id: AgentId,
    pub radius: f64,
    pub sensing_radius: f64,
    pub mass: f64,
    /// Body-frame principal inertia diag(Ixx, Iyy, Izz).
    pub inertia: Vector3<f64>,
    /// Velocity gain k_i.
    pub k: f64,
    pub p0: Vector3<f64>,
    pub q0: Vector3<f64>,
    /// Actuator bound on ||f_i|| [N]; `None`: unbounded.
    pub max_force: Option<f64>,
    /// Actuator bound on ||tau_i|| [N m]; `None`: unbounded.
    pub max_torque: Option<f64>,
}

/// A formation edge: the desired displacement x_i - x_j = x_des (positions then angles).
#[derive(Debug, Clone, PartialEq)]
pub struct Edge {
    pub i: AgentId,
    pub j: AgentId,
    pub x_des: Vector6<f64>,
}

/// Per-agent edge lists of a [`Scenario`] (a cache; equal to every other index).
#[derive(Debug, Clone, Default)]
pub struct EdgeIndex(OnceLock<HashMap<AgentId, Vec<usize>>>);

impl PartialEq for EdgeIndex {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// A resolved scenario. Agents are sorted by id; the index of an agent in `agents` is its
/// index everywhere else (states, controls).
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub description: Option<String>,
    pub workspace_radius: f64,
    pub obstacles: Vec<Obstacle>,
    pub agents: Vec<AgentParams>,
    pub edges: Vec<Edge>,
    pub kappa: f64,
    /// The control law the agents run.
    pub law: Law,
    /// Parameters of the safety layer (`law: safe`).
    pub safety: SafetyParams,
    /// Barrier switches; all on unless an ablation study turns one off (never from a file).
    pub barriers: Barriers,
    /// Cache of each agent's edges, built on first use of [`Scenario::edges_of`]: leave it
    /// `Default::default()`, and build a new `Scenario` rather than editing `edges` afterwards.
    pub edge_index: EdgeIndex,
    pub t_final: f64,
    pub control_period: f64,
    pub physics_step: f64,
    pub tolerance: f64,
    pub gravity: f64,
}

/// Built-in agent defaults for the values neither the agent nor `agent_defaults` sets.
pub const DEFAULT_MASS: f64 = 20.0;
pub const DEFAULT_INERTIA: [f64; 3] = [2.0, 2.5, 3.0];
pub const DEFAULT_K: f64 = 60.0;

/// A problem found while reading a scenario file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    /// The YAML could not be read into the format (syntax, type, unknown or missing key).
    #[error("{origin}: {message}")]
    Syntax { origin: String, message: String },
    /// A per-agent value is set neither on the agent nor in `agent_defaults`.
    #[error("{origin}: agents[{index}] (id {id}): `{field}` is not set; give it on the agent or in `agent_defaults`")]
    Missing {
        origin: String,
        index: usize,
        id: AgentId,
        field: &'static str,
    },
}

impl ScenarioFile {
    /// Reads the YAML text; `origin` (usually the path) prefixes every error.
    pub fn from_yaml(text: &str, origin: &str) -> Result<Self, ParseError> {
        serde_yaml_ng::from_str(text).map_err(|e| ParseError::Syntax {
            origin: origin.to_string(),
            message: e.to_string(),
        })
    }

    /// Fills in defaults and converts to the model. Agents keep file order here; validation
    /// reports duplicates, and [`Scenario::agents`] is sorted by id afterwards.
    pub fn resolve(&self, origin: &str) -> Result<Scenario, ParseError> {
        let d = &self.agent_defaults;
        let mut agents = Vec::with_capacity(self.agents.len());
        for (index, a) in self.agents.iter().enumerate() {
            let missing = |field| ParseError::Missing {
                origin: origin.to_string(),
                index,
                id: a.id,
                field,
            };
            let p = a;
            let radius = p.radius.or(d.radius).ok_or_else(|| missing("radius"))?;
            let sensing_radius = p
                .sensing_radius
                .or(d.sensing_radius)
                .ok_or_else(|| missing("sensing_radius"))?;
            agents.push(AgentParams {
                id: a.id,
                radius,
                sensing_radius,
                mass: p.mass.or(d.mass).unwrap_or(DEFAULT_MASS),
                inertia: Vector3::from(p.inertia.or(d.inertia).unwrap_or(DEFAULT_INERTIA)),
                k: p.k.or(d.k).unwrap_or(DEFAULT_K),
                p0: Vector3::from(a.position),
                q0: Vector3::new(a.orientation[0].0, a.orientation[1].0, a.orientation[2].0),
                max_force: p.max_force.or(d.max_force),
                max_torque: p.max_torque.or(d.max_torque),
            });
        }
        agents.sort_by_key(|a| a.id);
        let edges = self
            .edges
            .iter()
            .map(|e| Edge {
                i: e.i,
                j: e.j,
                x_des: Vector6::new(
                    e.p_des[0],
                    e.p_des[1],
                    e.p_des[2],
                    e.q_des[0].0,
                    e.q_des[1].0,
                    e.q_des[2].0,
                ),
            })
            .collect();
        let s = &self.simulation;
        Ok(Scenario {
            name: self.name.clone(),
            description: self.description.clone(),
            workspace_radius: self.workspace.radius,
            obstacles: self
                .obstacles
                .iter()
                .map(|o| Obstacle {
                    center: Vector3::from(o.center),
                    radius: o.radius,
                })
                .collect(),
            agents,
            edges,
            kappa: self.controller.kappa,
            law: self.controller.law,
            safety: self.controller.safety,
            barriers: Default::default(),
            edge_index: Default::default(),
            t_final: s.t_final,
            control_period: s.control_period,
            physics_step: s.physics_step,
            tolerance: s.tolerance,
            gravity: s.gravity,
        })
    }
}

impl Scenario {
    /// Index of agent `id` in [`Scenario::agents`].
    pub fn index_of(&self, id: AgentId) -> Option<usize> {
        self.agents.binary_search_by_key(&id, |a| a.id).ok()
    }

    /// Number of control ticks over [0, t_final].
    pub fn ticks(&self) -> u64 {
        (self.t_final / self.control_period).round() as u64
    }

    /// Physics substeps per control period.
    pub fn substeps(&self) -> u32 {
        ((self.control_period / self.physics_step).round() as u32).max(1)
    }

    /// The formation edges of agent `id` as (partner, desired x_id - x_partner), in file order.
    pub fn edges_of(&self, id: AgentId) -> impl Iterator<Item = (AgentId, Vector6<f64>)> + '_ {
        let index = self.edge_index.0.get_or_init(|| {
            let mut m: HashMap<AgentId, Vec<usize>> = HashMap::new();
            for (k, e) in self.edges.iter().enumerate() {
                m.entry(e.i).or_default().push(k);
                if e.j != e.i {
                    m.entry(e.j).or_default().push(k);
                }
            }
            m
        });
        let mine: &[usize] = index.get(&id).map_or(&[], |v| v.as_slice());
        mine.iter().map(|&k| &self.edges[k]).filter_map(move |e| {
            if e.i == id {
                Some((e.j, e.x_des))
            } else if e.j == id {
                Some((e.i, -e.x_des))
            } else {
                None
            }
        })
    }
}

impl Scenario {
    /// The file form of this scenario (every per-agent value written out), e.g. to save a
    /// generated scenario as YAML or to validate it.
    pub fn to_file(&self) -> ScenarioFile {
        let arr = |v: &Vector3<f64>| [v[0], v[1], v[2]];
        let ang = |v: &Vector3<f64>| [Angle(v[0]), Angle(v[1]), Angle(v[2])];
        ScenarioFile {
            name: self.name.clone(),
            description: self.description.clone(),
            workspace: WorkspaceFile {
                radius: self.workspace_radius,
            },
            obstacles: self
                .obstacles
                .iter()
                .map(|o| ObstacleFile {
                    center: arr(&o.center),
                    radius: o.radius,
                })
                .collect(),
            agent_defaults: AgentDefaultsFile::default(),
            agents: self
                .agents
                .iter()
                .map(|a| AgentFile {
                    id: a.id,
                    position: arr(&a.p0),
                    orientation: ang(&a.q0),
                    radius: Some(a.radius),
                    sensing_radius: Some(a.sensing_radius),
                    mass: Some(a.mass),
                    inertia: Some(arr(&a.inertia)),
                    k: Some(a.k),
                    max_force: a.max_force,
                    max_torque: a.max_torque,
                })
                .collect(),
            edges: self
                .edges
                .iter()
                .map(|e| EdgeFile {
                    i: e.i,
                    j: e.j,
                    p_des: [e.x_des[0], e.x_des[1], e.x_des[2]],
                    q_des: [Angle(e.x_des[3]), Angle(e.x_des[4]), Angle(e.x_des[5])],
                })
                .collect(),
            controller: ControllerFile {
                kappa: self.kappa,
                law: self.law,
                safety: self.safety,
            },
            simulation: SimulationFile {
                t_final: self.t_final,
                control_period: self.control_period,
                physics_step: self.physics_step,
                tolerance: self.tolerance,
                gravity: self.gravity,
            },
        }
    }

    /// The scenario as YAML text that [`ScenarioFile::from_yaml`] reads back.
    pub fn to_yaml(&self) -> String {
        serde_yaml_ng::to_string(&self.to_file()).unwrap_or_default()
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "scenario `{}`: {} agents, {} edges, {} obstacles, workspace radius {} m, \
             t_final {} s, control period {} s ({} physics substeps), kappa {}, law {}",
            self.name,
            self.agents.len(),
            self.edges.len(),
            self.obstacles.len(),
            self.workspace_radius,
            self.t_final,
            self.control_period,
            self.substeps(),
            self.kappa,
            self.law
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn angles_parse() {
        assert_eq!(parse_angle("pi/4").unwrap(), PI / 4.0);
        assert_eq!(parse_angle("-5pi/24").unwrap(), -5.0 * PI / 24.0);
        assert_eq!(parse_angle("-5*pi/24").unwrap(), -5.0 * PI / 24.0);
        assert_eq!(parse_angle("-pi/12").unwrap(), -PI / 12.0);
        assert_eq!(parse_angle("0.5").unwrap(), 0.5);
        assert!((parse_angle("30 deg").unwrap() - PI / 6.0).abs() < 1e-15);
        assert!(parse_angle("pi/0").is_err());
        assert!(parse_angle("tau").is_err());
        assert!(parse_angle("pi*4").is_err());
    }
}
