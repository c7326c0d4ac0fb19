//! The continuous-time reference: Theorem 1 integrated as the paper states it, the law
//! evaluated at every stage of an adaptive Dormand-Prince 5(4) integrator (ode_solvers'
//! `Dopri5`), no zero-order hold, no actuator bound. What the paper's guarantees are about,
//! and what the campaign compares the sampled system with.
//!
//! The run is integrated one control period at a time (each segment restarts the integrator
//! from the end of the last, with the last segment's mean step as first guess), so that the
//! largest edge error is known at every control tick, as for a sampled run, and memory stays
//! bounded. The five safety margins are checked on the integrator's dense output at every
//! physics step, as the sampled world checks them.
//!
//! # Trusting the reference
//!
//! Along the exact closed loop the Lyapunov function `V = sum_i P_i + kinetic energy` never
//! increases (`dV/dt = -sum_i k_i |v_i|^2`), so `P_i <= V(0)` and no margin can reach zero. A
//! generated scenario can start with `V(0)` near 1e6 (bodies a few centimetres from a barrier),
//! and the first tenth of a second is then so violent that a tolerance of 1e-8 lets `V` grow and
//! a margin cross zero that the exact solution never crosses. So [`run`] checks `V` at every
//! control tick: when it grew by more than [`ENERGY_SLACK`] of `V(0)`, or a margin was
//! crossed, it integrates again with a hundred times tighter tolerances, down to [`RTOL_FLOOR`];
//! a run whose `V` still grows is reported as failed (`failure`), not as a violation of the
//! paper's law.

use crate::dynamics;
use crate::monitor::{Spec, SpecMonitor};
use crate::scenario::Scenario;
use crate::sim::paper_controls;
use crate::state::AgentState;
use nalgebra::Vector6;
use ode_solvers::{DVector, Dopri5, OutputType, System};

/// Integrator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Relative tolerance of the step-size control.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Stop at the first safety violation (the campaign only needs when it happened).
    pub stop_at_violation: bool,
    /// Give up when a control period needs more steps than this (a trajectory so stiff that
    /// the reference would take hours).
    pub max_steps_per_period: u32,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            rtol: 1e-9,
            atol: 1e-11,
            stop_at_violation: true,
            max_steps_per_period: 20_000,
        }
    }
}

/// Growth of the Lyapunov function between two control ticks, as a share of `V(0)`, above
/// which the integration is not trusted.
pub const ENERGY_SLACK: f64 = 1e-6;
/// The tightest relative tolerance [`run`] tries.
pub const RTOL_FLOOR: f64 = 1e-13;

/// How a reference run went.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub monitor: SpecMonitor,
    /// The largest edge error at every control tick reached.
    pub error_history: Vec<f64>,
    /// States at the end of the integration.
    pub final_states: Vec<AgentState>,
    /// Time reached [s] (t_final unless stopped early).
    pub t_end: f64,
    /// Largest |u_i| at the control ticks.
    pub max_control_norm: f64,
    /// Right-hand-side evaluations, accepted and rejected steps.
    pub evaluations: u64,
    pub steps: u64,
    pub rejected: u64,
    /// Why the integrator gave up, or why its result is not trusted.
    pub failure: Option<String>,
    /// The relative tolerance of the integration reported.
    pub rtol: f64,
    /// The largest growth of the Lyapunov function between two ticks, as a share of `V(0)`.
    pub energy_growth: f64,
}

impl Outcome {
    /// No safety spec violated (and, once [`run`] returns, the integration trusted).
    pub fn safe(&self) -> bool {
        Spec::ALL.iter().all(|k| self.monitor.held(*k))
    }
}

/// The closed loop: every body under Theorem 1, the states packed `[x_1, v_1, x_2, v_2, ...]`.
struct ClosedLoop<'a> {
    s: &'a Scenario,
}

fn unpack(y: &DVector<f64>) -> Vec<AgentState> {
    (0..y.len() / 12)
        .map(|i| AgentState {
            x: Vector6::from_fn(|r, _| y[12 * i + r]),
            v: Vector6::from_fn(|r, _| y[12 * i + 6 + r]),
        })
        .collect()
}

fn pack(states: &[AgentState]) -> DVector<f64> {
    DVector::from_iterator(
        12 * states.len(),
        states
            .iter()
            .flat_map(|st| st.x.iter().chain(st.v.iter()).copied()),
    )
}

impl System<f64, DVector<f64>> for ClosedLoop<'_> {
    fn system(&self, _t: f64, y: &DVector<f64>, dy: &mut DVector<f64>) {
        let states = unpack(y);
        let u = paper_controls(self.s, &states);
        for (i, (st, ui)) in states.iter().zip(&u).enumerate() {
            let (xd, vd) = dynamics::derivative(&self.s.agents[i], self.s.gravity, st, ui);
            for r in 0..6 {
                dy[12 * i + r] = xd[r];
                dy[12 * i + 6 + r] = vd[r];
            }
        }
    }
}

/// Integrates `s` from t = 0 (bodies at rest) to t_final, or to the first violation, tightening
/// the tolerances until the Lyapunov function does not grow (module docs).
pub fn run(s: &Scenario, opts: &Options) -> Outcome {
    let mut o = *opts;
    loop {
        let out = integrate(s, &o);
        let suspect = out.energy_growth > ENERGY_SLACK || !out.safe() || out.failure.is_some();
        if !suspect || o.rtol / 100.0 < RTOL_FLOOR * 0.999 {
            return trusted(out);
        }
        o.rtol /= 100.0;
        o.atol /= 100.0;
    }
}

/// Marks a run that no tolerance resolved as failed: its Lyapunov function grew, or a margin
/// was crossed, which the exact solution cannot do (`P_i <= V(0)` keeps every beta_i > 0).
fn trusted(mut out: Outcome) -> Outcome {
    if out.failure.is_some() {
        return out;
    }
    if out.energy_growth > ENERGY_SLACK {
        out.failure = Some(format!(
            "the Lyapunov function grew by {:.2e} of V(0) between two ticks even at rtol {:e}: \
             the integration cannot be trusted",
            out.energy_growth, out.rtol
        ));
    } else if let Some(v) = out.monitor.violations.first() {
        out.failure = Some(format!(
            "{} crossed at t = {:.3} s ({}) at every tolerance down to rtol {:e}; the exact \
             solution cannot cross it (V(t) <= V(0)): the integration cannot resolve this run",
            v.spec.key(),
            v.t,
            v.at,
            out.rtol
        ));
    }
    out
}

/// One integration at the given tolerances.
fn integrate(s: &Scenario, opts: &Options) -> Outcome {
    let mut states: Vec<AgentState> = s
        .agents
        .iter()
        .map(|a| AgentState::at_rest(a.p0, a.q0))
        .collect();
    let mut monitor = SpecMonitor::default();
    monitor.observe(s, 0.0, &states);
    let period = s.control_period;
    let dense = s.physics_step;
    let mut out = Outcome {
        monitor,
        error_history: Vec::with_capacity(s.ticks() as usize + 1),
        final_states: Vec::new(),
        t_end: 0.0,
        max_control_norm: 0.0,
        evaluations: 0,
        steps: 0,
        rejected: 0,
        failure: None,
        rtol: opts.rtol,
        energy_growth: 0.0,
    };
    let v0 = crate::sim::lyapunov(s, &states).unwrap_or(f64::NAN);
    let mut v_last = v0;
    let mut h = 0.0;
    for k in 0..s.ticks() {
        let t0 = k as f64 * period;
        out.error_history.push(max_edge_error(s, &states));
        let u = paper_controls(s, &states);
        let u_max = u.iter().map(|v| v.norm()).fold(0.0, f64::max);
        out.max_control_norm = out.max_control_norm.max(u_max);
        let mut solver = Dopri5::from_param(
            ClosedLoop { s },
            t0,
            t0 + period,
            dense,
            pack(&states),
            opts.rtol,
            opts.atol,
            0.9,
            0.04,
            0.2,
            10.0,
            period,
            h,
            opts.max_steps_per_period,
            u32::MAX,
            OutputType::Dense,
        );
        let result = solver.integrate();
        match result {
            Ok(stats) => {
                out.evaluations += stats.num_eval as u64;
                out.steps += stats.accepted_steps as u64;
                out.rejected += stats.rejected_steps as u64;
                h = period / stats.accepted_steps.max(1) as f64;
            }
            Err(e) => {
                out.failure = Some(format!("at t = {t0:.3} s: {e}"));
                out.t_end = t0;
                out.final_states = states;
                return out;
            }
        }
        // Margins at every dense output point after t0 (the first repeats t0).
        for (t, y) in solver.x_out().iter().zip(solver.y_out()).skip(1) {
            out.monitor.observe(s, *t, &unpack(y));
        }
        if let Some(y) = solver.y_out().last() {
            states = unpack(y);
        }
        out.t_end = t0 + period;
        if opts.stop_at_violation && !out.safe() {
            break;
        }
        if let Some(v) = crate::sim::lyapunov(s, &states) {
            out.energy_growth = out.energy_growth.max((v - v_last) / v0);
            v_last = v;
        }
        if !states.iter().all(AgentState::is_finite) {
            out.failure = Some(format!("at t = {:.3} s: a state is not finite", out.t_end));
            break;
        }
    }
    out.error_history.push(max_edge_error(s, &states));
    out.final_states = states;
    out
}

/// The largest `|x_i - x_j - x_ij,des|` over the edges.
pub fn max_edge_error(s: &Scenario, states: &[AgentState]) -> f64 {
    s.edges
        .iter()
        .filter_map(|e| Some((s.index_of(e.i)?, s.index_of(e.j)?, e)))
        .map(|(i, j, e)| (states[i].x - states[j].x - e.x_des).norm())
        .fold(
            0.0,
            |m: f64, v| if v.is_nan() { f64::NAN } else { m.max(v) },
        )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::lattice;

    /// On a gentle scenario the reference and the sampled law at 1 kHz agree closely (the
    /// sampled trajectory converges to the continuous one as the period shrinks).
    #[test]
    fn agrees_with_a_fast_sampled_run() {
        let mut s = lattice(4, 3);
        s.t_final = 2.0;
        s.control_period = 0.001;
        s.physics_step = 0.0001;
        let r = run(&s, &Options::default());
        assert!(r.failure.is_none(), "{:?}", r.failure);
        assert!(r.safe());
        let w = crate::sim::run(
            &Scenario {
                law: crate::scenario::Law::Paper,
                ..s.clone()
            },
            |_| {},
        );
        let worst = r
            .final_states
            .iter()
            .zip(w.states())
            .map(|(a, b)| (a.x - b.x).norm())
            .fold(0.0, f64::max);
        assert!(
            worst < 2e-3,
            "reference and 1 kHz sampled differ by {worst}"
        );
        assert_eq!(r.error_history.len(), s.ticks() as usize + 1);
        assert!(r.evaluations > 6 * r.steps);
    }
}
