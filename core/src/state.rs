//! The state of one rigid body.

use nalgebra::{Vector3, Vector6};

/// State of agent i: `x = [p; q]` (position, Euler angles phi, theta, psi, unwrapped) and
/// `v = [pdot; omega]` (linear velocity, angular velocity in the inertial frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentState {
    pub x: Vector6<f64>,
    pub v: Vector6<f64>,
}

impl AgentState {
    /// At rest at `p` with Euler angles `q` (Problem 1: v_i(0) = 0).
    pub fn at_rest(p: Vector3<f64>, q: Vector3<f64>) -> Self {
        AgentState {
            x: Vector6::new(p[0], p[1], p[2], q[0], q[1], q[2]),
            v: Vector6::zeros(),
        }
    }

    pub fn position(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    pub fn angles(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    pub fn linear_velocity(&self) -> Vector3<f64> {
        self.v.fixed_rows::<3>(0).into_owned()
    }

    pub fn angular_velocity(&self) -> Vector3<f64> {
        self.v.fixed_rows::<3>(3).into_owned()
    }

    /// All twelve numbers are finite.
    pub fn is_finite(&self) -> bool {
        self.x.iter().chain(self.v.iter()).all(|v| v.is_finite())
    }
}
