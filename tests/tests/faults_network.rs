//! Network faults and more than one host (issue 6, parts 2 and 5), with the real `world_node`
//! and `agent_node` processes over real DDS, every process on its own private network host.
//!
//! Lossy and slow links. `tc qdisc ... netem` is what one would use, but this kernel is built
//! without `sch_netem` (`CONFIG_NET_SCH_NETEM` is not set: "Specified qdisc kind is unknown"),
//! and it has no other delaying qdisc either. So the link is emulated in user space, by
//! [`wire::Wire`]: every host gets a TAP device `eth0`, and a thread of this test forwards
//! Ethernet frames between the TAPs like a switch (MAC learning, multicast and unknown unicast
//! flooded), dropping each IPv4 frame on each output port with probability `loss` (seeded
//! xorshift, so a run is reproducible up to timing) and delivering every frame `delay` later
//! (FIFO, so no reordering, like netem without jitter). Each process is on its own host, so
//! every sample, heartbeat, acknack and discovery message of the run crosses the lossy wire
//! once, as every packet would cross netem on `lo` once. ARP frames are delayed but never
//! dropped (netem on `lo` has no ARP to drop).
//!
//! * `the_emulated_wire_loses_and_delays_as_configured`: UDP echo across the wire, the
//!   measured loss and round trip match the configuration (so the other tests test what they
//!   claim);
//! * `realtime_paper_holds_every_spec_with_5pct_loss_and_5ms_delay_after_the_transient`:
//!   `--clock realtime`, a 2 ms link for the first ~2 s, then 5% loss and 5 ms one-way delay on
//!   every frame: every spec holds and every edge converges; the margins are printed next to
//!   the lockstep run's (= `formation simulate`'s);
//! * `realtime_paper_holds_every_spec_with_5pct_loss_and_5ms_delay_from_the_start`: issues 6
//!   and 13's target, the same impairment from t = 0: with the safety layer every spec holds
//!   and the run converges (under the printed law it crossed the connectivity and workspace
//!   barriers at t ~ 0.2-0.3 s; docs/faults.md has the sweep: with the layer the realtime run
//!   holds to 5 ms one-way and 20% loss, and breaks at 10 ms, two periods of latency);
//! * `lockstep_over_a_lossy_wire_is_bit_identical_to_simulate`: reliable QoS repairs every
//!   loss, so a lockstep run over a 5%-lossy wire computes exactly the in-process run (slowly:
//!   each lost sample waits for the writer's next periodic heartbeat, ~0.5 s).
//!
//! More than one host: a [`Lan`] (namespaces joined by veth pairs to a bridge in a namespace of
//! its own, each host on 10.213.0.x with a multicast route), the world on one host, the agents
//! spread over two others, DDS discovery by multicast over the bridge:
//!
//! * `three_hosts_lockstep_paper_converges_and_equals_simulate`;
//! * `lockstep_waits_while_a_host_is_cut_off_and_resumes_bit_identical` (cable out for 1 s);
//! * `lockstep_agents_of_a_host_cut_off_longer_than_the_tick_timeout_are_held_and_rejoin`;
//! * `realtime_a_host_cut_off_for_one_second_is_held_safe_and_the_run_converges`.
//!
//! The sweep that finds where the realtime run stops being safe is `sweep_realtime_loss_delay`
//! (ignored; run by hand, results in docs/faults.md).

use formation_tests::netns::{address, Host, Lan};
use formation_tests::*;
use serde_json::Value;
use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One run at a time: they are timing-sensitive and the machine has two cores.
static CPU: Mutex<()> = Mutex::new(());

fn cpu() -> std::sync::MutexGuard<'static, ()> {
    CPU.lock().unwrap_or_else(|e| e.into_inner())
}

// ---------------------------------------------------------------------------------------------
// The emulated lossy, slow wire.

mod wire {
    use formation_tests::netns::Host;
    use std::collections::{HashMap, VecDeque};
    use std::fs::File;
    use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, Mutex};
    use std::thread::JoinHandle;
    use std::time::{Duration, Instant};

    /// What the wire does to each frame.
    #[derive(Debug, Clone, Copy)]
    pub struct Impairment {
        /// Probability that an IPv4 frame is lost, per output port.
        pub loss: f64,
        /// One-way delay of every frame.
        pub delay: Duration,
        /// Seed of the loss draws.
        pub seed: u64,
    }

    /// What the wire did.
    #[derive(Debug, Default, Clone, Copy)]
    pub struct Stats {
        /// Frames read from the hosts.
        pub frames: u64,
        /// Copies delivered (a multicast frame is copied to every other host).
        pub delivered: u64,
        /// Copies dropped by the loss draw.
        pub dropped: u64,
        /// Copies the receiving TAP refused.
        pub write_errors: u64,
        /// Most copies in flight at once.
        pub max_in_flight: usize,
    }

    impl Stats {
        /// Dropped / (dropped + delivered).
        pub fn loss_rate(&self) -> f64 {
            self.dropped as f64 / ((self.dropped + self.delivered).max(1)) as f64
        }
    }

    /// Hosts joined by the emulated wire; forwarding stops (and the TAPs go) on drop.
    pub struct Wire {
        stop: Arc<AtomicBool>,
        now: Arc<Mutex<Impairment>>,
        thread: Option<JoinHandle<Stats>>,
    }

    #[repr(C)]
    struct IfReq {
        name: [u8; 16],
        flags: libc::c_short,
        _pad: [u8; 22],
    }

    /// Opens a TAP device `dev` inside `host`'s namespace: the device is created in the
    /// namespace of the thread that opens it, so a short-lived thread enters it first.
    fn open_tap(host: &Host, dev: &str) -> OwnedFd {
        let ns = host.ns_path().to_path_buf();
        let name = dev.to_string();
        std::thread::spawn(move || -> std::io::Result<OwnedFd> {
            let nsf = File::open(&ns)?;
            // SAFETY: plain syscalls on fds this thread owns.
            unsafe {
                if libc::setns(nsf.as_raw_fd(), libc::CLONE_NEWNET) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                let fd = libc::open(
                    c"/dev/net/tun".as_ptr(),
                    libc::O_RDWR | libc::O_NONBLOCK | libc::O_CLOEXEC,
                );
                if fd < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                let fd = OwnedFd::from_raw_fd(fd);
                let mut req = IfReq {
                    name: [0; 16],
                    flags: (libc::IFF_TAP | libc::IFF_NO_PI) as libc::c_short,
                    _pad: [0; 22],
                };
                req.name[..name.len()].copy_from_slice(name.as_bytes());
                if libc::ioctl(fd.as_raw_fd(), libc::TUNSETIFF, &mut req) < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(fd)
            }
        })
        .join()
        .unwrap()
        .unwrap_or_else(|e| panic!("cannot create TAP {dev} on host {}: {e}", host.name))
    }

    impl Wire {
        /// Gives each host an `eth0` on the wire (address [`super::address`] of its index,
        /// multicast route) and starts forwarding.
        pub fn connect(hosts: &[&Host], imp: Impairment) -> Wire {
            let fds: Vec<OwnedFd> = hosts.iter().map(|h| open_tap(h, "eth0")).collect();
            for (i, h) in hosts.iter().enumerate() {
                h.configure_lan_interface("eth0", i);
            }
            let stop = Arc::new(AtomicBool::new(false));
            let now = Arc::new(Mutex::new(imp));
            let (flag, cfg) = (Arc::clone(&stop), Arc::clone(&now));
            let thread = std::thread::Builder::new()
                .name("wire".into())
                .spawn(move || forward(fds, &cfg, &flag))
                .unwrap();
            Wire {
                stop,
                now,
                thread: Some(thread),
            }
        }

        /// Changes the impairment from now on (frames in flight keep their delivery time; the
        /// seed is not reset). Only make the delay longer: frames leave in arrival order.
        pub fn set(&self, imp: Impairment) {
            *self.now.lock().unwrap() = imp;
        }

        /// Stops forwarding and returns what the wire did.
        pub fn stop(mut self) -> Stats {
            self.finish()
        }

        fn finish(&mut self) -> Stats {
            self.stop.store(true, Ordering::SeqCst);
            self.thread
                .take()
                .map(|t| t.join().unwrap_or_default())
                .unwrap_or_default()
        }
    }

    impl Drop for Wire {
        fn drop(&mut self) {
            self.finish();
        }
    }

    fn next(rng: &mut u64) -> f64 {
        // xorshift64*
        let mut x = *rng;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        *rng = x;
        (x.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn forward(fds: Vec<OwnedFd>, cfg: &Mutex<Impairment>, stop: &AtomicBool) -> Stats {
        let mut st = Stats::default();
        let mut rng = cfg.lock().unwrap().seed | 1;
        let mut port_of: HashMap<[u8; 6], usize> = HashMap::new();
        let mut in_flight: VecDeque<(Instant, usize, Vec<u8>)> = VecDeque::new();
        let mut pfds: Vec<libc::pollfd> = fds
            .iter()
            .map(|f| libc::pollfd {
                fd: f.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            })
            .collect();
        let mut buf = vec![0u8; 65536];
        let n = fds.len();
        while !stop.load(Ordering::Relaxed) {
            let now = Instant::now();
            let wait = in_flight
                .front()
                .map(|f| f.0.saturating_duration_since(now))
                .unwrap_or(Duration::from_millis(20))
                .min(Duration::from_millis(20));
            let ts = libc::timespec {
                tv_sec: wait.as_secs() as libc::time_t,
                tv_nsec: wait.subsec_nanos() as libc::c_long,
            };
            // SAFETY: pfds is a valid array of pollfd for the duration of the call.
            unsafe {
                libc::ppoll(
                    pfds.as_mut_ptr(),
                    pfds.len() as libc::nfds_t,
                    &ts,
                    std::ptr::null(),
                );
            }
            let imp = *cfg.lock().unwrap();
            for src in 0..n {
                if pfds[src].revents & libc::POLLIN == 0 {
                    continue;
                }
                loop {
                    // SAFETY: buf is valid for buf.len() bytes.
                    let got = unsafe {
                        libc::read(
                            fds[src].as_raw_fd(),
                            buf.as_mut_ptr() as *mut libc::c_void,
                            buf.len(),
                        )
                    };
                    if got <= 0 {
                        break;
                    }
                    // Stamped as it is read: a frame that came while this thread was busy (or
                    // descheduled) must not inherit an earlier time, or it would get less
                    // than `delay` (seen on a loaded machine: a 6 ms round trip for 2 x 5 ms).
                    let now = Instant::now();
                    let frame = &buf[..got as usize];
                    if frame.len() < 14 {
                        continue;
                    }
                    st.frames += 1;
                    let dst: [u8; 6] = frame[0..6].try_into().unwrap();
                    let smac: [u8; 6] = frame[6..12].try_into().unwrap();
                    port_of.insert(smac, src);
                    let ipv4 = frame[12..14] == [0x08, 0x00];
                    let only = if dst[0] & 1 == 0 {
                        port_of.get(&dst).copied()
                    } else {
                        None
                    };
                    for to in 0..n {
                        if to == src || only.is_some_and(|p| p != to) {
                            continue;
                        }
                        if ipv4 && imp.loss > 0.0 && next(&mut rng) < imp.loss {
                            st.dropped += 1;
                            continue;
                        }
                        in_flight.push_back((now + imp.delay, to, frame.to_vec()));
                    }
                }
            }
            st.max_in_flight = st.max_in_flight.max(in_flight.len());
            let now = Instant::now();
            while in_flight.front().is_some_and(|f| f.0 <= now) {
                let (_, to, frame) = in_flight.pop_front().unwrap();
                // SAFETY: frame is valid for its length.
                let put = unsafe {
                    libc::write(
                        fds[to].as_raw_fd(),
                        frame.as_ptr() as *const libc::c_void,
                        frame.len(),
                    )
                };
                if put == frame.len() as isize {
                    st.delivered += 1;
                } else {
                    st.write_errors += 1;
                }
            }
        }
        st
    }
}

use wire::{Impairment, Wire};

// ---------------------------------------------------------------------------------------------
// Processes on hosts.

/// A node process on a host; SIGKILLed and reaped on drop if still running, and killed by the
/// kernel if this test process dies (`PR_SET_PDEATHSIG`).
struct Proc {
    name: String,
    child: Child,
    status: Option<ExitStatus>,
}

impl Proc {
    fn spawn(host: &Host, name: &str, cmd: Command, log: &Path, stdout: &Path) -> Proc {
        let mut c = host.command(cmd.get_program());
        c.args(cmd.get_args())
            .stdin(Stdio::null())
            .stdout(File::create(stdout).unwrap())
            .stderr(File::create(log).unwrap());
        cmd.get_envs().for_each(|(k, v)| match v {
            Some(v) => {
                c.env(k, v);
            }
            None => {
                c.env_remove(k);
            }
        });
        // SAFETY: prctl is async-signal-safe.
        unsafe {
            c.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
                Ok(())
            });
        }
        let child = c
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {name} on host {}: {e}", host.name));
        Proc {
            name: name.to_string(),
            child,
            status: None,
        }
    }

    fn poll(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().unwrap();
        }
        self.status
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.poll().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// One distributed run started by hand: the world and the agents, each on the host given.
struct Run {
    out: PathBuf,
    world: Proc,
    agents: Vec<(u32, Proc)>,
}

/// Exit codes of a finished run.
#[derive(Debug)]
struct Ended {
    world: Option<i32>,
    agents: Vec<(u32, Option<i32>)>,
}

impl Run {
    /// Starts `world_node` on `world_host` and each `(host, id)` agent; `extra` goes to every
    /// node (`--clock realtime`, `--tick-timeout 2`), `world_extra` to the world only
    /// (`--max-u-age 1`).
    fn start_with(
        world_host: &Host,
        agents: &[(&Host, u32)],
        scenario: &Path,
        out: &Path,
        extra: &[&str],
        world_extra: &[String],
    ) -> Run {
        let logs = out.join("logs");
        std::fs::create_dir_all(&logs).unwrap();
        let mut list = Vec::new();
        for (h, id) in agents {
            let mut c = Command::new(bin("agent_node"));
            c.arg("--scenario")
                .arg(scenario)
                .arg("--id")
                .arg(id.to_string())
                .args(extra)
                .env("ROS_DOMAIN_ID", "0");
            let name = format!("agent_{id}");
            let log = logs.join(format!("{name}.log"));
            let so = logs.join(format!("{name}.out"));
            list.push((*id, Proc::spawn(h, &name, c, &log, &so)));
        }
        let mut c = Command::new(bin("world_node"));
        c.arg("--scenario")
            .arg(scenario)
            .arg("--out")
            .arg(out)
            .args(extra)
            .args(world_extra)
            .env("ROS_DOMAIN_ID", "0");
        let world = Proc::spawn(
            world_host,
            "world",
            c,
            &logs.join("world.log"),
            &logs.join("world.out"),
        );
        Run {
            out: out.to_path_buf(),
            world,
            agents: list,
        }
    }

    fn log(&self, name: &str) -> String {
        std::fs::read_to_string(self.out.join("logs").join(format!("{name}.log")))
            .unwrap_or_default()
    }

    /// Every log, for assertion messages (PROGRESS lines left out).
    fn logs(&self) -> String {
        let mut t = String::new();
        let mut names = vec![self.world.name.clone()];
        names.extend(self.agents.iter().map(|(_, p)| p.name.clone()));
        for n in names {
            t += &format!("--- {n}.log\n");
            for l in self.log(&n).lines().filter(|l| !l.starts_with("PROGRESS")) {
                t += l;
                t.push('\n');
            }
        }
        t
    }

    /// The tick of the world's last `PROGRESS` line.
    fn progress(&self) -> Option<u64> {
        self.log("world")
            .lines()
            .rev()
            .find(|l| l.starts_with("PROGRESS "))
            .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
    }

    /// Waits until the world has stepped to `tick` (by its PROGRESS lines, once a second).
    fn wait_progress(&mut self, tick: u64, limit: Duration) {
        let t0 = Instant::now();
        while self.progress().unwrap_or(0) < tick {
            assert!(
                self.world.poll().is_none(),
                "the world ended before tick {tick}:\n{}",
                self.logs()
            );
            assert!(
                t0.elapsed() < limit,
                "the world did not reach tick {tick} within {limit:?}:\n{}",
                self.logs()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits for every process to end (at most `limit`; past that every one is killed and the
    /// test fails).
    fn wait(&mut self, limit: Duration) -> Ended {
        let t0 = Instant::now();
        loop {
            let w = self.world.poll().is_some();
            let a = self.agents.iter_mut().all(|(_, p)| p.poll().is_some());
            if w && a {
                break;
            }
            if t0.elapsed() > limit {
                let logs = self.logs();
                panic!("the run did not end within {limit:?}:\n{logs}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ended {
            world: self.world.status.and_then(|s| s.code()),
            agents: self
                .agents
                .iter()
                .map(|(id, p)| (*id, p.status.and_then(|s| s.code())))
                .collect(),
        }
    }
}

/// Every host's namespace is empty of node processes (they all ended).
fn assert_no_process_left(hosts: &[&Host]) {
    let ok = eventually(Duration::from_secs(5), || {
        hosts.iter().all(|h| h.processes_inside().is_empty())
    });
    let left: Vec<String> = hosts
        .iter()
        .map(|h| format!("{}: {:?}", h.name, h.processes_inside()))
        .collect();
    assert!(ok, "processes left inside the hosts: {}", left.join(", "));
}

// ---------------------------------------------------------------------------------------------
// Scenarios, references, margins.

/// `formation simulate` of a scenario (the lockstep reference: a lockstep run reproduces it
/// bit for bit, tests/tests/distributed.rs). Exit 1 (not converged) is expected of a shortened
/// run; the trajectory is what counts.
fn simulate(scenario: &Path, name: &str) -> PathBuf {
    formation_tests::simulate(scenario, &format!("faults-{name}"), &[0, 1])
}

/// The numbers that say how close a run came to each spec's edge.
fn margins(s: &Value) -> Vec<(&'static str, f64)> {
    let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
    let agents = s["agents"].as_array().cloned().unwrap_or_default();
    let edges = s["edges"].as_array().cloned().unwrap_or_default();
    vec![
        (
            "agent_collision min margin [m]",
            f(&s["specs"]["agent_collision"]["min_margin"]),
        ),
        (
            "obstacle_collision min margin [m]",
            f(&s["specs"]["obstacle_collision"]["min_margin"]),
        ),
        (
            "workspace_boundary min margin [m]",
            f(&s["specs"]["workspace_boundary"]["min_margin"]),
        ),
        (
            "connectivity min margin [m]",
            f(&s["specs"]["connectivity"]["min_margin"]),
        ),
        (
            "singularity max |theta| [rad]",
            f(&s["specs"]["singularity"]["max_abs_theta"]),
        ),
        (
            "formation max final error",
            f(&s["specs"]["formation"]["max_final_error"]),
        ),
        (
            "min beta (any agent)",
            agents
                .iter()
                .map(|a| f(&a["min_beta"]))
                .fold(f64::INFINITY, f64::min),
        ),
        (
            "max |u| (any agent)",
            agents
                .iter()
                .map(|a| f(&a["max_control_norm"]))
                .fold(0.0, f64::max),
        ),
        (
            "slowest edge settling time [s]",
            edges
                .iter()
                .map(|e| f(&e["settling_time"]))
                .fold(0.0, f64::max),
        ),
    ]
}

/// A table of `run`'s margins against `reference`'s.
fn margin_table(title: &str, reference: &Value, run: &Value) -> String {
    let mut t = format!(
        "{title}\n  {:<36} {:>14} {:>14}\n",
        "", "lockstep", "this run"
    );
    for ((name, a), (_, b)) in margins(reference).into_iter().zip(margins(run)) {
        t += &format!("  {name:<36} {a:>14.6e} {b:>14.6e}\n");
    }
    t
}

/// Counts the world reported of ticks on which it applied the fail-safe wrench, per agent
/// (`/agent_3 was more than 5 ticks late on 90 ticks`).
fn fail_safe_ticks(world_log: &str) -> Vec<(u32, u64)> {
    world_log
        .lines()
        .filter_map(|l| {
            let rest = l.split("realtime: /agent_").nth(1)?;
            let id: u32 = rest.split_whitespace().next()?.parse().ok()?;
            let n: u64 = rest
                .split(" late on ")
                .nth(1)?
                .split_whitespace()
                .next()?
                .parse()
                .ok()?;
            Some((id, n))
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// The lossy, slow wire.

/// Five hosts on the emulated wire: the world on host 0, agent i on host i.
fn five_hosts() -> Vec<Host> {
    let mut v = vec![Host::new("world")];
    for id in 1..=4 {
        v.push(Host::new(&format!("agent-{id}")));
    }
    v
}

/// The paper scenario (or `scenario`) over the emulated wire; returns the run folder, the
/// exit codes and what the wire did.
fn run_over_wire(
    name: &str,
    scenario: &Path,
    imp: Impairment,
    extra: &[&str],
    limit: Duration,
) -> (PathBuf, Ended, wire::Stats, String) {
    run_over_wire_switched(name, scenario, imp, None, extra, limit)
}

/// [`run_over_wire`], the wire switched to `then.1` once the world has stepped to tick
/// `then.0` (seen on its once-a-second PROGRESS line, so up to a second later).
fn run_over_wire_switched(
    name: &str,
    scenario: &Path,
    imp: Impairment,
    then: Option<(u64, Impairment)>,
    extra: &[&str],
    limit: Duration,
) -> (PathBuf, Ended, wire::Stats, String) {
    let hosts = five_hosts();
    let refs: Vec<&Host> = hosts.iter().collect();
    let wire = Wire::connect(&refs, imp);
    let out = scratch(name);
    let agents: Vec<(&Host, u32)> = (1..=4).map(|id| (&hosts[id as usize], id)).collect();
    // By hand only (the sweep): extra arguments for the world, e.g. `--max-u-age 1`.
    let world_extra: Vec<String> = std::env::var("FORMATION_SWEEP_WORLD_ARGS")
        .map(|a| a.split_whitespace().map(str::to_string).collect())
        .unwrap_or_default();
    let mut run = Run::start_with(&hosts[0], &agents, scenario, &out, extra, &world_extra);
    if let Some((tick, next)) = then {
        run.wait_progress(tick, limit);
        wire.set(next);
        let at = run.progress().unwrap_or(0);
        std::fs::write(
            out.join("logs/wire.log"),
            format!("impairment {imp:?} until tick ~{at}, then {next:?}\n"),
        )
        .unwrap();
    }
    let ended = run.wait(limit);
    let logs = run.logs();
    drop(run);
    let stats = wire.stop();
    assert_no_process_left(&refs);
    (out, ended, stats, logs)
}

#[test]
fn the_emulated_wire_loses_and_delays_as_configured() {
    use std::net::UdpSocket;
    let a = Host::new("echo-client");
    let b = Host::new("echo-server");
    let delay = Duration::from_millis(5);
    let wire = Wire::connect(
        &[&a, &b],
        Impairment {
            loss: 0.1,
            delay,
            seed: 7,
        },
    );
    // A socket inside a namespace: bound by a thread that entered it.
    fn socket_in(h: &Host, port: u16, index: usize) -> UdpSocket {
        let ns = h.ns_path().to_path_buf();
        let addr = format!("{}:{port}", address(index));
        std::thread::spawn(move || {
            let f = File::open(&ns).unwrap();
            // SAFETY: setns on an fd this thread owns.
            let r = unsafe { libc::setns(std::os::fd::AsRawFd::as_raw_fd(&f), libc::CLONE_NEWNET) };
            assert_eq!(r, 0, "setns: {}", std::io::Error::last_os_error());
            UdpSocket::bind(addr).unwrap()
        })
        .join()
        .unwrap()
    }
    let server = socket_in(&b, 9000, 1);
    let client = socket_in(&a, 9001, 0);
    server
        .set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    let echo = std::thread::spawn(move || {
        let mut buf = [0u8; 64];
        let mut n = 0;
        while let Ok((len, from)) = server.recv_from(&mut buf) {
            server.send_to(&buf[..len], from).unwrap();
            n += 1;
        }
        n
    });
    let sent = 400u32;
    let t0 = Instant::now();
    // Each datagram carries its send time (ns since t0); a second thread takes the echoes.
    let rx = client.try_clone().unwrap();
    rx.set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    let taker = std::thread::spawn(move || {
        let mut rtts = Vec::new();
        let mut buf = [0u8; 64];
        while let Ok(len) = rx.recv(&mut buf) {
            if len == 8 {
                let at = u64::from_le_bytes(buf[..8].try_into().unwrap());
                rtts.push(t0.elapsed() - Duration::from_nanos(at));
            }
        }
        rtts
    });
    let target = format!("{}:9000", address(1));
    for _ in 0..sent {
        let at = t0.elapsed().as_nanos() as u64;
        client.send_to(&at.to_le_bytes(), &target).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut rtts = taker.join().unwrap();
    let echoed = echo.join().unwrap();
    let stats = wire.stop();
    let ratio = rtts.len() as f64 / sent as f64;
    rtts.sort();
    let min = rtts.first().copied().unwrap_or_default();
    let median = rtts.get(rtts.len() / 2).copied().unwrap_or_default();
    eprintln!(
        "wire: {} of {sent} echoed back ({ratio:.3}; expected 0.9^2 = 0.81), server saw {echoed}, \
         round trip min {min:?} median {median:?} (two 5 ms hops), wire dropped {:.3} of copies; \
         {stats:?}",
        rtts.len(),
        stats.loss_rate()
    );
    assert!((0.72..0.90).contains(&ratio), "echo ratio {ratio}");
    assert!((0.07..0.13).contains(&stats.loss_rate()), "{stats:?}");
    assert!(
        min >= 2 * delay,
        "round trip {min:?} shorter than two delays"
    );
    assert!(median < 4 * delay, "median round trip {median:?}");
}

/// A realtime paper run over the wire; asserts it ended cleanly and returns its summary.
fn realtime_over_wire(
    name: &str,
    first: Impairment,
    then: Option<(u64, Impairment)>,
) -> (Value, wire::Stats, String) {
    let (out, ended, stats, logs) = run_over_wire_switched(
        name,
        &config("paper.yaml"),
        first,
        then,
        &["--clock", "realtime"],
        Duration::from_secs(120),
    );
    assert_eq!(ended.world, Some(0), "{ended:?}\n{logs}");
    for (id, code) in &ended.agents {
        assert_eq!(*code, Some(0), "agent {id}: {ended:?}\n{logs}");
    }
    let s = summary(&out);
    assert_eq!(s["clock"], "realtime");
    let table = margin_table(
        &format!(
            "{name}: wire {stats:?}, world's fail-safe ticks {:?}",
            fail_safe_ticks(&logs)
        ),
        &summary(&simulate(&config("paper.yaml"), name)),
        &s,
    );
    std::fs::write(out.join("margins.txt"), &table).unwrap();
    eprintln!("{table}");
    (s, stats, logs)
}

const FIVE_PERCENT_FIVE_MS: Impairment = Impairment {
    loss: 0.05,
    delay: Duration::from_millis(5),
    seed: 11,
};

#[test]
fn realtime_paper_holds_every_spec_with_5pct_loss_and_5ms_delay_after_the_transient() {
    // The first ~2 s (the large initial gradients, |u| up to 8.5e3 N, where every minimum
    // margin of the run is reached) on a 2 ms link, then 5% loss and 5 ms one-way delay on
    // every frame to the end. From t = 0 the same impairment breaks the run (next test, and
    // the sweep in docs/faults.md).
    let _cpu = cpu();
    let start = Impairment {
        loss: 0.0,
        delay: Duration::from_millis(2),
        seed: 11,
    };
    let (s, stats, _) = realtime_over_wire(
        "faults-realtime-lossy-after-transient",
        start,
        Some((200, FIVE_PERCENT_FIVE_MS)),
    );
    assert_converged(&s, 1e-3);
    assert!(
        (0.03..0.06).contains(&stats.loss_rate()),
        "the wire lost {} of the copies: {stats:?}",
        stats.loss_rate()
    );
}

/// Issue 6's and issue 13's target: 5% loss and 5 ms delay from t = 0. Under the printed law
/// the connectivity and workspace barriers were crossed at t ~ 0.2-0.3 s in every run tried;
/// with the safety layer (the default law) every spec holds and the run converges
/// (docs/faults.md row 14).
#[test]
fn realtime_paper_holds_every_spec_with_5pct_loss_and_5ms_delay_from_the_start() {
    let _cpu = cpu();
    let (s, _, _) = realtime_over_wire(
        "faults-realtime-lossy-from-start",
        FIVE_PERCENT_FIVE_MS,
        None,
    );
    assert_converged(&s, 1e-3);
}

#[test]
fn lockstep_over_a_lossy_wire_is_bit_identical_to_simulate() {
    let _cpu = cpu();
    // A lost sample stalls its tick until its sender sends it again (four clean cycles, at
    // least 10 ms: docs/distributed.md, "Protocol"): 20 ticks took 0.7-1.7 s at 5% loss. 50
    // ticks (the steepest part of the run, u up to 8.5e3 N) keep this to a few seconds.
    let dir = scratch("faults-lockstep-lossy-in");
    let scenario = paper_with_t_final(&dir, 0.5);
    let sim = simulate(&scenario, "paper0.5");
    let imp = Impairment {
        loss: 0.05,
        delay: Duration::ZERO,
        seed: 2,
    };
    let (out, ended, stats, logs) = run_over_wire(
        "faults-lockstep-lossy",
        &scenario,
        imp,
        &[],
        Duration::from_secs(120),
    );
    assert_eq!(ended.world, Some(0), "{ended:?}\n{logs}");
    assert!(stats.dropped > 50, "the wire dropped little: {stats:?}");
    if let Err(e) = same_trajectory(&out, &sim) {
        panic!("{e}\n{logs}");
    }
    let s = summary(&out);
    eprintln!(
        "lockstep over 5% loss: {} ticks in {:.1} s, bit-identical to simulate; wire {stats:?}",
        s["ticks"], s["wall_s"]
    );
}

// ---------------------------------------------------------------------------------------------
// Three hosts on a bridge.

/// The world on host 0, agents 1 and 2 on host 1, agents 3 and 4 on host 2.
fn three_host_lan() -> Lan {
    Lan::new(&["world", "agents-1-2", "agents-3-4"])
}

fn start_on_lan(lan: &Lan, scenario: &Path, out: &Path, extra: &[&str]) -> Run {
    start_on_lan_with(lan, scenario, out, extra, &[])
}

/// [`start_on_lan`] with `world_extra` for the world only.
fn start_on_lan_with(
    lan: &Lan,
    scenario: &Path,
    out: &Path,
    extra: &[&str],
    world_extra: &[String],
) -> Run {
    let h = &lan.hosts;
    Run::start_with(
        &h[0],
        &[(&h[1], 1), (&h[1], 2), (&h[2], 3), (&h[2], 4)],
        scenario,
        out,
        extra,
        world_extra,
    )
}

fn lan_hosts(lan: &Lan) -> Vec<&Host> {
    lan.hosts.iter().chain([&lan.bridge]).collect()
}

#[test]
fn three_hosts_lockstep_paper_converges_and_equals_simulate() {
    let _cpu = cpu();
    let sim = simulate(&config("paper.yaml"), "paper-lan");
    let lan = three_host_lan();
    let out = scratch("faults-lan-lockstep");
    let mut run = start_on_lan(&lan, &config("paper.yaml"), &out, &[]);
    let ended = run.wait(Duration::from_secs(90));
    let logs = run.logs();
    assert_eq!(ended.world, Some(0), "{ended:?}\n{logs}");
    assert!(ended.agents.iter().all(|(_, c)| *c == Some(0)), "{ended:?}");
    drop(run);
    let s = summary(&out);
    assert_converged(&s, 1e-3);
    if let Err(e) = same_trajectory(&out, &sim) {
        panic!("{e}\n{logs}");
    }
    // Every process talked to the others across the bridge: thousands of packets through
    // each host's port.
    for i in 0..3 {
        let (rx, tx) = lan.port_packets(i).expect("port counters");
        assert!(rx > 1000 && tx > 1000, "host {i}: rx {rx} tx {tx}");
    }
    assert_no_process_left(&lan_hosts(&lan));
    eprintln!(
        "three hosts, lockstep: {} ticks in {:.2} s, bit-identical to simulate",
        s["ticks"], s["wall_s"]
    );
}

#[test]
fn lockstep_waits_while_a_host_is_cut_off_and_resumes_bit_identical() {
    let _cpu = cpu();
    let sim = simulate(&config("paper.yaml"), "paper-lan-cut");
    let lan = three_host_lan();
    let out = scratch("faults-lan-lockstep-cut");
    let mut run = start_on_lan(&lan, &config("paper.yaml"), &out, &[]);
    run.wait_progress(300, Duration::from_secs(60));
    let before = run.progress().unwrap();
    lan.set_link(2, false);
    std::thread::sleep(Duration::from_secs(1));
    // Nothing moved while agents 3 and 4 were unreachable (at most the tick in flight).
    let during = run.progress().unwrap();
    lan.set_link(2, true);
    let ended = run.wait(Duration::from_secs(90));
    let logs = run.logs();
    drop(run);
    assert_eq!(ended.world, Some(0), "{ended:?}\n{logs}");
    assert!(ended.agents.iter().all(|(_, c)| *c == Some(0)), "{ended:?}");
    assert!(before < 3000, "the cut came after the run");
    if let Err(e) = same_trajectory(&out, &sim) {
        panic!("{e}\n{logs}");
    }
    let s = summary(&out);
    assert_converged(&s, 1e-3);
    assert_no_process_left(&lan_hosts(&lan));
    eprintln!(
        "lockstep, host of agents 3-4 cut off for 1 s at tick ~{before} (PROGRESS during the cut: \
         {during}): resumed, {:.2} s in all, bit-identical to simulate",
        s["wall_s"]
    );
}

#[test]
fn lockstep_agents_of_a_host_cut_off_longer_than_the_tick_timeout_are_held_and_rejoin() {
    let _cpu = cpu();
    let dir = scratch("faults-lan-lockstep-lost-in");
    let scenario = paper_with_t_final(&dir, 60.0);
    let lan = three_host_lan();
    let out = scratch("faults-lan-lockstep-lost");
    // With 3-4 lost the world steps agents 1-2 alone, ~2600 ticks/s here: held to 500
    // ticks/s, the run is still going when the cable comes back, whatever the machine.
    let mut run = start_on_lan_with(
        &lan,
        &scenario,
        &out,
        &["--tick-timeout", "1"],
        &["--ros-args".into(), "-p".into(), "max_rate:=500".into()],
    );
    run.wait_progress(300, Duration::from_secs(60));
    lan.set_link(2, false);
    // Agents 1-2 go on without the terms of 3-4 after 1 s; the world counts 3-4 lost after
    // 2 s and steps on with their bodies on the fail-safe wrench. The cut can fall between
    // the u of agent 3 and that of agent 4 for one tick: then 4 is lost at the end of that
    // tick's 2 s and 3 only at the end of the next tick's, 4 s after the cut at most. The
    // cut lasts 5 s so that both are lost whatever tick it falls in.
    std::thread::sleep(Duration::from_millis(5000));
    lan.set_link(2, true);
    let ended = run.wait(Duration::from_secs(90));
    let logs = run.logs();
    let world_log = run.log("world");
    drop(run);
    assert_eq!(ended.world, Some(0), "{ended:?}\n{logs}");
    assert!(
        ended.agents.iter().all(|(_, c)| *c == Some(0)),
        "{ended:?}\n{logs}"
    );
    let s = summary(&out);
    let f = &s["faults"];
    let ids = |k: &str| -> Vec<u64> {
        let mut v: Vec<u64> = f[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["id"].as_u64().unwrap())
            .collect();
        v.sort_unstable();
        v
    };
    assert_eq!(ids("lost"), [3, 4], "{f}\n{world_log}");
    // Back on the wire, their late answers bring them back into the loop.
    assert_eq!(ids("rejoined"), [3, 4], "{f}\n{world_log}");
    assert_converged(&s, 1e-3);
    assert_no_process_left(&lan_hosts(&lan));
    let held: Vec<u64> = f["fail_safe_ticks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["ticks"].as_u64().unwrap())
        .collect();
    eprintln!(
        "lockstep, host of agents 3-4 cut off for 5 s (tick timeout 1 s): lost and rejoined; \
         fail-safe ticks per agent {held:?}; converged, all six specs held"
    );
}

#[test]
fn realtime_a_host_cut_off_for_one_second_is_held_safe_and_the_run_converges() {
    let _cpu = cpu();
    let dir = scratch("faults-lan-realtime-in");
    let scenario = paper_with_t_final(&dir, 20.0);
    let reference = summary(&simulate(&scenario, "paper20"));
    let lan = three_host_lan();
    let out = scratch("faults-lan-realtime-cut");
    let mut run = start_on_lan(&lan, &scenario, &out, &["--clock", "realtime"]);
    run.wait_progress(100, Duration::from_secs(60));
    lan.set_link(2, false);
    std::thread::sleep(Duration::from_secs(1));
    lan.set_link(2, true);
    let ended = run.wait(Duration::from_secs(90));
    let logs = run.logs();
    let world_log = run.log("world");
    drop(run);
    assert_eq!(ended.world, Some(0), "{ended:?}\n{logs}");
    assert!(ended.agents.iter().all(|(_, c)| *c == Some(0)), "{ended:?}");
    let s = summary(&out);
    assert_converged(&s, 1e-3);
    // The world held the bodies of the cut-off agents on the fail-safe wrench (their u was
    // older than --max-u-age, 5 ticks) for about the second of the cut, and only theirs.
    // (Agents 1 and 2 may get a few such ticks too when the machine is busy: the world
    // slips behind the wall clock and their u ages.)
    let fs = fail_safe_ticks(&world_log);
    let ticks = |id: u32| fs.iter().find(|(i, _)| *i == id).map(|x| x.1).unwrap_or(0);
    let others = ticks(1).max(ticks(2));
    for id in [3, 4] {
        let n = ticks(id);
        assert!(
            (50..=250).contains(&n) && n >= others + 40,
            "agent {id} fail-safe on {n} ticks, agents 1-2 on up to {others} (a 1 s cut is \
             ~95):\n{world_log}"
        );
    }
    assert_no_process_left(&lan_hosts(&lan));
    let table = margin_table(
        &format!(
            "realtime, host of agents 3-4 cut off for 1 s at t ~ 1 s (fail-safe ticks {fs:?})"
        ),
        &reference,
        &s,
    );
    std::fs::write(out.join("margins.txt"), &table).unwrap();
    eprintln!("{table}");
}

// ---------------------------------------------------------------------------------------------
// By hand: where does the realtime run stop being safe?

/// `FORMATION_SWEEP="loss%:delay_ms[:seed],..."` (default below) realtime paper runs over the
/// wire; one line per point in `FORMATION_SWEEP_OUT` (default `target/e2e/sweep.tsv`) and on
/// stderr.
/// `cargo test --release -p formation_tests --test faults_network -- --ignored --nocapture sweep`
#[test]
#[ignore]
fn sweep_realtime_loss_delay() {
    let _cpu = cpu();
    let points = std::env::var("FORMATION_SWEEP")
        .unwrap_or_else(|_| "0:0,5:5,10:5,20:5,5:10,5:20".to_string());
    let scenario = std::env::var("FORMATION_SWEEP_SCENARIO")
        .map(PathBuf::from)
        .unwrap_or_else(|_| config("paper.yaml"));
    let reference = summary(&simulate(&scenario, "paper-sweep"));
    let path = std::env::var("FORMATION_SWEEP_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|_| workspace().join("target/e2e/sweep.tsv"));
    let mut rows = String::new();
    let head = "loss\tdelay_ms\tworld_exit\tall_specs_held\tconvergence\tviolations\t\
                agent_coll\tobstacle\tworkspace\tconnectivity\tmax_theta\tfinal_err\tmin_beta\tmax_u\tsettle_s\t\
                fail_safe_ticks\twall_s\twire_loss";
    rows += head;
    rows.push('\n');
    let mut reference_row = "ref\tlockstep\t-\t-\t-\t-".to_string();
    for (_, m) in margins(&reference) {
        reference_row += &format!("\t{m:.4e}");
    }
    eprintln!("{head}\n{reference_row}");
    rows += &reference_row;
    rows.push('\n');
    for point in points.split(',') {
        let mut parts = point.split(':');
        let l = parts.next().unwrap();
        let d = parts.next().expect("loss:delay[:seed]");
        let seed: u64 = parts.next().map(|s| s.parse().unwrap()).unwrap_or(11);
        let loss: f64 = l.parse::<f64>().unwrap() / 100.0;
        let delay = Duration::from_secs_f64(d.parse::<f64>().unwrap() / 1e3);
        let imp = Impairment { loss, delay, seed };
        // FORMATION_SWEEP_FROM_TICK=200: the point's impairment only from tick ~200 on
        // (FORMATION_SWEEP_BEFORE="loss%:delay_ms" before it, default none).
        let from: Option<u64> = std::env::var("FORMATION_SWEEP_FROM_TICK")
            .ok()
            .map(|s| s.parse().unwrap());
        let before = std::env::var("FORMATION_SWEEP_BEFORE")
            .ok()
            .map(|b| {
                let (bl, bd) = b.split_once(':').unwrap();
                Impairment {
                    loss: bl.parse::<f64>().unwrap() / 100.0,
                    delay: Duration::from_secs_f64(bd.parse::<f64>().unwrap() / 1e3),
                    seed,
                }
            })
            .unwrap_or(Impairment {
                loss: 0.0,
                delay: Duration::ZERO,
                seed,
            });
        let (first, then) = match from {
            Some(tick) => (before, Some((tick, imp))),
            None => (imp, None),
        };
        let (out, ended, stats, logs) = run_over_wire_switched(
            &format!("faults-sweep-{l}-{d}"),
            &scenario,
            first,
            then,
            &["--clock", "realtime"],
            Duration::from_secs(300),
        );
        let mut row = format!("{l}\t{d}:{seed}\t{:?}", ended.world);
        match std::fs::read_to_string(out.join("summary.json")) {
            Ok(t) => {
                let s: Value = serde_json::from_str(&t).unwrap();
                let viol: Vec<String> = s["violations"]
                    .as_array()
                    .cloned()
                    .unwrap_or_default()
                    .iter()
                    .map(|v| format!("{}@{}", v["spec"], v["t"]))
                    .collect();
                row += &format!(
                    "\t{}\t{}\t{}",
                    s["all_specs_held"],
                    s["convergence"]["status"],
                    viol.join(" ")
                );
                for (_, m) in margins(&s) {
                    row += &format!("\t{m:.4e}");
                }
                row += &format!(
                    "\t{:?}\t{}\t{:.4}",
                    fail_safe_ticks(&logs),
                    s["wall_s"],
                    stats.loss_rate()
                );
            }
            Err(_) => {
                let err: Vec<&str> = logs.lines().filter(|l| l.contains("ERROR")).collect();
                row += &format!("\tno summary: {}", err.join(" | "));
            }
        }
        eprintln!("{row}");
        rows += &row;
        rows.push('\n');
        std::fs::write(&path, &rows).unwrap();
    }
}
