//! What the safety layer did over a run: one record per agent and tick where it changed the
//! wrench or an actuator bound clipped it, the per-agent totals of `summary.json` (`safety`),
//! and `safety.csv`.
//!
//! In-process the simulator fills the log as it runs; distributed, every agent keeps its own and
//! hands it to the world at the end of the run, which merges them ([`SafetyLog::merge`]).

use crate::safety::{Action, Constraint, Outcome};
use crate::scenario::{AgentId, Law, Scenario};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write;

/// One tick of one agent where the layer acted or a bound clipped the nominal wrench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    pub tick: u64,
    pub id: AgentId,
    pub action: Action,
}

impl Record {
    /// The record of `outcome` at `tick`, if there is anything to record.
    pub fn of(tick: u64, id: AgentId, outcome: &Outcome) -> Option<Record> {
        let action = outcome.action;
        (action.acted() || action.saturated).then_some(Record { tick, id, action })
    }

    /// Whether the layer changed the wrench (not only clipped it to a bound).
    pub fn acted(&self) -> bool {
        self.action.acted()
    }
}

/// The records of a run, in (tick, agent id) order once [`SafetyLog::finish`]ed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SafetyLog {
    pub records: Vec<Record>,
    /// Agents whose records are missing (distributed: an agent that never handed in its log).
    pub missing: Vec<AgentId>,
}

impl SafetyLog {
    pub fn push(&mut self, record: Record) {
        self.records.push(record);
    }

    /// Adds another agent's records (any order; call [`SafetyLog::finish`] after the last).
    pub fn merge(&mut self, records: impl IntoIterator<Item = Record>) {
        self.records.extend(records);
    }

    /// Sorts the records by tick, then agent id, and drops exact repeats (a report received
    /// twice).
    pub fn finish(&mut self) {
        self.records.sort_by_key(|r| (r.tick, r.id));
        self.records.dedup();
        self.missing.sort_unstable();
        self.missing.dedup();
    }

    /// The `safety` block of `summary.json`.
    pub fn summary(&self, s: &Scenario) -> SafetySummary {
        let period = s.control_period;
        let mut agents: Vec<AgentSafety> = s
            .agents
            .iter()
            .map(|a| AgentSafety {
                id: a.id,
                reported: !self.missing.contains(&a.id),
                acted_ticks: 0,
                uncertified_ticks: 0,
                saturated_ticks: 0,
                min_lambda_force: 1.0,
                min_lambda_torque: 1.0,
                first_acted_t: None,
                bindings: BTreeMap::new(),
            })
            .collect();
        for r in &self.records {
            let Some(a) = s.index_of(r.id).map(|k| &mut agents[k]) else {
                continue;
            };
            let act = &r.action;
            if act.saturated {
                a.saturated_ticks += 1;
            }
            if !act.acted() {
                continue;
            }
            a.acted_ticks += 1;
            if !act.certified {
                a.uncertified_ticks += 1;
            }
            a.min_lambda_force = a.min_lambda_force.min(act.lambda_force);
            a.min_lambda_torque = a.min_lambda_torque.min(act.lambda_torque);
            let t = r.tick as f64 * period;
            a.first_acted_t = Some(a.first_acted_t.map_or(t, |f: f64| f.min(t)));
            let mut bound = [act.force_binding, act.torque_binding];
            if bound[0] == bound[1] {
                bound[1] = None;
            }
            for c in bound.into_iter().flatten() {
                *a.bindings.entry(c.key()).or_insert(0) += 1;
            }
        }
        let total = |f: fn(&AgentSafety) -> u64| agents.iter().map(f).sum();
        SafetySummary {
            law: s.law.as_str().to_string(),
            complete: self.missing.is_empty(),
            acted_ticks: total(|a| a.acted_ticks),
            uncertified_ticks: total(|a| a.uncertified_ticks),
            saturated_ticks: total(|a| a.saturated_ticks),
            agents,
        }
    }

    /// `safety.csv`: one row per record (t, tick, agent, lambda_force, lambda_torque,
    /// force_binding, torque_binding, certified, saturated). Floats in shortest round-trip form.
    pub fn csv(&self, s: &Scenario) -> String {
        let mut out = String::from(
            "t,tick,agent,lambda_force,lambda_torque,force_binding,torque_binding,certified,saturated\n",
        );
        let key = |c: Option<Constraint>| c.map_or(String::new(), |c| c.key());
        for r in &self.records {
            let a = &r.action;
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{}",
                r.tick as f64 * s.control_period,
                r.tick,
                r.id,
                a.lambda_force,
                a.lambda_torque,
                key(a.force_binding),
                key(a.torque_binding),
                a.certified,
                a.saturated
            );
        }
        out
    }
}

/// `summary.json`'s `safety`: what the layer did, per agent and in all.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SafetySummary {
    /// `safe` (the layer on) or `paper` (Theorem 1 as printed; only the bounds clip).
    pub law: String,
    /// False when some agent's records never arrived (distributed).
    pub complete: bool,
    /// Agent-ticks where the layer changed the wrench.
    pub acted_ticks: u64,
    /// Agent-ticks it could not certify (a margin already used up when the step began): the
    /// agent braked.
    pub uncertified_ticks: u64,
    /// Agent-ticks where an actuator bound clipped the nominal wrench.
    pub saturated_ticks: u64,
    pub agents: Vec<AgentSafety>,
}

/// One agent's part of [`SafetySummary`].
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AgentSafety {
    pub id: AgentId,
    /// Whether this agent's records are in (distributed runs).
    pub reported: bool,
    pub acted_ticks: u64,
    pub uncertified_ticks: u64,
    pub saturated_ticks: u64,
    /// Smallest share of the nominal force kept (1: never changed).
    pub min_lambda_force: f64,
    pub min_lambda_torque: f64,
    /// When the layer first acted [s].
    pub first_acted_t: Option<f64>,
    /// How often each constraint limited the wrench (`agent_3`, `obstacle_1`, `boundary`,
    /// `edge_2`, `reach`, `pitch`, `undefined`).
    pub bindings: BTreeMap<String, u64>,
}

impl SafetySummary {
    /// The lines of the human table.
    pub fn table(&self, o: &mut String) {
        if self.law == Law::Paper.as_str() {
            let _ = writeln!(
                o,
                "\n  safety layer: off (law paper: Theorem 1 exactly as printed){}",
                if self.saturated_ticks > 0 {
                    format!(
                        "; actuator bounds clipped the wrench on {} agent-ticks",
                        self.saturated_ticks
                    )
                } else {
                    String::new()
                }
            );
            return;
        }
        if self.acted_ticks == 0 {
            let _ = writeln!(
                o,
                "\n  safety layer: on, never acted (every held step of the nominal law was certified safe)"
            );
        } else {
            let _ = writeln!(
                o,
                "\n  safety layer: acted on {} agent-ticks\n  agent   ticks   min lambda f/tau   first at   limited by",
                self.acted_ticks
            );
            for a in self.agents.iter().filter(|a| a.acted_ticks > 0) {
                let mut by: Vec<(&String, &u64)> = a.bindings.iter().collect();
                by.sort_by(|x, y| y.1.cmp(x.1).then(x.0.cmp(y.0)));
                let by: Vec<String> = by.iter().take(3).map(|(k, n)| format!("{k} {n}")).collect();
                let _ = writeln!(
                    o,
                    "  {:>5}   {:>5}   {:>7.3} / {:<7.3}   {:>6.2} s   {}",
                    a.id,
                    a.acted_ticks,
                    a.min_lambda_force,
                    a.min_lambda_torque,
                    a.first_acted_t.unwrap_or(f64::NAN),
                    by.join(", ")
                );
            }
        }
        if self.saturated_ticks > 0 {
            let _ = writeln!(
                o,
                "  actuator bounds clipped the nominal wrench on {} agent-ticks",
                self.saturated_ticks
            );
        }
        if self.uncertified_ticks > 0 {
            let who: Vec<String> = self
                .agents
                .iter()
                .filter(|a| a.uncertified_ticks > 0)
                .map(|a| format!("{} ({} ticks)", a.id, a.uncertified_ticks))
                .collect();
            let _ = writeln!(
                o,
                "  !! the layer could NOT certify {} agent-ticks (a margin was already used up; the agent braked): agents {}",
                self.uncertified_ticks,
                who.join(", ")
            );
        }
        if !self.complete {
            let who: Vec<String> = self
                .agents
                .iter()
                .filter(|a| !a.reported)
                .map(|a| a.id.to_string())
                .collect();
            let _ = writeln!(
                o,
                "  !! the layer's records of agents {} never arrived: their counts above are unknown",
                who.join(", ")
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::lattice;

    fn record(tick: u64, id: AgentId, lambda: f64, certified: bool, saturated: bool) -> Record {
        Record {
            tick,
            id,
            action: Action {
                lambda_force: lambda,
                force_binding: Some(Constraint::Agent(2)),
                certified,
                saturated,
                ..Action::NONE
            },
        }
    }

    /// Merged reports in any order, a repeated one, a missing agent: the totals per agent, the
    /// first time, the bindings, and the table's warnings.
    #[test]
    fn summary_counts_per_agent_and_says_what_is_missing() {
        let s = lattice(3, 1);
        let mut log = SafetyLog::default();
        log.merge([
            record(5, 2, 0.5, true, false),
            record(3, 2, 0.2, false, false),
        ]);
        log.merge([
            record(4, 1, 1.0, true, true),
            record(5, 2, 0.5, true, false),
        ]);
        log.missing.push(3);
        log.finish();
        assert_eq!(log.records.len(), 3, "the repeat is dropped");
        assert_eq!(log.records[0].tick, 3);
        let sum = log.summary(&s);
        assert_eq!(
            (sum.acted_ticks, sum.uncertified_ticks, sum.saturated_ticks),
            (2, 1, 1)
        );
        assert!(!sum.complete);
        let a2 = &sum.agents[1];
        assert_eq!((a2.acted_ticks, a2.uncertified_ticks), (2, 1));
        assert_eq!(a2.min_lambda_force, 0.2);
        assert!((a2.first_acted_t.unwrap() - 0.03).abs() < 1e-12);
        assert_eq!(a2.bindings.get("agent_2"), Some(&2));
        assert_eq!(sum.agents[0].acted_ticks, 0, "clipping alone is not acting");
        assert!(!sum.agents[2].reported);
        let mut table = String::new();
        sum.table(&mut table);
        assert!(table.contains("could NOT certify 1 agent-ticks"), "{table}");
        assert!(table.contains("agents 3 never arrived"), "{table}");
        let csv = log.csv(&s);
        assert_eq!(csv.lines().count(), 4);
        assert!(csv
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("0.03,3,2,0.2,1,agent_2,,false,false"));
    }

    /// The first obstacle is `obstacle_1` in safety.csv and in the summary's bindings.
    #[test]
    fn the_first_obstacle_is_obstacle_1() {
        let s = lattice(3, 1);
        let mut log = SafetyLog::default();
        let mut r = record(2, 1, 0.5, true, false);
        r.action.force_binding = Some(Constraint::Obstacle(0));
        log.merge([r]);
        log.finish();
        let csv = log.csv(&s);
        assert_eq!(
            csv.lines().nth(1),
            Some("0.02,2,1,0.5,1,obstacle_1,,true,false")
        );
        let sum = log.summary(&s);
        assert_eq!(sum.agents[0].bindings.get("obstacle_1"), Some(&1));
        assert_eq!(sum.agents[0].bindings.len(), 1);
    }
}
