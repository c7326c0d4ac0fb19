//! The decentralized control law of Theorem 1, split the way the distributed system runs it:
//!
//! 1. every agent j evaluates its potential `P_j` from its own state and what it senses and
//!    produces the gradient terms `grad_{x_t} P_j` for itself and every agent t it depends on
//!    ([`gradient_terms`]);
//! 2. every agent i sums every term addressed to it, in ascending source id, and applies
//!    `u_i = -k_i v_i + g_i - J_i^-T (grad_{x_i} P_i + sum_j grad_{x_i} P_j)` ([`control_input`]).
//!
//! The in-process simulator and the ROS 2 nodes call exactly these two functions.

use crate::geometry::j_q_inv;
use crate::potential::{self, DomainError, Evaluation, Sensed};
use crate::scenario::{AgentId, AgentParams, Scenario};
use crate::state::AgentState;
use nalgebra::{Vector3, Vector6};

/// A state agent `me` received about another agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub id: AgentId,
    pub x: Vector6<f64>,
}

/// `grad_{x_target} P_source`: computed by `source`, used by `target`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GradientTerm {
    pub source: AgentId,
    pub target: AgentId,
    pub grad: Vector6<f64>,
}

/// The sensing predicate: agent `me` senses a body at offset `delta = p_j - p_me` when
/// `||delta|| < d_me` (compared squared). Every sensed set of the project uses it.
pub fn senses(me: &AgentParams, delta: &Vector3<f64>) -> bool {
    delta.norm_squared() < me.sensing_radius * me.sensing_radius
}

/// The sensing model: the observations within agent `me`'s sensing radius ([`senses`]),
/// without `me` itself, sorted by id, first of each id kept.
pub fn sensed<'a>(
    me: &AgentParams,
    own_x: &Vector6<f64>,
    others: &'a [Observation],
) -> Vec<&'a Observation> {
    let p = own_x.fixed_rows::<3>(0);
    let mut v: Vec<&Observation> = others
        .iter()
        .filter(|o| o.id != me.id && senses(me, &(o.x.fixed_rows::<3>(0) - p)))
        .collect();
    v.sort_by_key(|o| o.id);
    v.dedup_by_key(|o| o.id);
    v
}

/// Evaluates agent `me`'s potential from its own state and everything it received
/// (any order; the sensing model is applied here).
pub fn evaluate(
    s: &Scenario,
    me: AgentId,
    own_x: &Vector6<f64>,
    others: &[Observation],
) -> Result<Evaluation, DomainError> {
    let params = agent(s, me, me)?;
    let seen = sensed(params, own_x, others);
    let mut list = Vec::with_capacity(seen.len());
    for o in seen {
        list.push(Sensed {
            params: agent(s, me, o.id)?,
            x: o.x,
        });
    }
    potential::evaluate(s, params, own_x, &list)
}

fn agent(s: &Scenario, me: AgentId, id: AgentId) -> Result<&AgentParams, DomainError> {
    s.index_of(id)
        .map(|k| &s.agents[k])
        .ok_or(DomainError::UnknownAgent { me, other: id })
}

/// Agent `me`'s gradient terms `grad_{x_t} P_me` for `t = me` and every agent its potential
/// depends on, sorted by target id. An error means `me` is outside its safe set.
pub fn gradient_terms(
    s: &Scenario,
    me: AgentId,
    own_x: &Vector6<f64>,
    others: &[Observation],
) -> Result<Vec<GradientTerm>, DomainError> {
    let ev = evaluate(s, me, own_x, others)?;
    let mut terms: Vec<GradientTerm> = ev
        .gradients
        .into_iter()
        .map(|(target, grad)| GradientTerm {
            source: me,
            target,
            grad,
        })
        .collect();
    terms.sort_by_key(|t| t.target);
    Ok(terms)
}

/// Sum of the terms addressed to `me`, in ascending source id (a canonical order, so that the
/// in-process and distributed runs add the same numbers in the same order).
pub fn total_gradient(me: AgentId, terms: &[GradientTerm]) -> Vector6<f64> {
    let mut mine: Vec<&GradientTerm> = terms.iter().filter(|t| t.target == me).collect();
    mine.sort_by_key(|t| t.source);
    mine.iter().fold(Vector6::zeros(), |acc, t| acc + t.grad)
}

/// Theorem 1: `u = -k v + g - J^-T sum(terms)`, with `g = [0, 0, m g, 0, 0, 0]`.
/// `terms` holds every term addressed to `me` (its own included); others are ignored.
/// At the representation singularity `J^-T` does not exist and the fail-safe wrench is used.
pub fn control_input(
    s: &Scenario,
    me: AgentId,
    state: &AgentState,
    terms: &[GradientTerm],
) -> Vector6<f64> {
    let Some(params) = s.index_of(me).map(|k| &s.agents[k]) else {
        return Vector6::zeros();
    };
    control_from_total(s, params, state, &total_gradient(me, terms))
}

/// Theorem 1 exactly as printed, given the summed gradient
/// `g = grad_{x_i} P_i + sum_j grad_{x_i} P_j` (as [`total_gradient`] adds it):
/// `u = -k v + g_i - J^-T g`; the fail-safe wrench at the representation singularity.
/// [`control_input`] is this on the sum of its terms.
pub fn control_from_total(
    s: &Scenario,
    params: &AgentParams,
    state: &AgentState,
    g: &Vector6<f64>,
) -> Vector6<f64> {
    let Some(inv) = j_q_inv(&state.angles()) else {
        return -params.k * state.v + gravity_vector(s, params);
    };
    let force = -Vector3::new(g[0], g[1], g[2]);
    let torque = -(inv.transpose() * Vector3::new(g[3], g[4], g[5]));
    let u_grad = Vector6::new(
        force[0], force[1], force[2], torque[0], torque[1], torque[2],
    );
    -params.k * state.v + gravity_vector(s, params) + u_grad
}

/// An agent's summed gradient at one tick, as the sampled-data law needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gradient {
    /// `grad_{x_i} P_i + sum_j grad_{x_i} P_j`, summed in ascending source id
    /// ([`total_gradient`]).
    pub total: Vector6<f64>,
    /// `grad_{x_i} P_i` alone (this agent's own term).
    pub own: Vector6<f64>,
    /// The mean age of the other agents' terms in `total` [control periods]: 0 when every term
    /// is of the tick computed (lockstep), about 1 when they arrive a period late.
    pub others_age: f64,
}

impl Gradient {
    /// Every term of this tick.
    pub fn current(total: Vector6<f64>, own: Vector6<f64>) -> Gradient {
        Gradient {
            total,
            own,
            others_age: 0.0,
        }
    }
}

/// What the sampled-data law keeps of an agent's previous tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LastTick {
    /// The agent's state x = [p; q] then.
    pub x: Vector6<f64>,
    /// Its summed gradient then, and its own term.
    pub total: Vector6<f64>,
    pub own: Vector6<f64>,
}

/// The curvature of the potential along an agent's recent steps, `(position, angles)`,
/// measured from the change of its summed gradient over a step, `kappa = (g_k - g_{k-1}) .
/// (x_k - x_{k-1}) / |x_k - x_{k-1}|^2` (0 where negative, or where the step is too small to
/// tell). The agent's own term changes with this tick's step; the other agents' terms, when
/// they arrive `a` periods late, change with the step `a` periods back, and are measured
/// against it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Curvature {
    /// Of the agent's own term.
    pub own: (f64, f64),
    /// Of the other agents' terms (what arrives late).
    pub others: (f64, f64),
}

impl Curvature {
    /// Of the whole sum.
    pub fn total(&self) -> (f64, f64) {
        (self.own.0 + self.others.0, self.own.1 + self.others.1)
    }
}

/// How many past ticks [`curvature`] may look back.
pub const HISTORY: usize = 4;

/// [`Curvature`] from the agent's recent ticks (`history`, oldest first, at most [`HISTORY`])
/// and this one.
pub fn curvature(history: &[LastTick], x: &Vector6<f64>, grad: &Gradient) -> Curvature {
    let n = history.len();
    let Some(last) = history.last() else {
        return Curvature::default();
    };
    let along = |dg: &Vector6<f64>, dx: &Vector6<f64>, r: std::ops::Range<usize>| {
        let (mut num, mut den) = (0.0, 0.0);
        for k in r {
            num += dg[k] * dx[k];
            den += dx[k] * dx[k];
        }
        if den > 1e-24 && num.is_finite() {
            (num / den).max(0.0)
        } else {
            0.0
        }
    };
    let d_own = grad.own - last.own;
    let dx = x - last.x;
    let own = (along(&d_own, &dx, 0..3), along(&d_own, &dx, 3..6));
    let d_others = (grad.total - grad.own) - (last.total - last.own);
    // The step the others' change answers to: `a` ticks back.
    let a = (grad.others_age.round().max(0.0) as usize).min(n - 1);
    let step = if a == 0 {
        dx
    } else {
        history[n - a].x - history[n - a - 1].x
    };
    Curvature {
        own,
        others: (along(&d_others, &step, 0..3), along(&d_others, &step, 3..6)),
    }
}

/// Theorem 1 made for a held step (law `safe`'s nominal wrench), given the curvature of the
/// potential along the last step ([`curvature`]).
///
/// Held over a period T, a potential force evaluated at the start of the step does more work
/// than the potential releases, `F(x) . dx - (P(x) - P(x + dx)) = kappa |dx|^2 / 2`, and near the
/// barriers the curvature kappa is huge: at 100 Hz the surplus can match what the damping
/// removes, and the formation circles for ever instead of converging (measured: the campaign's
/// stalls). A term that arrives `a` periods late lags the motion, which acts as a negative
/// damping `kappa_others a T`. So, for translation and for rotation:
///
/// * the gradient is scaled by `sigma = min(1, m / ((1 + a) kappa T^2))` (`I_min` for
///   rotation): above that stiffness a held step overshoots, as gradient descent does with too
///   long a step, and a delay halves the stable range;
/// * a damping `c = sigma (kappa T / 2 + kappa_others a T)` is added, which removes the surplus
///   again (`c |v|^2 T = sigma kappa |dx|^2 / 2`) and cancels the lag;
/// * the damping gains `k + c` are capped at the deadbeat gain, `m / T` for translation and
///   `I_j / T` about each principal axis: held over T, damping `-c v` scales the velocity by
///   `1 - c T / m`; above `m / T` it overshoots, above `2 m / T` it diverges (a light body with
///   a high gain, `k T / I_j` near 2, spins up under the printed law).
///
/// As T goes to 0 every change vanishes; with no measured curvature and gains below the caps
/// this is exactly the printed law.
pub fn sampled(
    s: &Scenario,
    params: &AgentParams,
    state: &AgentState,
    grad: &Gradient,
    kappa: &Curvature,
) -> Vector6<f64> {
    let t = s.control_period;
    let age = grad.others_age.max(0.0);
    let scale = |inertia: f64, kappa: f64| {
        let allowed = inertia / ((1.0 + age) * t * t);
        if kappa > allowed {
            allowed / kappa
        } else {
            1.0
        }
    };
    let total = kappa.total();
    let sigma = (
        scale(params.mass, total.0),
        scale(params.inertia.min(), total.1),
    );
    let extra = (
        sigma.0 * (0.5 * total.0 + age * kappa.others.0) * t,
        sigma.1 * (0.5 * total.1 + age * kappa.others.1) * t,
    );
    let damping = sampled_damping(s, params, state, extra);
    let Some(inv) = j_q_inv(&state.angles()) else {
        return damping + gravity_vector(s, params);
    };
    let g = &grad.total;
    let force = -sigma.0 * Vector3::new(g[0], g[1], g[2]);
    let torque = -sigma.1 * (inv.transpose() * Vector3::new(g[3], g[4], g[5]));
    let u_grad = Vector6::new(
        force[0], force[1], force[2], torque[0], torque[1], torque[2],
    );
    damping + gravity_vector(s, params) + u_grad
}

/// The damping of [`sampled`]: the gains `k + extra` capped at the deadbeat gains `m / T`
/// and `I_j / T`. With no extra gain and below the caps this is exactly `-k v`.
pub fn sampled_damping(
    s: &Scenario,
    params: &AgentParams,
    state: &AgentState,
    extra: (f64, f64),
) -> Vector6<f64> {
    let t = s.control_period;
    let linear = (params.k + extra.0).min(params.mass / t);
    let caps = params.inertia.map(|i| (params.k + extra.1).min(i / t));
    if linear == params.k && caps.iter().all(|c| *c == params.k) {
        return -params.k * state.v;
    }
    let f = -linear * state.linear_velocity();
    let r = crate::geometry::rotation(&state.angles());
    let tau =
        -(r * nalgebra::Matrix3::from_diagonal(&caps) * r.transpose()) * state.angular_velocity();
    Vector6::new(f[0], f[1], f[2], tau[0], tau[1], tau[2])
}

/// The fail-safe wrench: gravity compensation and velocity damping, no potential.
/// The body brakes and hovers. Used when an agent's potential is undefined (it left its safe
/// set) and for bodies whose agent stopped answering.
pub fn fail_safe(s: &Scenario, me: AgentId, state: &AgentState) -> Vector6<f64> {
    match s.index_of(me).map(|k| &s.agents[k]) {
        Some(params) => -params.k * state.v + gravity_vector(s, params),
        None => Vector6::zeros(),
    }
}

/// `g_i = [0, 0, m_i g, 0, 0, 0]`: the only model knowledge the controller uses.
fn gravity_vector(s: &Scenario, params: &AgentParams) -> Vector6<f64> {
    Vector6::new(0.0, 0.0, params.mass * s.gravity, 0.0, 0.0, 0.0)
}

/// One agent's whole computation for a tick, as the in-process simulator runs it: its terms,
/// or `None` with the reason if its potential is undefined (it then publishes no terms and
/// commands [`fail_safe`]).
pub fn agent_terms(
    s: &Scenario,
    me: AgentId,
    own_x: &Vector6<f64>,
    others: &[Observation],
) -> (Vec<GradientTerm>, Option<DomainError>) {
    match gradient_terms(s, me, own_x, others) {
        Ok(t) => (t, None),
        Err(e) => (Vec::new(), Some(e)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::lattice;

    fn one_agent() -> (Scenario, AgentState) {
        let s = lattice(2, 1);
        let st = AgentState {
            x: Vector6::new(0.1, -0.2, 0.3, 0.2, -0.1, 0.4),
            v: Vector6::new(0.5, -0.3, 0.2, 0.4, -0.2, 0.1),
        };
        (s, st)
    }

    /// Theorem 1's signs: the force opposes the position gradient, the torque is `-J^-T` of the
    /// angle gradient, the damping opposes the velocity, gravity is compensated.
    #[test]
    fn theorem_1_signs() {
        let (s, st) = one_agent();
        let a = &s.agents[0];
        let g = Vector6::new(1.0, -2.0, 3.0, 0.5, -0.25, 0.125);
        let u = control_from_total(&s, a, &st, &g);
        let inv = j_q_inv(&st.angles()).unwrap();
        let tau = -(inv.transpose() * Vector3::new(0.5, -0.25, 0.125));
        for c in 0..3 {
            let weight = if c == 2 { a.mass * s.gravity } else { 0.0 };
            assert!((u[c] - (-g[c] - a.k * st.v[c] + weight)).abs() < 1e-12);
            assert!((u[3 + c] - (tau[c] - a.k * st.v[3 + c])).abs() < 1e-12);
        }
        // At rest with no gradient: exactly hover.
        let rest = AgentState::at_rest(Vector3::zeros(), Vector3::zeros());
        let hover = control_from_total(&s, a, &rest, &Vector6::zeros());
        assert_eq!(
            hover,
            Vector6::new(0.0, 0.0, a.mass * s.gravity, 0.0, 0.0, 0.0)
        );
    }

    /// The fail-safe wrench brakes and hovers: it opposes the velocity and carries the weight.
    #[test]
    fn fail_safe_brakes_and_hovers() {
        let (s, st) = one_agent();
        let a = &s.agents[0];
        let u = fail_safe(&s, a.id, &st);
        assert!(u[0] * st.v[0] < 0.0 && u[1] * st.v[1] < 0.0);
        assert_eq!(u[2], -a.k * st.v[2] + a.mass * s.gravity);
        assert!(u.fixed_rows::<3>(3).dot(&st.angular_velocity()) < 0.0);
        assert_eq!(fail_safe(&s, 999, &st), Vector6::zeros());
        // At the representation singularity Theorem 1 falls back to it.
        let mut sing = st;
        sing.x[4] = std::f64::consts::FRAC_PI_2;
        assert_eq!(
            control_from_total(&s, a, &sing, &Vector6::repeat(5.0)),
            fail_safe(&s, a.id, &sing)
        );
    }

    /// With nothing measured and gains below the deadbeat caps, the sampled law is the
    /// printed law bit for bit; a gain above a cap is capped; a stiff potential is scaled so that
    /// `sigma kappa T^2 = m` and the damping gains `sigma kappa T / 2`.
    #[test]
    fn the_sampled_law_reduces_to_the_printed_one_and_caps_what_a_held_step_cannot_follow() {
        let (mut s, st) = one_agent();
        let a = s.agents[0].clone();
        let g = Vector6::new(1.0, -2.0, 3.0, 0.5, -0.25, 0.125);
        let grad = Gradient::current(g, g);
        let none = Curvature::default();
        assert_eq!(
            sampled(&s, &a, &st, &grad, &none),
            control_from_total(&s, &a, &st, &g)
        );

        // A light body with a high gain: the rotational damping is capped at I_j / T.
        let mut light = a.clone();
        light.inertia = Vector3::new(0.2, 0.3, 0.4);
        light.k = 100.0;
        let d = sampled_damping(
            &s,
            &light,
            &AgentState::at_rest(Vector3::zeros(), Vector3::zeros()),
            (0.0, 0.0),
        );
        assert_eq!(d, Vector6::zeros());
        let spin = AgentState {
            x: Vector6::zeros(),
            v: Vector6::new(0.0, 0.0, 0.0, 1.0, 1.0, 1.0),
        };
        let d = sampled_damping(&s, &light, &spin, (0.0, 0.0));
        let t = s.control_period;
        for (c, i) in [0.2, 0.3, 0.4].into_iter().enumerate() {
            assert!((d[3 + c] + i / t).abs() < 1e-9, "axis {c}: {}", d[3 + c]);
        }
        assert!((d[0] + 0.0).abs() < 1e-12);

        // A stiff potential along x: kappa T^2 = 4 m, so sigma = 1/4.
        let kappa = Curvature {
            own: (4.0 * a.mass / (t * t), 0.0),
            others: (0.0, 0.0),
        };
        let still = AgentState::at_rest(Vector3::zeros(), Vector3::zeros());
        let u = sampled(&s, &a, &still, &grad, &kappa);
        assert!((u[0] - (-0.25 * g[0])).abs() < 1e-12, "{}", u[0]);
        assert!((u[3] - control_from_total(&s, &a, &still, &g)[3]).abs() < 1e-12);
        // Moving, it is damped by k + sigma kappa T / 2 (capped at m / T).
        let moving = AgentState {
            x: Vector6::zeros(),
            v: Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        };
        let u = sampled(&s, &a, &moving, &grad, &kappa);
        let c = (a.k + 0.25 * kappa.own.0 * t / 2.0).min(a.mass / t);
        assert!(
            (u[0] - (-0.25 * g[0] - c)).abs() < 1e-9,
            "{} vs {}",
            u[0],
            -0.25 * g[0] - c
        );
        // As T shrinks, the same curvature changes nothing.
        s.control_period = 1e-6;
        let u = sampled(&s, &a, &still, &grad, &kappa);
        assert_eq!(u[0], -g[0]);
    }

    /// The curvature is read off the change of the summed gradient along the last step; the
    /// others' part against the step their age points to.
    #[test]
    fn curvature_is_measured_along_the_step() {
        let x0 = Vector6::zeros();
        let x1 = Vector6::new(0.1, 0.0, 0.0, 0.0, 0.02, 0.0);
        let x2 = Vector6::new(0.3, 0.0, 0.0, 0.0, 0.02, 0.0);
        let tick = |x: Vector6<f64>, own: f64, others: f64| LastTick {
            x,
            total: Vector6::new(own + others, 0.0, 0.0, 0.0, 0.0, 0.0),
            own: Vector6::new(own, 0.0, 0.0, 0.0, 0.0, 0.0),
        };
        // Own term stiffness 50 along x (5 over the 0.1 m step); others' 30 (3 over it).
        let history = [tick(x0, 0.0, 0.0), tick(x1, 5.0, 3.0)];
        let now = Gradient {
            total: Vector6::new(15.0 + 6.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            own: Vector6::new(15.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            others_age: 0.0,
        };
        let k = curvature(&history, &x2, &now);
        assert!((k.own.0 - 50.0).abs() < 1e-9, "{:?}", k);
        assert!((k.others.0 - 15.0).abs() < 1e-9, "{:?}", k); // 3 over the 0.2 m step
                                                              // A term one tick late is matched with the step one tick back (0.1 m): 30.
        let late = Gradient {
            others_age: 1.0,
            ..now
        };
        let k = curvature(&history, &x2, &late);
        assert!((k.others.0 - 30.0).abs() < 1e-9, "{:?}", k);
        assert_eq!(k.own.1, 0.0);
        // Negative curvature adds nothing; no history, nothing.
        let soft = Gradient {
            total: Vector6::new(-10.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            own: Vector6::new(-10.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            others_age: 0.0,
        };
        assert_eq!(curvature(&history, &x2, &soft).total(), (0.0, 0.0));
        assert_eq!(curvature(&[], &x2, &now), Curvature::default());
    }
}
