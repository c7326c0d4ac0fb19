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
//! [`sim::simulate`] runs the in-process simulator and records the message stream the
//! distributed run puts on the wire; [`node::WorldRecorder`] is the recorder of `world_node`.

use anyhow::{anyhow, Context as _, Result};
use byteorder::LittleEndian;
use formation_msgs::builtin_interfaces::Time;
use formation_msgs::RosMessage;
use ros_shell::ros2_client::dds::rustdds::cdr_encoding;
use std::borrow::Cow;
use std::cell::RefCell;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub mod node;
pub mod schema;
pub mod sim;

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
}

impl Default for Options {
    fn default() -> Self {
        Options {
            compression: Compression::Zstd,
            chunk_size: 1024 * 1024,
            reorder_window_ns: 0,
        }
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    pub messages: u64,
    /// Per topic: (type, message count).
    pub topics: BTreeMap<String, (String, u64)>,
    /// Messages that arrived after the reorder window had passed their time (written out of
    /// log-time order).
    pub late: u64,
    /// File size [bytes].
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

struct Channel {
    id: u16,
    type_name: String,
    sequence: u32,
}

struct Inner {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    schemas: HashMap<String, u16>,
    channels: HashMap<String, Channel>,
    /// (log time, arrival order) -> (channel, sequence, bytes)
    pending: BTreeMap<(u64, u64), (u16, u32, Vec<u8>)>,
    arrivals: u64,
    /// Everything at or before this log time has been written.
    written_until: Option<u64>,
    stats: Stats,
    /// The first error; the recorder stops writing after it.
    error: Option<String>,
}

/// An MCAP file being written. Single-threaded; every method takes `&self` so that a node can
/// record from wherever it publishes.
///
/// Dropping an unfinished recorder finishes the file (an interrupted run still leaves a valid
/// recording); [`Recorder::finish`] does the same and reports errors.
pub struct Recorder {
    inner: RefCell<Inner>,
    path: PathBuf,
    window: u64,
}

impl Recorder {
    /// Creates (truncates) `path`; its folder is created if missing.
    pub fn create(path: &Path, opts: &Options) -> Result<Recorder> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create folder {}", dir.display()))?;
        }
        let file = File::create(path)
            .with_context(|| format!("cannot create recording {}", path.display()))?;
        let compression = match opts.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let writer = mcap::WriteOptions::new()
            .profile(PROFILE)
            .library(format!("formation_record {}", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .chunk_size(Some(opts.chunk_size))
            // Compress on the recording thread: a compression pool would compete with the
            // node processes for the machine's cores.
            .compression_threads(0)
            .create(BufWriter::with_capacity(1 << 20, file))
            .with_context(|| format!("cannot start MCAP file {}", path.display()))?;
        Ok(Recorder {
            inner: RefCell::new(Inner {
                writer: Some(writer),
                schemas: HashMap::new(),
                channels: HashMap::new(),
                pending: BTreeMap::new(),
                arrivals: 0,
                written_until: None,
                stats: Stats::default(),
                error: None,
            }),
            path: path.to_path_buf(),
            window: opts.reorder_window_ns,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The first error, if writing failed (the recorder then writes nothing more).
    pub fn error(&self) -> Option<String> {
        self.inner.borrow().error.clone()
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
                    "recording {}: {e:#}; nothing more is recorded",
                    self.path.display()
                );
                inner.error = Some(format!("{e:#}"));
            }
        }
        r
    }

    fn try_write<M: RosMessage>(&self, topic: &str, msg: &M, log_time: u64) -> Result<()> {
        let mut inner = self.inner.borrow_mut();
        if let Some(e) = &inner.error {
            return Err(anyhow!("an earlier error: {e}"));
        }
        let data = encode(msg)?;
        let type_name = M::ros_type_name();
        let (channel_id, sequence) = inner.channel(topic, &type_name)?;
        inner.stats.messages += 1;
        inner
            .stats
            .topics
            .entry(topic.to_string())
            .or_insert_with(|| (type_name, 0))
            .1 += 1;
        if inner.written_until.is_some_and(|t| log_time < t) {
            inner.stats.late += 1;
            return inner.write_now(channel_id, sequence, log_time, &data);
        }
        let order = inner.arrivals;
        inner.arrivals += 1;
        inner
            .pending
            .insert((log_time, order), (channel_id, sequence, data));
        if self.window == 0 {
            inner.flush_through(log_time)?;
        }
        Ok(())
    }

    /// Simulation time has reached `now`: writes every held message older than the reorder
    /// window.
    pub fn advance(&self, now: Time) -> Result<()> {
        let until = nanos(now).checked_sub(self.window);
        let r = match until {
            Some(t) if self.inner.borrow().error.is_none() => {
                self.inner.borrow_mut().flush_through(t)
            }
            _ => Ok(()),
        };
        self.keep(r)
    }

    /// A metadata record (`name`, string map), e.g. the run's provenance.
    pub fn metadata(&self, name: &str, entries: &BTreeMap<String, String>) -> Result<()> {
        let r = (|| {
            let mut inner = self.inner.borrow_mut();
            let w = inner.writer.as_mut().ok_or_else(|| anyhow!("finished"))?;
            w.write_metadata(&mcap::records::Metadata {
                name: name.to_string(),
                metadata: entries.clone(),
            })
            .map_err(|e| anyhow!("metadata {name}: {e}"))
        })();
        self.keep(r)
    }

    /// An attachment (e.g. the scenario file).
    pub fn attach(&self, name: &str, media_type: &str, data: &[u8]) -> Result<()> {
        let r = (|| {
            let mut inner = self.inner.borrow_mut();
            let w = inner.writer.as_mut().ok_or_else(|| anyhow!("finished"))?;
            w.attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: name.to_string(),
                media_type: media_type.to_string(),
                data: Cow::Borrowed(data),
            })
            .map_err(|e| anyhow!("attachment {name}: {e}"))
        })();
        self.keep(r)
    }

    /// Writes everything held back and the summary section; returns what the file holds.
    pub fn finish(self) -> Result<Stats> {
        let r = self.inner.borrow_mut().finish();
        r.with_context(|| format!("recording {}", self.path.display()))
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let inner = self.inner.get_mut();
        if inner.writer.is_some() {
            match inner.finish() {
                Ok(stats) => log::info!("recorded {stats} to {}", self.path.display()),
                Err(e) => log::error!("recording {}: {e:#}", self.path.display()),
            }
        }
    }
}

impl Inner {
    fn channel(&mut self, topic: &str, type_name: &str) -> Result<(u16, u32)> {
        if let Some(c) = self.channels.get_mut(topic) {
            if c.type_name != type_name {
                return Err(anyhow!(
                    "topic {topic} is recorded as {} and cannot also carry {type_name}",
                    c.type_name
                ));
            }
            let seq = c.sequence;
            c.sequence = c.sequence.wrapping_add(1);
            return Ok((c.id, seq));
        }
        let w = self.writer.as_mut().ok_or_else(|| anyhow!("finished"))?;
        let schema_id = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                let text = schema::full_text(type_name)?;
                let id = w
                    .add_schema(type_name, "ros2msg", text.as_bytes())
                    .map_err(|e| anyhow!("schema {type_name}: {e}"))?;
                self.schemas.insert(type_name.to_string(), id);
                id
            }
        };
        let id = w
            .add_channel(schema_id, topic, "cdr", &BTreeMap::new())
            .map_err(|e| anyhow!("channel {topic}: {e}"))?;
        self.channels.insert(
            topic.to_string(),
            Channel {
                id,
                type_name: type_name.to_string(),
                sequence: 1,
            },
        );
        Ok((id, 0))
    }

    fn write_now(
        &mut self,
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        data: &[u8],
    ) -> Result<()> {
        let w = self.writer.as_mut().ok_or_else(|| anyhow!("finished"))?;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id,
                sequence,
                log_time,
                publish_time: log_time,
            },
            data,
        )
        .map_err(|e| anyhow!("writing a message: {e}"))
    }

    /// Writes every held message with log time <= `t`, in log-time order.
    fn flush_through(&mut self, t: u64) -> Result<()> {
        while let Some(entry) = self.pending.first_entry() {
            let (log_time, _) = *entry.key();
            if log_time > t {
                break;
            }
            let (channel, seq, data) = entry.remove();
            self.write_now(channel, seq, log_time, &data)?;
            self.written_until = Some(self.written_until.map_or(log_time, |w| w.max(log_time)));
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<Stats> {
        // What was held back is written even after an error (an I/O error then fails again).
        if let Err(e) = self.flush_through(u64::MAX) {
            self.error.get_or_insert_with(|| format!("{e:#}"));
        }
        let mut w = self
            .writer
            .take()
            .ok_or_else(|| anyhow!("already finished"))?;
        w.finish()
            .map_err(|e| anyhow!("finishing the MCAP file: {e}"))?;
        let file = w.into_inner();
        let file = file
            .into_inner()
            .map_err(|e| anyhow!("flushing the file: {}", e.error()))?;
        file.sync_all().ok();
        self.stats.bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
        if let Some(e) = &self.error {
            return Err(anyhow!("{e}"));
        }
        Ok(self.stats.clone())
    }
}

#[cfg(test)]
mod tests;
