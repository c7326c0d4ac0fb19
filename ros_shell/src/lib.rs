//! Shared ROS 2 plumbing of the formation nodes (`world_node`, `agent_node`).
//!
//! * One `ros2-client` [`Context`] (one DDS participant) and one [`Node`] per process, on the
//!   domain of `ROS_DOMAIN_ID` ([`domain_id_from_env`]; `Context::new()` would ignore it).
//! * The QoS choices of the project ([`qos`]), written down in `docs/distributed.md`.
//! * A synchronous mio poll loop ([`Shell::wait`]): every subscription and the participant's
//!   status listener wake the same `Poll`; callers then drain every subscription with
//!   [`Sub::take_all`]. No async runtime, no background executor, so each node's control
//!   flow is a plain loop.
//! * Discovery bookkeeping without ros2-client's `Spinner` (the spinner subscribes `/clock` as
//!   `builtin_interfaces/Time`, which would give `/clock` a second type in the graph):
//!   [`Shell::discovery`] counts the remote readers/writers of each topic straight from the
//!   DDS discovery database, and [`Shell::lost_participants`] reports remote participants the
//!   DDS layer has lost (disposed or lease expired).
//! * Clean shutdown: [`install_signal_handlers`] turns SIGINT/SIGTERM into a flag the loops
//!   poll, so a node returns from `main` and drops its participant, which tells the other
//!   participants it is gone instead of leaving a stale entry for the lease time.
//! * The ROS 2 command line ([`ros_args`]: `--ros-args -r __node:=.. -r __ns:=.. --params-file
//!   F -p n:=v`, remapping) and ROS 2 parameters with their six services ([`params`]), served
//!   from [`Shell::wait`], so every loop of a node answers `ros2 param` while it runs.

use anyhow::{anyhow, bail, Context as _, Result};
use formation_msgs::RosMessage;
use ros2_client::dds::rustdds::{
    self, mio1, DomainParticipantStatusEvent, LostReason, RTPSEntity, StatusEvented, GUID,
};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    QosProfile, Subscription,
};
use std::cell::RefCell;
use std::collections::{HashMap, HashSet};
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::{Duration, Instant};

pub use ros2_client;

pub mod node;
pub mod params;
pub mod ports;
pub mod ros_args;
pub mod security;
pub mod stats;
pub mod watchdog;

pub mod qos {
    //! The QoS profiles of every topic. See `docs/distributed.md` ("QoS").
    use ros2_client::qos::{Durability, History, Liveliness, Reliability, WhenFull};
    use ros2_client::QosProfile;
    use std::time::Duration;

    /// Depth of the keep-last history on the controller topics. Lockstep has at most two
    /// samples of one topic in flight; realtime only ever wants the newest.
    pub const CONTROL_DEPTH: usize = 16;

    /// How long a reliable `publish` may wait for room in the send window before it fails.
    /// The window is 8192 unacknowledged samples (RustDDS default), so this only bites when a
    /// matched reader has stopped acknowledging for thousands of samples.
    pub const WRITE_BLOCK: Duration = Duration::from_secs(2);

    /// The controller topics (`/agent_<i>/state`, `/agent_<i>/gradient_terms`,
    /// `/agent_<i>/wrench`, `*/status`): reliable, transient-local, keep-last 16.
    ///
    /// * Reliable: a lockstep run must not lose a sample; a reliable writer also serves
    ///   best-effort readers, and rclpy's default subscription (reliable, volatile, keep-last
    ///   10) matches it.
    /// * Transient-local: a reader that matches late (discovery is per endpoint, so two
    ///   processes may see each other's endpoints at different moments) still gets the samples
    ///   written before the match, so no start-up race can swallow tick 0. A volatile reader
    ///   (rclpy's default) matches a transient-local writer.
    pub const fn control() -> QosProfile {
        QosProfile {
            reliability: Reliability::Reliable {
                when_full: WhenFull::Wait(WRITE_BLOCK),
            },
            durability: Durability::TransientLocal,
            history: History::KeepLast {
                depth: CONTROL_DEPTH,
            },
            deadline: None,
            lifespan: None,
            liveliness: Liveliness::Automatic,
            liveliness_lease: None,
        }
    }

    /// **Best-effort, volatile, keep-last 16**: both ends of `/agent_<i>/incoming_terms`, and
    /// the control loop's own readers of `/world/states` (the agents) and `/agent_<i>/wrench`
    /// (the world). Those two topics keep their reliable writers ([`control`]), so that a
    /// reliable reader (rclpy's default, the recorder) still gets every sample.
    ///
    /// A sample to a reliable reader costs an ACKNACK datagram back (RustDDS piggybacks a
    /// heartbeat that asks for one on every DATA), which wakes the writer's event loop in turn:
    /// best-effort halves the datagrams of a tick. Measured side by side (`formation bench`,
    /// lockstep; docs/benchmarks.md): best-effort terms were faster in 8 of 9 pairs at 32
    /// agents, 33-62 -> 52-93 ticks/s on a busy machine. Lockstep does not rely on the
    /// transport for these: an agent whose tick does not advance sends its terms of that tick
    /// again (the agent's lockstep loop, [`crate::node::Resend`]); the world whose tick does
    /// not advance sends the tick's states again, and an agent that gets the states of a tick
    /// it has answered sends its u again. A lost sample costs a delay, never a different result.
    /// Realtime uses the newest sample of each and never waits for an old one.
    pub const fn best_effort() -> QosProfile {
        QosProfile {
            reliability: Reliability::BestEffort,
            durability: Durability::Volatile,
            ..control()
        }
    }

    /// The parameter services: `rmw_qos_profile_services_default` (reliable, volatile,
    /// keep-last 10), what rclpy's and rclcpp's clients use.
    pub const fn services() -> QosProfile {
        tools()
    }

    /// Tool-facing topics (`/agent_<i>/odom`, `/clock`, `/tf`, `/world/markers`,
    /// `/diagnostics`): exactly rclpy's default profile (reliable, volatile, keep-last 10).
    pub const fn tools() -> QosProfile {
        QosProfile {
            reliability: Reliability::Reliable {
                when_full: WhenFull::Wait(WRITE_BLOCK),
            },
            durability: Durability::Volatile,
            history: History::KeepLast { depth: 10 },
            deadline: None,
            lifespan: None,
            liveliness: Liveliness::Automatic,
            liveliness_lease: None,
        }
    }
}

pub mod names {
    //! Node and topic names. Every topic name is absolute (`/agent_1/state`, `/clock`), so a
    //! node's namespace (`--ros-args -r __ns:=NS`) moves its node name only, as for any
    //! absolute name in ROS 2; `-r FROM:=TO` remaps any topic (see [`crate::Shell::resolve`]).

    /// Namespace of agent `id`: `/agent_<id>`.
    pub fn agent_ns(id: u32) -> String {
        format!("/agent_{id}")
    }
    /// Base name of agent `id`'s node (in the root namespace): `agent_<id>`, so its fully
    /// qualified name is `/agent_<id>`.
    pub fn agent_node(id: u32) -> String {
        format!("agent_{id}")
    }
    /// `/agent_<id>/<leaf>`
    pub fn agent_topic(id: u32, leaf: &str) -> String {
        format!("/agent_{id}/{leaf}")
    }
    pub const WORLD_NODE: &str = "world";
    pub const WORLD_STATUS: &str = "/world/status";
    /// Every agent's state of a tick in one message: what the agents' controllers read.
    pub const WORLD_STATES: &str = "/world/states";
    /// `visualization_msgs/MarkerArray` of the world (workspace, obstacles, bodies, edges).
    pub const MARKERS: &str = "/world/markers";
    pub const CLOCK: &str = "/clock";
    pub const TF: &str = "/tf";
    pub const DIAGNOSTICS: &str = "/diagnostics";
    pub const STATE: &str = "state";
    pub const ODOM: &str = "odom";
    pub const WRENCH: &str = "wrench";
    pub const GRADIENT_TERMS: &str = "gradient_terms";
    /// `/agent_<i>/incoming_terms`: the gradient terms addressed to agent i, one message per
    /// sender that senses it (the agents' control path; `gradient_terms` is for tools).
    pub const INCOMING_TERMS: &str = "incoming_terms";
    pub const STATUS: &str = "status";
    /// `formation_msgs/SafetyReport`: each agent's safety-layer record of the run, sent once
    /// at its end (every agent writes it, the world reads it).
    pub const SAFETY_REPORTS: &str = "/safety_reports";
    /// The DDS topic name of a ROS topic (`/a/b` -> `rt/a/b`).
    pub fn dds_topic(ros_topic: &str) -> String {
        format!("rt/{}", ros_topic.trim_start_matches('/'))
    }
}

/// `ROS_DOMAIN_ID` (0 when unset or empty); an error for a value that is not 0..=232.
pub fn domain_id_from_env() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Err(_) => Ok(0),
        Ok(s) if s.trim().is_empty() => Ok(0),
        Ok(s) => {
            let d: u16 = s
                .trim()
                .parse()
                .map_err(|_| anyhow!("ROS_DOMAIN_ID={s:?} is not a number"))?;
            if d > 232 {
                bail!("ROS_DOMAIN_ID={d} is out of range (0..=232)");
            }
            Ok(d)
        }
    }
}

static STOP: AtomicBool = AtomicBool::new(false);
static STOP_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_stop_signal(sig: libc::c_int) {
    STOP_SIGNAL.store(sig, Ordering::SeqCst);
    STOP.store(true, Ordering::SeqCst);
}

/// SIGINT and SIGTERM set a flag ([`stop_requested`]) instead of killing the process, so the
/// loops can return and drop the DDS participant cleanly. A second signal of either kind
/// kills the process at once (the handler is installed with `SA_RESETHAND`).
pub fn install_signal_handlers() {
    unsafe {
        let mut sa: libc::sigaction = std::mem::zeroed();
        sa.sa_sigaction = on_stop_signal as *const () as usize;
        sa.sa_flags = libc::SA_RESETHAND;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(libc::SIGINT, &sa, std::ptr::null_mut());
        libc::sigaction(libc::SIGTERM, &sa, std::ptr::null_mut());
    }
}

/// One glibc malloc arena for the whole process, unless `MALLOC_ARENA_MAX` is set (then glibc
/// has applied that). Each of a node's three threads (the loop, RustDDS's event loop and its
/// discovery) would otherwise get an arena of its own, each holding freed memory: 1.5-2.5 MiB
/// of a paper agent's ~19.5 MiB RSS (docs/benchmarks.md). Call it first in `main`, before any
/// thread exists.
pub fn one_malloc_arena() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    if std::env::var_os("MALLOC_ARENA_MAX").is_none() {
        // SAFETY: mallopt only sets an allocator parameter; no other thread runs yet.
        unsafe {
            libc::mallopt(libc::M_ARENA_MAX, 1);
        }
    }
}

/// Whether SIGINT/SIGTERM arrived (after [`install_signal_handlers`]).
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// The signal that set [`stop_requested`] (0 if none).
pub fn stop_signal() -> i32 {
    STOP_SIGNAL.load(Ordering::SeqCst)
}

/// A typed publisher on one topic.
pub struct Pub<M: RosMessage> {
    inner: Publisher<M>,
    pub topic: String,
}

impl<M: RosMessage> Pub<M> {
    /// Publishes; an error names the topic.
    pub fn publish(&self, msg: M) -> Result<()> {
        stats::count_published(&msg);
        self.inner
            .publish(msg)
            .map_err(|e| anyhow!("publish on {} failed: {e:?}", self.topic))
    }
    pub fn guid(&self) -> GUID {
        self.inner.guid()
    }
}

/// Which subscriptions the last [`Shell::wait`] saw signalled.
#[derive(Debug, Default)]
struct Readiness {
    /// By poll token.
    ready: Vec<bool>,
    /// Drain every subscription, signalled or not (a periodic safety sweep).
    sweep: bool,
}

/// A typed subscription on one topic, registered with its [`Shell`]'s poll.
pub struct Sub<M: RosMessage> {
    inner: Subscription<M>,
    pub topic: String,
    token: usize,
    readiness: Rc<RefCell<Readiness>>,
}

impl<M: RosMessage> Sub<M> {
    /// Every sample that has arrived, oldest first. Call after each [`Shell::wait`] (the
    /// wake-ups are edge-triggered). Only a subscription the poll signalled is read, plus all
    /// of them on a periodic sweep: draining every subscription on every wake-up costs
    /// O(N^2) reads per agent and tick, which dominated the tick time at 32 agents.
    pub fn take_all(&self) -> Result<Vec<M>> {
        Ok(self.take_all_from()?.into_iter().map(|(m, _)| m).collect())
    }

    /// Like [`Sub::take_all`], each sample with the participant (process) that wrote it, so
    /// that a node can tell a second process on the same topic from the one it knows.
    pub fn take_all_from(&self) -> Result<Vec<(M, GuidPrefix)>> {
        {
            let mut r = self.readiness.borrow_mut();
            let signalled = r.ready.get(self.token).copied().unwrap_or(true);
            if !(signalled || r.sweep) {
                return Ok(Vec::new());
            }
            if let Some(x) = r.ready.get_mut(self.token) {
                *x = false;
            }
        }
        self.take_from_unconditionally()
    }

    fn take_from_unconditionally(&self) -> Result<Vec<(M, GuidPrefix)>> {
        let mut out = Vec::new();
        loop {
            match self.inner.take() {
                Ok(Some((m, info))) => {
                    stats::count_received(&m);
                    out.push((m, prefix_of(&GUID::from(info.publisher_gid()))));
                }
                Ok(None) => return Ok(out),
                Err(e) => return Err(anyhow!("receive on {} failed: {e:?}", self.topic)),
            }
        }
    }
    pub fn guid(&self) -> GUID {
        self.inner.guid()
    }
}

/// Remote endpoints seen by DDS discovery, per DDS topic name.
#[derive(Debug, Default, Clone)]
pub struct Discovery {
    /// DDS topic -> remote writers (GUIDs of other participants only).
    pub writers: HashMap<String, Vec<GUID>>,
    /// DDS topic -> remote readers.
    pub readers: HashMap<String, Vec<GUID>>,
}

impl Discovery {
    /// Remote writers on a ROS topic (`/agent_1/state`).
    pub fn writer_count(&self, ros_topic: &str) -> usize {
        self.writers
            .get(&names::dds_topic(ros_topic))
            .map_or(0, Vec::len)
    }
    /// Remote readers on a ROS topic.
    pub fn reader_count(&self, ros_topic: &str) -> usize {
        self.readers
            .get(&names::dds_topic(ros_topic))
            .map_or(0, Vec::len)
    }
    /// The participants that write a ROS topic.
    pub fn writer_participants(&self, ros_topic: &str) -> Vec<GuidPrefix> {
        self.writers
            .get(&names::dds_topic(ros_topic))
            .map(|v| v.iter().map(prefix_of).collect())
            .unwrap_or_default()
    }
}

/// Creates a DDS endpoint, retrying while RustDDS's event loop is too busy to take it:
/// RustDDS 0.15 hands every new reader and writer to its event loop through a bounded channel
/// (capacity 100, `try_send`), which overflows when a process creates a hundred endpoints while
/// the discovery of 64 other participants floods the loop ("sending on a full channel").
/// Up to ~5 s of back-off; any other error at once.
fn retry_when_busy<T, E: std::fmt::Debug>(
    mut create: impl FnMut() -> std::result::Result<T, E>,
) -> std::result::Result<T, String> {
    let mut delay = Duration::from_millis(2);
    let mut waited = Duration::ZERO;
    loop {
        watchdog::beat();
        match create() {
            Ok(x) => return Ok(x),
            Err(e) => {
                let text = format!("{e:?}");
                if !text.contains("full channel") || waited > Duration::from_secs(5) {
                    return Err(text);
                }
                std::thread::sleep(delay);
                waited += delay;
                delay = (delay * 2).min(Duration::from_millis(200));
            }
        }
    }
}

/// A DDS participant (one process) by its GUID prefix.
pub type GuidPrefix = [u8; 12];

/// Hex form of a GUID prefix, as logs and summary.json print a process.
pub fn hex(p: &GuidPrefix) -> String {
    p.iter().map(|b| format!("{b:02x}")).collect()
}

/// The participant part of an endpoint GUID.
pub fn prefix_of(guid: &GUID) -> GuidPrefix {
    let mut p = [0u8; 12];
    p.copy_from_slice(&guid.to_bytes()[..12]);
    p
}

/// A remote participant that the DDS layer reports gone.
#[derive(Debug, Clone)]
pub struct Lost {
    pub participant: GuidPrefix,
    /// `"disposed"` (it said goodbye) or `"lease expired after ..."`.
    pub reason: String,
}

/// Re-announces this participant's ROS 2 graph entry (`ros_discovery_info`) a few times after
/// start-up and then periodically.
///
/// ros2-client publishes a `ParticipantEntitiesInfo` on every endpoint it creates (dozens at
/// start-up) and never again. rmw_dds_common (rclpy, rclcpp, the `ros2` daemon) reads that
/// topic with a keep-last-1 history for all participants together, so when several processes
/// start at once their final samples can overwrite each other before the reader's graph
/// thread takes them, and a node whose last sample was lost never appears in `ros2 node list`
/// (seen here: 2 of 8 runs lost `/world` or an agent for good). Re-publishing the complete
/// entry from a second writer repairs any such loss within the period.
struct GraphAnnouncer {
    writer: rustdds::no_key::DataWriter<
        ros2_client::entities_info::ParticipantEntitiesInfo,
        rustdds::CDRSerializerAdapter<ros2_client::entities_info::ParticipantEntitiesInfo>,
    >,
    next: Instant,
    sent: u32,
}

impl GraphAnnouncer {
    fn new(context: &Context) -> Result<GraphAnnouncer> {
        use ros2_client::builtin_topics::ros_discovery;
        let dp = context.domain_participant();
        let topic = dp
            .create_topic(
                ros_discovery::TOPIC_NAME.to_string(),
                ros_discovery::TYPE_NAME.to_string(),
                &ros_discovery::QOS_PUB,
                rustdds::TopicKind::NoKey,
            )
            .map_err(|e| anyhow!("ros_discovery_info topic: {e:?}"))?;
        let writer = dp
            .create_publisher(&ros_discovery::QOS_PUB)
            .map_err(|e| anyhow!("ros_discovery_info publisher: {e:?}"))?
            .create_datawriter_no_key_cdr(&topic, Some(ros_discovery::QOS_PUB.clone()))
            .map_err(|e| anyhow!("ros_discovery_info writer: {e:?}"))?;
        Ok(GraphAnnouncer {
            writer,
            next: Instant::now() + Duration::from_millis(1000),
            sent: 0,
        })
    }

    /// Publishes when due: 0.3, 0.8, 1.8, 3.8 s after start-up, then every 5 s (plus a
    /// per-process offset, so that the processes of one run do not announce together).
    fn tick(&mut self, context: &Context) {
        if Instant::now() < self.next {
            return;
        }
        let info = context.participant_entities_info();
        if let Err(e) = self.writer.write(info, None) {
            log::debug!("ros_discovery_info re-announce failed: {e:?}");
        }
        self.sent += 1;
        let jitter = Duration::from_millis(37 * (std::process::id() as u64 % 16));
        let wait = match self.sent {
            1 => Duration::from_secs(1) + jitter,
            _ => Duration::from_secs(3) + jitter,
        };
        self.next = Instant::now() + wait;
    }
}

const STATUS_TOKEN: mio1::Token = mio1::Token(0);

/// The parameter services and the graph re-announcer are created by [`Shell::wait`] once the
/// node has said it started ([`Shell::started`], after its start-up handshake) and at least
/// this long after the node, not with the node's other endpoints.
///
/// After the handshake, because creating an endpoint while RustDDS 0.15 is flooded by the
/// discovery of many starting participants can deadlock it (the [`watchdog`] module tells the
/// story; it hung 1 of 6 starts of 32 agents when these were created at 1 s, mid-flood).
///
/// Found with rclpy 7.1.6 / Fast DDS 2.14 beside a run (docs/ros2.md, "Known issue"): every
/// endpoint a RustDDS participant creates in its start-up burst raises the odds that Fast DDS
/// acknowledges that participant's SEDP announcements yet never lists its endpoints, so the
/// node is missing from `ros2 node list` and its topics from `ros2 topic info` for the whole
/// run (0 of 8 runs with the 28 endpoints of the world before parameters, 3 of 8 with the 12
/// parameter-service endpoints added). The protocol endpoints come first; the 13 endpoints
/// that only serve tools are announced on their own, after the burst.
pub const LATE_ENDPOINTS_AFTER: Duration = Duration::from_millis(1000);

struct Late {
    at: Instant,
    serve_params: bool,
    /// [`Shell::started`] was called.
    started: bool,
}
/// Poll tokens of the six parameter services (subscriptions count up from 1).
const PARAM_TOKEN: usize = 1 << 30;

/// One process's ROS 2 presence: participant, node, poll, parameters.
pub struct Shell {
    /// First field: the servers go before the node and participant they were made from.
    param_server: Option<params::server::ParamServer>,
    /// The node's parameters (served by [`Shell::wait`]).
    pub params: params::ParamStore,
    ros: ros_args::RosArgs,
    default_name: String,
    graph: Option<GraphAnnouncer>,
    /// The endpoints created a moment after start-up (see [`LATE_ENDPOINTS_AFTER`]).
    late: Option<Late>,
    pub context: Context,
    pub node: Node,
    poll: mio1::Poll,
    events: mio1::Events,
    status: rustdds::DomainParticipantStatusListener,
    next_token: usize,
    readiness: Rc<RefCell<Readiness>>,
    last_sweep: Instant,
    own_prefix: GuidPrefix,
    lost: Vec<Lost>,
    gone: HashSet<GuidPrefix>,
}

impl Shell {
    /// A participant on `domain` and a node `/<base_name>` (root namespace), without
    /// parameter services.
    pub fn new(base_name: &str, domain: u16) -> Result<Shell> {
        Shell::with_ros_args(base_name, domain, ros_args::RosArgs::default(), None)
    }

    /// A participant on `domain` and a node named by the ROS arguments (`__node`, default
    /// `default_name`; `__ns`, default `/`), whose topic names they resolve; with `params`,
    /// the node also serves them (`~/list_parameters`, ...).
    pub fn with_ros_args(
        default_name: &str,
        domain: u16,
        ros: ros_args::RosArgs,
        params: Option<params::ParamStore>,
    ) -> Result<Shell> {
        let fqn = ros.fully_qualified_name(default_name);
        if params.is_some() {
            // A node (world, agent), not a tool: a hang while it starts is an error.
            watchdog::arm(
                watchdog::STALL,
                Duration::from_secs(1),
                watchdog::exit_stuck,
            );
        }
        // DDS Security when ROS_SECURITY_ENABLE=true (docs/security.md); an error if it is
        // asked for and cannot be had, never a silently insecure participant.
        let context = ports::open_participant(&fqn, domain, || {
            let (opts, sec) =
                security::context_options(ContextOptions::new().domain_id(domain), &fqn)?;
            Context::with_options(opts).map_err(|e| {
                anyhow!("cannot create the DDS participant on domain {domain}{sec}: {e:?}")
            })
        })?;
        let base_name = ros.node_name(default_name);
        let ns = ros.namespace();
        let node_name =
            NodeName::new(&ns, &base_name).map_err(|e| anyhow!("bad node name {fqn:?}: {e:?}"))?;
        // ros2-client's parameter services need its Spinner (see the crate docs): ours are in
        // `params`. rosout on, like rclpy.
        let node = context
            .new_node(
                node_name,
                NodeOptions::new()
                    .enable_rosout(true)
                    .start_parameter_services(false),
            )
            .map_err(|e| anyhow!("cannot create node {fqn}: {e:?}"))?;
        let poll = mio1::Poll::new().context("mio poll")?;
        let serve_params = params.is_some();
        let params = params.unwrap_or_else(|| params::ParamStore::new(&fqn));
        let mut status = context.domain_participant().status_listener();
        poll.registry()
            .register(
                status.as_status_source_mio1(),
                STATUS_TOKEN,
                mio1::Interest::READABLE,
            )
            .context("register the participant status listener")?;
        let own_prefix = prefix_of(&context.domain_participant().guid());
        Ok(Shell {
            param_server: None,
            params,
            ros,
            default_name: default_name.to_string(),
            graph: None,
            late: Some(Late {
                at: Instant::now() + LATE_ENDPOINTS_AFTER,
                serve_params,
                started: false,
            }),
            context,
            node,
            poll,
            events: mio1::Events::with_capacity(256),
            status,
            next_token: 1,
            readiness: Rc::new(RefCell::new(Readiness::default())),
            last_sweep: Instant::now(),
            own_prefix,
            lost: Vec::new(),
            gone: HashSet::new(),
        })
    }

    /// The final name of a topic for this node: namespace, `~`, remapping (see
    /// [`ros_args::RosArgs::resolve`]). Every endpoint and discovery count uses it.
    pub fn resolve(&self, name: &str) -> String {
        self.ros.resolve(&self.default_name, name)
    }

    /// `/ns/name` of this node.
    pub fn fully_qualified_name(&self) -> String {
        self.ros.fully_qualified_name(&self.default_name)
    }

    /// Creates the parameter services and the graph re-announcer once it is time (see
    /// [`LATE_ENDPOINTS_AFTER`]); a failure is logged, and the node runs without them.
    fn create_late_endpoints(&mut self) {
        let due = self
            .late
            .as_ref()
            .is_some_and(|l| l.started && Instant::now() >= l.at);
        if !due {
            return;
        }
        let late = self.late.take().unwrap();
        let fqn = self.fully_qualified_name();
        if late.serve_params {
            match params::server::ParamServer::new(
                &mut self.node,
                &fqn,
                self.poll.registry(),
                PARAM_TOKEN,
            ) {
                Ok(srv) => self.param_server = Some(srv),
                Err(e) => log::warn!("{fqn}: no parameter services: {e:#}"),
            }
        }
        match GraphAnnouncer::new(&self.context) {
            Ok(g) => self.graph = Some(g),
            Err(e) => log::warn!("{fqn}: no ros_discovery_info re-announcer: {e:#}"),
        }
        // Every endpoint of this node exists now.
        watchdog::disarm();
    }

    /// The node's start-up is over (its handshake done): the parameter services and the graph
    /// re-announcer are created by the next [`Shell::wait`] from [`LATE_ENDPOINTS_AFTER`] on.
    /// A node that never calls this (a tool) has neither.
    pub fn started(&mut self) {
        if let Some(l) = self.late.as_mut() {
            l.started = true;
        }
    }

    /// Answers pending parameter requests (also done by every [`Shell::wait`]).
    pub fn serve_parameters(&mut self) -> usize {
        match &self.param_server {
            Some(srv) => srv.serve(&mut self.params),
            None => 0,
        }
    }

    /// Domain id in use.
    pub fn domain_id(&self) -> u16 {
        self.context.domain_id()
    }

    /// Our own participant's GUID prefix.
    pub fn own_prefix(&self) -> GuidPrefix {
        self.own_prefix
    }

    fn topic<M: RosMessage>(
        &mut self,
        ros_topic: &str,
        qos: &QosProfile,
    ) -> Result<rustdds::Topic> {
        let name =
            Name::parse(ros_topic).map_err(|e| anyhow!("bad topic name {ros_topic:?}: {e:?}"))?;
        self.node
            .create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
            .map_err(|e| anyhow!("cannot create topic {ros_topic}: {e:?}"))
    }

    /// A publisher on a ROS topic (resolved with [`Shell::resolve`]).
    pub fn publisher<M: RosMessage>(&mut self, name: &str, qos: QosProfile) -> Result<Pub<M>> {
        let ros_topic = &self.resolve(name);
        let topic = self.topic::<M>(ros_topic, &qos)?;
        let inner = retry_when_busy(|| self.node.create_publisher::<M>(&topic, Some(qos.clone())))
            .map_err(|e| anyhow!("cannot create publisher on {ros_topic}: {e}"))?;
        Ok(Pub {
            inner,
            topic: ros_topic.to_string(),
        })
    }

    /// A subscription on a ROS topic (resolved with [`Shell::resolve`]), woken by
    /// [`Shell::wait`].
    pub fn subscription<M: RosMessage>(&mut self, name: &str, qos: QosProfile) -> Result<Sub<M>> {
        let ros_topic = &self.resolve(name);
        let topic = self.topic::<M>(ros_topic, &qos)?;
        let mut inner = retry_when_busy(|| {
            self.node
                .create_subscription::<M>(&topic, Some(qos.clone()))
        })
        .map_err(|e| anyhow!("cannot create subscription on {ros_topic}: {e}"))?;
        let token = mio1::Token(self.next_token);
        self.next_token += 1;
        self.poll
            .registry()
            .register(&mut inner, token, mio1::Interest::READABLE)
            .with_context(|| format!("register subscription {ros_topic}"))?;
        self.readiness.borrow_mut().ready.push(false);
        Ok(Sub {
            inner,
            topic: ros_topic.to_string(),
            token: token.0 - 1,
            readiness: Rc::clone(&self.readiness),
        })
    }

    /// Blocks until some subscription may have data, the participant reported a status
    /// change, a signal arrived, or `timeout` passed. Returns whether anything woke it.
    /// Parameter requests that arrived are answered before it returns.
    pub fn wait(&mut self, timeout: Duration) -> Result<bool> {
        watchdog::beat();
        let interrupted = match self.poll.poll(&mut self.events, Some(timeout)) {
            Ok(()) => false,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => true,
            Err(e) => return Err(anyhow!("poll failed: {e}")),
        };
        let woke = interrupted || !self.events.is_empty();
        let mut param_requests = false;
        {
            let mut r = self.readiness.borrow_mut();
            for ev in self.events.iter() {
                if ev.token().0 >= PARAM_TOKEN {
                    param_requests = true;
                } else if ev.token() != STATUS_TOKEN {
                    if let Some(x) = r.ready.get_mut(ev.token().0 - 1) {
                        *x = true;
                    }
                }
            }
            // A timeout, a signal, or 50 ms since the last sweep: read everything once.
            r.sweep = !woke || self.last_sweep.elapsed() > Duration::from_millis(50);
            if r.sweep {
                self.last_sweep = Instant::now();
                param_requests = true;
            }
        }
        self.drain_status();
        self.create_late_endpoints();
        if param_requests {
            self.serve_parameters();
        }
        if let Some(g) = self.graph.as_mut() {
            g.tick(&self.context);
        }
        Ok(woke)
    }

    /// Waits until `deadline` (or a wake-up), like [`Shell::wait`].
    pub fn wait_until(&mut self, deadline: Instant) -> Result<bool> {
        let now = Instant::now();
        let timeout = deadline.saturating_duration_since(now);
        self.wait(timeout)
    }

    fn drain_status(&mut self) {
        while let Some(ev) = self.status.try_recv_status() {
            if let DomainParticipantStatusEvent::ParticipantLost { id, reason } = ev {
                let mut p = [0u8; 12];
                p.copy_from_slice(id.as_ref());
                let id = p;
                if id != self.own_prefix && self.gone.insert(id) {
                    let reason = match reason {
                        LostReason::Disposed => "disposed".to_string(),
                        LostReason::Timeout { lease, elapsed } => format!(
                            "lease expired ({:.1} s without contact, lease {:.1} s)",
                            elapsed.to_std().as_secs_f64(),
                            lease.to_std().as_secs_f64()
                        ),
                    };
                    self.lost.push(Lost {
                        participant: id,
                        reason,
                    });
                }
            }
        }
    }

    /// Remote participants lost since the last call.
    pub fn lost_participants(&mut self) -> Vec<Lost> {
        self.drain_status();
        std::mem::take(&mut self.lost)
    }

    /// A participant that has been reported lost (it never counts in [`Shell::discovery`]).
    pub fn is_gone(&self, p: &GuidPrefix) -> bool {
        self.gone.contains(p)
    }

    /// Every remote reader and writer the DDS discovery database holds now, by topic.
    pub fn discovery(&self) -> Discovery {
        let dp = self.context.domain_participant();
        let mut d = Discovery::default();
        for w in dp.discovered_writers() {
            let guid = w.writer_proxy.remote_writer_guid;
            let p = prefix_of(&guid);
            if p == self.own_prefix || self.gone.contains(&p) {
                continue;
            }
            d.writers
                .entry(w.publication_topic_data.topic_name.clone())
                .or_default()
                .push(guid);
        }
        for r in dp.discovered_readers() {
            let guid = r.reader_proxy.remote_reader_guid;
            let p = prefix_of(&guid);
            if p == self.own_prefix || self.gone.contains(&p) {
                continue;
            }
            d.readers
                .entry(r.subscription_topic_data.topic_name().clone())
                .or_default()
                .push(guid);
        }
        d
    }
}

/// Simulation time of control ticks, exact in integer nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickClock {
    /// Control period [ns].
    pub period_ns: u64,
}

impl TickClock {
    /// The clock of a control period in seconds; it must be a whole number of nanoseconds,
    /// so that a stamp maps back to its tick exactly.
    pub fn new(control_period_s: f64) -> Result<TickClock> {
        let ns = control_period_s * 1e9;
        let rounded = ns.round();
        if rounded.is_nan() || rounded < 1.0 || (ns - rounded).abs() > 1e-3 {
            bail!("control period {control_period_s} s is not a whole number of nanoseconds");
        }
        Ok(TickClock {
            period_ns: rounded as u64,
        })
    }
    /// The stamp of tick `k`: `k * period`.
    pub fn stamp(&self, tick: u64) -> formation_msgs::builtin_interfaces::Time {
        formation_msgs::builtin_interfaces::Time::from_nanos(tick * self.period_ns)
    }
    /// The tick of a stamp made by [`TickClock::stamp`]; `None` if it falls between ticks.
    pub fn tick_of(&self, t: formation_msgs::builtin_interfaces::Time) -> Option<u64> {
        let ns = t.to_nanos()?;
        (ns % self.period_ns == 0).then_some(ns / self.period_ns)
    }
}

/// A header stamped with simulation time in frame `frame`.
pub fn header(
    stamp: formation_msgs::builtin_interfaces::Time,
    frame: &str,
) -> formation_msgs::std_msgs::Header {
    formation_msgs::std_msgs::Header {
        stamp,
        frame_id: frame.to_string(),
    }
}

/// The unit quaternion `qx(phi) * qy(theta) * qz(psi)` of `R = Rx(phi) Ry(theta) Rz(psi)`,
/// as `geometry_msgs/Quaternion`.
pub fn quaternion_from_euler(
    phi: f64,
    theta: f64,
    psi: f64,
) -> formation_msgs::geometry_msgs::Quaternion {
    let (sx, cx) = (phi / 2.0).sin_cos();
    let (sy, cy) = (theta / 2.0).sin_cos();
    let (sz, cz) = (psi / 2.0).sin_cos();
    // qx * qy = (cx cy, sx cy, cx sy, sx sy) as (w, x, y, z)
    let (w1, x1, y1, z1) = (cx * cy, sx * cy, cx * sy, sx * sy);
    // (qx qy) * qz, qz = (cz, 0, 0, sz)
    formation_msgs::geometry_msgs::Quaternion {
        w: w1 * cz - z1 * sz,
        x: x1 * cz + y1 * sz,
        y: y1 * cz - x1 * sz,
        z: z1 * cz + w1 * sz,
    }
}

/// `R = Rx(phi) Ry(theta) Rz(psi)` as rows.
pub fn rotation_from_euler(phi: f64, theta: f64, psi: f64) -> [[f64; 3]; 3] {
    let (sx, cx) = phi.sin_cos();
    let (sy, cy) = theta.sin_cos();
    let (sz, cz) = psi.sin_cos();
    [
        [cy * cz, -cy * sz, sy],
        [cx * sz + sx * sy * cz, cx * cz - sx * sy * sz, -sx * cy],
        [sx * sz - cx * sy * cz, sx * cz + cx * sy * sz, cx * cy],
    ]
}

/// `nav_msgs/Odometry` of a rigid body: pose in frame `world`, twist in the body frame
/// `child` (the ROS convention: `R^T pdot`, `R^T omega`).
pub fn odometry(
    stamp: formation_msgs::builtin_interfaces::Time,
    child: &str,
    x: &[f64; 6],
    v: &[f64; 6],
) -> formation_msgs::nav_msgs::Odometry {
    use formation_msgs::geometry_msgs::{
        Point, Pose, PoseWithCovariance, Twist, TwistWithCovariance, Vector3,
    };
    let r = rotation_from_euler(x[3], x[4], x[5]);
    let rt = |a: &[f64]| Vector3 {
        x: r[0][0] * a[0] + r[1][0] * a[1] + r[2][0] * a[2],
        y: r[0][1] * a[0] + r[1][1] * a[1] + r[2][1] * a[2],
        z: r[0][2] * a[0] + r[1][2] * a[1] + r[2][2] * a[2],
    };
    formation_msgs::nav_msgs::Odometry {
        header: header(stamp, "world"),
        child_frame_id: child.to_string(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: x[0],
                    y: x[1],
                    z: x[2],
                },
                orientation: quaternion_from_euler(x[3], x[4], x[5]),
            },
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: rt(&v[0..3]),
                angular: rt(&v[3..6]),
            },
            covariance: [0.0; 36],
        },
    }
}

/// Sets up logging for a node: `RUST_LOG` if set, else our own crates at `info` and the DDS
/// stack at `error` (ros2-client warns about an unset `ROS_DISTRO` in every process).
pub fn init_logging() {
    let _ = env_logger_lite::init();
}

mod env_logger_lite {
    //! A minimal `log` backend writing `[elapsed level target] message` to stderr, with
    //! `RUST_LOG`-style `target=level` filters.
    use log::{Level, LevelFilter, Log, Metadata, Record};
    use std::io::Write;
    use std::sync::OnceLock;
    use std::time::Instant;

    struct Logger {
        start: Instant,
        rules: Vec<(String, LevelFilter)>,
        default: LevelFilter,
        /// Records dropped by (target prefix, message substring): the harmless errors RustDDS
        /// logs in every DDS Security run while the keys are exchanged (thousands of them when
        /// many participants start). Only with the default filter: `RUST_LOG` shows them all.
        noise: &'static [(&'static str, &'static str)],
    }

    /// See [`Logger::noise`] (docs/security.md, "Logs").
    const SECURITY_NOISE: &[(&str, &str)] = &[
        ("rustdds::rtps::message_receiver", "SecurityError"),
        ("rustdds", "Could not find a remote EndpointCryptoHandle"),
    ];

    impl Logger {
        fn level_for(&self, target: &str) -> LevelFilter {
            self.rules
                .iter()
                .filter(|(t, _)| target.starts_with(t.as_str()))
                .max_by_key(|(t, _)| t.len())
                .map(|(_, l)| *l)
                .unwrap_or(self.default)
        }
    }

    impl Log for Logger {
        fn enabled(&self, m: &Metadata) -> bool {
            m.level() <= self.level_for(m.target())
        }
        fn log(&self, r: &Record) {
            if !self.enabled(r.metadata()) {
                return;
            }
            if self.noise.iter().any(|(t, _)| r.target().starts_with(t)) {
                let msg = r.args().to_string();
                if self
                    .noise
                    .iter()
                    .any(|(t, m)| r.target().starts_with(t) && msg.contains(m))
                {
                    return;
                }
            }
            let t = self.start.elapsed().as_secs_f64();
            let lvl = match r.level() {
                Level::Error => "ERROR",
                Level::Warn => "WARN ",
                Level::Info => "INFO ",
                Level::Debug => "DEBUG",
                Level::Trace => "TRACE",
            };
            let _ = writeln!(
                std::io::stderr(),
                "[{t:9.3} {lvl} {}] {}",
                r.target(),
                r.args()
            );
        }
        fn flush(&self) {}
    }

    static LOGGER: OnceLock<Logger> = OnceLock::new();

    pub fn init() -> Result<(), log::SetLoggerError> {
        let user_spec = std::env::var("RUST_LOG").ok();
        let noise = if user_spec.is_some() {
            &[][..]
        } else {
            SECURITY_NOISE
        };
        let spec = user_spec.unwrap_or_else(|| "info,rustdds=error,ros2_client=error".to_string());
        let mut default = LevelFilter::Info;
        let mut rules = Vec::new();
        for part in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            match part.split_once('=') {
                Some((t, l)) => rules.push((t.to_string(), l.parse().unwrap_or(LevelFilter::Info))),
                None => default = part.parse().unwrap_or(LevelFilter::Info),
            }
        }
        let max = rules
            .iter()
            .map(|(_, l)| *l)
            .chain([default])
            .max()
            .unwrap_or(LevelFilter::Info);
        let logger = LOGGER.get_or_init(|| Logger {
            start: Instant::now(),
            rules,
            default,
            noise,
        });
        log::set_logger(logger)?;
        log::set_max_level(max);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_clock_is_exact() {
        let c = TickClock::new(0.01).unwrap();
        assert_eq!(c.period_ns, 10_000_000);
        for k in [0u64, 1, 99, 100, 2999, 3000, 1_000_000] {
            assert_eq!(c.tick_of(c.stamp(k)), Some(k));
        }
        assert!(TickClock::new(1e-10).is_err());
        assert!(TickClock::new(0.0).is_err());
        assert_eq!(
            c.tick_of(formation_msgs::builtin_interfaces::Time { sec: 0, nanosec: 5 }),
            None
        );
    }

    #[test]
    fn quaternion_matches_rotation() {
        let (phi, theta, psi) = (0.3, -0.7, 2.1);
        let q = quaternion_from_euler(phi, theta, psi);
        let (w, x, y, z) = (q.w, q.x, q.y, q.z);
        let from_q = [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - w * z),
                2.0 * (x * z + w * y),
            ],
            [
                2.0 * (x * y + w * z),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - w * x),
            ],
            [
                2.0 * (x * z - w * y),
                2.0 * (y * z + w * x),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ];
        let r = rotation_from_euler(phi, theta, psi);
        for i in 0..3 {
            for j in 0..3 {
                assert!((r[i][j] - from_q[i][j]).abs() < 1e-12, "{i}{j}");
            }
        }
        assert!((w * w + x * x + y * y + z * z - 1.0).abs() < 1e-12);
    }
}
