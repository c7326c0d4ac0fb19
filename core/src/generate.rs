//! Random feasible scenarios (deterministic from a seed).
//!
//! * [`lattice`]: the benchmark's teams. Agents sit on a jittered cubic lattice; the formation
//!   is a jittered copy of the lattice, and the formation graph joins lattice neighbours.
//! * [`random`]: the campaign's scenarios (`formation generate`), written to find what breaks a
//!   controller, not to be easy for one: random or structured placements (a ball, a grid, a
//!   ring), a target shape that is another placement or the initial one mirrored through its
//!   centre (every edge must swap sides), tree, cycle or rigid formation graphs, position and
//!   orientation offsets, heterogeneous bodies (radius, sensing radius, mass, inertia, gain),
//!   obstacles among the agents, a workspace that is not much larger than the team.
//!
//! In both, every edge starts inside sensing range with its desired distance inside
//! (r_i + r_j, min(d_i, d_j)), and the displacements are consistent around every cycle because
//! they all come from one target configuration. [`random`] keeps only what `formation check`
//! accepts.
//!
//! Why one file of this size: the two generators (lattice, random) share the target-configuration
//! and edge-placement helpers that keep their scenarios consistent around every cycle.

use crate::scenario::{AgentParams, Barriers, Edge, Obstacle, Scenario};
use crate::validate;
use nalgebra::{Vector3, Vector6};
use std::f64::consts::PI;
use std::fmt;

/// SplitMix64: a small, good, dependency-free generator.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform integer in [lo, hi] (inclusive).
    pub fn range(&mut self, lo: usize, hi: usize) -> usize {
        if hi <= lo {
            return lo;
        }
        lo + (self.next_u64() % (hi - lo + 1) as u64) as usize
    }

    /// One of `items`, uniformly (`items` not empty).
    pub fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.range(0, items.len() - 1)]
    }

    /// A uniform point in the ball of radius `r`.
    pub fn in_ball(&mut self, r: f64) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
            );
            if v.norm_squared() <= 1.0 {
                return v * r;
            }
        }
    }
}

/// Lattice spacing [m] of the generated scenarios.
pub const SPACING: f64 = 2.0;

/// A random feasible scenario of `n` agents (radius 0.25 m, sensing radius 3 m, mass 10 kg).
pub fn lattice(n: usize, seed: u64) -> Scenario {
    let mut rng = Rng::new(seed);
    let side = (n as f64).cbrt().ceil() as usize;
    let cell = |k: usize| {
        Vector3::new(
            (k % side) as f64,
            ((k / side) % side) as f64,
            (k / (side * side)) as f64,
        )
    };
    let centre = Vector3::repeat((side as f64 - 1.0) / 2.0);
    let jitter = |rng: &mut Rng, a: f64| {
        Vector3::new(rng.uniform(-a, a), rng.uniform(-a, a), rng.uniform(-a, a))
    };
    let mut agents = Vec::with_capacity(n);
    let mut target = Vec::with_capacity(n);
    for k in 0..n {
        let base = (cell(k) - centre) * SPACING;
        agents.push(AgentParams {
            id: k as u32 + 1,
            radius: 0.25,
            sensing_radius: 3.0,
            mass: 10.0,
            inertia: Vector3::new(1.0, 1.2, 1.4),
            k: 30.0,
            p0: base + jitter(&mut rng, 0.3),
            q0: jitter(&mut rng, 0.2),
            max_force: None,
            max_torque: None,
        });
        let p = base * 0.9 + jitter(&mut rng, 0.2);
        let q = jitter(&mut rng, 0.3);
        target.push(Vector6::new(p.x, p.y, p.z, q.x, q.y, q.z));
    }
    let mut edges = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let d = cell(i) - cell(j);
            // lattice neighbours along one axis
            if (d.abs().sum() - 1.0).abs() < 1e-9 {
                edges.push(Edge {
                    i: i as u32 + 1,
                    j: j as u32 + 1,
                    x_des: target[i] - target[j],
                });
            }
        }
    }
    let extent = side as f64 * SPACING;
    Scenario {
        name: format!("lattice{n}_seed{seed}"),
        description: None,
        workspace_radius: extent + 5.0,
        obstacles: Vec::new(),
        agents,
        edges,
        kappa: 1.0,
        law: Default::default(),
        safety: Default::default(),
        barriers: Barriers::default(),
        edge_index: Default::default(),
        t_final: 10.0,
        control_period: 0.01,
        physics_step: 0.001,
        tolerance: 1e-3,
        gravity: 9.81,
    }
}

/// Standard gravity [m/s^2]: the unit of [`bound_actuators`].
pub const G0: f64 = 9.80665;

/// Actuator bounds of `g` standard gravities on every agent: `max_force = g G0 m`, and
/// `max_torque = g G0 I_max / r`, the torque that gives the body's surface (radius r) the same
/// acceleration about its largest principal axis.
pub fn bound_actuators(s: &mut Scenario, g: f64) {
    for a in &mut s.agents {
        a.max_force = Some(g * G0 * a.mass);
        a.max_torque = Some(g * G0 * a.inertia.max() / a.radius);
    }
}

/// Shape of a generated formation graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GraphShape {
    /// A random spanning tree (N - 1 edges, no cycle).
    Tree,
    /// A spanning tree plus about N / 3 more edges (cycles).
    Cycle,
    /// Every admissible pair (dense; at least 3N - 6 edges where the placement allows).
    Rigid,
}

impl GraphShape {
    pub const ALL: [GraphShape; 3] = [GraphShape::Tree, GraphShape::Cycle, GraphShape::Rigid];

    pub fn as_str(self) -> &'static str {
        match self {
            GraphShape::Tree => "tree",
            GraphShape::Cycle => "cycle",
            GraphShape::Rigid => "rigid",
        }
    }

    /// Parses `tree`, `cycle`, `rigid`.
    pub fn parse(text: &str) -> Result<GraphShape, String> {
        GraphShape::ALL
            .into_iter()
            .find(|g| g.as_str() == text)
            .ok_or_else(|| format!("unknown graph shape {text:?}: tree, cycle or rigid"))
    }
}

/// How generated agents are placed (initially, and in the target shape).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Placement {
    /// Uniform in a ball, with a minimum gap.
    Random,
    /// A jittered square (N <= 9) or cubic grid.
    Grid,
    /// A jittered ring.
    Ring,
    /// Target only: the initial placement mirrored through its centre, so that every edge must
    /// swap sides (the agents cross), slightly perturbed (an exact swap is a saddle).
    Swap,
}

impl Placement {
    pub const ALL: [Placement; 4] = [
        Placement::Random,
        Placement::Grid,
        Placement::Ring,
        Placement::Swap,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Placement::Random => "random",
            Placement::Grid => "grid",
            Placement::Ring => "ring",
            Placement::Swap => "swap",
        }
    }

    /// Parses `random`, `grid`, `ring`, `swap`.
    pub fn parse(text: &str) -> Result<Placement, String> {
        Placement::ALL
            .into_iter()
            .find(|p| p.as_str() == text)
            .ok_or_else(|| format!("unknown placement {text:?}: random, grid, ring or swap"))
    }
}

/// What [`random`] may generate; each seed draws its own values from these ranges.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// Number of agents, inclusive range (at least 2).
    pub agents: (usize, usize),
    /// Number of obstacles, inclusive range.
    pub obstacles: (usize, usize),
    /// Graph shapes to draw from.
    pub graphs: Vec<GraphShape>,
    /// Target placements to draw from (the initial placement is random, grid or ring).
    pub placements: Vec<Placement>,
    /// Probability that the bodies differ from each other (else one body for all).
    pub heterogeneous: f64,
    pub kappa: f64,
    pub t_final: f64,
    pub control_period: f64,
}

impl Default for Spec {
    fn default() -> Self {
        Spec {
            agents: (3, 16),
            obstacles: (0, 4),
            graphs: GraphShape::ALL.to_vec(),
            placements: Placement::ALL.to_vec(),
            heterogeneous: 0.5,
            kappa: crate::scenario::DEFAULT_KAPPA,
            t_final: 30.0,
            control_period: 0.01,
        }
    }
}

/// Why [`random`] produced no scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GenerateError {
    #[error("bad generator settings: {0}")]
    Spec(String),
    #[error(
        "seed {seed}: no scenario that passes `formation check` in {attempts} attempts; the last \
         one failed with:\n{last}"
    )]
    Exhausted {
        seed: u64,
        attempts: usize,
        last: String,
    },
}

/// Attempts per seed before [`random`] gives up.
const ATTEMPTS: usize = 400;

/// A random scenario drawn from `spec` that passes `formation check` (deterministic from
/// `seed`). The seed decides everything: N, obstacles, graph shape, placement, bodies; its name
/// says what it drew (`gen<seed>_n8_z2_cycle_ring`).
pub fn random(spec: &Spec, seed: u64) -> Result<Scenario, GenerateError> {
    check_spec(spec)?;
    let mut rng = Rng::new(seed ^ 0x5ca1_ab1e_0000_0000);
    let mut last = String::from("(no attempt)");
    for _ in 0..ATTEMPTS {
        match attempt(spec, seed, &mut rng) {
            Ok(s) => {
                let report = validate::validate(&s.to_file(), &s);
                if report.is_ok() {
                    return Ok(s);
                }
                last = report.to_string();
            }
            Err(why) => last = why,
        }
    }
    Err(GenerateError::Exhausted {
        seed,
        attempts: ATTEMPTS,
        last,
    })
}

fn check_spec(spec: &Spec) -> Result<(), GenerateError> {
    let bad = |m: String| Err(GenerateError::Spec(m));
    if spec.agents.0 < 2 || spec.agents.0 > spec.agents.1 {
        return bad(format!(
            "agents {}-{}: need at least 2, low <= high",
            spec.agents.0, spec.agents.1
        ));
    }
    if spec.agents.1 > 1000 {
        return bad(format!("agents up to {}: at most 1000", spec.agents.1));
    }
    if spec.obstacles.0 > spec.obstacles.1 || spec.obstacles.1 > 32 {
        return bad(format!(
            "obstacles {}-{}: low <= high <= 32",
            spec.obstacles.0, spec.obstacles.1
        ));
    }
    if spec.graphs.is_empty() || spec.placements.is_empty() {
        return bad("at least one graph shape and one placement".into());
    }
    if !(0.0..=1.0).contains(&spec.heterogeneous) {
        return bad(format!(
            "heterogeneous = {}: a probability in [0, 1]",
            spec.heterogeneous
        ));
    }
    for (name, v) in [
        ("kappa", spec.kappa),
        ("t_final", spec.t_final),
        ("control_period", spec.control_period),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return bad(format!("{name} = {v}: must be a positive number"));
        }
    }
    Ok(())
}

/// The per-scenario draws, so that the name can say what was drawn.
struct Draw {
    n: usize,
    obstacles: usize,
    graph: GraphShape,
    initial: Placement,
    target: Placement,
    heterogeneous: bool,
}

impl fmt::Display for Draw {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "n{}_z{}_{}_{}_to_{}{}",
            self.n,
            self.obstacles,
            self.graph.as_str(),
            self.initial.as_str(),
            self.target.as_str(),
            if self.heterogeneous { "_het" } else { "" }
        )
    }
}

/// One try: a scenario that may still fail validation (then the caller tries again).
fn attempt(spec: &Spec, seed: u64, rng: &mut Rng) -> Result<Scenario, String> {
    let draw = Draw {
        n: rng.range(spec.agents.0, spec.agents.1),
        obstacles: rng.range(spec.obstacles.0, spec.obstacles.1),
        graph: rng.pick(&spec.graphs),
        initial: rng.pick(&[Placement::Random, Placement::Grid, Placement::Ring]),
        target: rng.pick(&spec.placements),
        heterogeneous: rng.uniform(0.0, 1.0) < spec.heterogeneous,
    };
    let mut agents = bodies(&draw, rng);
    let spacing = 0.45
        * agents
            .iter()
            .map(|a| a.sensing_radius)
            .fold(f64::INFINITY, f64::min);
    let p0 = place(draw.initial, &agents, spacing, rng)?;
    let centre = p0.iter().sum::<Vector3<f64>>() / p0.len() as f64;
    for (a, p) in agents.iter_mut().zip(&p0) {
        a.p0 = p - centre;
        a.q0 = Vector3::new(
            rng.uniform(-0.4, 0.4),
            rng.uniform(-0.3, 0.3),
            rng.uniform(-PI, PI),
        );
    }
    let target = match draw.target {
        Placement::Swap => {
            let jitter = 0.05 * spacing;
            agents
                .iter()
                .map(|a| -a.p0 + rng.in_ball(jitter))
                .collect::<Vec<_>>()
        }
        other => place(other, &agents, spacing, rng)?,
    };
    let target: Vec<Vector6<f64>> = target
        .iter()
        .map(|p| {
            Vector6::new(
                p.x,
                p.y,
                p.z,
                rng.uniform(-0.5, 0.5),
                rng.uniform(-0.35, 0.35),
                rng.uniform(-PI, PI),
            )
        })
        .collect();
    let edges = graph(draw.graph, &agents, &target, rng)?;
    let reach = agents
        .iter()
        .map(|a| a.p0.norm() + a.radius)
        .fold(0.0, f64::max);
    let shape = target
        .iter()
        .map(|x| x.fixed_rows::<3>(0).norm())
        .fold(0.0, f64::max);
    let r_max = agents.iter().map(|a| a.radius).fold(0.0, f64::max);
    let workspace_radius = reach.max(shape + 2.0 * r_max) + rng.uniform(1.5, 4.0);
    let obstacles = obstacles(draw.obstacles, &agents, workspace_radius, rng)?;
    Ok(Scenario {
        name: format!("gen{seed}_{draw}"),
        description: Some(format!(
            "formation generate --seed {seed}: {} agents ({} bodies), {} obstacles, {} graph, \
             {} start, {} target",
            draw.n,
            if draw.heterogeneous {
                "heterogeneous"
            } else {
                "identical"
            },
            draw.obstacles,
            draw.graph.as_str(),
            draw.initial.as_str(),
            draw.target.as_str()
        )),
        workspace_radius,
        obstacles,
        agents,
        edges,
        kappa: spec.kappa,
        law: Default::default(),
        safety: Default::default(),
        barriers: Barriers::default(),
        edge_index: Default::default(),
        t_final: spec.t_final,
        control_period: spec.control_period,
        physics_step: spec.control_period / 10.0,
        tolerance: 1e-3,
        gravity: 9.81,
    })
}

/// The bodies: one for all, or each its own.
fn bodies(draw: &Draw, rng: &mut Rng) -> Vec<AgentParams> {
    let body = |rng: &mut Rng| {
        let radius = rng.uniform(0.15, 0.45);
        let mass = rng.uniform(5.0, 40.0);
        // Principal moments m * (0.02 .. 0.15) m^2 each, made to obey the triangle inequality.
        let mut i = [
            mass * rng.uniform(0.02, 0.15),
            mass * rng.uniform(0.02, 0.15),
            mass * rng.uniform(0.02, 0.15),
        ];
        i.sort_by(f64::total_cmp);
        // A hair inside the triangle inequality, so that no rounding of a scaled copy breaks it.
        i[2] = i[2].min(0.98 * (i[0] + i[1]));
        AgentParams {
            id: 0,
            radius,
            sensing_radius: rng.uniform(3.0, 6.0),
            mass,
            inertia: Vector3::new(i[0], i[1], i[2]),
            // k / m from 1 to 5 1/s: lightly to well damped.
            k: mass * rng.uniform(1.0, 5.0),
            p0: Vector3::zeros(),
            q0: Vector3::zeros(),
            max_force: None,
            max_torque: None,
        }
    };
    let shared = body(rng);
    (0..draw.n)
        .map(|k| {
            let mut a = if draw.heterogeneous {
                body(rng)
            } else {
                shared.clone()
            };
            a.id = k as u32 + 1;
            a
        })
        .collect()
}

/// Positions for `agents` in the given placement, neighbours about `spacing` apart, with a gap
/// of at least `0.3 spacing` between bodies.
fn place(
    how: Placement,
    agents: &[AgentParams],
    spacing: f64,
    rng: &mut Rng,
) -> Result<Vec<Vector3<f64>>, String> {
    let n = agents.len();
    let gap = 0.3 * spacing;
    let clear = |pts: &[Vector3<f64>], k: usize, p: &Vector3<f64>| {
        pts.iter()
            .enumerate()
            .all(|(j, q)| (p - q).norm() > agents[j].radius + agents[k].radius + gap)
    };
    let mut pts: Vec<Vector3<f64>> = Vec::with_capacity(n);
    match how {
        Placement::Random | Placement::Swap => {
            let radius = 0.75 * spacing * (n as f64).cbrt();
            for k in 0..n {
                let mut placed = false;
                for _ in 0..500 {
                    let p = rng.in_ball(radius);
                    if clear(&pts, k, &p) {
                        pts.push(p);
                        placed = true;
                        break;
                    }
                }
                if !placed {
                    return Err(format!("no room for agent {} in a random ball", k + 1));
                }
            }
        }
        Placement::Grid => {
            let dims = if n <= 9 { 2 } else { 3 };
            let side = (n as f64).powf(1.0 / dims as f64).ceil() as usize;
            let cell = |k: usize| {
                let z = if dims == 3 { k / (side * side) } else { 0 };
                Vector3::new((k % side) as f64, ((k / side) % side) as f64, z as f64)
            };
            for k in 0..n {
                let p = cell(k) * spacing + rng.in_ball(0.1 * spacing);
                pts.push(p);
            }
        }
        Placement::Ring => {
            let radius = (n as f64 * spacing / (2.0 * PI)).max(0.6 * spacing);
            let tilt = rng.uniform(-0.4, 0.4);
            for k in 0..n {
                let a = 2.0 * PI * k as f64 / n as f64;
                let p = Vector3::new(
                    radius * a.cos(),
                    radius * a.sin() * tilt.cos(),
                    radius * a.sin() * tilt.sin(),
                );
                pts.push(p + rng.in_ball(0.08 * spacing));
            }
        }
    }
    for k in 0..n {
        if !clear(&pts[..k], k, &pts[k]) {
            return Err(format!(
                "agents {} and another overlap in the {} placement",
                k + 1,
                how.as_str()
            ));
        }
    }
    Ok(pts)
}

/// The formation graph: every pair that starts within 0.85 min(d_i, d_j) and whose desired
/// distance lies in (r_i + r_j + 0.2 m, 0.85 min(d_i, d_j)) is admissible; the shape picks from
/// those. Fails when the admissible pairs do not connect every agent.
fn graph(
    shape: GraphShape,
    agents: &[AgentParams],
    target: &[Vector6<f64>],
    rng: &mut Rng,
) -> Result<Vec<Edge>, String> {
    let n = agents.len();
    let mut admissible = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let reach = 0.85 * agents[i].sensing_radius.min(agents[j].sensing_radius);
            let start = (agents[i].p0 - agents[j].p0).norm();
            let goal = (target[i] - target[j]).fixed_rows::<3>(0).norm();
            if start < reach && goal < reach && goal > agents[i].radius + agents[j].radius + 0.2 {
                admissible.push((i, j));
            }
        }
    }
    // Random order, then Kruskal: a random spanning tree of the admissible pairs.
    for k in (1..admissible.len()).rev() {
        let m = rng.range(0, k);
        admissible.swap(k, m);
    }
    let mut up: Vec<usize> = (0..n).collect();
    fn root(up: &mut [usize], mut x: usize) -> usize {
        while up[x] != x {
            up[x] = up[up[x]];
            x = up[x];
        }
        x
    }
    let (mut tree, mut rest) = (Vec::new(), Vec::new());
    for &(i, j) in &admissible {
        let (a, b) = (root(&mut up, i), root(&mut up, j));
        if a != b {
            up[a] = b;
            tree.push((i, j));
        } else {
            rest.push((i, j));
        }
    }
    if tree.len() + 1 != n {
        return Err(format!(
            "the admissible pairs do not connect all {n} agents ({} of {} tree edges)",
            tree.len(),
            n - 1
        ));
    }
    let chosen = match shape {
        GraphShape::Tree => tree,
        GraphShape::Cycle => {
            let extra = (n / 3).max(1).min(rest.len());
            if extra == 0 {
                return Err("no pair left to close a cycle".into());
            }
            tree.extend(rest.into_iter().take(extra));
            tree
        }
        GraphShape::Rigid => {
            tree.extend(rest);
            tree
        }
    };
    let mut edges: Vec<Edge> = chosen
        .into_iter()
        .map(|(i, j)| Edge {
            i: agents[i].id,
            j: agents[j].id,
            x_des: target[i] - target[j],
        })
        .collect();
    edges.sort_by_key(|e| (e.i, e.j));
    Ok(edges)
}

/// Obstacles among the agents: centres near the team, clear of every body at t = 0, apart from
/// each other and from the boundary as Assumption 2 asks.
fn obstacles(
    count: usize,
    agents: &[AgentParams],
    workspace_radius: f64,
    rng: &mut Rng,
) -> Result<Vec<Obstacle>, String> {
    let r_max = agents.iter().map(|a| a.radius).fold(0.0, f64::max);
    let team = agents.iter().map(|a| a.p0.norm()).fold(0.0, f64::max);
    let mut out: Vec<Obstacle> = Vec::with_capacity(count);
    for z in 0..count {
        let mut placed = false;
        for _ in 0..500 {
            let radius = rng.uniform(0.3, 1.0);
            let center = rng.in_ball(team + 1.0);
            let clear_of_agents = agents
                .iter()
                .all(|a| (a.p0 - center).norm() > a.radius + radius + 0.15);
            let clear_of_obstacles = out
                .iter()
                .all(|o| (o.center - center).norm() > 2.0 * r_max + radius + o.radius + 0.05);
            let inside = center.norm() + radius + 2.0 * r_max + 0.05 < workspace_radius;
            if clear_of_agents && clear_of_obstacles && inside {
                out.push(Obstacle { center, radius });
                placed = true;
                break;
            }
        }
        if !placed {
            return Err(format!("no room for obstacle {}", z + 1));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_sized() {
        let a = lattice(27, 7);
        assert_eq!(a, lattice(27, 7));
        assert_ne!(a, lattice(27, 8));
        assert_eq!(a.agents.len(), 27);
        assert_eq!(a.edges.len(), 54); // 3 x 3 x 3 grid: 3 * 3 * 3 * 2
    }

    /// Generated scenarios pass validation, and survive a YAML round trip unchanged.
    #[test]
    fn generated_scenarios_are_valid() {
        for (n, seed) in [(2, 1), (8, 2), (16, 3), (64, 4), (100, 5)] {
            let s = lattice(n, seed);
            let report = crate::validate::validate(&s.to_file(), &s);
            assert!(report.is_ok(), "lattice({n}, {seed}):\n{report}");
            let back = crate::ScenarioFile::from_yaml(&s.to_yaml(), "gen")
                .and_then(|f| f.resolve("gen"))
                .unwrap();
            assert_eq!(back, s);
        }
    }

    /// Random scenarios: every seed gives one that passes validation, the same one each time,
    /// and a YAML round trip keeps it; the draws vary.
    #[test]
    fn random_scenarios_are_valid_deterministic_and_varied() {
        let spec = Spec::default();
        let mut names = std::collections::HashSet::new();
        let mut sizes = std::collections::HashSet::new();
        for seed in 0..40 {
            let s = random(&spec, seed).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s, random(&spec, seed).unwrap());
            let report = crate::validate::validate(&s.to_file(), &s);
            assert!(report.is_ok(), "seed {seed}:\n{report}");
            let back = crate::ScenarioFile::from_yaml(&s.to_yaml(), "gen")
                .and_then(|f| f.resolve("gen"))
                .unwrap();
            assert_eq!(back, s, "seed {seed}");
            assert!((3..=16).contains(&s.agents.len()));
            assert!(s.obstacles.len() <= 4);
            names.insert(s.name.split('_').nth(3).unwrap_or("").to_string());
            sizes.insert(s.agents.len());
        }
        assert!(sizes.len() > 5, "{sizes:?}");
        assert!(names.len() >= 2, "{names:?}");
    }

    #[test]
    fn bad_specs_are_refused() {
        let spec = Spec {
            agents: (1, 3),
            ..Spec::default()
        };
        assert!(matches!(random(&spec, 1), Err(GenerateError::Spec(_))));
        let spec = Spec {
            heterogeneous: 2.0,
            ..Spec::default()
        };
        assert!(matches!(random(&spec, 1), Err(GenerateError::Spec(_))));
    }

    /// A generated team holds every safety spec over its horizon (it is what the benchmark runs).
    #[test]
    fn generated_scenario_is_safe() {
        let w = crate::sim::run(&lattice(8, 11), |_| {});
        let m = w.monitor();
        assert!(m.violations.is_empty(), "{:?}", m.violations);
    }
}
