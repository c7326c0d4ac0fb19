//! `formation campaign`: many generated scenarios (`formation generate`), each in several
//! configurations (`formation_core::campaign`), in-process on every core. Prints a table per
//! configuration, writes `DIR/campaign.json` (settings, figures, every run) and draws
//! `DIR/campaign.png`; the scenario of every run the safety layer did not keep safe goes to
//! `DIR/unsafe/` to be replayed with `formation simulate`.

use crate::generate::SpecArgs;
use anyhow::{bail, Context, Result};
use clap::Args;
use formation_core::campaign::{self, Aggregate, Config, RunResult};
use formation_core::scenario::Law;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use ros_shell::process::exit;
use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// Arguments of `formation campaign`.
#[derive(Debug, Args)]
pub struct CampaignArgs {
    /// Number of seeds (scenarios), starting at --first-seed.
    #[arg(long, default_value_t = 100)]
    pub seeds: u64,
    /// The first seed.
    #[arg(long, default_value_t = 0)]
    pub first_seed: u64,
    #[command(flatten)]
    pub spec: SpecArgs,
    /// Values of kappa to run every seed at (comma-separated; the scenario default is 2).
    #[arg(long, default_value = "2", value_delimiter = ',')]
    pub kappa: Vec<f64>,
    /// Configurations (comma-separated): ct (continuous-time reference), paper, safe, and
    /// either with _delay (one control period on the exchanged terms) and/or _bounds (4 g).
    #[arg(long, default_value = "ct,paper,safe,paper_delay,safe_delay,paper_bounds,safe_bounds", value_delimiter = ',', value_parser = Config::parse)]
    pub configs: Vec<Config>,
    /// Override the safety layer's decay rate (controller.safety.decay) in every scenario.
    #[arg(long)]
    pub decay: Option<f64>,
    /// Override the braking deceleration [m/s^2] of agents without max_force.
    #[arg(long)]
    pub braking: Option<f64>,
    /// Override the angular braking [rad/s^2] of agents without max_torque.
    #[arg(long)]
    pub angular_braking: Option<f64>,
    /// Worker threads (default: every core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "out/campaign")]
    pub out: PathBuf,
    /// No progress output.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs the campaign. Exit 0 when every `safe*` run kept every safety spec, 1 when one did not,
/// 2 on bad input.
pub fn run(a: CampaignArgs) -> Result<i32> {
    if a.seeds == 0 {
        bail!("--seeds 0: nothing to run");
    }
    if a.kappa.iter().any(|k| !(k.is_finite() && *k > 0.0)) {
        bail!(
            "--kappa {:?}: every value must be a positive number",
            a.kappa
        );
    }
    if a.configs.is_empty() {
        bail!("--configs: name at least one configuration");
    }
    // The settings are checked once, before any thread starts.
    let spec = a.spec.spec(1.0);
    formation_core::generate::random(&spec, a.first_seed)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create output folder {}", a.out.display()))?;
    let jobs: Vec<(u64, f64)> = (a.first_seed..a.first_seed + a.seeds)
        .flat_map(|seed| a.kappa.iter().map(move |k| (seed, *k)))
        .collect();
    let threads = a
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, 64);
    let bar = progress(jobs.len() as u64, a.quiet);
    let start = Instant::now();
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let results: Mutex<Vec<RunResult>> = Mutex::new(Vec::new());
    let skipped: Mutex<Vec<String>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                if k >= jobs.len() || stop.load(Ordering::SeqCst) {
                    break;
                }
                let (seed, kappa) = jobs[k];
                match campaign::scenario(&spec, kappa, seed) {
                    Ok(mut s) => {
                        if let Some(v) = a.decay {
                            s.safety.decay = v;
                        }
                        if let Some(v) = a.braking {
                            s.safety.braking = v;
                        }
                        if let Some(v) = a.angular_braking {
                            s.safety.angular_braking = v;
                        }
                        for c in &a.configs {
                            let r = campaign::run(&s, seed, *c);
                            if is_safe_law(&r) && !r.safe {
                                save_unsafe(&a.out, &s, &r);
                            }
                            lock(&results).push(r);
                        }
                    }
                    Err(e) => lock(&skipped).push(format!("seed {seed} (kappa {kappa}): {e}")),
                }
                if let Some(b) = &bar {
                    b.inc(1);
                    b.set_message(status_line(&lock(&results)));
                }
            });
        }
    });
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let mut results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    let order = |c: &str| {
        a.configs
            .iter()
            .position(|x| x.name() == c)
            .unwrap_or(usize::MAX)
    };
    results.sort_by(|x, y| {
        x.seed
            .cmp(&y.seed)
            .then(x.kappa.total_cmp(&y.kappa))
            .then(order(&x.config).cmp(&order(&y.config)))
    });
    let wall = start.elapsed().as_secs_f64();
    let aggregates = campaign::aggregate(&results);
    let skipped = skipped.into_inner().unwrap_or_else(|e| e.into_inner());
    let table = table(&aggregates, &results, wall, threads, &skipped);
    print!("{table}");
    let json = serde_json::json!({
        "settings": {
            "seeds": a.seeds, "first_seed": a.first_seed,
            "agents": a.spec.agents, "obstacles": a.spec.obstacles,
            "graphs": a.spec.graph.iter().map(|g| g.as_str()).collect::<Vec<_>>(),
            "placements": a.spec.placement.iter().map(|p| p.as_str()).collect::<Vec<_>>(),
            "heterogeneous": a.spec.heterogeneous, "t_final": a.spec.t_final,
            "control_period": a.spec.control_period, "kappa": a.kappa,
            "configs": a.configs.iter().map(|c| c.name()).collect::<Vec<_>>(),
            "bounds_g": campaign::BOUNDS_G, "threads": threads, "wall_s": wall,
        },
        "skipped": skipped,
        "aggregates": aggregates,
        "runs": results,
    });
    let path = a.out.join("campaign.json");
    std::fs::write(&path, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    std::fs::write(a.out.join("campaign.txt"), &table)
        .with_context(|| format!("cannot write {}", a.out.join("campaign.txt").display()))?;
    match formation_plots::campaign::draw(&a.out, &aggregates) {
        Ok(files) => {
            if !a.quiet {
                let names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
                println!("wrote {}, {}", path.display(), names.join(", "));
            }
        }
        Err(e) => eprintln!("warning: no campaign figure: {e:#}"),
    }
    let unsafe_runs = results.iter().filter(|r| is_safe_law(r) && !r.safe).count();
    Ok(if unsafe_runs > 0 {
        exit::SPEC_VIOLATED
    } else {
        exit::OK
    })
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// A run of a configuration with the safety layer on.
fn is_safe_law(r: &RunResult) -> bool {
    r.config.starts_with(Law::Safe.as_str())
}

/// Writes the scenario of an unsafe run with the layer on, so that it can be replayed.
fn save_unsafe(out: &Path, s: &formation_core::Scenario, r: &RunResult) {
    let dir = out.join("unsafe");
    let file = dir.join(format!("{}_kappa{}_seed{}.yaml", r.config, r.kappa, r.seed));
    let mut s = s.clone();
    s.law = Law::Safe;
    if r.config.contains("bounds") {
        formation_core::generate::bound_actuators(&mut s, campaign::BOUNDS_G);
    }
    let text = format!(
        "# campaign run {} (seed {}, kappa {}) violated {:?}\n{}",
        r.config,
        r.seed,
        r.kappa,
        r.first_violation,
        s.to_yaml()
    );
    if let Err(e) = std::fs::create_dir_all(&dir).and_then(|()| std::fs::write(&file, text)) {
        eprintln!("warning: cannot write {}: {e}", file.display());
    }
}

fn progress(total: u64, quiet: bool) -> Option<ProgressBar> {
    (!quiet && std::io::stderr().is_terminal()).then(|| {
        let b = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        b.set_style(
            ProgressStyle::with_template(
                "campaign [{bar:28.cyan/blue}] {pos}/{len} scenarios  eta {eta:<4} {msg}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b
    })
}

fn status_line(results: &[RunResult]) -> String {
    let unsafe_layer = results.iter().filter(|r| is_safe_law(r) && !r.safe).count();
    let unsafe_paper = results
        .iter()
        .filter(|r| r.config.starts_with("paper") && !r.safe)
        .count();
    format!("unsafe: layer {unsafe_layer}, paper law {unsafe_paper}")
}

fn pct(v: f64) -> String {
    format!("{:.1}%", 100.0 * v)
}

/// The printed report.
fn table(
    aggs: &[Aggregate],
    results: &[RunResult],
    wall: f64,
    threads: usize,
    skipped: &[String],
) -> String {
    let mut o = String::new();
    let seeds: std::collections::BTreeSet<u64> = results.iter().map(|r| r.seed).collect();
    let _ = writeln!(
        o,
        "campaign: {} scenarios, {} runs in {:.1} s on {threads} thread(s)\n",
        seeds.len(),
        results.len(),
        wall
    );
    let _ = writeln!(
        o,
        "  {:<18} {:>5} {:>5} {:>7} {:>9} {:>8} {:>8} {:>16} {:>10} {:>10} {:>9} {:>8} {:>16}",
        "config",
        "kappa",
        "runs",
        "safe",
        "converged",
        "stalled",
        "unsettl.",
        "1st violation",
        "|u| median",
        "|u| max",
        "layer on",
        "uncert.",
        "conv. vs ct"
    );
    for g in aggs {
        let first = match (g.first_violation_min, g.first_violation_median) {
            (Some(lo), Some(med)) => format!("{lo:.2}/{med:.2} s"),
            _ => "-".into(),
        };
        let paired = match (g.converged_paired, g.ct_converged_paired) {
            (Some(a), Some(b)) => format!("{} / {}", pct(a), pct(b)),
            _ => "-".into(),
        };
        let _ = writeln!(
            o,
            "  {:<18} {:>5} {:>5} {:>7} {:>9} {:>8} {:>8} {:>16} {:>10.3e} {:>10.3e} {:>9} {:>8} {:>16}",
            g.config,
            g.kappa,
            g.runs,
            pct(g.safe),
            pct(g.converged),
            pct(g.stalled),
            pct(g.not_settled),
            first,
            g.max_control_norm_median,
            g.max_control_norm_max,
            if g.config.starts_with("safe") {
                pct(g.layer_acted_runs)
            } else {
                "-".into()
            },
            g.layer_uncertified_ticks,
            paired
        );
    }
    let _ = writeln!(
        o,
        "\n  safe: no collision, boundary, connectivity or singularity violation over the run; \
         1st violation: earliest/median time over the unsafe runs;\n  layer on: runs where the \
         safety layer changed u at least once; uncert.: agent-ticks it could not certify (the \
         agent braked);\n  conv. vs ct: converged, this configuration / the continuous-time \
         reference, on the seeds where the reference is trusted (it ran and did not fail)."
    );
    for g in aggs.iter().filter(|g| !g.violations.is_empty()) {
        let v: Vec<String> = g
            .violations
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        let _ = writeln!(
            o,
            "  {} (kappa {}): first violations by spec: {}",
            g.config,
            g.kappa,
            v.join(", ")
        );
    }
    for g in aggs.iter().filter(|g| g.failed > 0) {
        let _ = writeln!(
            o,
            "  {} (kappa {}): the reference could not be trusted on {} of {} run(s) (its Lyapunov \
             function grew, or it crossed a margin the exact solution cannot cross, at every \
             tolerance down to 1e-13): counted neither safe nor converged",
            g.config, g.kappa, g.failed, g.runs
        );
    }
    let bad: Vec<&RunResult> = results
        .iter()
        .filter(|r| is_safe_law(r) && !r.safe)
        .collect();
    if bad.is_empty() {
        let _ = writeln!(
            o,
            "\n  every run with the safety layer kept every safety spec"
        );
    } else {
        let _ = writeln!(
            o,
            "\n  !! {} run(s) WITH THE SAFETY LAYER VIOLATED A SAFETY SPEC (scenarios in unsafe/):",
            bad.len()
        );
        for r in bad.iter().take(20) {
            let _ = writeln!(
                o,
                "  !!   seed {} {} kappa {}: {:?}",
                r.seed, r.config, r.kappa, r.first_violation
            );
        }
    }
    for s in skipped {
        let _ = writeln!(o, "  skipped: {s}");
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_names_unsafe_layer_runs() {
        let mut r = RunResult {
            seed: 7,
            config: "safe".into(),
            kappa: 1.0,
            scenario: "x".into(),
            agents: 3,
            obstacles: 0,
            edges: 2,
            safe: false,
            first_violation: Some(campaign::Violation {
                spec: "agent_collision".into(),
                t: 0.5,
                at: "agents 1-2".into(),
            }),
            converged: false,
            status: "violated".into(),
            max_final_error: 1.0,
            max_control_norm: 10.0,
            layer_acted: 3,
            layer_uncertified: 1,
            saturated: 0,
            world_clipped: 0,
            min_margins: vec![],
            wall_s: 0.1,
            failure: None,
        };
        let t = table(
            &campaign::aggregate(&[r.clone()]),
            &[r.clone()],
            1.0,
            1,
            &[],
        );
        assert!(t.contains("WITH THE SAFETY LAYER VIOLATED"), "{t}");
        r.safe = true;
        r.first_violation = None;
        let t = table(&campaign::aggregate(&[r.clone()]), &[r], 1.0, 1, &[]);
        assert!(t.contains("every run with the safety layer kept"), "{t}");
    }
}
