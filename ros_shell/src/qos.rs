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
/// `/agent_<i>/wrench`, `*/status`): reliable, transient-local, keep-last 16 (the readers; the
/// writers keep the latest sample only: [`control_writer`]).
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

/// The writers of the controller topics: [`control`] with keep-last 1, the latest sample.
///
/// History depth does not decide what a matched reliable reader gets (the writer keeps every
/// sample until each reliable reader has acknowledged it; [`WRITE_BLOCK`] bounds that), only
/// what a reader that joins later gets: the newest sample, as from a latched topic. A
/// `ros2 topic echo` started five seconds into a run first prints the current tick and status,
/// not the first second of the run (the writers' RustDDS carries a patch for that:
/// docs/upstream/rustdds-late-joiner.md).
pub const fn control_writer() -> QosProfile {
    QosProfile {
        history: History::KeepLast { depth: 1 },
        ..control()
    }
}

/// The writer of `/agent_<i>/state`: [`control_writer`], but volatile. The world sends these
/// only while some process reads them (and in the first second of a run), so a latched
/// sample would be the one of the last time someone read them, seconds or minutes old; a
/// reader that joins later gets the next one instead, within a second (the world checks the
/// graph once a second). No control loop reads them.
pub const fn state_writer() -> QosProfile {
    QosProfile {
        durability: Durability::Volatile,
        ..control_writer()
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
/// again (the agent's lockstep loop, [`crate::Resend`]); the world whose tick does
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

/// `/rosout`: rcl's `rcl_qos_profile_rosout_default` (reliable, transient-local, keep-last
/// 1000, lifespan 10 s), so a console that starts late still gets the recent records. A full
/// send window fails at once: a node never waits for a log reader.
pub const fn rosout() -> QosProfile {
    QosProfile {
        reliability: Reliability::Reliable {
            when_full: WhenFull::Fail,
        },
        durability: Durability::TransientLocal,
        history: History::KeepLast { depth: 1000 },
        lifespan: Some(Duration::from_secs(10)),
        ..tools()
    }
}
