//! `formation_core`: the pure math of the decentralized formation controller of
//! Verginis, Nikou and Dimarogonas ("Position and Orientation Based Formation Control of
//! Multiple Rigid Bodies with Collision Avoidance and Connectivity Maintenance").
//!
//! Plain synchronous Rust: no I/O, no async, no middleware. The ROS 2 nodes and the CLI are
//! thin shells around this crate.

pub mod scenario;
pub mod validate;

pub use scenario::{AgentId, AgentParams, Edge, Obstacle, Scenario, ScenarioFile};
