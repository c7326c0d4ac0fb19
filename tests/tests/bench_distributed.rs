//! Benchmark of the distributed lockstep runtime (ignored by default: it takes a minute or two):
//!
//! ```sh
//! cargo build --release --workspace
//! cargo test --release -p formation_tests --test bench_distributed -- --ignored --nocapture
//! ```
//!
//! For the paper's scenario and for random lattice scenarios of 8, 16 and 32 agents
//! (`formation_core::generate::lattice`, 300 ticks each), it runs `formation launch`
//! (N + 1 processes over DDS, in a private network namespace) and `formation simulate` (one
//! process, no middleware) and prints ticks per second, the per-tick latency, and the start-up
//! time (process start + DDS discovery + handshake). `BENCH_AGENTS=8,16` picks the sizes;
//! `BENCH_JSON=FILE` also writes the figures as JSON.

use formation_tests::*;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

struct Row {
    name: String,
    processes: u64,
    ticks: u64,
    dist_wall: f64,
    startup: f64,
    sim_wall: f64,
}

fn measure(name: &str, scenario: &Path) -> Row {
    let out = scratch(&format!("bench-{name}"));
    let t0 = Instant::now();
    let o = launch(scenario, &out, &["--quiet"], Duration::from_secs(600));
    let total = t0.elapsed().as_secs_f64();
    // 1 = ran, but a short benchmark run need not converge.
    assert!(matches!(o.status.code(), Some(0) | Some(1)), "{}", text(&o));
    let d = summary(&out);
    let sim_out = scratch(&format!("bench-{name}-sim"));
    let so = run_bounded(
        Command::new(bin("formation"))
            .arg("simulate")
            .arg(scenario)
            .arg("--out")
            .arg(&sim_out)
            .arg("--quiet"),
        Duration::from_secs(120),
        "formation simulate",
    );
    assert!(
        matches!(so.status.code(), Some(0) | Some(1)),
        "{}",
        text(&so)
    );
    let s = summary(&sim_out);
    let dist_wall = d["wall_s"].as_f64().unwrap();
    Row {
        name: name.to_string(),
        processes: d["processes"].as_u64().unwrap(),
        ticks: d["ticks"].as_u64().unwrap(),
        dist_wall,
        startup: total - dist_wall,
        sim_wall: s["wall_s"].as_f64().unwrap(),
    }
}

#[test]
#[ignore = "benchmark: run with --ignored --nocapture"]
fn distributed_lockstep_benchmark() {
    let sizes: Vec<usize> = std::env::var("BENCH_AGENTS")
        .unwrap_or_else(|_| "8,16,32".into())
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    let mut rows = vec![measure("paper", &config("paper.yaml"))];
    let dir = scratch("bench-scenarios");
    for n in sizes {
        let mut s = formation_core::generate::lattice(n, 7);
        s.t_final = 300.0 * s.control_period;
        let p = dir.join(format!("lattice{n}.yaml"));
        std::fs::write(&p, s.to_yaml()).unwrap();
        rows.push(measure(&format!("lattice{n}"), &p));
    }
    println!();
    println!(
        "{:<11} {:>9} {:>6} {:>14} {:>14} {:>11} {:>16}",
        "scenario",
        "processes",
        "ticks",
        "lockstep t/s",
        "ms per tick",
        "start-up s",
        "in-process t/s"
    );
    for r in &rows {
        println!(
            "{:<11} {:>9} {:>6} {:>14.0} {:>14.3} {:>11.2} {:>16.0}",
            r.name,
            r.processes,
            r.ticks,
            r.ticks as f64 / r.dist_wall,
            1e3 * r.dist_wall / r.ticks as f64,
            r.startup,
            r.ticks as f64 / r.sim_wall
        );
    }
    if let Ok(path) = std::env::var("BENCH_JSON") {
        let v: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "scenario": r.name, "processes": r.processes, "ticks": r.ticks,
                    "lockstep_ticks_per_s": r.ticks as f64 / r.dist_wall,
                    "lockstep_ms_per_tick": 1e3 * r.dist_wall / r.ticks as f64,
                    "startup_s": r.startup,
                    "in_process_ticks_per_s": r.ticks as f64 / r.sim_wall,
                })
            })
            .collect();
        std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    }
}
