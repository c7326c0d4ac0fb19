//! The campaign: many generated scenarios, each run in several configurations, to measure what
//! holds at the rate the system really runs (`formation campaign`).
//!
//! Configurations ([`Config`]):
//! * `ct`: the continuous-time reference (Theorem 1 at every stage of an adaptive integrator,
//!   [`crate::reference`]): what the paper proves things about;
//! * `paper`, `safe`: the sampled system at the scenario's control rate, with Theorem 1 as
//!   printed or with the safety layer; `_delay` adds one control period of delay on the
//!   gradient terms the agents exchange; `_bounds` gives every agent actuator bounds of 4 g
//!   ([`crate::generate::bound_actuators`]).
//!
//! A run stops at its first safety violation (its time is what is reported).

use crate::generate::{self, Spec};
use crate::monitor::Spec as SafetySpec;
use crate::reference;
use crate::scenario::{Law, Scenario};
use crate::sim::Agents;
use crate::summary::{classify, Ending};
use crate::world::World;
use serde::Serialize;
use std::time::Instant;

/// Actuator bounds of the `_bounds` configurations [g].
pub const BOUNDS_G: f64 = 4.0;

/// One way of running a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Config {
    /// The continuous-time reference.
    Reference,
    /// The sampled system.
    Sampled {
        law: Law,
        /// Control periods of delay on the exchanged gradient terms.
        term_delay: usize,
        /// Actuator bounds of [`BOUNDS_G`] on every agent.
        bounded: bool,
    },
}

impl Config {
    /// `ct`, or `<law>[_delay][_bounds]`.
    pub fn name(&self) -> String {
        match *self {
            Config::Reference => "ct".into(),
            Config::Sampled {
                law,
                term_delay,
                bounded,
            } => {
                let mut n = law.as_str().to_string();
                if term_delay > 0 {
                    n.push_str("_delay");
                }
                if bounded {
                    n.push_str("_bounds");
                }
                n
            }
        }
    }

    /// Parses what [`Config::name`] writes.
    pub fn parse(text: &str) -> Result<Config, String> {
        if text == "ct" {
            return Ok(Config::Reference);
        }
        let mut parts = text.split('_');
        let law = match parts.next() {
            Some("paper") => Law::Paper,
            Some("safe") => Law::Safe,
            _ => return Err(Self::bad(text)),
        };
        let (mut term_delay, mut bounded) = (0, false);
        for p in parts {
            match p {
                "delay" if term_delay == 0 && !bounded => term_delay = 1,
                "bounds" if !bounded => bounded = true,
                _ => return Err(Self::bad(text)),
            }
        }
        Ok(Config::Sampled {
            law,
            term_delay,
            bounded,
        })
    }

    fn bad(text: &str) -> String {
        format!(
            "unknown configuration {text:?}: ct, or paper / safe followed by _delay and/or \
             _bounds (paper_delay, safe_bounds, safe_delay_bounds)"
        )
    }

    /// The default set: the reference, and both laws plain, delayed and bounded.
    pub fn defaults() -> Vec<Config> {
        [
            "ct",
            "paper",
            "safe",
            "paper_delay",
            "safe_delay",
            "paper_bounds",
            "safe_bounds",
        ]
        .iter()
        .filter_map(|n| Config::parse(n).ok())
        .collect()
    }
}

/// The result of one scenario in one configuration.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunResult {
    pub seed: u64,
    pub config: String,
    pub kappa: f64,
    pub scenario: String,
    pub agents: usize,
    pub obstacles: usize,
    pub edges: usize,
    /// No safety spec violated.
    pub safe: bool,
    /// The first violated spec and when.
    pub first_violation: Option<Violation>,
    pub converged: bool,
    /// `converged`, `stalled`, `not_settled`, `violated` (stopped at the violation) or `failed`
    /// (the reference integrator gave up).
    pub status: String,
    pub max_final_error: f64,
    pub max_control_norm: f64,
    /// Agent-ticks where the safety layer changed u, could not certify, or a bound clipped it.
    pub layer_acted: u64,
    pub layer_uncertified: u64,
    pub saturated: u64,
    /// Agent-ticks where the world had to clip a commanded wrench to the actuator bounds
    /// (0: the controllers never commanded more than the bodies can give).
    pub world_clipped: u64,
    /// Smallest margin of each safety spec (`agent_collision`, `obstacle_collision`,
    /// `workspace_boundary`, `connectivity`, `singularity`; null: nothing to measure).
    pub min_margins: Vec<Option<f64>>,
    pub wall_s: f64,
    /// Why the reference integrator gave up, if it did.
    pub failure: Option<String>,
}

/// A violated spec and its time.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Violation {
    pub spec: String,
    pub t: f64,
    pub at: String,
}

/// The scenario of `seed` under `spec` at `kappa`.
pub fn scenario(spec: &Spec, kappa: f64, seed: u64) -> Result<Scenario, generate::GenerateError> {
    generate::random(
        &Spec {
            kappa,
            ..spec.clone()
        },
        seed,
    )
}

/// Runs `s` (generated from `seed`) in configuration `config`.
pub fn run(s: &Scenario, seed: u64, config: Config) -> RunResult {
    let start = Instant::now();
    let mut r = match config {
        Config::Reference => run_reference(s),
        Config::Sampled {
            law,
            term_delay,
            bounded,
        } => {
            let mut s = Scenario { law, ..s.clone() };
            if bounded {
                generate::bound_actuators(&mut s, BOUNDS_G);
            }
            run_sampled(&s, term_delay)
        }
    };
    r.seed = seed;
    r.config = config.name();
    r.kappa = s.kappa;
    r.scenario = s.name.clone();
    r.agents = s.agents.len();
    r.obstacles = s.obstacles.len();
    r.edges = s.edges.len();
    r.wall_s = start.elapsed().as_secs_f64();
    r
}

fn blank() -> RunResult {
    RunResult {
        seed: 0,
        config: String::new(),
        kappa: 0.0,
        scenario: String::new(),
        agents: 0,
        obstacles: 0,
        edges: 0,
        safe: true,
        first_violation: None,
        converged: false,
        status: String::new(),
        max_final_error: f64::NAN,
        max_control_norm: 0.0,
        layer_acted: 0,
        layer_uncertified: 0,
        saturated: 0,
        world_clipped: 0,
        min_margins: Vec::new(),
        wall_s: 0.0,
        failure: None,
    }
}

fn judge(
    r: &mut RunResult,
    s: &Scenario,
    monitor: &crate::monitor::SpecMonitor,
    errors: &[f64],
    speed: f64,
) {
    r.min_margins = SafetySpec::ALL
        .iter()
        .map(|k| Some(monitor.worst.get(*k).value).filter(|v| v.is_finite()))
        .collect();
    r.first_violation = monitor.violations.first().map(|v| Violation {
        spec: v.spec.key().into(),
        t: v.t,
        at: v.at.clone(),
    });
    r.safe = r.first_violation.is_none();
    let last = errors.last().copied().unwrap_or(f64::NAN);
    r.max_final_error = last;
    if !r.safe {
        r.status = "violated".into();
        return;
    }
    let c = classify(&Ending {
        tolerance: s.tolerance,
        t_final: s.t_final,
        error_history: errors,
        formation_held: last < s.tolerance,
        max_final_error: last,
        max_final_speed: speed,
        all_safe: true,
    });
    r.converged = c.converged;
    r.status = c.status;
}

fn run_sampled(s: &Scenario, term_delay: usize) -> RunResult {
    let mut agents = Agents::new(s).with_term_delay(term_delay);
    let mut w = World::new(s).without_recording();
    while !w.done() {
        let c = agents.controls(&w);
        if w.step_with(&c.u, &c.potentials).is_err() || !w.monitor().violations.is_empty() {
            break;
        }
    }
    let mut r = blank();
    let speed = w.states().iter().map(|st| st.v.norm()).fold(0.0, f64::max);
    judge(&mut r, s, w.monitor(), w.error_history(), speed);
    r.max_control_norm = w
        .stats()
        .iter()
        .map(|a| a.max_control_norm)
        .fold(0.0, f64::max);
    r.world_clipped = w.stats().iter().map(|a| a.clipped_ticks).sum();
    let log = agents.into_log();
    let summary = log.summary(s);
    r.layer_acted = summary.acted_ticks;
    r.layer_uncertified = summary.uncertified_ticks;
    r.saturated = summary.saturated_ticks;
    r
}

fn run_reference(s: &Scenario) -> RunResult {
    let out = reference::run(s, &reference::Options::default());
    let mut r = blank();
    let speed = out
        .final_states
        .iter()
        .map(|st| st.v.norm())
        .fold(0.0, f64::max);
    judge(&mut r, s, &out.monitor, &out.error_history, speed);
    r.max_control_norm = out.max_control_norm;
    if let Some(f) = out.failure {
        // Not resolved by the integrator: neither safe nor unsafe is known (the crossing it
        // reports is in `failure`).
        r.status = "failed".into();
        r.converged = false;
        r.safe = false;
        r.first_violation = None;
        r.failure = Some(f);
    }
    r
}

/// One configuration's figures over every seed run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Aggregate {
    pub config: String,
    pub kappa: f64,
    pub runs: usize,
    pub safe: f64,
    pub converged: f64,
    pub stalled: f64,
    pub not_settled: f64,
    /// Runs where the reference integrator gave up.
    pub failed: usize,
    /// Median and earliest time of the first violation over the unsafe runs [s].
    pub first_violation_median: Option<f64>,
    pub first_violation_min: Option<f64>,
    /// Median and largest |u| over the runs.
    pub max_control_norm_median: f64,
    pub max_control_norm_max: f64,
    /// Fraction of runs where the layer acted at all, and its agent-ticks in all.
    pub layer_acted_runs: f64,
    pub layer_acted_ticks: u64,
    pub layer_uncertified_ticks: u64,
    pub saturated_ticks: u64,
    /// Violations by spec.
    pub violations: std::collections::BTreeMap<String, usize>,
    pub wall_s: f64,
    /// The comparison with the continuous-time reference on the seeds where it is trusted
    /// (`ct` ran and did not fail): how many such seeds, and the converged fraction of this
    /// configuration and of the reference on them (`None` without a `ct` run).
    pub paired_runs: usize,
    pub converged_paired: Option<f64>,
    pub ct_converged_paired: Option<f64>,
}

/// The median of `v` (`None` when empty; the mean of the middle two for an even count).
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// The figures of each (configuration, kappa) pair present in `results`, in first-seen order.
pub fn aggregate(results: &[RunResult]) -> Vec<Aggregate> {
    let mut keys: Vec<(String, f64)> = Vec::new();
    for r in results {
        if !keys.iter().any(|(c, k)| *c == r.config && *k == r.kappa) {
            keys.push((r.config.clone(), r.kappa));
        }
    }
    keys.into_iter()
        .map(|(config, kappa)| {
            let rs: Vec<&RunResult> = results
                .iter()
                .filter(|r| r.config == config && r.kappa == kappa)
                .collect();
            let n = rs.len().max(1) as f64;
            let frac =
                |f: &dyn Fn(&RunResult) -> bool| rs.iter().filter(|r| f(r)).count() as f64 / n;
            let firsts: Vec<f64> = rs
                .iter()
                .filter_map(|r| r.first_violation.as_ref().map(|v| v.t))
                .collect();
            let mut violations = std::collections::BTreeMap::new();
            for r in &rs {
                if let Some(v) = &r.first_violation {
                    *violations.entry(v.spec.clone()).or_insert(0) += 1;
                }
            }
            let u: Vec<f64> = rs.iter().map(|r| r.max_control_norm).collect();
            let reference = |r: &RunResult| {
                results.iter().find(|c| {
                    c.config == "ct"
                        && c.seed == r.seed
                        && c.kappa == r.kappa
                        && c.failure.is_none()
                })
            };
            let pairs: Vec<(&RunResult, &RunResult)> = rs
                .iter()
                .filter_map(|r| reference(r).map(|c| (*r, c)))
                .collect();
            let share = |f: &dyn Fn(&(&RunResult, &RunResult)) -> bool| {
                (!pairs.is_empty())
                    .then(|| pairs.iter().filter(|p| f(p)).count() as f64 / pairs.len() as f64)
            };
            Aggregate {
                paired_runs: pairs.len(),
                converged_paired: share(&|p| p.0.converged),
                ct_converged_paired: share(&|p| p.1.converged),
                runs: rs.len(),
                safe: frac(&|r| r.safe),
                converged: frac(&|r| r.converged),
                stalled: frac(&|r| r.status == "stalled"),
                not_settled: frac(&|r| r.status == "not_settled"),
                failed: rs.iter().filter(|r| r.failure.is_some()).count(),
                first_violation_median: median(firsts.clone()),
                first_violation_min: firsts.iter().copied().reduce(f64::min),
                max_control_norm_median: median(u.clone()).unwrap_or(0.0),
                max_control_norm_max: u.iter().copied().fold(0.0, f64::max),
                layer_acted_runs: frac(&|r| r.layer_acted > 0),
                layer_acted_ticks: rs.iter().map(|r| r.layer_acted).sum(),
                layer_uncertified_ticks: rs.iter().map(|r| r.layer_uncertified).sum(),
                saturated_ticks: rs.iter().map(|r| r.saturated).sum(),
                violations,
                wall_s: rs.iter().map(|r| r.wall_s).sum(),
                config,
                kappa,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_names_round_trip() {
        for c in Config::defaults() {
            assert_eq!(Config::parse(&c.name()), Ok(c));
        }
        assert!(Config::parse("safe_delay_bounds").is_ok());
        for bad in [
            "",
            "safe_bounds_delay",
            "safe_delay_delay",
            "qp",
            "ct_delay",
        ] {
            assert!(Config::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn median_of_odd_and_even() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(vec![]), None);
    }
}
