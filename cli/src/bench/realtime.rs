//! The realtime check: the paper scenario on the wall clock at its control rate, for what one
//! agent process costs while a team flies (issue 7's "under 5% of a core and 20 MB at 100 Hz").
//! Lockstep runs as fast as the machine allows, so its CPU figures say nothing about that.

use super::dist::Measured;
use super::procs::Usage;
use super::table::{num, Table};
use serde_json::{json, Value};

/// One process's share of a core over the run and its peak RSS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Share {
    /// CPU time over the run's wall time (spawn to the last exit, start-up included) [%].
    pub cpu_percent: f64,
    pub max_rss_mib: f64,
}

impl Share {
    fn of(u: &Usage, total_s: f64) -> Share {
        Share {
            cpu_percent: 100.0 * u.cpu_s / total_s.max(1e-9),
            max_rss_mib: super::mib(u.max_rss_kib),
        }
    }
}

/// The agents' and the world's shares of a realtime run.
pub fn shares(m: &Measured) -> (Vec<Share>, Option<Share>) {
    let agents = m
        .agents
        .iter()
        .flatten()
        .map(|u| Share::of(u, m.total_s))
        .collect();
    (agents, m.world.map(|u| Share::of(&u, m.total_s)))
}

/// "LO-HI" of the agents' figures with `digits` decimals ("n/a" for none).
fn range(v: &[f64], digits: usize) -> String {
    super::span(v, |x| num(Some(x), digits)).unwrap_or_else(|| "n/a".into())
}

/// The table of the realtime run (`Err`: why it failed).
pub fn render(r: &Result<Measured, String>, period_s: f64) -> String {
    let mut out = format!(
        "\nrealtime (the paper scenario at {:.0} Hz on the wall clock; CPU = user + sys over the run's wall time, start-up included; RSS = peak)\n",
        1.0 / period_s
    );
    let m = match r {
        Ok(m) => m,
        Err(e) => {
            out.push_str(&format!("  paper realtime FAILED: {e}\n"));
            return out;
        }
    };
    let (agents, world) = shares(m);
    let cpu: Vec<f64> = agents.iter().map(|s| s.cpu_percent).collect();
    let rss: Vec<f64> = agents.iter().map(|s| s.max_rss_mib).collect();
    let mut t = Table::new(&[
        "scenario",
        "ticks",
        "wall s",
        "agent CPU % of a core",
        "agent MiB",
        "world CPU %",
        "world MiB",
        "specs",
    ]);
    t.row(vec![
        "paper".into(),
        m.ticks.to_string(),
        num(Some(m.total_s), 1),
        range(&cpu, 2),
        range(&rss, 1),
        num(world.map(|w| w.cpu_percent), 2),
        num(world.map(|w| w.max_rss_mib), 1),
        specs(m.specs_held).into(),
    ]);
    out.push_str(&t.render());
    out
}

/// Whether the run's six specs held, in the table: the check measures cost, but a cost of a
/// run that broke them would be no answer.
fn specs(held: Option<bool>) -> &'static str {
    match held {
        Some(true) => "all held",
        Some(false) => "VIOLATED",
        None => "n/a",
    }
}

/// The same as JSON (`null` when not run).
pub fn to_json(r: Option<&Result<Measured, String>>) -> Value {
    match r {
        None => Value::Null,
        Some(Err(e)) => json!({ "error": e }),
        Some(Ok(m)) => {
            let (agents, world) = shares(m);
            let share =
                |s: &Share| json!({"cpu_percent": s.cpu_percent, "max_rss_mib": s.max_rss_mib});
            json!({
                "ticks": m.ticks,
                "all_specs_held": m.specs_held,
                "wall_s": m.wall_s,
                "total_s": m.total_s,
                "agents": agents.iter().map(share).collect::<Vec<_>>(),
                "world": world.as_ref().map(share),
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bench::stats::RunStats;

    fn run(total_s: f64, agents: &[(f64, u64)]) -> Measured {
        Measured {
            ticks: 3000,
            specs_held: Some(true),
            wall_s: 30.0,
            startup_s: Some(0.2),
            total_s,
            stats: RunStats::default(),
            world: Some(Usage {
                cpu_s: 3.0,
                max_rss_kib: 30 * 1024,
            }),
            agents: agents
                .iter()
                .map(|&(cpu_s, max_rss_kib)| Some(Usage { cpu_s, max_rss_kib }))
                .collect(),
        }
    }

    #[test]
    fn shares_are_cpu_over_wall_time_and_peak_rss() {
        let m = run(31.0, &[(1.24, 17 * 1024), (1.55, 18 * 1024)]);
        let text = render(&Ok(m.clone()), 0.01);
        let row = text
            .lines()
            .find(|l| l.trim_start().starts_with("paper "))
            .unwrap();
        assert!(row.contains("4.00-5.00"), "{row}");
        assert!(row.contains("17.0-18.0"), "{row}");
        assert!(text.contains("at 100 Hz"), "{text}");
        assert!(row.ends_with("all held"), "{row}");
        let doc = to_json(Some(&Ok(m.clone())));
        assert_eq!(doc["all_specs_held"], true);
        let broken = Measured {
            specs_held: Some(false),
            ..m
        };
        assert!(render(&Ok(broken), 0.01).contains("VIOLATED"));
        assert_eq!(doc["agents"][1]["max_rss_mib"], 18.0);
        assert!((doc["world"]["cpu_percent"].as_f64().unwrap() - 300.0 / 31.0).abs() < 1e-9);
    }

    #[test]
    fn a_failed_or_skipped_run_says_so() {
        let e: Result<Measured, String> = Err("/agent_2 exited with code 1".into());
        assert!(render(&e, 0.01).contains("paper realtime FAILED: /agent_2 exited with code 1"));
        assert_eq!(to_json(Some(&e))["error"], "/agent_2 exited with code 1");
        assert!(to_json(None).is_null());
    }
}
