//! Validation of a scenario against the paper's assumptions.
//!
//! [`validate`] checks every condition the paper states for its guarantees to hold
//! (Assumptions 1-2, Definition 1, the initial conditions of Problem 1) plus the sanity of the
//! numbers (finite, positive where they must be, a physics step that divides the control
//! period). Each [`Finding`] names the offending field as it is written in the file
//! (`agents[2].position`, `edges[1] (2-3)`), the values involved and what would be valid.
//!
//! Graph helpers: [`components`] (connected components of the formation graph) and
//! [`inconsistent_cycles`] (fundamental cycles whose desired displacements do not sum to zero,
//! so no configuration makes every `gamma_i` vanish).

use crate::scenario::{AgentId, ParseError, Scenario, ScenarioFile};
use nalgebra::{Vector3, Vector6};
use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::f64::consts::PI;
use std::fmt;

/// How bad a finding is: errors make the scenario unusable (the paper's guarantees do not
/// apply, or the numbers make no sense); warnings are reported but allowed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Severity {
    Error,
    Warning,
}

impl fmt::Display for Severity {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Severity::Error => "error",
            Severity::Warning => "warning",
        })
    }
}

/// One problem found in a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    pub severity: Severity,
    /// Where in the file: `agents[2].position`, `edges[1] (2-3)`, `simulation.physics_step`.
    pub field: String,
    /// The offending values and what would be valid.
    pub message: String,
}

impl Finding {
    pub fn error(field: impl Into<String>, message: impl Into<String>) -> Self {
        Finding {
            severity: Severity::Error,
            field: field.into(),
            message: message.into(),
        }
    }

    pub fn warning(field: impl Into<String>, message: impl Into<String>) -> Self {
        Finding {
            severity: Severity::Warning,
            field: field.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for Finding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}: {}", self.severity, self.field, self.message)
    }
}

/// Everything [`validate`] found, in the order the checks ran.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    pub findings: Vec<Finding>,
}

impl Report {
    /// The findings of severity [`Severity::Error`].
    pub fn errors(&self) -> impl Iterator<Item = &Finding> {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Error)
    }

    /// The findings of severity [`Severity::Warning`].
    pub fn warnings(&self) -> impl Iterator<Item = &Finding> {
        self.findings
            .iter()
            .filter(|f| f.severity == Severity::Warning)
    }

    /// True when there is no error (warnings allowed).
    pub fn is_ok(&self) -> bool {
        self.errors().next().is_none()
    }
}

impl fmt::Display for Report {
    /// One finding per line: `error: FIELD: MESSAGE` or `warning: FIELD: MESSAGE`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (n, finding) in self.findings.iter().enumerate() {
            if n > 0 {
                writeln!(f)?;
            }
            write!(f, "{finding}")?;
        }
        Ok(())
    }
}

/// A fundamental cycle of the formation graph whose desired displacements do not sum to zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// The agents in cycle order, starting at the smallest id, without repeating it:
    /// `[2, 3, 4]` is the cycle 2 -> 3 -> 4 -> 2.
    pub agents: Vec<AgentId>,
    /// Sum of `x_des` along the cycle in that direction
    /// (`x_23,des + x_34,des + x_42,des` for `[2, 3, 4]`), `[x, y, z, phi, theta, psi]`.
    pub residual: Vector6<f64>,
}

/// Names of the six components of `x = [p; q]`, and their units.
const COMPONENT: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];
const SYMBOL: [&str; 6] = ["x", "y", "z", "phi", "theta", "psi"];
const UNIT: [&str; 6] = ["m", "m", "m", "rad", "rad", "rad"];

/// Relative tolerance of "physics_step divides control_period" and "t_final is a multiple of
/// control_period".
const STEP_REL_TOL: f64 = 1e-9;
/// The longest run accepted, in control ticks (11.6 days at 100 Hz).
pub const MAX_TICKS: f64 = 1e8;
/// Above this estimated trajectory size a warning is given.
const TRAJECTORY_WARN_BYTES: f64 = 2e9;
/// Largest scenario file read [bytes]: ample for thousands of agents, and it bounds the
/// parser's time on hostile input.
pub const MAX_FILE_BYTES: usize = 16 << 20;
/// Deepest `[`/`{` nesting accepted before parsing: the YAML parser's time grows faster than
/// linearly with nesting depth, and a scenario needs 3.
pub const MAX_FLOW_NESTING: usize = 64;

/// Rejects input that would make the YAML parser slow before it runs.
fn precheck(text: &str, origin: &str) -> Result<(), ParseError> {
    let fail = |message: String| {
        Err(ParseError::Syntax {
            origin: origin.to_string(),
            message,
        })
    };
    if text.len() > MAX_FILE_BYTES {
        return fail(format!(
            "the file is {} bytes; scenario files are limited to {} bytes",
            text.len(),
            MAX_FILE_BYTES
        ));
    }
    let (mut depth, mut line) = (0usize, 1usize);
    let (mut quote, mut comment) = (None::<char>, false);
    for c in text.chars() {
        match c {
            '\n' => {
                line += 1;
                comment = false;
                continue;
            }
            _ if comment => continue,
            '\'' | '"' if quote == Some(c) => quote = None,
            '\'' | '"' if quote.is_none() => quote = Some(c),
            '#' if quote.is_none() => comment = true,
            '[' | '{' if quote.is_none() => {
                depth += 1;
                if depth > MAX_FLOW_NESTING {
                    return fail(format!(
                        "line {line}: brackets nested more than {MAX_FLOW_NESTING} deep; a \
                         scenario needs at most 3"
                    ));
                }
            }
            ']' | '}' if quote.is_none() => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    Ok(())
}

/// Absolute tolerance (scaled by the largest |x_des| component) of the cycle consistency check.
const CYCLE_TOL: f64 = 1e-9;

/// Parse + resolve + validate in one go; returns the scenario and report, or the parse error.
pub fn load(text: &str, origin: &str) -> Result<(Scenario, Report), ParseError> {
    precheck(text, origin)?;
    let file = ScenarioFile::from_yaml(text, origin)?;
    let scenario = file.resolve(origin)?;
    let report = validate(&file, &scenario);
    Ok((scenario, report))
}

/// Checks a resolved scenario (and the file it came from, for field names and for the values
/// that were set explicitly) against the paper. When some number is NaN or infinite, only that
/// is reported together with the checks that do not need it (ids, edges, signs, timing): the
/// geometric checks would only repeat it.
pub fn validate(file: &ScenarioFile, s: &Scenario) -> Report {
    let mut v = Validator {
        file,
        s,
        findings: Vec::new(),
        file_index: file_index_of_sorted(file, s),
    };
    let all_finite = v.check_finite();
    v.check_positive();
    v.check_timing();
    v.check_actuators_and_safety();
    let graph_edges = v.check_structure();
    if all_finite {
        v.check_assumptions();
        v.check_initial_conditions();
        v.check_edges(&graph_edges);
        v.check_formation(&graph_edges);
    }
    v.check_connected(&graph_edges);
    Report {
        findings: v.findings,
    }
}

/// Connected components of the formation graph: each sorted by id, ordered by smallest id.
/// Every agent is in exactly one component (an agent without edges is its own component).
/// Edges that name an unknown agent or join an agent to itself are ignored.
pub fn components(s: &Scenario) -> Vec<Vec<AgentId>> {
    let edges: Vec<usize> = usable_edges(s);
    let g = Graph::new(s, &edges);
    let forest = g.spanning_forest();
    forest
        .components
        .iter()
        .map(|c| {
            let mut ids: Vec<AgentId> = c.iter().map(|&n| g.ids[n]).collect();
            ids.sort_unstable();
            ids
        })
        .collect()
}

/// Fundamental cycles of the formation graph whose residual, the sum of `x_des` around the cycle, has a component larger than
/// `tol` in absolute value (or not finite). Empty when the desired displacements are
/// consistent, i.e. when some configuration makes every `gamma_i` zero. The spanning forest
/// takes the edges in `Scenario::edges` order: each edge that joins two agents already
/// connected by earlier edges closes one fundamental cycle. Two edges between the
/// same pair form a cycle of two agents. Edges that name an unknown agent or join an agent to
/// itself are ignored.
pub fn inconsistent_cycles(s: &Scenario, tol: f64) -> Vec<Cycle> {
    let edges = usable_edges(s);
    let g = Graph::new(s, &edges);
    let forest = g.spanning_forest();
    forest
        .cycles(&g, s)
        .into_iter()
        .filter(|(_, c)| c.residual.iter().any(|r| r.abs() > tol || !r.is_finite()))
        .map(|(_, c)| c)
        .collect()
}

/// Edges of `s` whose two ends are distinct known agents.
fn usable_edges(s: &Scenario) -> Vec<usize> {
    let ids: HashSet<AgentId> = s.agents.iter().map(|a| a.id).collect();
    s.edges
        .iter()
        .enumerate()
        .filter(|(_, e)| e.i != e.j && ids.contains(&e.i) && ids.contains(&e.j))
        .map(|(k, _)| k)
        .collect()
}

/// The formation graph on the distinct agent ids.
struct Graph {
    /// Distinct ids, sorted.
    ids: Vec<AgentId>,
    /// Index in `Scenario::agents` of the first agent with that id.
    agent: Vec<usize>,
    /// For each node: (neighbour node, edge index, desired x_self - x_neighbour).
    adj: Vec<Vec<(usize, usize, Vector6<f64>)>>,
    /// (node i, node j, edge index) in edge order.
    edge_list: Vec<(usize, usize, usize)>,
}

impl Graph {
    fn new(s: &Scenario, edges: &[usize]) -> Self {
        let mut ids = Vec::new();
        let mut agent = Vec::new();
        let mut node_of: HashMap<AgentId, usize> = HashMap::new();
        let mut order: Vec<usize> = (0..s.agents.len()).collect();
        order.sort_by_key(|&k| s.agents[k].id);
        for k in order {
            let id = s.agents[k].id;
            if let std::collections::hash_map::Entry::Vacant(e) = node_of.entry(id) {
                e.insert(ids.len());
                ids.push(id);
                agent.push(k);
            }
        }
        let mut adj = vec![Vec::new(); ids.len()];
        let mut edge_list = Vec::new();
        let mut edges = edges.to_vec();
        edges.sort_unstable();
        for &k in &edges {
            let e = &s.edges[k];
            let (Some(&a), Some(&b)) = (node_of.get(&e.i), node_of.get(&e.j)) else {
                continue;
            };
            if a == b {
                continue;
            }
            adj[a].push((b, k, e.x_des));
            adj[b].push((a, k, -e.x_des));
            edge_list.push((a, b, k));
        }
        Graph {
            ids,
            agent,
            adj,
            edge_list,
        }
    }
}

/// A breadth-first spanning forest with the configuration it implies: `rel[n]` is the desired
/// `x_n - x_root` along the tree.
struct Forest {
    components: Vec<Vec<usize>>,
    component_of: Vec<usize>,
    parent: Vec<Option<usize>>,
    depth: Vec<usize>,
    rel: Vec<Vector6<f64>>,
    /// Edges outside the forest, each closing one fundamental cycle.
    non_tree: Vec<usize>,
}

impl Graph {
    /// Tree edges are taken in file order (an edge joining two nodes already connected
    /// closes a cycle), then each tree is rooted at its smallest id and walked breadth first.
    fn spanning_forest(&self) -> Forest {
        let n = self.ids.len();
        let mut f = Forest {
            components: Vec::new(),
            component_of: vec![usize::MAX; n],
            parent: vec![None; n],
            depth: vec![0; n],
            rel: vec![Vector6::zeros(); n],
            non_tree: Vec::new(),
        };
        // Union-find in edge order.
        let mut up: Vec<usize> = (0..n).collect();
        fn find(up: &mut [usize], mut x: usize) -> usize {
            while up[x] != x {
                up[x] = up[up[x]];
                x = up[x];
            }
            x
        }
        let mut tree: HashSet<usize> = HashSet::new();
        for &(a, b, k) in &self.edge_list {
            let (ra, rb) = (find(&mut up, a), find(&mut up, b));
            if ra == rb {
                f.non_tree.push(k);
            } else {
                up[ra] = rb;
                tree.insert(k);
            }
        }
        for root in 0..n {
            if f.component_of[root] != usize::MAX {
                continue;
            }
            let c = f.components.len();
            let mut members = vec![root];
            f.component_of[root] = c;
            let mut queue = VecDeque::from([root]);
            while let Some(u) = queue.pop_front() {
                for &(w, k, d) in &self.adj[u] {
                    if tree.contains(&k) && f.component_of[w] == usize::MAX {
                        f.component_of[w] = c;
                        f.parent[w] = Some(u);
                        f.depth[w] = f.depth[u] + 1;
                        // d = x_u - x_w desired, so x_w = x_u - d.
                        f.rel[w] = f.rel[u] - d;
                        members.push(w);
                        queue.push_back(w);
                    }
                }
            }
            f.components.push(members);
        }
        f
    }
}

impl Forest {
    /// Every fundamental cycle, with the index of the edge that closes it.
    fn cycles(&self, g: &Graph, s: &Scenario) -> Vec<(usize, Cycle)> {
        let node_of: HashMap<AgentId, usize> =
            g.ids.iter().enumerate().map(|(n, &id)| (id, n)).collect();
        let mut out = Vec::new();
        for &k in &self.non_tree {
            let e = &s.edges[k];
            let (a, b) = (node_of[&e.i], node_of[&e.j]);
            // Cycle a -> b -> (tree path) -> a; its x_des sum is
            // x_ab,des + (x_b - x_a along the tree).
            let residual = e.x_des - (self.rel[a] - self.rel[b]);
            // Tree paths up to the lowest common ancestor.
            let (mut pa, mut pb) = (vec![a], vec![b]);
            let (mut ua, mut ub) = (a, b);
            while self.depth[ua] > self.depth[ub] {
                ua = self.parent[ua].expect("depth > 0 has a parent");
                pa.push(ua);
            }
            while self.depth[ub] > self.depth[ua] {
                ub = self.parent[ub].expect("depth > 0 has a parent");
                pb.push(ub);
            }
            while ua != ub {
                ua = self.parent[ua].expect("same component");
                ub = self.parent[ub].expect("same component");
                pa.push(ua);
                pb.push(ub);
            }
            // b up to the lca, then back down to a (the lca once); the edge a -> b closes it.
            let mut nodes = pb.clone();
            nodes.extend(pa[..pa.len() - 1].iter().rev().copied());
            let mut agents: Vec<AgentId> = nodes.iter().map(|&n| g.ids[n]).collect();
            let start = agents
                .iter()
                .enumerate()
                .min_by_key(|(_, &id)| id)
                .map(|(p, _)| p)
                .unwrap_or(0);
            agents.rotate_left(start);
            out.push((k, Cycle { agents, residual }));
        }
        out
    }
}

/// For each index of `s.agents` (sorted by id), the index of the same agent in `file.agents`.
/// `resolve` sorts stably, so equal ids keep file order.
fn file_index_of_sorted(file: &ScenarioFile, s: &Scenario) -> Option<Vec<usize>> {
    if file.agents.len() != s.agents.len() {
        return None;
    }
    let mut order: Vec<usize> = (0..file.agents.len()).collect();
    order.sort_by_key(|&k| file.agents[k].id);
    let same = order
        .iter()
        .zip(&s.agents)
        .all(|(&k, a)| file.agents[k].id == a.id);
    same.then_some(order)
}

struct Validator<'a> {
    file: &'a ScenarioFile,
    s: &'a Scenario,
    findings: Vec<Finding>,
    file_index: Option<Vec<usize>>,
}

impl Validator<'_> {
    fn error(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.findings.push(Finding::error(field, message));
    }

    fn warning(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.findings.push(Finding::warning(field, message));
    }

    /// Field name of resolved agent `k`: `agents[FILE_INDEX]`.
    fn agent_field(&self, k: usize) -> String {
        match &self.file_index {
            Some(map) => format!("agents[{}]", map[k]),
            None => format!("agent {}", self.s.agents[k].id),
        }
    }

    fn edge_field(&self, k: usize) -> String {
        let e = &self.s.edges[k];
        format!("edges[{k}] ({}-{})", e.i, e.j)
    }

    /// Every number of the file is finite. Returns true when they all are.
    fn check_finite(&mut self) -> bool {
        let f = self.file;
        let mut bad: Vec<(String, String)> = Vec::new();
        let mut scalar = |field: String, v: f64| {
            if !v.is_finite() {
                bad.push((
                    field,
                    format!("{} is not a finite number; give a finite value", num(v)),
                ));
            }
        };
        scalar("workspace.radius".into(), f.workspace.radius);
        for (z, o) in f.obstacles.iter().enumerate() {
            scalar(format!("obstacles[{z}].radius"), o.radius);
        }
        let d = &f.agent_defaults;
        for (name, v) in [
            ("radius", d.radius),
            ("sensing_radius", d.sensing_radius),
            ("mass", d.mass),
            ("k", d.k),
        ] {
            if let Some(v) = v {
                scalar(format!("agent_defaults.{name}"), v);
            }
        }
        for (k, a) in f.agents.iter().enumerate() {
            for (name, v) in [
                ("radius", a.radius),
                ("sensing_radius", a.sensing_radius),
                ("mass", a.mass),
                ("k", a.k),
            ] {
                if let Some(v) = v {
                    scalar(format!("agents[{k}].{name}"), v);
                }
            }
        }
        scalar("controller.kappa".into(), f.controller.kappa);
        let sim = &f.simulation;
        for (name, v) in [
            ("t_final", sim.t_final),
            ("control_period", sim.control_period),
            ("physics_step", sim.physics_step),
            ("tolerance", sim.tolerance),
            ("gravity", sim.gravity),
        ] {
            scalar(format!("simulation.{name}"), v);
        }
        // Vectors: name the component.
        let mut vector = |field: String, v: &[f64], names: &[&str]| {
            for (c, &x) in v.iter().enumerate() {
                if !x.is_finite() {
                    bad.push((
                        field.clone(),
                        format!(
                            "{} component is {}, not a finite number (value {}); give finite values",
                            names[c],
                            num(x),
                            list(v)
                        ),
                    ));
                }
            }
        };
        let xyz = ["x", "y", "z"];
        let angles = ["phi", "theta", "psi"];
        let moments = ["Ixx", "Iyy", "Izz"];
        for (z, o) in f.obstacles.iter().enumerate() {
            vector(format!("obstacles[{z}].center"), &o.center, &xyz);
        }
        if let Some(i) = &d.inertia {
            vector("agent_defaults.inertia".into(), i, &moments);
        }
        for (k, a) in f.agents.iter().enumerate() {
            vector(format!("agents[{k}].position"), &a.position, &xyz);
            let q = a.orientation.map(|x| x.0);
            vector(format!("agents[{k}].orientation"), &q, &angles);
            if let Some(i) = &a.inertia {
                vector(format!("agents[{k}].inertia"), i, &moments);
            }
        }
        for (k, e) in f.edges.iter().enumerate() {
            let base = format!("edges[{k}] ({}-{})", e.i, e.j);
            vector(format!("{base}.p_des"), &e.p_des, &xyz);
            let q = e.q_des.map(|x| x.0);
            vector(format!("{base}.q_des"), &q, &angles);
        }
        let ok = bad.is_empty();
        for (field, message) in bad {
            self.error(field, message);
        }
        ok
    }

    /// Actuator bounds (`max_force` must exceed the body's weight, or it cannot hover;
    /// `max_torque` > 0) and the safety layer's parameters (`controller.safety`).
    fn check_actuators_and_safety(&mut self) {
        let (f, s) = (self.file, self.s);
        let mut out: Vec<Finding> = Vec::new();
        let finite_positive = |out: &mut Vec<Finding>, field: String, v: f64, what: &str| {
            if !v.is_finite() || v <= 0.0 {
                out.push(Finding::error(
                    field,
                    format!("{what} = {} must be a positive finite number", num(v)),
                ));
                false
            } else {
                true
            }
        };
        let d = &f.agent_defaults;
        if let Some(v) = d.max_force {
            finite_positive(
                &mut out,
                "agent_defaults.max_force".into(),
                v,
                "max_force [N]",
            );
        }
        if let Some(v) = d.max_torque {
            finite_positive(
                &mut out,
                "agent_defaults.max_torque".into(),
                v,
                "max_torque [N m]",
            );
        }
        for (k, a) in f.agents.iter().enumerate() {
            if let Some(v) = a.max_force {
                finite_positive(
                    &mut out,
                    format!("agents[{k}].max_force"),
                    v,
                    "max_force [N]",
                );
            }
            if let Some(v) = a.max_torque {
                finite_positive(
                    &mut out,
                    format!("agents[{k}].max_torque"),
                    v,
                    "max_torque [N m]",
                );
            }
        }
        // The resolved bound against the body's weight: name the field that set it.
        for (k, a) in s.agents.iter().enumerate() {
            let Some(fmax) = a.max_force.filter(|v| v.is_finite() && *v > 0.0) else {
                continue;
            };
            let weight = a.mass * s.gravity;
            if a.mass.is_finite() && fmax <= weight {
                let own = self
                    .file_index
                    .as_ref()
                    .and_then(|m| f.agents.get(m[k]))
                    .is_some_and(|af| af.max_force.is_some());
                let field = if own {
                    format!("{}.max_force", self.agent_field(k))
                } else {
                    "agent_defaults.max_force".to_string()
                };
                out.push(Finding::error(
                    field,
                    format!(
                        "max_force = {} N of agent {} does not exceed its weight m g = {} N: the \
                         body could not hover, let alone brake; give more than {} N",
                        num(fmax),
                        a.id,
                        num(weight),
                        num(weight)
                    ),
                ));
            }
        }
        let safety = &f.controller.safety;
        if !(safety.decay.is_finite() && safety.decay > 0.0 && safety.decay < 1.0) {
            out.push(Finding::error(
                "controller.safety.decay",
                format!(
                    "decay = {} must lie in (0, 1): the share of a safety margin one control \
                     period may use up (0.5 by default)",
                    num(safety.decay)
                ),
            ));
        }
        finite_positive(
            &mut out,
            "controller.safety.braking".into(),
            safety.braking,
            "braking [m/s^2]",
        );
        finite_positive(
            &mut out,
            "controller.safety.angular_braking".into(),
            safety.angular_braking,
            "angular_braking [rad/s^2]",
        );
        if !(safety.delay.is_finite() && safety.delay >= 0.0) {
            out.push(Finding::error(
                "controller.safety.delay",
                format!(
                    "delay = {} s must be a finite number >= 0 (0 in lockstep)",
                    num(safety.delay)
                ),
            ));
        }
        self.findings.extend(out);
    }

    /// Radii, masses, inertias, gains, kappa, periods, t_final and tolerance are > 0;
    /// gravity is >= 0. Non-finite values were reported by `check_finite`.
    fn check_positive(&mut self) {
        let f = self.file;
        let mut out: Vec<Finding> = Vec::new();
        let mut positive = |field: String, v: f64, what: &str, unit: &str| {
            if v.is_finite() && v <= 0.0 {
                out.push(Finding::error(
                    field,
                    format!("{what} = {} {unit} must be > 0", num(v)),
                ));
            }
        };
        positive(
            "workspace.radius".into(),
            f.workspace.radius,
            "workspace radius r_w",
            "m",
        );
        for (z, o) in f.obstacles.iter().enumerate() {
            positive(
                format!("obstacles[{z}].radius"),
                o.radius,
                "obstacle radius r_o",
                "m",
            );
        }
        let mut agent_values = |prefix: &str,
                                radius: Option<f64>,
                                sensing: Option<f64>,
                                mass: Option<f64>,
                                inertia: Option<[f64; 3]>,
                                k: Option<f64>| {
            if let Some(v) = radius {
                positive(format!("{prefix}.radius"), v, "body radius r_i", "m");
            }
            if let Some(v) = sensing {
                positive(
                    format!("{prefix}.sensing_radius"),
                    v,
                    "sensing radius d_i",
                    "m",
                );
            }
            if let Some(v) = mass {
                positive(format!("{prefix}.mass"), v, "mass", "kg");
            }
            if let Some(v) = k {
                positive(format!("{prefix}.k"), v, "velocity gain k_i", "(N s/m)");
            }
            if let Some(i) = inertia {
                for (c, name) in ["Ixx", "Iyy", "Izz"].iter().enumerate() {
                    positive(
                        format!("{prefix}.inertia"),
                        i[c],
                        &format!("principal moment {name}"),
                        "kg m^2",
                    );
                }
            }
        };
        let d = &f.agent_defaults;
        agent_values(
            "agent_defaults",
            d.radius,
            d.sensing_radius,
            d.mass,
            d.inertia,
            d.k,
        );
        for (k, a) in f.agents.iter().enumerate() {
            agent_values(
                &format!("agents[{k}]"),
                a.radius,
                a.sensing_radius,
                a.mass,
                a.inertia,
                a.k,
            );
        }
        positive(
            "controller.kappa".into(),
            f.controller.kappa,
            "kappa",
            "(dimensionless)",
        );
        let sim = &f.simulation;
        positive("simulation.t_final".into(), sim.t_final, "t_final", "s");
        positive(
            "simulation.control_period".into(),
            sim.control_period,
            "control_period",
            "s",
        );
        positive(
            "simulation.physics_step".into(),
            sim.physics_step,
            "physics_step",
            "s",
        );
        positive(
            "simulation.tolerance".into(),
            sim.tolerance,
            "tolerance",
            "(m and rad)",
        );
        if sim.gravity.is_finite() && sim.gravity < 0.0 {
            out.push(Finding::error(
                "simulation.gravity",
                format!(
                    "gravity = {} m/s^2 must be >= 0 (it acts along -z; 9.81 on Earth)",
                    num(sim.gravity)
                ),
            ));
        }
        // A rigid body's principal moments obey the triangle inequality.
        let mut triangle = |field: String, i: [f64; 3]| {
            if i.iter().all(|x| x.is_finite() && *x > 0.0) {
                for (a, b, c) in [(0, 1, 2), (1, 2, 0), (2, 0, 1)] {
                    if i[a] + i[b] < i[c] {
                        let n = ["Ixx", "Iyy", "Izz"];
                        out.push(Finding::warning(
                            field.clone(),
                            format!(
                                "inertia {} is not a rigid body: {} + {} = {} < {} = {}; \
                                 principal moments satisfy the triangle inequality",
                                list(&i),
                                n[a],
                                n[b],
                                num(i[a] + i[b]),
                                n[c],
                                num(i[c])
                            ),
                        ));
                    }
                }
            }
        };
        if let Some(i) = d.inertia {
            triangle("agent_defaults.inertia".into(), i);
        }
        for (k, a) in f.agents.iter().enumerate() {
            if let Some(i) = a.inertia {
                triangle(format!("agents[{k}].inertia"), i);
            }
        }
        self.findings.extend(out);
    }

    /// physics_step divides control_period and is <= it; t_final is a multiple of it.
    fn check_timing(&mut self) {
        let (cp, ps, tf) = (self.s.control_period, self.s.physics_step, self.s.t_final);
        let usable = |v: f64| v.is_finite() && v > 0.0;
        if !(usable(cp) && usable(ps)) {
            return;
        }
        let ratio = cp / ps;
        if ratio < 1.0 - STEP_REL_TOL {
            self.error(
                "simulation.physics_step",
                format!(
                    "physics_step = {} s must be <= control_period = {} s \
                     (the integrator takes whole steps inside one control period)",
                    num(ps),
                    num(cp)
                ),
            );
        } else if ratio > u32::MAX as f64 {
            self.error(
                "simulation.physics_step",
                format!(
                    "physics_step = {} s gives {} substeps per control_period = {} s; \
                     at most {} are possible",
                    num(ps),
                    num(ratio),
                    num(cp),
                    u32::MAX
                ),
            );
        } else if (ratio - ratio.round()).abs() > STEP_REL_TOL * ratio {
            let (lo, hi) = (ratio.floor().max(1.0), ratio.ceil());
            self.error(
                "simulation.physics_step",
                format!(
                    "physics_step = {} s must divide control_period = {} s \
                     (their ratio {} is not an integer); e.g. {} s ({} substeps) or {} s ({} substeps)",
                    num(ps),
                    num(cp),
                    num(ratio),
                    num(cp / hi),
                    hi,
                    num(cp / lo),
                    lo
                ),
            );
        }
        if usable(tf) {
            let ticks = tf / cp;
            if (ticks - ticks.round()).abs() > STEP_REL_TOL * ticks.max(1.0) {
                let n = ticks.round().max(1.0);
                self.warning(
                    "simulation.t_final",
                    format!(
                        "t_final = {} s is not a multiple of control_period = {} s \
                         (ratio {}); the run covers {} ticks = {} s",
                        num(tf),
                        num(cp),
                        num(ticks),
                        n,
                        num(n * cp)
                    ),
                );
            }
            if ticks > MAX_TICKS {
                self.error(
                    "simulation.t_final",
                    format!(
                        "t_final = {} s at control_period = {} s is {} ticks; at most {} \
                         are allowed (split the run, or lengthen the control period)",
                        num(tf),
                        num(cp),
                        num(ticks.round()),
                        num(MAX_TICKS)
                    ),
                );
            } else {
                // trajectory.csv keeps 20 numbers per agent and tick
                let bytes = ticks * (20.0 * self.s.agents.len() as f64 + 6.0) * 8.0;
                if bytes > TRAJECTORY_WARN_BYTES {
                    self.warning(
                        "simulation.t_final",
                        format!(
                            "{} ticks of {} agents: the trajectory alone needs about {:.1} GB \
                             of memory",
                            num(ticks.round()),
                            self.s.agents.len(),
                            bytes / 1e9
                        ),
                    );
                }
            }
        }
    }

    /// Agent ids, edge endpoints, self/duplicate edges, N >= 2, every agent has an edge.
    /// Returns the edges that form the formation graph (known distinct ends, first of a pair).
    fn check_structure(&mut self) -> Vec<usize> {
        let f = self.file;
        if f.agents.len() < 2 {
            self.error(
                "agents",
                format!(
                    "{} agent(s) given; the formation needs N >= 2 agents",
                    f.agents.len()
                ),
            );
        }
        let mut first: BTreeMap<AgentId, usize> = BTreeMap::new();
        for (k, a) in f.agents.iter().enumerate() {
            if let Some(&m) = first.get(&a.id) {
                self.error(
                    format!("agents[{k}].id"),
                    format!(
                        "id {} is already used by agents[{m}]; every agent needs a unique id",
                        a.id
                    ),
                );
            } else {
                first.insert(a.id, k);
            }
        }
        let known = first
            .keys()
            .map(|id| id.to_string())
            .collect::<Vec<_>>()
            .join(", ");
        let mut pairs: HashMap<(AgentId, AgentId), usize> = HashMap::new();
        let mut graph = Vec::new();
        for (k, e) in f.edges.iter().enumerate() {
            let base = format!("edges[{k}] ({}-{})", e.i, e.j);
            let mut ok = true;
            for (end, id) in [("i", e.i), ("j", e.j)] {
                if !first.contains_key(&id) {
                    self.error(
                        format!("{base}.{end}"),
                        format!("agent {id} is not in `agents` (known ids: {known})"),
                    );
                    ok = false;
                }
            }
            if e.i == e.j {
                self.error(
                    base.clone(),
                    format!(
                        "self-edge: i = j = {}; an edge joins two different agents",
                        e.i
                    ),
                );
                ok = false;
            }
            if !ok {
                continue;
            }
            let key = (e.i.min(e.j), e.i.max(e.j));
            if let Some(&m) = pairs.get(&key) {
                let o = &f.edges[m];
                self.error(
                    base,
                    format!(
                        "duplicates edges[{m}] ({}-{}): the pair {{{}, {}}} is already an edge \
                         (x_ji,des = -x_ij,des is implied); give each pair once",
                        o.i, o.j, key.0, key.1
                    ),
                );
                continue;
            }
            pairs.insert(key, k);
            graph.push(k);
        }
        let mut has_edge: HashSet<AgentId> = HashSet::new();
        for &k in &graph {
            has_edge.insert(f.edges[k].i);
            has_edge.insert(f.edges[k].j);
        }
        for (&id, &k) in &first {
            if !has_edge.contains(&id) {
                self.error(
                    format!("agents[{k}]"),
                    format!(
                        "agent {id} has no formation edge; N_{id}(0) must be nonempty \
                         (Problem 1): add an edge with i: {id} or j: {id} to `edges`"
                    ),
                );
            }
        }
        graph
    }

    /// Assumption 1, Assumption 2, d_i > r_i + r_o, r_i < r_w.
    fn check_assumptions(&mut self) {
        let s = self.s;
        let n = s.agents.len();
        let rw = s.workspace_radius;
        // Largest r_i + r_j over pairs i != j, and the pair.
        let mut pair_max: Option<(f64, usize, usize)> = None;
        for a in 0..n {
            for b in a + 1..n {
                let v = s.agents[a].radius + s.agents[b].radius;
                if pair_max.is_none_or(|(m, _, _)| v > m) {
                    pair_max = Some((v, a, b));
                }
            }
        }
        let r_max = s
            .agents
            .iter()
            .map(|a| a.radius)
            .fold(f64::NEG_INFINITY, f64::max);
        for k in 0..n {
            let a = &s.agents[k];
            let field = self.agent_field(k);
            if let Some((m, i, j)) = pair_max {
                if a.sensing_radius <= m {
                    let (ii, jj) = (s.agents[i].id, s.agents[j].id);
                    self.error(
                        format!("{field}.sensing_radius"),
                        format!(
                            "d_{} = {} m must be > max over pairs of r_i + r_j = {} m \
                             (r_{ii} + r_{jj}) (Assumption 1)",
                            a.id,
                            num(a.sensing_radius),
                            num(m)
                        ),
                    );
                }
            }
            if a.radius >= rw {
                self.error(
                    format!("{field}.radius"),
                    format!(
                        "r_{} = {} m must be < r_w = {} m",
                        a.id,
                        num(a.radius),
                        num(rw)
                    ),
                );
            }
            for (z, o) in s.obstacles.iter().enumerate() {
                let need = a.radius + o.radius;
                if a.sensing_radius <= need {
                    self.error(
                        format!("{field}.sensing_radius"),
                        format!(
                            "d_{} = {} m must be > r_{} + r_o = {} m for obstacles[{z}], else \
                             its obstacle barrier never activates (breakpoint \
                             d_i^2 - (r_i + r_o)^2 = {} m^2 is not positive)",
                            a.id,
                            num(a.sensing_radius),
                            a.id,
                            num(need),
                            num(a.sensing_radius.powi(2) - need.powi(2))
                        ),
                    );
                }
            }
        }
        if n == 0 {
            return;
        }
        let obs = &s.obstacles;
        for z in 0..obs.len() {
            for w in z + 1..obs.len() {
                let sep = (obs[z].center - obs[w].center).norm();
                let need = 2.0 * r_max + obs[z].radius + obs[w].radius;
                if sep <= need {
                    self.error(
                        format!("obstacles[{w}]"),
                        format!(
                            "obstacles[{z}] and obstacles[{w}] are {} m apart (centres); \
                             Assumption 2 needs > 2 max r_i + r_o{z} + r_o{w} = {} m so that \
                             agents can pass between them",
                            num(sep),
                            num(need)
                        ),
                    );
                }
            }
        }
        for (z, o) in obs.iter().enumerate() {
            let gap = rw - (o.center.norm() + o.radius);
            let need = 2.0 * r_max;
            if gap <= need {
                self.error(
                    format!("obstacles[{z}]"),
                    format!(
                        "gap to the workspace boundary r_w - (||p_o|| + r_o) = {} m; \
                         Assumption 2 needs > 2 max r_i = {} m so that agents can pass",
                        num(gap),
                        num(need)
                    ),
                );
            }
        }
    }

    /// Problem 1 at t = 0: no collisions, inside the workspace, |theta_i(0)| < pi/2.
    fn check_initial_conditions(&mut self) {
        let s = self.s;
        let n = s.agents.len();
        for a in 0..n {
            for b in a + 1..n {
                let (pa, pb) = (&s.agents[a], &s.agents[b]);
                let dist = (pa.p0 - pb.p0).norm();
                let need = pa.radius + pb.radius;
                if dist <= need {
                    let later = self.later(a, b);
                    self.error(
                        format!("{}.position", self.agent_field(later)),
                        format!(
                            "agents {i} and {j} collide at t = 0: ||p_{i}(0) - p_{j}(0)|| = {} m, \
                             must be > r_{i} + r_{j} = {} m (Problem 1)",
                            num(dist),
                            num(need),
                            i = pa.id,
                            j = pb.id
                        ),
                    );
                }
            }
        }
        for k in 0..n {
            let a = &s.agents[k];
            let field = self.agent_field(k);
            for (z, o) in s.obstacles.iter().enumerate() {
                let dist = (a.p0 - o.center).norm();
                let need = a.radius + o.radius;
                if dist <= need {
                    self.error(
                        format!("{field}.position"),
                        format!(
                            "agent {i} collides with obstacles[{z}] at t = 0: \
                             ||p_{i}(0) - p_o|| = {} m, must be > r_{i} + r_o = {} m (Problem 1)",
                            num(dist),
                            num(need),
                            i = a.id
                        ),
                    );
                }
            }
            let reach = a.p0.norm() + a.radius;
            if reach >= s.workspace_radius {
                self.error(
                    format!("{field}.position"),
                    format!(
                        "agent {i} is not inside the workspace at t = 0: ||p_{i}(0)|| + r_{i} = {} m, \
                         must be < r_w = {} m (Problem 1)",
                        num(reach),
                        num(s.workspace_radius),
                        i = a.id
                    ),
                );
            }
            let theta = a.q0[1];
            if theta.abs() >= PI / 2.0 {
                self.error(
                    format!("{field}.orientation"),
                    format!(
                        "pitch theta_{}(0) = {}; |theta_i(0)| must be < pi/2 = 1.570796 rad \
                         (representation singularity of J_i, Problem 1)",
                        a.id,
                        angle(theta)
                    ),
                );
            }
        }
    }

    /// Of two resolved agents, the one that comes later in the file.
    fn later(&self, a: usize, b: usize) -> usize {
        match &self.file_index {
            Some(map) if map[a] > map[b] => a,
            Some(_) => b,
            None => b,
        }
    }

    /// Per edge: inside sensing range at t = 0, desired distance in (r_i + r_j, min(d_i, d_j)),
    /// |theta_ij,des| < pi.
    fn check_edges(&mut self, graph: &[usize]) {
        let s = self.s;
        let first = first_agent_of(s);
        for &k in graph {
            let e = &s.edges[k];
            let (Some(&a), Some(&b)) = (first.get(&e.i), first.get(&e.j)) else {
                continue;
            };
            let (pa, pb) = (&s.agents[a], &s.agents[b]);
            let field = self.edge_field(k);
            let range = pa.sensing_radius.min(pb.sensing_radius);
            let dist0 = (pa.p0 - pb.p0).norm();
            let (i, j) = (e.i, e.j);
            if dist0 >= range {
                self.error(
                    field.clone(),
                    format!(
                        "agents {i} and {j} are {} m apart at t = 0, must be < min(d_{i}, d_{j}) = {} m: \
                         an edge must start inside sensing range (N_i(0), Problem 1)",
                        num(dist0),
                        num(range)
                    ),
                );
            }
            let des = Vector3::new(e.x_des[0], e.x_des[1], e.x_des[2]).norm();
            let low = pa.radius + pb.radius;
            if des <= low || des >= range {
                self.error(
                    format!("{field}.p_des"),
                    format!(
                        "desired distance ||p_des|| = {} m must lie in \
                         (r_{i} + r_{j}, min(d_{i}, d_{j})) = ({}, {}) m (Problem 1)",
                        num(des),
                        num(low),
                        num(range)
                    ),
                );
            }
            let theta = e.x_des[4];
            if theta.abs() >= PI {
                self.error(
                    format!("{field}.q_des"),
                    format!(
                        "desired pitch offset theta_{i}{j},des = {}; Definition 1 needs \
                         |theta_ij,des| < pi",
                        angle(theta)
                    ),
                );
            }
        }
    }

    /// Definition 1: consistency around every cycle, then (per consistent component) a goal
    /// shape that fits in the workspace, puts no two agents in collision, keeps pitch away
    /// from the singularity and can be placed clear of the obstacles.
    fn check_formation(&mut self, graph: &[usize]) {
        let s = self.s;
        let g = Graph::new(s, graph);
        let forest = g.spanning_forest();
        let scale = graph
            .iter()
            .flat_map(|&k| s.edges[k].x_des.iter().map(|x| x.abs()))
            .fold(1.0, f64::max);
        let tol = CYCLE_TOL * scale;
        let mut bad_component = vec![false; forest.components.len()];
        for (k, c) in forest.cycles(&g, s) {
            if c.residual.iter().all(|r| r.abs() <= tol) {
                continue;
            }
            let e = &s.edges[k];
            let node = g.ids.binary_search(&e.i).unwrap_or(0);
            bad_component[forest.component_of[node]] = true;
            let name = join_ids(&c.agents, "-");
            let mut path = join_ids(&c.agents, "->");
            path.push_str(&format!("->{}", c.agents[0]));
            let parts: Vec<String> = (0..6)
                .filter(|&m| c.residual[m].abs() > tol)
                .map(|m| {
                    let v = c.residual[m];
                    if m < 3 {
                        format!("{} residual {} m", COMPONENT[m], num(v))
                    } else {
                        format!("{} residual {}", COMPONENT[m], angle(v))
                    }
                })
                .collect();
            let vector = (0..6)
                .map(|m| {
                    let v = c.residual[m];
                    format!("{} {}", SYMBOL[m], num(if v.abs() > tol { v } else { 0.0 }))
                })
                .collect::<Vec<_>>()
                .join(", ");
            self.error(
                self.edge_field(k),
                format!(
                    "inconsistent desired displacements around cycle {name}: {}; the sum of \
                     x_des along {path} is [{vector}] ({}) and must be 0, else no configuration \
                     makes every gamma_i zero (infeasible formation, Definition 1)",
                    parts.join(", "),
                    UNIT.join(", ")
                ),
            );
        }
        for (c, members) in forest.components.iter().enumerate() {
            if bad_component[c] || members.len() < 2 {
                continue;
            }
            self.check_shape(&g, &forest, members, graph);
        }
    }

    /// Goal-shape checks of one consistent component.
    fn check_shape(&mut self, g: &Graph, forest: &Forest, members: &[usize], graph: &[usize]) {
        let s = self.s;
        let mut sorted = members.to_vec();
        sorted.sort_by_key(|&n| g.ids[n]);
        let names = format!(
            "{{{}}}",
            sorted
                .iter()
                .map(|&n| g.ids[n].to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
        let edge_pairs: HashSet<(AgentId, AgentId)> = graph
            .iter()
            .map(|&k| {
                let e = &s.edges[k];
                (e.i.min(e.j), e.i.max(e.j))
            })
            .collect();
        let radius = |n: usize| s.agents[g.agent[n]].radius;
        let pos = |n: usize| {
            let r = forest.rel[n];
            Vector3::new(r[0], r[1], r[2])
        };
        // Pitch: an offset keeping every theta_i in (-pi/2, pi/2) exists iff the spread < pi.
        let (mut lo, mut hi) = (members[0], members[0]);
        for &n in members {
            if forest.rel[n][4] < forest.rel[lo][4] {
                lo = n;
            }
            if forest.rel[n][4] > forest.rel[hi][4] {
                hi = n;
            }
        }
        let spread = forest.rel[hi][4] - forest.rel[lo][4];
        if spread >= PI {
            self.error(
                "edges",
                format!(
                    "the goal formation of agents {names} needs theta_{} - theta_{} = {}; no \
                     realisation keeps every |theta_i| < pi/2 (the spread must be < pi, \
                     Problem 1 and Definition 1)",
                    g.ids[hi],
                    g.ids[lo],
                    angle(spread)
                ),
            );
        }
        let mut widest: Option<(f64, usize, usize)> = None;
        let mut collide = false;
        for (x, &a) in sorted.iter().enumerate() {
            for &b in &sorted[x + 1..] {
                let dist = (pos(a) - pos(b)).norm();
                let span = dist + radius(a) + radius(b);
                if widest.is_none_or(|(w, _, _)| span > w) {
                    widest = Some((span, a, b));
                }
                let (i, j) = (g.ids[a], g.ids[b]);
                let need = radius(a) + radius(b);
                if !edge_pairs.contains(&(i, j)) && dist <= need {
                    collide = true;
                    self.error(
                        "edges",
                        format!(
                            "the goal formation puts agents {i} and {j} (no edge between them) \
                             {} m apart, must be > r_{i} + r_{j} = {} m: reaching the formation \
                             would be a collision (Definition 1)",
                            num(dist),
                            num(need)
                        ),
                    );
                }
            }
        }
        let diameter = 2.0 * s.workspace_radius;
        if let Some((span, a, b)) = widest {
            if span >= diameter {
                self.error(
                    "edges",
                    format!(
                        "the goal formation of agents {names} cannot fit in the workspace: \
                         agents {} and {} are {} m apart in it, {} m with their radii, \
                         which must be < 2 r_w = {} m (Definition 1)",
                        g.ids[a],
                        g.ids[b],
                        num((pos(a) - pos(b)).norm()),
                        num(span),
                        num(diameter)
                    ),
                );
                return;
            }
        }
        if collide {
            return;
        }
        let bodies: Vec<(Vector3<f64>, f64)> =
            members.iter().map(|&n| (pos(n), radius(n))).collect();
        if find_placement(&bodies, s).is_none() {
            self.warning(
                "edges",
                format!(
                    "found no placement of the goal formation of agents {names} inside the \
                     workspace clear of every obstacle (grid search over translations); \
                     Definition 1 may not hold"
                ),
            );
        }
    }

    fn check_connected(&mut self, graph: &[usize]) {
        let s = self.s;
        let g = Graph::new(s, graph);
        let forest = g.spanning_forest();
        if forest.components.len() > 1 {
            let list = forest
                .components
                .iter()
                .map(|c| {
                    let mut ids: Vec<AgentId> = c.iter().map(|&n| g.ids[n]).collect();
                    ids.sort_unstable();
                    format!("{{{}}}", join_ids(&ids, ", "))
                })
                .collect::<Vec<_>>()
                .join(", ");
            self.warning(
                "edges",
                format!(
                    "the formation graph is not connected: {} components {list}; each component \
                     converges to its own formation, with no desired displacement between \
                     components",
                    forest.components.len()
                ),
            );
        }
    }
}

/// Index in `s.agents` of the first agent with each id.
fn first_agent_of(s: &Scenario) -> HashMap<AgentId, usize> {
    let mut m = HashMap::new();
    for (k, a) in s.agents.iter().enumerate() {
        m.entry(a.id).or_insert(k);
    }
    m
}

/// A translation `t` such that every body `(p + t, r)` is inside the workspace and clear of
/// every obstacle, if one is found: first the translation centring the bounding box, then a
/// grid over the workspace.
fn find_placement(bodies: &[(Vector3<f64>, f64)], s: &Scenario) -> Option<Vector3<f64>> {
    if bodies.is_empty() {
        return Some(Vector3::zeros());
    }
    let rw = s.workspace_radius;
    let fits = |t: &Vector3<f64>| {
        bodies.iter().all(|(p, r)| {
            let q = p + t;
            q.norm() + r < rw
                && s.obstacles
                    .iter()
                    .all(|o| (q - o.center).norm() > r + o.radius)
        })
    };
    let mut lo = bodies[0].0;
    let mut hi = bodies[0].0;
    for (p, _) in bodies {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let centre = -(lo + hi) / 2.0;
    if fits(&centre) {
        return Some(centre);
    }
    // Keep the search cheap: about 2e6 body-obstacle tests.
    let work = (bodies.len() * (s.obstacles.len() + 1)) as f64;
    let per_axis = ((2.0e6 / work).cbrt().floor() as i64).clamp(5, 41);
    let half = per_axis / 2;
    let step = rw / half as f64;
    for ix in -half..=half {
        for iy in -half..=half {
            for iz in -half..=half {
                let t = centre + Vector3::new(ix as f64, iy as f64, iz as f64) * step;
                if fits(&t) {
                    return Some(t);
                }
            }
        }
    }
    None
}

fn join_ids(ids: &[AgentId], sep: &str) -> String {
    ids.iter()
        .map(|id| id.to_string())
        .collect::<Vec<_>>()
        .join(sep)
}

/// A number for a message: up to 6 decimals, trailing zeros trimmed; exponent form for very
/// small or large magnitudes.
fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".to_string();
    }
    if v.abs() < 1e-4 || v.abs() >= 1e9 {
        return format!("{v:e}");
    }
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter().map(|&x| num(x)).collect::<Vec<_>>().join(", ")
    )
}

/// An angle for a message: `0.785398 rad (pi/4)`, or `0.3 rad` when it is no simple multiple
/// of pi.
fn angle(v: f64) -> String {
    match pi_multiple(v) {
        Some(p) => format!("{} rad ({p})", num(v)),
        None => format!("{} rad", num(v)),
    }
}

/// `v` as `m pi / n` with n <= 48 when it is one (within 1e-9): `pi/4`, `-5pi/24`, `2pi`.
fn pi_multiple(v: f64) -> Option<String> {
    if !v.is_finite() || v == 0.0 || v.abs() > 1e3 {
        return None;
    }
    for n in 1..=48i64 {
        let m = v * n as f64 / PI;
        let mr = m.round();
        if (m - mr).abs() < 1e-9 && mr != 0.0 {
            let m = mr as i64;
            let sign = if m < 0 { "-" } else { "" };
            let coef = if m.abs() == 1 {
                String::new()
            } else {
                m.abs().to_string()
            };
            let div = if n == 1 {
                String::new()
            } else {
                format!("/{n}")
            };
            return Some(format!("{sign}{coef}pi{div}"));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Section V of the paper with q24 = +pi/8 (consistent), compact.
    const BASE: &str = r#"
name: base
workspace: {radius: 10.0}
obstacles:
  - {center: [-3.0, 3.0, 5.0], radius: 0.75}
  - {center: [-1.0, 1.0, 3.0], radius: 0.75}
agent_defaults: {radius: 0.25, sensing_radius: 5.0}
agents:
  - {id: 1, position: [-3.0, 0.0, 5.0]}
  - {id: 2, position: [-1.0, 4.0, 4.0]}
  - {id: 3, position: [-3.0, 4.0, 2.0]}
  - {id: 4, position: [-4.0, 3.0, 6.0]}
edges:
  - {i: 1, j: 2, p_des: [-1, -1, -2], q_des: ["-pi/4", 0, "-pi/4"]}
  - {i: 2, j: 3, p_des: [-2, -3, 0], q_des: ["-pi/12", 0, 0]}
  - {i: 2, j: 4, p_des: [-1, -2, 0], q_des: ["pi/8", 0, 0]}
  - {i: 3, j: 4, p_des: [1, 1, 0], q_des: ["5pi/24", 0, 0]}
"#;

    fn with(from: &str, to: &str) -> String {
        assert!(BASE.contains(from), "base has no {from:?}");
        BASE.replacen(from, to, 1)
    }

    fn report(text: &str) -> Report {
        load(text, "test").expect("parses").1
    }

    fn has(r: &Report, sev: Severity, field: &str, needle: &str) -> bool {
        r.findings
            .iter()
            .any(|f| f.severity == sev && f.field == field && f.message.contains(needle))
    }

    #[test]
    fn base_is_clean() {
        let r = report(BASE);
        assert!(r.findings.is_empty(), "{r}");
        assert!(r.is_ok());
        assert_eq!(r.to_string(), "");
    }

    #[test]
    fn numbers_and_pi_multiples() {
        assert_eq!(num(0.5), "0.5");
        assert_eq!(num(5.0), "5");
        assert_eq!(num(-0.25), "-0.25");
        assert_eq!(num(PI / 4.0), "0.785398");
        assert_eq!(num(1e-12), "1e-12");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(pi_multiple(PI / 4.0).as_deref(), Some("pi/4"));
        assert_eq!(pi_multiple(-5.0 * PI / 24.0).as_deref(), Some("-5pi/24"));
        assert_eq!(pi_multiple(2.0 * PI).as_deref(), Some("2pi"));
        assert_eq!(pi_multiple(-PI).as_deref(), Some("-pi"));
        assert_eq!(pi_multiple(0.3), None);
        assert_eq!(pi_multiple(0.0), None);
        assert_eq!(angle(PI / 4.0), "0.785398 rad (pi/4)");
        // The printed paper's roll residual, summed as floating point.
        let r = -PI / 12.0 + 5.0 * PI / 24.0 + PI / 8.0;
        assert_eq!(angle(r), "0.785398 rad (pi/4)");
    }

    #[test]
    fn paper_as_printed_cycle() {
        let text = with(r#"q_des: ["pi/8", 0, 0]"#, r#"q_des: ["-pi/8", 0, 0]"#);
        let (s, r) = load(&text, "t").unwrap();
        let cycles = inconsistent_cycles(&s, 1e-9);
        assert_eq!(cycles.len(), 1);
        assert_eq!(cycles[0].agents, vec![2, 3, 4]);
        let res = cycles[0].residual;
        assert!((res[3] - PI / 4.0).abs() < 1e-12, "{res}");
        for m in [0, 1, 2, 4, 5] {
            assert!(res[m].abs() < 1e-12);
        }
        assert!(!r.is_ok());
        let e: Vec<_> = r.errors().collect();
        assert_eq!(e.len(), 1, "{r}");
        assert_eq!(e[0].field, "edges[3] (3-4)");
        assert!(e[0].message.contains("cycle 2-3-4"), "{}", e[0].message);
        assert!(e[0].message.contains("roll residual 0.785398 rad (pi/4)"));
        assert!(e[0].message.contains("2->3->4->2"));
    }

    #[test]
    fn consistent_has_no_cycles_and_one_component() {
        let (s, _) = load(BASE, "t").unwrap();
        assert!(inconsistent_cycles(&s, 1e-9).is_empty());
        assert_eq!(components(&s), vec![vec![1, 2, 3, 4]]);
    }

    #[test]
    fn cycle_direction_and_reversed_edges() {
        // Writing 4-3 instead of 3-4 (with the sign flipped) is the same formation.
        let text = with(
            r#"{i: 3, j: 4, p_des: [1, 1, 0], q_des: ["5pi/24", 0, 0]}"#,
            r#"{i: 4, j: 3, p_des: [-1, -1, 0], q_des: ["-5pi/24", 0, 0]}"#,
        );
        assert!(report(&text).findings.is_empty());
        // A position inconsistency shows up in z, named by component.
        let text = with("p_des: [1, 1, 0]", "p_des: [1, 1, 0.5]");
        let (s, r) = load(&text, "t").unwrap();
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].agents, vec![2, 3, 4]);
        // Sum along 2->3->4->2 = p23 + p34 + p42.
        assert!((c[0].residual[2] - 0.5).abs() < 1e-12);
        assert!(has(
            &r,
            Severity::Error,
            "edges[3] (3-4)",
            "z residual 0.5 m"
        ));
    }

    #[test]
    fn duplicate_edge_is_a_two_cycle_for_the_public_helper() {
        let text =
            format!("{BASE}  - {{i: 2, j: 1, p_des: [1, 1, 2], q_des: [\"pi/4\", 0, \"pi/2\"]}}\n");
        let (s, r) = load(&text, "t").unwrap();
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].agents, vec![1, 2]);
        assert!((c[0].residual[5].abs() - PI / 4.0).abs() < 1e-12);
        // validate reports the duplicate, not a second cycle.
        assert!(has(
            &r,
            Severity::Error,
            "edges[4] (2-1)",
            "duplicates edges[0] (1-2)"
        ));
        assert_eq!(r.errors().count(), 1, "{r}");
    }

    #[test]
    fn duplicate_edge_from_the_root() {
        // The closing edge starts at the lowest common ancestor (the root).
        let text = format!("{BASE}  - {{i: 1, j: 2, p_des: [-1, -1, -2.5]}}\n");
        let (s, _) = load(&text, "t").unwrap();
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].agents, vec![1, 2]);
        assert!((c[0].residual[2] + 0.5).abs() < 1e-12, "{}", c[0].residual);
        // A longer cycle, closed by the last edge: 1-2-3 plus 1-3.
        let text = format!("{BASE}  - {{i: 1, j: 3, p_des: [-3, -4, -2], q_des: [0, 0, 0]}}\n");
        let (s, r) = load(&text, "t").unwrap();
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1, "{c:?}");
        assert_eq!(c[0].agents, vec![1, 3, 2]);
        // Along 1->3->2->1: x13 + x32 + x21 = 0 + pi/12 + pi/4 = pi/3 in roll, pi/4 in yaw.
        assert!(
            has(
                &r,
                Severity::Error,
                "edges[4] (1-3)",
                "cycle 1-3-2: roll residual 1.047198 rad (pi/3), yaw residual 0.785398 rad (pi/4)"
            ),
            "{r}"
        );
        // (The extra edge 1-3 is also too long for d = 5 m; those are its other two errors.)
        assert_eq!(r.errors().count(), 3, "{r}");
    }

    #[test]
    fn components_of_a_split_graph() {
        let text = with(
            "  - {i: 2, j: 3, p_des: [-2, -3, 0], q_des: [\"-pi/12\", 0, 0]}\n  - {i: 2, j: 4, p_des: [-1, -2, 0], q_des: [\"pi/8\", 0, 0]}\n",
            "",
        );
        let (s, r) = load(&text, "t").unwrap();
        assert_eq!(components(&s), vec![vec![1, 2], vec![3, 4]]);
        assert!(r.is_ok(), "{r}");
        assert!(has(
            &r,
            Severity::Warning,
            "edges",
            "2 components {1, 2}, {3, 4}"
        ));
    }

    #[test]
    fn goal_collision_between_non_neighbours() {
        // p3 = p1 in the goal shape.
        let text = with("p_des: [-2, -3, 0]", "p_des: [1, 1, 2]");
        let text = text.replacen("p_des: [1, 1, 0]", "p_des: [-2, -3, -2]", 1);
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "edges",
                "puts agents 1 and 3 (no edge between them) 0 m apart"
            ),
            "{r}"
        );
    }

    #[test]
    fn formation_too_wide_for_workspace() {
        let text = with("sensing_radius: 5.0", "sensing_radius: 11.0")
            .replacen("p_des: [-1, -1, -2]", "p_des: [-10.5, 0, 0]", 1)
            .replacen("p_des: [-2, -3, 0]", "p_des: [-10.5, 0, 0]", 1)
            .replacen("p_des: [1, 1, 0]", "p_des: [9.5, -2, 0]", 1);
        let r = report(&text);
        assert!(
            has(&r, Severity::Error, "edges", "cannot fit in the workspace"),
            "{r}"
        );
        assert_eq!(r.errors().count(), 1, "{r}");
    }

    #[test]
    fn pitch_spread() {
        // theta_2 = -3pi/5, theta_3 = theta_4 = -6pi/5 relative to agent 1: spread 6pi/5.
        let text = with(r#"["-pi/4", 0, "-pi/4"]"#, r#"["-pi/4", "3pi/5", "-pi/4"]"#)
            .replacen(r#"["-pi/12", 0, 0]"#, r#"["-pi/12", "3pi/5", 0]"#, 1)
            .replacen(r#"["pi/8", 0, 0]"#, r#"["pi/8", "3pi/5", 0]"#, 1);
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "edges",
                "theta_1 - theta_3 = 3.769911 rad (6pi/5)"
            ),
            "{r}"
        );
        assert_eq!(r.errors().count(), 1, "{r}");
    }

    #[test]
    fn placement_search() {
        let (s, _) = load(BASE, "t").unwrap();
        let small = vec![
            (Vector3::zeros(), 0.25),
            (Vector3::new(1.0, 0.0, 0.0), 0.25),
        ];
        let t = find_placement(&small, &s).expect("fits");
        for (p, r) in &small {
            let q = p + t;
            assert!(q.norm() + r < s.workspace_radius);
            for o in &s.obstacles {
                assert!((q - o.center).norm() > r + o.radius);
            }
        }
        // A shape wider than the workspace has no placement.
        let wide = vec![
            (Vector3::zeros(), 0.25),
            (Vector3::new(19.8, 0.0, 0.0), 0.25),
        ];
        assert!(find_placement(&wide, &s).is_none());
    }

    #[test]
    fn non_finite_values_skip_geometry() {
        let text = with("position: [-3.0, 0.0, 5.0]", "position: [-3.0, .nan, 5.0]");
        let r = report(&text);
        assert_eq!(r.findings.len(), 1, "{r}");
        assert_eq!(
            r.to_string(),
            "error: agents[0].position: y component is NaN, not a finite number \
             (value [-3, NaN, 5]); give finite values"
        );
    }

    #[test]
    fn report_display_one_line_each() {
        let r = Report {
            findings: vec![
                Finding::error("a", "first"),
                Finding::warning("b", "second"),
            ],
        };
        assert_eq!(r.to_string(), "error: a: first\nwarning: b: second");
        assert!(!r.is_ok());
        assert_eq!(r.warnings().count(), 1);
    }

    #[test]
    fn duplicate_ids_map_to_file_indices() {
        let text = with(
            "  - {id: 4, position: [-4.0, 3.0, 6.0]}\n",
            "  - {id: 4, position: [-4.0, 3.0, 6.0]}\n  - {id: 2, position: [4.0, 4.0, 4.0]}\n",
        );
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "agents[4].id",
                "id 2 is already used by agents[1]"
            ),
            "{r}"
        );
    }

    #[test]
    fn obstacle_barrier_breakpoint() {
        let text = with(
            "{id: 4, position: [-4.0, 3.0, 6.0]}",
            "{id: 4, position: [-4.0, 3.0, 6.0], sensing_radius: 0.9}",
        );
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "agents[3].sensing_radius",
                "d_4 = 0.9 m must be > r_4 + r_o = 1 m for obstacles[0]"
            ),
            "{r}"
        );
    }

    #[test]
    fn timing_and_signs() {
        let text = format!(
            "{BASE}simulation: {{t_final: 30.005, control_period: 0.01, physics_step: 0.02, gravity: -1}}\n\
             controller: {{kappa: 0}}\n"
        );
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "simulation.physics_step",
                "must be <= control_period"
            ),
            "{r}"
        );
        assert!(
            has(
                &r,
                Severity::Warning,
                "simulation.t_final",
                "not a multiple"
            ),
            "{r}"
        );
        assert!(
            has(&r, Severity::Error, "simulation.gravity", "must be >= 0"),
            "{r}"
        );
        assert!(
            has(
                &r,
                Severity::Error,
                "controller.kappa",
                "kappa = 0 (dimensionless) must be > 0"
            ),
            "{r}"
        );
    }
}
