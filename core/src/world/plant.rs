//! The plant: every rigid body's state, stepped over one control period with the wrenches held
//! (zero-order hold) and clipped to the bodies' actuator bounds, as actuators saturate.

use super::for_each_chunk;
use crate::dynamics::rk4_step;
use crate::scenario::Scenario;
use crate::state::AgentState;
use nalgebra::{Vector3, Vector6};

/// The bodies at the current tick.
#[derive(Debug, Clone)]
pub struct Plant {
    pub(super) states: Vec<AgentState>,
    pub(super) tick: u64,
    /// Per agent: ticks at which its wrench was above its bounds and clipped.
    pub(super) clipped: Vec<u64>,
    /// Scratch of [`Plant::step`]: every body's states along the period (agent-major).
    path: Vec<AgentState>,
}

impl Plant {
    /// Every body at rest at its initial pose, tick 0.
    pub fn new(s: &Scenario) -> Plant {
        Plant {
            states: s
                .agents
                .iter()
                .map(|a| AgentState::at_rest(a.p0, a.q0))
                .collect(),
            tick: 0,
            clipped: vec![0; s.agents.len()],
            path: Vec::new(),
        }
    }

    /// The wrenches as the actuators deliver them: a force or torque above the body's bound is
    /// clipped to it (in norm, direction kept) and counted. A wrench within the bounds (what the
    /// controllers command) is passed through unchanged, bit for bit.
    pub fn deliver(&mut self, s: &Scenario, u: &[Vector6<f64>]) -> Vec<Vector6<f64>> {
        let clip = |v: Vector3<f64>, bound: Option<f64>| match bound {
            Some(b) if v.norm() > b => (v * (b / v.norm()), true),
            _ => (v, false),
        };
        s.agents
            .iter()
            .zip(u)
            .zip(&mut self.clipped)
            .map(|((a, ui), clipped)| {
                if a.max_force.is_none() && a.max_torque.is_none() {
                    return *ui;
                }
                let (f, cf) = clip(ui.fixed_rows::<3>(0).into_owned(), a.max_force);
                let (t, ct) = clip(ui.fixed_rows::<3>(3).into_owned(), a.max_torque);
                if !(cf || ct) {
                    return *ui;
                }
                *clipped += 1;
                Vector6::new(f[0], f[1], f[2], t[0], t[1], t[2])
            })
            .collect()
    }

    /// Integrates every body over one control period with `u` (delivered) held, RK4 at the
    /// physics step; `each_substep(k, path, m)` sees the substeps' states (agent-major, `m` per
    /// agent) before the plant advances to tick k + 1.
    pub fn step(
        &mut self,
        s: &Scenario,
        u: &[Vector6<f64>],
        each_substep: impl FnOnce(&[AgentState], &[AgentState], usize),
    ) {
        let n = s.agents.len();
        let m = s.substeps() as usize;
        let h = s.control_period / m as f64;
        // The bodies do not interact: each is integrated over the whole period on its own,
        // keeping every substep's state; the caller then checks the substeps in order.
        self.path.clear();
        if let Some(&first) = self.states.first() {
            self.path.resize(n * m, first);
        }
        let states = &self.states;
        for_each_chunk(&mut self.path, m, |i, out| {
            let mut st = states[i];
            for slot in out {
                st = rk4_step(&s.agents[i], s.gravity, &st, &u[i], h);
                *slot = st;
            }
        });
        each_substep(&self.states, &self.path, m);
        for (i, state) in self.states.iter_mut().enumerate() {
            *state = self.path[i * m + m - 1];
        }
        self.tick += 1;
    }
}
