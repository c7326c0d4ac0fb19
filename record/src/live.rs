//! The live view of a run (`--live ADDR:PORT`): the message stream of the recording served on
//! the [Foxglove WebSocket protocol](https://github.com/foxglove/ws-protocol) (subprotocol
//! `foxglove.websocket.v1`) with the `foxglove` crate, so that Foxglove, Lichtblick or
//! PlotJuggler show the run while it goes, with no ROS install.
//!
//! [`LiveSink`] is a [`Sink`] of the [`Recorder`](crate::Recorder): the same channels as the
//! MCAP file (one per topic, message encoding `cdr`, schema encoding `ros2msg` with the
//! complete definition of [`schema::full_text`](crate::schema::full_text)) and the same bytes
//! ([`encode`](crate::encode)); the log time of a message is its simulation time [ns], and the
//! server's time (capability `time`) follows the simulation.
//!
//! A client that subscribes to a channel gets its newest message at once (at most
//! [`LATEST_MAX_AGE`] old), as from a transient-local ROS 2 topic: a topic that is published
//! rarely (the statuses), or the final state of a finished run, shows up without waiting.
//! Without a subscriber a message is not encoded at all (except to refresh that newest message).
//!
//! Subprotocols: the `foxglove` crate speaks `foxglove.sdk.v1` (and `v1.1`), the name the
//! Foxglove WebSocket protocol has had since the Foxglove SDK; Lichtblick, PlotJuggler and older
//! Foxglove versions ask for `foxglove.websocket.v1`, the same protocol under its first name
//! (Foxglove's own statement; Lichtblick added the new name in late 2025). The address served
//! is a small relay in front of the `foxglove` server that accepts both names: it rewrites the
//! subprotocol of the opening handshake (the header only; `Sec-WebSocket-Accept` does not
//! depend on it) and then passes the bytes through unchanged.
//!
//! Clients get what the server can send: a client that reads too slowly loses messages (the
//! `foxglove` server's per-client queue), the run is never held up by a viewer. [`Pacer`] keeps
//! a lockstep run at a real-time factor a person can follow (`--live-rate`).

use crate::{ChannelInfo, Sink, Stats};
use anyhow::Result;
use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{
    ChannelBuilder, ChannelId, Context, PartialMetadata, RawChannel, Schema, WebSocketServer,
    WebSocketServerHandle,
};
use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The address of `--live` given without a value.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// The real-time factor of `--live-rate` when not given.
pub const DEFAULT_RATE: f64 = 1.0;

/// The newest message of a channel is refreshed (encoded although nobody subscribes) when it is
/// older than this, so that a new subscriber gets a recent one at once.
pub const LATEST_MAX_AGE: Duration = Duration::from_millis(100);

/// The first name of the protocol, which the relay also accepts ([`SDK_SUBPROTOCOL`] is the one
/// the `foxglove` server speaks).
pub const WEBSOCKET_SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The subprotocol of the `foxglove` crate's server.
pub const SDK_SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// The longest opening handshake the relay reads [bytes].
const MAX_HEAD: usize = 16 * 1024;

/// The server's time goes out at most this often. Time messages travel on the protocol's
/// control plane, whose per-client queue (1024) the `foxglove` crate does not drop from: a
/// client that stops reading is disconnected once it is full, after about 100 s at this rate.
const TIME_EVERY: Duration = Duration::from_millis(100);

/// What can go wrong starting the live view.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address is not `HOST:PORT`.
    #[error("live view address {0:?}: expected HOST:PORT, e.g. {DEFAULT_ADDR}")]
    BadAddress(String),
    /// The real-time factor is not a finite number >= 0.
    #[error("live rate {0}: expected a real-time factor >= 0 (0 = as fast as possible)")]
    BadRate(f64),
    /// The server's thread could not start.
    #[error("the live view's runtime: {0}")]
    Runtime(#[from] std::io::Error),
    /// The server could not bind or start.
    #[error("cannot serve the live view on {addr}: {source}")]
    Serve {
        addr: String,
        source: foxglove::FoxgloveError,
    },
    /// A channel could not be created.
    #[error("live channel {topic}: {source}")]
    Channel {
        topic: String,
        source: foxglove::FoxgloveError,
    },
}

/// `HOST:PORT` (IPv6 hosts in brackets, `[::1]:8765`) as host and port; port 0 picks a free one.
pub fn parse_addr(s: &str) -> Result<(String, u16), LiveError> {
    let bad = || LiveError::BadAddress(s.to_string());
    let (host, port) = s.trim().rsplit_once(':').ok_or_else(bad)?;
    let port: u16 = port.parse().map_err(|_| bad())?;
    let host = host
        .strip_prefix('[')
        .and_then(|h| h.strip_suffix(']'))
        .unwrap_or(host);
    if host.is_empty() || host.contains(char::is_whitespace) {
        return Err(bad());
    }
    Ok((host.to_string(), port))
}

/// A real-time factor: finite and >= 0.
pub fn check_rate(rate: f64) -> Result<f64, LiveError> {
    if rate.is_finite() && rate >= 0.0 {
        Ok(rate)
    } else {
        Err(LiveError::BadRate(rate))
    }
}

/// The newest message of every channel, for new subscribers.
#[derive(Default)]
struct Latest {
    by_channel: Mutex<HashMap<ChannelId, Held>>,
}

struct Held {
    channel: Arc<RawChannel>,
    data: Vec<u8>,
    log_time: u64,
}

impl ServerListener for Latest {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let Ok(map) = self.by_channel.lock() else {
            return;
        };
        if let Some(h) = map.get(&channel.id()) {
            h.channel.log_with_meta_to_sink(
                &h.data,
                PartialMetadata {
                    log_time: Some(h.log_time),
                },
                client.sink_id(),
            );
        }
    }
}

struct LiveChannel {
    raw: Arc<RawChannel>,
    /// When its newest message was last kept for new subscribers.
    kept: Option<Instant>,
    sent: u64,
    topic: String,
    type_name: String,
}

/// The live view: a Foxglove WebSocket server on its own one-thread runtime.
pub struct LiveSink {
    addr: String,
    ctx: Arc<Context>,
    latest: Arc<Latest>,
    channels: Vec<Option<LiveChannel>>,
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    last_time: Option<Instant>,
    messages: u64,
}

impl LiveSink {
    /// Starts serving on `addr` (`HOST:PORT`, see [`parse_addr`]); `name` is the server name
    /// clients show.
    pub fn start(addr: &str, name: &str) -> Result<LiveSink, LiveError> {
        let (host, port) = parse_addr(addr)?;
        // One worker thread: the server must not compete with the run for the cores.
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("live-view")
            .enable_all()
            .build()?;
        let ctx = Context::new();
        let latest = Arc::new(Latest::default());
        let front =
            std::net::TcpListener::bind((host.as_str(), port)).map_err(|e| LiveError::Serve {
                addr: addr.to_string(),
                source: foxglove::FoxgloveError::Bind(e),
            })?;
        front.set_nonblocking(true)?;
        let front_port = front.local_addr()?.port();
        let server = WebSocketServer::new()
            .name(name)
            .bind("127.0.0.1", 0)
            .capabilities([Capability::Time])
            .listener(latest.clone())
            .context(&ctx)
            .tokio_runtime(runtime.handle())
            .start_blocking()
            .map_err(|source| LiveError::Serve {
                addr: addr.to_string(),
                source,
            })?;
        let backend = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
        let front = {
            let _guard = runtime.enter();
            tokio::net::TcpListener::from_std(front)?
        };
        runtime.spawn(relay::serve(front, backend));
        let shown = if host.contains(':') {
            format!("[{host}]:{front_port}")
        } else {
            format!("{host}:{front_port}")
        };
        Ok(LiveSink {
            addr: shown,
            ctx,
            latest,
            channels: Vec::new(),
            server: Some(server),
            runtime: Some(runtime),
            last_time: None,
            messages: 0,
        })
    }

    /// `HOST:PORT` served (the port chosen when 0 was asked for).
    pub fn addr(&self) -> &str {
        &self.addr
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    fn stop(&mut self) {
        if let Some(server) = self.server.take() {
            // The last messages are queued: give the clients a moment to read them.
            if server.client_count() > 0 {
                std::thread::sleep(Duration::from_millis(200));
            }
            let shutdown = server.stop();
            if let Some(rt) = &self.runtime {
                let _ = rt.block_on(async {
                    tokio::time::timeout(Duration::from_secs(1), shutdown.wait()).await
                });
            }
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(Duration::from_millis(200));
        }
    }
}

impl Sink for LiveSink {
    fn describe(&self) -> String {
        format!("the live view ws://{}", self.addr)
    }

    fn add_channel(&mut self, ch: &ChannelInfo) -> Result<()> {
        let raw = ChannelBuilder::new(ch.topic.clone())
            .message_encoding("cdr")
            .schema(Schema::new(
                ch.type_name.clone(),
                "ros2msg",
                ch.schema.as_bytes().to_vec(),
            ))
            .context(&self.ctx)
            .build_raw()
            .map_err(|source| LiveError::Channel {
                topic: ch.topic.clone(),
                source,
            })?;
        let k = usize::from(ch.id);
        if self.channels.len() <= k {
            self.channels.resize_with(k + 1, || None);
        }
        self.channels[k] = Some(LiveChannel {
            raw,
            kept: None,
            sent: 0,
            topic: ch.topic.clone(),
            type_name: ch.type_name.clone(),
        });
        Ok(())
    }

    fn wants(&self, ch: &ChannelInfo) -> bool {
        match self.channels.get(usize::from(ch.id)) {
            Some(Some(c)) => {
                c.raw.has_sinks() || c.kept.is_none_or(|t| t.elapsed() >= LATEST_MAX_AGE)
            }
            _ => false,
        }
    }

    fn message(
        &mut self,
        ch: &ChannelInfo,
        _sequence: u32,
        log_time: u64,
        data: &[u8],
    ) -> Result<()> {
        let Some(Some(c)) = self.channels.get_mut(usize::from(ch.id)) else {
            return Ok(());
        };
        if c.kept.is_none_or(|t| t.elapsed() >= LATEST_MAX_AGE) || c.raw.has_sinks() {
            c.kept = Some(Instant::now());
            if let Ok(mut map) = self.latest.by_channel.lock() {
                let h = map.entry(c.raw.id()).or_insert_with(|| Held {
                    channel: c.raw.clone(),
                    data: Vec::new(),
                    log_time,
                });
                h.data.clear();
                h.data.extend_from_slice(data);
                h.log_time = log_time;
            }
        }
        if c.raw.has_sinks() {
            c.raw.log_with_meta(
                data,
                PartialMetadata {
                    log_time: Some(log_time),
                },
            );
            c.sent += 1;
            self.messages += 1;
        }
        Ok(())
    }

    fn advance(&mut self, now: u64) -> Result<()> {
        if self.last_time.is_none_or(|t| t.elapsed() >= TIME_EVERY) {
            self.last_time = Some(Instant::now());
            if let Some(s) = &self.server {
                s.broadcast_time(now);
            }
        }
        Ok(())
    }

    /// What was sent to subscribers (`bytes` 0).
    fn finish(&mut self) -> Result<Stats> {
        self.stop();
        let mut topics = BTreeMap::new();
        for c in self.channels.iter().flatten() {
            topics.insert(c.topic.clone(), (c.type_name.clone(), c.sent));
        }
        Ok(Stats {
            messages: self.messages,
            topics,
            late: 0,
            bytes: 0,
        })
    }
}

impl Drop for LiveSink {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The relay in front of the `foxglove` server (see the module doc).
mod relay {
    use super::{MAX_HEAD, SDK_SUBPROTOCOL, WEBSOCKET_SUBPROTOCOL};
    use std::io;
    use std::net::SocketAddr;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio::net::{TcpListener, TcpStream};

    /// Accepts connections for as long as the runtime runs.
    pub async fn serve(front: TcpListener, backend: SocketAddr) {
        loop {
            match front.accept().await {
                Ok((client, _)) => {
                    tokio::spawn(async move {
                        if let Err(e) = relay(client, backend).await {
                            log::debug!("live view: a connection ended: {e}");
                        }
                    });
                }
                Err(e) => {
                    log::warn!("live view: accept: {e}");
                    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
                }
            }
        }
    }

    /// How long a new connection may take to send its HTTP upgrade request.
    const HANDSHAKE_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(5);

    async fn relay(mut client: TcpStream, backend: SocketAddr) -> io::Result<()> {
        client.set_nodelay(true)?;
        // A client that connects and never sends its handshake must not hold a task and a
        // socket of the run's process for ever.
        let (head, rest) = tokio::time::timeout(HANDSHAKE_TIMEOUT, read_head(&mut client))
            .await
            .map_err(|_| io::Error::new(io::ErrorKind::TimedOut, "no handshake within 5 s"))??;
        let (head, renamed) = request_for_sdk(&head);
        let mut server = TcpStream::connect(backend).await?;
        server.set_nodelay(true)?;
        server.write_all(&head).await?;
        server.write_all(&rest).await?;
        let (answer, rest) = read_head(&mut server).await?;
        let answer = if renamed {
            answer_with(&answer, WEBSOCKET_SUBPROTOCOL)
        } else {
            answer
        };
        client.write_all(&answer).await?;
        client.write_all(&rest).await?;
        tokio::io::copy_bidirectional(&mut client, &mut server).await?;
        Ok(())
    }

    /// The HTTP head (through the blank line) and whatever was read after it.
    async fn read_head(s: &mut TcpStream) -> io::Result<(Vec<u8>, Vec<u8>)> {
        let mut buf = Vec::with_capacity(1024);
        let mut chunk = [0u8; 2048];
        loop {
            if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                let rest = buf.split_off(end + 4);
                return Ok((buf, rest));
            }
            if buf.len() > MAX_HEAD {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    "handshake too long",
                ));
            }
            let n = s.read(&mut chunk).await?;
            if n == 0 {
                return Err(io::ErrorKind::UnexpectedEof.into());
            }
            buf.extend_from_slice(&chunk[..n]);
        }
    }

    fn is_protocol_header(line: &str) -> Option<&str> {
        let (name, value) = line.split_once(':')?;
        name.trim()
            .eq_ignore_ascii_case("sec-websocket-protocol")
            .then_some(value)
    }

    /// A request that offers only the first name is changed to offer the SDK's; whether it was.
    pub(super) fn request_for_sdk(head: &[u8]) -> (Vec<u8>, bool) {
        let Ok(text) = std::str::from_utf8(head) else {
            return (head.to_vec(), false);
        };
        let offered: Vec<&str> = text
            .split("\r\n")
            .filter_map(is_protocol_header)
            .flat_map(|v| v.split(','))
            .map(str::trim)
            .collect();
        let sdk = offered.iter().any(|p| p.starts_with("foxglove.sdk."));
        if sdk || !offered.contains(&WEBSOCKET_SUBPROTOCOL) {
            return (head.to_vec(), false);
        }
        let mut out = String::with_capacity(text.len());
        let mut done = false;
        for line in text.split_inclusive("\r\n") {
            if is_protocol_header(line).is_some() {
                if !done {
                    out.push_str(&format!("Sec-WebSocket-Protocol: {SDK_SUBPROTOCOL}\r\n"));
                    done = true;
                }
            } else {
                out.push_str(line);
            }
        }
        (out.into_bytes(), true)
    }

    /// The server's answer with its subprotocol header naming `name`.
    pub(super) fn answer_with(head: &[u8], name: &str) -> Vec<u8> {
        let Ok(text) = std::str::from_utf8(head) else {
            return head.to_vec();
        };
        text.split_inclusive("\r\n")
            .map(|line| {
                if is_protocol_header(line).is_some() {
                    format!("Sec-WebSocket-Protocol: {name}\r\n")
                } else {
                    line.to_string()
                }
            })
            .collect::<String>()
            .into_bytes()
    }
}

/// Keeps a lockstep run at `rate` times real time: [`Pacer::wait`] sleeps until the wall time
/// since the first call is at least the simulated time / `rate`. Rate 0: never waits.
#[derive(Debug, Clone)]
pub struct Pacer {
    rate: f64,
    start: Option<(Instant, f64)>,
}

impl Pacer {
    /// A pacer at real-time factor `rate` (checked with [`check_rate`]).
    pub fn new(rate: f64) -> Result<Pacer, LiveError> {
        Ok(Pacer {
            rate: check_rate(rate)?,
            start: None,
        })
    }

    /// Waits until simulated time `t` [s] is due (the first call starts the clock).
    pub fn wait(&mut self, t: f64) {
        if self.rate <= 0.0 {
            return;
        }
        let (t0, sim0) = *self.start.get_or_insert_with(|| (Instant::now(), t));
        let due = t0 + Duration::from_secs_f64(((t - sim0) / self.rate).max(0.0));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse() {
        assert_eq!(
            parse_addr("127.0.0.1:8765").unwrap(),
            ("127.0.0.1".into(), 8765)
        );
        assert_eq!(parse_addr("[::1]:0").unwrap(), ("::1".into(), 0));
        assert_eq!(parse_addr("localhost:9").unwrap(), ("localhost".into(), 9));
        for bad in [
            "",
            "8765",
            ":8765",
            "host:",
            "host:99999",
            "host:x",
            "a b:1",
        ] {
            assert!(parse_addr(bad).is_err(), "{bad}");
        }
        assert!(check_rate(-1.0).is_err() && check_rate(f64::NAN).is_err());
        assert_eq!(check_rate(0.0).unwrap(), 0.0);
    }

    #[test]
    fn the_relay_renames_the_subprotocol_both_ways() {
        let old =
            b"GET / HTTP/1.1\r\nHost: x\r\nsec-websocket-protocol: foxglove.websocket.v1\r\n\r\n";
        let (req, renamed) = relay::request_for_sdk(old);
        assert!(renamed);
        assert_eq!(
            std::str::from_utf8(&req).unwrap(),
            "GET / HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        );
        let new = b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.websocket.v1, foxglove.sdk.v1\r\n\r\n";
        assert_eq!(relay::request_for_sdk(new), (new.to_vec(), false));
        let answer =
            b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n";
        assert_eq!(
            std::str::from_utf8(&relay::answer_with(answer, WEBSOCKET_SUBPROTOCOL)).unwrap(),
            "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
        );
    }

    #[test]
    fn the_pacer_keeps_simulated_time_behind_wall_time() {
        let mut p = Pacer::new(2.0).unwrap();
        let t0 = Instant::now();
        for k in 0..=10 {
            p.wait(k as f64 * 0.01);
        }
        // 0.1 s of simulation at twice real time: 50 ms.
        let e = t0.elapsed();
        assert!(e >= Duration::from_millis(50), "{e:?}");
        let mut off = Pacer::new(0.0).unwrap();
        let t0 = Instant::now();
        off.wait(100.0);
        assert!(t0.elapsed() < Duration::from_millis(10));
    }
}
