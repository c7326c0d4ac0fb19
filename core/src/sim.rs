//! The in-process simulator: the same tick structure as the distributed system, with no
//! middleware. Per tick k: the world's states -> every agent's gradient terms -> every agent's
//! u_i (terms summed in ascending source id) -> one control period of physics.

use crate::control::{self, GradientTerm};
use crate::grid::{Candidates, CellGrid};
use crate::monitor::GRID_MIN_AGENTS;
use crate::potential::{self, Evaluation, Sensed};
use crate::scenario::Scenario;
use crate::world::{for_each_chunk, World};
use nalgebra::{Vector3, Vector6};

/// Computes every agent's wrench for the world's current tick, exactly as the agent
/// processes do: each agent sees every state the world publishes and applies its own sensing
/// model; an agent whose potential is undefined publishes no terms and commands the fail-safe.
///
/// The numbers are those of [`controls_reference`] (the literal message-passing form): the
/// same sensed sets, the same potentials, the terms addressed to each agent summed in
/// ascending source id. Only the bookkeeping differs: the sensed sets come from a dense cell
/// grid, and each term is added to its target's running sum instead of being queued. As a side
/// effect the world keeps every agent's gamma and beta of this tick, so that [`World::step`]
/// does not evaluate the potentials a second time.
pub fn controls(w: &World) -> Vec<Vector6<f64>> {
    let s = w.scenario();
    let states = w.states();
    let n = s.agents.len();
    // Ids strictly increasing (always, for a validated scenario): index = rank of the id, and
    // the sensing model's sort and dedup by id are the identity on ascending indices.
    if !s.agents.windows(2).all(|p| p[0].id < p[1].id) {
        return controls_reference(w);
    }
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
    // Every agent's sensed set and potential (independent: on several threads for large
    // teams), then the terms added to their targets' sums in ascending source id.
    let mut outcomes: Vec<Outcome> = (0..n).map(|_| Outcome::default()).collect();
    for_each_chunk(&mut outcomes, 1, |j, out| {
        let a = &s.agents[j];
        let own_x = states[j].x;
        // control::sensed: ||p_o - p_j||^2 < d_j^2 (the same numbers: p_o - p_j is the same
        // vector, and nalgebra's norm_squared is the same sum for a view and a vector).
        let p = pos[j];
        let d2 = a.sensing_radius * a.sensing_radius;
        let senses = |k: usize| k != j && (pos[k] - p).norm_squared() < d2;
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
        out[0] = Outcome {
            evaluation: potential::evaluate(s, a, &own_x, &list).ok(),
            seen,
        };
    });
    let mut sum = vec![Vector6::zeros(); n];
    let mut evals: Vec<Option<(f64, f64)>> = Vec::with_capacity(n);
    for (j, o) in outcomes.iter().enumerate() {
        match &o.evaluation {
            Some(ev) => {
                evals.push(Some((ev.gamma, ev.beta)));
                // gradients: `j` itself, then the sensed agents in the order given.
                for (slot, (_, g)) in ev.gradients.iter().enumerate() {
                    let target = if slot == 0 { j } else { o.seen[slot - 1] };
                    sum[target] += g;
                }
            }
            None => evals.push(None),
        }
    }
    let u = s
        .agents
        .iter()
        .enumerate()
        .map(|(i, a)| {
            let st = &states[i];
            match evals[i] {
                None => control::fail_safe(s, a.id, st),
                Some(_) => control::control_from_total(s, a, st, &sum[i]),
            }
        })
        .collect();
    w.keep_evaluations(evals);
    u
}

/// One agent's part of a tick: its potential (`None`: undefined) and whom it sensed.
#[derive(Default)]
struct Outcome {
    evaluation: Option<Evaluation>,
    seen: Vec<usize>,
}

/// [`controls`] written as the distributed system runs it: per agent its observations, its
/// gradient terms, a queue of terms per target, and [`control::control_input`] on each queue.
pub fn controls_reference(w: &World) -> Vec<Vector6<f64>> {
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
            for _ in 0..5 {
                let fast = controls(&w);
                assert_eq!(fast, controls_reference(&w), "n {n} spread {spread}");
                w.step(&fast).unwrap();
            }
        }
    }
}
