//! Hostile and broken input on the wire (issue 6 part 3, docs/faults.md), lockstep paper
//! scenario, nodes started by hand in a private network namespace:
//!
//! * a rogue process (`rogue`, ros_shell/src/bin/rogue.rs) publishing, every tick, NaN wrenches
//!   for agent 2, stale wrenches for agent 3, NaN gradient terms as agent 4 to every other
//!   agent, terms with an unknown source id to agent 1, forged `/world/states` (a second world) and a fake
//!   DONE on /world/status: nothing of it is used (the run is byte-identical to
//!   `formation simulate`), and every kind is counted where it was refused;
//! * a real agent sending NaN, infinite and over-bound wrenches and NaN terms
//!   (`--inject-fault`): the world never integrates them (the body gets the fail-safe wrench
//!   for those ticks), the agents refuse the terms, and the run still converges.

use formation_tests::*;
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

static CPU: Mutex<()> = Mutex::new(());

fn run_script(dir: &Path, script: &str) -> String {
    let o = run_bounded(
        &mut netns_script(script),
        Duration::from_secs(120),
        "hand-started nodes",
    );
    let world_log = std::fs::read_to_string(dir.join("world.log")).unwrap_or_default();
    format!("{}\n--- world.log\n{world_log}", text(&o))
}

/// The refusal counters an agent printed at the end (its `STATS` line).
fn inbox(dir: &Path, id: u32) -> serde_json::Value {
    stats_extra(&dir.join(format!("agent_{id}.log")))["inbox"].clone()
}

#[test]
fn rogue_publishers_change_nothing_and_are_counted() {
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("rogue");
    let sc = config("paper.yaml");
    // The rogue starts first: it is in the graph before any agent is ready.
    let script = format!(
        r#"S="{sc}"; O="{out}"
"$B/rogue" wrench:2:nan stale-wrench:3 terms:4:nan wrong-source:1 state:1:nan status:done 2>"$O/rogue.log" & R=$!
for id in 1 2 3 4; do "$B/agent_node" --scenario "$S" --id $id 2>"$O/agent_$id.log" & done
"$B/world_node" --scenario "$S" --out "$O" >"$O/world.out" 2>"$O/world.log" & W=$!
wait $W; echo "world_exit=$?"
kill $R; wait
"#,
        sc = sc.display(),
        out = dir.display()
    );
    let out = run_script(&dir, &script);
    assert!(out.contains("world_exit=0"), "{out}");
    let rogue = std::fs::read_to_string(dir.join("rogue.log")).unwrap();
    let attacked: u64 = rogue
        .lines()
        .find_map(|l| l.strip_prefix("rogue: attacked "))
        .and_then(|l| l.split(' ').next()?.parse().ok())
        .unwrap_or(0);
    assert!(
        attacked > 1000,
        "the rogue attacked only {attacked} ticks:\n{rogue}"
    );

    // Nothing the rogue sent was used: the trajectory is the in-process one, bit for bit.
    let sim = simulate(&sc, "rogue", &[0]);
    if let Err(e) = same_trajectory(&dir, &sim) {
        panic!("a rogue publisher changed the run: {e}");
    }

    // ... and every kind was refused and counted where it arrived.
    let s = summary(&dir);
    let f = &s["faults"];
    assert!(
        f["rejected_wrenches"]["foreign_writer"].as_u64().unwrap() >= attacked,
        "{f}"
    );
    let dups: Vec<u64> = f["duplicate_controllers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["id"].as_u64().unwrap())
        .collect();
    assert!(dups.contains(&2) && dups.contains(&3), "{f}");
    assert!(f["lost"].as_array().unwrap().is_empty(), "{f}");
    let world = std::fs::read_to_string(dir.join("world.log")).unwrap();
    // Each claimed agent is named, not only the first one.
    for id in [2, 3] {
        assert!(
            world.contains(&format!("two processes claim /agent_{id}")),
            "{world}"
        );
    }
    for id in 1..=4 {
        let c = inbox(&dir, id);
        // The forged /world/states (a second "world").
        assert!(
            c["foreign_states"].as_u64().unwrap() >= attacked / 2,
            "agent {id}: {c}"
        );
    }
    for id in [1, 2, 3] {
        // Agent 4's NaN terms, forged by the rogue.
        assert!(
            inbox(&dir, id)["foreign_terms"].as_u64().unwrap() > 0,
            "agent {id}"
        );
    }
    // Terms to agent 1 claiming a source that is not in the scenario.
    assert!(inbox(&dir, 1)["unknown_id"].as_u64().unwrap() > 0);
    // The fake DONE did not end the run early.
    assert_eq!(s["ticks"], 3000);
}

#[test]
fn corrupt_numbers_from_a_real_agent_are_never_integrated() {
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("corrupt-agent");
    let sc = config("paper.yaml");
    let script = format!(
        r#"S="{sc}"; O="{out}"
"$B/agent_node" --scenario "$S" --id 1 2>"$O/agent_1.log" &
"$B/agent_node" --scenario "$S" --id 2 --inject-fault nan-u@100 --inject-fault huge-u@200 --inject-fault inf-u@300 2>"$O/agent_2.log" &
"$B/agent_node" --scenario "$S" --id 3 --inject-fault nan-terms@150 2>"$O/agent_3.log" &
"$B/agent_node" --scenario "$S" --id 4 2>"$O/agent_4.log" &
"$B/world_node" --scenario "$S" --out "$O" >"$O/world.out" 2>"$O/world.log" & W=$!
wait $W; echo "world_exit=$?"
wait
"#,
        sc = sc.display(),
        out = dir.display()
    );
    let out = run_script(&dir, &script);
    assert!(out.contains("world_exit=0"), "{out}");
    let s = summary(&dir);
    let f = &s["faults"];
    assert_eq!(f["rejected_wrenches"]["non_finite"], 2, "{f}");
    assert_eq!(f["rejected_wrenches"]["over_bound"], 1, "{f}");
    // Exactly those three ticks of body 2 ran on the fail-safe wrench, nothing else.
    let fs: Vec<u64> = f["fail_safe_ticks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["ticks"].as_u64().unwrap())
        .collect();
    assert_eq!(fs, [0, 3, 0, 0], "{f}");
    // Agent 3's NaN terms of tick 150 went to the agents it senses at that tick (2 and 4: at
    // t = 1.5 s agent 1 is outside its sensing radius, so it gets no terms from 3), and each
    // refused them.
    let refused: Vec<u64> = (1..=4)
        .map(|id| inbox(&dir, id)["non_finite_terms"].as_u64().unwrap())
        .collect();
    assert_eq!(refused, [0, 1, 0, 1]);
    // No NaN reached the trajectory, and the formation still converges safely.
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    assert!(
        !csv.contains("NaN") && !csv.contains("inf"),
        "non-finite numbers in trajectory.csv"
    );
    assert_converged(&s, 1e-3);
}
