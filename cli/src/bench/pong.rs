//! The reference: what one DDS hop costs on this machine with the project's plumbing.
//!
//! `formation bench --pong` (hidden; started by the bench as a child process) echoes
//! `formation_msgs/AgentState` (136 bytes of CDR, the state message of a tick) from
//! `/bench/ping` to `/bench/pong`; the bench itself sends one sample at a time and times the
//! round trips. Both ends use `ros_shell` with the controller QoS, as the nodes do. A lockstep
//! tick has three such hops on its critical path (state -> gradient terms -> u_i), so the best
//! a tick can cost, with no computation and no fan-out, is 1.5 round trips.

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

/// The echo server (`formation bench --pong`): runs until SIGTERM/SIGINT (or 10 minutes).
pub fn serve() -> Result<i32> {
    ros_shell::install_signal_handlers();
    let domain = ros_shell::domain_id_from_env()?;
    let mut sh = Shell::new("bench_pong", domain)?;
    let sub = sh.subscription::<AgentState>(PING, qos::control())?;
    let publ = sh.publisher::<AgentState>(PONG, qos::control())?;
    let t0 = Instant::now();
    while !ros_shell::stop_requested() && t0.elapsed() < Duration::from_secs(600) {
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
) -> Result<Option<PingPong>> {
    let args = ["bench".to_string(), "--pong".to_string()];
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
                ping(&mut server, domain, count)
            })
            .join()
            .unwrap_or_else(|_| Err(anyhow::anyhow!("the pinging thread panicked")))
    });
    procs::stop_all(&mut server, Duration::from_secs(3));
    result
}

fn ping(server: &mut [Child], domain: u16, count: usize) -> Result<Option<PingPong>> {
    let interrupted = || SIGNALLED.load(Ordering::SeqCst) != 0;
    let mut sh = Shell::new("bench_ping", domain)?;
    let sub = sh.subscription::<AgentState>(PONG, qos::control())?;
    let publ = sh.publisher::<AgentState>(PING, qos::control())?;
    let t0 = Instant::now();
    loop {
        let d = sh.discovery();
        if d.reader_count(PING) >= 1 && d.writer_count(PONG) >= 1 {
            break;
        }
        if interrupted() {
            return Ok(None);
        }
        if let Some(st) = server[0].reap(false) {
            bail!("the echo server {}", launch::describe(&st));
        }
        if t0.elapsed() > Duration::from_secs(30) {
            bail!("the echo server was not discovered within 30 s");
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
