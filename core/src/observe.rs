//! A body's state from what a plant, a simulator or a motion-capture system publishes: a pose
//! (position and unit quaternion) with or without a twist, at a stamp.
//!
//! The conventions are ROS's (REP 103, REP 105): the pose is of the body frame in a fixed
//! world frame (ENU, z up, which is the paper's inertial frame: gravity along -z); a twist
//! that comes with it (`nav_msgs/Odometry`) is in the body (child) frame. The controller's state
//! ([`AgentState`]) holds the Euler angles `q = [phi, theta, psi]` of `R = Rx Ry Rz`
//! ([`crate::geometry`]), unwrapped: `phi` and `psi` are continued across +-pi so that they never
//! jump, and the linear and angular velocities in the world frame.
//!
//! Without a twist (`geometry_msgs/PoseStamped`), [`Differentiator`] estimates the velocities by
//! finite differences of consecutive poses, smoothed by a first-order low-pass filter. Its lag
//! is too much for a body's own damping (measured: the paper scenario left the workspace), so
//! for its own body an agent uses a [`Predictor`]: the rigid-body model it knows (its mass,
//! inertia and the wrench it commanded), corrected by the measured pose.
//!
//! [`Observer`] checks every sample first: a stamp that does not advance, a non-finite number or
//! a quaternion far from unit length is refused and counted, never turned into a state.

use crate::dynamics::rk4_step;
use crate::geometry;
use crate::scenario::AgentParams;
use crate::state::AgentState;
use nalgebra::{Matrix3, UnitQuaternion, Vector3, Vector6};
use std::f64::consts::TAU;

/// One sample of a body as a plant publishes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time of the sample [s] (the message's header stamp).
    pub t: f64,
    /// Position of the body in the world frame [m].
    pub position: Vector3<f64>,
    /// Orientation of the body in the world frame, `(w, x, y, z)`.
    pub orientation: [f64; 4],
    /// Linear and angular velocity in the body frame (`nav_msgs/Odometry`'s twist), if given.
    pub twist: Option<Vector6<f64>>,
}

/// Why a sample was not turned into a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// Its stamp equals the last accepted one: the plant sent that instant again (world_node
    /// and the MuJoCo plant repeat tick 0 until every agent answered it). Not an error.
    Repeat,
    /// Its stamp is earlier than the last accepted one (out of order, or a clock that went
    /// backwards).
    Stale,
    /// A NaN or infinite number.
    NotFinite,
    /// A quaternion whose norm is not within [`QUATERNION_NORM_TOLERANCE`] of 1.
    NotUnit,
}

/// Samples refused, by why (a repeat is not a refusal and is not counted).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Refusals {
    pub stale: u64,
    pub not_finite: u64,
    pub not_unit: u64,
}

impl Refusals {
    /// Counts `why` (a [`Refusal::Repeat`] is not counted).
    pub fn count(&mut self, why: Refusal) {
        match why {
            Refusal::Repeat => {}
            Refusal::Stale => self.stale += 1,
            Refusal::NotFinite => self.not_finite += 1,
            Refusal::NotUnit => self.not_unit += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.stale + self.not_finite + self.not_unit
    }
}

/// How far from 1 a quaternion's norm may be (it is normalised after the check).
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Euler angles `[phi, theta, psi]` of `R = Rx(phi) Ry(theta) Rz(psi)`, with
/// `phi, psi` in (-pi, pi] and `theta` in [-pi/2, pi/2]: the inverse of
/// [`geometry::rotation`] away from `theta = +-pi/2`.
pub fn euler_from_rotation(r: &Matrix3<f64>) -> Vector3<f64> {
    // R = [[ct cp', -ct sp', st], [.., .., -sf ct], [.., .., cf ct]] with f = phi, p' = psi.
    let theta = r[(0, 2)].atan2((r[(1, 2)].powi(2) + r[(2, 2)].powi(2)).sqrt());
    let phi = (-r[(1, 2)]).atan2(r[(2, 2)]);
    let psi = (-r[(0, 1)]).atan2(r[(0, 0)]);
    Vector3::new(phi, theta, psi)
}

/// The rotation vector (axis times angle, angle in [0, pi]) of the rotation matrix `m`, robust
/// to rounding: a body at rest gives `r r0^T` with a trace a hair above 3, where nalgebra's
/// `Rotation3::scaled_axis` (`acos((trace - 1) / 2)`) is NaN. That NaN, in a neighbour's
/// velocity, once put an agent on the fail-safe wrench for the rest of a run (measured:
/// the pose source, paper scenario, from t = 11.5 s).
pub fn rotation_vector(m: &Matrix3<f64>) -> Vector3<f64> {
    // sin(angle) * axis from the skew part, cos(angle) from the trace; atan2 takes both.
    let s = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5;
    let c = ((m.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
    let sin = s.norm();
    if sin < 1e-12 {
        if c > 0.0 {
            return s; // within rounding of no rotation: sin(angle) * axis is the vector
        }
        // a half turn: the axis from the symmetric part (not reached within one period)
        let b = (m + Matrix3::identity()) * 0.5;
        let k = (0..3)
            .max_by(|&i, &j| b[(i, i)].total_cmp(&b[(j, j)]))
            .unwrap_or(0);
        let axis = b.column(k).normalize();
        return axis * std::f64::consts::PI;
    }
    s / sin * sin.atan2(c)
}

/// The rotation of a unit quaternion `(w, x, y, z)`.
fn rotation_of(q: &[f64; 4]) -> Matrix3<f64> {
    let u = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    u.to_rotation_matrix().into_inner()
}

/// `angle + 2 pi k` closest to `reference`.
fn continue_angle(angle: f64, reference: f64) -> f64 {
    angle + TAU * ((reference - angle) / TAU).round()
}

/// The Euler angles of `r`, continued from `previous` (the last unwrapped angles of the same
/// body): `phi` and `psi` move by less than pi between samples and never jump by 2 pi.
pub fn unwrapped_euler(r: &Matrix3<f64>, previous: Option<&Vector3<f64>>) -> Vector3<f64> {
    let q = euler_from_rotation(r);
    match previous {
        None => q,
        Some(p) => Vector3::new(continue_angle(q[0], p[0]), q[1], continue_angle(q[2], p[2])),
    }
}

/// The world-frame velocities `[pdot; omega]` of a body-frame twist at rotation `r` (REP 105:
/// Odometry's twist is in the child frame).
pub fn world_velocity(r: &Matrix3<f64>, twist: &Vector6<f64>) -> Vector6<f64> {
    let v = r * twist.fixed_rows::<3>(0);
    let w = r * twist.fixed_rows::<3>(3);
    Vector6::new(v[0], v[1], v[2], w[0], w[1], w[2])
}

/// Velocities from consecutive poses: finite differences smoothed by a first-order low-pass
/// filter of time constant `tau` (`x += a (d - x)`, `a = dt / (tau + dt)`), for the linear
/// velocity and for the angular velocity (the world-frame rotation vector of
/// `R_k R_{k-1}^T` over `dt`). The first pose gives zero velocities (Problem 1 starts at rest).
#[derive(Debug, Clone, PartialEq)]
pub struct Differentiator {
    tau: f64,
    last: Option<(f64, Vector3<f64>, Matrix3<f64>)>,
    v: Vector6<f64>,
}

impl Differentiator {
    /// A filter of time constant `tau` [s] (0: raw finite differences).
    pub fn new(tau: f64) -> Differentiator {
        Differentiator {
            tau: tau.max(0.0),
            last: None,
            v: Vector6::zeros(),
        }
    }

    /// The estimate after the pose `(p, r)` at time `t` (later than the last one).
    pub fn update(&mut self, t: f64, p: &Vector3<f64>, r: &Matrix3<f64>) -> Vector6<f64> {
        if let Some((t0, p0, r0)) = self.last {
            let dt = t - t0;
            if dt > 0.0 {
                let lin = (p - p0) / dt;
                let ang = rotation_vector(&(r * r0.transpose())) / dt;
                let d = Vector6::new(lin[0], lin[1], lin[2], ang[0], ang[1], ang[2]);
                if d.iter().all(|x| x.is_finite()) {
                    let a = dt / (self.tau + dt);
                    self.v += a * (d - self.v);
                }
            }
        }
        self.last = Some((t, *p, *r));
        self.v
    }
}

/// A body's velocity from its own model, for a pose without a twist: between two samples the
/// state is predicted with the plant's rigid-body model ([`crate::dynamics`], RK4 at `step`)
/// under the wrench the agent commanded (held, as the plant holds it), and the prediction is
/// corrected by the measured pose, `v = v_pred + gain (x_meas - x_pred) / dt` (angles through
/// `J_q`). With the model exact and the wrench applied as sent the prediction error is zero and
/// the velocity is exact; what the model misses (a wrench applied late, a disturbance, another
/// integrator) the correction takes up at rate `gain` per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Predictor {
    params: AgentParams,
    gravity: f64,
    step: f64,
    gain: f64,
    /// The last estimate and its time; the body starts at rest (Problem 1).
    est: Option<(f64, AgentState)>,
    /// The wrench held since the last sample.
    u: Vector6<f64>,
}

impl Predictor {
    /// The model of a body `params` under `gravity`, integrated at `step` [s], with correction
    /// `gain` in (0, 1].
    pub fn new(params: &AgentParams, gravity: f64, step: f64, gain: f64) -> Predictor {
        Predictor {
            params: params.clone(),
            gravity,
            step: step.max(1e-6),
            gain: gain.clamp(1e-3, 1.0),
            est: None,
            u: Vector6::zeros(),
        }
    }

    /// The wrench the body gets from now on (what the agent just commanded).
    pub fn hold(&mut self, u: &Vector6<f64>) {
        if u.iter().all(|x| x.is_finite()) {
            self.u = *u;
        }
    }

    /// The velocity estimate after the measured configuration `x` (unwrapped angles) at `t`.
    pub fn update(&mut self, t: f64, x: &Vector6<f64>) -> Vector6<f64> {
        let Some((t0, s0)) = self.est else {
            self.est = Some((
                t,
                AgentState {
                    x: *x,
                    v: Vector6::zeros(),
                },
            ));
            return Vector6::zeros();
        };
        let dt = t - t0;
        let n = (dt / self.step).round().max(1.0) as usize;
        let h = dt / n as f64;
        let mut s = AgentState { x: s0.x, v: s0.v };
        for _ in 0..n {
            s = rk4_step(&self.params, self.gravity, &s, &self.u, h);
        }
        let dx = (x - s.x) / dt;
        let lin = Vector3::new(dx[0], dx[1], dx[2]);
        let rates = Vector3::new(dx[3], dx[4], dx[5]);
        let ang = geometry::j_q(&x.fixed_rows::<3>(3).into_owned()) * rates;
        let mut v = s.v;
        v += self.gain * Vector6::new(lin[0], lin[1], lin[2], ang[0], ang[1], ang[2]);
        if !v.iter().all(|c| c.is_finite()) {
            v = Vector6::zeros(); // the model broke down (a singular J_q): start again from rest
        }
        self.est = Some((t, AgentState { x: *x, v }));
        v
    }
}

/// One body's observer: checks each sample, keeps the Euler angles continuous, and takes the
/// velocities from the twist or, without one, from a [`Differentiator`] or a [`Predictor`].
#[derive(Debug, Clone, PartialEq)]
pub struct Observer {
    last_t: Option<f64>,
    last: Option<AgentState>,
    diff: Differentiator,
    model: Option<Box<Predictor>>,
}

impl Observer {
    /// An observer whose velocity estimate (for samples without a twist) has time constant
    /// `tau` [s].
    pub fn new(tau: f64) -> Observer {
        Observer {
            last_t: None,
            last: None,
            diff: Differentiator::new(tau),
            model: None,
        }
    }

    /// An observer of the agent's own body: without a twist its velocities come from `model`.
    pub fn with_model(model: Predictor) -> Observer {
        Observer {
            model: Some(Box::new(model)),
            ..Observer::new(0.0)
        }
    }

    /// The wrench the body gets from now on, for the model (no effect without one).
    pub fn hold(&mut self, u: &Vector6<f64>) {
        if let Some(m) = self.model.as_mut() {
            m.hold(u);
        }
    }

    /// The body's state after `s`, or why `s` was refused (the observer is then unchanged).
    pub fn observe(&mut self, s: &Sample) -> Result<AgentState, Refusal> {
        let finite = s.t.is_finite()
            && s.position.iter().all(|x| x.is_finite())
            && s.orientation.iter().all(|x| x.is_finite())
            && s.twist.is_none_or(|w| w.iter().all(|x| x.is_finite()));
        if !finite {
            return Err(Refusal::NotFinite);
        }
        match self.last_t {
            Some(t) if s.t == t => return Err(Refusal::Repeat),
            Some(t) if s.t < t => return Err(Refusal::Stale),
            _ => {}
        }
        let norm = s.orientation.iter().map(|x| x * x).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(Refusal::NotUnit);
        }
        let r = rotation_of(&s.orientation);
        let q = unwrapped_euler(&r, self.last.as_ref().map(|a| a.angles()).as_ref());
        let p = s.position;
        let x = Vector6::new(p[0], p[1], p[2], q[0], q[1], q[2]);
        // Only the estimate in use is updated (a body's topic gives a twist always or never).
        let v = match (&s.twist, self.model.as_mut()) {
            (Some(tw), _) => world_velocity(&r, tw),
            (None, Some(m)) => m.update(s.t, &x),
            (None, None) => self.diff.update(s.t, &s.position, &r),
        };
        let state = AgentState { x, v };
        self.last_t = Some(s.t);
        self.last = Some(state);
        Ok(state)
    }

    /// The last accepted state.
    pub fn last(&self) -> Option<&AgentState> {
        self.last.as_ref()
    }
}

/// The pose sample a plant would publish for `state` at time `t`: its quaternion
/// ([`geometry::quaternion`]) and, with `twist`, the body-frame twist (`R^T pdot`,
/// `R^T omega`). The inverse of [`Observer::observe`] up to the unwrapping of the angles.
pub fn sample_of(t: f64, state: &AgentState, twist: bool) -> Sample {
    let r = geometry::rotation(&state.angles());
    let v = r.transpose() * state.linear_velocity();
    let w = r.transpose() * state.angular_velocity();
    Sample {
        t,
        position: state.position(),
        orientation: geometry::quaternion(&state.angles()),
        twist: twist.then(|| Vector6::new(v[0], v[1], v[2], w[0], w[1], w[2])),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use proptest::prelude::*;

    fn angles() -> impl Strategy<Value = Vector3<f64>> {
        (-3.1..3.1f64, -1.5..1.5f64, -3.1..3.1f64).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    fn vec3(m: f64) -> impl Strategy<Value = Vector3<f64>> {
        (-m..m, -m..m, -m..m).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    proptest! {
        /// The Euler angles read back from the quaternion a plant publishes are the ones it
        /// was given (in the principal ranges, away from the pitch singularity).
        #[test]
        fn euler_angles_read_back_from_the_quaternion(q in angles()) {
            let r = rotation_of(&geometry::quaternion(&q));
            let back = euler_from_rotation(&r);
            prop_assert!((back - q).amax() < 1e-9, "{q} -> {back}");
            prop_assert!((geometry::rotation(&back) - geometry::rotation(&q)).amax() < 1e-12);
        }

        /// Odometry's body-frame twist becomes the world-frame velocities the controller
        /// uses, and the pose its position and angles: a state survives the trip through the
        /// sample a plant publishes.
        #[test]
        fn a_state_survives_the_trip_through_odometry(
            q in angles(), p in vec3(10.0), v in vec3(3.0), w in vec3(3.0)
        ) {
            let st = AgentState {
                x: Vector6::new(p[0], p[1], p[2], q[0], q[1], q[2]),
                v: Vector6::new(v[0], v[1], v[2], w[0], w[1], w[2]),
            };
            let mut o = Observer::new(0.0);
            let back = o.observe(&sample_of(1.0, &st, true)).unwrap();
            prop_assert!((back.x - st.x).amax() < 1e-9, "{} vs {}", back.x, st.x);
            prop_assert!((back.v - st.v).amax() < 1e-9, "{} vs {}", back.v, st.v);
        }

        /// A body spinning about z (and rolling) through many turns: the observed phi and psi
        /// follow it continuously, never jumping by 2 pi at +-pi.
        #[test]
        fn unwrapped_angles_follow_many_turns(
            q0 in angles(), rate in (-20.0..20.0f64, -20.0..20.0f64), steps in 50..400usize
        ) {
            let dt = 0.01;
            let mut o = Observer::new(0.0);
            for k in 0..steps {
                let t = k as f64 * dt;
                let q = Vector3::new(q0[0] + rate.0 * t, q0[1], q0[2] + rate.1 * t);
                let st = AgentState { x: Vector6::new(0.0, 0.0, 0.0, q[0], q[1], q[2]), v: Vector6::zeros() };
                let got = o.observe(&sample_of(t, &st, false)).unwrap();
                // the first sample is in the principal range; from then on it is continued
                let shift = q - got.angles();
                let k0 = (shift[0] / TAU).round();
                let k2 = (shift[2] / TAU).round();
                prop_assert!((shift[0] - k0 * TAU).abs() < 1e-9);
                prop_assert!((shift[2] - k2 * TAU).abs() < 1e-9);
                if k > 0 {
                    // the same offset as at the first sample: no jump since
                    let first = q0 - euler_from_rotation(&geometry::rotation(&q0));
                    prop_assert!((shift[0] - first[0]).abs() < 1e-9, "phi jumped at step {k}");
                    prop_assert!((shift[2] - first[2]).abs() < 1e-9, "psi jumped at step {k}");
                }
            }
        }

        /// Without a twist, a body moving and turning at constant rates: the filtered finite
        /// differences converge to the true world-frame velocities.
        #[test]
        fn the_estimate_converges_to_constant_velocities(
            q0 in angles(), v in vec3(2.0), axis in vec3(1.0), speed in -3.0..3.0f64
        ) {
            prop_assume!(axis.norm() > 0.1);
            let w = axis.normalize() * speed;
            let dt = 0.01;
            let r0 = geometry::rotation(&q0);
            let mut o = Observer::new(0.05);
            let mut last = None;
            for k in 0..200 {
                let t = k as f64 * dt;
                let r = Rotation3::from_scaled_axis(w * t).into_inner() * r0;
                let q = euler_from_rotation(&r);
                prop_assume!(q[1].abs() < 1.5);
                let st = AgentState { x: Vector6::new(v[0] * t, v[1] * t, v[2] * t, q[0], q[1], q[2]), v: Vector6::zeros() };
                last = Some(o.observe(&sample_of(t, &st, false)).unwrap());
            }
            let est = last.unwrap().v;
            let truth = Vector6::new(v[0], v[1], v[2], w[0], w[1], w[2]);
            prop_assert!((est - truth).amax() < 1e-6, "{est} vs {truth}");
        }
    }

    #[test]
    fn stale_broken_and_non_unit_samples_are_refused_and_change_nothing() {
        let st = AgentState::at_rest(Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.1, 0.2, 0.3));
        let mut o = Observer::new(0.05);
        o.observe(&sample_of(1.0, &st, true)).unwrap();
        let before = o.clone();
        assert_eq!(o.observe(&sample_of(1.0, &st, true)), Err(Refusal::Repeat));
        assert_eq!(o.observe(&sample_of(0.5, &st, true)), Err(Refusal::Stale));
        let mut nan = sample_of(2.0, &st, true);
        nan.position[1] = f64::NAN;
        assert_eq!(o.observe(&nan), Err(Refusal::NotFinite));
        let mut inf = sample_of(2.0, &st, true);
        inf.twist = Some(Vector6::repeat(f64::INFINITY));
        assert_eq!(o.observe(&inf), Err(Refusal::NotFinite));
        let mut zero = sample_of(2.0, &st, true);
        zero.orientation = [0.0; 4];
        assert_eq!(o.observe(&zero), Err(Refusal::NotUnit));
        let mut long = sample_of(2.0, &st, true);
        long.orientation = long.orientation.map(|x| x * 1.01);
        assert_eq!(o.observe(&long), Err(Refusal::NotUnit));
        assert_eq!(o, before, "a refused sample leaves no trace");
        // a slightly denormalised quaternion (float noise of a driver) is fine
        let mut noisy = sample_of(2.0, &st, true);
        noisy.orientation = noisy.orientation.map(|x| x * (1.0 + 1e-6));
        let got = o.observe(&noisy).unwrap();
        assert!((got.x - st.x).amax() < 1e-9);
    }

    /// A body integrated as world_node integrates it (RK4 at the physics step, the wrench held
    /// over each control period), seen through its pose alone every period; returns the true
    /// and the estimated velocities at every sample.
    fn pose_only_run(model_mass_factor: f64) -> Vec<(Vector6<f64>, Vector6<f64>)> {
        let s = crate::generate::lattice(2, 1);
        let params = s.agents[0].clone();
        let mut model = params.clone();
        model.mass *= model_mass_factor;
        let (period, h) = (s.control_period, s.physics_step);
        let mut o = Observer::with_model(Predictor::new(&model, s.gravity, h, 0.3));
        let mut truth = AgentState::at_rest(params.p0, Vector3::new(0.3, -0.2, 1.0));
        let mut out = Vec::new();
        for k in 0..300 {
            let t = k as f64 * period;
            let est = o.observe(&sample_of(t, &truth, false)).unwrap();
            out.push((truth.v, est.v));
            // a wrench that changes every tick, as a controller's does
            let c = (k as f64 * 0.05).sin();
            let u = Vector6::new(
                30.0 * c,
                -20.0,
                params.mass * s.gravity + 40.0 * c,
                2.0 * c,
                1.0,
                -3.0 * c,
            );
            o.hold(&u);
            for _ in 0..s.substeps() {
                truth = rk4_step(&params, s.gravity, &truth, &u, h);
            }
        }
        out
    }

    #[test]
    fn with_the_model_exact_the_predictor_gives_the_true_velocity_from_poses_alone() {
        for (truth, est) in pose_only_run(1.0) {
            assert!((truth - est).amax() < 1e-6, "{est} vs {truth}");
        }
    }

    #[test]
    fn a_wrong_mass_is_taken_up_by_the_correction() {
        // 20 % off: the prediction drifts each period, the pose correction holds it bounded
        let run = pose_only_run(1.2);
        let worst = run[100..]
            .iter()
            .map(|(t, e)| (t - e).fixed_rows::<3>(0).amax())
            .fold(0.0, f64::max);
        let speed = run.iter().map(|(t, _)| t.amax()).fold(0.0, f64::max);
        assert!(speed > 0.5, "the test body moves ({speed} m/s)");
        assert!(
            worst < 0.05 * speed,
            "worst error {worst} at speeds up to {speed}"
        );
    }

    #[test]
    fn a_body_at_rest_whose_rotation_rounds_a_hair_past_identity_has_zero_rate() {
        // the trace of r r0^T a hair above 3: nalgebra's scaled_axis gives NaN here
        let r0 = Matrix3::identity();
        let mut r = Matrix3::identity() * (1.0 + 4.0 * f64::EPSILON);
        r[(1, 0)] = 1e-15;
        r[(0, 1)] = -1e-15;
        assert!(Rotation3::from_matrix_unchecked(r * r0.transpose())
            .scaled_axis()
            .iter()
            .any(|x| x.is_nan()));
        let w = rotation_vector(&(r * r0.transpose()));
        assert!(w.amax() < 1e-14, "{w}");
        let mut d = Differentiator::new(0.02);
        d.update(0.0, &Vector3::zeros(), &r0);
        let v = d.update(0.01, &Vector3::zeros(), &r);
        assert!(v.iter().all(|x| x.is_finite()) && v.amax() < 1e-12, "{v}");
    }

    proptest! {
        /// The robust rotation vector is the rotation's own, over every angle one period can
        /// turn (and far beyond).
        #[test]
        fn the_rotation_vector_is_the_rotations_axis_times_angle(
            axis in vec3(1.0), angle in 0.0..3.1f64
        ) {
            prop_assume!(axis.norm() > 0.1);
            let w = axis.normalize() * angle;
            let m = Rotation3::from_scaled_axis(w).into_inner();
            prop_assert!((rotation_vector(&m) - w).amax() < 1e-9, "{} vs {w}", rotation_vector(&m));
        }
    }
}
