//! The run summary: `summary.json` (the contract of DESIGN.md section 4, other tools read these
//! keys) and the human table printed at the end of a run.

use crate::monitor::Spec;
use crate::safety_log::SafetySummary;
use crate::scenario::AgentId;
use crate::world::World;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

pub use crate::run::RunMeta;
use crate::run::{ClockMode, Mode};

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub mode: Mode,
    pub clock: ClockMode,
    pub t_final: f64,
    pub ticks: u64,
    pub wall_s: f64,
    pub processes: u32,
    pub all_specs_held: bool,
    pub specs: Specs,
    pub edges: Vec<EdgeSummary>,
    pub agents: Vec<AgentSummary>,
    /// First violation of each spec, in time order (empty when all held).
    pub violations: Vec<ViolationSummary>,
    /// Set when the formation did not converge: why (a stall in a local minimum, or still moving).
    pub convergence: Convergence,
    /// Distributed runs: what went wrong on the wire and with the processes (absent in-process).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub faults: Option<Faults>,
    /// What the sampled-data safety layer did (absent when the run did not say).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub safety: Option<SafetySummary>,
    /// A run judged from the bodies' published states by `monitor_node` (absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub observed: Option<Observed>,
}

/// What `monitor_node` saw of a run it judged from the outside, and what it could not use.
/// Its specs are checked at the control ticks only (not between them, as the world's own
/// monitor does at every physics step).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Observed {
    /// The topics judged: `odometry` (`nav_msgs/Odometry` per body).
    pub source: String,
    /// Samples turned into states.
    pub samples: u64,
    /// Samples refused: a stamp not after the body's last one, a NaN or infinite number, a
    /// quaternion far from unit length, a stamp outside the run.
    pub refused_stale: u64,
    pub refused_not_finite: u64,
    pub refused_not_unit: u64,
    pub outside_the_run: u64,
    /// Ticks without a complete set of states (no row in `trajectory.csv`).
    pub missing_ticks: u64,
    /// Judged ticks without every agent's wrench (empty `u` columns).
    pub ticks_without_u: u64,
    /// Whether the run's last tick was judged.
    pub complete: bool,
}

/// What the world node saw go wrong during a distributed run (docs/faults.md).
#[derive(Debug, Clone, Default, Serialize)]
pub struct Faults {
    /// An agent counted lost (no valid u_i in time, or it reported FAILED, or it left the DDS
    /// graph): its body was held on the fail-safe wrench from then on, until it rejoined.
    pub lost: Vec<FaultEvent>,
    /// A lost agent's controller back in the loop (a restarted process, or a late one).
    pub rejoined: Vec<FaultEvent>,
    /// Per agent, the control ticks its body spent on the fail-safe wrench.
    pub fail_safe_ticks: Vec<AgentCount>,
    /// Wrench samples rejected by kind: `non_finite`, `over_bound`, `foreign_writer`,
    /// `stale_tick`, `future_tick`, `bad_stamp`. Never integrated.
    pub rejected_wrenches: BTreeMap<String, u64>,
    /// Processes seen publishing an agent's wrench beside the accepted one.
    pub duplicate_controllers: Vec<Duplicate>,
    /// The actuator bound in force: a wrench with a component above it is rejected [N, N m].
    pub max_wrench: f64,
}

impl Faults {
    /// True when nothing at all went wrong.
    pub fn is_clean(&self) -> bool {
        self.lost.is_empty()
            && self.rejoined.is_empty()
            && self.fail_safe_ticks.iter().all(|c| c.ticks == 0)
            && self.rejected_wrenches.values().all(|c| *c == 0)
            && self.duplicate_controllers.is_empty()
    }
}

/// One agent's fault event at a tick.
#[derive(Debug, Clone, Serialize)]
pub struct FaultEvent {
    pub id: AgentId,
    pub tick: u64,
    pub t: f64,
    pub reason: String,
}

/// A per-agent count.
#[derive(Debug, Clone, Serialize)]
pub struct AgentCount {
    pub id: AgentId,
    pub ticks: u64,
}

/// A second process publishing an agent's wrench.
#[derive(Debug, Clone, Serialize)]
pub struct Duplicate {
    pub id: AgentId,
    /// DDS GUID prefix (hex) of the rejected process.
    pub participant: String,
    pub tick: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Specs {
    pub formation: FormationSpec,
    pub agent_collision: MarginSpec,
    pub obstacle_collision: MarginSpec,
    pub workspace_boundary: MarginSpec,
    pub connectivity: MarginSpec,
    pub singularity: SingularitySpec,
}

#[derive(Debug, Clone, Serialize)]
pub struct FormationSpec {
    pub held: bool,
    pub max_final_error: f64,
    pub tolerance: f64,
}

/// A spec judged by a margin that must stay positive. `min_margin` is null in JSON when there
/// is nothing to measure (e.g. no obstacles).
#[derive(Debug, Clone, Serialize)]
pub struct MarginSpec {
    pub held: bool,
    pub min_margin: Option<f64>,
    /// What attained the minimum, and when.
    pub at: String,
    pub t: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct SingularitySpec {
    pub held: bool,
    pub max_abs_theta: f64,
    pub at: String,
    pub t: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct EdgeSummary {
    pub i: u32,
    pub j: u32,
    pub final_error: f64,
    /// Time after which the error stayed below the tolerance; null if it never settled.
    pub settling_time: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct AgentSummary {
    pub id: u32,
    pub final_gamma: f64,
    pub min_beta: f64,
    pub max_control_norm: f64,
    pub final_speed: f64,
    /// Ticks at which the world clipped this agent's wrench to its actuator bounds.
    pub actuator_clipped_ticks: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ViolationSummary {
    pub spec: String,
    pub t: f64,
    pub margin: f64,
    pub at: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Convergence {
    pub converged: bool,
    /// "converged", "stalled" (velocity ~ 0 with an edge error above the tolerance: a local
    /// minimum of the potential) or "not_settled" (still moving at t_final).
    pub status: String,
    pub message: String,
    pub max_final_speed: f64,
}

/// Below this speed [m/s or rad/s] at t_final an unconverged formation counts as stalled.
pub const STALL_SPEED: f64 = 1e-3;

impl Summary {
    /// The summary of the run `w` (at its end), made as `meta` says.
    pub fn of(w: &World, meta: RunMeta) -> Summary {
        build(w, meta)
    }
}

fn build(w: &World, meta: RunMeta) -> Summary {
    let s = w.scenario();
    let errors = w.edge_errors();
    let settling = w.settling_times();
    // `f64::max` skips NaN: an edge that diverged makes the maximum NaN (null in
    // summary.json), never the largest of the edges that stayed finite.
    let max_final_error = if errors.iter().any(|e| e.is_nan()) {
        f64::NAN
    } else {
        errors.iter().cloned().fold(0.0, f64::max)
    };
    let formation_held = errors.iter().all(|e| *e < s.tolerance);
    let mon = w.monitor();
    let margin_spec = |spec: Spec| {
        let m = mon.worst.get(spec);
        let k = Spec::ALL.iter().position(|x| *x == spec).unwrap_or(0);
        MarginSpec {
            held: mon.held(spec),
            min_margin: if m.value.is_infinite() {
                None
            } else {
                Some(m.value)
            },
            at: m.at.clone(),
            t: mon.worst_t[k],
        }
    };
    let sing = margin_spec(Spec::Singularity);
    let specs = Specs {
        formation: FormationSpec {
            held: formation_held,
            max_final_error,
            tolerance: s.tolerance,
        },
        agent_collision: margin_spec(Spec::AgentCollision),
        obstacle_collision: margin_spec(Spec::ObstacleCollision),
        workspace_boundary: margin_spec(Spec::WorkspaceBoundary),
        connectivity: margin_spec(Spec::Connectivity),
        singularity: SingularitySpec {
            held: sing.held,
            max_abs_theta: std::f64::consts::FRAC_PI_2 - sing.min_margin.unwrap_or(f64::NAN),
            at: sing.at,
            t: sing.t,
        },
    };
    let all_safe = Spec::ALL.iter().all(|k| mon.held(*k));
    let all_specs_held = formation_held && all_safe;
    let agents: Vec<AgentSummary> = s
        .agents
        .iter()
        .zip(w.stats())
        .zip(w.states())
        .map(|((a, st), x)| AgentSummary {
            id: a.id,
            final_gamma: st.gamma,
            min_beta: st.min_beta,
            max_control_norm: st.max_control_norm,
            final_speed: x.v.norm(),
            actuator_clipped_ticks: st.clipped_ticks,
        })
        .collect();
    let max_final_speed = agents.iter().map(|a| a.final_speed).fold(0.0, f64::max);
    let convergence = convergence(
        w,
        formation_held,
        max_final_error,
        max_final_speed,
        all_safe,
    );
    Summary {
        scenario: s.name.clone(),
        mode: meta.mode,
        clock: meta.clock,
        t_final: s.t_final,
        ticks: w.tick(),
        wall_s: meta.wall_s,
        processes: meta.processes,
        all_specs_held,
        specs,
        edges: s
            .edges
            .iter()
            .zip(errors.iter().zip(settling))
            .map(|(e, (err, st))| EdgeSummary {
                i: e.i,
                j: e.j,
                final_error: *err,
                settling_time: st,
            })
            .collect(),
        agents,
        violations: mon
            .violations
            .iter()
            .map(|v| ViolationSummary {
                spec: v.spec.key().into(),
                t: v.t,
                margin: v.margin,
                at: v.at.clone(),
            })
            .collect(),
        convergence,
        faults: None,
        safety: None,
        observed: None,
    }
}

/// Over the last fifth of the run the largest edge error must fall by at least this factor,
/// else an unconverged run counts as stalled.
pub const STALL_PROGRESS: f64 = 0.95;

/// Classifies an unconverged run: a stall (at rest, or the error no longer decreasing: a local
/// minimum of the potential or an infeasible formation) or simply not settled yet.
fn convergence(
    w: &World,
    formation_held: bool,
    max_final_error: f64,
    max_final_speed: f64,
    all_safe: bool,
) -> Convergence {
    let s = w.scenario();
    classify(&Ending {
        tolerance: s.tolerance,
        t_final: s.t_final,
        error_history: w.error_history(),
        formation_held,
        max_final_error,
        max_final_speed,
        all_safe,
    })
}

/// How a run ended, as [`classify`] needs it.
#[derive(Debug, Clone, Copy)]
pub struct Ending<'a> {
    pub tolerance: f64,
    pub t_final: f64,
    /// The largest edge error at every control tick.
    pub error_history: &'a [f64],
    pub formation_held: bool,
    pub max_final_error: f64,
    pub max_final_speed: f64,
    pub all_safe: bool,
}

/// Converged, stalled (at rest, or the largest edge error shrinking by less than
/// [`STALL_PROGRESS`] over the last fifth of the run) or not settled (still improving).
pub fn classify(e: &Ending<'_>) -> Convergence {
    let (tol, t_final) = (e.tolerance, e.t_final);
    let (max_final_error, max_final_speed) = (e.max_final_error, e.max_final_speed);
    let make = |converged: bool, status: &str, message: String| Convergence {
        converged,
        status: status.into(),
        message,
        max_final_speed,
    };
    if e.formation_held {
        return make(true, "converged", format!("every edge error below {tol:e}"));
    }
    let after = if e.all_safe {
        String::new()
    } else {
        " after a safety spec was violated".to_string()
    };
    let h = e.error_history;
    let earlier = h
        .len()
        .checked_sub(h.len() / 5 + 1)
        .and_then(|k| h.get(k))
        .copied()
        .unwrap_or(f64::NAN);
    let stalled_by_progress = max_final_error > STALL_PROGRESS * earlier;
    if max_final_speed < STALL_SPEED || stalled_by_progress {
        let why = if max_final_speed < STALL_SPEED {
            format!("the bodies are at rest (max speed {max_final_speed:.2e})")
        } else {
            format!(
                "the largest edge error went only from {earlier:.3e} to {max_final_error:.3e} over \
                 the last fifth of the run"
            )
        };
        make(
            false,
            "stalled",
            format!(
                "STALLED{after}: {why}, edge error {max_final_error:.3e} > {tol:e}: a local \
                 minimum of the potential, or an infeasible formation"
            ),
        )
    } else {
        make(
            false,
            "not_settled",
            format!(
                "NOT CONVERGED by t = {t_final} s{after}: max edge error {max_final_error:.3e} > \
                 {tol:e} and still decreasing (from {earlier:.3e}); a longer t_final may converge"
            ),
        )
    }
}

impl Faults {
    fn table(&self, o: &mut String) {
        let _ = writeln!(o, "\n  faults (docs/faults.md)");
        for e in &self.lost {
            let _ = writeln!(
                o,
                "  !! /agent_{} LOST at tick {} (t = {:.2} s): {}; its body held on the fail-safe wrench",
                e.id, e.tick, e.t, e.reason
            );
        }
        for e in &self.rejoined {
            let _ = writeln!(
                o,
                "  /agent_{} rejoined at tick {} (t = {:.2} s): {}",
                e.id, e.tick, e.t, e.reason
            );
        }
        for c in self.fail_safe_ticks.iter().filter(|c| c.ticks > 0) {
            let _ = writeln!(
                o,
                "  /agent_{}: {} ticks on the fail-safe wrench",
                c.id, c.ticks
            );
        }
        for (kind, n) in self.rejected_wrenches.iter().filter(|(_, n)| **n > 0) {
            let _ = writeln!(
                o,
                "  !! {n} wrench message(s) rejected: {kind} (bound {:e})",
                self.max_wrench
            );
        }
        for d in &self.duplicate_controllers {
            let _ = writeln!(
                o,
                "  !! two processes claim /agent_{}: participant {} rejected (first seen at tick {})",
                d.id, d.participant, d.tick
            );
        }
    }
}

impl Summary {
    pub fn to_json_pretty(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }

    /// The human table printed at the end of a run.
    pub fn table(&self) -> String {
        let mut o = String::new();
        let ok = |h: bool| if h { "held" } else { "VIOLATED" };
        let _ = writeln!(
            o,
            "scenario {} ({}, {}): {} ticks to t = {} s in {:.2} s wall, {} process(es)",
            self.scenario,
            self.mode,
            self.clock,
            self.ticks,
            self.t_final,
            self.wall_s,
            self.processes
        );
        let _ = writeln!(o, "\n  edge    final error   settling time");
        for e in &self.edges {
            let st = e
                .settling_time
                .map_or("never".to_string(), |t| format!("{t:.2} s"));
            let _ = writeln!(
                o,
                "  {:>2}-{:<2}   {:>11.3e}   {st:>13}",
                e.i, e.j, e.final_error
            );
        }
        let _ = writeln!(o, "\n  agent   final gamma     min beta     max |u|");
        for a in &self.agents {
            let _ = writeln!(
                o,
                "  {:>5}   {:>11.3e}   {:>10.3e}   {:>9.1}",
                a.id, a.final_gamma, a.min_beta, a.max_control_norm
            );
        }
        let sp = &self.specs;
        let _ = writeln!(o, "\n  spec                  margin        status");
        let _ = writeln!(
            o,
            "  formation             {:>10.3e}    {} (max final edge error, tolerance {:e})",
            sp.formation.max_final_error,
            ok(sp.formation.held),
            sp.formation.tolerance
        );
        for (name, m) in [
            ("agent_collision", &sp.agent_collision),
            ("obstacle_collision", &sp.obstacle_collision),
            ("workspace_boundary", &sp.workspace_boundary),
            ("connectivity", &sp.connectivity),
        ] {
            let v = m.min_margin.map_or("-".to_string(), |v| format!("{v:.4}"));
            let _ = writeln!(
                o,
                "  {name:<20}  {v:>10}    {} (min at t = {:.2} s, {})",
                ok(m.held),
                m.t,
                m.at
            );
        }
        let _ = writeln!(
            o,
            "  singularity           {:>10.4}    {} (this is max |theta| [rad], must stay < pi/2; at t = {:.2} s, {})",
            sp.singularity.max_abs_theta,
            ok(sp.singularity.held),
            sp.singularity.t,
            sp.singularity.at
        );
        for v in &self.violations {
            let _ = writeln!(
                o,
                "  !! {} VIOLATED at t = {:.4} s: {} (margin {:.6})",
                v.spec, v.t, v.at, v.margin
            );
        }
        if !self.convergence.converged {
            let _ = writeln!(o, "  !! {}", self.convergence.message);
        }
        if let Some(safety) = &self.safety {
            safety.table(&mut o);
        }
        for a in self.agents.iter().filter(|a| a.actuator_clipped_ticks > 0) {
            let _ = writeln!(
                o,
                "  !! the world clipped agent {}'s wrench to its actuator bounds on {} ticks (its controller commanded more than the body can give)",
                a.id, a.actuator_clipped_ticks
            );
        }
        if let Some(f) = self.faults.as_ref().filter(|f| !f.is_clean()) {
            f.table(&mut o);
        }
        let _ = writeln!(
            o,
            "\n{}",
            if self.all_specs_held {
                "ALL SIX SPECS HELD"
            } else {
                "SPECS VIOLATED: see above"
            }
        );
        o
    }
}
