//! `formation_record`: records a formation run in an MCAP file that `ros2 bag info` / `ros2 bag
//! play` (rosbag2's MCAP storage plugin) and Foxglove open.
//!
//! * Profile `ros2`; one channel per topic, message encoding `cdr`; one schema per type, named
//!   `package/msg/Type`, encoding `ros2msg`, holding the complete `.msg` definition the way
//!   rosbag2 writes it ([`schema::full_text`]).
//! * Message bytes are exactly what goes on the wire: the 4-byte CDR little-endian
//!   encapsulation header `00 01 00 00`, then the message serialized by the same CDR encoder
//!   ros2-client uses (`cdr_encoding`, re-exported by RustDDS).
//! * `log_time` = `publish_time` = the message's simulation time in nanoseconds (the stamp of
//!   its control tick); the first tick is t = 0.
//! * Chunked (1 MiB), zstd by default, with message indexes, chunk indexes and the statistics
//!   record (rosbag2 reads the message counts from it). Messages are written in log-time order:
//!   a short reorder window ([`Recorder::advance`]) absorbs the jitter of messages that arrive
//!   over DDS a little after later ones; anything older than the window is still written
//!   (MCAP allows it) and counted as late.
//! * A metadata record `formation` (scenario, mode, clock, control period, ticks, agents) and
//!   the scenario as an attachment `scenario.yaml`.
//!
//! The [`Recorder`] encodes each message once and hands it to its [`Sink`]s: the MCAP file
//! ([`McapSink`]) and the live view ([`live::LiveSink`], the Foxglove WebSocket protocol), so
//! the channel list is defined once and `--record` and `--live` carry the same stream.
//!
//! [`sim::simulate`] runs the in-process simulator and records the message stream the
//! distributed run puts on the wire; [`node::WorldRecorder`] is the recorder of `world_node`.

use anyhow::{anyhow, Context as _, Result};
use byteorder::LittleEndian;
use formation_msgs::builtin_interfaces::Time;
use formation_msgs::RosMessage;
use ros_shell::ros2_client::dds::rustdds::cdr_encoding;
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

pub mod live;
pub mod mcap_sink;
pub mod node;
pub mod schema;
pub mod sim;
pub mod tools;

pub use mcap_sink::McapSink;

pub use mcap;

/// The CDR little-endian encapsulation header (representation identifier `CDR_LE`, options 0).
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// The MCAP profile of ROS 2 recordings.
pub const PROFILE: &str = "ros2";

/// A message as it travels on the wire: encapsulation header + CDR little endian.
pub fn encode<M: RosMessage>(msg: &M) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(256);
    out.extend_from_slice(&CDR_LE_HEADER);
    cdr_encoding::to_writer::<M, LittleEndian, _>(&mut out, msg)
        .map_err(|e| anyhow!("CDR encoding of {} failed: {e}", M::ros_type_name()))?;
    Ok(out)
}

/// A message back from its wire bytes (encapsulation header checked).
pub fn decode<M: RosMessage>(bytes: &[u8]) -> Result<M> {
    let body = bytes.strip_prefix(&CDR_LE_HEADER[..]).ok_or_else(|| {
        anyhow!(
            "not CDR little endian: header {:02x?}",
            &bytes[..bytes.len().min(4)]
        )
    })?;
    let (m, _) = cdr_encoding::from_bytes::<M, LittleEndian>(body)
        .map_err(|e| anyhow!("CDR decoding of {} failed: {e}", M::ros_type_name()))?;
    Ok(m)
}

/// Integer nanoseconds of a stamp (negative stamps clamp to 0).
pub fn nanos(t: Time) -> u64 {
    t.to_nanos().unwrap_or(0)
}

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    #[default]
    Zstd,
    Lz4,
    None,
}

/// How to write the file.
#[derive(Debug, Clone)]
pub struct Options {
    pub compression: Compression,
    /// Target uncompressed chunk size [bytes].
    pub chunk_size: u64,
    /// Messages are held back this long (in simulation time) to be written in log-time order.
    pub reorder_window_ns: u64,
    /// Topics this file does not hold (their messages go to the other sinks only).
    pub exclude_topics: Vec<String>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            compression: Compression::Zstd,
            chunk_size: 1024 * 1024,
            reorder_window_ns: 0,
            exclude_topics: Vec::new(),
        }
    }
}

/// What a finished recording holds (or what a live view sent).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    pub messages: u64,
    /// Per topic: (type, message count).
    pub topics: BTreeMap<String, (String, u64)>,
    /// Messages that arrived after the reorder window had passed their time (written out of
    /// log-time order).
    pub late: u64,
    /// File size [bytes] (0 for a live view).
    pub bytes: u64,
}

impl std::fmt::Display for Stats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} messages on {} topics, {:.1} MB",
            self.messages,
            self.topics.len(),
            self.bytes as f64 / 1e6
        )?;
        if self.late > 0 {
            write!(f, " ({} written out of time order)", self.late)?;
        }
        Ok(())
    }
}

/// A channel of the recording, as every sink sees it: one topic, one type, its schema.
#[derive(Debug, Clone)]
pub struct ChannelInfo {
    /// The recorder's id of the channel (0, 1, ... in order of creation).
    pub id: u16,
    pub topic: String,
    /// `package/msg/Type`.
    pub type_name: String,
    /// The complete `ros2msg` definition ([`schema::full_text`]).
    pub schema: std::sync::Arc<str>,
}

/// Where the recorded message stream goes: an MCAP file ([`McapSink`]), a live view
/// ([`live::LiveSink`]). The [`Recorder`] keeps the one channel list and encodes each message
/// once; every sink gets the same channels and the same bytes.
pub trait Sink {
    /// For log lines: the file, or the address served.
    fn describe(&self) -> String;
    /// Whether this sink carries `topic` at all (asked once, when its channel is created).
    fn accepts(&self, _topic: &str) -> bool {
        true
    }
    /// A new channel (only channels the sink accepts).
    fn add_channel(&mut self, ch: &ChannelInfo) -> Result<()>;
    /// Whether the sink needs the bytes of a message on `ch` now (a live view without a
    /// subscriber does not: the message is then not even encoded).
    fn wants(&self, _ch: &ChannelInfo) -> bool {
        true
    }
    /// One message: `data` is the CDR encapsulation header and the CDR bytes; `log_time` its
    /// simulation time [ns].
    fn message(
        &mut self,
        ch: &ChannelInfo,
        sequence: u32,
        log_time: u64,
        data: &[u8],
    ) -> Result<()>;
    /// Simulation time has reached `now` [ns].
    fn advance(&mut self, _now: u64) -> Result<()> {
        Ok(())
    }
    /// A metadata record (MCAP only).
    fn metadata(&mut self, _name: &str, _entries: &BTreeMap<String, String>) -> Result<()> {
        Ok(())
    }
    /// An attachment (MCAP only).
    fn attach(&mut self, _name: &str, _media_type: &str, _data: &[u8]) -> Result<()> {
        Ok(())
    }
    /// Writes what is held back and closes; what the sink carried.
    fn finish(&mut self) -> Result<Stats>;
}

struct Channel {
    info: ChannelInfo,
    sequence: u32,
    /// Indexes (into `Inner::sinks`) of the sinks that carry this channel.
    sinks: Vec<usize>,
}

struct Inner {
    sinks: Vec<Box<dyn Sink>>,
    schemas: HashMap<String, std::sync::Arc<str>>,
    channels: HashMap<String, Channel>,
    /// The first error; the recorder stops writing after it.
    error: Option<String>,
    finished: bool,
}

/// The message stream of a run, encoded once and fanned out to its sinks (an MCAP file, a
/// live view, or both). Single-threaded; every method takes `&self` so that a node can record
/// from wherever it publishes.
///
/// Dropping an unfinished recorder finishes every sink (an interrupted run still leaves a
/// valid file); [`Recorder::finish`] does the same and reports errors.
pub struct Recorder {
    inner: RefCell<Inner>,
    what: String,
}

impl Recorder {
    /// An MCAP file only: creates (truncates) `path`; its folder is created if missing.
    pub fn create(path: &Path, opts: &Options) -> Result<Recorder> {
        Ok(Recorder::new(vec![Box::new(McapSink::create(path, opts)?)]))
    }

    /// A recorder writing to `sinks` (the first one's [`Stats`] are what
    /// [`Recorder::finish`] returns).
    pub fn new(sinks: Vec<Box<dyn Sink>>) -> Recorder {
        let what = sinks
            .iter()
            .map(|s| s.describe())
            .collect::<Vec<_>>()
            .join(" and ");
        Recorder {
            inner: RefCell::new(Inner {
                sinks,
                schemas: HashMap::new(),
                channels: HashMap::new(),
                error: None,
                finished: false,
            }),
            what,
        }
    }

    /// Where the stream goes (for log lines).
    pub fn describe(&self) -> &str {
        &self.what
    }

    /// The first error, if writing failed (the recorder then writes nothing more).
    pub fn error(&self) -> Option<String> {
        self.inner.borrow().error.clone()
    }

    /// Whether some sink carries `topic` (a caller may skip building a message nobody takes).
    pub fn takes(&self, topic: &str) -> bool {
        let inner = self.inner.borrow();
        match inner.channels.get(topic) {
            Some(c) => !c.sinks.is_empty(),
            None => inner.sinks.iter().any(|s| s.accepts(topic)),
        }
    }

    /// Records `msg` on `topic` at simulation time `stamp`. The first message of a topic
    /// creates its channel (and its type's schema). An error is kept (see [`Recorder::error`]),
    /// logged once, and returned.
    pub fn write<M: RosMessage>(&self, topic: &str, msg: &M, stamp: Time) -> Result<()> {
        let r = self.try_write(topic, msg, nanos(stamp));
        self.keep(r)
    }

    /// [`Recorder::write`], with the error only kept and logged: for call sites where a failed
    /// recording must not stop the run.
    pub fn put<M: RosMessage>(&self, topic: &str, msg: &M, stamp: Time) {
        let _ = self.write(topic, msg, stamp);
    }

    fn keep(&self, r: Result<()>) -> Result<()> {
        if let Err(e) = &r {
            let mut inner = self.inner.borrow_mut();
            if inner.error.is_none() {
                log::error!(
                    "recording to {}: {e:#}; nothing more is recorded",
                    self.what
                );
                inner.error = Some(format!("{e:#}"));
            }
        }
        r
    }

    fn try_write<M: RosMessage>(&self, topic: &str, msg: &M, log_time: u64) -> Result<()> {
        let mut guard = self.inner.borrow_mut();
        let inner = &mut *guard;
        if let Some(e) = &inner.error {
            return Err(anyhow!("an earlier error: {e}"));
        }
        if inner.finished {
            return Err(anyhow!("finished"));
        }
        let type_name = M::ros_type_name();
        if !inner.channels.contains_key(topic) {
            inner.add_channel(topic, &type_name)?;
        }
        let Inner {
            sinks, channels, ..
        } = inner;
        let Some(c) = channels.get_mut(topic) else {
            return Err(anyhow!("channel {topic} missing"));
        };
        if c.info.type_name != type_name {
            return Err(anyhow!(
                "topic {topic} is recorded as {} and cannot also carry {type_name}",
                c.info.type_name
            ));
        }
        let sequence = c.sequence;
        c.sequence = c.sequence.wrapping_add(1);
        if !c.sinks.iter().any(|&i| sinks[i].wants(&c.info)) {
            return Ok(());
        }
        let data = encode(msg)?;
        for &i in &c.sinks {
            if sinks[i].wants(&c.info) {
                sinks[i].message(&c.info, sequence, log_time, &data)?;
            }
        }
        Ok(())
    }

    /// Simulation time has reached `now`: the file writes every held message older than the
    /// reorder window, a live view tells its clients the time.
    pub fn advance(&self, now: Time) -> Result<()> {
        let r = (|| {
            let mut inner = self.inner.borrow_mut();
            if inner.error.is_some() || inner.finished {
                return Ok(());
            }
            let t = nanos(now);
            inner.sinks.iter_mut().try_for_each(|s| s.advance(t))
        })();
        self.keep(r)
    }

    /// A metadata record (`name`, string map), e.g. the run's provenance.
    pub fn metadata(&self, name: &str, entries: &BTreeMap<String, String>) -> Result<()> {
        let r = self
            .inner
            .borrow_mut()
            .sinks
            .iter_mut()
            .try_for_each(|s| s.metadata(name, entries));
        self.keep(r)
    }

    /// An attachment (e.g. the scenario file).
    pub fn attach(&self, name: &str, media_type: &str, data: &[u8]) -> Result<()> {
        let r = self
            .inner
            .borrow_mut()
            .sinks
            .iter_mut()
            .try_for_each(|s| s.attach(name, media_type, data));
        self.keep(r)
    }

    /// Finishes every sink; returns what the first one holds (the file's [`Stats`] when the
    /// first sink is an MCAP file).
    pub fn finish(self) -> Result<Stats> {
        let r = self.inner.borrow_mut().finish();
        r.with_context(|| format!("recording to {}", self.what))
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let inner = self.inner.get_mut();
        if !inner.finished {
            match inner.finish() {
                Ok(stats) => log::info!("recorded {stats} to {}", self.what),
                Err(e) => log::error!("recording to {}: {e:#}", self.what),
            }
        }
    }
}

impl Inner {
    fn add_channel(&mut self, topic: &str, type_name: &str) -> Result<()> {
        let schema = match self.schemas.get(type_name) {
            Some(s) => s.clone(),
            None => {
                let text: std::sync::Arc<str> = schema::full_text(type_name)?.into();
                self.schemas.insert(type_name.to_string(), text.clone());
                text
            }
        };
        let id = u16::try_from(self.channels.len())
            .map_err(|_| anyhow!("more than {} channels", u16::MAX))?;
        let info = ChannelInfo {
            id,
            topic: topic.to_string(),
            type_name: type_name.to_string(),
            schema,
        };
        let mut sinks = Vec::new();
        for (i, s) in self.sinks.iter_mut().enumerate() {
            if s.accepts(topic) {
                s.add_channel(&info)?;
                sinks.push(i);
            }
        }
        self.channels.insert(
            topic.to_string(),
            Channel {
                info,
                sequence: 0,
                sinks,
            },
        );
        Ok(())
    }

    fn finish(&mut self) -> Result<Stats> {
        self.finished = true;
        let mut first = None;
        for s in &mut self.sinks {
            let r = s.finish();
            if first.is_none() {
                first = Some(r);
            } else if let Err(e) = r {
                log::error!("{}: {e:#}", s.describe());
            }
        }
        let stats = first.unwrap_or_else(|| Ok(Stats::default()))?;
        if let Some(e) = &self.error {
            return Err(anyhow!("{e}"));
        }
        Ok(stats)
    }
}

#[cfg(test)]
mod tests;
