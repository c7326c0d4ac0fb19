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

/// The sensing model: the observations within agent `me`'s sensing radius
/// (`||p_j - p_me|| < d_me`), without `me` itself, sorted by id, first of each id kept.
pub fn sensed<'a>(
    me: &AgentParams,
    own_x: &Vector6<f64>,
    others: &'a [Observation],
) -> Vec<&'a Observation> {
    let p = own_x.fixed_rows::<3>(0);
    let d2 = me.sensing_radius * me.sensing_radius;
    let mut v: Vec<&Observation> = others
        .iter()
        .filter(|o| o.id != me.id && (o.x.fixed_rows::<3>(0) - p).norm_squared() < d2)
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

/// Theorem 1 given the summed gradient `g = grad_{x_i} P_i + sum_j grad_{x_i} P_j` (as
/// [`total_gradient`] adds it): `u = -k v + g_i - J^-T g`; the fail-safe wrench at the
/// representation singularity. [`control_input`] is this on the sum of its terms.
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
