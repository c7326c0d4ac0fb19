//! The in-process simulator: the same tick structure as the distributed system, with no
//! middleware. Per tick k: the world's states -> every agent's gradient terms -> every agent's
//! u_i (terms summed in ascending source id) -> one control period of physics.

use crate::control::{self, GradientTerm};
use crate::grid::Candidates;
use crate::scenario::Scenario;
use crate::world::World;
use nalgebra::Vector6;

/// Computes every agent's wrench for the world's current tick, exactly as the agent
/// processes do: each agent sees every state the world publishes and applies its own sensing
/// model; an agent whose potential is undefined publishes no terms and commands the fail-safe.
pub fn controls(w: &World) -> Vec<Vector6<f64>> {
    let s = w.scenario();
    let near = Candidates::new(s, w.observations());
    let obs = near.all();
    let n = s.agents.len();
    let mut inbox: Vec<Vec<GradientTerm>> = vec![Vec::new(); n];
    let mut failed = vec![false; n];
    for (j, a) in s.agents.iter().enumerate() {
        let (terms, err) = control::agent_terms(s, a.id, &obs[j].x, &near.of(j));
        failed[j] = err.is_some();
        for t in terms {
            if let Some(i) = s.index_of(t.target) {
                inbox[i].push(t);
            }
        }
    }
    s.agents
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let st = &w.states()[i];
            if failed[i] {
                control::fail_safe(s, a.id, st)
            } else {
                control::control_input(s, a.id, st, &inbox[i])
            }
        })
        .collect()
}

/// Runs the scenario from t = 0 to t_final; `on_tick` sees the world after every tick.
pub fn run(s: &Scenario, mut on_tick: impl FnMut(&World)) -> World {
    let mut w = World::new(s);
    while !w.done() {
        let u = controls(&w);
        // `controls` returns one wrench per agent and the loop stops at t_final.
        if w.step(&u).is_err() {
            break;
        }
        on_tick(&w);
    }
    w
}
