//! `formation bench` end to end, small: the paper scenario shortened to 2 s (200 ticks) and a
//! 4-agent lattice, two lockstep runs each, a short DDS reference and the realtime check, in a
//! private network namespace. What it checks is the shape and sanity of what the bench
//! reports (docs/benchmarks.md), never a speed: every run completed, the median run is one of
//! the runs, the counts are the ones asked for, every process's CPU time and RSS were read.

use formation_tests::*;
use std::time::Duration;

#[test]
fn a_small_bench_reports_every_run_and_the_median_one() {
    let dir = scratch("bench");
    let paper = paper_with_t_final(&dir, 2.0);
    let json = dir.join("bench.json");
    let mut c = netns(&bin("formation"));
    c.arg("bench")
        .arg("--paper")
        .arg(&paper)
        .args([
            "--agents", "4", "--ticks", "30", "--runs", "2", "--pings", "100",
        ])
        .args([
            "--seconds",
            "0.2",
            "--startup-timeout",
            "30",
            "--domain",
            "4",
        ])
        .arg("--json")
        .arg(&json)
        .arg("--work-dir")
        .arg(dir.join("work"));
    let o = run_bounded(&mut c, Duration::from_secs(180), "formation bench");
    assert!(o.status.success(), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for table in [
        "DDS reference (",
        "throughput (",
        "latency split (",
        "traffic per tick (",
    ] {
        assert!(stdout.contains(table), "no {table:?} table:\n{stdout}");
    }
    assert!(
        stdout.contains("the run of median ticks/s of 2"),
        "{stdout}"
    );

    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["dds_reference"]["round_trips"], 100, "{doc:#}");
    let scenarios = doc["scenarios"].as_array().unwrap();
    let names: Vec<&str> = scenarios
        .iter()
        .map(|s| s["scenario"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["paper", "lattice4"]);
    for (s, ticks) in scenarios.iter().zip([200, 30]) {
        let d = &s["distributed"];
        assert_eq!(d["ticks"], ticks, "{d:#}");
        let runs: Vec<f64> = d["ticks_per_s_runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(runs.len(), 2, "{d:#}");
        assert!(runs.iter().all(|&r| r > 0.0), "{runs:?}");
        // Of two runs the median is the slower one.
        let median = d["ticks_per_s"].as_f64().unwrap();
        assert_eq!(median, runs[0].min(runs[1]), "{d:#}");
        assert_eq!(d["processes"], 5, "{d:#}");
        assert_eq!(
            d["stats_lines"], 5,
            "every node printed its STATS line: {d:#}"
        );
        let agents = d["agent_processes"].as_array().unwrap();
        assert_eq!(agents.len(), 4);
        for a in agents {
            assert!(a["cpu_s"].as_f64().unwrap() > 0.0, "{a}");
            assert!(a["max_rss_kib"].as_u64().unwrap() > 1024, "{a}");
        }
        assert!(d["per_tick"]["published"].as_f64().unwrap() > 0.0, "{d:#}");
        assert!(
            d["ticks_per_s_second_half"].as_f64().unwrap() > 0.0,
            "{d:#}"
        );
    }

    let rt = &doc["realtime_paper"];
    assert_eq!(rt["ticks"], 200, "{rt:#}");
    assert!(rt["all_specs_held"].is_boolean(), "{rt:#}");
    // On the wall clock at 100 Hz: 200 ticks take about 2 s, however fast the machine.
    let wall = rt["wall_s"].as_f64().unwrap();
    assert!((1.9..4.0).contains(&wall), "{rt:#}");
    let agents = rt["agents"].as_array().unwrap();
    assert_eq!(agents.len(), 4);
    for a in agents {
        let cpu = a["cpu_percent"].as_f64().unwrap();
        assert!(cpu > 0.0 && cpu < 100.0, "{a}");
        assert!(a["max_rss_mib"].as_f64().unwrap() > 1.0, "{a}");
    }
}

/// `formation bench --loops`: the ping-pong on the nodes' poll loop and on tokio, round by
/// round, each round a full set of round trips (docs/decisions/0001-poll-loop.md). Checks the
/// shape of the comparison, never which loop is faster.
#[test]
fn the_event_loop_comparison_measures_both_loops_every_round() {
    let dir = scratch("bench-loops");
    let mut c = netns(&bin("formation"));
    c.args(["bench", "--loops", "2", "--pings", "100", "--domain", "5"])
        .arg("--work-dir")
        .arg(dir.join("work"));
    let o = run_bounded(&mut c, Duration::from_secs(120), "formation bench --loops");
    assert!(o.status.success(), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    for name in ["mio poll loop (the nodes)", "tokio + ros2-client async"] {
        let rounds: Vec<Vec<f64>> = stdout
            .lines()
            .filter(|l| l.starts_with(name) && !l.contains("median"))
            .map(|l| {
                l[name.len()..]
                    .split_whitespace()
                    .map(|x| x.parse().unwrap())
                    .collect()
            })
            .collect();
        assert_eq!(rounds.len(), 2, "{name}: one row per round:\n{stdout}");
        for (k, r) in rounds.iter().enumerate() {
            // round, p50, p90, p99: quantiles of real round trips, in order
            assert_eq!(r[0], (k + 1) as f64, "{stdout}");
            assert!(r[1] > 0.0 && r[1] <= r[2] && r[2] <= r[3], "{stdout}");
        }
        assert!(
            stdout.contains(&format!("{name}: median of the round medians")),
            "{stdout}"
        );
    }
}
