//! `formation bench --live`: what serving the live view costs a distributed lockstep run.
//! The same scenario runs with `world_node --live 127.0.0.1:0 --live-rate 0` (the server up,
//! the world's recorder encoding what a new subscriber would get, the tool taps; not paced)
//! and without, alternating, `runs` times each; prints the ticks/s of both (median and range)
//! and the slowdown of the medians (docs/live.md).

use super::dist::{self, Outcome, Setup};
use super::report::{rate_range, stopped};
use anyhow::Result;
use formation_core::campaign::median;
use formation_core::run::ClockMode;
use formation_core::Scenario;
use std::path::Path;

/// Runs the comparison; the exit code of the bench.
pub fn compare(s: &Scenario, name: &str, runs: u32, work: &Path, setup: &Setup) -> Result<i32> {
    let live = Setup {
        world_bin: setup.world_bin.clone(),
        agent_bin: setup.agent_bin.clone(),
        domain: setup.domain,
        startup_timeout: setup.startup_timeout,
        tick_timeout: setup.tick_timeout,
        run_timeout: setup.run_timeout,
        placement: setup.placement.clone(),
        world_args: ["--live", "127.0.0.1:0", "--live-rate", "0"]
            .map(String::from)
            .to_vec(),
    };
    let mut rates: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let mut failed = false;
    for k in 1..=runs {
        for (j, (what, setup)) in [("without --live", setup), ("with --live", &live)]
            .into_iter()
            .enumerate()
        {
            let label = format!("{name} {what} run {k}/{runs}");
            eprintln!(
                "bench {label}: distributed lockstep, {} processes, {} ticks",
                s.agents.len() + 1,
                s.ticks()
            );
            let dir = work.join(name).join(format!("{}{k}", ["plain", "live"][j]));
            match dist::run(&label, s, &dir, setup, ClockMode::Lockstep)? {
                Outcome::Done(m) => rates[j].push(m.ticks_per_s()),
                Outcome::Failed(e) => {
                    eprintln!("bench {label}: FAILED: {e}");
                    failed = true;
                }
                Outcome::Interrupted => return Ok(stopped(work)),
            }
        }
    }
    println!(
        "live view cost, {name} ({} agents, {} ticks, lockstep, --live-rate 0, no viewer)",
        s.agents.len(),
        s.ticks()
    );
    println!("{:<16} {:>10} {:>18} {:>5}", "", "ticks/s", "range", "runs");
    for (j, what) in ["without --live", "with --live"].into_iter().enumerate() {
        println!(
            "{:<16} {:>10} {:>18} {:>5}",
            what,
            median(rates[j].clone()).map_or("-".into(), |r| format!("{r:.0}")),
            rate_range(&rates[j]),
            rates[j].len()
        );
    }
    if let (Some(plain), Some(with)) = (median(rates[0].clone()), median(rates[1].clone())) {
        println!(
            "slowdown: {:.1} % (median ticks/s with --live vs without)",
            100.0 * (1.0 - with / plain)
        );
    }
    Ok(if failed { 3 } else { 0 })
}
