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

mod dist;
mod layer;
mod pong;
mod procs;
mod realtime;
mod stats;
mod table;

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
/// Inside it a node can find its port taken and open a second participant
/// (`ros_shell::ports::open_participant`): the start-up it measures would include that.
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
    // Inherited by every node: count serialized bytes too (ros_shell::stats). Set before any
    // thread exists.
    std::env::set_var("FORMATION_STATS", "1");
    launch::install_signal_handlers();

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
    };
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
    let (work, temp_work) = match &a.work_dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("formation-bench-{}", std::process::id())),
            true,
        ),
    };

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
            return Ok(launch::EXIT_INTERRUPTED);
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
            match pong::measure(&exe, domain, a.pings, &log, &setup.placement) {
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
        launch::EXIT_PROCESS_FAILED
    } else {
        0
    })
}

/// The run of median ticks/s (of an even count the lower of the middle two) and the ticks/s
/// of every run in run order; `None` for no runs.
fn median_run(runs: Vec<dist::Measured>) -> Option<(dist::Measured, Vec<f64>)> {
    let rates: Vec<f64> = runs.iter().map(|m| m.ticks_per_s()).collect();
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by(|&x, &y| rates[x].total_cmp(&rates[y]));
    let pick = *order.get(order.len().checked_sub(1)? / 2)?;
    let m = runs.into_iter().nth(pick)?;
    Some((m, rates))
}

/// "LO-HI" of a row's runs' ticks/s ("-" for fewer than two).
fn rate_range(rates: &[f64]) -> String {
    match span(rates, |x| sig(Some(x))) {
        Some(r) if rates.len() > 1 => r,
        _ => "-".into(),
    }
}

/// "LO-HI" of `v`, each end formatted by `fmt`; `None` for no values.
fn span(v: &[f64], fmt: impl Fn(f64) -> String) -> Option<String> {
    Some(format!("{}-{}", fmt(min(v)?), fmt(max(v)?)))
}

/// A distributed run's measurement, or why it failed (said on stderr); `None`: interrupted.
fn judged(
    label: &str,
    outcome: Result<dist::Outcome>,
) -> Option<std::result::Result<dist::Measured, String>> {
    let r = match outcome {
        Ok(dist::Outcome::Done(m)) => Ok(*m),
        Ok(dist::Outcome::Failed(msg)) => Err(msg),
        Ok(dist::Outcome::Interrupted) => return None,
        Err(e) => Err(format!("{e:#}")),
    };
    if let Err(msg) = &r {
        eprintln!("bench {label}: FAILED: {msg}");
    }
    Some(r)
}

/// Says where the logs of an interrupted bench are; its exit status.
fn stopped(work: &std::path::Path) -> i32 {
    eprintln!(
        "bench: interrupted; every process stopped; logs in {}",
        work.display()
    );
    launch::EXIT_INTERRUPTED
}

fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn max(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::max)
}

fn min(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::min)
}

/// (CPU seconds, peak RSS MiB) of each agent process that was reaped.
fn agent_usage(m: &dist::Measured) -> (Vec<f64>, Vec<f64>) {
    m.agents
        .iter()
        .flatten()
        .map(|u| (u.cpu_s, mib(u.max_rss_kib)))
        .unzip()
}

/// The part of a tick not spent computing on its critical path: the tick minus the world's
/// publish and physics and the agents' mean terms and u phases (DDS transit, waiting for a
/// core, the DDS threads' work).
fn rest_us(m: &dist::Measured) -> Option<f64> {
    let s = &m.stats;
    Some(m.us_per_tick() - s.world_us[0]? - s.world_us[2]? - s.agent_us[1]? - s.agent_us[3]?)
}

/// Growth exponent of the cost per tick between two sizes.
fn exponent(n0: usize, c0: f64, n1: usize, c1: f64) -> f64 {
    (c1 / c0).ln() / (n1 as f64 / n0 as f64).ln()
}

/// Every table of the output; `runs`: the distributed runs asked for per scenario.
fn report(
    rows: &[Row],
    reference: Option<&Reference>,
    distributed: bool,
    domain: u16,
    placement: &str,
    runs: u32,
) -> String {
    let mut out = String::new();
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    if !distributed {
        out.push_str(&format!(
            "in-process simulator (one thread, {cores} cores on the machine), 10 physics substeps per tick\n"
        ));
        let mut t = Table::new(&[
            "scenario",
            "agents",
            "ticks",
            "ticks/s",
            "us/tick",
            "real-time factor",
        ]);
        for r in rows {
            t.row(vec![
                r.name.clone(),
                r.agents.to_string(),
                r.in_process.ticks.to_string(),
                sig(Some(r.in_process.ticks_per_s())),
                num(Some(r.in_process.us_per_tick()), 1),
                sig(Some(r.in_process.ticks_per_s() * r.control_period)),
            ]);
        }
        out.push_str(&t.render());
        out.push_str(&growth(
            rows,
            |r| Some(r.in_process.us_per_tick()),
            "in-process",
        ));
        return out;
    }

    out.push_str(&format!(
        "formation bench: {cores} cores, ROS domain {domain}, lockstep, release build, {placement}\n\n"
    ));
    match reference {
        Some(p) => out.push_str(&format!(
            "DDS reference (two processes, formation_msgs/AgentState, controller QoS, {} round trips, discovery {:.2} s):\n  \
             round trip p50 {:.0} us, p90 {:.0} us, p99 {:.0} us; one hop p50 {:.0} us, p99 {:.0} us;\n  \
             3 hops (state -> terms -> u_i) = 1.5 round trips = {:.0} us (p99 {:.0} us): at best {:.0} ticks/s\n\n",
            p.count,
            p.discovery_s,
            p.rtt_p50,
            p.rtt_p90,
            p.rtt_p99,
            p.rtt_p50 / 2.0,
            p.rtt_p99 / 2.0,
            p.three_hops_us(),
            1.5 * p.rtt_p99,
            1e6 / p.three_hops_us()
        )),
        None => out.push_str("DDS reference: n/a\n\n"),
    }

    out.push_str(&format!(
        "throughput (ticks/s of the ticks only; dist: the run of median ticks/s of {runs}, range over all; 2nd half: that run's ticks/s from its middle tick on; RTF = ticks/s x control period; x3hops = distributed us/tick / 3-hop cost)\n",
    ));
    let mut t = Table::new(&[
        "scenario",
        "agents",
        "ticks",
        "in-proc t/s",
        "dist t/s",
        "range",
        "2nd half",
        "in/dist",
        "dist us/tick",
        "RTF in-proc",
        "RTF dist",
        "x3hops",
        "start-up s",
        "total s",
    ]);
    for r in rows {
        let ip = r.in_process.ticks_per_s();
        let mut cells = vec![
            r.name.clone(),
            r.agents.to_string(),
            String::new(),
            sig(Some(ip)),
        ];
        match &r.dist {
            Some(Ok(m)) => {
                cells[2] = m.ticks.to_string();
                cells.extend([
                    sig(Some(m.ticks_per_s())),
                    rate_range(&r.rates),
                    sig(m.stats.second_half_ticks_per_s),
                    sig(Some(ip / m.ticks_per_s())),
                    sig(Some(m.us_per_tick())),
                    sig(Some(ip * r.control_period)),
                    sig(Some(m.ticks_per_s() * r.control_period)),
                    sig(reference.map(|p| m.us_per_tick() / p.three_hops_us())),
                    num(m.startup_s, 2),
                    num(Some(m.total_s), 1),
                ]);
            }
            Some(Err(_)) => {
                cells.extend(["FAILED".to_string()]);
            }
            None => cells.extend(["n/a".to_string()]),
        }
        t.row(cells);
    }
    out.push_str(&t.render());
    out.push_str(&growth(
        rows,
        |r| Some(r.in_process.us_per_tick()),
        "in-process",
    ));
    out.push_str(&growth(
        rows,
        |r| r.measured().map(|m| m.us_per_tick()),
        "distributed",
    ));

    out.push_str(
        "\nlatency split (us per tick, means over the median run): world publish -> agents wait for states, compute terms, \
         wait for terms, compute and send u_i -> world waits for every u_i, steps physics; rest = tick - publish - terms - u - physics\n",
    );
    let mut t = Table::new(&[
        "scenario",
        "publish",
        "wait_states",
        "terms",
        "wait_terms",
        "u",
        "wait_u",
        "physics",
        "tick",
        "rest",
        "terms max",
        "STATS",
    ]);
    for r in rows {
        let Some(m) = r.measured() else {
            t.row(vec![r.name.clone(), "n/a".into()]);
            continue;
        };
        let s = &m.stats;
        let w = |i: usize| num(s.world_us[i], 0);
        let ag = |i: usize| num(s.agent_us[i], 0);
        t.row(vec![
            r.name.clone(),
            w(0),
            ag(0),
            ag(1),
            ag(2),
            ag(3),
            w(1),
            w(2),
            num(Some(m.us_per_tick()), 0),
            num(rest_us(m), 0),
            num(s.agent_max_us[1], 0),
            format!("{}/{}", s.nodes_with_stats, s.nodes),
        ]);
    }
    out.push_str(&t.render());

    out.push_str(
        "\ntraffic per tick (all processes; DDS samples and their CDR bytes) and resources (CPU = user + sys over the whole process life, start-up included)\n",
    );
    let mut t = Table::new(&[
        "scenario",
        "msgs out",
        "msgs in",
        "kB out",
        "kB in",
        "world CPU s",
        "world MiB",
        "agent CPU s",
        "max",
        "agent MiB",
        "max",
        "CPU us/tick",
    ]);
    for r in rows {
        let Some(m) = r.measured() else {
            t.row(vec![r.name.clone(), "n/a".into()]);
            continue;
        };
        let s = &m.stats;
        let (cpu, rss) = agent_usage(m);
        let total_cpu = m.world.map(|u| u.cpu_s).unwrap_or(0.0) + cpu.iter().sum::<f64>();
        t.row(vec![
            r.name.clone(),
            num(s.published_per_tick, 1),
            num(s.received_per_tick, 1),
            num(s.published_bytes_per_tick.map(|b| b / 1e3), 2),
            num(s.received_bytes_per_tick.map(|b| b / 1e3), 2),
            num(m.world.map(|u| u.cpu_s), 2),
            num(m.world.map(|u| mib(u.max_rss_kib)), 1),
            num(mean(&cpu), 2),
            num(max(&cpu), 2),
            num(mean(&rss), 1),
            num(max(&rss), 1),
            sig(Some(1e6 * total_cpu / m.ticks as f64)),
        ]);
    }
    out.push_str(&t.render());
    for r in rows {
        if let Some(Err(e)) = &r.dist {
            out.push_str(&format!("{} FAILED: {e}\n", r.name));
        }
    }
    out
}

/// "cost per tick N0 -> N1 agents: xK (grows like N^e)" for consecutive lattice rows.
fn growth(rows: &[Row], cost: impl Fn(&Row) -> Option<f64>, what: &str) -> String {
    let lattice: Vec<(usize, f64)> = rows
        .iter()
        .filter(|r| r.name.starts_with("lattice"))
        .filter_map(|r| Some((r.agents, cost(r)?)))
        .collect();
    let mut out = String::new();
    let parts: Vec<String> = lattice
        .windows(2)
        .filter(|p| p[1].0 != p[0].0)
        .map(|p| {
            let ((n0, c0), (n1, c1)) = (p[0], p[1]);
            format!(
                "{n0}->{n1} x{:.1} (N^{:.2})",
                c1 / c0,
                exponent(n0, c0, n1, c1)
            )
        })
        .collect();
    if !parts.is_empty() {
        out.push_str(&format!("  {what} cost per tick: {}\n", parts.join(", ")));
    }
    out
}

fn to_json(
    rows: &[Row],
    reference: Option<&Reference>,
    reference_error: Option<&str>,
    distributed: bool,
    domain: u16,
    seed: u64,
    placement: &str,
) -> Value {
    let opt = |x: Option<f64>| {
        x.filter(|v| v.is_finite())
            .map_or(Value::Null, |v| json!(v))
    };
    let scenarios: Vec<Value> = rows
        .iter()
        .map(|r| {
            let ip = &r.in_process;
            let d = match &r.dist {
                None => Value::Null,
                Some(Err(e)) => json!({"error": e}),
                Some(Ok(m)) => {
                    let s = &m.stats;
                    let phases = |names: &[&str], v: &[Option<f64>]| -> Value {
                        names
                            .iter()
                            .zip(v)
                            .map(|(n, x)| (n.to_string(), opt(*x)))
                            .collect::<serde_json::Map<_, _>>()
                            .into()
                    };
                    let (cpu, rss) = agent_usage(m);
                    json!({
                        "ticks": m.ticks,
                        "wall_s": m.wall_s,
                        "ticks_per_s": m.ticks_per_s(),
                        "ticks_per_s_runs": r.rates,
                        "ticks_per_s_second_half": opt(s.second_half_ticks_per_s),
                        "us_per_tick": m.us_per_tick(),
                        "real_time_factor": m.ticks_per_s() * r.control_period,
                        "in_process_over_distributed": ip.ticks_per_s() / m.ticks_per_s(),
                        "tick_over_3_hops": opt(reference.map(|p| m.us_per_tick() / p.three_hops_us())),
                        "startup_s": opt(m.startup_s),
                        "total_s": m.total_s,
                        "stats_lines": s.nodes_with_stats,
                        "processes": s.nodes,
                        "rest_us_per_tick": opt(rest_us(m)),
                        "latency_us_per_tick": {
                            "world": phases(&stats::WORLD_PHASES, &s.world_us),
                            "agents_mean": phases(&stats::AGENT_PHASES, &s.agent_us),
                            "agents_max": phases(&stats::AGENT_PHASES, &s.agent_max_us),
                        },
                        "per_tick": {
                            "published": opt(s.published_per_tick),
                            "received": opt(s.received_per_tick),
                            "published_bytes": opt(s.published_bytes_per_tick),
                            "received_bytes": opt(s.received_bytes_per_tick),
                        },
                        "world_process": m.world.map(|u| json!({"cpu_s": u.cpu_s, "max_rss_kib": u.max_rss_kib})),
                        "agent_processes": m.agents.iter().map(|u| u.map(|u| json!({"cpu_s": u.cpu_s, "max_rss_kib": u.max_rss_kib}))).collect::<Vec<_>>(),
                        "agent_cpu_s_mean": opt(mean(&cpu)),
                        "agent_cpu_s_max": opt(max(&cpu)),
                        "agent_max_rss_mib_mean": opt(mean(&rss)),
                        "agent_max_rss_mib_max": opt(max(&rss)),
                    })
                }
            };
            json!({
                "scenario": r.name,
                "agents": r.agents,
                "control_period_s": r.control_period,
                "in_process": {
                    "ticks": ip.ticks, "wall_s": ip.wall_s, "ticks_per_s": ip.ticks_per_s(),
                    "us_per_tick": ip.us_per_tick(),
                    "real_time_factor": ip.ticks_per_s() * r.control_period,
                },
                "distributed": d,
            })
        })
        .collect();
    let reference = match (reference, reference_error) {
        (Some(p), _) => json!({
            "message": "formation_msgs/AgentState", "round_trips": p.count,
            "discovery_s": p.discovery_s,
            "rtt_us": {"p50": p.rtt_p50, "p90": p.rtt_p90, "p99": p.rtt_p99},
            "one_hop_us": {"p50": p.rtt_p50 / 2.0, "p99": p.rtt_p99 / 2.0},
            "three_hops_us": p.three_hops_us(),
        }),
        (None, Some(e)) => json!({"error": e}),
        (None, None) => Value::Null,
    };
    json!({
        "cores": std::thread::available_parallelism().map_or(0, |n| n.get()),
        "distributed": distributed,
        "domain": distributed.then_some(domain),
        "lattice_seed": seed,
        "placement": distributed.then_some(placement),
        "dds_reference": reference,
        "scenarios": scenarios,
    })
}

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
