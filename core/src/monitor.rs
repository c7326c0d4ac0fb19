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

use crate::grid::Grid;
use crate::scenario::Scenario;
use crate::state::AgentState;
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
    /// What attains it: "agents 1-2", "agent 3 / obstacle 0", "agent 2", "edge 2-4".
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
    for (ai, st) in s.agents.iter().zip(states) {
        let pi = st.position();
        for (z, o) in s.obstacles.iter().enumerate() {
            let gap = (pi - o.center).norm() - (ai.radius + o.radius);
            m.obstacle_collision
                .offer(gap, || format!("agent {} / obstacle {z}", ai.id));
        }
        let gap = s.workspace_radius - (pi.norm() + ai.radius);
        m.workspace_boundary
            .offer(gap, || format!("agent {}", ai.id));
        let theta = st.x[4];
        m.singularity
            .offer(FRAC_PI_2 - theta.abs(), || format!("agent {}", ai.id));
    }
    for e in &s.edges {
        let (Some(i), Some(j)) = (s.index_of(e.i), s.index_of(e.j)) else {
            continue;
        };
        let d = s.agents[i].sensing_radius.min(s.agents[j].sensing_radius);
        let gap = d - (states[i].position() - states[j].position()).norm();
        m.connectivity
            .offer(gap, || format!("edge {}-{}", e.i, e.j));
    }
    m
}

/// Teams larger than this use the spatial grid for the inter-agent margin.
pub const GRID_MIN_AGENTS: usize = 200;

/// The smallest inter-agent gap `||p_i - p_j|| - (r_i + r_j)`, exact. Large teams look only at
/// pairs in neighbouring grid cells first: every other pair is farther apart than a cell, so
/// if the best gap found is below `cell - 2 r_max` it is the global minimum; otherwise (a sparse
/// team) all pairs are checked.
fn agent_collision(s: &Scenario, states: &[AgentState], out: &mut Margin) {
    let n = s.agents.len();
    let all_pairs = |out: &mut Margin| {
        for i in 0..n {
            let (ai, pi) = (&s.agents[i], states[i].position());
            for (aj, sj) in s.agents.iter().zip(states).skip(i + 1) {
                let gap = (pi - sj.position()).norm() - (ai.radius + aj.radius);
                out.offer(gap, || format!("agents {}-{}", ai.id, aj.id));
            }
        }
    };
    if n <= GRID_MIN_AGENTS || states.iter().any(|st| !st.is_finite()) {
        return all_pairs(out);
    }
    let r_max = s.agents.iter().map(|a| a.radius).fold(0.0, f64::max);
    let cell = s
        .agents
        .iter()
        .map(|a| a.sensing_radius)
        .fold(4.0 * r_max, f64::max);
    let positions: Vec<_> = states.iter().map(|st| st.position()).collect();
    let grid = Grid::new(cell, &positions);
    let mut best = Margin::none();
    for i in 0..n {
        let ai = &s.agents[i];
        for j in grid.around(&positions[i]).filter(|&j| j > i) {
            let aj = &s.agents[j];
            let gap = (positions[i] - positions[j]).norm() - (ai.radius + aj.radius);
            best.offer(gap, || format!("agents {}-{}", ai.id, aj.id));
        }
    }
    if best.value <= cell - 2.0 * r_max {
        out.offer(best.value, || best.at.clone());
    } else {
        all_pairs(out);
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
        now
    }

    /// Whether `spec` held over the whole run so far.
    pub fn held(&self, spec: Spec) -> bool {
        !self.violations.iter().any(|v| v.spec == spec)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::potential::Barriers;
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
            barriers: Barriers::default(),
            edge_index: Default::default(),
            t_final: 1.0,
            control_period: 0.1,
            physics_step: 0.1,
            tolerance: 1e-3,
            gravity: 0.0,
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
}
