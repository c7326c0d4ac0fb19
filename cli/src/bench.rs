//! `formation bench`: one benchmark of the whole system on this machine, for the paper
//! scenario and random feasible lattice scenarios (`formation_core::generate::lattice`, fixed
//! seed):
//!
//! * in-process ticks per second (the simulator, one thread, no middleware);
//! * distributed lockstep ticks per second (`world_node` + N `agent_node` processes over DDS
//!   on a private ROS domain; start-up excluded), the ratio of the two, the real-time factor;
//! * the per-tick latency split and the messages and bytes per tick, from the `STATS` line
//!   each node prints when it ends (`ros_shell::stats`), and each process's CPU time and peak
//!   RSS (`wait4`);
//! * a reference: the round trip of a small message between two processes over the same DDS
//!   plumbing, and the per-tick cost over three hops (state -> terms -> u_i is 1.5 round trips).
//!
//! Prints tables on stdout (progress on stderr) and, with `--json FILE`, the figures as JSON.
//! `--in-process-only` gives the quick in-process numbers. docs/benchmarks.md explains every
//! column and holds measured results.
//!
//! Over 600 lines with its tests (about 520 without): the bench's arguments and its one run
//! sequence; the parts live in `bench/` (report, dist, pong, layer, realtime, stats, table).

mod dist;
mod layer;
mod live;
mod pong;
mod procs;
mod realtime;
mod report;
mod stats;
mod table;

use report::*;

use crate::affinity::{Affinity, Placement};
use crate::launch::{self, SIGNALLED};
use anyhow::{bail, Context, Result};
use clap::Args;
use formation_core::{generate, sim, Scenario, World};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};
use table::{num, sig, Table};

/// Arguments of `formation bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Agent counts of the random lattice scenarios.
    #[arg(long, value_delimiter = ',', default_values_t = vec![4, 8, 16, 32, 64])]
    agents: Vec<usize>,
    /// Only the in-process simulator (no processes, no DDS): the quick numbers.
    #[arg(long, alias = "no-distributed")]
    in_process_only: bool,
    /// Skip the DDS ping-pong reference.
    #[arg(long)]
    no_reference: bool,
    /// Skip the paper scenario.
    #[arg(long)]
    no_paper: bool,
    /// Skip the realtime check (the paper scenario on the wall clock, ~31 s: each agent
    /// process's share of a core and peak RSS at the control rate).
    #[arg(long)]
    no_realtime: bool,
    /// Ticks of each distributed lattice run (default: 1000 up to 32 agents, 100 above).
    #[arg(long)]
    ticks: Option<u64>,
    /// Ticks of the distributed paper run (default: the whole scenario, 3000).
    #[arg(long)]
    paper_ticks: Option<u64>,
    /// Distributed lockstep runs of each scenario. The tables show the run of median ticks/s,
    /// and the throughput table the range over all of them: one run on a shared machine can
    /// be off by a third.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u32).range(1..))]
    runs: u32,
    /// Seed of the lattice scenarios.
    #[arg(long, default_value_t = 42)]
    seed: u64,
    /// Wall-clock budget per in-process scenario [s]; at least 20 ticks are always run.
    #[arg(long, default_value_t = 1.0)]
    seconds: f64,
    /// Round trips of the DDS reference.
    #[arg(long, default_value_t = 2000)]
    pings: usize,
    /// ROS domain of every process the bench starts (default: a random one in 1..=232 whose
    /// DDS ports lie outside this machine's ephemeral port range).
    #[arg(long)]
    domain: Option<u16>,
    /// Seconds the nodes wait at start-up for discovery.
    #[arg(long, default_value_t = 120.0)]
    startup_timeout: f64,
    /// Seconds without an awaited message before a node counts as lost.
    #[arg(long, default_value_t = 10.0)]
    tick_timeout: f64,
    /// Folder for the runs (scenario YAML, summary.json, logs/); kept. Default: a temp
    /// folder, removed at the end unless a run failed or --keep.
    #[arg(long)]
    work_dir: Option<PathBuf>,
    /// Keep the temp folder of the runs.
    #[arg(long)]
    keep: bool,
    /// Write the figures as JSON here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// The paper scenario file.
    #[arg(long, default_value = "config/paper.yaml")]
    paper: PathBuf,
    /// Folder holding world_node and agent_node (default: next to this executable).
    #[arg(long, hide = true)]
    bin_dir: Option<PathBuf>,
    /// Where the processes run (as `formation launch --affinity`); the DDS reference's two
    /// processes are placed the same way.
    #[arg(long, value_enum, default_value_t = Affinity::Spread)]
    affinity: Affinity,
    /// Internal: run the echo server of the DDS reference.
    #[arg(long, hide = true)]
    pong: bool,
    /// Internal: run the echo server of the DDS reference on tokio (ros2-client's async API).
    #[arg(long, hide = true)]
    pong_async: bool,
    /// Only the DDS reference, with the nodes' mio poll loop and with tokio + ros2-client's
    /// async API on both ends, alternating for this many rounds each
    /// (docs/decisions/0001-poll-loop.md).
    #[arg(long, value_name = "ROUNDS")]
    loops: Option<usize>,
    /// Only the cost of the live view: the largest `--agents` lattice (32 while `--agents` is
    /// the default list, whose largest is 64) in
    /// lockstep, `--runs` runs (default 3) with world_node serving `--live` (not paced,
    /// `--live-rate 0`, no viewer) and as many without, alternating; ticks/s of both and the
    /// slowdown (docs/live.md).
    #[arg(long)]
    live: bool,
}

/// One scenario of the bench.
struct Case {
    name: String,
    /// For the in-process measurement (t_final long enough for the budget).
    full: Scenario,
    /// Truncated to the distributed run's ticks.
    short: Scenario,
}

struct InProcess {
    ticks: u64,
    wall_s: f64,
}

impl InProcess {
    fn ticks_per_s(&self) -> f64 {
        self.ticks as f64 / self.wall_s
    }
    fn us_per_tick(&self) -> f64 {
        1e6 * self.wall_s / self.ticks as f64
    }
}

struct Row {
    name: String,
    agents: usize,
    control_period: f64,
    in_process: InProcess,
    /// `None`: not run; `Some(Err)`: failed. The run of median ticks/s ([`median_run`]).
    dist: Option<std::result::Result<dist::Measured, String>>,
    /// Ticks/s of every distributed run, in run order (empty: none completed).
    rates: Vec<f64>,
}

impl Row {
    fn measured(&self) -> Option<&dist::Measured> {
        self.dist.as_ref().and_then(|d| d.as_ref().ok())
    }
}

/// The DDS reference, summarised.
struct Reference {
    count: usize,
    discovery_s: f64,
    rtt_p50: f64,
    rtt_p90: f64,
    rtt_p99: f64,
}

impl Reference {
    fn three_hops_us(&self) -> f64 {
        1.5 * self.rtt_p50
    }
}

fn interrupted() -> bool {
    SIGNALLED.load(Ordering::SeqCst) != 0
}

/// Steps `s` in-process until the budget is spent (or t_final), timing only the ticks.
fn measure(s: &Scenario, seconds: f64) -> InProcess {
    let mut w = World::new(s).without_recording();
    let mut agents = sim::Agents::new(s);
    let start = Instant::now();
    let mut ticks = 0;
    while !w.done() && (ticks < 20 || start.elapsed().as_secs_f64() < seconds) {
        let c = agents.controls(&w);
        if w.step_with(&c.u, &c.potentials).is_err() {
            break;
        }
        ticks += 1;
        if ticks % 64 == 0 && interrupted() {
            break;
        }
    }
    InProcess {
        ticks,
        wall_s: start.elapsed().as_secs_f64(),
    }
}

/// Ticks of the distributed run of a lattice of `n` agents: 1000 up to 32 agents (10 s of
/// control at 100 Hz; a 32-agent run spends its first 2-3 s of ticks slower, while the
/// discovery of the endpoints each node makes after the handshake goes on, so a run of 100
/// ticks measured mostly that), 100 above (64 agents run ~13 ticks/s).
fn lattice_ticks(n: usize, flag: Option<u64>) -> u64 {
    flag.unwrap_or(if n <= 32 { 1000 } else { 100 })
}

fn truncated(s: &Scenario, ticks: u64) -> Scenario {
    let mut t = s.clone();
    t.t_final = ticks.min(s.ticks()).max(1) as f64 * s.control_period;
    t
}

/// A random domain in 1..=232 whose ports lie outside this machine's ephemeral port range
/// ([`ros_shell::ports::domain_port_clash`]; 100..=200 if that range cannot be read or leaves none).
/// Inside it a node can find its RTPS port taken by chance and listen on another, so that
/// runs would differ in their ports.
fn pick_domain() -> u16 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos() as u64 ^ d.as_secs())
        .unwrap_or(0);
    let x = generate::Rng::new(nanos ^ ((std::process::id() as u64) << 32)).next_u64();
    let safe: Vec<u16> = match ros_shell::ports::ephemeral_ports() {
        Some(e) => (1..=232)
            .filter(|&d| ros_shell::ports::port_clash_with(d, &e).is_none())
            .collect(),
        None => Vec::new(),
    };
    if safe.is_empty() {
        100 + (x % 101) as u16
    } else {
        safe[(x % safe.len() as u64) as usize]
    }
}

pub fn run(a: BenchArgs) -> Result<i32> {
    if a.pong {
        return pong::serve();
    }
    if a.pong_async {
        return pong::serve_async();
    }
    // Inherited by every node: count serialized bytes too (ros_shell::stats). Set before any
    // thread exists.
    std::env::set_var("FORMATION_STATS", "1");
    launch::install_signal_handlers();

    let distributed = !a.in_process_only;
    let domain = a.domain.unwrap_or_else(pick_domain);
    if domain > 232 {
        bail!("domain {domain} is out of range (0..=232)");
    }
    let exe = std::env::current_exe().context("cannot locate the formation executable")?;
    let bin_dir = match &a.bin_dir {
        Some(d) => d.clone(),
        None => exe
            .parent()
            .context("the formation executable has no folder")?
            .to_path_buf(),
    };
    let setup = dist::Setup {
        world_bin: bin_dir.join("world_node"),
        agent_bin: bin_dir.join("agent_node"),
        domain,
        startup_timeout: a.startup_timeout,
        tick_timeout: a.tick_timeout,
        run_timeout: Duration::from_secs_f64(a.startup_timeout + 600.0),
        placement: Placement::new(a.affinity),
        world_args: Vec::new(),
    };
    let (work, temp_work) = match &a.work_dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("formation-bench-{}", std::process::id())),
            true,
        ),
    };

    if let Some(rounds) = a.loops {
        std::fs::create_dir_all(&work)
            .with_context(|| format!("cannot create {}", work.display()))?;
        let code = pong::compare_loops(&exe, domain, a.pings, rounds, &work, &setup.placement)?;
        if temp_work {
            let _ = std::fs::remove_dir_all(&work);
        }
        return Ok(code);
    }

    if a.live {
        std::fs::create_dir_all(&work)
            .with_context(|| format!("cannot create {}", work.display()))?;
        let n = if a.agents == [4, 8, 16, 32, 64] {
            32
        } else {
            a.agents.iter().copied().max().unwrap_or(32)
        };
        let s = truncated(&generate::lattice(n, a.seed), lattice_ticks(n, a.ticks));
        let code = live::compare(&s, &format!("lattice{n}"), a.runs, &work, &setup)?;
        if temp_work && code == 0 {
            let _ = std::fs::remove_dir_all(&work);
        }
        return Ok(code);
    }

    if distributed {
        for b in [&setup.world_bin, &setup.agent_bin] {
            if !b.is_file() {
                bail!(
                    "{} not found (cargo build --release -p formation -p world_node -p agent_node; or --in-process-only)",
                    b.display()
                );
            }
        }
    }
    let mut cases = Vec::new();
    if !a.no_paper {
        let paper = crate::load_scenario(&a.paper, false)?;
        let short = truncated(&paper, a.paper_ticks.unwrap_or(paper.ticks()));
        cases.push(Case {
            name: "paper".into(),
            full: paper,
            short,
        });
    }
    for &n in &a.agents {
        if n == 0 {
            bail!("--agents: a lattice needs at least one agent");
        }
        let s = generate::lattice(n, a.seed);
        let short = truncated(&s, lattice_ticks(n, a.ticks));
        let mut full = s;
        full.t_final = 1e6; // the budget, not t_final, ends the in-process measurement
        cases.push(Case {
            name: format!("lattice{n}"),
            full,
            short,
        });
    }

    // 1. In-process.
    let mut rows = Vec::new();
    for (i, c) in cases.iter().enumerate() {
        eprintln!(
            "bench [{}/{}] {}: in-process ({} agents, up to {:.1} s)",
            i + 1,
            cases.len(),
            c.name,
            c.full.agents.len(),
            a.seconds
        );
        let m = measure(&c.full, a.seconds);
        if interrupted() {
            eprintln!("bench: interrupted");
            return Ok(ros_shell::process::exit::INTERRUPTED);
        }
        rows.push(Row {
            name: c.name.clone(),
            agents: c.full.agents.len(),
            control_period: c.full.control_period,
            in_process: m,
            dist: None,
            rates: Vec::new(),
        });
    }

    eprintln!("bench: the safety layer's cost (in-process)");
    let layer_bench = layer::measure(a.seconds);

    let mut failed = false;
    let mut reference = None;
    let mut reference_error = None;
    if distributed {
        std::fs::create_dir_all(&work)
            .with_context(|| format!("cannot create {}", work.display()))?;
        eprintln!("bench: ROS domain {domain}; runs in {}", work.display());
        // 2. The DDS reference.
        if !a.no_reference && a.pings > 0 {
            eprintln!(
                "bench: DDS reference: {} round trips between two processes",
                a.pings
            );
            let log = work.join("bench-pong.log");
            match pong::measure(
                &exe,
                domain,
                a.pings,
                &log,
                &setup.placement,
                pong::Loop::Poll,
            ) {
                Ok(Some(p)) => {
                    reference = Some(Reference {
                        count: p.rtt_us.len(),
                        discovery_s: p.discovery_s,
                        rtt_p50: p.rtt(0.5),
                        rtt_p90: p.rtt(0.9),
                        rtt_p99: p.rtt(0.99),
                    })
                }
                Ok(None) => return Ok(stopped(&work)),
                Err(e) => {
                    eprintln!("bench: DDS reference FAILED: {e:#}");
                    reference_error = Some(format!("{e:#}"));
                    failed = true;
                }
            }
        }
        // 3. Distributed lockstep runs.
        for (i, c) in cases.iter().enumerate() {
            let mut done = Vec::new();
            let mut error = None;
            for k in 1..=a.runs {
                let (label, dir) = if a.runs == 1 {
                    (
                        format!("[{}/{}] {}", i + 1, cases.len(), c.name),
                        work.join(&c.name),
                    )
                } else {
                    (
                        format!("[{}/{}] {} run {k}/{}", i + 1, cases.len(), c.name, a.runs),
                        work.join(&c.name).join(format!("run{k}")),
                    )
                };
                eprintln!(
                    "bench {label}: distributed lockstep, {} processes, {} ticks",
                    c.short.agents.len() + 1,
                    c.short.ticks()
                );
                let outcome = dist::run(
                    &label,
                    &c.short,
                    &dir,
                    &setup,
                    formation_core::run::ClockMode::Lockstep,
                );
                let Some(r) = judged(&label, outcome) else {
                    return Ok(stopped(&work));
                };
                match r {
                    Ok(m) => {
                        if m.stats.nodes_with_stats < m.stats.nodes {
                            eprintln!(
                                "bench {label}: {} of {} nodes printed a STATS line (the rest print n/a)",
                                m.stats.nodes_with_stats, m.stats.nodes
                            );
                        }
                        done.push(m);
                    }
                    Err(e) => {
                        error = Some(e);
                        break;
                    }
                }
            }
            failed |= error.is_some();
            rows[i].dist = Some(match error {
                Some(e) => Err(e),
                None => {
                    let (m, rates) = median_run(done).context("no run")?;
                    rows[i].rates = rates;
                    Ok(m)
                }
            });
        }
    }

    // 4. The realtime check.
    let mut rt = None;
    if let Some(c) = cases.iter().find(|c| c.name == "paper") {
        if distributed && !a.no_realtime {
            eprintln!(
                "bench [realtime] paper: {} processes on the wall clock, {:.0} s",
                c.short.agents.len() + 1,
                c.short.t_final
            );
            let dir = work.join("paper_realtime");
            let clock = formation_core::run::ClockMode::Realtime;
            let label = "[realtime] paper";
            let Some(r) = judged(label, dist::run(label, &c.short, &dir, &setup, clock)) else {
                return Ok(stopped(&work));
            };
            failed |= r.is_err();
            rt = Some((r, c.short.control_period));
        }
    }

    let placement = setup.placement.describe();
    print!(
        "{}",
        report(
            &rows,
            reference.as_ref(),
            distributed,
            domain,
            &placement,
            a.runs
        )
    );
    if let Some((r, period)) = &rt {
        print!("{}", realtime::render(r, *period));
    }
    print!("\n{}", layer_bench.report());
    if let Some(path) = &a.json {
        let mut doc = to_json(
            &rows,
            reference.as_ref(),
            reference_error.as_deref(),
            distributed,
            domain,
            a.seed,
            &placement,
        );
        doc["realtime_paper"] = realtime::to_json(rt.as_ref().map(|(r, _)| r));
        doc["safety_layer"] = layer_bench.to_json();
        std::fs::write(path, serde_json::to_string_pretty(&doc)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if distributed {
        if temp_work && !a.keep && !failed {
            let _ = std::fs::remove_dir_all(&work);
        } else {
            eprintln!("bench: logs of the runs in {}", work.display());
        }
    }
    Ok(if failed {
        ros_shell::process::exit::PROCESS_FAILED
    } else {
        0
    })
}

/// The run of median ticks/s (of an even count the lower of the middle two) and the ticks/s
/// of every run in run order; `None` for no runs.
#[cfg(test)]
mod tests {
    use super::*;

    fn row(name: &str, agents: usize, dist: Option<dist::Measured>) -> Row {
        Row {
            name: name.into(),
            agents,
            control_period: 0.01,
            in_process: InProcess {
                ticks: 1000,
                wall_s: 0.05,
            },
            rates: dist.iter().map(|m| m.ticks_per_s()).collect(),
            dist: dist.map(Ok),
        }
    }

    #[test]
    fn the_median_run_is_kept_and_every_rate_reported() {
        // 3000 ticks in 2.0, 1.5 and 3.0 s: 1500, 2000 and 1000 ticks/s.
        let runs = vec![
            measured(3000, 2.0),
            measured(3000, 1.5),
            measured(3000, 3.0),
        ];
        let (m, rates) = median_run(runs).unwrap();
        assert_eq!(m.wall_s, 2.0);
        assert_eq!(rates, [1500.0, 2000.0, 1000.0]);
        assert_eq!(rate_range(&rates), "1000-2000");
        // Of two, the slower; of one, itself (and no range).
        let (m, _) = median_run(vec![measured(100, 1.0), measured(100, 2.0)]).unwrap();
        assert_eq!(m.wall_s, 2.0);
        let (m, rates) = median_run(vec![measured(100, 0.5)]).unwrap();
        assert_eq!((m.wall_s, rate_range(&rates).as_str()), (0.5, "-"));
        assert!(median_run(Vec::new()).is_none());
    }

    #[test]
    fn the_throughput_table_shows_the_range_of_the_runs() {
        let mut r = row("paper", 4, Some(measured(3000, 2.0)));
        r.rates = vec![1500.0, 2000.0, 1000.0];
        let text = report(&[r], None, true, 7, "placed by the kernel", 3);
        assert!(text.contains("the run of median ticks/s of 3"), "{text}");
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with("paper"))
            .unwrap();
        assert!(
            line.contains(" 1500 ") && line.contains(" 1000-2000 "),
            "{line}"
        );
    }

    fn measured(ticks: u64, wall_s: f64) -> dist::Measured {
        dist::Measured {
            ticks,
            specs_held: None,
            wall_s,
            startup_s: Some(0.4),
            total_s: wall_s + 1.0,
            stats: stats::aggregate(None, &[None], ticks),
            world: Some(procs::Usage {
                cpu_s: 1.5,
                max_rss_kib: 20480,
            }),
            agents: vec![Some(procs::Usage {
                cpu_s: 1.0,
                max_rss_kib: 10240,
            })],
        }
    }

    #[test]
    fn lattice_ticks_default_by_size_and_flag_overrides() {
        assert_eq!(lattice_ticks(4, None), 1000);
        assert_eq!(lattice_ticks(32, None), 1000);
        assert_eq!(lattice_ticks(33, None), 100);
        assert_eq!(lattice_ticks(64, Some(7)), 7);
        let s = generate::lattice(4, 1);
        let t = truncated(&s, 300);
        assert_eq!(t.ticks(), 300);
        assert_eq!(truncated(&s, 0).ticks(), 1);
    }

    #[test]
    fn the_report_prints_na_for_what_was_not_measured() {
        let rows = vec![
            row("paper", 4, Some(measured(3000, 2.5))),
            row("lattice8", 8, None),
        ];
        let text = report(&rows, None, true, 150, "p", 1);
        assert!(text.contains("DDS reference: n/a"), "{text}");
        let paper = text
            .lines()
            .find(|l| l.trim_start().starts_with("paper"))
            .unwrap();
        // in-process 20000 t/s, distributed 1200 t/s, ratio 16.7, 833 us/tick, RTF 200 / 12.0
        for cell in ["20000", "1200", "16.7", "833", "200", "12.0", "0.40"] {
            assert!(
                paper.split_whitespace().any(|c| c == cell),
                "{cell}: {paper}"
            );
        }
        // The STATS-based tables: no STATS lines -> n/a, but the rusage columns are there.
        assert!(text.contains("0/2"), "{text}");
        let traffic = text
            .lines()
            .rev()
            .find(|l| l.trim_start().starts_with("paper"))
            .unwrap();
        assert!(
            traffic.contains("n/a") && traffic.contains("1.50") && traffic.contains("20.0"),
            "{traffic}"
        );
        let doc = to_json(&rows, None, None, true, 150, 42, "p");
        let d = &doc["scenarios"][0]["distributed"];
        assert_eq!(d["ticks"], 3000);
        assert!(d["latency_us_per_tick"]["world"]["publish"].is_null());
        assert!(d["tick_over_3_hops"].is_null());
        assert!(doc["scenarios"][1]["distributed"].is_null());
    }

    #[test]
    fn the_reference_sets_the_three_hop_ratio() {
        let p = Reference {
            count: 100,
            discovery_s: 0.2,
            rtt_p50: 200.0,
            rtt_p90: 250.0,
            rtt_p99: 400.0,
        };
        assert_eq!(p.three_hops_us(), 300.0);
        let rows = vec![row("paper", 4, Some(measured(3000, 2.7)))];
        let doc = to_json(&rows, Some(&p), None, true, 150, 42, "p");
        let r = doc["scenarios"][0]["distributed"]["tick_over_3_hops"]
            .as_f64()
            .unwrap();
        assert!((r - 3.0).abs() < 1e-9, "{r}");
        assert_eq!(doc["dds_reference"]["one_hop_us"]["p99"], 200.0);
        let text = report(&rows, Some(&p), true, 150, "p", 1);
        assert!(text.contains("= 300 us (p99 600 us)"), "{text}");
    }

    #[test]
    fn the_rest_of_a_tick_is_what_no_phase_computes() {
        let w = stats::parse_stats_line(
            r#"STATS {"node":"/world","ticks":100,"phase_us":{"publish":10000,"wait_u":50000,"physics":5000}}"#,
        );
        let a = stats::parse_stats_line(
            r#"STATS {"node":"/agent_1","ticks":100,"phase_us":{"wait_states":1,"terms":2000,"wait_terms":1,"u":1000}}"#,
        );
        let mut m = measured(100, 0.1); // 1000 us per tick
        m.stats = stats::aggregate(w.as_ref(), &[a], 100);
        // 1000 - 100 (publish) - 50 (physics) - 20 (terms) - 10 (u)
        assert!((rest_us(&m).unwrap() - 820.0).abs() < 1e-9);
        m.stats = stats::aggregate(w.as_ref(), &[None], 100);
        assert_eq!(rest_us(&m), None);
    }

    #[test]
    fn growth_exponents_between_lattice_sizes() {
        assert!((exponent(8, 1.0, 16, 4.0) - 2.0).abs() < 1e-12);
        let mut a = row("lattice8", 8, None);
        a.in_process.wall_s = 0.01;
        let mut b = row("lattice16", 16, None);
        b.in_process.wall_s = 0.04;
        let g = growth(&[a, b], |r| Some(r.in_process.us_per_tick()), "in-process");
        assert_eq!(g, "  in-process cost per tick: 8->16 x4.0 (N^2.00)\n");
    }
}
