//! The spec monitor: the six specifications of Problem 1, checked on the true states at every
//! physics step. A violation names the agents (or obstacle), the time and the margin.
//!
//! Margins (positive = held), as in DESIGN.md section 4:
//! * agent collision `min ||p_i - p_j|| - (r_i + r_j)`;
//! * obstacle collision `min ||p_i - p_o|| - (r_i + r_o)`;
//! * workspace boundary `min r_w - (||p_i|| + r_i)`;
//! * connectivity `min over edges min(d_i, d_j) - ||p_i - p_j||`;
//! * singularity `pi/2 - max |theta_i|`;
//! * formation: `max over edges ||x_i - x_j - x_ij,des||` at the final time, below the tolerance.
//!
//! Over 600 lines with its tests (under 600 without): the six specs are checked in one pass over
//! the states of a step, so they stay in one file.

use crate::grid::{CellGrid, Grid, GRID_MIN_AGENTS};
use crate::scenario::Scenario;
use crate::state::AgentState;
use nalgebra::Vector3;
use std::f64::consts::FRAC_PI_2;
use std::fmt;

/// The five specifications that must hold at every instant (formation is judged at the end).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Spec {
    AgentCollision,
    ObstacleCollision,
    WorkspaceBoundary,
    Connectivity,
    Singularity,
}

impl Spec {
    pub const ALL: [Spec; 5] = [
        Spec::AgentCollision,
        Spec::ObstacleCollision,
        Spec::WorkspaceBoundary,
        Spec::Connectivity,
        Spec::Singularity,
    ];

    /// The key used in `summary.json`.
    pub fn key(self) -> &'static str {
        match self {
            Spec::AgentCollision => "agent_collision",
            Spec::ObstacleCollision => "obstacle_collision",
            Spec::WorkspaceBoundary => "workspace_boundary",
            Spec::Connectivity => "connectivity",
            Spec::Singularity => "singularity",
        }
    }
}

/// One margin and where it is smallest.
#[derive(Debug, Clone, PartialEq)]
pub struct Margin {
    pub value: f64,
    /// What attains it: "agents 1-2", "agent 3 / obstacle 1", "agent 2", "edge 2-4". Obstacles
    /// are numbered from 1 in file order, as agents and the paper's O_1..O_Z count.
    pub at: String,
}

impl Margin {
    fn none() -> Self {
        Margin {
            value: f64::INFINITY,
            at: String::from("-"),
        }
    }

    fn offer(&mut self, value: f64, at: impl FnOnce() -> String) {
        // NaN margins (a body whose state blew up) count as violations.
        if value < self.value || value.is_nan() && !self.value.is_nan() {
            self.value = value;
            self.at = at();
        }
    }
}

/// The instantaneous margins of every spec at one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Margins {
    pub agent_collision: Margin,
    pub obstacle_collision: Margin,
    pub workspace_boundary: Margin,
    pub connectivity: Margin,
    /// `pi/2 - max |theta_i|`.
    pub singularity: Margin,
}

impl Margins {
    pub fn get(&self, spec: Spec) -> &Margin {
        match spec {
            Spec::AgentCollision => &self.agent_collision,
            Spec::ObstacleCollision => &self.obstacle_collision,
            Spec::WorkspaceBoundary => &self.workspace_boundary,
            Spec::Connectivity => &self.connectivity,
            Spec::Singularity => &self.singularity,
        }
    }

    fn get_mut(&mut self, spec: Spec) -> &mut Margin {
        match spec {
            Spec::AgentCollision => &mut self.agent_collision,
            Spec::ObstacleCollision => &mut self.obstacle_collision,
            Spec::WorkspaceBoundary => &mut self.workspace_boundary,
            Spec::Connectivity => &mut self.connectivity,
            Spec::Singularity => &mut self.singularity,
        }
    }

    /// The smallest of the five margins, with its spec.
    pub fn smallest(&self) -> (Spec, &Margin) {
        Spec::ALL
            .iter()
            .map(|&k| (k, self.get(k)))
            .fold(None, |best: Option<(Spec, &Margin)>, (k, m)| match best {
                Some((_, b)) if b.value <= m.value => best,
                _ => Some((k, m)),
            })
            .expect("five specs")
    }
}

/// Computes every margin at one configuration. O(N^2 + N Z + E).
pub fn margins(s: &Scenario, states: &[AgentState]) -> Margins {
    let mut m = Margins {
        agent_collision: Margin::none(),
        obstacle_collision: Margin::none(),
        workspace_boundary: Margin::none(),
        connectivity: Margin::none(),
        singularity: Margin::none(),
    };
    agent_collision(s, states, &mut m.agent_collision);
    obstacle_collision(s, states, &mut m.obstacle_collision);
    workspace_boundary(s, states, &mut m.workspace_boundary);
    singularity(s, states, &mut m.singularity);
    connectivity(s, states, &mut m.connectivity);
    m
}

// One function per spec. Each offers its candidates in a canonical order (agents ascending,
// then obstacles ascending; pairs (i, j) lexicographic; edges in file order) and keeps the
// first smallest, so that the place named is the same however the minimum is searched for.

fn obstacle_gap(s: &Scenario, i: usize, z: usize, st: &AgentState) -> f64 {
    let o = &s.obstacles[z];
    (st.position() - o.center).norm() - (s.agents[i].radius + o.radius)
}

/// Obstacle `z` (an index into `s.obstacles`) is named `obstacle z + 1`.
fn obstacle_at(s: &Scenario, i: usize, z: usize) -> String {
    format!("agent {} / obstacle {}", s.agents[i].id, z + 1)
}

fn obstacle_collision(s: &Scenario, states: &[AgentState], out: &mut Margin) {
    for (i, st) in states.iter().enumerate() {
        for z in 0..s.obstacles.len() {
            out.offer(obstacle_gap(s, i, z, st), || obstacle_at(s, i, z));
        }
    }
}

fn boundary_gap(s: &Scenario, i: usize, st: &AgentState) -> f64 {
    s.workspace_radius - (st.position().norm() + s.agents[i].radius)
}

fn agent_at(s: &Scenario, i: usize) -> String {
    format!("agent {}", s.agents[i].id)
}

fn workspace_boundary(s: &Scenario, states: &[AgentState], out: &mut Margin) {
    for (i, st) in states.iter().enumerate() {
        out.offer(boundary_gap(s, i, st), || agent_at(s, i));
    }
}

fn singularity_gap(st: &AgentState) -> f64 {
    FRAC_PI_2 - st.x[4].abs()
}

fn singularity(s: &Scenario, states: &[AgentState], out: &mut Margin) {
    for (i, st) in states.iter().enumerate() {
        out.offer(singularity_gap(st), || agent_at(s, i));
    }
}

/// The formation edges whose agents both exist: (edge number, i, j) in file order.
fn edge_pairs(s: &Scenario) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
    s.edges.iter().enumerate().filter_map(|(k, e)| {
        let (Some(i), Some(j)) = (s.index_of(e.i), s.index_of(e.j)) else {
            return None;
        };
        Some((k, i, j))
    })
}

fn edge_gap(s: &Scenario, i: usize, j: usize, pi: &AgentState, pj: &AgentState) -> f64 {
    let d = s.agents[i].sensing_radius.min(s.agents[j].sensing_radius);
    d - (pi.position() - pj.position()).norm()
}

fn edge_at(s: &Scenario, k: usize) -> String {
    format!("edge {}-{}", s.edges[k].i, s.edges[k].j)
}

fn connectivity(s: &Scenario, states: &[AgentState], out: &mut Margin) {
    for (k, i, j) in edge_pairs(s) {
        out.offer(edge_gap(s, i, j, &states[i], &states[j]), || edge_at(s, k));
    }
}

fn pair_gap(s: &Scenario, i: usize, j: usize, pi: &Vector3<f64>, pj: &Vector3<f64>) -> f64 {
    (pi - pj).norm() - (s.agents[i].radius + s.agents[j].radius)
}

fn pair_at(s: &Scenario, i: usize, j: usize) -> String {
    format!("agents {}-{}", s.agents[i].id, s.agents[j].id)
}

/// The side of the grid cells of the inter-agent search: the largest sensing radius, and at
/// least four body radii.
fn pair_cell(s: &Scenario) -> (f64, f64) {
    let r_max = s.agents.iter().map(|a| a.radius).fold(0.0, f64::max);
    let cell = s
        .agents
        .iter()
        .map(|a| a.sensing_radius)
        .fold(4.0 * r_max, f64::max);
    (cell, r_max)
}

/// The smallest inter-agent gap `||p_i - p_j|| - (r_i + r_j)`, exact, and the first pair
/// (lexicographic) attaining it. Large teams look only at pairs in neighbouring grid cells
/// first: every other pair is farther apart than a cell, so if the best gap found is below
/// `cell - 2 r_max` it is the global minimum; otherwise (a sparse team) all pairs are checked.
fn agent_collision(s: &Scenario, states: &[AgentState], out: &mut Margin) {
    let n = s.agents.len();
    let all_pairs = |out: &mut Margin| {
        for i in 0..n {
            let pi = states[i].position();
            for (j, sj) in states.iter().enumerate().skip(i + 1) {
                out.offer(pair_gap(s, i, j, &pi, &sj.position()), || pair_at(s, i, j));
            }
        }
    };
    if n <= GRID_MIN_AGENTS || states.iter().any(|st| !st.is_finite()) {
        return all_pairs(out);
    }
    let (cell, r_max) = pair_cell(s);
    let positions: Vec<_> = states.iter().map(|st| st.position()).collect();
    let grid = Grid::new(cell, &positions);
    // (gap, i, j): ties go to the lexicographically first pair, as in `all_pairs`.
    let mut best = (f64::INFINITY, usize::MAX, usize::MAX);
    for i in 0..n {
        for j in grid.around(&positions[i]).filter(|&j| j > i) {
            let gap = pair_gap(s, i, j, &positions[i], &positions[j]);
            if gap < best.0 || gap == best.0 && (i, j) < (best.1, best.2) {
                best = (gap, i, j);
            }
        }
    }
    if best.0 <= cell - 2.0 * r_max {
        out.offer(best.0, || pair_at(s, best.1, best.2));
    } else {
        all_pairs(out);
    }
}

/// The exact margins of every physics substep of one control period, at a fraction of the
/// cost of [`margins`] per substep. The states along the period are known before they are
/// checked (the monitor only watches), so the largest displacement of any body over the period
/// is known exactly: `D` in position and `T` in pitch. A candidate (a pair of agents, an agent
/// and an obstacle, an edge, ...) whose margin at the start of the period exceeds the smallest
/// one by more than twice what it can move (`2 D` for a pair, `D` for a single body, `T` for
/// pitch) cannot be the smallest at any substep, so each substep looks only at the few others,
/// in the canonical order of [`margins`]. Each substep's result is verified against the bound
/// (with a rounding allowance) and, should the check ever fail, that spec is recomputed in
/// full: the margins, the places named and so the first violations are those of [`margins`].
#[derive(Debug, Clone, Default)]
pub struct PeriodChecker {
    grid: CellGrid,
    positions: Vec<Vector3<f64>>,
    pairs: Vec<(u32, u32)>,
    near: Vec<(f64, u32, u32)>,
    obstacles: Vec<(u32, u32)>,
    boundary: Vec<u32>,
    pitch: Vec<u32>,
    edges: Vec<(u32, u32, u32)>,
}

/// Keeps the items whose start value `v` is below `min + 2 motion` (`items` holds every
/// item with its value, in canonical order); returns the limit a substep's best must stay below.
fn prune<T: Copy>(items: &mut Vec<(f64, T)>, motion: f64) -> f64 {
    let min = items.iter().map(|it| it.0).fold(f64::INFINITY, f64::min);
    let keep = min + 2.0 * motion;
    items.retain(|it| it.0 < keep);
    min + motion
}

impl PeriodChecker {
    /// `start`: the states at the start of the period (n of them); `path`: agent-major, the
    /// states of agent i after each of the `substeps` physics steps at
    /// `path[i * substeps..(i + 1) * substeps]`. Calls `each(sub, margins)` for sub = 0, 1, ...
    pub fn check(
        &mut self,
        s: &Scenario,
        start: &[AgentState],
        path: &[AgentState],
        substeps: usize,
        mut each: impl FnMut(usize, Margins),
    ) {
        let n = start.len();
        assert_eq!(path.len(), n * substeps, "one state per agent and substep");
        let at = |i: usize, sub: usize| &path[i * substeps + sub];
        // Largest displacement over the period, in position and pitch; every number finite.
        let (mut d_max, mut t_max, mut scale) = (0.0f64, 0.0f64, 0.0f64);
        let mut finite = n == s.agents.len();
        for (i, st0) in start.iter().enumerate() {
            let (p0, th0) = (st0.position(), st0.x[4]);
            scale = scale.max(p0.amax()).max(th0.abs());
            for sub in 0..substeps {
                let st = at(i, sub);
                let d = (st.position() - p0).norm();
                let t = (st.x[4] - th0).abs();
                finite &= d.is_finite() && t.is_finite();
                d_max = d_max.max(d);
                t_max = t_max.max(t);
            }
        }
        if !finite || n == 0 {
            for sub in 0..substeps {
                let states: Vec<AgentState> = (0..n).map(|i| *at(i, sub)).collect();
                each(sub, margins(s, &states));
            }
            return;
        }
        // Rounding allowance: far above the few ulps by which the computed margins can break
        // the triangle inequality, far below any motion that matters.
        let r_max = s.agents.iter().map(|a| a.radius).fold(0.0, f64::max);
        let d_big = s
            .agents
            .iter()
            .map(|a| a.sensing_radius)
            .fold(0.0, f64::max);
        let slack =
            1e-9 * (1.0 + 4.0 * (scale + d_max + t_max) + s.workspace_radius + d_big + r_max);
        let (one, two, turn) = (d_max + slack, 2.0 * d_max + slack, t_max + slack);

        let pair_limit = self.pair_candidates(s, start, two);
        let mut items: Vec<(f64, (u32, u32))> = Vec::new();
        for (i, st) in start.iter().enumerate() {
            for z in 0..s.obstacles.len() {
                items.push((obstacle_gap(s, i, z, st), (i as u32, z as u32)));
            }
        }
        let obstacle_limit = prune(&mut items, one);
        self.obstacles.clear();
        self.obstacles.extend(items.iter().map(|it| it.1));
        let mut items: Vec<(f64, u32)> = start
            .iter()
            .enumerate()
            .map(|(i, st)| (boundary_gap(s, i, st), i as u32))
            .collect();
        let boundary_limit = prune(&mut items, one);
        self.boundary.clear();
        self.boundary.extend(items.iter().map(|it| it.1));
        let mut items: Vec<(f64, u32)> = start
            .iter()
            .enumerate()
            .map(|(i, st)| (singularity_gap(st), i as u32))
            .collect();
        let pitch_limit = prune(&mut items, turn);
        self.pitch.clear();
        self.pitch.extend(items.iter().map(|it| it.1));
        let mut items: Vec<(f64, (u32, u32, u32))> = edge_pairs(s)
            .map(|(k, i, j)| {
                let v = edge_gap(s, i, j, &start[i], &start[j]);
                (v, (k as u32, i as u32, j as u32))
            })
            .collect();
        let edge_limit = prune(&mut items, two);
        self.edges.clear();
        self.edges.extend(items.iter().map(|it| it.1));

        // Each spec over its few candidates; in full if the bound does not prove it exact.
        let exact = |m: &Margin, limit: f64| m.value < limit;
        for sub in 0..substeps {
            let mut m = Margins {
                agent_collision: Margin::none(),
                obstacle_collision: Margin::none(),
                workspace_boundary: Margin::none(),
                connectivity: Margin::none(),
                singularity: Margin::none(),
            };
            // The whole configuration, for a spec the bound does not settle (rare).
            let whole = || (0..n).map(|i| *at(i, sub)).collect::<Vec<_>>();
            for &(i, j) in &self.pairs {
                let (i, j) = (i as usize, j as usize);
                let gap = pair_gap(s, i, j, &at(i, sub).position(), &at(j, sub).position());
                m.agent_collision.offer(gap, || pair_at(s, i, j));
            }
            if pair_limit.is_some_and(|l| !exact(&m.agent_collision, l)) {
                m.agent_collision = Margin::none();
                agent_collision(s, &whole(), &mut m.agent_collision);
            }
            for &(i, z) in &self.obstacles {
                let (i, z) = (i as usize, z as usize);
                let gap = obstacle_gap(s, i, z, at(i, sub));
                m.obstacle_collision.offer(gap, || obstacle_at(s, i, z));
            }
            if !self.obstacles.is_empty() && !exact(&m.obstacle_collision, obstacle_limit) {
                m.obstacle_collision = Margin::none();
                obstacle_collision(s, &whole(), &mut m.obstacle_collision);
            }
            for &i in &self.boundary {
                let i = i as usize;
                m.workspace_boundary
                    .offer(boundary_gap(s, i, at(i, sub)), || agent_at(s, i));
            }
            if !exact(&m.workspace_boundary, boundary_limit) {
                m.workspace_boundary = Margin::none();
                workspace_boundary(s, &whole(), &mut m.workspace_boundary);
            }
            for &i in &self.pitch {
                let i = i as usize;
                m.singularity
                    .offer(singularity_gap(at(i, sub)), || agent_at(s, i));
            }
            if !exact(&m.singularity, pitch_limit) {
                m.singularity = Margin::none();
                singularity(s, &whole(), &mut m.singularity);
            }
            for &(k, i, j) in &self.edges {
                let (k, i, j) = (k as usize, i as usize, j as usize);
                let gap = edge_gap(s, i, j, at(i, sub), at(j, sub));
                m.connectivity.offer(gap, || edge_at(s, k));
            }
            if !self.edges.is_empty() && !exact(&m.connectivity, edge_limit) {
                m.connectivity = Margin::none();
                connectivity(s, &whole(), &mut m.connectivity);
            }
            each(sub, m);
        }
    }

    /// Fills `self.pairs` (lexicographic) with the agent pairs whose gap at the start is below
    /// the smallest plus `2 motion`, every other pair being at least that far; returns the limit
    /// of [`prune`], or `None` when there are no pairs.
    fn pair_candidates(&mut self, s: &Scenario, start: &[AgentState], motion: f64) -> Option<f64> {
        let n = start.len();
        self.pairs.clear();
        if n < 2 {
            return None;
        }
        self.positions.clear();
        self.positions.extend(start.iter().map(|st| st.position()));
        let pos = &self.positions;
        // (gap, i, j) of every pair below the running minimum + 2 motion.
        let near = &mut self.near;
        near.clear();
        let mut min = f64::INFINITY;
        let offer = |near: &mut Vec<(f64, u32, u32)>, min: &mut f64, i: usize, j: usize| {
            let gap = pair_gap(s, i, j, &pos[i], &pos[j]);
            if gap < *min + 2.0 * motion {
                *min = min.min(gap);
                near.push((gap, i as u32, j as u32));
            }
        };
        let (cell, r_max) = pair_cell(s);
        // Cells of half that side, two cells each way: pairs not visited are farther apart
        // than `cell`.
        let mut covered = false;
        if n > GRID_MIN_AGENTS && self.grid.rebuild(0.5 * cell * (1.0 + 1e-9), pos) {
            for i in 0..n {
                self.grid.for_each_within(i, 2, |j| {
                    if j > i {
                        offer(near, &mut min, i, j);
                    }
                });
            }
            covered = min + 2.0 * motion <= cell - 2.0 * r_max;
        }
        if !covered {
            near.clear();
            min = f64::INFINITY;
            for i in 0..n {
                for j in i + 1..n {
                    offer(near, &mut min, i, j);
                }
            }
        }
        let keep = min + 2.0 * motion;
        near.retain(|it| it.0 < keep);
        self.pairs.extend(near.iter().map(|it| (it.1, it.2)));
        self.pairs.sort_unstable();
        Some(min + motion)
    }
}

/// The first moment a spec failed.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub spec: Spec,
    pub t: f64,
    pub margin: f64,
    pub at: String,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} VIOLATED at t = {:.4} s: {} (margin {:.6})",
            self.spec.key(),
            self.t,
            self.at,
            self.margin
        )
    }
}

/// Watches the run: the smallest margin of each spec over time, where and when it occurred,
/// and the first violation of each spec.
#[derive(Debug, Clone)]
pub struct SpecMonitor {
    /// Smallest margin seen so far, per spec.
    pub worst: Margins,
    /// Time of the smallest margin, per spec (same order as [`Spec::ALL`]).
    pub worst_t: [f64; 5],
    /// First violation of each spec, in the order they happened.
    pub violations: Vec<Violation>,
    /// Number of physics steps checked.
    pub checks: u64,
}

impl Default for SpecMonitor {
    fn default() -> Self {
        SpecMonitor {
            worst: Margins {
                agent_collision: Margin::none(),
                obstacle_collision: Margin::none(),
                workspace_boundary: Margin::none(),
                connectivity: Margin::none(),
                singularity: Margin::none(),
            },
            worst_t: [0.0; 5],
            violations: Vec::new(),
            checks: 0,
        }
    }
}

impl SpecMonitor {
    /// Checks the configuration at time `t`; returns the instantaneous margins.
    pub fn observe(&mut self, s: &Scenario, t: f64, states: &[AgentState]) -> Margins {
        let now = margins(s, states);
        self.record(t, &now);
        now
    }

    /// Books the margins `now` of the configuration at time `t` (as [`SpecMonitor::observe`]
    /// does after computing them).
    pub fn record(&mut self, t: f64, now: &Margins) {
        self.checks += 1;
        for (k, spec) in Spec::ALL.into_iter().enumerate() {
            let m = now.get(spec);
            let held = m.value > 0.0;
            if !held && !self.violations.iter().any(|v| v.spec == spec) {
                self.violations.push(Violation {
                    spec,
                    t,
                    margin: m.value,
                    at: m.at.clone(),
                });
            }
            let worst = self.worst.get_mut(spec);
            if m.value < worst.value || m.value.is_nan() && !worst.value.is_nan() {
                *worst = m.clone();
                self.worst_t[k] = t;
            }
        }
    }

    /// Whether `spec` held over the whole run so far.
    pub fn held(&self, spec: Spec) -> bool {
        !self.violations.iter().any(|v| v.spec == spec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Barriers;
    use crate::scenario::{AgentParams, Edge, Obstacle};
    use nalgebra::{Vector3, Vector6};

    fn two_agents() -> Scenario {
        let a = |id| AgentParams {
            id,
            radius: 0.5,
            sensing_radius: 3.0,
            mass: 1.0,
            inertia: Vector3::repeat(1.0),
            k: 1.0,
            p0: Vector3::zeros(),
            q0: Vector3::zeros(),
            max_force: None,
            max_torque: None,
        };
        Scenario {
            name: "m".into(),
            description: None,
            workspace_radius: 5.0,
            obstacles: vec![Obstacle {
                center: Vector3::new(0.0, 3.0, 0.0),
                radius: 1.0,
            }],
            agents: vec![a(1), a(2)],
            edges: vec![Edge {
                i: 1,
                j: 2,
                x_des: Vector6::zeros(),
            }],
            kappa: 1.0,
            law: Default::default(),
            safety: Default::default(),
            barriers: Barriers::default(),
            edge_index: Default::default(),
            t_final: 1.0,
            control_period: 0.1,
            physics_step: 0.1,
            tolerance: 1e-3,
            gravity: 0.0,
        }
    }

    /// The period checker gives, at every substep, exactly what `margins` gives: small and
    /// large teams, slow and violent motion (which defeats the bounds), obstacles, a NaN body.
    #[test]
    fn period_checker_equals_margins() {
        use crate::generate::{lattice, Rng};
        let mut rng = Rng::new(9);
        let mut checker = PeriodChecker::default();
        for (n, speed, nan) in [
            (16, 0.3, false),
            (250, 0.3, false),
            (250, 40.0, false),
            (20, 0.3, true),
        ] {
            let mut s = lattice(n, 3);
            s.obstacles.push(Obstacle {
                center: Vector3::new(0.5, -0.5, 1.0),
                radius: 0.3,
            });
            let start: Vec<AgentState> = s
                .agents
                .iter()
                .map(|a| AgentState::at_rest(a.p0, a.q0))
                .collect();
            let substeps = 10;
            let mut path = Vec::new();
            for st in &start {
                let v = Vector6::from_fn(|_, _| speed * rng.uniform(-1.0, 1.0));
                for k in 1..=substeps {
                    let mut x = st.x + v * (k as f64 * 1e-3);
                    if nan && k > 4 && path.len() < 3 * substeps {
                        x[0] = f64::NAN;
                    }
                    path.push(AgentState { x, v });
                }
            }
            let mut seen = 0;
            checker.check(&s, &start, &path, substeps, |sub, m| {
                let states: Vec<AgentState> = (0..n).map(|i| path[i * substeps + sub]).collect();
                let full = margins(&s, &states);
                assert_eq!(format!("{m:?}"), format!("{full:?}"), "n {n} sub {sub}");
                seen += 1;
            });
            assert_eq!(seen, substeps);
        }
    }

    #[test]
    fn margins_and_first_violation() {
        let s = two_agents();
        let at = |x: f64, th: f64| {
            AgentState::at_rest(Vector3::new(x, 0.0, 0.0), Vector3::new(0.0, th, 0.0))
        };
        let mut mon = SpecMonitor::default();
        let m = mon.observe(&s, 0.0, &[at(-1.0, 0.0), at(1.0, 0.2)]);
        assert!((m.agent_collision.value - 1.0).abs() < 1e-12);
        assert_eq!(m.agent_collision.at, "agents 1-2");
        assert!((m.connectivity.value - 1.0).abs() < 1e-12);
        assert!((m.workspace_boundary.value - 3.5).abs() < 1e-12);
        assert!((m.obstacle_collision.value - (10f64.sqrt() - 1.5)).abs() < 1e-12);
        assert!((m.singularity.value - (FRAC_PI_2 - 0.2)).abs() < 1e-12);
        assert!(mon.violations.is_empty());
        // collide at t = 0.5 and again later: only the first is reported
        mon.observe(&s, 0.5, &[at(-0.4, 0.0), at(0.4, 0.0)]);
        mon.observe(&s, 0.6, &[at(-0.3, 0.0), at(0.3, 0.0)]);
        assert_eq!(mon.violations.len(), 1);
        let v = &mon.violations[0];
        assert_eq!(
            (v.spec, v.t, v.at.as_str()),
            (Spec::AgentCollision, 0.5, "agents 1-2")
        );
        assert!((v.margin + 0.2).abs() < 1e-12);
        assert!((mon.worst.agent_collision.value + 0.4).abs() < 1e-12);
        assert!(!mon.held(Spec::AgentCollision) && mon.held(Spec::Connectivity));
        // NaN states are violations, never silently held
        mon.observe(&s, 0.7, &[at(f64::NAN, 0.0), at(0.3, 0.0)]);
        assert!(!mon.held(Spec::WorkspaceBoundary));
    }

    /// Obstacles are named from 1, as agents and the paper's O_1..O_Z count: the first
    /// obstacle in the file is "obstacle 1", in the margin and in the violation.
    #[test]
    fn obstacle_contacts_count_obstacles_from_1() {
        let mut s = two_agents();
        s.obstacles.push(Obstacle {
            center: Vector3::new(0.0, -3.0, 0.0),
            radius: 1.0,
        });
        let at = |x: f64, y: f64| AgentState::at_rest(Vector3::new(x, y, 0.0), Vector3::zeros());
        let mut mon = SpecMonitor::default();
        // Agent 2 touches the first obstacle (centre [0, 3, 0]), agent 1 is clear of both.
        let m = mon.observe(&s, 0.0, &[at(-1.5, 0.0), at(0.0, 1.6)]);
        assert_eq!(m.obstacle_collision.at, "agent 2 / obstacle 1");
        assert_eq!(mon.violations.len(), 1);
        assert_eq!(mon.violations[0].at, "agent 2 / obstacle 1");
        // Agent 1 closest to the second obstacle (centre [0, -3, 0]).
        let m = mon.observe(&s, 0.1, &[at(0.0, -1.6), at(1.5, 0.0)]);
        assert_eq!(m.obstacle_collision.at, "agent 1 / obstacle 2");
    }
}
