//! The safety layer's cost: `safety::filter` for one agent that senses 18 others (the centre of
//! a 3 x 3 x 3 lattice), when the nominal passes at once and when it must be blended (the
//! bisection runs); and the in-process throughput with the layer against the printed law.

use super::table::{num, sig, Table};
use formation_core::generate;
use formation_core::safety::{self, Limits, Neighbour};
use formation_core::scenario::Law;
use formation_core::{sim, AgentState, Scenario, World};
use nalgebra::{Vector3, Vector6};
use serde_json::{json, Value};
use std::time::Instant;

/// What [`measure`] found.
#[derive(Debug, Clone)]
pub struct LayerBench {
    /// Sensed neighbours of the measured agent.
    pub neighbours: usize,
    /// Mean cost of one call [us]: the nominal passed as it is, and blended with braking.
    pub pass_us: f64,
    pub blend_us: f64,
    /// In-process ticks/s of a lattice of `agents` with the printed law and with the layer.
    pub agents: usize,
    pub paper_tps: f64,
    pub safe_tps: f64,
}

/// Mean wall time of `f` over calls filling about `budget_s` (at least 200 calls) [us].
fn time_per_call(budget_s: f64, mut f: impl FnMut() -> f64) -> f64 {
    let start = Instant::now();
    let mut calls = 0u64;
    let mut sink = 0.0;
    while calls < 200 || start.elapsed().as_secs_f64() < budget_s {
        sink += f();
        calls += 1;
    }
    std::hint::black_box(sink);
    1e6 * start.elapsed().as_secs_f64() / calls as f64
}

/// In-process ticks/s of `s` over about `budget_s`.
fn ticks_per_s(s: &Scenario, budget_s: f64) -> f64 {
    let mut agents = sim::Agents::new(s);
    let mut w = World::new(s).without_recording();
    let start = Instant::now();
    let mut ticks = 0u64;
    while !w.done() && (ticks < 20 || start.elapsed().as_secs_f64() < budget_s) {
        let c = agents.controls(&w);
        if w.step_with(&c.u, &c.potentials).is_err() {
            break;
        }
        ticks += 1;
    }
    ticks as f64 / start.elapsed().as_secs_f64()
}

/// Runs the measurements (about `budget_s` each).
pub fn measure(budget_s: f64) -> LayerBench {
    let s = generate::lattice(27, 3);
    let limits: Vec<Limits> = s.agents.iter().map(|a| Limits::new(&s, a)).collect();
    let centre = 13;
    // Everyone moving at 1 m/s in a different direction.
    let states: Vec<AgentState> = s
        .agents
        .iter()
        .enumerate()
        .map(|(k, a)| {
            let dir = Vector3::new((k as f64).cos(), (k as f64 * 1.7).sin(), 0.3).normalize();
            AgentState {
                x: Vector6::new(a.p0.x, a.p0.y, a.p0.z, a.q0.x, a.q0.y, a.q0.z),
                v: Vector6::new(dir.x, dir.y, dir.z, 0.2, -0.1, 0.3),
            }
        })
        .collect();
    let me = &s.agents[centre];
    let d2 = me.sensing_radius * me.sensing_radius;
    let neighbours: Vec<Neighbour<'_>> = (0..s.agents.len())
        .filter(|&j| {
            j != centre && (states[j].position() - states[centre].position()).norm_squared() < d2
        })
        .map(|j| Neighbour {
            params: &s.agents[j],
            limits: limits[j],
            state: states[j],
        })
        .collect();
    let hover = Vector6::new(0.0, 0.0, me.mass * s.gravity, 0.0, 0.0, 0.0);
    let gentle = hover + Vector6::new(1.0, -1.0, 0.5, 0.01, 0.0, 0.0);
    let ram = hover + Vector6::new(3e4, 2e4, 0.0, 0.0, 0.0, 0.0);
    let call = |u: &Vector6<f64>| {
        let o = safety::filter(&s, me, &limits[centre], &states[centre], &neighbours, u);
        o.action.lambda_force
    };
    debug_assert!(call(&gentle) == 1.0 && call(&ram) < 1.0);
    let pass_us = time_per_call(budget_s, || call(&gentle));
    let blend_us = time_per_call(budget_s, || call(&ram));
    let mut team = generate::lattice(64, 5);
    team.t_final = 1e6;
    team.law = Law::Paper;
    let paper_tps = ticks_per_s(&team, budget_s);
    team.law = Law::Safe;
    let safe_tps = ticks_per_s(&team, budget_s);
    LayerBench {
        neighbours: neighbours.len(),
        pass_us,
        blend_us,
        agents: team.agents.len(),
        paper_tps,
        safe_tps,
    }
}

impl LayerBench {
    /// The printed table.
    pub fn report(&self) -> String {
        let mut out = format!(
            "safety layer (formation_core::safety::filter, one agent sensing {} others; in-process lattice of {})\n",
            self.neighbours, self.agents
        );
        let mut t = Table::new(&["case", "us per agent-tick", "ticks/s", "vs printed law"]);
        t.row(vec![
            "nominal passes".into(),
            num(Some(self.pass_us), 2),
            String::new(),
            String::new(),
        ]);
        t.row(vec![
            "nominal blended (bisection)".into(),
            num(Some(self.blend_us), 2),
            String::new(),
            String::new(),
        ]);
        t.row(vec![
            format!("in-process, law paper, {} agents", self.agents),
            String::new(),
            sig(Some(self.paper_tps)),
            String::new(),
        ]);
        t.row(vec![
            format!("in-process, law safe, {} agents", self.agents),
            String::new(),
            sig(Some(self.safe_tps)),
            format!("{:.2}x slower", self.paper_tps / self.safe_tps),
        ]);
        out.push_str(&t.render());
        out
    }

    pub fn to_json(&self) -> Value {
        json!({
            "neighbours": self.neighbours,
            "pass_us": self.pass_us,
            "blend_us": self.blend_us,
            "agents": self.agents,
            "in_process_ticks_per_s_paper": self.paper_tps,
            "in_process_ticks_per_s_safe": self.safe_tps,
            "slowdown": self.paper_tps / self.safe_tps,
        })
    }
}
