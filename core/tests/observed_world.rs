//! A world fed the states of another plant (`World::observe_tick`, what `monitor_node` runs)
//! judges the run as the world that integrated it does, at the ticks: the same rows of
//! `trajectory.csv` (states, wrenches and the five margins at every tick; gamma and beta
//! evaluated again, to rounding), the same settling times and final errors. Its run-wide
//! margins can only be larger: it does not see the physics steps between two ticks.

use formation_core::scenario::Scenario;
use formation_core::summary::Summary;
use formation_core::world::StepError;
use formation_core::{run, sim, World};
use nalgebra::Vector6;

fn paper(t_final: f64) -> Scenario {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/paper.yaml"))
            .unwrap();
    let (mut s, _) = formation_core::validate::load(&text, "paper.yaml").unwrap();
    s.t_final = t_final;
    s
}

fn meta() -> run::RunMeta {
    run::RunMeta {
        mode: run::Mode::Distributed,
        clock: run::ClockMode::Realtime,
        wall_s: 0.0,
        processes: 1,
    }
}

#[test]
fn an_observed_run_is_judged_as_the_integrating_world_judges_it_at_the_ticks() {
    let s = paper(10.0);
    let mut agents = sim::Agents::new(&s);
    let mut w = World::new(&s);
    let mut seen = World::new(&s);
    seen.observe_start(0, w.states()).unwrap();
    while !w.done() {
        let c = agents.controls(&w);
        w.step_with(&c.u, &c.potentials).unwrap();
        seen.observe_tick(w.tick(), w.states(), Some(&c.u)).unwrap();
    }
    assert!(seen.done());
    let (a, b) = (w.trajectory_csv(), seen.trajectory_csv());
    let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    assert_eq!(la.len(), lb.len());
    assert_eq!(la[0], lb[0], "the same columns");
    let n = s.agents.len();
    for (ra, rb) in la[1..].iter().zip(&lb[1..]) {
        let (fa, fb): (Vec<&str>, Vec<&str>) = (ra.split(',').collect(), rb.split(',').collect());
        for (c, (x, y)) in fa.iter().zip(&fb).enumerate() {
            let per_agent = c >= 1 && c < 1 + 20 * n;
            let potential = per_agent && matches!((c - 1) % 20, 12 | 13);
            if potential {
                // gamma, beta: evaluated again here, the controllers evaluated them there
                let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
                assert!(
                    (x - y).abs() <= 1e-9 * (1.0 + x.abs()),
                    "column {c}: {x} vs {y}"
                );
            } else {
                assert_eq!(x, y, "column {c} of row {ra}");
            }
        }
    }
    assert_eq!(seen.settling_times(), w.settling_times());
    assert_eq!(seen.edge_errors(), w.edge_errors());
    let (sa, sb) = (Summary::of(&w, meta()), Summary::of(&seen, meta()));
    assert_eq!(sa.all_specs_held, sb.all_specs_held);
    let margins = |x: &Summary| -> Vec<Option<f64>> {
        let j = serde_json::to_value(&x.specs).unwrap();
        [
            "agent_collision",
            "obstacle_collision",
            "workspace_boundary",
            "connectivity",
            "singularity",
        ]
        .iter()
        .map(|k| j[k]["min_margin"].as_f64())
        .collect()
    };
    for (ma, mb) in margins(&sa).into_iter().zip(margins(&sb)) {
        if let (Some(ma), Some(mb)) = (ma, mb) {
            assert!(
                mb >= ma,
                "between the ticks a margin can only dip: {mb} < {ma}"
            );
            assert!(mb - ma < 1e-2, "{mb} vs {ma}");
        }
    }
}

#[test]
fn ticks_out_of_order_and_wrong_counts_are_refused() {
    let s = paper(1.0);
    let mut seen = World::new(&s);
    let st = seen.states().to_vec();
    let u = vec![Vector6::zeros(); st.len()];
    seen.observe_start(0, &st).unwrap();
    seen.observe_tick(3, &st, Some(&u)).unwrap();
    assert!(matches!(
        seen.observe_tick(3, &st, None),
        Err(StepError::TickOutOfOrder { now: 3, got: 3, .. })
    ));
    assert!(matches!(
        seen.observe_tick(2, &st, None),
        Err(StepError::TickOutOfOrder { .. })
    ));
    assert!(matches!(
        seen.observe_tick(s.ticks() + 1, &st, None),
        Err(StepError::TickOutOfOrder { .. })
    ));
    assert!(matches!(
        seen.observe_tick(4, &st[1..], None),
        Err(StepError::WrongStateCount { .. })
    ));
    assert!(matches!(
        seen.observe_tick(4, &st, Some(&u[1..])),
        Err(StepError::WrongCount { .. })
    ));
    assert_eq!(seen.tick(), 3, "a refused observation changes nothing");
}
