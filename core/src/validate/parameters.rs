//! Checks of the numbers themselves: every value finite, sizes, masses, gains and periods
//! positive, actuator bounds above the body's weight, the safety layer's parameters in range,
//! and a physics step and a run length that fit the control period.

use super::format::{list, num};
use super::report::Finding;
use super::validator::Validator;

/// Relative tolerance of "physics_step divides control_period" and "t_final is a multiple of
/// control_period".
const STEP_REL_TOL: f64 = 1e-9;
/// The longest run accepted, in control ticks (11.6 days at 100 Hz).
pub const MAX_TICKS: f64 = 1e8;
/// Above this estimated trajectory size a warning is given.
const TRAJECTORY_WARN_BYTES: f64 = 2e9;

impl Validator<'_> {
    /// Every number of the file is finite. Returns true when they all are.
    pub(super) fn check_finite(&mut self) -> bool {
        let f = self.file;
        let mut bad: Vec<(String, String)> = Vec::new();
        let mut scalar = |field: String, v: f64| {
            if !v.is_finite() {
                bad.push((
                    field,
                    format!("{} is not a finite number; give a finite value", num(v)),
                ));
            }
        };
        scalar("workspace.radius".into(), f.workspace.radius);
        for (z, o) in f.obstacles.iter().enumerate() {
            scalar(format!("obstacles[{z}].radius"), o.radius);
        }
        let d = &f.agent_defaults;
        for (name, v) in [
            ("radius", d.radius),
            ("sensing_radius", d.sensing_radius),
            ("mass", d.mass),
            ("k", d.k),
        ] {
            if let Some(v) = v {
                scalar(format!("agent_defaults.{name}"), v);
            }
        }
        for (k, a) in f.agents.iter().enumerate() {
            for (name, v) in [
                ("radius", a.radius),
                ("sensing_radius", a.sensing_radius),
                ("mass", a.mass),
                ("k", a.k),
            ] {
                if let Some(v) = v {
                    scalar(format!("agents[{k}].{name}"), v);
                }
            }
        }
        scalar("controller.kappa".into(), f.controller.kappa);
        let sim = &f.simulation;
        for (name, v) in [
            ("t_final", sim.t_final),
            ("control_period", sim.control_period),
            ("physics_step", sim.physics_step),
            ("tolerance", sim.tolerance),
            ("gravity", sim.gravity),
        ] {
            scalar(format!("simulation.{name}"), v);
        }
        // Vectors: name the component.
        let mut vector = |field: String, v: &[f64], names: &[&str]| {
            for (c, &x) in v.iter().enumerate() {
                if !x.is_finite() {
                    bad.push((
                        field.clone(),
                        format!(
                            "{} component is {}, not a finite number (value {}); give finite values",
                            names[c],
                            num(x),
                            list(v)
                        ),
                    ));
                }
            }
        };
        let xyz = ["x", "y", "z"];
        let angles = ["phi", "theta", "psi"];
        let moments = ["Ixx", "Iyy", "Izz"];
        for (z, o) in f.obstacles.iter().enumerate() {
            vector(format!("obstacles[{z}].center"), &o.center, &xyz);
        }
        if let Some(i) = &d.inertia {
            vector("agent_defaults.inertia".into(), i, &moments);
        }
        for (k, a) in f.agents.iter().enumerate() {
            vector(format!("agents[{k}].position"), &a.position, &xyz);
            let q = a.orientation.map(|x| x.0);
            vector(format!("agents[{k}].orientation"), &q, &angles);
            if let Some(i) = &a.inertia {
                vector(format!("agents[{k}].inertia"), i, &moments);
            }
        }
        for (k, e) in f.edges.iter().enumerate() {
            let base = format!("edges[{k}] ({}-{})", e.i, e.j);
            vector(format!("{base}.p_des"), &e.p_des, &xyz);
            let q = e.q_des.map(|x| x.0);
            vector(format!("{base}.q_des"), &q, &angles);
        }
        let ok = bad.is_empty();
        for (field, message) in bad {
            self.error(field, message);
        }
        ok
    }

    /// Actuator bounds (`max_force` must exceed the body's weight, or it cannot hover;
    /// `max_torque` > 0) and the safety layer's parameters (`controller.safety`).
    pub(super) fn check_actuators_and_safety(&mut self) {
        let (f, s) = (self.file, self.s);
        let mut out: Vec<Finding> = Vec::new();
        let finite_positive = |out: &mut Vec<Finding>, field: String, v: f64, what: &str| {
            if !v.is_finite() || v <= 0.0 {
                out.push(Finding::error(
                    field,
                    format!("{what} = {} must be a positive finite number", num(v)),
                ));
                false
            } else {
                true
            }
        };
        let d = &f.agent_defaults;
        if let Some(v) = d.max_force {
            finite_positive(
                &mut out,
                "agent_defaults.max_force".into(),
                v,
                "max_force [N]",
            );
        }
        if let Some(v) = d.max_torque {
            finite_positive(
                &mut out,
                "agent_defaults.max_torque".into(),
                v,
                "max_torque [N m]",
            );
        }
        for (k, a) in f.agents.iter().enumerate() {
            if let Some(v) = a.max_force {
                finite_positive(
                    &mut out,
                    format!("agents[{k}].max_force"),
                    v,
                    "max_force [N]",
                );
            }
            if let Some(v) = a.max_torque {
                finite_positive(
                    &mut out,
                    format!("agents[{k}].max_torque"),
                    v,
                    "max_torque [N m]",
                );
            }
        }
        // The resolved bound against the body's weight: name the field that set it.
        for (k, a) in s.agents.iter().enumerate() {
            let Some(fmax) = a.max_force.filter(|v| v.is_finite() && *v > 0.0) else {
                continue;
            };
            let weight = a.mass * s.gravity;
            if a.mass.is_finite() && fmax <= weight {
                let own = self
                    .file_index
                    .as_ref()
                    .and_then(|m| f.agents.get(m[k]))
                    .is_some_and(|af| af.max_force.is_some());
                let field = if own {
                    format!("{}.max_force", self.agent_field(k))
                } else {
                    "agent_defaults.max_force".to_string()
                };
                out.push(Finding::error(
                    field,
                    format!(
                        "max_force = {} N of agent {} does not exceed its weight m g = {} N: the \
                         body could not hover, let alone brake; give more than {} N",
                        num(fmax),
                        a.id,
                        num(weight),
                        num(weight)
                    ),
                ));
            }
        }
        let safety = &f.controller.safety;
        if !(safety.decay.is_finite() && safety.decay > 0.0 && safety.decay < 1.0) {
            out.push(Finding::error(
                "controller.safety.decay",
                format!(
                    "decay = {} must lie in (0, 1): the share of a safety margin one control \
                     period may use up (0.5 by default)",
                    num(safety.decay)
                ),
            ));
        }
        finite_positive(
            &mut out,
            "controller.safety.braking".into(),
            safety.braking,
            "braking [m/s^2]",
        );
        finite_positive(
            &mut out,
            "controller.safety.angular_braking".into(),
            safety.angular_braking,
            "angular_braking [rad/s^2]",
        );
        if !(safety.delay.is_finite() && safety.delay >= 0.0) {
            out.push(Finding::error(
                "controller.safety.delay",
                format!(
                    "delay = {} s must be a finite number >= 0 (0 in lockstep)",
                    num(safety.delay)
                ),
            ));
        }
        self.findings.extend(out);
    }

    /// Radii, masses, inertias, gains, kappa, periods, t_final and tolerance are > 0;
    /// gravity is >= 0. Non-finite values were reported by `check_finite`.
    pub(super) fn check_positive(&mut self) {
        let f = self.file;
        let mut out: Vec<Finding> = Vec::new();
        let mut positive = |field: String, v: f64, what: &str, unit: &str| {
            if v.is_finite() && v <= 0.0 {
                out.push(Finding::error(
                    field,
                    format!("{what} = {} {unit} must be > 0", num(v)),
                ));
            }
        };
        positive(
            "workspace.radius".into(),
            f.workspace.radius,
            "workspace radius r_w",
            "m",
        );
        for (z, o) in f.obstacles.iter().enumerate() {
            positive(
                format!("obstacles[{z}].radius"),
                o.radius,
                "obstacle radius r_o",
                "m",
            );
        }
        let mut agent_values = |prefix: &str,
                                radius: Option<f64>,
                                sensing: Option<f64>,
                                mass: Option<f64>,
                                inertia: Option<[f64; 3]>,
                                k: Option<f64>| {
            if let Some(v) = radius {
                positive(format!("{prefix}.radius"), v, "body radius r_i", "m");
            }
            if let Some(v) = sensing {
                positive(
                    format!("{prefix}.sensing_radius"),
                    v,
                    "sensing radius d_i",
                    "m",
                );
            }
            if let Some(v) = mass {
                positive(format!("{prefix}.mass"), v, "mass", "kg");
            }
            if let Some(v) = k {
                positive(format!("{prefix}.k"), v, "velocity gain k_i", "(N s/m)");
            }
            if let Some(i) = inertia {
                for (c, name) in ["Ixx", "Iyy", "Izz"].iter().enumerate() {
                    positive(
                        format!("{prefix}.inertia"),
                        i[c],
                        &format!("principal moment {name}"),
                        "kg m^2",
                    );
                }
            }
        };
        let d = &f.agent_defaults;
        agent_values(
            "agent_defaults",
            d.radius,
            d.sensing_radius,
            d.mass,
            d.inertia,
            d.k,
        );
        for (k, a) in f.agents.iter().enumerate() {
            agent_values(
                &format!("agents[{k}]"),
                a.radius,
                a.sensing_radius,
                a.mass,
                a.inertia,
                a.k,
            );
        }
        positive(
            "controller.kappa".into(),
            f.controller.kappa,
            "kappa",
            "(dimensionless)",
        );
        let sim = &f.simulation;
        positive("simulation.t_final".into(), sim.t_final, "t_final", "s");
        positive(
            "simulation.control_period".into(),
            sim.control_period,
            "control_period",
            "s",
        );
        positive(
            "simulation.physics_step".into(),
            sim.physics_step,
            "physics_step",
            "s",
        );
        positive(
            "simulation.tolerance".into(),
            sim.tolerance,
            "tolerance",
            "(m and rad)",
        );
        if sim.gravity.is_finite() && sim.gravity < 0.0 {
            out.push(Finding::error(
                "simulation.gravity",
                format!(
                    "gravity = {} m/s^2 must be >= 0 (it acts along -z; 9.81 on Earth)",
                    num(sim.gravity)
                ),
            ));
        }
        // A rigid body's principal moments obey the triangle inequality.
        let mut triangle = |field: String, i: [f64; 3]| {
            if i.iter().all(|x| x.is_finite() && *x > 0.0) {
                for (a, b, c) in [(0, 1, 2), (1, 2, 0), (2, 0, 1)] {
                    if i[a] + i[b] < i[c] {
                        let n = ["Ixx", "Iyy", "Izz"];
                        out.push(Finding::warning(
                            field.clone(),
                            format!(
                                "inertia {} is not a rigid body: {} + {} = {} < {} = {}; \
                                 principal moments satisfy the triangle inequality",
                                list(&i),
                                n[a],
                                n[b],
                                num(i[a] + i[b]),
                                n[c],
                                num(i[c])
                            ),
                        ));
                    }
                }
            }
        };
        if let Some(i) = d.inertia {
            triangle("agent_defaults.inertia".into(), i);
        }
        for (k, a) in f.agents.iter().enumerate() {
            if let Some(i) = a.inertia {
                triangle(format!("agents[{k}].inertia"), i);
            }
        }
        self.findings.extend(out);
    }

    /// physics_step divides control_period and is <= it; t_final is a multiple of it.
    pub(super) fn check_timing(&mut self) {
        let (cp, ps, tf) = (self.s.control_period, self.s.physics_step, self.s.t_final);
        let usable = |v: f64| v.is_finite() && v > 0.0;
        if !(usable(cp) && usable(ps)) {
            return;
        }
        let ratio = cp / ps;
        if ratio < 1.0 - STEP_REL_TOL {
            self.error(
                "simulation.physics_step",
                format!(
                    "physics_step = {} s must be <= control_period = {} s \
                     (the integrator takes whole steps inside one control period)",
                    num(ps),
                    num(cp)
                ),
            );
        } else if ratio > u32::MAX as f64 {
            self.error(
                "simulation.physics_step",
                format!(
                    "physics_step = {} s gives {} substeps per control_period = {} s; \
                     at most {} are possible",
                    num(ps),
                    num(ratio),
                    num(cp),
                    u32::MAX
                ),
            );
        } else if (ratio - ratio.round()).abs() > STEP_REL_TOL * ratio {
            let (lo, hi) = (ratio.floor().max(1.0), ratio.ceil());
            self.error(
                "simulation.physics_step",
                format!(
                    "physics_step = {} s must divide control_period = {} s \
                     (their ratio {} is not an integer); e.g. {} s ({} substeps) or {} s ({} substeps)",
                    num(ps),
                    num(cp),
                    num(ratio),
                    num(cp / hi),
                    hi,
                    num(cp / lo),
                    lo
                ),
            );
        }
        if usable(tf) {
            let ticks = tf / cp;
            if (ticks - ticks.round()).abs() > STEP_REL_TOL * ticks.max(1.0) {
                let n = ticks.round().max(1.0);
                self.warning(
                    "simulation.t_final",
                    format!(
                        "t_final = {} s is not a multiple of control_period = {} s \
                         (ratio {}); the run covers {} ticks = {} s",
                        num(tf),
                        num(cp),
                        num(ticks),
                        n,
                        num(n * cp)
                    ),
                );
            }
            if ticks > MAX_TICKS {
                self.error(
                    "simulation.t_final",
                    format!(
                        "t_final = {} s at control_period = {} s is {} ticks; at most {} \
                         are allowed (split the run, or lengthen the control period)",
                        num(tf),
                        num(cp),
                        num(ticks.round()),
                        num(MAX_TICKS)
                    ),
                );
            } else {
                // trajectory.csv keeps 20 numbers per agent and tick
                let bytes = ticks * (20.0 * self.s.agents.len() as f64 + 6.0) * 8.0;
                if bytes > TRAJECTORY_WARN_BYTES {
                    self.warning(
                        "simulation.t_final",
                        format!(
                            "{} ticks of {} agents: the trajectory alone needs about {:.1} GB \
                             of memory",
                            num(ticks.round()),
                            self.s.agents.len(),
                            bytes / 1e9
                        ),
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::validate::testing::*;
    use crate::validate::Severity;

    #[test]
    fn timing_and_signs() {
        let text = format!(
            "{BASE}simulation: {{t_final: 30.005, control_period: 0.01, physics_step: 0.02, gravity: -1}}\n\
             controller: {{kappa: 0}}\n"
        );
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "simulation.physics_step",
                "must be <= control_period"
            ),
            "{r}"
        );
        assert!(
            has(
                &r,
                Severity::Warning,
                "simulation.t_final",
                "not a multiple"
            ),
            "{r}"
        );
        assert!(
            has(&r, Severity::Error, "simulation.gravity", "must be >= 0"),
            "{r}"
        );
        assert!(
            has(
                &r,
                Severity::Error,
                "controller.kappa",
                "kappa = 0 (dimensionless) must be > 0"
            ),
            "{r}"
        );
    }
}
