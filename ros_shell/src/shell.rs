//! [`Shell`]: one process's ROS 2 presence (participant, node, poll loop, parameters), and the
//! DDS domain it runs on.

use crate::discovery::{prefix_of, Discovery, GraphAnnouncer, GuidPrefix, Lost};
use crate::pubsub::{retry_when_busy, Pub, Readiness, Sub};
use crate::{params, ports, qos, ros_args, security, watchdog};
use anyhow::{anyhow, bail, Context as _, Result};
use formation_msgs::RosMessage;
use ros2_client::dds::rustdds::{
    self, mio1, DomainParticipantStatusEvent, LostReason, RTPSEntity, StatusEvented, GUID,
};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile,
};
use std::cell::RefCell;
use std::collections::HashSet;
use std::rc::Rc;
use std::time::{Duration, Instant};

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
    /// This node's writer is the one `/rosout` publishes on ([`crate::rosout::attach`]).
    rosout: bool,
}

impl Drop for Shell {
    /// The node goes: `/rosout` lets its writer go with it (records logged after this are in
    /// the log file only), so the writer does not keep the participant alive.
    fn drop(&mut self) {
        if self.rosout {
            crate::rosout::off();
        }
    }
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
        // Before any endpoint: each announces its type hash.
        crate::type_hash::register();
        // DDS Security when ROS_SECURITY_ENABLE=true (docs/security.md); an error if it is
        // asked for and cannot be had, never a silently insecure participant.
        let (opts, sec) = security::context_options(ContextOptions::new().domain_id(domain), &fqn)?;
        let context = Context::with_options(opts).map_err(|e| {
            anyhow!("cannot create the DDS participant on domain {domain}{sec}: {e:?}")
        })?;
        ports::log_participant_ports(&fqn, domain, &context);
        let base_name = ros.node_name(default_name);
        let ns = ros.namespace();
        let node_name =
            NodeName::new(&ns, &base_name).map_err(|e| anyhow!("bad node name {fqn:?}: {e:?}"))?;
        // ros2-client's parameter services need its Spinner (see the crate docs): ours are in
        // `params`. Our own /rosout writer ([`crate::rosout`]), with rcl's QoS.
        let mut node = context
            .new_node(
                node_name,
                NodeOptions::new()
                    .enable_rosout(false)
                    .start_parameter_services(false),
            )
            .map_err(|e| anyhow!("cannot create node {fqn}: {e:?}"))?;
        let settings = ros.rosout_settings(default_name);
        let mut rosout = false;
        if settings.enabled {
            match node.create_publisher(&context.get_rosout_topic(), Some(qos::rosout())) {
                Ok(w) => {
                    crate::rosout::attach(w, crate::rosout::logger_name(&fqn), settings);
                    rosout = true;
                }
                Err(e) => {
                    crate::rosout::off();
                    log::warn!("no /rosout for {fqn} (the log file has every record): {e:?}")
                }
            }
        } else {
            crate::rosout::off();
        }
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
            rosout,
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

    /// A ros2-client publisher on a ROS topic (resolved), for async use (`async_publish`).
    pub fn ros2_publisher<M: RosMessage>(
        &mut self,
        name: &str,
        qos: QosProfile,
    ) -> Result<ros2_client::Publisher<M>> {
        let ros_topic = &self.resolve(name);
        let topic = self.topic::<M>(ros_topic, &qos)?;
        retry_when_busy(|| self.node.create_publisher::<M>(&topic, Some(qos.clone())))
            .map_err(|e| anyhow!("cannot create publisher on {ros_topic}: {e}"))
    }

    /// A ros2-client subscription on a ROS topic (resolved), for async use (`async_take`); not
    /// registered with [`Shell::wait`]'s poll.
    pub fn ros2_subscription<M: RosMessage>(
        &mut self,
        name: &str,
        qos: QosProfile,
    ) -> Result<ros2_client::Subscription<M>> {
        let ros_topic = &self.resolve(name);
        let topic = self.topic::<M>(ros_topic, &qos)?;
        retry_when_busy(|| {
            self.node
                .create_subscription::<M>(&topic, Some(qos.clone()))
        })
        .map_err(|e| anyhow!("cannot create subscription on {ros_topic}: {e}"))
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
    ///
    /// Only GUIDs and topic names are copied out of the database (the vendored RustDDS's
    /// `discovered_*_topics`): a full snapshot copies every endpoint's QoS too, which at 64
    /// participants made the start-up polls the largest CPU cost of a node.
    pub fn discovery(&self) -> Discovery {
        let dp = self.context.domain_participant();
        let mut d = Discovery::default();
        let live = |guid: &GUID| {
            let p = prefix_of(guid);
            p != self.own_prefix && !self.gone.contains(&p)
        };
        for (guid, topic) in dp.discovered_writer_topics() {
            if live(&guid) {
                d.writers.entry(topic).or_default().push(guid);
            }
        }
        for (guid, topic) in dp.discovered_reader_topics() {
            if live(&guid) {
                d.readers.entry(topic).or_default().push(guid);
            }
        }
        d
    }
}
