//! The reference: what one DDS hop costs on this machine with the project's plumbing.
//!
//! `formation bench --pong` (hidden; started by the bench as a child process) echoes
//! `formation_msgs/AgentState` (136 bytes of CDR, the state message of a tick) from
//! `/bench/ping` to `/bench/pong`; the bench itself sends one sample at a time and times the
//! round trips. Both ends use `ros_shell` with the controller QoS, as the nodes do. A lockstep
//! tick has three such hops on its critical path (state -> gradient terms -> u_i), so the best
//! a tick can cost, with no computation and no fan-out, is 1.5 round trips.
//!
//! [`Loop::Tokio`] runs the same ping-pong on both ends on a tokio runtime with ros2-client's
//! async API (`async_take`, `async_publish`) instead of the nodes' mio poll loop:
//! `formation bench --loops` measures the two side by side (docs/decisions/0001-poll-loop.md).

use super::procs::{self, Child};
use crate::affinity::{self, Placement};
use crate::launch::{self, SIGNALLED};
use anyhow::{bail, Result};
use formation_msgs::formation_msgs::AgentState;
use ros_shell::{qos, Shell};
use std::path::Path;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

const PING: &str = "/bench/ping";
const PONG: &str = "/bench/pong";
/// Round trips before the timed ones (the first ones include matching and warm-up).
const WARMUP: usize = 50;

/// The event loop of both ends of a ping-pong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Loop {
    /// `ros_shell::Shell::wait` (mio), what the nodes run.
    Poll,
    /// A current-thread tokio runtime awaiting ros2-client's async `take` and `publish`.
    Tokio,
}

impl Loop {
    pub fn name(self) -> &'static str {
        match self {
            Loop::Poll => "mio poll loop (the nodes)",
            Loop::Tokio => "tokio + ros2-client async",
        }
    }
}

/// How long a server runs at most, and how often the async one looks at the stop flag.
const SERVE_FOR: Duration = Duration::from_secs(600);
const STOP_CHECK: Duration = Duration::from_millis(200);

/// One end of the async ping-pong: its node, a subscription of `take` and a publisher of `send`
/// on ros2-client's async API, and a current-thread tokio runtime to await them on.
type AsyncEnd = (
    Shell,
    ros_shell::ros2_client::Subscription<AgentState>,
    ros_shell::ros2_client::Publisher<AgentState>,
    tokio::runtime::Runtime,
);

fn async_end(node: &str, domain: u16, take: &str, send: &str) -> Result<AsyncEnd> {
    let mut sh = Shell::new(node, domain)?;
    let sub = sh.ros2_subscription::<AgentState>(take, qos::control())?;
    let publ = sh.ros2_publisher::<AgentState>(send, qos::control())?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()?;
    Ok((sh, sub, publ, rt))
}

/// The echo server on tokio (`formation bench --pong-async`), until SIGTERM/SIGINT.
pub fn serve_async() -> Result<i32> {
    ros_shell::install_signal_handlers();
    let domain = ros_shell::domain_id_from_env()?;
    let (_sh, sub, publ, rt) = async_end("bench_pong", domain, PING, PONG)?;
    rt.block_on(async {
        let t0 = Instant::now();
        while !ros_shell::stop_requested() && t0.elapsed() < SERVE_FOR {
            match tokio::time::timeout(STOP_CHECK, sub.async_take()).await {
                Ok(Ok((m, _))) => publ
                    .async_publish(m)
                    .await
                    .map_err(|e| anyhow::anyhow!("publish on {PONG}: {e:?}"))?,
                Ok(Err(e)) => bail!("receive on {PING}: {e:?}"),
                Err(_) => {} // no ping for a while: look at the stop flag
            }
        }
        Ok(0)
    })
}

/// The echo server (`formation bench --pong`): runs until SIGTERM/SIGINT (or 10 minutes).
pub fn serve() -> Result<i32> {
    ros_shell::install_signal_handlers();
    let domain = ros_shell::domain_id_from_env()?;
    let mut sh = Shell::new("bench_pong", domain)?;
    let sub = sh.subscription::<AgentState>(PING, qos::control())?;
    let publ = sh.publisher::<AgentState>(PONG, qos::control())?;
    let t0 = Instant::now();
    while !ros_shell::stop_requested() && t0.elapsed() < SERVE_FOR {
        sh.wait(Duration::from_millis(200))?;
        for m in sub.take_all()? {
            publ.publish(m)?;
        }
    }
    Ok(0)
}

/// Round-trip times of one run of the ping-pong.
#[derive(Debug, Clone, PartialEq)]
pub struct PingPong {
    /// Sorted round-trip times [us].
    pub rtt_us: Vec<f64>,
    /// From creating the ping's participant to discovering the echo server [s].
    pub discovery_s: f64,
}

impl PingPong {
    /// Quantile `q` in [0, 1] of the round-trip times [us] (nearest rank below).
    pub fn rtt(&self, q: f64) -> f64 {
        quantile(&self.rtt_us, q)
    }
}

pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize]
}

/// Starts the echo server, times `count` round trips, stops the server. `Ok(None)`: interrupted.
/// The server and the pinging side take the first two slots of `placement`, as the world and
/// the first agent of a run do.
pub fn measure(
    exe: &Path,
    domain: u16,
    count: usize,
    log: &Path,
    placement: &Placement,
    event_loop: Loop,
) -> Result<Option<PingPong>> {
    let server_flag = match event_loop {
        Loop::Poll => "--pong",
        Loop::Tokio => "--pong-async",
    };
    let args = ["bench".to_string(), server_flag.to_string()];
    let mut server = vec![Child::new(launch::spawn(
        "bench-pong",
        exe,
        &args,
        log,
        domain,
        placement.cpu(0),
    )?)];
    // A thread of its own, so that pinning it (and the DDS threads it starts) leaves the
    // bench's main thread where it was.
    let result = std::thread::scope(|scope| {
        scope
            .spawn(|| {
                if let Some(c) = placement.cpu(1) {
                    affinity::pin_current_thread(c);
                }
                match event_loop {
                    Loop::Poll => ping(&mut server, domain, count),
                    Loop::Tokio => ping_async(&mut server, domain, count),
                }
            })
            .join()
            .unwrap_or_else(|_| Err(anyhow::anyhow!("the pinging thread panicked")))
    });
    procs::stop_all(&mut server, Duration::from_secs(3));
    result
}

/// Whether the pinging side has discovered the echo server's endpoints; an error when the server
/// died or was not discovered within 30 s of `t0`.
fn server_found(sh: &Shell, server: &mut [Child], t0: Instant) -> Result<bool> {
    let d = sh.discovery();
    if d.reader_count(PING) >= 1 && d.writer_count(PONG) >= 1 {
        return Ok(true);
    }
    if let Some(st) = server[0].reap(false) {
        bail!("the echo server {}", launch::describe(&st));
    }
    if t0.elapsed() > Duration::from_secs(30) {
        bail!("the echo server was not discovered within 30 s");
    }
    Ok(false)
}

fn ping(server: &mut [Child], domain: u16, count: usize) -> Result<Option<PingPong>> {
    let interrupted = || SIGNALLED.load(Ordering::SeqCst) != 0;
    let mut sh = Shell::new("bench_ping", domain)?;
    let sub = sh.subscription::<AgentState>(PONG, qos::control())?;
    let publ = sh.publisher::<AgentState>(PING, qos::control())?;
    let t0 = Instant::now();
    while !server_found(&sh, server, t0)? {
        if interrupted() {
            return Ok(None);
        }
        sh.wait(Duration::from_millis(20))?;
    }
    let discovery_s = t0.elapsed().as_secs_f64();
    let mut rtt_us = Vec::with_capacity(count);
    for k in 0..(count + WARMUP) as u64 {
        let sent = Instant::now();
        publ.publish(AgentState {
            tick: k,
            ..Default::default()
        })?;
        'wait: loop {
            if interrupted() {
                return Ok(None);
            }
            if sent.elapsed() > Duration::from_secs(5) {
                bail!("ping {k}: no echo within 5 s");
            }
            sh.wait(Duration::from_millis(100))?;
            for m in sub.take_all()? {
                if m.tick == k {
                    break 'wait;
                }
            }
        }
        if k as usize >= WARMUP {
            rtt_us.push(sent.elapsed().as_secs_f64() * 1e6);
        }
    }
    rtt_us.sort_by(f64::total_cmp);
    Ok(Some(PingPong {
        rtt_us,
        discovery_s,
    }))
}

/// [`ping`] on a current-thread tokio runtime with ros2-client's async API.
fn ping_async(server: &mut [Child], domain: u16, count: usize) -> Result<Option<PingPong>> {
    let interrupted = || SIGNALLED.load(Ordering::SeqCst) != 0;
    let (sh, sub, publ, rt) = async_end("bench_ping", domain, PONG, PING)?;
    rt.block_on(async {
        let t0 = Instant::now();
        while !server_found(&sh, server, t0)? {
            if interrupted() {
                return Ok(None);
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let discovery_s = t0.elapsed().as_secs_f64();
        let mut rtt_us = Vec::with_capacity(count);
        for k in 0..(count + WARMUP) as u64 {
            let sent = Instant::now();
            publ.async_publish(AgentState {
                tick: k,
                ..Default::default()
            })
            .await
            .map_err(|e| anyhow::anyhow!("publish on {PING}: {e:?}"))?;
            loop {
                if interrupted() {
                    return Ok(None);
                }
                let left = Duration::from_secs(5).saturating_sub(sent.elapsed());
                match tokio::time::timeout(left, sub.async_take()).await {
                    Ok(Ok((m, _))) if m.tick == k => break,
                    Ok(Ok(_)) => {}
                    Ok(Err(e)) => bail!("receive on {PONG}: {e:?}"),
                    Err(_) => bail!("ping {k}: no echo within 5 s"),
                }
            }
            if k as usize >= WARMUP {
                rtt_us.push(sent.elapsed().as_secs_f64() * 1e6);
            }
        }
        rtt_us.sort_by(f64::total_cmp);
        Ok(Some(PingPong {
            rtt_us,
            discovery_s,
        }))
    })
}

/// `formation bench --loops`: the ping-pong with each event loop, `rounds` times each,
/// alternating (so that a change in the machine's load hits both alike); prints the round-trip
/// quantiles of every round and the median of each loop's medians.
pub fn compare_loops(
    exe: &Path,
    domain: u16,
    count: usize,
    rounds: usize,
    work: &Path,
    placement: &Placement,
) -> Result<i32> {
    let loops = [Loop::Poll, Loop::Tokio];
    let mut p50s: Vec<Vec<f64>> = vec![Vec::new(); loops.len()];
    println!(
        "DDS round trips of formation_msgs/AgentState between two processes, controller QoS, {count} per round, {rounds} rounds per loop"
    );
    println!(
        "{:<28} {:>5} {:>9} {:>9} {:>9}",
        "event loop", "round", "p50 us", "p90 us", "p99 us"
    );
    for round in 1..=rounds {
        for (li, &l) in loops.iter().enumerate() {
            let log = work.join(format!("bench-pong-{li}-{round}.log"));
            let Some(p) = measure(exe, domain, count, &log, placement, l)? else {
                return Ok(ros_shell::process::exit::INTERRUPTED);
            };
            println!(
                "{:<28} {:>5} {:>9.0} {:>9.0} {:>9.0}",
                l.name(),
                round,
                p.rtt(0.5),
                p.rtt(0.9),
                p.rtt(0.99)
            );
            p50s[li].push(p.rtt(0.5));
        }
    }
    for (li, l) in loops.iter().enumerate() {
        let mut v = p50s[li].clone();
        v.sort_by(f64::total_cmp);
        println!(
            "{}: median of the round medians {:.0} us",
            l.name(),
            quantile(&v, 0.5)
        );
    }
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_sorted_samples() {
        let v: Vec<f64> = (1..=101).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 51.0);
        assert_eq!(quantile(&v, 0.99), 100.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 101.0);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
