//! Reading what the nodes of a distributed run leave in their logs: the `STATS {json}` line
//! each node prints on stderr when it ends (`ros_shell::stats::print_line`), and the world's
//! start-up time ("every agent is READY and discovered after X s"). Everything here is pure
//! text processing, so it is unit-tested without any process.

use ros_shell::process::Progress;
use serde_json::Value;
use std::collections::BTreeMap;

/// The phases the world times, in the order of a tick.
pub const WORLD_PHASES: [&str; 3] = ["publish", "wait_u", "physics"];
/// The phases each agent times, in the order of a tick.
pub const AGENT_PHASES: [&str; 4] = ["wait_states", "terms", "wait_terms", "u"];

/// One node's `STATS` line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct NodeStats {
    pub node: String,
    pub ticks: u64,
    pub published: u64,
    pub published_bytes: u64,
    pub received: u64,
    pub received_bytes: u64,
    /// Total wall time per phase over the run [us].
    pub phase_us: BTreeMap<String, f64>,
    /// The world's `extra.second_half_ticks` and `extra.second_half_s`: the ticks from the
    /// middle one to the last, and their wall time [s].
    pub second_half_ticks: Option<u64>,
    pub second_half_s: Option<f64>,
}

impl NodeStats {
    /// Mean time of `phase` per tick [us], if the node timed it.
    pub fn per_tick_us(&self, phase: &str) -> Option<f64> {
        let total = *self.phase_us.get(phase)?;
        (self.ticks > 0).then(|| total / self.ticks as f64)
    }
}

/// Parses one log line; `None` unless it is a well-formed `STATS {json}` line.
pub fn parse_stats_line(line: &str) -> Option<NodeStats> {
    let json = line.trim().strip_prefix("STATS ")?;
    let v: Value = serde_json::from_str(json.trim()).ok()?;
    let u = |k: &str| v.get(k).and_then(Value::as_u64).unwrap_or(0);
    let extra = |k: &str| v.get("extra").and_then(|e| e.get(k));
    let phase_us = v
        .get("phase_us")
        .and_then(Value::as_object)
        .map(|m| {
            m.iter()
                .filter_map(|(k, x)| Some((k.clone(), x.as_f64()?)))
                .collect()
        })
        .unwrap_or_default();
    Some(NodeStats {
        node: v.get("node")?.as_str()?.to_string(),
        ticks: v.get("ticks")?.as_u64()?,
        published: u("published"),
        published_bytes: u("published_bytes"),
        received: u("received"),
        received_bytes: u("received_bytes"),
        phase_us,
        second_half_ticks: extra("second_half_ticks").and_then(Value::as_u64),
        second_half_s: extra("second_half_s").and_then(Value::as_f64),
    })
}

/// The last `STATS` line of a log, if any.
pub fn stats_in_log(text: &str) -> Option<NodeStats> {
    text.lines().rev().find_map(parse_stats_line)
}

/// The world's handshake time: "every agent is READY and discovered after X s".
pub fn startup_s(world_log: &str) -> Option<f64> {
    const KEY: &str = "every agent is READY and discovered after ";
    world_log.lines().rev().find_map(|l| {
        let rest = &l[l.find(KEY)? + KEY.len()..];
        rest.split_whitespace().next()?.parse().ok()
    })
}

/// The last progress line of the world's log (`ros_shell::process::Progress`).
pub fn last_progress(world_log: &str) -> Option<Progress> {
    world_log.lines().rev().find_map(Progress::parse)
}

/// What the `STATS` lines of one run add up to. Every field is `None` when no node printed
/// its line (nodes built before the counters existed), or per phase when nobody timed it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunStats {
    /// How many nodes printed a `STATS` line, of how many.
    pub nodes_with_stats: usize,
    pub nodes: usize,
    /// The world's phases, [us per tick], in [`WORLD_PHASES`] order.
    pub world_us: Vec<Option<f64>>,
    /// The agents' phases, mean over the agents [us per tick], in [`AGENT_PHASES`] order.
    pub agent_us: Vec<Option<f64>>,
    /// The slowest agent per phase [us per tick].
    pub agent_max_us: Vec<Option<f64>>,
    /// Messages and serialized bytes per tick, summed over every process.
    pub published_per_tick: Option<f64>,
    pub received_per_tick: Option<f64>,
    /// `None` also when every node counted 0 bytes (`FORMATION_STATS=1` not honoured).
    pub published_bytes_per_tick: Option<f64>,
    pub received_bytes_per_tick: Option<f64>,
    /// Ticks per second over the second half of the run (from its middle tick on), when the
    /// world timed it: the rate once start-up transients (discovery of endpoints made after
    /// the handshake, lines opening) are over.
    pub second_half_ticks_per_s: Option<f64>,
}

/// Adds up the `STATS` lines of one run: `world` is the world's, `agents` one entry per agent
/// (`None` where an agent printed none). `ticks` normalises the traffic (the run's ticks).
pub fn aggregate(world: Option<&NodeStats>, agents: &[Option<NodeStats>], ticks: u64) -> RunStats {
    let all: Vec<&NodeStats> = world.into_iter().chain(agents.iter().flatten()).collect();
    let have: Vec<&NodeStats> = agents.iter().flatten().collect();
    let world_us = WORLD_PHASES
        .iter()
        .map(|p| world.and_then(|w| w.per_tick_us(p)))
        .collect();
    let per_agent =
        |p: &str| -> Vec<f64> { have.iter().filter_map(|a| a.per_tick_us(p)).collect() };
    let agent_us = AGENT_PHASES
        .iter()
        .map(|p| {
            let v = per_agent(p);
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect();
    let agent_max_us = AGENT_PHASES
        .iter()
        .map(|p| per_agent(p).into_iter().reduce(f64::max))
        .collect();
    let complete = world.is_some() && have.len() == agents.len() && ticks > 0;
    let per_tick = |f: fn(&NodeStats) -> u64| -> Option<f64> {
        complete.then(|| all.iter().map(|s| f(s)).sum::<u64>() as f64 / ticks as f64)
    };
    let nonzero = |x: Option<f64>| x.filter(|b| *b > 0.0);
    RunStats {
        nodes_with_stats: all.len(),
        nodes: agents.len() + 1,
        world_us,
        agent_us,
        agent_max_us,
        published_per_tick: per_tick(|s| s.published),
        received_per_tick: per_tick(|s| s.received),
        published_bytes_per_tick: nonzero(per_tick(|s| s.published_bytes)),
        received_bytes_per_tick: nonzero(per_tick(|s| s.received_bytes)),
        second_half_ticks_per_s: world
            .and_then(|w| Some((w.second_half_ticks?, w.second_half_s?)))
            .filter(|&(_, s)| s > 0.0)
            .map(|(n, s)| n as f64 / s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WORLD: &str = r#"STATS {"node":"/world","ticks":100,"published":1200,"published_bytes":240000,"received":400,"received_bytes":40000,"phase_us":{"publish":5000.0,"wait_u":60000.0,"physics":20000.0},"extra":null}"#;

    fn agent(id: u32, terms: f64) -> String {
        format!(
            r#"STATS {{"node":"/agent_{id}","ticks":100,"published":200,"published_bytes":30000,"received":700,"received_bytes":90000,"phase_us":{{"wait_states":1000,"terms":{terms},"wait_terms":3000,"u":500}},"extra":{{}}}}"#
        )
    }

    #[test]
    fn a_stats_line_is_read_field_by_field() {
        let s = parse_stats_line(WORLD).unwrap();
        assert_eq!(s.node, "/world");
        assert_eq!(s.ticks, 100);
        assert_eq!(
            (s.published, s.published_bytes, s.received, s.received_bytes),
            (1200, 240000, 400, 40000)
        );
        assert_eq!(s.per_tick_us("wait_u"), Some(600.0));
        assert_eq!(s.per_tick_us("terms"), None);
    }

    #[test]
    fn other_lines_and_broken_json_are_not_stats() {
        for l in [
            "",
            "[0.5 INFO world_node] /world: done",
            "STATS",
            "STATS {not json",
            r#"STATS {"ticks":3}"#,
            r#"xSTATS {"node":"/world","ticks":3}"#,
        ] {
            assert_eq!(parse_stats_line(l), None, "{l:?}");
        }
        // Leading whitespace and missing counters are fine.
        let s = parse_stats_line(r#"  STATS {"node":"/agent_1","ticks":0}"#).unwrap();
        assert_eq!((s.published, s.ticks), (0, 0));
        assert_eq!(s.per_tick_us("terms"), None);
    }

    #[test]
    fn the_last_stats_line_of_a_log_counts() {
        let log = format!(
            "[0.1 INFO] starting\n{}\nPROGRESS 10 100 0.1 1e-1 500\n{}\n[2.0 INFO] bye\n",
            agent(1, 1.0),
            agent(1, 2000.0)
        );
        assert_eq!(stats_in_log(&log).unwrap().per_tick_us("terms"), Some(20.0));
        assert_eq!(stats_in_log("no stats here\n"), None);
        let p = last_progress(&log).unwrap();
        assert_eq!((p.tick, p.ticks), (10, 100));
        assert_eq!(last_progress("PROGRESS x"), None);
    }

    #[test]
    fn startup_time_comes_from_the_world_log() {
        let log = "[0.01 INFO world_node] /world: scenario \"paper\"\n\
                   [0.42 INFO world_node] /world: every agent is READY and discovered after 0.37 s\n";
        assert_eq!(startup_s(log), Some(0.37));
        assert_eq!(startup_s("[1.0 INFO] /world: waiting for: /agent_2"), None);
    }

    #[test]
    fn a_run_adds_up_per_tick() {
        let w = parse_stats_line(WORLD).unwrap();
        let a: Vec<Option<NodeStats>> = vec![
            parse_stats_line(&agent(1, 1000.0)),
            parse_stats_line(&agent(2, 3000.0)),
        ];
        let r = aggregate(Some(&w), &a, 100);
        assert_eq!((r.nodes_with_stats, r.nodes), (3, 3));
        assert_eq!(r.world_us, vec![Some(50.0), Some(600.0), Some(200.0)]);
        assert_eq!(
            r.agent_us,
            vec![Some(10.0), Some(20.0), Some(30.0), Some(5.0)]
        );
        assert_eq!(r.agent_max_us[1], Some(30.0));
        assert_eq!(r.published_per_tick, Some(16.0)); // (1200 + 2 * 200) / 100
        assert_eq!(r.received_per_tick, Some(18.0));
        assert_eq!(r.published_bytes_per_tick, Some(3000.0));
        assert_eq!(r.received_bytes_per_tick, Some(2200.0));
        assert_eq!(r.second_half_ticks_per_s, None); // the world's extra is null
    }

    #[test]
    fn the_second_half_rate_comes_from_the_world() {
        let w = parse_stats_line(&WORLD.replace(
            r#""extra":null"#,
            r#""extra":{"second_half_ticks":51,"second_half_s":0.25,"lost":0}"#,
        ))
        .unwrap();
        assert_eq!(w.second_half_s, Some(0.25));
        // 101 ticks: from tick 50 on, 51 ticks in 0.25 s.
        let r = aggregate(Some(&w), &[], 101);
        assert_eq!(r.second_half_ticks_per_s, Some(204.0));
        let zero = NodeStats {
            second_half_s: Some(0.0),
            ..w
        };
        assert_eq!(
            aggregate(Some(&zero), &[], 101).second_half_ticks_per_s,
            None
        );
    }

    #[test]
    fn missing_stats_give_none_not_zero() {
        let r = aggregate(None, &[None, None], 100);
        assert_eq!((r.nodes_with_stats, r.nodes), (0, 3));
        assert!(r.world_us.iter().chain(&r.agent_us).all(Option::is_none));
        assert_eq!(r.published_per_tick, None);
        assert_eq!(r.published_bytes_per_tick, None);
        // One agent silent: the phase means use the others, the traffic totals are unknown.
        let w = parse_stats_line(WORLD).unwrap();
        let r = aggregate(Some(&w), &[parse_stats_line(&agent(1, 1000.0)), None], 100);
        assert_eq!(r.agent_us[1], Some(10.0));
        assert_eq!(r.published_per_tick, None);
        // Counted messages but no bytes (FORMATION_STATS not honoured): bytes unknown.
        let mut w0 = w.clone();
        w0.published_bytes = 0;
        w0.received_bytes = 0;
        let r = aggregate(Some(&w0), &[], 100);
        assert_eq!(r.published_per_tick, Some(12.0));
        assert_eq!(r.published_bytes_per_tick, None);
    }
}
