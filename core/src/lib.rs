//! `formation_core`: the pure math of the decentralized formation controller of
//! Verginis, Nikou and Dimarogonas ("Position and Orientation Based Formation Control of
//! Multiple Rigid Bodies with Collision Avoidance and Connectivity Maintenance").
//!
//! Plain synchronous Rust: no I/O, no async, no middleware. The ROS 2 nodes and the CLI are
//! thin shells around this crate.
//!
//! * [`scenario`]: the file format and the resolved model; [`validate`]: the paper's assumptions;
//! * [`geometry`]: Euler angles, `J_q`, rotations; [`potential`]: gamma, beta, the navigation
//!   potential and its gradients; [`control`]: Theorem 1, split per agent;
//! * [`safety`]: the sampled-data safety layer; [`safety_log`]: what it did over a run;
//! * [`dynamics`]: rigid bodies and RK4; [`monitor`]: the six specs; [`world`]: bodies + monitor +
//!   recorder; [`sim`]: the in-process simulator; [`summary`]: `summary.json`.

pub mod campaign;
pub mod control;
pub mod controller;
pub mod dynamics;
pub mod exchange;
pub mod generate;
pub mod geometry;
pub mod grid;
pub mod monitor;
pub mod observe;
pub mod potential;
pub mod reference;
pub mod run;
pub mod safety;
pub mod safety_log;
pub mod scenario;
pub mod sim;
pub mod state;
pub mod summary;
pub mod validate;
pub mod world;

pub use scenario::{AgentId, AgentParams, Edge, Obstacle, Scenario, ScenarioFile};
pub use state::AgentState;
pub use world::World;
