//! A hostile publisher for the fault tests (docs/faults.md): `rogue ATTACK...` joins the DDS
//! domain (`ROS_DOMAIN_ID`) as node `/rogue`, follows the run's ticks on `/agent_<W>/state`
//! (W = the first agent named in an attack), and for every tick it sees sends each attack's
//! message stamped with that tick, until stopped by a signal or `--ticks` ticks passed.
//!
//! Attacks (`KIND:ID[:VALUE]`):
//! * `wrench:ID:nan|inf|huge|zero` on `/agent_ID/wrench` (a second controller for ID);
//! * `stale-wrench:ID` on `/agent_ID/wrench`, stamped with the previous tick;
//! * `terms:ID:nan|huge`: forged terms of agent ID, on the `incoming_terms` of every other
//!   agent in `--ids`;
//! * `wrong-source:ID` on `/agent_ID/incoming_terms`, claiming source ID + 1000;
//! * `state:ID:nan|far` on `/world/states`: every agent of `--ids`, agent ID's numbers forged
//!   (a second world);
//! * `status:done` on `/world/status` (a fake end of the run).

use anyhow::{anyhow, bail, Result};
use formation_msgs::formation_msgs::{
    AgentState, AgentStates, GradientTerm, GradientTerms, NodeStatus,
};
use formation_msgs::geometry_msgs::WrenchStamped;
use formation_msgs::std_msgs::WORLD;
use nalgebra::Vector6;
use ros_shell::convert as cv;
use ros_shell::names::{self, agent_topic};
use ros_shell::{qos, Pub, Shell, TickClock};
use std::time::Duration;

enum Attack {
    Wrench(Pub<WrenchStamped>, f64),
    StaleWrench(Pub<WrenchStamped>),
    Terms(Vec<(u32, Pub<GradientTerms>)>, u32, f64),
    WrongSource(Pub<GradientTerms>, u32),
    State(Pub<AgentStates>, u32, f64),
    Status(Pub<NodeStatus>),
}

fn value(v: Option<&str>) -> Result<f64> {
    Ok(match v {
        Some("nan") => f64::NAN,
        Some("inf") => f64::INFINITY,
        Some("huge") => 1e12,
        Some("zero") | None => 0.0,
        Some("far") => 1e3,
        Some(x) => bail!("unknown value {x:?} (nan, inf, huge, zero, far)"),
    })
}

fn main() -> Result<()> {
    ros_shell::init_logging();
    ros_shell::install_signal_handlers();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut period = 0.01;
    let mut ticks = u64::MAX;
    let mut ids: Vec<u32> = vec![1, 2, 3, 4];
    let mut specs = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut next = || it.next().ok_or_else(|| anyhow!("{a} needs a value"));
        match a.as_str() {
            "--period" => period = next()?.parse()?,
            "--ticks" => ticks = next()?.parse()?,
            "--ids" => {
                ids = next()?
                    .split(',')
                    .map(str::parse)
                    .collect::<Result<_, _>>()?
            }
            _ => specs.push(a.clone()),
        }
    }
    if specs.is_empty() {
        bail!("usage: rogue [--period S] [--ticks N] [--ids 1,2,3,4] KIND:ID[:VALUE]...");
    }
    let clock = TickClock::new(period)?;
    let mut sh = Shell::new("rogue", ros_shell::domain_id_from_env()?)?;
    let mut attacks = Vec::new();
    let mut watch = None;
    for spec in &specs {
        let parts: Vec<&str> = spec.split(':').collect();
        let id: u32 = match parts.get(1) {
            Some(x) if parts[0] != "status" => x.parse()?,
            _ => 0,
        };
        if id != 0 && watch.is_none() {
            watch = Some(id);
        }
        let v = value(parts.get(2).copied());
        let c = qos::control();
        attacks.push(match parts[0] {
            "wrench" => Attack::Wrench(sh.publisher(&agent_topic(id, names::WRENCH), c)?, v?),
            "stale-wrench" => {
                Attack::StaleWrench(sh.publisher(&agent_topic(id, names::WRENCH), c)?)
            }
            "terms" => {
                let mut to = Vec::new();
                for &t in ids.iter().filter(|&&t| t != id) {
                    to.push((
                        t,
                        sh.publisher(&agent_topic(t, names::INCOMING_TERMS), c.clone())?,
                    ));
                }
                Attack::Terms(to, id, v?)
            }
            "wrong-source" => Attack::WrongSource(
                sh.publisher(&agent_topic(id, names::INCOMING_TERMS), c)?,
                id,
            ),
            "state" => Attack::State(sh.publisher(names::WORLD_STATES, c)?, id, v?),
            "status" => Attack::Status(sh.publisher(names::WORLD_STATUS, c)?),
            k => bail!("unknown attack {k:?} in {spec:?}"),
        });
    }
    let watch = watch.unwrap_or(ids[0]);
    // volatile, as the world's writer of it (`qos::state_writer`)
    let sub = sh.subscription::<AgentState>(&agent_topic(watch, names::STATE), qos::tools())?;
    let mut sent = 0u64;
    let mut last = None;
    while !ros_shell::stop_requested() && sent < ticks {
        sh.wait(Duration::from_millis(100))?;
        for (m, writer) in sub.take_all_from()? {
            if writer == sh.own_prefix() {
                continue; // our own forged states
            }
            if last.is_some_and(|t| m.tick <= t) {
                continue;
            }
            last = Some(m.tick);
            for a in &attacks {
                send(a, &clock, m.tick, &ids)?;
            }
            sent += 1;
        }
    }
    eprintln!("rogue: attacked {sent} ticks");
    Ok(())
}

fn send(a: &Attack, clock: &TickClock, k: u64, ids: &[u32]) -> Result<()> {
    match a {
        Attack::Wrench(p, v) => p.publish(cv::wrench_msg(clock, k, &Vector6::from_element(*v))),
        Attack::StaleWrench(p) => p.publish(cv::wrench_msg(
            clock,
            k.saturating_sub(1),
            &Vector6::from_element(1e3),
        )),
        Attack::Terms(to, id, v) => {
            for (target, p) in to {
                p.publish(GradientTerms {
                    header: ros_shell::header(clock.stamp(k), WORLD),
                    tick: k,
                    source: *id,
                    terms: vec![GradientTerm {
                        target: *target,
                        grad: [*v; 6],
                    }],
                })?;
            }
            Ok(())
        }
        Attack::WrongSource(p, id) => p.publish(GradientTerms {
            header: ros_shell::header(clock.stamp(k), WORLD),
            tick: k,
            source: id + 1000,
            terms: vec![GradientTerm {
                target: *id,
                grad: [1e6; 6],
            }],
        }),
        Attack::State(p, id, v) => p.publish(AgentStates {
            header: ros_shell::header(clock.stamp(k), WORLD),
            tick: k,
            states: ids
                .iter()
                .map(|&i| {
                    let x = if i == *id { *v } else { 0.0 };
                    AgentState {
                        header: ros_shell::header(clock.stamp(k), WORLD),
                        tick: k,
                        id: i,
                        x: [x; 6],
                        v: [x; 6],
                        active: true,
                        controller: [0; 12],
                    }
                })
                .collect(),
        }),
        Attack::Status(p) => p.publish(cv::status_msg(
            clock,
            "/world",
            0,
            NodeStatus::DONE,
            k,
            "rogue: a fake end of the run",
        )),
    }
}
