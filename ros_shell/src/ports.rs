//! The UDP ports of a ROS domain, and a DDS participant that listens on the port it announces.
//!
//! RTPS gives domain d the ports 7400 + 250 d to 7400 + 250 d + 249. RustDDS 0.15.1 takes the
//! first participant id p whose discovery port (7410 + 250 d + 2 p) it can bind, then wants
//! the user-traffic port 7411 + 250 d + 2 p. When another socket holds that port, it listens
//! on any free port instead but still announces the wanted one (`DiscoveredWriterData::new`
//! builds the locator from the participant id). The peers then send everything for that
//! participant's readers, and the repair requests for its reliable writers, to a socket that
//! nobody reads: a node that is never heard from. Any process's sending sockets take ports
//! from the ephemeral range (Linux: 32768-60999, domains 101-214), so there it happens by
//! chance; below it, only a process that binds such a port by hand causes it.
//! [`open_participant`] checks for the clash and opens another participant instead.

use anyhow::Result;
use ros2_client::Context;
use std::collections::HashSet;

/// The UDP ports RTPS gives ROS domain `domain` on this host: 7400 + 250 d and the 250 after
/// it (port base 7400, domain gain 250; the multicast ports, then two unicast ports per
/// participant).
pub fn domain_ports(domain: u16) -> std::ops::RangeInclusive<u32> {
    let base = 7400 + 250 * u32::from(domain);
    base..=base + 249
}

/// How many DDS participants one host can hold in one domain: RTPS 2.5, 9.6.2.3 (default port
/// numbers) gives participant ids 0..=119 (RustDDS, Fast DDS and Cyclone DDS all stop there),
/// since domain d + 1's ports begin where participant 120's would.
pub const PARTICIPANTS_PER_HOST: usize = 120;

/// Refuses a plan of `agents` agent participants and `others` more (the world, a monitor) that
/// needs more than [`PARTICIPANTS_PER_HOST`] participants of one domain on this host (the ones
/// past it would fail one by one at start-up with RustDDS's "Could not find free
/// ParticipantId").
pub fn check_participants_per_host(what: &str, agents: usize, others: usize) -> Result<()> {
    let participants = agents + others;
    if participants > PARTICIPANTS_PER_HOST {
        anyhow::bail!(
            "{what} needs {participants} DDS participants on this host ({agents} agents and {others} more), and RTPS gives one host at most {PARTICIPANTS_PER_HOST} per domain (participant ids 0-119, RTPS 2.5 section 9.6.2.3; any other ROS 2 process on the domain takes one too): run at most {} agents per host (the agents of a team can run on several hosts of one network, docs/distributed.md)",
            PARTICIPANTS_PER_HOST.saturating_sub(others)
        );
    }
    Ok(())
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
/// take theirs ([`open_participant`] then opens another; docs/distributed.md, "Gotchas").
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

/// Whether this process has an IPv4 UDP socket bound to `port` that is not among `before`
/// (socket inodes, [`socket_inodes`] taken earlier): one it opened since. The sockets
/// `/proc/self/net/udp` lists on that local port, against this process's own. `None` if
/// either cannot be read.
pub fn holds_new_udp_port(port: u32, before: &HashSet<u64>) -> Option<bool> {
    let table = std::fs::read_to_string("/proc/self/net/udp").ok()?;
    let on_port = udp_inodes(&table, port);
    let mine = socket_inodes()?;
    Some(
        on_port
            .iter()
            .any(|i| mine.contains(i) && !before.contains(i)),
    )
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

/// How many participants [`open_participant`] opens, at most, looking for one that got its
/// user-traffic port.
pub const TRIES: usize = 4;

/// A participant (a ros2-client [`Context`], made by `make`) on `domain` that listens on the
/// user-traffic port it announces: a socket it opened holds the port of its participant id
/// (a socket of this process that was there before, e.g. of a participant left behind, does
/// not count). While another socket holds that port, the new participant stays open, so that
/// the next one takes another id (the lowest free) and its ports; the ones left behind are
/// dropped (each tells its peers it is gone) once one got its port. After [`TRIES`] the last
/// one is used, with an error in the log. `node` names the node in the log.
pub fn open_participant(
    node: &str,
    domain: u16,
    mut make: impl FnMut() -> Result<Context>,
) -> Result<Context> {
    let mut left_behind = Vec::new();
    loop {
        let before = socket_inodes().unwrap_or_default();
        let context = make()?;
        let pid = context.domain_participant().participant_id();
        let port = user_unicast_port(domain, pid);
        match holds_new_udp_port(port, &before) {
            Some(false) => {}
            Some(true) => return Ok(context),
            None => {
                log::debug!(
                    "{node}: /proc/self cannot be read: the DDS port {port} is not checked"
                );
                return Ok(context);
            }
        }
        let clash = domain_port_clash(domain).map_or(String::new(), |m| format!("; {m}"));
        if left_behind.len() + 1 >= TRIES {
            log::error!(
                "{node}: DDS participant {pid} on domain {domain} could not bind its user-traffic port {port} (another socket holds it), and {TRIES} participants in a row fared the same; it announces that port all the same (RustDDS 0.15.1), so its peers' repair requests and samples may be lost and this node may never be heard from{clash}"
            );
            return Ok(context);
        }
        log::warn!(
            "{node}: DDS participant {pid} on domain {domain} could not bind its user-traffic port {port} (another socket holds it) but would announce it (RustDDS 0.15.1); opening another participant{clash}"
        );
        left_behind.push(context);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn more_participants_than_rtps_ports_are_refused_up_front() {
        assert!(check_participants_per_host("this run", PARTICIPANTS_PER_HOST - 1, 1).is_ok());
        let e = check_participants_per_host("this run", 118, 3)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("121 DDS participants")
                && e.contains("at most 120")
                && e.contains("at most 117 agents"),
            "{e}"
        );
    }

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
    fn only_a_socket_opened_since_counts_as_holding_the_port() {
        let before = socket_inodes().expect("read /proc/self/fd");
        let mine = std::net::UdpSocket::bind("0.0.0.0:0").expect("bind any port");
        let port = u32::from(mine.local_addr().expect("local address").port());
        assert_eq!(holds_new_udp_port(port, &before), Some(true));
        // Already there before (a participant left behind, another context): not new.
        let now = socket_inodes().expect("read /proc/self/fd");
        assert_eq!(holds_new_udp_port(port, &now), Some(false));
        drop(mine);
        assert_eq!(holds_new_udp_port(port, &before), Some(false));
    }
}
