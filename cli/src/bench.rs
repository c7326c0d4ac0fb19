//! `formation bench`: in-process ticks per second for the paper scenario and for random
//! feasible lattice scenarios, and how the cost per tick grows with N. Prints a table and,
//! with `--json FILE`, writes the figures as JSON.

use anyhow::{Context, Result};
use clap::Args;
use formation_core::{generate, sim, Scenario, World};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `formation bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Agent counts of the random lattice scenarios.
    #[arg(long, value_delimiter = ',', default_values_t = vec![16, 64, 256])]
    agents: Vec<usize>,
    /// Wall-clock budget per scenario [s]; at least 20 ticks are always run.
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// Write the figures as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// The paper scenario file.
    #[arg(long, default_value = "config/paper.yaml")]
    paper: PathBuf,
}

struct Row {
    name: String,
    agents: usize,
    ticks: u64,
    wall_s: f64,
}

impl Row {
    fn ticks_per_s(&self) -> f64 {
        self.ticks as f64 / self.wall_s
    }
    fn us_per_tick(&self) -> f64 {
        1e6 * self.wall_s / self.ticks as f64
    }
}

/// Steps `s` in-process until the budget is spent (or t_final), timing only the ticks.
fn measure(name: String, s: &Scenario, seconds: f64) -> Row {
    let mut w = World::new(s).without_recording();
    let start = Instant::now();
    let mut ticks = 0;
    while !w.done() && (ticks < 20 || start.elapsed().as_secs_f64() < seconds) {
        let u = sim::controls(&w);
        if w.step(&u).is_err() {
            break;
        }
        ticks += 1;
    }
    Row {
        name,
        agents: s.agents.len(),
        ticks,
        wall_s: start.elapsed().as_secs_f64(),
    }
}

pub fn run(a: BenchArgs) -> Result<i32> {
    let mut rows = Vec::new();
    match crate::load_scenario(&a.paper, false)? {
        Some(paper) => rows.push(measure("paper".into(), &paper, a.seconds)),
        None => anyhow::bail!("{} is invalid", a.paper.display()),
    }
    for &n in &a.agents {
        let s = generate::lattice(n, 42);
        let mut s_long = s.clone();
        s_long.t_final = 1e6; // the budget, not t_final, ends the measurement
        rows.push(measure(format!("lattice{n}"), &s_long, a.seconds));
    }
    println!(
        "in-process simulator (one thread), control period 0.01 s, 10 physics substeps per tick"
    );
    println!("  scenario       agents     ticks   ticks/s    us/tick   real-time factor @100 Hz");
    for r in &rows {
        println!(
            "  {:<12} {:>7} {:>9} {:>9.0} {:>10.1} {:>12.1}",
            r.name,
            r.agents,
            r.ticks,
            r.ticks_per_s(),
            r.us_per_tick(),
            r.ticks_per_s() / 100.0
        );
    }
    let lattice: Vec<&Row> = rows
        .iter()
        .filter(|r| r.name.starts_with("lattice"))
        .collect();
    let mut growth = Vec::new();
    for pair in lattice.windows(2) {
        let (x, y) = (pair[0], pair[1]);
        let exponent =
            (y.us_per_tick() / x.us_per_tick()).ln() / (y.agents as f64 / x.agents as f64).ln();
        println!(
            "  cost per tick {} -> {} agents: x{:.1} (grows like N^{exponent:.2})",
            x.agents,
            y.agents,
            y.us_per_tick() / x.us_per_tick()
        );
        growth.push(json!({"from": x.agents, "to": y.agents, "exponent": exponent}));
    }
    if let Some(path) = a.json {
        let doc = json!({
            "in_process": rows.iter().map(|r| json!({
                "scenario": r.name, "agents": r.agents, "ticks": r.ticks, "wall_s": r.wall_s,
                "ticks_per_s": r.ticks_per_s(), "us_per_tick": r.us_per_tick(),
                "real_time_factor_100hz": r.ticks_per_s() / 100.0,
            })).collect::<Vec<_>>(),
            "growth": growth,
        });
        std::fs::write(&path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(0)
}
