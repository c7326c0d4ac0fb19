//! The MCAP file sink of a [`Recorder`](crate::Recorder): profile `ros2`, one schema per type,
//! chunked and compressed, messages written in log-time order behind a reorder window.

use crate::{ChannelInfo, Compression, Options, Sink, Stats, PROFILE};
use anyhow::{anyhow, Context as _, Result};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// An MCAP file being written.
pub struct McapSink {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    path: PathBuf,
    window: u64,
    exclude: Vec<String>,
    /// type -> MCAP schema id
    schemas: HashMap<String, u16>,
    /// recorder channel id -> (MCAP channel id, message count); `None`: not in this file
    channels: Vec<Option<(u16, u64)>>,
    /// (log time, arrival order) -> (recorder channel, sequence, bytes)
    pending: BTreeMap<(u64, u64), (u16, u32, Vec<u8>)>,
    arrivals: u64,
    /// Everything at or before this log time has been written.
    written_until: Option<u64>,
    /// (topic, type) per recorder channel id, for the statistics.
    names: Vec<(String, String)>,
    messages: u64,
    late: u64,
}

impl McapSink {
    /// Creates (truncates) `path`; its folder is created if missing.
    pub fn create(path: &Path, opts: &Options) -> Result<McapSink> {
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
        Ok(McapSink {
            writer: Some(writer),
            path: path.to_path_buf(),
            window: opts.reorder_window_ns,
            exclude: opts.exclude_topics.clone(),
            schemas: HashMap::new(),
            channels: Vec::new(),
            pending: BTreeMap::new(),
            arrivals: 0,
            written_until: None,
            names: Vec::new(),
            messages: 0,
            late: 0,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>> {
        self.writer.as_mut().ok_or_else(|| anyhow!("finished"))
    }

    fn write_now(&mut self, ch: u16, sequence: u32, log_time: u64, data: &[u8]) -> Result<()> {
        let Some(Some((channel_id, count))) = self.channels.get_mut(usize::from(ch)) else {
            return Ok(());
        };
        *count += 1;
        let channel_id = *channel_id;
        self.messages += 1;
        self.written_until = Some(self.written_until.map_or(log_time, |w| w.max(log_time)));
        self.writer()?
            .write_to_known_channel(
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
        }
        Ok(())
    }

    fn close(&mut self) -> Result<Stats> {
        // What was held back is written even after an error (an I/O error then fails again).
        let flushed = self.flush_through(u64::MAX);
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
        flushed?;
        let mut topics = BTreeMap::new();
        for (c, (topic, ty)) in self.channels.iter().zip(&self.names) {
            if let Some((_, n)) = c {
                topics.insert(topic.clone(), (ty.clone(), *n));
            }
        }
        Ok(Stats {
            messages: self.messages,
            topics,
            late: self.late,
            bytes: file.metadata().map(|m| m.len()).unwrap_or(0),
        })
    }
}

impl Sink for McapSink {
    fn describe(&self) -> String {
        self.path.display().to_string()
    }

    fn accepts(&self, topic: &str) -> bool {
        !self.exclude.iter().any(|t| t == topic)
    }

    fn add_channel(&mut self, ch: &ChannelInfo) -> Result<()> {
        let schema_id = match self.schemas.get(&ch.type_name) {
            Some(&id) => id,
            None => {
                let id = self
                    .writer()?
                    .add_schema(&ch.type_name, "ros2msg", ch.schema.as_bytes())
                    .map_err(|e| anyhow!("schema {}: {e}", ch.type_name))?;
                self.schemas.insert(ch.type_name.clone(), id);
                id
            }
        };
        let id = self
            .writer()?
            .add_channel(schema_id, &ch.topic, "cdr", &BTreeMap::new())
            .map_err(|e| anyhow!("channel {}: {e}", ch.topic))?;
        let k = usize::from(ch.id);
        if self.channels.len() <= k {
            self.channels.resize(k + 1, None);
            self.names.resize(k + 1, Default::default());
        }
        self.channels[k] = Some((id, 0));
        self.names[k] = (ch.topic.clone(), ch.type_name.clone());
        Ok(())
    }

    fn message(
        &mut self,
        ch: &ChannelInfo,
        sequence: u32,
        log_time: u64,
        data: &[u8],
    ) -> Result<()> {
        if self.written_until.is_some_and(|t| log_time < t) {
            self.late += 1;
            return self.write_now(ch.id, sequence, log_time, data);
        }
        if self.window == 0 && self.pending.is_empty() {
            return self.write_now(ch.id, sequence, log_time, data);
        }
        let order = self.arrivals;
        self.arrivals += 1;
        self.pending
            .insert((log_time, order), (ch.id, sequence, data.to_vec()));
        if self.window == 0 {
            self.flush_through(log_time)?;
        }
        Ok(())
    }

    fn advance(&mut self, now: u64) -> Result<()> {
        match now.checked_sub(self.window) {
            Some(t) => self.flush_through(t),
            None => Ok(()),
        }
    }

    fn metadata(&mut self, name: &str, entries: &BTreeMap<String, String>) -> Result<()> {
        self.writer()?
            .write_metadata(&mcap::records::Metadata {
                name: name.to_string(),
                metadata: entries.clone(),
            })
            .map_err(|e| anyhow!("metadata {name}: {e}"))
    }

    fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<()> {
        self.writer()?
            .attach(&mcap::Attachment {
                log_time: 0,
                create_time: 0,
                name: name.to_string(),
                media_type: media_type.to_string(),
                data: Cow::Borrowed(data),
            })
            .map_err(|e| anyhow!("attachment {name}: {e}"))
    }

    fn finish(&mut self) -> Result<Stats> {
        self.close()
            .with_context(|| format!("recording {}", self.path.display()))
    }
}

impl Drop for McapSink {
    fn drop(&mut self) {
        if self.writer.is_some() {
            match self.close() {
                Ok(stats) => log::info!("recorded {stats} to {}", self.path.display()),
                Err(e) => log::error!("recording {}: {e:#}", self.path.display()),
            }
        }
    }
}
