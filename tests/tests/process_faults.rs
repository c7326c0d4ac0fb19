//! Process faults with the nodes started by hand (no launcher), lockstep, each test in its own
//! network namespace (issue 6 part 1, docs/faults.md):
//!
//! * an agent SIGKILLed mid-run: the others go on without its terms after `--tick-timeout`,
//!   the world counts it lost and holds its body on the fail-safe wrench; restarted with the
//!   same id it rejoins and the formation converges with all six specs;
//! * the same agent never restarted: the run still ends, the summary says what happened;
//! * a second process claiming a running agent's id is refused (exit 2, both sides report it);
//! * the world SIGKILLed: every agent stops commanding and exits with a clear message;
//! * an agent started with another `--clock` than the world's refuses to run and says why.

use formation_tests::*;
use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

/// One run at a time (2 cores).
static CPU: Mutex<()> = Mutex::new(());

fn run_script(dir: &Path, script: &str, limit: Duration) -> String {
    let o = run_bounded(&mut netns_script(script), limit, "hand-started nodes");
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    let world_log = std::fs::read_to_string(dir.join("world.log")).unwrap_or_default();
    format!(
        "{stdout}\n--- stderr\n{}\n--- world.log\n{world_log}",
        String::from_utf8_lossy(&o.stderr)
    )
}

fn log(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_default()
}

#[test]
fn a_killed_agent_is_held_on_the_fail_safe_and_a_restarted_one_rejoins() {
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("kill-rejoin-lockstep");
    let sc = paper_with_t_final(&dir, 40.0);
    // Agent 3 SIGKILLs itself when the states of tick 300 (t = 3 s, mid-transient) are in;
    // half a second later a new agent_node --id 3 starts.
    let script = format!(
        r#"S="{sc}"; O="{out}"; T="--tick-timeout 1"
for id in 1 2 4; do "$B/agent_node" --scenario "$S" --id $id $T 2>"$O/agent_$id.log" & eval "A$id=\$!"; done
"$B/agent_node" --scenario "$S" --id 3 $T --inject-fault kill@300 2>"$O/agent_3.log" & A3=$!
"$B/world_node" --scenario "$S" --out "$O" $T >"$O/world.out" 2>"$O/world.log" & W=$!
wait $A3; echo "killed_agent_exit=$?"
sleep 0.5
"$B/agent_node" --scenario "$S" --id 3 $T 2>"$O/agent_3.restart.log" & R=$!
wait $W; echo "world_exit=$?"
for id in 1 2 4; do eval "wait \$A$id"; echo "agent_${{id}}_exit=$?"; done
wait $R; echo "restarted_exit=$?"
"#,
        sc = sc.display(),
        out = dir.display()
    );
    let out = run_script(&dir, &script, Duration::from_secs(120));
    assert!(out.contains("killed_agent_exit=137"), "{out}");
    assert!(out.contains("world_exit=0"), "{out}");
    for who in ["agent_1", "agent_2", "agent_4", "restarted"] {
        assert!(out.contains(&format!("{who}_exit=0")), "{out}");
    }
    let s = summary(&dir);
    let f = &s["faults"];
    assert_eq!(f["lost"][0]["id"], 3, "{f}");
    assert_eq!(f["lost"][0]["tick"], 300, "{f}");
    assert_eq!(f["rejoined"][0]["id"], 3, "{f}");
    assert!(f["rejoined"][0]["tick"].as_u64().unwrap() > 300, "{f}");
    assert!(
        f["fail_safe_ticks"][2]["ticks"].as_u64().unwrap() >= 1,
        "{f}"
    );
    assert!(
        f["duplicate_controllers"].as_array().unwrap().is_empty(),
        "{f}"
    );
    assert_converged(&s, 1e-3);
    let world = log(&dir, "world.log");
    assert!(world.contains("/agent_3 LOST at tick 300"), "{world}");
    assert!(world.contains("/agent_3 rejoined"), "{world}");
    // The agents that agent 3 senses at tick 300 (and so wait for) said whose terms they went
    // on without.
    let waited = [1, 2, 4]
        .iter()
        .filter(|id| {
            log(&dir, &format!("agent_{id}.log")).contains("going on without the terms of /agent_3")
        })
        .count();
    assert!(
        waited >= 1,
        "no agent reports going on without agent 3's terms"
    );
}

#[test]
fn a_killed_agent_never_restarted_the_run_goes_on_and_says_so() {
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("kill-no-restart-lockstep");
    let sc = paper_with_t_final(&dir, 30.0);
    let script = format!(
        r#"S="{sc}"; O="{out}"; T="--tick-timeout 1"
for id in 1 2 4; do "$B/agent_node" --scenario "$S" --id $id $T 2>"$O/agent_$id.log" & done
"$B/agent_node" --scenario "$S" --id 3 $T --inject-fault kill@300 2>"$O/agent_3.log" &
"$B/world_node" --scenario "$S" --out "$O" $T >"$O/world.out" 2>"$O/world.log" & W=$!
wait $W; echo "world_exit=$?"
wait
"#,
        sc = sc.display(),
        out = dir.display()
    );
    let out = run_script(&dir, &script, Duration::from_secs(120));
    assert!(out.contains("world_exit=0"), "{out}");
    let s = summary(&dir);
    let f = &s["faults"];
    assert_eq!(f["lost"][0]["id"], 3, "{f}");
    assert!(f["rejoined"].as_array().unwrap().is_empty(), "{f}");
    // From tick 300 to the end, body 3 was on the fail-safe wrench.
    assert_eq!(f["fail_safe_ticks"][2]["ticks"], 3000 - 300, "{f}");
    assert_eq!(s["ticks"], 3000);
    // The table says it loudly.
    let table = log(&dir, "summary.txt");
    assert!(table.contains("/agent_3 LOST at tick 300"), "{table}");
    // What the others did without agent 3's controller is reported, not hidden: here the
    // safety specs hold (the others keep their own barriers against body 3), and the edges
    // to agent 3 are not reached.
    for k in [
        "agent_collision",
        "obstacle_collision",
        "workspace_boundary",
        "connectivity",
        "singularity",
    ] {
        assert_eq!(s["specs"][k]["held"], true, "{k}: {s:#}");
    }
}

#[test]
fn a_second_process_with_a_running_agents_id_is_refused_and_a_killed_world_stops_the_agents() {
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("duplicate-and-world-kill");
    // Long enough (150 s simulated, ~15 s of lockstep) for both faults to happen mid-run.
    let sc = paper_with_t_final(&dir, 150.0);
    let script = format!(
        r#"S="{sc}"; O="{out}"; T="--tick-timeout 1"
for id in 1 2 3 4; do "$B/agent_node" --scenario "$S" --id $id $T 2>"$O/agent_$id.log" & eval "A$id=\$!"; done
"$B/world_node" --scenario "$S" --out "$O" $T >"$O/world.out" 2>"$O/world.log" & W=$!
i=0; until grep -q PROGRESS "$O/world.log" || [ $i -ge 600 ]; do sleep 0.05; i=$((i+1)); done
"$B/agent_node" --scenario "$S" --id 2 $T 2>"$O/duplicate.log"; echo "duplicate_exit=$?"
kill -9 $W
for id in 1 2 3 4; do eval "wait \$A$id"; echo "agent_${{id}}_exit=$?"; done
"#,
        sc = sc.display(),
        out = dir.display()
    );
    let out = run_script(&dir, &script, Duration::from_secs(120));
    assert!(out.contains("duplicate_exit=2"), "{out}");
    let dup = log(&dir, "duplicate.log");
    assert!(dup.contains("two processes claim agent id 2"), "{dup}");
    let world = log(&dir, "world.log");
    assert!(world.contains("two processes claim /agent_2"), "{world}");
    // The world died before the end: no summary, and every agent stopped on its own.
    assert!(!dir.join("summary.json").exists());
    for id in 1..=4 {
        assert!(out.contains(&format!("agent_{id}_exit=1")), "{out}");
        let l = log(&dir, &format!("agent_{id}.log"));
        assert!(l.contains("the world is gone"), "agent {id}:\n{l}");
    }
}

#[test]
fn an_agent_started_with_another_clock_than_the_world_stops_and_says_why() {
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("clock-mismatch");
    let sc = paper_with_t_final(&dir, 5.0);
    // The world runs lockstep (the default); agent 1 was started with --clock realtime. The
    // world announces its mode in NodeStatus.clock; the agent must refuse to run, not command
    // a body on the wrong clock.
    let script = format!(
        r#"S="{sc}"; O="{out}"; T="--tick-timeout 1 --startup-timeout 20"
"$B/agent_node" --scenario "$S" --id 1 --clock realtime $T 2>"$O/agent_1.log" & A1=$!
for id in 2 3 4; do "$B/agent_node" --scenario "$S" --id $id $T 2>"$O/agent_$id.log" & eval "A$id=\$!"; done
"$B/world_node" --scenario "$S" --out "$O" $T >"$O/world.out" 2>"$O/world.log" & W=$!
wait $A1; echo "agent_1_exit=$?"
wait $W; echo "world_exit=$?"
for id in 2 3 4; do eval "wait \$A$id"; echo "agent_${{id}}_exit=$?"; done
"#,
        sc = sc.display(),
        out = dir.display()
    );
    let out = run_script(&dir, &script, Duration::from_secs(90));
    assert!(out.contains("agent_1_exit=1"), "{out}");
    let a1 = log(&dir, "agent_1.log");
    assert!(
        a1.contains("the world runs clock lockstep, this agent was started with --clock realtime"),
        "{a1}"
    );
    // The world does not run a team with an agent missing from the start: it fails and says who.
    assert!(!out.contains("world_exit=0"), "{out}");
    let world = log(&dir, "world.log");
    assert!(
        world.contains("/agent_1 reported FAILED: the world runs clock lockstep"),
        "{world}"
    );
    assert!(!dir.join("summary.json").exists(), "{out}");
}
