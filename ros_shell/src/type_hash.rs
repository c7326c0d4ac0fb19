//! The RIHS01 type hash of every endpoint, announced the way ROS 2 Jazzy's rmw does: in the
//! endpoint's DDS USER_DATA QoS, `typehash=RIHS01_<64 hex>;` (rmw_dds_common). Without it
//! `ros2 topic info -v` prints `Topic type hash: INVALID`, and tools that compare hashes
//! treat the endpoint as of an unknown type.
//!
//! [`register`] gives RustDDS (patched, `vendor/rustdds`, docs/upstream/rustdds-user-data.md)
//! the USER_DATA of every DDS type name the project's endpoints use
//! ([`formation_msgs::type_hash::all_hashes`]): the project's and the standard messages, the
//! parameter services' request and response types, and ros2-client's own endpoints
//! (`/rosout`, `/parameter_events`, `ros_discovery_info`). RustDDS puts it on each endpoint
//! created afterwards, so it runs before the participant is created ([`crate::Shell`]).

use formation_msgs::type_hash::{all_hashes, dds_type_name, user_data};
use ros2_client::dds::rustdds;
use std::sync::Once;

static REGISTERED: Once = Once::new();

/// Registers the type hash of every type the project's endpoints carry with RustDDS, once per
/// process. A type whose description cannot be built (a bug, which the unit tests of
/// `formation_msgs::type_hash` catch) is logged, and its endpoints announce no hash.
pub fn register() {
    REGISTERED.call_once(|| match all_hashes() {
        Ok(hashes) => {
            for (ros_name, hash) in hashes {
                rustdds::set_type_user_data(&dds_type_name(&ros_name), user_data(&hash));
            }
        }
        Err(e) => log::warn!("type hashes not announced: {e}"),
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_type_is_registered_under_its_dds_name() {
        register();
        let odom = rustdds::type_user_data("nav_msgs::msg::dds_::Odometry_");
        assert_eq!(
            String::from_utf8(odom).unwrap(),
            "typehash=RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0;"
        );
        for name in [
            "formation_msgs::msg::dds_::AgentStates_",
            "rcl_interfaces::msg::dds_::Log_",
            "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_",
            "rcl_interfaces::srv::dds_::GetParameters_Request_",
            "rcl_interfaces::srv::dds_::GetParameters_Response_",
            "tf2_msgs::msg::dds_::TFMessage_",
        ] {
            let u = rustdds::type_user_data(name);
            assert!(
                u.starts_with(b"typehash=RIHS01_") && u.ends_with(b";"),
                "{name}"
            );
        }
        assert!(rustdds::type_user_data("unknown::msg::dds_::Nothing_").is_empty());
    }
}
