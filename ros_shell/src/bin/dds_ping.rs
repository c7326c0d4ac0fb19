//! One-hop latency of the project's DDS plumbing: `dds_ping pong` echoes
//! `formation_msgs/AgentState` from `/ping` to `/pong`; `dds_ping ping [COUNT]` sends COUNT
//! samples one at a time and prints the round-trip statistics (one hop = half a round trip).
//! Both use the controller QoS (`ros_shell::qos::control`) and `ROS_DOMAIN_ID`.

use anyhow::{bail, Result};
use formation_msgs::formation_msgs::AgentState;
use ros_shell::{qos, Shell};
use std::time::{Duration, Instant};

fn main() -> Result<()> {
    ros_shell::init_logging();
    ros_shell::install_signal_handlers();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let domain = ros_shell::domain_id_from_env()?;
    match args.first().map(String::as_str) {
        Some("pong") => pong(domain),
        Some("ping") => {
            let count = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(2000);
            ping(domain, count)
        }
        _ => bail!("usage: dds_ping pong | dds_ping ping [COUNT]"),
    }
}

fn pong(domain: u16) -> Result<()> {
    let mut sh = Shell::new("dds_pong", domain)?;
    let sub = sh.subscription::<AgentState>("/ping", qos::control())?;
    let publ = sh.publisher::<AgentState>("/pong", qos::control())?;
    while !ros_shell::stop_requested() {
        sh.wait(Duration::from_millis(200))?;
        for m in sub.take_all()? {
            publ.publish(m)?;
        }
    }
    Ok(())
}

fn ping(domain: u16, count: usize) -> Result<()> {
    let mut sh = Shell::new("dds_ping", domain)?;
    let sub = sh.subscription::<AgentState>("/pong", qos::control())?;
    let publ = sh.publisher::<AgentState>("/ping", qos::control())?;
    let t0 = Instant::now();
    loop {
        let d = sh.discovery();
        if d.reader_count("/ping") >= 1 && d.writer_count("/pong") >= 1 {
            break;
        }
        if t0.elapsed() > Duration::from_secs(30) {
            bail!("no pong after 30 s");
        }
        sh.wait(Duration::from_millis(20))?;
    }
    let discovered = t0.elapsed();
    let mut rtts = Vec::with_capacity(count);
    for k in 0..(count as u64 + 50) {
        let sent = Instant::now();
        publ.publish(AgentState {
            tick: k,
            ..Default::default()
        })?;
        'wait: loop {
            if sent.elapsed() > Duration::from_secs(5) {
                bail!("ping {k} lost");
            }
            sh.wait(Duration::from_millis(100))?;
            for m in sub.take_all()? {
                if m.tick == k {
                    break 'wait;
                }
            }
        }
        if k >= 50 {
            rtts.push(sent.elapsed().as_secs_f64() * 1e6);
        }
    }
    rtts.sort_by(f64::total_cmp);
    let pct = |p: f64| rtts[((rtts.len() - 1) as f64 * p) as usize];
    let mean = rtts.iter().sum::<f64>() / rtts.len() as f64;
    println!(
        "discovery {:.0} ms; {} round trips: mean {:.0} us, p50 {:.0} us, p90 {:.0} us, p99 {:.0} us, max {:.0} us (one hop ~ {:.0} us)",
        discovered.as_secs_f64() * 1e3,
        rtts.len(),
        mean,
        pct(0.5),
        pct(0.9),
        pct(0.99),
        pct(1.0),
        pct(0.5) / 2.0
    );
    Ok(())
}
