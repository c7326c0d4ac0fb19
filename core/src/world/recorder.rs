//! The recorder: per tick, every agent's gamma and beta, the statistics the summary reports, the
//! largest edge error (stall detection), each edge's settling, and (unless turned off) the rows
//! of `trajectory.csv`.

use crate::control;
use crate::grid::Candidates;
use crate::monitor::Margins;
use crate::potential;
use crate::scenario::Scenario;
use crate::state::AgentState;
use nalgebra::Vector6;

use super::{edge_errors, observations, AgentStats, Potentials};

/// Number of recorded values per agent in a trajectory row: x(6) v(6) gamma beta u(6).
const PER_AGENT: usize = 20;

/// What the world records of a run.
#[derive(Debug, Clone)]
pub struct Recorder {
    pub(super) stats: Vec<AgentStats>,
    /// Per edge: the last tick time at which its error was at or above the tolerance.
    edge_last_above: Vec<Option<f64>>,
    pub(super) recording: bool,
    rows: Vec<Vec<f64>>,
    /// Largest edge error at every tick (cheap; kept even without recording, for stall detection).
    pub(super) error_history: Vec<f64>,
}

impl Recorder {
    pub fn new(s: &Scenario) -> Recorder {
        Recorder {
            stats: vec![
                AgentStats {
                    min_beta: f64::INFINITY,
                    max_control_norm: 0.0,
                    gamma: f64::NAN,
                    beta: f64::NAN,
                    clipped_ticks: 0,
                };
                s.agents.len()
            ],
            edge_last_above: vec![None; s.edges.len()],
            recording: true,
            rows: Vec::new(),
            error_history: Vec::new(),
        }
    }

    /// Records the tick at time `t`: gamma and beta of every agent (`potentials`, as the
    /// controllers evaluated them on these states, or evaluated here), the wrenches applied over
    /// the coming period (`None` at the final tick) and the margins of the last physics step.
    pub fn observe(
        &mut self,
        s: &Scenario,
        t: f64,
        states: &[AgentState],
        potentials: Option<&Potentials>,
        u: Option<&[Vector6<f64>]>,
        margins: &Margins,
    ) {
        let kept = potentials.filter(|p| p.len() == s.agents.len());
        let near = kept
            .is_none()
            .then(|| Candidates::new(s, observations(s, states)));
        let mut row = Vec::with_capacity(1 + PER_AGENT * s.agents.len() + 5);
        row.push(t);
        for (i, a) in s.agents.iter().enumerate() {
            let x = states[i].x;
            let evaluated = match (kept, &near) {
                (Some(ev), _) => ev[i],
                (None, Some(near)) => control::evaluate(s, a.id, &x, &near.of(i))
                    .ok()
                    .map(|ev| (ev.gamma, ev.beta)),
                (None, None) => None,
            };
            let (gamma, beta) = match evaluated {
                Some(gb) => gb,
                None => {
                    let g = potential::gamma(s, a.id, &x, |j| s.index_of(j).map(|k| states[k].x));
                    (g, 0.0)
                }
            };
            let st = &mut self.stats[i];
            st.gamma = gamma;
            st.beta = beta;
            st.min_beta = st.min_beta.min(beta);
            if let Some(u) = u {
                st.max_control_norm = st.max_control_norm.max(u[i].norm());
            }
            if self.recording {
                row.extend(x.iter());
                row.extend(states[i].v.iter());
                row.push(gamma);
                row.push(beta);
                match u {
                    Some(u) => row.extend(u[i].iter()),
                    None => row.extend([f64::NAN; 6]),
                }
            }
        }
        let mut max_err: f64 = 0.0;
        for (e, err) in edge_errors(s, states).into_iter().enumerate() {
            // NaN errors count as above the tolerance
            if err.is_nan() || err >= s.tolerance {
                self.edge_last_above[e] = Some(t);
            }
            max_err = if err.is_nan() {
                f64::NAN
            } else {
                max_err.max(err)
            };
        }
        self.error_history.push(max_err);
        if self.recording {
            row.extend([
                margins.agent_collision.value,
                margins.obstacle_collision.value,
                margins.workspace_boundary.value,
                margins.connectivity.value,
                margins.singularity.value,
            ]);
            self.rows.push(row);
        }
    }

    /// The settling time of each edge at time `end`: from then on its error stayed below the
    /// tolerance (`None` if it never settled).
    pub fn settling_times(&self, end: f64, period: f64) -> Vec<Option<f64>> {
        self.edge_last_above
            .iter()
            .map(|last| match *last {
                None => Some(0.0),
                Some(t) if t >= end - 1e-9 => None,
                Some(t) => Some(t + period),
            })
            .collect()
    }

    /// `trajectory.csv`: one row per control tick (and one at t_final): t, then per agent
    /// p, q, v, gamma, beta, u (u empty in the final row), then the five spec margins.
    /// Floats are written in Rust's shortest round-trip form, so the file is exact.
    pub fn trajectory_csv(&self, s: &Scenario) -> String {
        let mut out = String::from("t");
        for a in &s.agents {
            for c in [
                "px", "py", "pz", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz",
                "gamma", "beta", "fx", "fy", "fz", "tx", "ty", "tz",
            ] {
                out.push_str(&format!(",a{}_{c}", a.id));
            }
        }
        out.push_str(",m_agent_collision,m_obstacle_collision,m_workspace_boundary,m_connectivity,m_singularity\n");
        for row in &self.rows {
            for (k, v) in row.iter().enumerate() {
                if k > 0 {
                    out.push(',');
                }
                if !v.is_nan() {
                    out.push_str(&format!("{v}"));
                }
            }
            out.push('\n');
        }
        out
    }
}
