//! Checks of the bodies where they start: Assumption 1 (sensing covers any two bodies),
//! Assumption 2 (room between obstacles and to the boundary), d_i > r_i + r_o, r_i < r_w, the
//! initial conditions of Problem 1 (no collision, inside the workspace, |theta_i(0)| < pi/2)
//! and each edge's range at t = 0 and desired distance and pitch.

use super::format::{angle, num, obstacle};
use super::validator::Validator;
use crate::scenario::{AgentId, Scenario};
use nalgebra::Vector3;
use std::collections::HashMap;
use std::f64::consts::PI;

impl Validator<'_> {
    /// Assumption 1, Assumption 2, d_i > r_i + r_o, r_i < r_w.
    pub(super) fn check_assumptions(&mut self) {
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
                            "d_{} = {} m must be > r_{} + r_o = {} m for {}, else its obstacle \
                             barrier never activates (breakpoint d_i^2 - (r_i + r_o)^2 = {} m^2 \
                             is not positive)",
                            a.id,
                            num(a.sensing_radius),
                            a.id,
                            num(need),
                            obstacle(z),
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
                            "{} and {} are {} m apart (centres); Assumption 2 needs \
                             > 2 max r_i + r_o{} + r_o{} = {} m so that agents can pass between \
                             them",
                            obstacle(z),
                            obstacle(w),
                            num(sep),
                            z + 1,
                            w + 1,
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
    pub(super) fn check_initial_conditions(&mut self) {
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
                            "agent {i} collides with {} at t = 0: ||p_{i}(0) - p_o|| = {} m, \
                             must be > r_{i} + r_o = {} m (Problem 1)",
                            obstacle(z),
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

    /// Per edge: inside sensing range at t = 0, desired distance in (r_i + r_j, min(d_i, d_j)),
    /// |theta_ij,des| < pi.
    pub(super) fn check_edges(&mut self, graph: &[usize]) {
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
}

/// Index in `s.agents` of the first agent with each id.
fn first_agent_of(s: &Scenario) -> HashMap<AgentId, usize> {
    let mut m = HashMap::new();
    for (k, a) in s.agents.iter().enumerate() {
        m.entry(a.id).or_insert(k);
    }
    m
}

#[cfg(test)]
mod tests {
    use crate::validate::testing::*;
    use crate::validate::Severity;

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
                "d_4 = 0.9 m must be > r_4 + r_o = 1 m for obstacle 1 (obstacles[0])"
            ),
            "{r}"
        );
    }
}
