//! The world's tool topics, built from a [`World`] the way `world_node` publishes them
//! (`world_node/src/viz.rs`, whose message builders these are), for the in-process run:
//!
//! * `/tf` (`tf2_msgs/TFMessage`): `world -> agent_<id>` per agent, every control tick;
//! * `/world/markers` (`visualization_msgs/MarkerArray`): the workspace, the obstacles, each
//!   body, its sensing range and name, the formation edges coloured by their error, at 10 Hz of
//!   simulation time;
//! * `/diagnostics` (`diagnostic_msgs/DiagnosticArray`): the six specifications with their live
//!   margins and the run's progress, at 10 Hz of simulation time.
//!
//! Each at t = 0 and at the final state too: `world_node`'s default rates.

use crate::Recorder;
use anyhow::Result;
use formation_core::geometry;
use formation_core::monitor::Spec;
use formation_core::{Scenario, World};
use formation_msgs::builtin_interfaces::Time;
use formation_msgs::diagnostic_msgs::{DiagnosticArray, DiagnosticStatus, KeyValue};
use formation_msgs::geometry_msgs::{
    Point, Pose, Quaternion, Transform, TransformStamped, Vector3,
};
use formation_msgs::std_msgs::{ColorRGBA, WORLD};
use formation_msgs::tf2_msgs::TFMessage;
use formation_msgs::visualization_msgs::{Marker, MarkerArray};
use ros_shell::{header, names, TickClock};

/// The tool topics of the in-process run, at `world_node`'s default rates.
pub struct Tools {
    frames: Vec<String>,
    /// `[tf, markers, diagnostics]`: every this many ticks.
    every: [u64; 3],
    first_markers: bool,
}

/// The topics [`Tools`] writes.
pub const TOPICS: [&str; 3] = [names::TF, names::MARKERS, names::DIAGNOSTICS];

/// `world_node`'s default rate of `/world/markers` [Hz of simulation time] (`/tf`: every tick).
pub const MARKERS_HZ: f64 = 10.0;
/// `world_node`'s default rate of `/diagnostics` [Hz of simulation time].
pub const DIAGNOSTICS_HZ: f64 = 10.0;

/// A rate [Hz of simulation time] as "every this many ticks" (`None`: off, a rate <= 0; at
/// most every tick).
pub fn decimation(rate_hz: f64, control_rate: f64) -> Option<u64> {
    if rate_hz <= 0.0 {
        None
    } else {
        Some(((control_rate / rate_hz).round() as u64).max(1))
    }
}

impl Tools {
    /// The default rates of `world_node`: `/tf` every tick, markers and diagnostics at 10 Hz.
    pub fn new(s: &Scenario) -> Tools {
        let control_rate = 1.0 / s.control_period;
        let every = |hz: f64| decimation(hz, control_rate).unwrap_or(1);
        Tools {
            frames: s.agents.iter().map(|a| names::agent_node(a.id)).collect(),
            every: [1, every(MARKERS_HZ), every(DIAGNOSTICS_HZ)],
            first_markers: true,
        }
    }

    /// Writes what is due at the world's current tick (everything at the final state).
    pub fn record(
        &mut self,
        rec: &Recorder,
        w: &World,
        clock: &TickClock,
        mode: &str,
    ) -> Result<()> {
        let k = w.tick();
        let due = |n: u64| k.is_multiple_of(n) || w.done();
        let stamp = clock.stamp(k);
        if due(self.every[0]) {
            rec.write(names::TF, &tf_message(w, &self.frames, stamp), stamp)?;
        }
        if due(self.every[1]) {
            let m = marker_array(w, stamp, self.first_markers);
            self.first_markers = false;
            rec.write(names::MARKERS, &m, stamp)?;
        }
        if due(self.every[2]) {
            rec.write(names::DIAGNOSTICS, &diagnostic_array(w, stamp, mode), stamp)?;
        }
        Ok(())
    }
}

/// `/tf`: `world -> frames[i]` at every body's position and attitude.
pub fn tf_message(w: &World, frames: &[String], stamp: Time) -> TFMessage {
    TFMessage {
        transforms: w
            .states()
            .iter()
            .zip(frames)
            .map(|(st, frame)| TransformStamped {
                header: header(stamp, WORLD),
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

/// `/world/markers`; `first`: a `DELETEALL` marker first (clears what an earlier run left).
pub fn marker_array(w: &World, stamp: Time, first: bool) -> MarkerArray {
    let s = w.scenario();
    let mut markers = Vec::new();
    let base = |ns: &str, id: i32, ty: i32| Marker {
        header: header(stamp, WORLD),
        ns: ns.to_string(),
        id,
        r#type: ty,
        action: Marker::ADD,
        ..Default::default()
    };
    if first {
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
        header: header(stamp, WORLD),
        status,
    }
}
