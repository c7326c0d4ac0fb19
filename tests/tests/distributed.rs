//! The distributed runtime end to end: `formation launch` starts the world and one process per
//! agent over real DDS (ros2-client / RustDDS), each test inside its own network namespace.
//!
//! * the paper's scenario in lockstep converges with all six specs held and every edge error
//!   below 1e-3, with 5 processes;
//! * a second scenario (five heterogeneous bodies) likewise;
//! * a lockstep run reproduces `formation simulate` (in-process, no middleware) bit for bit:
//!   trajectory.csv is byte-identical, every state, gamma, beta, u and margin of every tick;
//! * agents that meet only during the run open their lines (writers on each other's
//!   `incoming_terms`) then, and the run is still bit-identical to the simulator;
//! * the paper's scenario in realtime at 100 Hz converges;
//! * a generated scenario on which the safety layer acts a thousand times is bit-identical to
//!   the simulator, `safety.csv` included; two generated scenarios hold every safety spec in
//!   realtime;
//! * a node whose DDS port another socket holds listens on another, and the run is still
//!   exact; so is a run whose nodes all find the domain's 120 RTPS participant ids taken.

use formation_tests::*;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Duration;

/// Lockstep runs take a second or two each; run them one at a time so that on a 2-core
/// machine they do not starve each other (or the realtime test) of CPU.
static CPU: Mutex<()> = Mutex::new(());

/// A folder made by `make` once per test process and `name`, shared by the tests that look at
/// it: the runs are deterministic, and making one again would rewrite the folder while another
/// test compares against it. `make` runs holding [`CPU`].
fn once(
    cache: &'static Mutex<Vec<(String, PathBuf)>>,
    name: &str,
    make: impl FnOnce() -> PathBuf,
) -> PathBuf {
    let mut made = cache.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, out)) = made.iter().find(|(n, _)| n == name) {
        return out.clone();
    }
    let out = {
        let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
        make()
    };
    made.push((name.to_string(), out.clone()));
    out
}

/// The lockstep `formation launch` of `config/<name>.yaml`, once per test process.
fn lockstep_run(name: &str) -> PathBuf {
    static LAUNCHES: Mutex<Vec<(String, PathBuf)>> = Mutex::new(Vec::new());
    once(&LAUNCHES, name, || {
        let out = scratch(&format!("launch-{name}"));
        let o = launch(
            &config(&format!("{name}.yaml")),
            &out,
            &["--quiet"],
            Duration::from_secs(180),
        );
        assert!(
            o.status.success(),
            "formation launch {name} failed:\n{}",
            text(&o)
        );
        out
    })
}

/// The in-process run of `config/<name>.yaml`, once per test process.
fn simulate(name: &str) -> PathBuf {
    static SIMULATIONS: Mutex<Vec<(String, PathBuf)>> = Mutex::new(Vec::new());
    once(&SIMULATIONS, name, || {
        formation_tests::simulate(&config(&format!("{name}.yaml")), name, &[0])
    })
}

fn assert_same_trajectory(distributed: &std::path::Path, in_process: &std::path::Path) {
    if let Err(e) = same_trajectory(distributed, in_process) {
        panic!("{e} (distributed first, in-process second)");
    }
}

#[test]
fn lockstep_paper_converges_with_all_six_specs_held() {
    let out = lockstep_run("paper");
    let s = summary(&out);
    assert_eq!(s["mode"], "distributed");
    assert_eq!(s["clock"], "lockstep");
    assert_eq!(s["processes"], 5);
    assert_eq!(s["scenario"], "paper");
    assert_eq!(s["ticks"], 3000);
    assert_converged(&s, 1e-3);
    for f in [
        "logs/world.log",
        "logs/agent_1.log",
        "logs/agent_4.log",
        "trajectory.csv",
        "summary.txt",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
}

#[test]
fn lockstep_paper_reproduces_the_in_process_simulator_bit_for_bit() {
    let dist = lockstep_run("paper");
    let sim = simulate("paper");
    assert_same_trajectory(&dist, &sim);
    // The summaries agree on everything but how the run was made; the distributed run also
    // reports its faults: none.
    let (mut a, mut b) = (summary(&dist), summary(&sim));
    let f = a
        .as_object_mut()
        .unwrap()
        .remove("faults")
        .expect("a faults section");
    assert!(f["lost"].as_array().unwrap().is_empty(), "{f}");
    assert!(
        f["duplicate_controllers"].as_array().unwrap().is_empty(),
        "{f}"
    );
    for (kind, n) in f["rejected_wrenches"].as_object().unwrap() {
        assert_eq!(n, 0, "rejected {kind}: {f}");
    }
    for c in f["fail_safe_ticks"].as_array().unwrap() {
        assert_eq!(c["ticks"], 0, "{f}");
    }
    assert!(
        b.get("faults").is_none(),
        "in-process runs have no faults section"
    );
    for s in [&mut a, &mut b] {
        let o = s.as_object_mut().unwrap();
        for k in ["mode", "wall_s", "processes"] {
            o.remove(k);
        }
    }
    assert_eq!(a, b);
}

#[test]
fn lockstep_heterogeneous_converges_and_reproduces_the_simulator() {
    let out = lockstep_run("heterogeneous");
    let s = summary(&out);
    assert_eq!(s["mode"], "distributed");
    assert_eq!(s["processes"], 6);
    assert_converged(&s, 1e-3);
    let sim = simulate("heterogeneous");
    assert_same_trajectory(&out, &sim);
}

/// A scenario nobody tuned (`formation generate --seed 1`: five agents swap sides past two
/// obstacles; under the printed law they leave the workspace and break edges within 2 ms):
/// distributed with the safety layer it holds every spec and converges, the layer acts on
/// about a thousand agent-ticks, and the run is bit-identical to `formation simulate`,
/// `safety.csv` included.
#[test]
fn lockstep_generated_scenario_with_the_safety_layer_reproduces_the_simulator() {
    let dir = scratch("generated-seed1");
    let file = dir.join("gen1.yaml");
    let o = run_bounded(
        std::process::Command::new(bin("formation"))
            .args(["generate", "--seed", "1", "--t-final", "10", "--out"])
            .arg(&file),
        Duration::from_secs(30),
        "formation generate",
    );
    assert!(o.status.success(), "{}", text(&o));
    let sim = {
        let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
        formation_tests::simulate(&file, "gen1", &[0])
    };
    let out = scratch("launch-gen1");
    {
        let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
        let o = launch(&file, &out, &["--quiet"], Duration::from_secs(120));
        assert!(
            o.status.success(),
            "formation launch gen1 failed:\n{}",
            text(&o)
        );
    }
    let s = summary(&out);
    assert_converged(&s, 1e-3);
    let safety = &s["safety"];
    assert_eq!(safety["law"], "safe");
    assert_eq!(safety["complete"], true);
    assert_eq!(safety["uncertified_ticks"], 0);
    assert!(safety["acted_ticks"].as_u64().unwrap() > 500, "{safety}");
    assert_same_trajectory(&out, &sim);
    assert_eq!(summary(&sim)["safety"], s["safety"]);
}

#[test]
fn lockstep_lines_opened_mid_run_carry_the_terms_bit_for_bit() {
    // config/approach.yaml: agents 1 and 3 start beyond each other's contact distance (1.2 d =
    // 6 m: no line between them at start-up) and come within sensing range (5 m) during the
    // run, so each opens its line to the other mid-run and their terms travel on it.
    let out = lockstep_run("approach");
    assert_converged(&summary(&out), 1e-3);
    let sim = simulate("approach");
    assert_same_trajectory(&out, &sim);
    for (id, lines) in [(1, 1), (2, 0), (3, 1)] {
        assert_eq!(
            stats_extra(&out.join(format!("logs/agent_{id}.log")))["lines_opened"],
            lines,
            "agent {id}"
        );
    }
    // The scenario does what it is for: 1 and 3 start out of reach and end up sensing each other.
    // (The figures' reader of a finished run; agents 1 and 3 are indices 0 and 2.)
    let run = formation_plots::data::Run::load(&out).unwrap();
    let dist: Vec<f64> = (0..run.len())
        .map(|k| {
            let (a, b) = (run.position(0, k), run.position(2, k));
            (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f64>().sqrt()
        })
        .collect();
    assert!(dist[0] > 7.5, "start {}", dist[0]);
    assert!(dist.iter().any(|d| *d < 5.0), "never within 5 m");
}

#[test]
fn realtime_paper_at_100_hz_converges() {
    // Alone on the CPU: a starved realtime process is late, which is what this mode measures.
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let out = scratch("launch-paper-realtime");
    let o = launch(
        &config("paper.yaml"),
        &out,
        &["--clock", "realtime", "--quiet"],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "realtime launch failed:\n{}", text(&o));
    let s = summary(&out);
    assert_eq!(s["mode"], "distributed");
    assert_eq!(s["clock"], "realtime");
    assert_eq!(s["processes"], 5);
    assert_converged(&s, 1e-3);
    // 3000 ticks of 10 ms on the wall clock.
    let wall = s["wall_s"].as_f64().unwrap();
    assert!(
        (29.5..40.0).contains(&wall),
        "wall time {wall} s for 30 s of realtime"
    );
}

/// The agents on the per-body state source (`--state-source odometry`): each takes every
/// body's `nav_msgs/Odometry` from `/agent_<j>/odom` (here `world_node`'s, the plant) through
/// `formation_core::observe`, not `/world/states`. Beside them `monitor_node` judges the run
/// from the same odometry alone. The formation converges with every spec held, no sample is
/// refused, the monitor's rows agree with the world's to 1e-9 at every tick and its run-wide
/// margins differ only by what happens between two ticks; a lockstep run with that source is
/// refused up front.
#[test]
fn realtime_agents_on_odometry_converge_and_the_monitor_judges_the_run_as_the_world_does() {
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let dir = scratch("launch-paper-odometry");
    let paper = paper_with_t_final(&dir, 12.0);
    let script = format!(
        r#"S="{s}"; O="{o}"
"$B/formation" launch "$S" --out "$O/run" --clock realtime --state-source odometry --monitor; echo launch_exit=$?
"#,
        s = paper.display(),
        o = dir.display()
    );
    let o = run_bounded(
        &mut netns_script(&script),
        Duration::from_secs(120),
        "odometry run",
    );
    let out = text(&o);
    let run = dir.join("run");
    // `--monitor`: monitor_node beside the world, its verdict printed beside the world's (the
    // launcher fails the run if the monitor fails)
    assert!(
        out.contains("launch_exit=0"),
        "{out}\n{}",
        std::fs::read_to_string(run.join("logs/monitor.log")).unwrap_or_default()
    );
    assert!(
        out.contains("monitor_node (judged from the odometry topics alone) agrees"),
        "{out}"
    );
    let s = summary(&run);
    assert_eq!(s["clock"], "realtime");
    assert_converged(&s, 1e-3);
    for id in 1..=4 {
        let extra = stats_extra(&run.join(format!("logs/agent_{id}.log")));
        assert_eq!(extra["source_refused"], 0, "agent {id}: {extra}");
    }

    let m = summary(&run.join("monitor"));
    let obs = &m["observed"];
    assert_eq!(obs["complete"], true, "{obs}");
    assert_eq!(
        obs["samples"],
        4 * (s["ticks"].as_u64().unwrap() + 1),
        "{obs}"
    );
    for k in [
        "refused_stale",
        "refused_not_finite",
        "refused_not_unit",
        "outside_the_run",
        "missing_ticks",
    ] {
        assert_eq!(obs[k], 0, "{k}: {obs}");
    }
    assert_eq!(m["all_specs_held"], s["all_specs_held"]);
    for (a, b) in s["edges"]
        .as_array()
        .unwrap()
        .iter()
        .zip(m["edges"].as_array().unwrap())
    {
        assert_eq!(a["settling_time"], b["settling_time"]);
        let (fa, fb) = (
            a["final_error"].as_f64().unwrap(),
            b["final_error"].as_f64().unwrap(),
        );
        assert!((fa - fb).abs() < 1e-9, "{fa} vs {fb}");
    }
    for k in [
        "agent_collision",
        "obstacle_collision",
        "workspace_boundary",
        "connectivity",
    ] {
        let (a, b) = (&s["specs"][k]["min_margin"], &m["specs"][k]["min_margin"]);
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        // the world also checks the physics steps between two ticks; the monitor cannot
        assert!(b >= a - 1e-9 && b - a < 1e-3, "{k}: monitor {b}, world {a}");
    }
    // tick by tick the two saw the same states: every state, gamma, beta and margin of every
    // row to 1e-9. Not the wrenches: the world records the one it applied (in realtime the
    // newest it had, which may be an older tick's), the monitor the one sent for that tick.
    let n = s["agents"].as_array().unwrap().len();
    let is_u = |c: usize| c >= 1 && c < 1 + 20 * n && (c - 1) % 20 >= 14;
    let rows = |d: &std::path::Path| -> Vec<Vec<String>> {
        std::fs::read_to_string(d.join("trajectory.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect()
    };
    let (ra, rb) = (rows(&run), rows(&run.join("monitor")));
    assert_eq!(ra.len(), rb.len());
    assert_eq!(ra[0], rb[0]);
    for (x, y) in ra[1..].iter().zip(&rb[1..]) {
        for (c, (p, q)) in x.iter().zip(y).enumerate() {
            if is_u(c) {
                continue;
            }
            let (p, q): (f64, f64) = (p.parse().unwrap(), q.parse().unwrap());
            assert!(
                p == q || (p - q).abs() <= 1e-9 * (1.0 + p.abs()),
                "t = {}, column {} ({}): world {p}, monitor {q}",
                x[0],
                c,
                ra[0][c]
            );
        }
    }

    let o = launch(
        &paper,
        &dir.join("lockstep"),
        &["--state-source", "odometry", "--quiet"],
        Duration::from_secs(30),
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("runs realtime only"), "{}", text(&o));
    // flags that contradict the plant are refused with the reason, before anything starts
    for (flags, why) in [
        (
            &["--plant", "mujoco", "--clock", "lockstep"][..],
            "--plant mujoco runs realtime only",
        ),
        (
            &["--plant", "mujoco", "--state-source", "world"][..],
            "drop --state-source world",
        ),
        (
            &["--state-source", "pose", "--clock", "realtime"][..],
            "world_node publishes no",
        ),
        (
            &["--plant", "mujoco", "--python", "/nonexistent/python"][..],
            "tests/setup_venv.sh",
        ),
    ] {
        let o = launch(
            &paper,
            &dir.join("refused"),
            &[flags, &["--quiet"]].concat(),
            Duration::from_secs(30),
        );
        assert_eq!(o.status.code(), Some(2), "{flags:?}: {}", text(&o));
        assert!(text(&o).contains(why), "{flags:?}: {}", text(&o));
    }
}

/// Scenarios nobody tuned (`formation generate --seed 0` and `--seed 1`, 5 s each) distributed
/// in realtime at 100 Hz: every safety spec holds, and the agents' safety reports all arrive.
/// (By hand, seeds 0-9 for 30 s: docs/safety.md, "Measured, not proven".)
#[test]
fn realtime_generated_scenarios_hold_every_safety_spec() {
    for seed in ["0", "1"] {
        let dir = scratch(&format!("generated-realtime-{seed}"));
        let file = dir.join("gen.yaml");
        let o = run_bounded(
            std::process::Command::new(bin("formation"))
                .args(["generate", "--seed", seed, "--t-final", "5", "--out"])
                .arg(&file),
            Duration::from_secs(30),
            "formation generate",
        );
        assert!(o.status.success(), "{}", text(&o));
        let out = scratch(&format!("launch-generated-realtime-{seed}"));
        let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
        let o = launch(
            &file,
            &out,
            &["--clock", "realtime", "--quiet"],
            Duration::from_secs(120),
        );
        // Exit 1 is a formation that has not settled in 5 s; the safety specs are what counts.
        assert!(
            matches!(o.status.code(), Some(0 | 1)),
            "realtime launch of seed {seed} failed:\n{}",
            text(&o)
        );
        let s = summary(&out);
        assert_eq!(s["clock"], "realtime");
        for spec in [
            "agent_collision",
            "obstacle_collision",
            "workspace_boundary",
            "connectivity",
            "singularity",
        ] {
            assert_eq!(
                s["specs"][spec]["held"], true,
                "seed {seed} {spec}: {}",
                s["specs"]
            );
        }
        assert_eq!(
            s["safety"]["complete"], true,
            "seed {seed}: {}",
            s["safety"]
        );
        eprintln!(
            "realtime, generated seed {seed}: the layer acted on {} agent-ticks, {} uncertified",
            s["safety"]["acted_ticks"], s["safety"]["uncertified_ticks"]
        );
    }
}

#[test]
fn two_runs_on_different_domains_at_once_do_not_interfere() {
    // Both in ONE network namespace, with the same topic names (agents 1-4 in both), so they
    // would mix their samples if the domain were ignored: one run gets --domain, the other
    // ROS_DOMAIN_ID (which `formation launch` must honour).
    let sim_paper = simulate("paper");
    let sim_hetero = simulate("heterogeneous");
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let (a, b) = (scratch("domain-a"), scratch("domain-b"));
    let script = format!(
        r#""$B/formation" launch "{pa}" --out "{a}" --domain 11 --quiet 2>"{a}.err" & A=$!
ROS_DOMAIN_ID=12 "$B/formation" launch "{he}" --out "{b}" 2>"{b}.err" >/dev/null & B2=$!
wait $A; echo "a_exit=$?"; wait $B2; echo "b_exit=$?""#,
        pa = config("paper.yaml").display(),
        he = config("heterogeneous.yaml").display(),
        a = a.display(),
        b = b.display()
    );
    let o = run_bounded(
        &mut netns_script(&script),
        Duration::from_secs(180),
        "two launches",
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("a_exit=0") && stdout.contains("b_exit=0"),
        "{}",
        text(&o)
    );
    let b_err = std::fs::read_to_string(format!("{}.err", b.display())).unwrap();
    assert!(b_err.contains("on ROS domain 12"), "{b_err}");
    let world_a = std::fs::read_to_string(a.join("logs/world.log")).unwrap();
    assert!(world_a.contains("domain 11"), "{world_a}");
    // Neither run saw the other's samples: each reproduces its in-process run exactly.
    assert_same_trajectory(&a, &sim_paper);
    assert_same_trajectory(&b, &sim_hetero);
}

/// A network namespace whose loopback carries multicast (DDS discovery between its processes).
fn multicast_host(name: &str) -> netns::Host {
    let host = netns::Host::new(name);
    host.ip("route add 224.0.0.0/4 dev lo");
    host
}

/// The paper scenario launched in `host` (prepared by the test) on ROS domain `domain`, into
/// the scratch folder `out_name`; the launch must succeed.
fn launch_paper_on(host: &netns::Host, domain: &str, out_name: &str) -> PathBuf {
    let out = scratch(out_name);
    let o = launch_on(
        host,
        &config("paper.yaml"),
        &out,
        &["--domain", domain, "--startup-timeout", "30"],
        Duration::from_secs(120),
    );
    assert!(o.status.success(), "{}", text(&o));
    out
}

/// A UDP socket bound to `port` inside `host`'s network namespace, as another process's
/// socket would be: a thread enters the namespace, binds, and the socket stays in it.
fn socket_inside(host: &netns::Host, port: u16) -> std::net::UdpSocket {
    let ns = std::fs::File::open(host.ns_path()).expect("open the namespace");
    std::thread::spawn(move || {
        use std::os::fd::AsRawFd;
        // SAFETY: setns on this short-lived thread only; the fd is valid while `ns` lives.
        let rc = unsafe { libc::setns(ns.as_raw_fd(), libc::CLONE_NEWNET) };
        assert_eq!(rc, 0, "setns: {}", std::io::Error::last_os_error());
        std::net::UdpSocket::bind(("0.0.0.0", port)).expect("bind inside the namespace")
    })
    .join()
    .expect("the binding thread")
}

/// The logs of a run's nodes (`logs/*.log`), by file name.
fn node_logs(out: &std::path::Path) -> Vec<(String, String)> {
    let mut logs: Vec<(String, String)> = std::fs::read_dir(out.join("logs"))
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "log"))
        .map(|e| {
            let text = std::fs::read_to_string(e.path()).unwrap();
            (e.file_name().to_string_lossy().into_owned(), text)
        })
        .collect();
    logs.sort();
    logs
}

#[test]
fn a_node_whose_dds_port_is_taken_listens_on_another_and_the_run_is_exact() {
    // The cause of the "never heard from" start-ups (docs/distributed.md, "Gotchas"): another
    // socket on the user-traffic port of participant 0 (7400 + 250 d + 11, domain 3: 8161).
    // RustDDS listens elsewhere; upstream it still announced 8161 for its writers, so their
    // readers' repair requests went to the other socket and the node was never heard from.
    // The vendored RustDDS announces the port it bound: the run goes as if nothing happened.
    let sim = simulate("paper");
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let host = multicast_host("squat");
    let _squatter = socket_inside(&host, 8161);
    let out = launch_paper_on(&host, "3", "squatted-port");
    // The node that got participant id 0 met the taken port (so the test tested something).
    let met: Vec<String> = node_logs(&out)
        .into_iter()
        .filter(|(_, log)| {
            log.lines().any(|l| {
                l.contains("DDS participant 0 on domain 3: another socket holds its RTPS user-traffic port 8161")
            })
        })
        .map(|(name, _)| name)
        .collect();
    assert_eq!(met.len(), 1, "nodes that met the taken port 8161: {met:?}");
    assert_converged(&summary(&out), 1e-3);
    assert_same_trajectory(&out, &sim);
}

#[test]
fn nodes_past_the_rtps_port_map_run_exactly() {
    // RTPS gives a domain's participants on one host the ids 0-119 (their ports); a 121st
    // participant has none (upstream RustDDS: "Could not find free ParticipantId"). Here other
    // sockets hold all 120 discovery ports of domain 4, so every node of the run is past the
    // port map: it listens on ports of the system's choosing, announces those, and the run is
    // that of the simulator.
    let sim = simulate("paper");
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let host = multicast_host("pastmap");
    let _held: Vec<_> = (0..120)
        .map(|p| socket_inside(&host, 8410 + 2 * p))
        .collect();
    let out = launch_paper_on(&host, "4", "past-port-map");
    let logs = node_logs(&out);
    assert!(logs.len() >= 5, "{logs:?}");
    for (name, log) in &logs {
        assert!(
            log.contains("DDS participant past the RTPS port map"),
            "{name}: {log}"
        );
    }
    assert_converged(&summary(&out), 1e-3);
    assert_same_trajectory(&out, &sim);
}

#[test]
fn a_run_right_after_a_killed_run_on_the_same_domain_is_unaffected() {
    // SIGKILLed processes stay in the DDS graph for their 50 s lease: their stale endpoints
    // match the new run's (same topics, same domain) but never answer. The new run must neither
    // start early on their account nor stall on them, and must compute exactly the same.
    let sim = simulate("paper");
    let yaml = std::fs::read_to_string(config("paper.yaml")).unwrap();
    let (mut long, _) = formation_core::validate::load(&yaml, "paper.yaml").unwrap();
    long.t_final = 300.0;
    let dir = scratch("stale-first");
    let long_path = dir.join("long.yaml");
    std::fs::write(&long_path, long.to_yaml()).unwrap();
    let out = scratch("stale-second");
    let _cpu = CPU.lock().unwrap_or_else(|e| e.into_inner());
    let script = format!(
        r#"L="{long}"; D="{dir}"
P=""
for id in 1 2 3 4; do "$B/agent_node" --scenario "$L" --id $id 2>"$D/agent_$id.log" & P="$P $!"; done
"$B/world_node" --scenario "$L" --out "$D" >/dev/null 2>"$D/world.log" & P="$P $!"
i=0
until grep -q PROGRESS "$D/world.log" || [ $i -ge 600 ]; do sleep 0.05; i=$((i+1)); done
kill -9 $P; wait 2>/dev/null
"$B/formation" launch "{paper}" --out "{out}" --quiet; echo "second_exit=$?""#,
        long = long_path.display(),
        dir = dir.display(),
        paper = config("paper.yaml").display(),
        out = out.display()
    );
    let o = run_bounded(
        &mut netns_script(&script),
        Duration::from_secs(120),
        "killed run, then a new one",
    );
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("second_exit=0"),
        "{}",
        text(&o)
    );
    let first = std::fs::read_to_string(dir.join("world.log")).unwrap();
    assert!(
        first.contains("PROGRESS"),
        "the first run never ran:\n{first}"
    );
    assert!(
        !first.contains("done:"),
        "the first run was not killed mid-run:\n{first}"
    );
    assert_converged(&summary(&out), 1e-3);
    assert_same_trajectory(&out, &sim);
}
