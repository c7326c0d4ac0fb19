//! The shipped scenarios, run in-process: every one holds all six specs and converges, the
//! crossing really crosses and needs its barriers, the printed paper example stalls.

use formation_core::run::{ClockMode, Mode, RunMeta};
use formation_core::scenario::Law;
use formation_core::summary::Summary;
use formation_core::{sim, validate, Scenario, World};

fn load(name: &str) -> Scenario {
    let path = format!("{}/../config/{name}.yaml", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).expect("shipped scenario readable");
    let (s, report) = validate::load(&text, &path).expect("shipped scenario parses");
    if name != "paper_as_printed" {
        assert!(report.is_ok(), "{path}:\n{report}");
    }
    s
}

fn run(s: &Scenario) -> (World, Summary) {
    let (w, log) = sim::run_with(s, sim::Agents::new(s), |_| {});
    let mut summary = Summary::of(
        &w,
        RunMeta {
            mode: Mode::InProcess,
            clock: ClockMode::Lockstep,
            wall_s: 0.0,
            processes: 1,
        },
    );
    summary.safety = Some(log.summary(s));
    (w, summary)
}

/// The scenario under the printed law (no safety layer).
fn as_printed(mut s: Scenario) -> Scenario {
    s.law = Law::Paper;
    s
}

fn assert_all_held(name: &str) -> (World, Summary) {
    assert_held(name, &load(name))
}

fn assert_held(name: &str, s: &Scenario) -> (World, Summary) {
    let (w, sum) = run(s);
    assert!(sum.all_specs_held, "{name}:\n{}", sum.table());
    assert!(
        sum.convergence.converged,
        "{name}: {}",
        sum.convergence.message
    );
    for e in &sum.edges {
        assert!(
            e.final_error < 1e-3,
            "{name}: edge {}-{} error {}",
            e.i,
            e.j,
            e.final_error
        );
    }
    for m in [
        &sum.specs.agent_collision,
        &sum.specs.workspace_boundary,
        &sum.specs.connectivity,
    ] {
        assert!(m.held && m.min_margin.unwrap() > 0.0, "{name}: {m:?}");
    }
    assert!(sum.specs.singularity.max_abs_theta < std::f64::consts::FRAC_PI_2);
    (w, sum)
}

fn slowest_settling(sum: &Summary) -> f64 {
    sum.edges
        .iter()
        .filter_map(|e| e.settling_time)
        .fold(0.0, f64::max)
}

/// The paper's law as printed on the paper's scenario: the numbers of the independent
/// reference implementation (README, "Choices the paper leaves open"): slowest edge below
/// 1e-3 at 9.84 s (reference 9.6 s), closest approach to an obstacle 0.414 m (0.41).
#[test]
fn paper_as_printed_law_holds_all_specs_and_matches_the_reference() {
    let (w, sum) = assert_held("paper (law paper)", &as_printed(load("paper")));
    assert_eq!(w.tick(), 3000);
    assert_eq!(sum.t_final, 30.0);
    let slowest = slowest_settling(&sum);
    assert!(
        (slowest - 9.84).abs() < 0.005,
        "slowest edge settles at {slowest} s"
    );
    let obstacle = sum.specs.obstacle_collision.min_margin.unwrap();
    assert!(
        (obstacle - 0.4142).abs() < 1e-3,
        "obstacle margin {obstacle}"
    );
    let agents = sum.specs.agent_collision.min_margin.unwrap();
    assert!((agents - 0.873).abs() < 1e-3, "agent margin {agents}");
    let safety = sum.safety.as_ref().unwrap();
    assert_eq!((safety.law.as_str(), safety.acted_ticks), ("paper", 0));
}

/// The default law (the safety layer on) on the paper's scenario: every spec held; the layer
/// acts only in the first second, where the printed law commands up to 8.5e3 N, and the
/// formation settles sooner.
#[test]
fn paper_with_the_safety_layer_holds_all_specs_and_acts_only_at_the_start() {
    let (_, sum) = assert_all_held("paper");
    let safety = sum.safety.as_ref().unwrap();
    assert_eq!(safety.law, "safe");
    assert!(
        safety.acted_ticks > 0 && safety.uncertified_ticks == 0,
        "{safety:?}"
    );
    for a in &safety.agents {
        assert_eq!(a.first_acted_t, Some(0.0), "agent {}", a.id);
    }
    let slowest = slowest_settling(&sum);
    assert!(
        slowest > 7.0 && slowest < 8.5,
        "slowest edge settles at {slowest} s"
    );
    let peak = sum
        .agents
        .iter()
        .map(|a| a.max_control_norm)
        .fold(0.0, f64::max);
    assert!(peak < 6.0e3, "peak |u| {peak} N (the printed law: 8.5e3)");
}

#[test]
fn ring8_holds_all_specs_and_converges() {
    let (_, sum) = assert_all_held("ring8");
    assert_eq!(sum.agents.len(), 8);
    assert!(sum.specs.obstacle_collision.held);
}

#[test]
fn heterogeneous_holds_all_specs_and_converges() {
    assert_all_held("heterogeneous");
}

/// The agents of the crossing scenario really exchange sides, and without the inter-agent
/// barriers the same run collides: the barrier is what keeps them apart.
#[test]
fn crossing_agents_exchange_sides_and_need_the_barrier() {
    let s = load("crossing");
    let (w, _) = assert_all_held("crossing");
    let p = |k: usize| w.states()[k].position();
    let (p1, p2, p3, p4) = (p(0), p(1), p(2), p(3));
    assert!(
        s.agents[0].p0.x < s.agents[1].p0.x && p1.x > p2.x + 2.0,
        "1 and 2 swapped along x"
    );
    assert!(
        s.agents[2].p0.y > s.agents[3].p0.y && p3.y < p4.y - 2.0,
        "3 and 4 swapped along y"
    );

    // Under the printed law, without the inter-agent barriers they collide.
    let mut ablated = as_printed(s.clone());
    ablated.barriers.agent = false;
    let (_, sum) = run(&ablated);
    assert!(
        !sum.specs.agent_collision.held,
        "without barriers they must collide"
    );
    assert!(sum.specs.agent_collision.min_margin.unwrap() < 0.0);
    assert!(sum.violations.iter().any(|v| v.spec == "agent_collision"));
    // With the safety layer they do not, barriers or not: the layer alone keeps them apart.
    let mut ablated = s.clone();
    ablated.barriers.agent = false;
    let (_, sum) = run(&ablated);
    assert!(sum.specs.agent_collision.held, "{}", sum.table());
    let safety = sum.safety.as_ref().unwrap();
    assert!(safety
        .agents
        .iter()
        .any(|a| a.bindings.keys().any(|k| k.starts_with("agent_"))));
}

/// The example as printed is infeasible: gamma stalls on agents 2-4 and the run says so.
///
/// The reference is the least-squares floor, from DESIGN.md section 2 alone: the roll offsets
/// around the cycle 2-3-4 sum to r = pi/4 instead of 0, so for any configuration the roll
/// errors e23 + e34 + e42 of the three cycle edges sum to r (the states cancel around a cycle),
/// and the sum of their squares is at least 3 (r/3)^2 = 3 (pi/12)^2 = 0.2056, reached with
/// every roll error r/3. Each of agents 2, 3, 4 has two cycle edges, so at that point
/// gamma_i = 2 (pi/12)^2 = 0.1371.
#[test]
fn paper_as_printed_stalls_and_is_reported() {
    use std::f64::consts::PI;
    let (_, sum) = run(&load("paper_as_printed"));
    assert!(!sum.all_specs_held && !sum.specs.formation.held);
    assert_eq!(
        sum.convergence.status, "stalled",
        "{}",
        sum.convergence.message
    );
    let floor = 3.0 * (PI / 12.0).powi(2);
    let cycle: f64 = sum
        .edges
        .iter()
        .filter(|e| e.i != 1 && e.j != 1)
        .map(|e| e.final_error * e.final_error)
        .sum();
    assert_eq!(sum.edges.iter().filter(|e| e.i != 1 && e.j != 1).count(), 3);
    // A hard bound (no configuration does better; the error norm includes positions, which
    // only add), and the run ends near the least-squares point: measured 0.2118 (3.0% above).
    assert!(
        cycle >= floor - 1e-12,
        "cycle errors^2 {cycle} below the floor {floor}"
    );
    assert!(
        cycle < 1.05 * floor,
        "cycle errors^2 {cycle}, floor {floor}"
    );
    let per_agent = 2.0 * (PI / 12.0).powi(2);
    for a in sum.agents.iter().filter(|a| a.id != 1) {
        // measured 0.146, 0.156, 0.123 (the gradient flow of the potentials does not split
        // the residual evenly between the agents)
        assert!(
            (a.final_gamma - per_agent).abs() < 0.15 * per_agent,
            "agent {} gamma {} vs the least-squares {per_agent}",
            a.id,
            a.final_gamma
        );
    }
}

/// Fixed inputs, fixed order of summation: two runs are bit-identical.
#[test]
fn in_process_runs_are_deterministic() {
    let s = load("paper");
    let a = sim::run(&s, |_| {}).trajectory_csv();
    let b = sim::run(&s, |_| {}).trajectory_csv();
    assert_eq!(a, b);
    assert_eq!(a.lines().count(), 3002, "header + 3000 ticks + final state");
}

/// A run that diverges (generated seed 6 under the printed law: the states become NaN within
/// the first ticks, found by the independent checker, docs/checker.md) reports its formation
/// error as NaN (null in summary.json), not the largest of the edges that stayed finite.
#[test]
fn a_diverged_edge_makes_the_formation_error_nan_not_the_finite_maximum() {
    let mut s = formation_core::generate::random(&Default::default(), 6).unwrap();
    s.law = Law::Paper;
    s.t_final = 0.5;
    let (_, sum) = run(&s);
    let nan_edges = sum.edges.iter().filter(|e| e.final_error.is_nan()).count();
    assert!(
        nan_edges > 0 && nan_edges < sum.edges.len(),
        "seed 6 no longer diverges on some edges only: {:?}",
        sum.edges.iter().map(|e| e.final_error).collect::<Vec<_>>()
    );
    assert!(sum.specs.formation.max_final_error.is_nan());
    assert!(!sum.specs.formation.held && !sum.all_specs_held);
}
