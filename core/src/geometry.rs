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

    proptest! {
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

    #[test]
    fn singular_at_half_pi() {
        assert!(j_q_inv(&Vector3::new(0.3, std::f64::consts::FRAC_PI_2, 0.0)).is_none());
        assert!((j_q(&Vector3::new(0.3, 0.4, 0.5)).determinant() - 0.4f64.cos()).abs() < 1e-15);
    }
}
