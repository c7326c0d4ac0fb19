//! `formation simulate --record`: the in-process simulator, recording the message stream the
//! distributed run puts on the wire, built with the nodes' own helpers (`ros_shell::node`,
//! `ros_shell::odometry`).
//!
//! Per control tick k (stamp t_k = k * control_period), in this order:
//!
//! * what `/world` publishes: `/agent_<i>/state` and `/agent_<i>/odom` of every agent, then
//!   `/clock`;
//! * unless k is the final tick: what each `/agent_<j>` publishes for tick k,
//!   `/agent_<j>/gradient_terms` (its terms, computed from every state exactly as `agent_node`
//!   does) and `/agent_<j>/wrench` (u_j, from `formation_core::sim::Agents::controls`, the function
//!   the simulator itself steps with).
//!
//! So a run of T ticks records T + 1 states, odometries and clocks, and T gradient-term and
//! wrench messages per agent. The world is stepped exactly as `formation_core::sim::run` steps
//! it (a test checks that the trajectories are identical).
//!
//! [`simulate_with`] can also write the world's tool topics (`/tf`, `/world/markers`,
//! `/diagnostics`, [`crate::tools`]) after the clock of each tick, for the live view, and pace
//! the run ([`Pacer`]) before each tick goes out.

use crate::live::Pacer;
use crate::tools::Tools;
use crate::{node::Topics, Recorder};
use anyhow::{anyhow, Result};
use formation_core::control;
use formation_core::safety_log::SafetyLog;
use formation_core::{sim, Scenario, World};
use formation_msgs::rosgraph_msgs::Clock;
use ros_shell::convert as cv;
use ros_shell::TickClock;
use std::collections::BTreeMap;

/// The `formation` metadata record of a run.
pub fn run_metadata(s: &Scenario, mode: &str, clock: &str) -> BTreeMap<String, String> {
    let ids: Vec<String> = s.agents.iter().map(|a| a.id.to_string()).collect();
    BTreeMap::from([
        ("scenario".to_string(), s.name.clone()),
        ("mode".to_string(), mode.to_string()),
        ("clock".to_string(), clock.to_string()),
        ("control_period".to_string(), s.control_period.to_string()),
        ("ticks".to_string(), s.ticks().to_string()),
        ("agents".to_string(), ids.join(",")),
        ("frame".to_string(), "world".to_string()),
    ])
}

/// Writes the run's metadata record and the scenario attachment.
pub fn describe_run(rec: &Recorder, s: &Scenario, mode: &str, clock: &str) -> Result<()> {
    rec.metadata("formation", &run_metadata(s, mode, clock))?;
    rec.attach("scenario.yaml", "application/yaml", s.to_yaml().as_bytes())
}

/// What `/world` publishes at the world's current tick.
pub fn record_world_tick(
    rec: &Recorder,
    topics: &Topics,
    clock: &TickClock,
    w: &World,
) -> Result<()> {
    let k = w.tick();
    let stamp = clock.stamp(k);
    rec.advance(stamp)?;
    for (i, a) in w.scenario().agents.iter().enumerate() {
        let st = &w.states()[i];
        rec.write(
            &topics.state[i],
            &cv::state_msg(clock, k, a.id, st, true, [0; 12]),
            stamp,
        )?;
        let x: [f64; 6] = st.x.into();
        let v: [f64; 6] = st.v.into();
        let child = ros_shell::names::agent_node(a.id);
        rec.write(
            &topics.odom[i],
            &ros_shell::odometry(stamp, &child, &x, &v),
            stamp,
        )?;
    }
    rec.write(ros_shell::names::CLOCK, &Clock { clock: stamp }, stamp)
}

/// What [`simulate_with`] adds to the recorded stream.
#[derive(Debug, Default)]
pub struct Extras {
    /// Also write the world's tool topics (`/tf`, markers, diagnostics) at `world_node`'s
    /// default rates.
    pub tools: bool,
    /// Keep simulated time behind wall time (`--live-rate`).
    pub pacer: Option<Pacer>,
}

/// Runs the scenario in-process from t = 0 to t_final with `agents`, recording every tick into
/// `rec`; `on_tick` sees the world after every tick (as with `formation_core::sim::run_with`).
pub fn simulate(
    s: &Scenario,
    agents: sim::Agents,
    rec: &Recorder,
    on_tick: impl FnMut(&World),
) -> Result<(World, SafetyLog)> {
    simulate_with(s, agents, rec, Extras::default(), on_tick)
}

/// [`simulate`], with the tool topics and the pacing of `extras`.
pub fn simulate_with(
    s: &Scenario,
    mut agents: sim::Agents,
    rec: &Recorder,
    mut extras: Extras,
    mut on_tick: impl FnMut(&World),
) -> Result<(World, SafetyLog)> {
    let clock = TickClock::new(s.control_period)?;
    let topics = Topics::new(s);
    let mut tools = extras.tools.then(|| Tools::new(s));
    let mut w = World::new(s);
    loop {
        if let Some(p) = &mut extras.pacer {
            p.wait(w.time());
        }
        record_world_tick(rec, &topics, &clock, &w)?;
        if let Some(t) = &mut tools {
            t.record(rec, &w, &clock, "lockstep")?;
        }
        if w.done() {
            break;
        }
        let k = w.tick();
        let stamp = clock.stamp(k);
        // What every agent publishes for tick k: its terms (as agent_node computes them,
        // from every state the world published), then u.
        let obs = w.observations();
        for (j, a) in s.agents.iter().enumerate() {
            let (terms, _undefined) = control::agent_terms(s, a.id, &w.states()[j].x, &obs);
            rec.write(
                &topics.terms[j],
                &cv::terms_msg(&clock, k, a.id, &terms),
                stamp,
            )?;
        }
        let c = agents.controls(&w);
        for (i, ui) in c.u.iter().enumerate() {
            rec.write(&topics.wrench[i], &cv::wrench_msg(&clock, k, ui), stamp)?;
        }
        w.step_with(&c.u, &c.potentials)
            .map_err(|e| anyhow!("{e}"))?;
        on_tick(&w);
    }
    Ok((w, agents.into_log()))
}
