//! Per-process traffic counters and the `STATS` line the nodes print when they end.
//!
//! Messages are always counted (relaxed atomics). Serialized sizes cost one extra CDR encode
//! per message, so bytes are counted only when the environment variable `FORMATION_STATS=1`
//! is set (what `formation bench` does). The nodes print one line at the end of a run on
//! stderr, `STATS {json}`, which `formation bench` reads:
//!
//! ```text
//! STATS {"node":"/agent_3","ticks":3000,"published":9000,"published_bytes":..,"received":..,
//!        "received_bytes":..,"phase_us":{"wait_states":..,"terms":..,"wait_terms":..,"u":..}}
//! ```

use ros2_client::dds::rustdds::cdr_encoding;
use serde::Serialize;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

static PUBLISHED: AtomicU64 = AtomicU64::new(0);
static PUBLISHED_BYTES: AtomicU64 = AtomicU64::new(0);
static RECEIVED: AtomicU64 = AtomicU64::new(0);
static RECEIVED_BYTES: AtomicU64 = AtomicU64::new(0);

/// Whether serialized sizes are counted (`FORMATION_STATS=1`).
pub fn bytes_enabled() -> bool {
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| std::env::var("FORMATION_STATS").is_ok_and(|v| v == "1"))
}

/// The CDR payload size of a message plus the 4-byte encapsulation header: the encoder runs
/// into a writer that only counts (into a `Vec`, the count cost an allocation and a copy per
/// message: 5 % of a 64-agent node's time, each one's states message being 9.5 kB).
fn wire_size<M: Serialize>(m: &M) -> u64 {
    let mut count = ByteCount(0);
    cdr_encoding::to_writer::<M, byteorder::LittleEndian, _>(&mut count, m)
        .map_or(0, |()| count.0 + 4)
}

/// An `io::Write` that keeps nothing but the number of bytes written to it.
struct ByteCount(u64);

impl std::io::Write for ByteCount {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0 += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

pub(crate) fn count_published<M: Serialize>(m: &M) {
    PUBLISHED.fetch_add(1, Ordering::Relaxed);
    if bytes_enabled() {
        PUBLISHED_BYTES.fetch_add(wire_size(m), Ordering::Relaxed);
    }
}

pub(crate) fn count_received<M: Serialize>(m: &M) {
    RECEIVED.fetch_add(1, Ordering::Relaxed);
    if bytes_enabled() {
        RECEIVED_BYTES.fetch_add(wire_size(m), Ordering::Relaxed);
    }
}

/// Totals of this process so far.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Traffic {
    pub published: u64,
    /// 0 unless `FORMATION_STATS=1`.
    pub published_bytes: u64,
    pub received: u64,
    /// 0 unless `FORMATION_STATS=1`.
    pub received_bytes: u64,
}

/// This process's traffic so far.
pub fn traffic() -> Traffic {
    Traffic {
        published: PUBLISHED.load(Ordering::Relaxed),
        published_bytes: PUBLISHED_BYTES.load(Ordering::Relaxed),
        received: RECEIVED.load(Ordering::Relaxed),
        received_bytes: RECEIVED_BYTES.load(Ordering::Relaxed),
    }
}

/// Wall time spent per phase of the tick loop, summed over the run.
#[derive(Debug, Clone, Default)]
pub struct Phases {
    names: Vec<&'static str>,
    totals: Vec<Duration>,
}

impl Phases {
    /// Phases in the order they are printed.
    pub fn new(names: &[&'static str]) -> Phases {
        Phases {
            names: names.to_vec(),
            totals: vec![Duration::ZERO; names.len()],
        }
    }
    /// Adds the time since `*since` to phase `i` and restarts `*since`.
    pub fn lap(&mut self, i: usize, since: &mut Instant) {
        let now = Instant::now();
        self.totals[i] += now - *since;
        *since = now;
    }
    /// Adds `d` to phase `i`.
    pub fn add(&mut self, i: usize, d: Duration) {
        self.totals[i] += d;
    }
}

/// Prints the `STATS {json}` line on stderr.
pub fn print_line(node: &str, ticks: u64, phases: &Phases, extra: serde_json::Value) {
    let phase_us: serde_json::Map<String, serde_json::Value> = phases
        .names
        .iter()
        .zip(&phases.totals)
        .map(|(n, d)| ((*n).to_string(), serde_json::json!(d.as_secs_f64() * 1e6)))
        .collect();
    let t = traffic();
    let line = serde_json::json!({
        "node": node,
        "ticks": ticks,
        "published": t.published,
        "published_bytes": t.published_bytes,
        "received": t.received,
        "received_bytes": t.received_bytes,
        "phase_us": phase_us,
        "extra": extra,
    });
    eprintln!("STATS {line}");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_accumulate_in_order() {
        let mut p = Phases::new(&["a", "b"]);
        p.add(0, Duration::from_micros(5));
        p.add(1, Duration::from_micros(7));
        p.add(0, Duration::from_micros(5));
        assert_eq!(
            p.totals,
            vec![Duration::from_micros(10), Duration::from_micros(7)]
        );
    }

    #[test]
    fn wire_size_counts_the_encapsulation_header() {
        // a u64 alone: 8 bytes of payload + 4 of header
        assert_eq!(wire_size(&7u64), 12);
    }

    #[test]
    fn wire_size_is_the_length_of_the_encoding() {
        // alignment padding included: a u8 then a u64 is 1 + 7 + 8 bytes
        let m = (1u8, 2u64, String::from("agent_3"), vec![1.5f64, -2.0]);
        let encoded = cdr_encoding::to_vec::<_, byteorder::LittleEndian>(&m).map(|v| v.len());
        assert_eq!(encoded.ok().map(|n| n as u64 + 4), Some(wire_size(&m)));
        assert_eq!(wire_size(&(1u8, 2u64)), 4 + 16);
    }
}
