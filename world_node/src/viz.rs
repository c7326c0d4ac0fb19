//! What the world publishes for ROS 2 tools besides odometry and `/clock`:
//!
//! * `/tf` (`tf2_msgs/TFMessage`): one transform `world -> agent_<id>` per agent (position and
//!   the quaternion `qx(phi) qy(theta) qz(psi)` of `formation_core::geometry::quaternion`), at
//!   `tf_rate` Hz of simulation time (default: every control tick);
//! * `/world/markers` (`visualization_msgs/MarkerArray`): the workspace sphere, the obstacles,
//!   each body, its sensing range and its name, and the formation edges coloured by their
//!   error (green at or below the tolerance, red at 1 and above, log scale between), at
//!   `markers_rate` Hz of simulation time (default 10);
//! * `/diagnostics` (`diagnostic_msgs/DiagnosticArray`): the six specifications with their live
//!   margins (`formation: <spec>`) and the run's progress (`formation: run`), at
//!   `diagnostics_rate` Hz of simulation time (default 10).
//!
//! Rates are ROS 2 parameters of `/world` that may change while it runs (`ros2 param set
//! /world markers_rate 2.0`); 0 turns a topic off. They count in simulation time, so a lockstep
//! run (faster than real time) publishes proportionally more often per wall second. Nothing
//! here feeds back into the run. Everything is published after the states of the tick, while
//! the agents compute.

use anyhow::Result;
use formation_core::{Scenario, World};
use formation_msgs::builtin_interfaces::Time;
use formation_msgs::diagnostic_msgs::DiagnosticArray;
use formation_msgs::tf2_msgs::TFMessage;
use formation_msgs::visualization_msgs::MarkerArray;
use formation_record::node::WorldRecorder;
use formation_record::tools;
/// The messages themselves are built in `formation_record::tools`, shared with the live view
/// and the in-process recording.
use formation_record::tools::{decimation, diagnostic_array};
use ros_shell::params::{Param, ParamStore, Value};
use ros_shell::{names, qos, Pub, Shell, TickClock};
use std::time::{Duration, Instant};

/// The rate parameters (Hz of simulation time), with their defaults for a control rate.
pub fn declare_params(store: &mut ParamStore, control_rate: f64) {
    for (name, default, what) in [
        ("tf_rate", control_rate, "/tf (world -> agent_<id>)"),
        (
            "markers_rate",
            tools::MARKERS_HZ,
            "/world/markers (visualization_msgs/MarkerArray)",
        ),
        (
            "diagnostics_rate",
            tools::DIAGNOSTICS_HZ,
            "/diagnostics (the six spec margins)",
        ),
    ] {
        store.declare(
            Param::runtime(
                name,
                Value::Double(default.min(control_rate)),
                &format!(
                    "Hz of simulation time at which {what} is published; 0 = off; at most the \
                     control rate (a message every tick); may change while running"
                ),
            )
            .range(0.0, 1000.0),
        );
    }
}

/// The tool topics of the world.
pub struct Viz {
    tf: Pub<TFMessage>,
    markers: Pub<MarkerArray>,
    diagnostics: Pub<DiagnosticArray>,
    control_rate: f64,
    /// `[tf, markers, diagnostics]` decimation, derived from the parameters of `generation`.
    every: [Option<u64>; 3],
    generation: u64,
    first_markers: bool,
    frames: Vec<String>,
    /// Messages published `[tf, markers, diagnostics]`, and the time spent building and
    /// publishing them.
    pub counts: [u64; 3],
    pub spent: Duration,
}

impl Viz {
    pub fn new(sh: &mut Shell, s: &Scenario) -> Result<Viz> {
        Ok(Viz {
            tf: sh.publisher(names::TF, qos::tools())?,
            markers: sh.publisher(names::MARKERS, qos::tools())?,
            diagnostics: sh.publisher(names::DIAGNOSTICS, qos::tools())?,
            control_rate: 1.0 / s.control_period,
            every: [None; 3],
            generation: u64::MAX,
            first_markers: true,
            frames: s.agents.iter().map(|a| names::agent_node(a.id)).collect(),
            counts: [0; 3],
            spent: Duration::ZERO,
        })
    }

    /// Publishes what is due at the world's current tick (every topic at the final state);
    /// `/tf` only when `tf_read` (some process reads it: it goes out every tick by default).
    /// With a recorder, every message that is due goes to it too (`/tf` also when no one
    /// reads it on DDS).
    pub fn publish(
        &mut self,
        params: &ParamStore,
        w: &World,
        clock: &TickClock,
        mode: &str,
        tf_read: bool,
        rec: Option<&WorldRecorder>,
    ) -> Result<()> {
        let t0 = Instant::now();
        if params.generation() != self.generation {
            self.generation = params.generation();
            for (k, name) in ["tf_rate", "markers_rate", "diagnostics_rate"]
                .iter()
                .enumerate()
            {
                self.every[k] = decimation(params.f64(name), self.control_rate);
            }
        }
        let k = w.tick();
        let due = |e: Option<u64>| e.is_some_and(|n| k.is_multiple_of(n) || w.done());
        let stamp = clock.stamp(k);
        if due(self.every[0]) && (tf_read || rec.is_some()) {
            let m = self.tf_message(w, stamp);
            if let Some(rec) = rec {
                rec.put(&self.tf.topic, &m, stamp);
            }
            if tf_read {
                self.tf.publish(m)?;
                self.counts[0] += 1;
            }
        }
        if due(self.every[1]) {
            let m = self.marker_array(w, stamp);
            self.first_markers = false;
            if let Some(rec) = rec {
                rec.put(&self.markers.topic, &m, stamp);
            }
            self.markers.publish(m)?;
            self.counts[1] += 1;
        }
        if due(self.every[2]) {
            let m = diagnostic_array(w, stamp, mode);
            if let Some(rec) = rec {
                rec.put(&self.diagnostics.topic, &m, stamp);
            }
            self.diagnostics.publish(m)?;
            self.counts[2] += 1;
        }
        self.spent += t0.elapsed();
        Ok(())
    }

    fn tf_message(&self, w: &World, stamp: Time) -> TFMessage {
        tools::tf_message(w, &self.frames, stamp)
    }

    fn marker_array(&self, w: &World, stamp: Time) -> MarkerArray {
        tools::marker_array(w, stamp, self.first_markers)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_msgs::diagnostic_msgs::DiagnosticStatus;
    use formation_record::tools::error_colour;

    #[test]
    fn decimation_follows_the_rate_in_simulation_time() {
        assert_eq!(decimation(100.0, 100.0), Some(1));
        assert_eq!(decimation(50.0, 100.0), Some(2));
        assert_eq!(decimation(10.0, 100.0), Some(10));
        assert_eq!(decimation(3.0, 100.0), Some(33));
        assert_eq!(decimation(1000.0, 100.0), Some(1));
        assert_eq!(decimation(0.0, 100.0), None);
    }

    #[test]
    fn edge_colours_go_from_green_to_red() {
        let g = error_colour(1e-4, 1e-3);
        assert_eq!((g.r, g.g), (0.0, 1.0));
        let r = error_colour(3.0, 1e-3);
        assert_eq!((r.r, r.g), (1.0, 0.0));
        let m = error_colour(0.031_622_776_601_683_79, 1e-3); // 10^-1.5: half way
        assert!((m.r - 0.5).abs() < 1e-6, "{m:?}");
    }

    #[test]
    fn diagnostics_carry_the_six_specs_with_exact_margins() {
        let yaml =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../config/paper.yaml"))
                .unwrap();
        let (s, _) = formation_core::validate::load(&yaml, "paper.yaml").unwrap();
        let w = World::new(&s);
        let d = diagnostic_array(&w, Time::default(), "lockstep");
        let names: Vec<&str> = d.status.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "formation: formation",
                "formation: agent_collision",
                "formation: obstacle_collision",
                "formation: workspace_boundary",
                "formation: connectivity",
                "formation: singularity",
                "formation: run"
            ]
        );
        let margin: f64 = d.status[1].values[0].value.parse().unwrap();
        assert_eq!(margin, w.margins().agent_collision.value);
        assert!(d.status.iter().all(|s| s.level == DiagnosticStatus::OK));
    }
}
