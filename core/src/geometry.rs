//! Euler-angle kinematics in the paper's convention.
//!
//! `q = [phi, theta, psi]`, `R = Rx(phi) Ry(theta) Rz(psi)`, and the angular velocity in the
//! inertial frame is `omega = J_q(q) qdot` with columns `e1`, `Rx(phi) e2`, `Rx(phi) Ry(theta) e3`.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// Rotation matrix `Rx(phi) Ry(theta) Rz(psi)`.
pub fn rotation(q: &Vector3<f64>) -> Matrix3<f64> {
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), q[0]);
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), q[1]);
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), q[2]);
    (rx * ry * rz).into_inner()
}

/// The Euler angles with their sines and cosines, each computed once: [`rotation`] and
/// [`j_q_inv`] of the same angles share them ([`EulerTrig::rotation`], [`EulerTrig::j_q_inv`]
/// return exactly what those functions return).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerTrig {
    q: Vector3<f64>,
    sin: [f64; 3],
    cos: [f64; 3],
}

impl EulerTrig {
    pub fn new(q: &Vector3<f64>) -> EulerTrig {
        let (s0, c0) = q[0].sin_cos();
        let (s1, c1) = q[1].sin_cos();
        let (s2, c2) = q[2].sin_cos();
        EulerTrig {
            q: *q,
            sin: [s0, s1, s2],
            cos: [c0, c1, c2],
        }
    }

    /// `Rx(phi) Ry(theta) Rz(psi)`, equal to [`rotation`].
    pub fn rotation(&self) -> Matrix3<f64> {
        let rx = self.axis_rotation(0, [1.0, 0.0, 0.0]);
        let ry = self.axis_rotation(1, [0.0, 1.0, 0.0]);
        let rz = self.axis_rotation(2, [0.0, 0.0, 1.0]);
        (rx * ry * rz).into_inner()
    }

    /// `J_q(q)^-1`, equal to [`j_q_inv`].
    pub fn j_q_inv(&self) -> Option<Matrix3<f64>> {
        j_q_inv_of(self.sin[0], self.cos[0], self.sin[1], self.cos[1])
    }

    /// nalgebra's `Rotation3::from_axis_angle` (0.33) about the unit axis `u`, the same
    /// operations on the same numbers, with the sine and cosine already known.
    fn axis_rotation(&self, k: usize, u: [f64; 3]) -> Rotation3<f64> {
        let angle = self.q[k];
        if angle == 0.0 {
            return Rotation3::identity();
        }
        let [ux, uy, uz] = u;
        let (sqx, sqy, sqz) = (ux * ux, uy * uy, uz * uz);
        let (sin, cos) = (self.sin[k], self.cos[k]);
        let one_m_cos = 1.0 - cos;
        Rotation3::from_matrix_unchecked(Matrix3::new(
            sqx + (1.0 - sqx) * cos,
            ux * uy * one_m_cos - uz * sin,
            ux * uz * one_m_cos + uy * sin,
            ux * uy * one_m_cos + uz * sin,
            sqy + (1.0 - sqy) * cos,
            uy * uz * one_m_cos - ux * sin,
            ux * uz * one_m_cos - uy * sin,
            uy * uz * one_m_cos + ux * sin,
            sqz + (1.0 - sqz) * cos,
        ))
    }
}

/// The paper's `J_q(q)`: `omega = J_q qdot`. Singular at `cos(theta) = 0`.
pub fn j_q(q: &Vector3<f64>) -> Matrix3<f64> {
    let (sp, cp) = q[0].sin_cos();
    let (st, ct) = q[1].sin_cos();
    Matrix3::new(1.0, 0.0, st, 0.0, cp, -ct * sp, 0.0, sp, cp * ct)
}

/// Closed-form `J_q(q)^-1` (`qdot = J_q^-1 omega`); `None` at the representation singularity.
pub fn j_q_inv(q: &Vector3<f64>) -> Option<Matrix3<f64>> {
    let (sp, cp) = q[0].sin_cos();
    let (st, ct) = q[1].sin_cos();
    j_q_inv_of(sp, cp, st, ct)
}

fn j_q_inv_of(sp: f64, cp: f64, st: f64, ct: f64) -> Option<Matrix3<f64>> {
    if ct.abs() < 1e-12 {
        return None;
    }
    // Inverse of [[1,0,st],[0,cp,-ct sp],[0,sp,cp ct]], determinant ct.
    Some(Matrix3::new(
        1.0,
        sp * st / ct,
        -cp * st / ct,
        0.0,
        cp,
        sp,
        0.0,
        -sp / ct,
        cp / ct,
    ))
}

/// Quaternion `qx(phi) qy(theta) qz(psi)` for `geometry_msgs/Pose`, as (w, x, y, z).
pub fn quaternion(q: &Vector3<f64>) -> [f64; 4] {
    let qx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), q[0]);
    let qy = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), q[1]);
    let qz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[2]);
    let r: Quaternion<f64> = (qx * qy * qz).into_inner();
    [r.w, r.i, r.j, r.k]
}

/// Skew-symmetric matrix `S(w)` with `S(w) y = w x y`.
pub fn skew(w: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn angles() -> impl Strategy<Value = Vector3<f64>> {
        (-3.0..3.0f64, -1.4..1.4f64, -6.0..6.0f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    /// Fixed seed: the same cases on every run.
    fn config() -> ProptestConfig {
        ProptestConfig {
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0002),
            ..ProptestConfig::default()
        }
    }

    proptest! {
        #![proptest_config(config())]
        /// `R(q(t))` differentiated numerically gives `S(J_q qdot) R`: omega is inertial.
        #[test]
        fn j_q_maps_rates_to_inertial_omega(q in angles(), qd in angles()) {
            let h = 1e-6;
            let rdot = (rotation(&(q + qd * h)) - rotation(&(q - qd * h))) / (2.0 * h);
            let omega = j_q(&q) * qd;
            let expected = skew(&omega) * rotation(&q);
            prop_assert!((rdot - expected).norm() < 1e-6 * (1.0 + qd.norm()));
        }

        #[test]
        fn j_q_inverse_is_inverse(q in angles()) {
            let inv = j_q_inv(&q).unwrap();
            prop_assert!((inv * j_q(&q) - Matrix3::identity()).norm() < 1e-9 / q[1].cos().abs());
        }

        #[test]
        fn quaternion_matches_rotation(q in angles()) {
            let [w, x, y, z] = quaternion(&q);
            let uq = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            prop_assert!((uq.to_rotation_matrix().into_inner() - rotation(&q)).norm() < 1e-12);
        }
    }

    proptest! {
        #![proptest_config(config())]
        /// The shared-trigonometry forms are the plain ones, bit for bit (zero angles too).
        #[test]
        fn euler_trig_is_exact(q in angles(), zero in 0usize..4) {
            let mut q = q;
            if zero < 3 {
                q[zero] = if zero == 1 { -0.0 } else { 0.0 };
            }
            let t = EulerTrig::new(&q);
            prop_assert_eq!(t.rotation(), rotation(&q));
            prop_assert_eq!(t.j_q_inv(), j_q_inv(&q));
            let bits = |m: Matrix3<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(t.rotation()), bits(rotation(&q)));
        }
    }

    #[test]
    fn singular_at_half_pi() {
        assert!(j_q_inv(&Vector3::new(0.3, std::f64::consts::FRAC_PI_2, 0.0)).is_none());
        assert!((j_q(&Vector3::new(0.3, 0.4, 0.5)).determinant() - 0.4f64.cos()).abs() < 1e-15);
    }
}
