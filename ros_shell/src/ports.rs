//! The UDP ports of a ROS domain, and what a node's DDS participant listens on.
//!
//! RTPS gives domain d the ports 7400 + 250 d to 7400 + 250 d + 249: participant id p has
//! the discovery port 7410 + 250 d + 2 p and the user-traffic port 7411 + 250 d + 2 p, for
//! p in 0..=119. RustDDS takes the first id whose discovery port it can bind. Two cases leave
//! a participant on other ports, and the vendored RustDDS announces the ports it bound in
//! both (docs/upstream/rustdds-past-the-port-map.md; upstream 0.15.1 announced its writers on
//! the id's user-traffic port, so a node whose port another socket held was never heard
//! from):
//! * another socket holds the id's user-traffic port: any process's sending sockets take
//!   ports from the ephemeral range (Linux: 32768-60999, domains 101-214), so there it
//!   happens by chance;
//! * all 120 ids of the domain are taken on this host (more than 120 participants): the
//!   participant gets the id [`PAST_PORT_MAP`] and ports of the system's choosing.
//!
//! [`log_participant_ports`] says which, in the node's log.

use ros2_client::dds::rustdds;
use ros2_client::Context;
use std::collections::HashSet;

/// The participant id of a participant that found all of its domain's RTPS ids taken on this
/// host and listens on ports of the system's choosing (vendored RustDDS,
/// `PARTICIPANT_ID_PAST_PORT_MAP`).
pub const PAST_PORT_MAP: u16 = rustdds::PARTICIPANT_ID_PAST_PORT_MAP;

/// The UDP ports RTPS gives ROS domain `domain` on this host: 7400 + 250 d and the 250 after
/// it (port base 7400, domain gain 250; the multicast ports, then two unicast ports per
/// participant).
pub fn domain_ports(domain: u16) -> std::ops::RangeInclusive<u32> {
    let base = 7400 + 250 * u32::from(domain);
    base..=base + 249
}

/// This machine's ephemeral port range (`/proc/sys/net/ipv4/ip_local_port_range`), from which
/// the kernel gives every unbound sending socket its port; `None` if it cannot be read.
pub fn ephemeral_ports() -> Option<std::ops::RangeInclusive<u32>> {
    let text = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range").ok()?;
    let mut it = text.split_whitespace().map(|x| x.parse::<u32>().ok());
    match (it.next()??, it.next()??) {
        (lo, hi) if lo <= hi => Some(lo..=hi),
        _ => None,
    }
}

/// Why a participant of `domain` can find its port taken here by chance, if it can: the
/// domain's ports lie inside the ephemeral range, from which every process's sending sockets
/// take theirs (the participant then listens on another port; docs/distributed.md, "Gotchas").
pub fn domain_port_clash(domain: u16) -> Option<String> {
    port_clash_with(domain, &ephemeral_ports()?)
}

/// [`domain_port_clash`] against a given ephemeral range.
pub fn port_clash_with(domain: u16, ephemeral: &std::ops::RangeInclusive<u32>) -> Option<String> {
    let ports = domain_ports(domain);
    if ports.start() > ephemeral.end() || ephemeral.start() > ports.end() {
        return None;
    }
    let safe = match (0..=232u16)
        .rev()
        .find(|&d| domain_ports(d).end() < ephemeral.start())
    {
        Some(d) => format!("domains 0-{d} lie below that range here"),
        None => "no domain lies below that range here".to_string(),
    };
    Some(format!(
        "ROS domain {domain} uses UDP ports {}-{}, inside this machine's ephemeral port range {}-{} (net.ipv4.ip_local_port_range), from which every process's sending sockets take theirs; {safe}",
        ports.start(),
        ports.end(),
        ephemeral.start(),
        ephemeral.end(),
    ))
}

/// The unicast user-traffic port RTPS gives participant `pid` of `domain`:
/// 7400 + 250 d + 11 + 2 p.
pub fn user_unicast_port(domain: u16, pid: u16) -> u32 {
    domain_ports(domain).start() + 11 + 2 * u32::from(pid)
}

/// The inodes of this process's sockets (its `/proc/self/fd` links `socket:[N]`); `None` if
/// they cannot be read.
pub fn socket_inodes() -> Option<HashSet<u64>> {
    let fds = std::fs::read_dir("/proc/self/fd").ok()?;
    Some(
        fds.flatten()
            .filter_map(|fd| {
                let target = std::fs::read_link(fd.path()).ok()?;
                let t = target.to_str()?;
                t.strip_prefix("socket:[")?.strip_suffix(']')?.parse().ok()
            })
            .collect(),
    )
}

/// Whether this process has an IPv4 UDP socket bound to `port`: the sockets
/// `/proc/self/net/udp` lists on that local port, against this process's own. `None` if
/// either cannot be read.
pub fn holds_udp_port(port: u32) -> Option<bool> {
    let table = std::fs::read_to_string("/proc/self/net/udp").ok()?;
    let mine = socket_inodes()?;
    Some(udp_inodes(&table, port).iter().any(|i| mine.contains(i)))
}

/// The inodes of the sockets bound to local port `port` in a `/proc/net/udp` table (columns:
/// `sl local_address rem_address st tx_queue:rx_queue tr:tm->when retrnsmt uid timeout inode
/// ...`, addresses as `HEXIP:HEXPORT`).
fn udp_inodes(table: &str, port: u32) -> Vec<u64> {
    table
        .lines()
        .skip(1)
        .filter_map(|line| {
            let cols: Vec<&str> = line.split_whitespace().collect();
            let local_port = cols.get(1)?.rsplit(':').next()?;
            let p = u32::from_str_radix(local_port, 16).ok()?;
            (p == port).then(|| cols.get(9)?.parse().ok())?
        })
        .collect()
}

/// Logs the DDS participant `context` of node `node` on `domain` got: its id, and, when it
/// does not listen on its id's RTPS user-traffic port (another socket holds that port, or
/// the id is [`PAST_PORT_MAP`]), that it listens on others and announces those. Either is
/// harmless with the vendored RustDDS; the line says why a capture shows other ports.
pub fn log_participant_ports(node: &str, domain: u16, context: &Context) {
    let pid = context.domain_participant().participant_id();
    if pid >= PAST_PORT_MAP {
        log::info!(
            "{node}: DDS participant past the RTPS port map: all {PAST_PORT_MAP} participant ids of domain {domain} are taken on this host, so it listens on ports of the system's choosing and announces those (peers find it through multicast discovery)"
        );
        return;
    }
    let port = user_unicast_port(domain, pid);
    match holds_udp_port(port) {
        Some(true) => log::debug!("{node}: DDS participant {pid} on domain {domain}"),
        Some(false) => {
            let clash = domain_port_clash(domain).map_or(String::new(), |m| format!("; {m}"));
            log::info!(
                "{node}: DDS participant {pid} on domain {domain}: another socket holds its RTPS user-traffic port {port}, so it listens on a port of the system's choosing and announces that one{clash}"
            );
        }
        None => log::debug!(
            "{node}: DDS participant {pid} on domain {domain} (/proc/self cannot be read: its ports are not checked)"
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_domain_clashes_only_when_its_ports_meet_the_ephemeral_range() {
        let linux = 32768..=60999;
        assert_eq!(domain_ports(0), 7400..=7649);
        assert_eq!(domain_ports(100), 32400..=32649);
        assert!(port_clash_with(0, &linux).is_none());
        assert!(port_clash_with(100, &linux).is_none());
        let m = port_clash_with(101, &linux).expect("101 reaches 32768");
        assert!(
            m.contains("ports 32650-32899") && m.contains("domains 0-100 lie below"),
            "{m}"
        );
        assert!(port_clash_with(150, &linux).is_some());
        assert!(port_clash_with(214, &linux).is_some()); // 60900..=61149
        assert!(port_clash_with(215, &linux).is_none()); // 61150..
        let low = 1024..=65535;
        assert!(port_clash_with(0, &low).is_some_and(|m| m.contains("no domain lies below")));
    }

    #[test]
    fn user_ports_follow_the_rtps_formula() {
        assert_eq!(user_unicast_port(0, 0), 7411);
        assert_eq!(user_unicast_port(3, 0), 8161);
        assert_eq!(user_unicast_port(3, 2), 8165);
        assert!(domain_ports(3).contains(&user_unicast_port(3, 119)));
    }

    #[test]
    fn udp_table_rows_give_the_inodes_of_a_port() {
        let table = "\
   sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid  timeout inode ref pointer drops
  101: 00000000:1FE1 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 4242 2 0000000000000000 0
  102: 0100007F:1FE1 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 4343 2 0000000000000000 0
  103: 00000000:1FE3 00000000:0000 07 00000000:00000000 00:00000000 00000000     0        0 99 2 0000000000000000 0
  garbage
";
        assert_eq!(udp_inodes(table, 8161), [4242, 4343]);
        assert_eq!(udp_inodes(table, 8163), [99]);
        assert!(udp_inodes(table, 7411).is_empty());
    }

    #[test]
    fn a_socket_of_this_process_holds_its_port() {
        let mine = std::net::UdpSocket::bind("0.0.0.0:0").expect("bind any port");
        let port = u32::from(mine.local_addr().expect("local address").port());
        assert_eq!(holds_udp_port(port), Some(true));
        drop(mine);
        assert_eq!(holds_udp_port(port), Some(false));
    }

    #[test]
    fn the_id_past_the_port_map_is_the_first_without_rtps_ports() {
        assert!(domain_ports(0).contains(&user_unicast_port(0, PAST_PORT_MAP - 1)));
        assert!(!domain_ports(0).contains(&user_unicast_port(0, PAST_PORT_MAP)));
    }
}
