//! DDS Security end to end (issue 6 part 6, docs/security.md), the nodes started by hand in a
//! private network namespace, every one with `ROS_SECURITY_ENABLE=true` and its own enclave of
//! a keystore made by `launch_scripts/make_keystore.sh`:
//!
//! * the paper scenario in lockstep converges with all six specs held, and trajectory.csv is
//!   byte-identical to `formation simulate config/paper.yaml`;
//! * meanwhile three intruders try to command agent 2 (`rogue wrench:2:nan`), and none gets a
//!   wrench in: one without credentials (it cannot even read `/agent_2/state`: 0 ticks seen),
//!   one with a keystore of its own CA (rejected at the handshake: 0 ticks), and one with a
//!   valid certificate of another enclave, agent 1's (refused: agent 1 may not publish on
//!   `/agent_2/wrench`). The world saw no foreign wrench writer and no duplicate controller;
//! * a missing enclave or a bad variable is a clear error.
//!
//! Binaries built without the `security` feature: the tests print SKIPPED and pass, except
//! with `CI=true`, where they fail (CI must test secure runs; tests/run.sh builds with
//! `--features ros_shell/security`).

use formation_tests::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// One DDS run at a time (2 cores).
static CPU: Mutex<()> = Mutex::new(());

/// The text the nodes print for `ROS_SECURITY_ENABLE=true` in a build without the feature
/// (`ros_shell::security::NOT_BUILT_IN`).
const NOT_BUILT_IN: &str = "this binary was built without DDS Security";

fn make_keystore(agents: &str, dir: &Path) {
    let o = run_bounded(
        Command::new("bash")
            .arg(workspace().join("launch_scripts/make_keystore.sh"))
            .arg(agents)
            .arg(dir),
        Duration::from_secs(60),
        "make_keystore.sh",
    );
    assert!(o.status.success(), "make_keystore.sh failed:\n{}", text(&o));
}

/// `world_node` on the paper scenario with the given environment (security variables), in a
/// private network namespace; its output. It is expected to fail before it opens DDS.
fn world_with_env(name: &str, env: &[(&str, &str)]) -> std::process::Output {
    let dir = scratch(name);
    let mut c = netns(&bin("world_node"));
    c.arg("--scenario")
        .arg(config("paper.yaml"))
        .arg("--out")
        .arg(dir.join("out"))
        .env_remove("RUST_LOG")
        .env_remove("ROS_SECURITY_ENCLAVE")
        .env_remove("ROS_SECURITY_STRATEGY");
    for (k, v) in env {
        c.env(k, v);
    }
    run_bounded(&mut c, Duration::from_secs(60), "world_node")
}

/// Whether the binaries have DDS Security: `world_node` with security on and a keystore that
/// does not exist either says it was built without it, or complains about the keystore.
fn built_with_security() -> bool {
    static BUILT: OnceLock<bool> = OnceLock::new();
    *BUILT.get_or_init(|| {
        let o = world_with_env(
            "security-probe",
            &[
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_KEYSTORE", "/nonexistent/formation-keystore"),
            ],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success(),
            "world_node ran with ROS_SECURITY_ENABLE=true and no keystore:\n{}",
            text(&o)
        );
        if err.contains(NOT_BUILT_IN) {
            return false;
        }
        assert!(
            err.contains("ROS_SECURITY_KEYSTORE=/nonexistent/formation-keystore: no such folder"),
            "unexpected error for a missing keystore:\n{}",
            text(&o)
        );
        true
    })
}

/// True (after printing SKIPPED) when the tests cannot run; panics instead under `CI=true`.
fn skipped(test: &str) -> bool {
    if built_with_security() {
        return false;
    }
    let why = format!(
        "the binaries in {} were built without DDS Security (build with `cargo build --release \
         --workspace --features ros_shell/security`, as tests/run.sh does)",
        bin_dir().display()
    );
    if std::env::var("CI").as_deref() == Ok("true") {
        panic!("CI=true and {why}");
    }
    eprintln!("SKIPPED: {test}: {why}");
    true
}

/// Rewrites enclave `name`'s permissions in keystore `ks` to allow every topic, signed by the
/// keystore's own CA.
fn grant_everything(ks: &Path, name: &str) {
    let d = ks.join("enclaves").join(name);
    let xml = read(&d, "permissions.xml");
    let (i, j) = (
        xml.find("<publish>").unwrap(),
        xml.find("</subscribe>").unwrap() + "</subscribe>".len(),
    );
    let all = "<publish><topics><topic>*</topic></topics></publish>\
               <subscribe><topics><topic>*</topic></topics></subscribe>";
    std::fs::write(
        d.join("permissions.xml"),
        format!("{}{all}{}", &xml[..i], &xml[j..]),
    )
    .unwrap();
    let o = run_bounded(
        Command::new("openssl")
            .args(["smime", "-sign", "-text", "-in"])
            .arg(d.join("permissions.xml"))
            .arg("-out")
            .arg(d.join("permissions.p7s"))
            .arg("-signer")
            .arg(ks.join("public/ca.cert.pem"))
            .arg("-inkey")
            .arg(ks.join("private/ca.key.pem")),
        Duration::from_secs(30),
        "openssl smime",
    );
    assert!(o.status.success(), "{}", text(&o));
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_default()
}

/// The documented cause of a failed secure start, and only it: what the start-up timed out on,
/// as (node, item), when every item is an endpoint of the run's own participants (`reader of
/// /agent_3/incoming_terms`, `writers of /agent_1/incoming_terms: 2 of 3`, `writer of
/// /world/status`), or an agent of the run the world never heard from or that was still
/// STARTING waiting for such endpoints. Whichever timed out first is read: the world (`start-up
/// timed out after 60 s: ...`, the usual case, both time out after `--startup-timeout`) or an
/// agent (`start-up timed out after 60 s, not discovered: ...`). Empty when the start failed
/// another way (something else missing, nothing timed out, a panic), so such a run fails at
/// once.
fn unmet_pairs(out: &Path) -> Vec<(String, String)> {
    let mut timeouts = Vec::new();
    for node in ["world", "agent_1", "agent_2", "agent_3", "agent_4"] {
        let log = read(out, &format!("{node}.log"));
        if log.contains("panicked") {
            return Vec::new();
        }
        for line in log.lines() {
            // An agent repeats the world's timeout ("the world failed before this agent was
            // ready: ..."); the world's own line is read instead.
            if line.contains("the world failed") {
                continue;
            }
            // The world names what each agent waits for, or repeats an agent's own timeout.
            let Some((_, rest)) = line.split_once("start-up timed out after ") else {
                continue;
            };
            let list = rest
                .split_once(" s, not discovered: ")
                .or_else(|| rest.split_once(" s: "));
            match list {
                Some((_, list)) => timeouts.push((node, list.to_string())),
                None => return Vec::new(),
            }
        }
    }
    let mut pairs = Vec::new();
    for (node, list) in timeouts {
        for item in top_level_items(&list) {
            match own_items(item) {
                Some(leaves) => pairs.extend(leaves.into_iter().map(|l| (node.to_string(), l))),
                None => return Vec::new(),
            }
        }
    }
    pairs
}

/// `list` split at its top-level `"; "` (an agent's item of the world's list holds a list of
/// its own in parentheses).
fn top_level_items(list: &str) -> Vec<&str> {
    let (mut items, mut depth, mut start) = (Vec::new(), 0i32, 0);
    for (i, c) in list.char_indices() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            ';' if depth == 0 && list[i..].starts_with("; ") => {
                items.push(&list[start..i]);
                start = i + 2;
            }
            _ => {}
        }
    }
    items.push(&list[start..]);
    items
}

/// The missing endpoints `item` stands for, when all belong to the run's own participants
/// (see [`unmet_pairs`]); `None` otherwise.
fn own_items(item: &str) -> Option<Vec<String>> {
    let own_agent = |id: &str| id.parse::<u32>().is_ok_and(|id| (1..=4).contains(&id));
    let own_topic = |t: &str| {
        t.starts_with("/world/")
            || t.strip_prefix("/agent_")
                .and_then(|r| r.split_once('/'))
                .is_some_and(|(id, _)| own_agent(id))
    };
    for p in ["reader of ", "writer of ", "readers of ", "writers of "] {
        if let Some(t) = item.strip_prefix(p) {
            let topic = t.split(':').next().unwrap_or(t);
            return own_topic(topic).then(|| vec![item.to_string()]);
        }
    }
    let (id, status) = item.strip_prefix("/agent_")?.split_once(" (")?;
    let status = status.strip_suffix(')')?;
    if !own_agent(id) {
        return None;
    }
    if status == "never heard from" {
        return Some(vec![item.to_string()]);
    }
    let inner = status.strip_prefix("STARTING: waiting for: ")?;
    let mut leaves = Vec::new();
    for i in top_level_items(inner) {
        leaves.extend(own_items(i)?);
    }
    Some(leaves)
}

/// The retry's cause check on the logs of failed secure starts (the lines as the nodes print
/// them; the first two from the CI run of 2026-12-22): only a start-up that timed out missing
/// the run's own endpoints counts.
#[test]
fn only_a_pair_of_the_runs_own_participants_that_never_met_is_retried() {
    let dir = scratch("security-unmet-pairs");
    let put = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    let clear = || {
        for n in ["world", "agent_1", "agent_2", "agent_3", "agent_4"] {
            let _ = std::fs::remove_file(dir.join(format!("{n}.log")));
        }
    };
    let world = |list: &str| {
        format!(
            "[    5.165 INFO  world_node::membership] /world: waiting for: {list}\n\
             [   60.120 ERROR world_node] start-up timed out after 60 s: {list}\n"
        )
    };
    // The world timed out first; agent 2 repeats its message.
    let ci = "/agent_2 (STARTING: waiting for: reader of /agent_4/incoming_terms; writers of \
              /agent_2/incoming_terms: 2 of 3); /agent_4 (STARTING: waiting for: reader of \
              /agent_2/incoming_terms; writers of /agent_4/incoming_terms: 2 of 3)";
    put("world.log", &world(ci));
    put(
        "agent_2.log",
        &format!(
            "[   55.408 INFO  agent_node::startup] /agent_2: waiting for: reader of \
             /agent_4/incoming_terms; writers of /agent_2/incoming_terms: 2 of 3\n\
             [   60.546 ERROR agent_node] /agent_2: the world failed before this agent was \
             ready: start-up timed out after 60 s: {ci}\n"
        ),
    );
    put(
        "agent_1.log",
        "[ 0.2 INFO agent_node::startup] /agent_1: READY after 0.41 s\n",
    );
    let item = |n: &str, i: &str| (n.to_string(), i.to_string());
    assert_eq!(
        unmet_pairs(&dir),
        vec![
            item("world", "reader of /agent_4/incoming_terms"),
            item("world", "writers of /agent_2/incoming_terms: 2 of 3"),
            item("world", "reader of /agent_2/incoming_terms"),
            item("world", "writers of /agent_4/incoming_terms: 2 of 3"),
        ]
    );
    // The world and an agent that never authenticated each other.
    clear();
    put(
        "world.log",
        &world(
            "/agent_1 (never heard from); writer of /agent_1/wrench; writer of \
             /agent_1/status; readers of /world/states: 3 of 4",
        ),
    );
    assert_eq!(unmet_pairs(&dir).len(), 4);
    // An agent that timed out before the world did.
    clear();
    let agent = "[ 60.1 ERROR agent_node] /agent_3: start-up timed out after 60 s, not \
                 discovered: ";
    put(
        "agent_3.log",
        &format!(
            "{agent}writer of /world/states; reader of /agent_3/wrench; writer of /world/status\n"
        ),
    );
    assert_eq!(unmet_pairs(&dir).len(), 3);
    // ... and the world's line that repeats it.
    put(
        "world.log",
        "[ 60.2 ERROR world_node] /agent_3 reported FAILED: start-up timed out after 60 s, not \
         discovered: writer of /world/states\n",
    );
    assert_eq!(unmet_pairs(&dir).len(), 4);
    clear();
    put(
        "agent_3.log",
        &format!(
            "{agent}writer of /world/states; reader of /agent_3/wrench; writer of /world/status\n"
        ),
    );
    // Anything else is not the documented cause.
    put(
        "agent_3.log",
        &format!("{agent}reader of /agent_9/incoming_terms\n"),
    );
    assert!(unmet_pairs(&dir).is_empty());
    put(
        "agent_3.log",
        &format!("{agent}reader of /intruder/wrench\n"),
    );
    assert!(unmet_pairs(&dir).is_empty());
    clear();
    put("world.log", &world("/agent_7 (never heard from)"));
    assert!(unmet_pairs(&dir).is_empty());
    put("world.log", &world("/agent_2 (FAILED: lost /agent_3)"));
    assert!(unmet_pairs(&dir).is_empty());
    put(
        "world.log",
        &world("/agent_2 (STARTING: waiting for: reader of /rogue/wrench)"),
    );
    assert!(unmet_pairs(&dir).is_empty());
    put("world.log", &world(ci));
    put(
        "agent_3.log",
        "thread 'main' panicked at agent_node/src/main.rs:1:1\n",
    );
    assert!(unmet_pairs(&dir).is_empty(), "a panic");
    clear();
    put(
        "world.log",
        "[ 4.1 INFO world_node::membership] /world: waiting for: writer of /agent_2/wrench\n",
    );
    assert!(unmet_pairs(&dir).is_empty(), "nothing timed out");
}

#[test]
fn a_secure_lockstep_run_converges_bit_for_bit_and_no_intruder_commands_an_agent() {
    if skipped("secure lockstep run") {
        return;
    }
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("security-run");
    let ks = dir.join("keystore");
    let t_ks = Instant::now();
    make_keystore(&config("paper.yaml").display().to_string(), &ks);
    let keystore_s = t_ks.elapsed().as_secs_f64();
    // An intruder's keystore: a well-formed /agent_2 enclave from a CA of its own, whose
    // permissions (signed by that CA) grant it every topic.
    let own_ca = dir.join("intruder_keystore");
    make_keystore("2", &own_ca);
    grant_everything(&own_ca, "agent_2");
    // RustDDS gives up an authentication handshake after 10 resends (docs/security.md). Until
    // the ninth RustDDS patch (the stateless reader's depth) two of the run's own participants
    // sometimes never authenticated each other (3 starts of 30 on 2026-12-22, 0 of 60 with
    // it): every process starts, and the start-up times out naming the endpoints of that
    // pair. Such a run proves nothing about this test's claims, so it is run again, at most
    // twice more, with a WARNING on stderr that names the pair; only that cause is retried
    // (`unmet_pairs`: a timeout that names nothing but endpoints of the run), a run that fails
    // any other way fails the test, and every assertion below applies to the last run.
    let mut attempt = 0;
    let (o, out, run_s) = loop {
        attempt += 1;
        let (o, out, run_s) = secure_run(&dir.join(format!("out{attempt}")), &ks, &own_ca);
        let failed = !String::from_utf8_lossy(&o.stdout).contains("world_exit=0");
        let pairs = unmet_pairs(&out);
        if failed && !pairs.is_empty() && attempt < 3 {
            eprintln!(
                "WARNING: secure run {attempt}: participants of the run never discovered each \
                 other (RustDDS gives a handshake up after 10 resends), (node, missing): \
                 {pairs:?}; running it again"
            );
            continue;
        }
        break (o, out, run_s);
    };
    let world = read(&out, "world.log");
    let all = format!(
        "{}\n--- world.log\n{world}\n--- agent_2.log\n{}\n--- rogue_plain.log\n{}\n--- \
         rogue_own_ca.log\n{}\n--- rogue_agent_1.log\n{}",
        text(&o),
        read(&out, "agent_2.log"),
        read(&out, "rogue_plain.log"),
        read(&out, "rogue_own_ca.log"),
        read(&out, "rogue_agent_1.log"),
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("world_exit=0"), "{all}");
    for id in 1..=4 {
        assert!(stdout.contains(&format!("agent_{id}_exit=0")), "{all}");
    }

    // Every node really ran secure.
    assert!(
        world.contains("/world: DDS Security on, enclave /world"),
        "{all}"
    );
    for id in 1..=4 {
        let l = read(&out, &format!("agent_{id}.log"));
        assert!(
            l.contains(&format!("DDS Security on, enclave /agent_{id}")),
            "agent {id}:\n{l}"
        );
    }

    // The run: converged, and bit for bit the in-process simulator.
    let s = summary(&out);
    assert_eq!(s["clock"], "lockstep");
    assert_eq!(s["ticks"], 3000);
    assert_converged(&s, 1e-3);
    let sim = simulate(&config("paper.yaml"), "security-paper", &[0]);
    let (a, b) = (read(&out, "trajectory.csv"), read(&sim, "trajectory.csv"));
    assert!(!a.is_empty());
    assert!(a == b, "trajectory.csv differs from formation simulate");

    // No intruder got a wrench in.
    let f = &s["faults"];
    assert!(f["rejected_wrenches"].is_object(), "{f}");
    assert_eq!(
        f["rejected_wrenches"]["foreign_writer"]
            .as_u64()
            .unwrap_or(0),
        0,
        "{f}"
    );
    assert!(
        f["duplicate_controllers"].as_array().unwrap().is_empty(),
        "{f}"
    );
    assert!(!world.contains("two processes claim"), "{all}");
    // Without credentials: not even the states could be read.
    let plain = read(&out, "rogue_plain.log");
    assert!(stdout.contains("rogue_plain_exit=0"), "{all}");
    assert!(plain.contains("rogue: attacked 0 ticks"), "{all}");
    // With a certificate of another CA: rejected at the handshake, nothing read either.
    let own = read(&out, "rogue_own_ca.log");
    assert!(stdout.contains("rogue_own_ca_exit=0"), "{all}");
    assert!(own.contains("rogue: attacked 0 ticks"), "{all}");
    // With agent 1's valid certificate: agent 1 may not publish on /agent_2/wrench.
    let a1 = read(&out, "rogue_agent_1.log");
    assert!(!stdout.contains("rogue_agent_1_exit=0"), "{all}");
    assert!(
        a1.contains("not allowed by security")
            && a1.contains("Not allowed to create the topic rt/agent_2/wrench"),
        "{all}"
    );
    assert!(!a1.contains("rogue: attacked"), "{all}");

    // The harmless key-exchange errors of RustDDS are filtered from the default log.
    assert!(!world.contains("ring crypto library"), "{world}");

    let startup = world
        .lines()
        .find(|l| l.contains("every agent is READY and discovered after"))
        .unwrap_or("(no start-up line)");
    eprintln!(
        "MEASURED: keystore (6 enclaves) {keystore_s:.2} s; secure run wall {run_s:.1} s \
         (summary wall_s {}); start-up: {}",
        s["wall_s"],
        startup.trim()
    );
}

/// One secure paper run beside the three intruders, into `out`: (the script's output, `out`,
/// wall time [s]).
fn secure_run(out: &Path, ks: &Path, own_ca: &Path) -> (std::process::Output, PathBuf, f64) {
    std::fs::create_dir_all(out).unwrap();
    let script = format!(
        r#"K="{ks}"; K2="{k2}"; S="{sc}"; O="{out}"
export ROS_SECURITY_ENABLE=true ROS_SECURITY_KEYSTORE="$K" ROS_SECURITY_STRATEGY=Enforce
unset ROS_SECURITY_ENCLAVE RUST_LOG
for id in 1 2 3 4; do "$B/agent_node" --scenario "$S" --id $id 2>"$O/agent_$id.log" & eval "A$id=\$!"; done
"$B/world_node" --scenario "$S" --out "$O" >"$O/world.out" 2>"$O/world.log" & W=$!
# No credentials at all.
env -u ROS_SECURITY_ENABLE -u ROS_SECURITY_KEYSTORE "$B/rogue" wrench:2:nan 2>"$O/rogue_plain.log" & R1=$!
# Credentials from a CA of its own.
ROS_SECURITY_KEYSTORE="$K2" ROS_SECURITY_ENCLAVE=/agent_2 "$B/rogue" wrench:2:nan 2>"$O/rogue_own_ca.log" & R2=$!
# A valid certificate of the scenario, agent 1's.
ROS_SECURITY_ENCLAVE=/agent_1 "$B/rogue" wrench:2:nan 2>"$O/rogue_agent_1.log"; echo "rogue_agent_1_exit=$?"
wait $W; echo "world_exit=$?"
for id in 1 2 3 4; do eval "wait \$A$id"; echo "agent_${{id}}_exit=$?"; done
kill -TERM $R1 $R2
wait $R1; echo "rogue_plain_exit=$?"
wait $R2; echo "rogue_own_ca_exit=$?"
"#,
        ks = ks.display(),
        k2 = own_ca.display(),
        sc = config("paper.yaml").display(),
        out = out.display()
    );
    let t_run = Instant::now();
    let o = run_bounded(
        &mut netns_script(&script),
        Duration::from_secs(240),
        "secure run",
    );
    let run_s = t_run.elapsed().as_secs_f64();
    (o, out.to_path_buf(), run_s)
}

#[test]
fn a_missing_enclave_or_a_bad_variable_is_a_clear_error() {
    if skipped("security configuration errors") {
        return;
    }
    let dir = scratch("security-errors");
    let ks = dir.join("keystore");
    make_keystore("1,2", &ks);
    let ks = ks.display().to_string();
    let base = [
        ("ROS_SECURITY_ENABLE", "true"),
        ("ROS_SECURITY_KEYSTORE", ks.as_str()),
    ];
    let err = |name: &str, extra: &[(&str, &str)]| {
        let env: Vec<(&str, &str)> = base.iter().chain(extra).copied().collect();
        let o = world_with_env(name, &env);
        assert!(!o.status.success(), "{}", text(&o));
        String::from_utf8_lossy(&o.stderr).to_string()
    };
    // An enclave the keystore does not have: named, with the ones it has.
    let e = err(
        "security-err-enclave",
        &[("ROS_SECURITY_ENCLAVE", "/agent_9")],
    );
    assert!(
        e.contains("enclave /agent_9 (from ROS_SECURITY_ENCLAVE)"),
        "{e}"
    );
    assert!(
        e.contains("enclaves in this keystore: /agent_1, /agent_2, /monitor, /world"),
        "{e}"
    );
    // A missing file of the node's own enclave.
    std::fs::remove_file(Path::new(&ks).join("enclaves/world/permissions.p7s")).unwrap();
    let e = err("security-err-file", &[]);
    assert!(e.contains("enclave /world (from the node's name"), "{e}");
    assert!(e.contains("missing permissions.p7s"), "{e}");
    // Values that are not valid.
    let e = err(
        "security-err-strategy",
        &[("ROS_SECURITY_STRATEGY", "enforce")],
    );
    assert!(
        e.contains("ROS_SECURITY_STRATEGY=\"enforce\" is not valid"),
        "{e}"
    );
    let e = err("security-err-enable", &[("ROS_SECURITY_ENABLE", "yes")]);
    assert!(
        e.contains("ROS_SECURITY_ENABLE=\"yes\" is not valid"),
        "{e}"
    );
}

/// The monitor's enclave (`launch_scripts/make_keystore.sh`) lets it read every body's odometry
/// and every agent's wrench and write nothing of the run's: a judge, not a participant. (A
/// secure lockstep run with monitor_node beside world_node held every spec and agreed with the
/// world, by hand: docs/plants.md.)
#[test]
fn the_monitors_enclave_reads_the_odometry_and_wrenches_and_writes_nothing_of_the_run() {
    let dir = scratch("security-monitor-enclave");
    let ks = dir.join("keystore");
    make_keystore("1,2,5", &ks);
    let xml = read(&ks.join("enclaves/monitor"), "permissions.xml");
    let section = |tag: &str| -> Vec<String> {
        let open = format!("<{tag}>");
        let close = format!("</{tag}>");
        let s = &xml[xml.find(&open).unwrap() + open.len()..xml.find(&close).unwrap()];
        s.split("<topic>")
            .skip(1)
            .map(|t| t.split("</topic>").next().unwrap_or("").to_string())
            .collect()
    };
    let (publish, subscribe) = (section("publish"), section("subscribe"));
    assert_eq!(
        publish,
        ["ros_discovery_info", "rt/rosout", "rt/parameter_events"],
        "{xml}"
    );
    for id in [1, 2, 5] {
        for leaf in ["odom", "wrench"] {
            let t = format!("rt/agent_{id}/{leaf}");
            assert!(subscribe.contains(&t), "{t} not readable: {xml}");
        }
    }
    assert_eq!(subscribe.len(), 2 + 3 * 2, "nothing else: {subscribe:?}");
    assert!(ks.join("enclaves/monitor/permissions.p7s").is_file());
}
