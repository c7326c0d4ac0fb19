//! Shared ROS 2 plumbing of the formation nodes (`world_node`, `agent_node`) and tools.
//!
//! * One `ros2-client` [`Context`](ros2_client::Context) (one DDS participant) and one node
//!   per process, on the domain of `ROS_DOMAIN_ID` ([`domain_id_from_env`];
//!   `Context::new()` would ignore it): [`shell`].
//! * The QoS choices of the project ([`qos`]) and the names of nodes and topics ([`names`]),
//!   written down in `docs/distributed.md`.
//! * A synchronous mio poll loop ([`Shell::wait`]): every subscription and the participant's
//!   status listener wake the same `Poll`; callers then drain every subscription with
//!   [`Sub::take_all`] ([`pubsub`]). No async runtime, no background executor, so each node's
//!   control flow is a plain loop (docs/decisions/0001-poll-loop.md says why).
//! * Discovery bookkeeping without ros2-client's `Spinner` (the spinner subscribes `/clock` as
//!   `builtin_interfaces/Time`, which would give `/clock` a second type in the graph):
//!   [`Shell::discovery`] counts the remote readers/writers of each topic straight from the
//!   DDS discovery database, and [`Shell::lost_participants`] reports remote participants the
//!   DDS layer has lost (disposed or lease expired) ([`discovery`]).
//! * The process ([`process`]): exit codes, SIGINT/SIGTERM turned into a flag the loops poll
//!   (so a node returns from `main` and drops its participant, which tells the others it is
//!   gone instead of leaving a stale entry for the lease time), logging, the scenario loader
//!   and the run folder.
//! * Tick stamps and resend timing ([`clock`]); conversions between the core's types and the
//!   wire types ([`convert`]); the nodes' common arguments ([`node`]).
//! * The ROS 2 command line ([`ros_args`]: `--ros-args -r __node:=.. -r __ns:=.. --params-file
//!   F -p n:=v`, remapping) and ROS 2 parameters with their six services ([`params`]), served
//!   from [`Shell::wait`], so every loop of a node answers `ros2 param` while it runs.
//!
//! No formation logic lives here: who talks to whom is `formation_core::exchange`, the tick
//! protocols are in the node binaries.

pub use ros2_client;

pub mod clock;
pub mod convert;
pub mod discovery;
pub mod names;
pub mod node;
pub mod params;
pub mod ports;
pub mod process;
pub mod pubsub;
pub mod qos;
pub mod ros_args;
pub mod rosout;
pub mod security;
pub mod shell;
pub mod stats;
pub mod type_hash;
pub mod watchdog;

pub use clock::{header, Resend, TickClock};
pub use convert::odometry;
pub use discovery::{hex, prefix_of, Discovery, GuidPrefix, Lost};
pub use process::{
    init_logging, install_signal_handlers, one_malloc_arena, stop_requested, stop_signal,
};
pub use pubsub::{Pub, Sub};
pub use shell::{domain_id_from_env, Shell, LATE_ENDPOINTS_AFTER};
