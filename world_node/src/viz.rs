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
use formation_core::geometry;
use formation_core::monitor::Spec;
use formation_core::{Scenario, World};
use formation_msgs::builtin_interfaces::Time;
use formation_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use formation_msgs::geometry_msgs::{
    Point, Pose, Quaternion, Transform, TransformStamped, Vector3,
};
use formation_msgs::std_msgs::ColorRGBA;
use formation_msgs::tf2_msgs::TFMessage;
use formation_msgs::visualization_msgs::{Marker, MarkerArray};
use ros_shell::params::{Param, ParamStore, Value};
use ros_shell::{header, names, qos, Pub, Shell, TickClock};
use std::time::{Duration, Instant};

/// The rate parameters (Hz of simulation time), with their defaults for a control rate.
pub fn declare_params(store: &mut ParamStore, control_rate: f64) {
    for (name, default, what) in [
        ("tf_rate", control_rate, "/tf (world -> agent_<id>)"),
        (
            "markers_rate",
            10.0,
            "/world/markers (visualization_msgs/MarkerArray)",
        ),
        (
            "diagnostics_rate",
            10.0,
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

/// Publishes every `every` ticks (`None`: off).
fn decimation(rate_hz: f64, control_rate: f64) -> Option<u64> {
    if rate_hz <= 0.0 {
        None
    } else {
        Some(((control_rate / rate_hz).round() as u64).max(1))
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
    pub fn publish(
        &mut self,
        params: &ParamStore,
        w: &World,
        clock: &TickClock,
        mode: &str,
        tf_read: bool,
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
        if due(self.every[0]) && tf_read {
            self.tf.publish(self.tf_message(w, stamp))?;
            self.counts[0] += 1;
        }
        if due(self.every[1]) {
            let m = self.marker_array(w, stamp);
            self.first_markers = false;
            self.markers.publish(m)?;
            self.counts[1] += 1;
        }
        if due(self.every[2]) {
            self.diagnostics.publish(diagnostic_array(w, stamp, mode))?;
            self.counts[2] += 1;
        }
        self.spent += t0.elapsed();
        Ok(())
    }

    fn tf_message(&self, w: &World, stamp: Time) -> TFMessage {
        TFMessage {
            transforms: w
                .states()
                .iter()
                .zip(&self.frames)
                .map(|(st, frame)| TransformStamped {
                    header: header(stamp, "world"),
                    child_frame_id: frame.clone(),
                    transform: Transform {
                        translation: Vector3 {
                            x: st.x[0],
                            y: st.x[1],
                            z: st.x[2],
                        },
                        rotation: quaternion(st.x[3], st.x[4], st.x[5]),
                    },
                })
                .collect(),
        }
    }

    fn marker_array(&self, w: &World, stamp: Time) -> MarkerArray {
        let s = w.scenario();
        let mut markers = Vec::new();
        let base = |ns: &str, id: i32, ty: i32| Marker {
            header: header(stamp, "world"),
            ns: ns.to_string(),
            id,
            r#type: ty,
            action: Marker::ADD,
            ..Default::default()
        };
        if self.first_markers {
            // Clears what an earlier run left in RViz.
            markers.push(Marker {
                action: Marker::DELETEALL,
                ..base("", 0, 0)
            });
        }
        let sphere = |ns: &str, id: i32, p: Point, q: Quaternion, d: f64, c: ColorRGBA| Marker {
            pose: Pose {
                position: p,
                orientation: q,
            },
            scale: Vector3 { x: d, y: d, z: d },
            color: c,
            ..base(ns, id, Marker::SPHERE)
        };
        let ident = Quaternion::default();
        markers.push(sphere(
            "workspace",
            0,
            Point::default(),
            ident,
            2.0 * s.workspace_radius,
            rgba(0.55, 0.6, 0.7, 0.07),
        ));
        for (i, o) in s.obstacles.iter().enumerate() {
            markers.push(sphere(
                "obstacles",
                i as i32,
                point(o.center[0], o.center[1], o.center[2]),
                ident,
                2.0 * o.radius,
                rgba(0.85, 0.25, 0.2, 0.85),
            ));
        }
        for (a, st) in s.agents.iter().zip(w.states()) {
            let p = point(st.x[0], st.x[1], st.x[2]);
            let id = a.id as i32;
            markers.push(sphere(
                "agents",
                id,
                p,
                quaternion(st.x[3], st.x[4], st.x[5]),
                2.0 * a.radius,
                rgba(0.15, 0.45, 0.95, 0.95),
            ));
            markers.push(sphere(
                "sensing",
                id,
                p,
                ident,
                2.0 * a.sensing_radius,
                rgba(0.3, 0.65, 1.0, 0.05),
            ));
            markers.push(Marker {
                pose: Pose {
                    position: point(p.x, p.y, p.z + a.radius + 0.25),
                    orientation: ident,
                },
                scale: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 0.25,
                },
                color: rgba(1.0, 1.0, 1.0, 0.9),
                text: format!("agent_{}", a.id),
                ..base("labels", id, Marker::TEXT_VIEW_FACING)
            });
        }
        let errors = w.edge_errors();
        let mut edges = Marker {
            pose: Pose {
                position: Point::default(),
                orientation: ident,
            },
            scale: Vector3 {
                x: 0.03,
                y: 0.0,
                z: 0.0,
            },
            color: rgba(1.0, 1.0, 1.0, 1.0),
            ..base("edges", 0, Marker::LINE_LIST)
        };
        for (e, err) in s.edges.iter().zip(errors) {
            let (Some(i), Some(j)) = (s.index_of(e.i), s.index_of(e.j)) else {
                continue;
            };
            let c = error_colour(err, s.tolerance);
            for k in [i, j] {
                let x = &w.states()[k].x;
                edges.points.push(point(x[0], x[1], x[2]));
                edges.colors.push(c);
            }
        }
        markers.push(edges);
        MarkerArray { markers }
    }
}

fn point(x: f64, y: f64, z: f64) -> Point {
    Point { x, y, z }
}

fn rgba(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
    ColorRGBA { r, g, b, a }
}

/// `qx(phi) qy(theta) qz(psi)` as `geometry_msgs/Quaternion`.
fn quaternion(phi: f64, theta: f64, psi: f64) -> Quaternion {
    let [w, x, y, z] = geometry::quaternion(&nalgebra::Vector3::new(phi, theta, psi));
    Quaternion { x, y, z, w }
}

/// Green at or below the tolerance, red at an error of 1 (m and rad together) and above,
/// log scale between; magenta for a NaN error.
pub fn error_colour(err: f64, tolerance: f64) -> ColorRGBA {
    if err.is_nan() {
        return rgba(1.0, 0.0, 1.0, 1.0);
    }
    let lo = tolerance.max(1e-12).log10();
    let t = if lo >= 0.0 {
        if err > tolerance {
            1.0
        } else {
            0.0
        }
    } else {
        ((err.max(1e-300).log10() - lo) / -lo).clamp(0.0, 1.0)
    };
    rgba(t as f32, (1.0 - t) as f32, 0.1, 1.0)
}

fn kv(key: &str, value: impl ToString) -> KeyValue {
    KeyValue {
        key: key.to_string(),
        value: value.to_string(),
    }
}

/// The six specifications (and the run) as diagnostics. Margins are written in shortest
/// round-trip form, the same numbers as the margin columns of `trajectory.csv` at that tick.
pub fn diagnostic_array(w: &World, stamp: Time, mode: &str) -> DiagnosticArray {
    let s = w.scenario();
    let hw = format!("scenario {}", s.name);
    let mut status = Vec::new();
    let errors = w.edge_errors();
    let max_err = errors.iter().copied().fold(0.0, f64::max);
    let converged = max_err < s.tolerance;
    let mut values = vec![
        kv("max_edge_error", max_err),
        kv("tolerance", s.tolerance),
        kv("held", converged),
    ];
    for (e, err) in s.edges.iter().zip(&errors) {
        values.push(kv(&format!("edge {}-{}", e.i, e.j), err));
    }
    status.push(DiagnosticStatus {
        level: DiagnosticStatus::OK,
        name: "formation: formation".into(),
        message: if converged {
            format!(
                "converged: max edge error {max_err:.3e} < tolerance {}",
                s.tolerance
            )
        } else {
            format!(
                "converging: max edge error {max_err:.3e} (tolerance {}, judged at t_final)",
                s.tolerance
            )
        },
        hardware_id: hw.clone(),
        values,
    });
    let monitor = w.monitor();
    for (k, spec) in Spec::ALL.into_iter().enumerate() {
        let now = w.margins().get(spec);
        let worst = monitor.worst.get(spec);
        let held = monitor.held(spec);
        let unit = if spec == Spec::Singularity {
            "rad"
        } else {
            "m"
        };
        let (level, message) = if !held {
            let v = monitor.violations.iter().find(|v| v.spec == spec);
            (
                DiagnosticStatus::ERROR,
                match v {
                    Some(v) => format!(
                        "VIOLATED at t = {:.3} s ({}, margin {:.3e} {unit})",
                        v.t, v.at, v.margin
                    ),
                    None => "VIOLATED".into(),
                },
            )
        } else if now.value.is_infinite() {
            (DiagnosticStatus::OK, "held: nothing to measure".to_string())
        } else {
            (
                DiagnosticStatus::OK,
                format!(
                    "held: margin {:.4} {unit} now ({}), smallest {:.4} {unit} at t = {:.2} s",
                    now.value, now.at, worst.value, monitor.worst_t[k]
                ),
            )
        };
        status.push(DiagnosticStatus {
            level,
            name: format!("formation: {}", spec.key()),
            message,
            hardware_id: hw.clone(),
            values: vec![
                kv("margin", now.value),
                kv("at", &now.at),
                kv("min_margin", worst.value),
                kv("min_margin_at", &worst.at),
                kv("min_margin_t", monitor.worst_t[k]),
                kv("held", held),
                kv("unit", unit),
            ],
        });
    }
    status.push(DiagnosticStatus {
        level: DiagnosticStatus::OK,
        name: "formation: run".into(),
        message: format!(
            "tick {} of {} (t = {:.2} s), clock {mode}",
            w.tick(),
            s.ticks(),
            w.time()
        ),
        hardware_id: hw,
        values: vec![
            kv("tick", w.tick()),
            kv("ticks", s.ticks()),
            kv("t", w.time()),
            kv("clock", mode),
            kv("agents", s.agents.len()),
        ],
    });
    DiagnosticArray {
        header: header(stamp, "world"),
        status,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
