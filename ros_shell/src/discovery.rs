//! What DDS discovery knows: remote endpoints per topic, participants by GUID prefix, the ones
//! lost, and the re-announcer of this participant's ROS 2 graph entry.

use crate::names;
use anyhow::{anyhow, Result};
use ros2_client::dds::rustdds::{self, GUID};
use ros2_client::Context;
use std::collections::HashMap;
use std::time::{Duration, Instant};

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
pub(crate) struct GraphAnnouncer {
    writer: rustdds::no_key::DataWriter<
        ros2_client::entities_info::ParticipantEntitiesInfo,
        rustdds::CDRSerializerAdapter<ros2_client::entities_info::ParticipantEntitiesInfo>,
    >,
    next: Instant,
    sent: u32,
}

impl GraphAnnouncer {
    pub(crate) fn new(context: &Context) -> Result<GraphAnnouncer> {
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
    pub(crate) fn tick(&mut self, context: &Context) {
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
