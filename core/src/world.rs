//! The world: every rigid body, integrated over one control period per tick with the wrenches
//! held (zero-order hold), the spec monitor run at every physics step, and a recorder.
//! The in-process simulator and the distributed `world_node` both drive this object.

use crate::control::{self, Observation};
use crate::dynamics::rk4_step;
use crate::grid::Candidates;
use crate::monitor::{Margins, PeriodChecker, SpecMonitor};
use crate::potential;
use crate::scenario::Scenario;
use crate::state::AgentState;
use crate::summary::{self, RunMeta, Summary};
use nalgebra::Vector6;
use std::sync::Mutex;

/// Teams at least this large spread per-agent work over threads (when there are several).
pub const PARALLEL_MIN_AGENTS: usize = 256;

/// Worker threads for per-agent work (RK4, potentials): `FORMATION_THREADS` (`0` = the available
/// parallelism), 1 when unset. One thread is the default because on a shared machine a second
/// thread spawned per tick mostly waits for a core (measured: slower under load); on an idle
/// multi-core machine `FORMATION_THREADS=0` is faster for large teams. The results never depend
/// on it: every agent's numbers are computed by the same code from the same inputs, whichever
/// thread runs it, and they are combined in agent order.
pub fn worker_threads() -> usize {
    static THREADS: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *THREADS.get_or_init(|| {
        match std::env::var("FORMATION_THREADS")
            .ok()
            .and_then(|v| v.trim().parse::<usize>().ok())
        {
            Some(0) => std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            Some(k) => k,
            None => 1,
        }
        .clamp(1, 64)
    })
}

/// Calls `work(i, slots_of_i)` for every agent i, where `items` holds `per` slots per agent
/// (agent-major): in contiguous blocks of agents on [`worker_threads`] threads for large teams,
/// in order on this thread otherwise.
pub(crate) fn for_each_chunk<T: Send>(
    items: &mut [T],
    per: usize,
    work: impl Fn(usize, &mut [T]) + Sync,
) {
    if per == 0 || items.is_empty() {
        return;
    }
    let n = items.len() / per;
    let threads = if n >= PARALLEL_MIN_AGENTS {
        worker_threads().min(n)
    } else {
        1
    };
    let run = |first: usize, block: &mut [T]| {
        for (k, slots) in block.chunks_mut(per).enumerate() {
            work(first + k, slots);
        }
    };
    if threads <= 1 {
        return run(0, items);
    }
    let agents = n.div_ceil(threads);
    std::thread::scope(|scope| {
        let mut blocks = items.chunks_mut(agents * per).enumerate();
        let mine = blocks.next();
        for (b, block) in blocks {
            let run = &run;
            scope.spawn(move || run(b * agents, block));
        }
        if let Some((_, block)) = mine {
            run(0, block);
        }
    });
}

/// Per-agent quantities the summary reports.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentStats {
    pub min_beta: f64,
    pub max_control_norm: f64,
    pub gamma: f64,
    pub beta: f64,
    /// Ticks at which the wrench handed to the world exceeded the body's actuator bounds
    /// (`max_force`, `max_torque`) and the world clipped it, as an actuator saturates.
    pub clipped_ticks: u64,
}

/// A mismatch between the wrenches handed to [`World::step`] and the scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("expected {expected} wrenches (one per agent), got {got}")]
    WrongCount { expected: usize, got: usize },
    #[error("the run is over: all {0} ticks were stepped")]
    Finished(u64),
}

/// Rigid bodies + spec monitor + recorder.
#[derive(Debug, Clone)]
pub struct World {
    scenario: Scenario,
    states: Vec<AgentState>,
    tick: u64,
    monitor: SpecMonitor,
    margins: Margins,
    stats: Vec<AgentStats>,
    /// Per edge: the last tick time at which its error was at or above the tolerance.
    edge_last_above: Vec<Option<f64>>,
    recording: bool,
    rows: Vec<Vec<f64>>,
    /// Largest edge error at every tick (cheap; kept even without recording, for stall detection).
    error_history: Vec<f64>,
    /// Scratch of [`World::step`]: every body's states along the period (agent-major) and the
    /// monitor's candidate lists.
    path: Vec<AgentState>,
    checker: PeriodChecker,
    /// gamma and beta of every agent at the current tick as the in-process controller
    /// evaluated them ([`crate::sim::controls`]), so that the tick's record need not
    /// evaluate the potentials again.
    evaluations: Evaluations,
}

/// gamma and beta of every agent (`None` where its potential is undefined) at one tick.
type TickEvaluations = (u64, Vec<Option<(f64, f64)>>);

#[derive(Debug, Default)]
struct Evaluations(Mutex<Option<TickEvaluations>>);

impl Evaluations {
    fn lock(&self) -> std::sync::MutexGuard<'_, Option<TickEvaluations>> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Clone for Evaluations {
    fn clone(&self) -> Self {
        Evaluations(Mutex::new(self.lock().clone()))
    }
}

/// Number of recorded values per agent in a trajectory row: x(6) v(6) gamma beta u(6).
const PER_AGENT: usize = 20;

impl World {
    /// All bodies at rest at their initial poses (t = 0, tick 0), recording on.
    pub fn new(s: &Scenario) -> World {
        let states: Vec<AgentState> = s
            .agents
            .iter()
            .map(|a| AgentState::at_rest(a.p0, a.q0))
            .collect();
        let mut monitor = SpecMonitor::default();
        let margins = monitor.observe(s, 0.0, &states);
        World {
            scenario: s.clone(),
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
            states,
            tick: 0,
            monitor,
            margins,
            recording: true,
            rows: Vec::new(),
            error_history: Vec::new(),
            path: Vec::new(),
            checker: PeriodChecker::default(),
            evaluations: Evaluations::default(),
        }
    }

    /// The same world started from `states` instead of rest (one per agent, `s.agents` order;
    /// ignored if the count differs): to study one step from any state.
    pub fn with_states(mut self, states: &[AgentState]) -> World {
        if states.len() == self.states.len() {
            self.states = states.to_vec();
            self.monitor = SpecMonitor::default();
            self.margins = self.monitor.observe(&self.scenario, 0.0, &self.states);
        }
        self
    }

    /// Turns the per-tick trajectory recording off (large benchmarks).
    pub fn without_recording(mut self) -> World {
        self.recording = false;
        self
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The current control tick k (the states are those at t_k).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// `t_k = k * control_period`.
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.scenario.control_period
    }

    /// States at t_k, in the order of `scenario.agents` (ascending id).
    pub fn states(&self) -> &[AgentState] {
        &self.states
    }

    /// The states as every agent receives them from the world.
    pub fn observations(&self) -> Vec<Observation> {
        self.scenario
            .agents
            .iter()
            .zip(&self.states)
            .map(|(a, st)| Observation { id: a.id, x: st.x })
            .collect()
    }

    pub fn monitor(&self) -> &SpecMonitor {
        &self.monitor
    }

    /// Margins at the last physics step.
    pub fn margins(&self) -> &Margins {
        &self.margins
    }

    /// gamma and beta of each agent at the last tick.
    pub fn stats(&self) -> &[AgentStats] {
        &self.stats
    }

    /// Hands the world gamma and beta of every agent at the current tick, as the controller
    /// evaluated them on these very states (`None`: potential undefined), so that
    /// [`World::step`] records them instead of evaluating the potentials again.
    pub(crate) fn keep_evaluations(&self, evaluations: Vec<Option<(f64, f64)>>) {
        *self.evaluations.lock() = Some((self.tick, evaluations));
    }

    /// Whether every tick of [0, t_final] was stepped.
    pub fn done(&self) -> bool {
        self.tick >= self.scenario.ticks()
    }

    /// Current error `||x_i - x_j - x_ij,des||` of every formation edge.
    pub fn edge_errors(&self) -> Vec<f64> {
        let s = &self.scenario;
        s.edges
            .iter()
            .map(|e| match (s.index_of(e.i), s.index_of(e.j)) {
                (Some(i), Some(j)) => (self.states[i].x - self.states[j].x - e.x_des).norm(),
                _ => f64::NAN,
            })
            .collect()
    }

    /// Applies the wrenches `u` (one per agent, ascending id) over one control period:
    /// records tick k, integrates the physics substeps with `u` held, checks the specs at every
    /// substep, and advances to tick k + 1.
    pub fn step(&mut self, u: &[Vector6<f64>]) -> Result<(), StepError> {
        let n = self.scenario.agents.len();
        if u.len() != n {
            return Err(StepError::WrongCount {
                expected: n,
                got: u.len(),
            });
        }
        if self.done() {
            return Err(StepError::Finished(self.tick));
        }
        let u = &self.enforce_bounds(u);
        self.observe_tick(Some(u));
        let s = &self.scenario;
        let substeps = s.substeps();
        let h = s.control_period / substeps as f64;
        let t0 = self.time();
        // The bodies do not interact: each is integrated over the whole period on its own,
        // keeping every substep's state, and the monitor then checks the substeps in order.
        let m = substeps as usize;
        self.path.clear();
        if let Some(&first) = self.states.first() {
            self.path.resize(n * m, first);
        }
        let states = &self.states;
        for_each_chunk(&mut self.path, m, |i, out| {
            let mut st = states[i];
            for slot in out {
                st = rk4_step(&s.agents[i], s.gravity, &st, &u[i], h);
                *slot = st;
            }
        });
        let (monitor, margins) = (&mut self.monitor, &mut self.margins);
        self.checker
            .check(s, &self.states, &self.path, m, |sub, now| {
                let t = t0 + (sub + 1) as f64 * h;
                monitor.record(t, &now);
                *margins = now;
            });
        for (i, state) in self.states.iter_mut().enumerate() {
            *state = self.path[i * m + m - 1];
        }
        self.tick += 1;
        if self.done() {
            self.observe_tick(None);
        }
        Ok(())
    }

    /// The wrenches as the actuators deliver them: a force or torque above the body's bound is
    /// clipped to it (in norm, direction kept) and counted. A wrench within the bounds (what the
    /// controllers command) is passed through unchanged, bit for bit.
    fn enforce_bounds(&mut self, u: &[Vector6<f64>]) -> Vec<Vector6<f64>> {
        let clip = |v: nalgebra::Vector3<f64>, bound: Option<f64>| match bound {
            Some(b) if v.norm() > b => (v * (b / v.norm()), true),
            _ => (v, false),
        };
        self.scenario
            .agents
            .iter()
            .zip(u)
            .zip(&mut self.stats)
            .map(|((a, ui), st)| {
                if a.max_force.is_none() && a.max_torque.is_none() {
                    return *ui;
                }
                let (f, cf) = clip(ui.fixed_rows::<3>(0).into_owned(), a.max_force);
                let (t, ct) = clip(ui.fixed_rows::<3>(3).into_owned(), a.max_torque);
                if !(cf || ct) {
                    return *ui;
                }
                st.clipped_ticks += 1;
                Vector6::new(f[0], f[1], f[2], t[0], t[1], t[2])
            })
            .collect()
    }

    /// Evaluates gamma/beta of every agent on the true states, updates the statistics and,
    /// when recording, stores the row of this tick.
    fn observe_tick(&mut self, u: Option<&[Vector6<f64>]>) {
        let s = &self.scenario;
        let t = self.time();
        let kept = match self.evaluations.lock().take() {
            Some((tick, ev)) if tick == self.tick && ev.len() == s.agents.len() => Some(ev),
            _ => None,
        };
        let near = kept
            .is_none()
            .then(|| Candidates::new(s, self.observations()));
        let mut row = Vec::with_capacity(1 + PER_AGENT * s.agents.len() + 5);
        row.push(t);
        for (i, a) in s.agents.iter().enumerate() {
            let x = self.states[i].x;
            let evaluated = match (&kept, &near) {
                (Some(ev), _) => ev[i],
                (None, Some(near)) => control::evaluate(s, a.id, &x, &near.of(i))
                    .ok()
                    .map(|ev| (ev.gamma, ev.beta)),
                (None, None) => unreachable!("either kept or recomputed"),
            };
            let (gamma, beta) = match evaluated {
                Some(gb) => gb,
                None => {
                    let g =
                        potential::gamma(s, a.id, &x, |j| s.index_of(j).map(|k| self.states[k].x));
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
                row.extend(self.states[i].v.iter());
                row.push(gamma);
                row.push(beta);
                match u {
                    Some(u) => row.extend(u[i].iter()),
                    None => row.extend([f64::NAN; 6]),
                }
            }
        }
        let mut max_err: f64 = 0.0;
        for (e, err) in self.edge_errors().into_iter().enumerate() {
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
            let m = &self.margins;
            row.extend([
                m.agent_collision.value,
                m.obstacle_collision.value,
                m.workspace_boundary.value,
                m.connectivity.value,
                m.singularity.value,
            ]);
            self.rows.push(row);
        }
    }

    /// The settling time of each edge: from then on its error stayed below the tolerance
    /// (`None` if it never settled).
    pub fn settling_times(&self) -> Vec<Option<f64>> {
        let end = self.time();
        let dt = self.scenario.control_period;
        self.edge_last_above
            .iter()
            .map(|last| match *last {
                None => Some(0.0),
                Some(t) if t >= end - 1e-9 => None,
                Some(t) => Some(t + dt),
            })
            .collect()
    }

    /// The largest edge error at every tick so far.
    pub fn error_history(&self) -> &[f64] {
        &self.error_history
    }

    /// The run summary (DESIGN.md section 4).
    pub fn summary(&self, meta: RunMeta) -> Summary {
        summary::build(self, meta)
    }

    /// `trajectory.csv`: one row per control tick (and one at t_final): t, then per agent
    /// p, q, v, gamma, beta, u (u empty in the final row), then the five spec margins.
    /// Floats are written in Rust's shortest round-trip form, so the file is exact.
    pub fn trajectory_csv(&self) -> String {
        let s = &self.scenario;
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
