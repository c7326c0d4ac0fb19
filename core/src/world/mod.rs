//! The world: every rigid body, integrated over one control period per tick with the wrenches
//! held (zero-order hold), the spec monitor run at every physics step, and a recorder.
//! The in-process simulator and the distributed `world_node` both drive this object.
//!
//! It is three parts: the [`Plant`] (states, actuator bounds, RK4), the spec monitor (margins at
//! every physics step) and the [`Recorder`] (gamma/beta, statistics, settling, the trajectory).

mod plant;
mod recorder;

pub use plant::Plant;
pub use recorder::Recorder;

use crate::control::Observation;
use crate::monitor::{Margins, PeriodChecker, SpecMonitor};
use crate::scenario::Scenario;
use crate::state::AgentState;
use nalgebra::Vector6;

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

/// gamma and beta of every agent at one tick (`s.agents` order; `None` where its potential is
/// undefined), as the controllers evaluated them.
pub type Potentials = Vec<Option<(f64, f64)>>;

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

/// A mismatch between the wrenches (or observed states) handed to the world and the scenario.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("expected {expected} wrenches (one per agent), got {got}")]
    WrongCount { expected: usize, got: usize },
    #[error("the run is over: all {0} ticks were stepped")]
    Finished(u64),
    #[error("expected {expected} states (one per agent), got {got}")]
    WrongStateCount { expected: usize, got: usize },
    #[error("tick {got} is not after tick {now}, or past the run's last tick {last}")]
    TickOutOfOrder { now: u64, got: u64, last: u64 },
}

/// Rigid bodies + spec monitor + recorder.
#[derive(Debug, Clone)]
pub struct World {
    scenario: Scenario,
    plant: Plant,
    monitor: SpecMonitor,
    margins: Margins,
    /// Scratch of the monitor's per-period check (candidate lists).
    checker: PeriodChecker,
    recorder: Recorder,
}

/// The states as every agent receives them from the world (`s.agents` order).
pub fn observations(s: &Scenario, states: &[AgentState]) -> Vec<Observation> {
    s.agents
        .iter()
        .zip(states)
        .map(|(a, st)| Observation { id: a.id, x: st.x })
        .collect()
}

/// Error `||x_i - x_j - x_ij,des||` of every formation edge at `states` (NaN for an edge whose
/// agent is missing).
pub fn edge_errors(s: &Scenario, states: &[AgentState]) -> Vec<f64> {
    s.edges
        .iter()
        .map(|e| match (s.index_of(e.i), s.index_of(e.j)) {
            (Some(i), Some(j)) => (states[i].x - states[j].x - e.x_des).norm(),
            _ => f64::NAN,
        })
        .collect()
}

impl World {
    /// All bodies at rest at their initial poses (t = 0, tick 0), recording on.
    pub fn new(s: &Scenario) -> World {
        let plant = Plant::new(s);
        let mut monitor = SpecMonitor::default();
        let margins = monitor.observe(s, 0.0, &plant.states);
        World {
            scenario: s.clone(),
            plant,
            monitor,
            margins,
            checker: PeriodChecker::default(),
            recorder: Recorder::new(s),
        }
    }

    /// The same world started from `states` instead of rest (one per agent, `s.agents` order;
    /// ignored if the count differs): to study one step from any state.
    pub fn with_states(mut self, states: &[AgentState]) -> World {
        if states.len() == self.plant.states.len() {
            self.plant.states = states.to_vec();
            self.monitor = SpecMonitor::default();
            self.margins = self
                .monitor
                .observe(&self.scenario, 0.0, &self.plant.states);
        }
        self
    }

    /// Turns the per-tick trajectory recording off (large benchmarks).
    pub fn without_recording(mut self) -> World {
        self.recorder.recording = false;
        self
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The current control tick k (the states are those at t_k).
    pub fn tick(&self) -> u64 {
        self.plant.tick
    }

    /// `t_k = k * control_period`.
    pub fn time(&self) -> f64 {
        self.plant.tick as f64 * self.scenario.control_period
    }

    /// States at t_k, in the order of `scenario.agents` (ascending id).
    pub fn states(&self) -> &[AgentState] {
        &self.plant.states
    }

    /// The states as every agent receives them from the world.
    pub fn observations(&self) -> Vec<Observation> {
        observations(&self.scenario, &self.plant.states)
    }

    pub fn monitor(&self) -> &SpecMonitor {
        &self.monitor
    }

    /// Margins at the last physics step.
    pub fn margins(&self) -> &Margins {
        &self.margins
    }

    /// gamma and beta of each agent at the last tick, and the run's per-agent statistics.
    pub fn stats(&self) -> &[AgentStats] {
        &self.recorder.stats
    }

    /// Whether every tick of [0, t_final] was stepped.
    pub fn done(&self) -> bool {
        self.plant.tick >= self.scenario.ticks()
    }

    /// Current error `||x_i - x_j - x_ij,des||` of every formation edge.
    pub fn edge_errors(&self) -> Vec<f64> {
        edge_errors(&self.scenario, &self.plant.states)
    }

    /// Applies the wrenches `u` (one per agent, ascending id) over one control period:
    /// records tick k, integrates the physics substeps with `u` held, checks the specs at every
    /// substep, and advances to tick k + 1.
    pub fn step(&mut self, u: &[Vector6<f64>]) -> Result<(), StepError> {
        self.advance(u, None)
    }

    /// [`World::step`], recording the gamma and beta the controllers evaluated on these very
    /// states (`potentials`, one per agent) instead of evaluating the potentials again. The
    /// in-process simulator passes what [`crate::sim::Agents::controls`] computed.
    pub fn step_with(
        &mut self,
        u: &[Vector6<f64>],
        potentials: &Potentials,
    ) -> Result<(), StepError> {
        self.advance(u, Some(potentials))
    }

    fn advance(
        &mut self,
        u: &[Vector6<f64>],
        potentials: Option<&Potentials>,
    ) -> Result<(), StepError> {
        let n = self.scenario.agents.len();
        if u.len() != n {
            return Err(StepError::WrongCount {
                expected: n,
                got: u.len(),
            });
        }
        if self.done() {
            return Err(StepError::Finished(self.plant.tick));
        }
        let s = &self.scenario;
        let u = &self.plant.deliver(s, u);
        for (st, &c) in self.recorder.stats.iter_mut().zip(&self.plant.clipped) {
            st.clipped_ticks = c;
        }
        let t0 = self.time();
        self.recorder.observe(
            s,
            t0,
            &self.plant.states,
            potentials,
            Some(u),
            &self.margins,
        );
        let h = s.control_period / s.substeps() as f64;
        let (monitor, margins, checker) = (&mut self.monitor, &mut self.margins, &mut self.checker);
        self.plant.step(s, u, |start, path, m| {
            checker.check(s, start, path, m, |sub, now| {
                monitor.record(t0 + (sub + 1) as f64 * h, &now);
                *margins = now;
            });
        });
        if self.done() {
            let t = self.time();
            self.recorder
                .observe(s, t, &self.plant.states, None, None, &self.margins);
        }
        Ok(())
    }

    /// The first states a plant outside this world reports (another simulator, real robots:
    /// `monitor_node`), at tick `k` (0 unless the observer joined late: the trajectory then
    /// starts there): they replace the initial states, and the specs are checked there.
    pub fn observe_start(&mut self, k: u64, states: &[AgentState]) -> Result<(), StepError> {
        self.check_observed(states, None)?;
        let last = self.scenario.ticks();
        if k > last {
            return Err(StepError::TickOutOfOrder {
                now: 0,
                got: k,
                last,
            });
        }
        self.plant.states = states.to_vec();
        self.plant.tick = k;
        self.monitor = SpecMonitor::default();
        self.after_observed();
        Ok(())
    }

    /// The states of tick `k` as the outside plant reports them, instead of a step of this
    /// world's own plant ([`World::observe_start`] first). The tick held so far is recorded
    /// with `u`, the wrenches applied over it (if known), then the world moves to tick `k`
    /// with `states` and checks the specs there. Ticks may be skipped (a lost sample: the
    /// trajectory has no row for them). The specs are checked at the observed states only:
    /// what happens between two samples, which the world's own monitor sees at every physics
    /// step, is not seen.
    pub fn observe_tick(
        &mut self,
        k: u64,
        states: &[AgentState],
        u: Option<&[Vector6<f64>]>,
    ) -> Result<(), StepError> {
        self.check_observed(states, u)?;
        let (now, last) = (self.plant.tick, self.scenario.ticks());
        if k <= now || k > last {
            return Err(StepError::TickOutOfOrder { now, got: k, last });
        }
        let t0 = self.time();
        self.recorder.observe(
            &self.scenario,
            t0,
            &self.plant.states,
            None,
            u,
            &self.margins,
        );
        self.plant.states = states.to_vec();
        self.plant.tick = k;
        self.after_observed();
        Ok(())
    }

    fn check_observed(
        &self,
        states: &[AgentState],
        u: Option<&[Vector6<f64>]>,
    ) -> Result<(), StepError> {
        let n = self.scenario.agents.len();
        if states.len() != n {
            return Err(StepError::WrongStateCount {
                expected: n,
                got: states.len(),
            });
        }
        match u {
            Some(u) if u.len() != n => Err(StepError::WrongCount {
                expected: n,
                got: u.len(),
            }),
            _ => Ok(()),
        }
    }

    /// The specs at the observed states; at the run's end, its final row.
    fn after_observed(&mut self) {
        let (s, t) = (
            &self.scenario,
            self.plant.tick as f64 * self.scenario.control_period,
        );
        self.margins = self.monitor.observe(s, t, &self.plant.states);
        if self.done() {
            self.recorder
                .observe(s, t, &self.plant.states, None, None, &self.margins);
        }
    }

    /// The settling time of each edge: from then on its error stayed below the tolerance
    /// (`None` if it never settled).
    pub fn settling_times(&self) -> Vec<Option<f64>> {
        self.recorder
            .settling_times(self.time(), self.scenario.control_period)
    }

    /// The largest edge error at every tick so far.
    pub fn error_history(&self) -> &[f64] {
        &self.recorder.error_history
    }

    /// `trajectory.csv`: one row per control tick (and one at t_final): t, then per agent
    /// p, q, v, gamma, beta, u (u empty in the final row), then the five spec margins.
    /// Floats are written in Rust's shortest round-trip form, so the file is exact.
    pub fn trajectory_csv(&self) -> String {
        self.recorder.trajectory_csv(&self.scenario)
    }
}
