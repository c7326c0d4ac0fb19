//! Rigid-body dynamics of one agent (the world side; the controller knows only gravity):
//! `m pddot = f - m g e3`, `I_w omegadot + omega x (I_w omega) = tau`, `I_w = R I_body R^T`,
//! `qdot = J_q(q)^-1 omega`. Integrated with classical RK4 at a fixed step, `u` held constant.

use crate::geometry::{rotation, EulerTrig};
use crate::scenario::AgentParams;
use crate::state::AgentState;
use nalgebra::{Matrix3, Vector3, Vector6};

/// Inertia in the inertial frame, `R I_body R^T`.
pub fn world_inertia(params: &AgentParams, q: &Vector3<f64>) -> Matrix3<f64> {
    let r = rotation(q);
    r * Matrix3::from_diagonal(&params.inertia) * r.transpose()
}

/// Time derivative `(xdot, vdot)` of the state under the wrench `u = [f; tau]`.
/// At the representation singularity the Euler rates are undefined: they are set to NaN so
/// that the monitor reports it instead of the integrator hiding it.
pub fn derivative(
    params: &AgentParams,
    gravity: f64,
    s: &AgentState,
    u: &Vector6<f64>,
) -> (Vector6<f64>, Vector6<f64>) {
    Body::new(params, gravity).derivative(s, u)
}

/// What [`derivative`] needs of one body, with the inverse inertia computed once per RK4 step.
struct Body<'a> {
    params: &'a AgentParams,
    gravity: f64,
    inertia_inv: Vector3<f64>,
}

impl<'a> Body<'a> {
    fn new(params: &'a AgentParams, gravity: f64) -> Self {
        Body {
            params,
            gravity,
            inertia_inv: params.inertia.map(|v| 1.0 / v),
        }
    }

    fn derivative(&self, s: &AgentState, u: &Vector6<f64>) -> (Vector6<f64>, Vector6<f64>) {
        let params = self.params;
        let q = s.angles();
        let trig = EulerTrig::new(&q);
        let omega = s.angular_velocity();
        let qdot = trig
            .j_q_inv()
            .map_or(Vector3::repeat(f64::NAN), |inv| inv * omega);
        let pdot = s.linear_velocity();
        let force = Vector3::new(u[0], u[1], u[2]);
        let torque = Vector3::new(u[3], u[4], u[5]);
        let accel = force / params.mass - Vector3::new(0.0, 0.0, self.gravity);
        let r = trig.rotation();
        let i_w = r * Matrix3::from_diagonal(&params.inertia) * r.transpose();
        let i_w_inv = r * Matrix3::from_diagonal(&self.inertia_inv) * r.transpose();
        let alpha = i_w_inv * (torque - omega.cross(&(i_w * omega)));
        (
            Vector6::new(pdot[0], pdot[1], pdot[2], qdot[0], qdot[1], qdot[2]),
            Vector6::new(accel[0], accel[1], accel[2], alpha[0], alpha[1], alpha[2]),
        )
    }
}

/// One classical Runge-Kutta 4 step of length `h` with `u` held.
pub fn rk4_step(
    params: &AgentParams,
    gravity: f64,
    s: &AgentState,
    u: &Vector6<f64>,
    h: f64,
) -> AgentState {
    let body = Body::new(params, gravity);
    let f = |st: &AgentState| body.derivative(st, u);
    let add = |st: &AgentState, (dx, dv): &(Vector6<f64>, Vector6<f64>), a: f64| AgentState {
        x: st.x + dx * a,
        v: st.v + dv * a,
    };
    let k1 = f(s);
    let k2 = f(&add(s, &k1, h / 2.0));
    let k3 = f(&add(s, &k2, h / 2.0));
    let k4 = f(&add(s, &k3, h));
    AgentState {
        x: s.x + (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0) * (h / 6.0),
        v: s.v + (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1) * (h / 6.0),
    }
}

/// Kinetic energy `1/2 m |pdot|^2 + 1/2 omega^T I_w omega`.
pub fn kinetic_energy(params: &AgentParams, s: &AgentState) -> f64 {
    let w = s.angular_velocity();
    0.5 * params.mass * s.linear_velocity().norm_squared()
        + 0.5 * w.dot(&(world_inertia(params, &s.angles()) * w))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::skew;

    fn body() -> AgentParams {
        AgentParams {
            id: 1,
            radius: 0.25,
            sensing_radius: 5.0,
            mass: 20.0,
            inertia: Vector3::new(2.0, 2.5, 3.0),
            k: 60.0,
            p0: Vector3::zeros(),
            q0: Vector3::zeros(),
            max_force: None,
            max_torque: None,
        }
    }

    fn spinning() -> AgentState {
        AgentState {
            x: Vector6::new(0.0, 0.0, 0.0, 0.2, -0.3, 0.1),
            v: Vector6::new(0.5, -0.2, 0.1, 0.8, 0.3, -0.6),
        }
    }

    fn run(s0: AgentState, u: Vector6<f64>, h: f64, t: f64, gravity: f64) -> AgentState {
        let p = body();
        let mut s = s0;
        for _ in 0..(t / h).round() as usize {
            s = rk4_step(&p, gravity, &s, &u, h);
        }
        s
    }

    /// Torque-free body: kinetic energy and inertial angular momentum are conserved
    /// (the spin stays away from theta = pi/2 over this horizon).
    #[test]
    fn free_body_conserves_energy_and_momentum() {
        let p = body();
        let s0 = spinning();
        let s1 = run(s0, Vector6::zeros(), 1e-3, 1.0, 0.0);
        let e0 = kinetic_energy(&p, &s0);
        let e1 = kinetic_energy(&p, &s1);
        assert!((e1 - e0).abs() < 1e-9 * e0, "energy {e0} -> {e1}");
        let l = |s: &AgentState| world_inertia(&p, &s.angles()) * s.angular_velocity();
        assert!((l(&s1) - l(&s0)).norm() < 1e-9, "{} vs {}", l(&s0), l(&s1));
        // linear momentum too
        assert!((s1.linear_velocity() - s0.linear_velocity()).norm() < 1e-12);
    }

    /// Gravity alone: free fall, p(t) = p0 + v0 t - g t^2/2 (RK4 is exact for this).
    #[test]
    fn gravity_free_fall_and_hover() {
        let s0 = AgentState::at_rest(Vector3::new(1.0, 2.0, 3.0), Vector3::zeros());
        let s1 = run(s0, Vector6::zeros(), 1e-2, 1.0, 9.81);
        assert!((s1.x[2] - (3.0 - 9.81 / 2.0)).abs() < 1e-9);
        let hover = Vector6::new(0.0, 0.0, 20.0 * 9.81, 0.0, 0.0, 0.0);
        let s2 = run(s0, hover, 1e-2, 1.0, 9.81);
        assert!((s2.x - s0.x).norm() < 1e-12);
    }

    /// Fourth order: halving the step cuts the error against a fine reference ~16 times,
    /// and the control-period step agrees with the fine reference.
    #[test]
    fn agrees_with_fine_reference_at_fourth_order() {
        let u = Vector6::new(3.0, -2.0, 200.0, 0.5, -0.4, 0.3);
        let s0 = spinning();
        let reference = run(s0, u, 1e-5, 0.5, 9.81);
        let err = |h: f64| {
            let s = run(s0, u, h, 0.5, 9.81);
            (s.x - reference.x).norm() + (s.v - reference.v).norm()
        };
        let (e1, e2) = (err(0.02), err(0.01));
        let order = (e1 / e2).log2();
        assert!(
            order > 3.5 && order < 4.6,
            "observed order {order} ({e1} -> {e2})"
        );
        assert!(err(1e-3) < 1e-10, "{}", err(1e-3));
    }

    /// y^T (Mdot - 2C) y = 0 with M = blockdiag(m I, I_w(q)) and C = blockdiag(0, S(omega) I_w),
    /// the Coriolis matrix of the modelled dynamics (omega x I_w omega = S(omega) I_w omega).
    #[test]
    fn mdot_minus_two_c_is_skew_symmetric() {
        let p = body();
        let s = spinning();
        let h = 1e-6;
        let (xdot, _) = derivative(&p, 0.0, &s, &Vector6::zeros());
        let q = s.angles();
        let qdot: Vector3<f64> = xdot.fixed_rows::<3>(3).into_owned();
        let i_dot =
            (world_inertia(&p, &(q + qdot * h)) - world_inertia(&p, &(q - qdot * h))) / (2.0 * h);
        let c = skew(&s.angular_velocity()) * world_inertia(&p, &q);
        let n = i_dot - 2.0 * c;
        // the translational block of Mdot - 2C is zero
        assert!((n + n.transpose()).norm() < 1e-7, "{}", n + n.transpose());
        for y in [
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.3, -0.7, 0.2),
            Vector3::new(-1.0, 2.0, 0.5),
        ] {
            assert!(y.dot(&(n * y)).abs() < 1e-7);
        }
        // and C is the Coriolis term of the dynamics
        let w = s.angular_velocity();
        assert!((c * w - w.cross(&(world_inertia(&p, &q) * w))).norm() < 1e-12);
    }
}
