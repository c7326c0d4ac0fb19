//! The in-process simulator: the same tick structure as the distributed system, with no
//! middleware. Per tick k: the world's states -> every agent's gradient terms -> every agent's
//! u_i (terms summed in ascending source id, then its safety layer) -> one control period of
//! physics.

use crate::control::{self, Gradient, GradientTerm};
use crate::controller::Controller;
use crate::grid::{Candidates, CellGrid, GRID_MIN_AGENTS};
use crate::potential::{self, Evaluation, Sensed};
use crate::safety::{Limits, Neighbour, Outcome};
use crate::safety_log::{Record, SafetyLog};
use crate::scenario::Scenario;
use crate::state::AgentState;
use crate::world::{for_each_chunk, Potentials, World};
use nalgebra::{Vector3, Vector6};
use std::collections::VecDeque;

/// Every agent's wrench for one tick, and the gamma and beta each evaluated on the way (for
/// [`World::step_with`], which then records them instead of evaluating them again).
#[derive(Debug, Clone, PartialEq)]
pub struct Controls {
    /// One wrench per agent, ascending id.
    pub u: Vec<Vector6<f64>>,
    /// One entry per agent (`None`: potential undefined); empty when not evaluated.
    pub potentials: Potentials,
}

/// The agents' side of an in-process run: what each agent process keeps from tick to tick
/// (its safety layer's planning constants, the terms it received late, the layer's records).
/// [`Agents::controls`] computes every agent's wrench for the world's current tick exactly as
/// the agent processes do.
#[derive(Debug, Clone)]
pub struct Agents {
    controllers: Vec<Controller>,
    /// Every agent's safety-layer planning constants (what a neighbour's layer needs of it).
    limits: Vec<Limits>,
    /// Ticks of delay on the terms the agents exchange (0: the distributed lockstep protocol).
    term_delay: usize,
    /// The sums of the other agents' terms addressed to each agent, for the last `term_delay`
    /// ticks (oldest first).
    delayed: VecDeque<Vec<Vector6<f64>>>,
    log: SafetyLog,
}

impl Agents {
    /// The agents of scenario `s`, with the distributed system's timing (no delay).
    pub fn new(s: &Scenario) -> Agents {
        let controllers: Vec<Controller> = s.agents.iter().map(|a| Controller::new(s, a)).collect();
        Agents {
            limits: controllers.iter().map(|c| *c.limits()).collect(),
            controllers,
            term_delay: 0,
            delayed: VecDeque::new(),
            log: SafetyLog::default(),
        }
    }

    /// The same, with the other agents' gradient terms arriving `ticks` control periods late
    /// (each agent's own term stays current); before any arrive, none are used.
    pub fn with_term_delay(mut self, ticks: usize) -> Agents {
        self.term_delay = ticks;
        self
    }

    /// Every agent's safety-layer planning constants (ascending id).
    pub fn limits(&self) -> &[Limits] {
        &self.limits
    }

    /// What the safety layer did so far.
    pub fn log(&self) -> &SafetyLog {
        &self.log
    }

    /// The log, sorted ([`SafetyLog::finish`]).
    pub fn into_log(mut self) -> SafetyLog {
        self.log.finish();
        self.log
    }

    /// Computes every agent's wrench for the world's current tick, exactly as the agent
    /// processes do: each agent sees every state the world publishes and applies its own sensing
    /// model; an agent whose potential is undefined publishes no terms and commands the
    /// fail-safe (law `paper`) or brakes (law `safe`); then each agent's safety layer filters its
    /// wrench from its own state and the states of the agents it senses.
    ///
    /// The numbers are those of [`Agents::controls_reference`] (the literal message-passing
    /// form): the same sensed sets, the same potentials, the terms addressed to each agent
    /// summed in ascending source id. Only the bookkeeping differs: the sensed sets come from a
    /// dense cell grid, and each term is added to its target's running sum instead of being
    /// queued. The gamma and beta of every agent come along, for [`World::step_with`].
    pub fn controls(&mut self, w: &World) -> Controls {
        let s = w.scenario();
        if self.limits.len() != s.agents.len() {
            // Agents of another scenario: start over with this one's.
            let delay = self.term_delay;
            *self = Agents::new(s).with_term_delay(delay);
        }
        // Ids strictly increasing (always, for a validated scenario): index = rank of the id, and
        // the sensing model's sort and dedup by id are the identity on ascending indices.
        if !s.agents.windows(2).all(|p| p[0].id < p[1].id) {
            let reference = self.controls_reference(w);
            return Controls {
                u: reference.into_iter().map(|o| o.u).collect(),
                potentials: Vec::new(),
            };
        }
        let outcomes = sensed_potentials(s, w.states());
        let n = s.agents.len();
        let mut sum = vec![Vector6::zeros(); n];
        let mut own = vec![Vector6::zeros(); n];
        let mut evals: Potentials = Vec::with_capacity(n);
        let mut others_age = 0.0;
        if self.term_delay == 0 {
            for (j, o) in outcomes.iter().enumerate() {
                evals.push(o.evaluation.as_ref().map(|ev| (ev.gamma, ev.beta)));
                o.for_each_term(j, |target, g| {
                    if target == j {
                        own[j] = *g;
                    }
                    sum[target] += g;
                });
            }
        } else {
            let mut others = vec![Vector6::zeros(); n];
            for (j, o) in outcomes.iter().enumerate() {
                evals.push(o.evaluation.as_ref().map(|ev| (ev.gamma, ev.beta)));
                o.for_each_term(j, |target, g| {
                    if target == j {
                        own[j] = *g;
                        sum[j] += g;
                    } else {
                        others[target] += g;
                    }
                });
            }
            if self.delayed.len() == self.term_delay {
                if let Some(late) = self.delayed.pop_front() {
                    for (total, late) in sum.iter_mut().zip(late) {
                        *total += late;
                    }
                    others_age = self.term_delay as f64;
                }
            }
            self.delayed.push_back(others);
        }
        let u = (0..n)
            .map(|i| {
                let grad = evals[i].map(|_| Gradient {
                    total: sum[i],
                    own: own[i],
                    others_age,
                });
                let outcome = self.command(w, i, &outcomes[i].seen, grad.as_ref());
                if let Some(r) = Record::of(w.tick(), s.agents[i].id, &outcome) {
                    self.log.push(r);
                }
                outcome.u
            })
            .collect();
        Controls {
            u,
            potentials: evals,
        }
    }

    /// Agent `i`'s wrench from its summed gradient (`None`: its potential is undefined) and the
    /// agents it senses (`seen`, indices), by its [`Controller`].
    fn command(&mut self, w: &World, i: usize, seen: &[usize], grad: Option<&Gradient>) -> Outcome {
        let s = w.scenario();
        let neighbours: Vec<Neighbour<'_>> = seen
            .iter()
            .map(|&k| Neighbour {
                params: &s.agents[k],
                limits: self.limits[k],
                state: w.states()[k],
            })
            .collect();
        self.controllers[i].command(s, &s.agents[i], &w.states()[i], grad, &neighbours)
    }

    /// [`Agents::controls`] written as the distributed system runs it: per agent its
    /// observations, its gradient terms, a queue of terms per target, the sum of each queue
    /// ([`control::total_gradient`]), then each agent's controller (no term delay, nothing
    /// logged).
    pub fn controls_reference(&mut self, w: &World) -> Vec<Outcome> {
        let s = w.scenario();
        let near = Candidates::new(s, w.observations());
        let obs = near.all();
        let n = s.agents.len();
        let mut inbox: Vec<Vec<GradientTerm>> = vec![Vec::new(); n];
        let mut failed = vec![false; n];
        let mut seen: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (j, a) in s.agents.iter().enumerate() {
            let mine = near.of(j);
            seen[j] = control::sensed(a, &obs[j].x, &mine)
                .iter()
                .filter_map(|o| s.index_of(o.id))
                .collect();
            let (terms, err) = control::agent_terms(s, a.id, &obs[j].x, &mine);
            failed[j] = err.is_some();
            for t in terms {
                if let Some(i) = s.index_of(t.target) {
                    inbox[i].push(t);
                }
            }
        }
        (0..n)
            .map(|i| {
                let id = s.agents[i].id;
                let grad = (!failed[i]).then(|| {
                    let own = inbox[i]
                        .iter()
                        .find(|t| t.source == id)
                        .map_or(Vector6::zeros(), |t| t.grad);
                    Gradient::current(control::total_gradient(id, &inbox[i]), own)
                });
                self.command(w, i, &seen[i], grad.as_ref())
            })
            .collect()
    }
}

/// Every agent's wrench for the world's current tick, computed by a fresh [`Agents`] (no
/// delay, no log kept). For one-off calls; a run keeps one [`Agents`] (its planning constants
/// cost O(N^2) to build).
pub fn controls(w: &World) -> Vec<Vector6<f64>> {
    Agents::new(w.scenario()).controls(w).u
}

/// Theorem 1 exactly as printed for every agent at the given states (`s.agents` order): the
/// terms summed in ascending source id, the fail-safe wrench where a potential is undefined; no
/// safety layer, no actuator bound. What the continuous-time reference evaluates at every stage.
pub fn paper_controls(s: &Scenario, states: &[AgentState]) -> Vec<Vector6<f64>> {
    let outcomes = sensed_potentials(s, states);
    let mut sum = vec![Vector6::zeros(); states.len()];
    for (j, o) in outcomes.iter().enumerate() {
        o.for_each_term(j, |target, g| sum[target] += g);
    }
    s.agents
        .iter()
        .zip(states)
        .enumerate()
        .map(|(i, (a, st))| match outcomes[i].evaluation {
            Some(_) => control::control_from_total(s, a, st, &sum[i]),
            None => control::fail_safe(s, a.id, st),
        })
        .collect()
}

/// The Lyapunov function of Theorem 1 at `states`: `sum_i P_i + sum_i (kinetic energy of i)`
/// (non-increasing along the continuous-time closed loop); `None` where a potential is
/// undefined.
pub fn lyapunov(s: &Scenario, states: &[AgentState]) -> Option<f64> {
    let outcomes = sensed_potentials(s, states);
    let mut v = 0.0;
    for ((o, a), st) in outcomes.iter().zip(&s.agents).zip(states) {
        v += o.evaluation.as_ref()?.potential + crate::dynamics::kinetic_energy(a, st);
    }
    Some(v)
}

/// Every agent's sensed set and potential at `states` (`s.agents` order; independent: on
/// several threads for large teams). Agent ids must be strictly increasing.
fn sensed_potentials(s: &Scenario, states: &[AgentState]) -> Vec<Sensing> {
    let n = s.agents.len();
    // The sensing test below on contiguous positions; for large teams only on the agents in
    // the 5 x 5 x 5 cells of side d_max / 2 around each agent (all within d_max of it are there).
    let pos: Vec<Vector3<f64>> = states.iter().map(|st| st.position()).collect();
    let mut grid = CellGrid::default();
    let use_grid = n > GRID_MIN_AGENTS && {
        let d_max = s
            .agents
            .iter()
            .map(|a| a.sensing_radius)
            .fold(0.0, f64::max);
        // A hair larger, so that rounding in the cell index can never drop a sensed agent.
        grid.rebuild(0.5 * d_max * (1.0 + 1e-9), &pos)
    };
    let mut outcomes: Vec<Sensing> = (0..n).map(|_| Sensing::default()).collect();
    for_each_chunk(&mut outcomes, 1, |j, out| {
        let a = &s.agents[j];
        let own_x = states[j].x;
        // The predicate of control::sensed on the same offsets p_k - p_j (a view and a vector
        // give the same numbers), over candidates from the grid instead of every agent.
        let p = pos[j];
        let senses = |k: usize| k != j && control::senses(a, &(pos[k] - p));
        let mut seen = Vec::with_capacity(32);
        if use_grid {
            grid.for_each_within(j, 2, |k| {
                if senses(k) {
                    seen.push(k);
                }
            });
            seen.sort_unstable();
        } else {
            seen.extend((0..n).filter(|&k| senses(k)));
        }
        let list: Vec<Sensed<'_>> = seen
            .iter()
            .map(|&k| Sensed {
                params: &s.agents[k],
                x: states[k].x,
            })
            .collect();
        out[0] = Sensing {
            evaluation: potential::evaluate(s, a, &own_x, &list).ok(),
            seen,
        };
    });
    outcomes
}

/// One agent's part of a tick: its potential (`None`: undefined) and whom it sensed.
#[derive(Default)]
struct Sensing {
    evaluation: Option<Evaluation>,
    seen: Vec<usize>,
}

impl Sensing {
    /// Calls `add(target index, term)` for each of agent `j`'s terms: `j` itself, then the
    /// sensed agents in ascending order.
    fn for_each_term(&self, j: usize, mut add: impl FnMut(usize, &Vector6<f64>)) {
        if let Some(ev) = &self.evaluation {
            for (slot, (_, g)) in ev.gradients.iter().enumerate() {
                let target = if slot == 0 { j } else { self.seen[slot - 1] };
                add(target, g);
            }
        }
    }
}

/// Runs the scenario from t = 0 to t_final; `on_tick` sees the world after every tick.
pub fn run(s: &Scenario, on_tick: impl FnMut(&World)) -> World {
    run_with(s, Agents::new(s), on_tick).0
}

/// [`run`] with the given agents (a term delay, for instance); also returns what the safety
/// layer did.
pub fn run_with(
    s: &Scenario,
    mut agents: Agents,
    mut on_tick: impl FnMut(&World),
) -> (World, SafetyLog) {
    let mut w = World::new(s);
    while !w.done() {
        let c = agents.controls(&w);
        // `controls` returns one wrench per agent and the loop stops at t_final.
        if w.step_with(&c.u, &c.potentials).is_err() {
            break;
        }
        on_tick(&w);
    }
    (w, agents.into_log())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::lattice;

    /// The fast controls are the reference ones, bit for bit, small and large teams, also when
    /// agents are in fail-safe (a team spread so far apart that edges are lost).
    #[test]
    fn controls_equal_the_reference() {
        for (n, spread) in [(16, 1.0), (250, 1.0), (250, 1.6)] {
            let mut s = lattice(n, 5);
            for a in &mut s.agents {
                a.p0 *= spread;
            }
            s.workspace_radius *= spread;
            let mut w = World::new(&s);
            let mut agents = Agents::new(&s);
            for _ in 0..5 {
                let reference: Vec<Vector6<f64>> = agents
                    .clone()
                    .controls_reference(&w)
                    .iter()
                    .map(|o| o.u)
                    .collect();
                let fast = agents.controls(&w);
                assert_eq!(fast.u, reference, "n {n} spread {spread}");
                w.step_with(&fast.u, &fast.potentials).unwrap();
            }
        }
    }
}
