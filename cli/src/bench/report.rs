//! What `formation bench` prints and writes: the tables, the growth of costs with N, and the
//! JSON report, from the measured runs.

use super::*;

pub(super) fn median_run(runs: Vec<dist::Measured>) -> Option<(dist::Measured, Vec<f64>)> {
    let rates: Vec<f64> = runs.iter().map(|m| m.ticks_per_s()).collect();
    let mut order: Vec<usize> = (0..runs.len()).collect();
    order.sort_by(|&x, &y| rates[x].total_cmp(&rates[y]));
    let pick = *order.get(order.len().checked_sub(1)? / 2)?;
    let m = runs.into_iter().nth(pick)?;
    Some((m, rates))
}

/// "LO-HI" of a row's runs' ticks/s ("-" for fewer than two).
pub(super) fn rate_range(rates: &[f64]) -> String {
    match span(rates, |x| sig(Some(x))) {
        Some(r) if rates.len() > 1 => r,
        _ => "-".into(),
    }
}

/// "LO-HI" of `v`, each end formatted by `fmt`; `None` for no values.
pub(super) fn span(v: &[f64], fmt: impl Fn(f64) -> String) -> Option<String> {
    Some(format!("{}-{}", fmt(min(v)?), fmt(max(v)?)))
}

/// A distributed run's measurement, or why it failed (said on stderr); `None`: interrupted.
pub(super) fn judged(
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
pub(super) fn stopped(work: &std::path::Path) -> i32 {
    eprintln!(
        "bench: interrupted; every process stopped; logs in {}",
        work.display()
    );
    ros_shell::process::exit::INTERRUPTED
}

pub(super) fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

pub(super) fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

pub(super) fn max(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::max)
}

pub(super) fn min(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::min)
}

/// (CPU seconds, peak RSS MiB) of each agent process that was reaped.
pub(super) fn agent_usage(m: &dist::Measured) -> (Vec<f64>, Vec<f64>) {
    m.agents
        .iter()
        .flatten()
        .map(|u| (u.cpu_s, mib(u.max_rss_kib)))
        .unzip()
}

/// The part of a tick not spent computing on its critical path: the tick minus the world's
/// publish and physics and the agents' mean terms and u phases (DDS transit, waiting for a
/// core, the DDS threads' work).
pub(super) fn rest_us(m: &dist::Measured) -> Option<f64> {
    let s = &m.stats;
    Some(m.us_per_tick() - s.world_us[0]? - s.world_us[2]? - s.agent_us[1]? - s.agent_us[3]?)
}

/// Growth exponent of the cost per tick between two sizes.
pub(super) fn exponent(n0: usize, c0: f64, n1: usize, c1: f64) -> f64 {
    (c1 / c0).ln() / (n1 as f64 / n0 as f64).ln()
}

/// Every table of the output; `runs`: the distributed runs asked for per scenario.
pub(super) fn report(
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
pub(super) fn growth(rows: &[Row], cost: impl Fn(&Row) -> Option<f64>, what: &str) -> String {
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

pub(super) fn to_json(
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
