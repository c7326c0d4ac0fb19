//! One agent's side of the run without the middleware: its scenario, its controller, what it
//! accepts from the wire ([`Inbox`]) and what it did (safety records, counters). The tick
//! protocols ([`crate::protocol`]) drive it; it computes, it does not send.

use crate::inbox::{self, Inbox};
use crate::protocol::Abort;
use formation_core::control::{self, Gradient, GradientTerm, Observation};
use formation_core::controller::Controller;
use formation_core::exchange;
use formation_core::safety::{Limits, Neighbour};
use formation_core::safety_log::Record;
use formation_core::{AgentId, Scenario};
use formation_msgs::formation_msgs::{AgentState as StateMsg, GradientTerms};
use log::{info, warn};
use nalgebra::Vector6;
use ros_shell::convert as cv;
use ros_shell::stats::Phases;
use ros_shell::{hex, GuidPrefix, TickClock};
use std::collections::BTreeSet;
use std::time::{Duration, Instant};

/// What an agent computed from a complete set of states of tick k: its own terms, to send.
#[derive(Debug, Clone)]
pub struct Started {
    /// Every term this agent computed (target = itself or an agent it senses).
    pub own: Vec<GradientTerm>,
    /// The potential is undefined (or a state was not finite): the fail-safe wrench, no terms.
    pub failed: bool,
    /// Whose terms belong to this tick's sum (they sense me, and are active).
    pub senders: Vec<AgentId>,
    /// Per agent of my audience (index in `s.agents`): its terms, even when empty.
    pub to: Vec<(usize, GradientTerms)>,
    /// All my terms in one message, for tools and the recorder.
    pub all: GradientTerms,
    /// The agents near enough to keep a line to ([`exchange::contacts`]).
    pub contacts: Vec<usize>,
}

/// One agent: its model, its controller and its bookkeeping.
pub struct Agent {
    pub s: Scenario,
    pub clock: TickClock,
    pub me: AgentId,
    /// My index in `s.agents`.
    pub idx: usize,
    pub ids: Vec<AgentId>,
    /// Every other agent's id.
    pub others: Vec<AgentId>,
    /// The node's name (`/agent_<id>`), for the log.
    pub name: String,
    /// This process's DDS participant: what the world names as a controller.
    pub own_process: GuidPrefix,
    /// The ROS domain (for the message about a second process with this id).
    pub domain: u16,
    /// What this agent accepts from the wire, and the count of what it refused.
    pub inbox: Inbox,
    /// Wall time per phase of the tick loop (the `STATS` line).
    pub phases: Phases,
    controller: Controller,
    /// Every agent's safety-layer planning constants (what my layer needs of a neighbour).
    limits: Vec<Limits>,
    /// What my safety layer did, for the end-of-run report.
    pub safety: Vec<Record>,
    /// Ticks the layer could not certify (it braked).
    pub uncertified: u64,
    /// Ticks at which the potential was undefined (fail-safe wrench).
    pub fail_safe_ticks: u64,
    /// Realtime: ticks I braked on because another body's state was too old
    /// ([`Agent::brake`]), and the bodies of the stall now.
    pub stalled_ticks: u64,
    stalled: Vec<usize>,
    /// Ticks I answered, and the last one.
    pub answered: u64,
    pub last_tick: u64,
    /// Since when the world names another process as this agent's controller.
    not_controller_since: Option<Instant>,
    /// Other agents whose terms are overdue (reported once each until they come back).
    overdue: BTreeSet<AgentId>,
}

impl Agent {
    /// Agent `s.agents[idx]`, run by the process `own_process` of node `name`.
    pub fn new(
        s: Scenario,
        clock: TickClock,
        idx: usize,
        name: String,
        own_process: GuidPrefix,
        domain: u16,
    ) -> Agent {
        let ids: Vec<AgentId> = s.agents.iter().map(|a| a.id).collect();
        let me = ids[idx];
        Agent {
            controller: Controller::new(&s, &s.agents[idx]),
            limits: s.agents.iter().map(|a| Limits::new(&s, a)).collect(),
            others: ids.iter().copied().filter(|&id| id != me).collect(),
            ids,
            me,
            idx,
            s,
            clock,
            name,
            own_process,
            domain,
            inbox: Inbox::default(),
            phases: Phases::new(&["wait_states", "terms", "wait_terms", "u"]),
            safety: Vec::new(),
            uncertified: 0,
            fail_safe_ticks: 0,
            stalled_ticks: 0,
            stalled: Vec::new(),
            answered: 0,
            last_tick: 0,
            not_controller_since: None,
            overdue: BTreeSet::new(),
        }
    }

    /// Tick k from its complete states (`st` in `s.agents` order): my terms and who gets them,
    /// from one set of observations (terms, audience, senders and contacts agree).
    pub fn start(&mut self, k: u64, st: &[StateMsg]) -> Started {
        let obs: Vec<Observation> = st.iter().map(cv::observation_of).collect();
        let (own, failed) = self.terms(k, st, &obs);
        let to = exchange::audience(&self.s, self.idx, &obs)
            .into_iter()
            .map(|t| {
                let target = self.ids[t];
                let mine: Vec<GradientTerm> =
                    own.iter().filter(|x| x.target == target).copied().collect();
                (t, cv::terms_msg(&self.clock, k, self.me, &mine))
            })
            .collect();
        let senders = exchange::senders_to(&self.s, self.idx, &obs)
            .into_iter()
            .filter(|&j| st[j].active)
            .map(|j| self.ids[j])
            .collect();
        Started {
            all: cv::terms_msg(&self.clock, k, self.me, &own),
            contacts: exchange::contacts(&self.s, self.idx, &obs),
            own,
            failed,
            senders,
            to,
        }
    }

    /// This agent's terms for a full set of states. A state with a non-finite number, or a
    /// potential that is undefined, gives the fail-safe wrench (no terms).
    fn terms(&mut self, k: u64, st: &[StateMsg], obs: &[Observation]) -> (Vec<GradientTerm>, bool) {
        let err = if inbox::all_finite(st) {
            let own = cv::state_of(&st[self.idx]);
            let (terms, err) = control::agent_terms(&self.s, self.me, &own.x, obs);
            match err {
                None => return (terms, false),
                Some(e) => format!("potential undefined ({e})"),
            }
        } else {
            "a state with a NaN or infinite number".to_string()
        };
        if self.fail_safe_ticks == 0 {
            warn!("{}: tick {k}: {err}; fail-safe wrench", self.name);
        }
        self.fail_safe_ticks += 1;
        (Vec::new(), true)
    }

    /// My wrench for tick k from the tick's states (`states[i]` of agent i, `None` where
    /// missing) and the terms addressed to me (mine first, any order; summed in ascending
    /// source id), through my controller: Theorem 1, then the safety layer (law `safe`) against
    /// the agents I sense. `others_age`: the mean age of the other agents' terms [ticks].
    /// What the layer did is kept for the end-of-run report; the tick counts as answered.
    pub fn command(
        &mut self,
        k: u64,
        states: &[Option<&StateMsg>],
        mut terms: Vec<GradientTerm>,
        failed: bool,
        others_age: f64,
    ) -> Vector6<f64> {
        self.last_tick = k;
        self.answered += 1;
        let Some(own_msg) = states[self.idx] else {
            return Vector6::zeros();
        };
        let own = cv::state_of(own_msg);
        let params = &self.s.agents[self.idx];
        let grad = (!failed && cv::state_is_finite(own_msg)).then(|| {
            terms.retain(|t| t.target == self.me);
            let own_term = terms
                .iter()
                .find(|t| t.source == self.me)
                .map_or(Vector6::zeros(), |t| t.grad);
            Gradient {
                total: control::total_gradient(self.me, &terms),
                own: own_term,
                others_age,
            }
        });
        // The agents I sense, by the sensing model itself (what my potential used).
        let obs: Vec<Observation> = states
            .iter()
            .flatten()
            .map(|m| cv::observation_of(m))
            .collect();
        let neighbours: Vec<Neighbour<'_>> = control::sensed(params, &own.x, &obs)
            .iter()
            .filter_map(|o| self.s.index_of(o.id))
            .filter_map(|j| {
                states[j].map(|m| Neighbour {
                    params: &self.s.agents[j],
                    limits: self.limits[j],
                    state: cv::state_of(m),
                })
            })
            .collect();
        let outcome = self
            .controller
            .command(&self.s, params, &own, grad.as_ref(), &neighbours);
        if let Some(r) = Record::of(k, self.me, &outcome) {
            if !r.action.certified {
                if self.uncertified == 0 {
                    warn!(
                        "{}: tick {k}: the safety layer could not certify the step ({}); braking",
                        self.name,
                        r.action.force_binding.map_or("-".into(), |c| c.key())
                    );
                }
                self.uncertified += 1;
            }
            self.safety.push(r);
        }
        outcome.u
    }

    /// My wrench for tick k when another body's state is too old to compute from (`stale`:
    /// their indices): the fail-safe wrench from my own state, brake and hover. Logged when a
    /// stall begins; counted.
    pub fn brake(&mut self, k: u64, own: &StateMsg, stale: &[usize]) -> Vector6<f64> {
        if self.stalled.as_slice() != stale {
            if !stale.is_empty() {
                let who: Vec<String> = stale
                    .iter()
                    .map(|&j| format!("/agent_{}", self.ids[j]))
                    .collect();
                warn!(
                    "{}: tick {k}: no recent state of {}: braking (fail-safe wrench) until it comes",
                    self.name,
                    who.join(", ")
                );
            }
            self.stalled = stale.to_vec();
        }
        self.last_tick = k;
        self.answered += 1;
        self.stalled_ticks += 1;
        control::fail_safe(&self.s, self.me, &cv::state_of(own))
    }

    /// A complete set of recent states again after a stall.
    pub fn unstalled(&mut self, k: u64) {
        if !self.stalled.is_empty() {
            info!(
                "{}: tick {k}: every body's state is recent again: computing",
                self.name
            );
            self.stalled.clear();
        }
    }

    /// Whether this process may answer a tick whose state of me is `st`: not when the world
    /// names another process as this agent's controller while it is active (two processes
    /// claim this id). That other process may be a killed one the world has not yet counted
    /// lost, so this one waits `tick_timeout` plus 2 s before it gives up with an error.
    pub fn may_answer(
        &mut self,
        st: &StateMsg,
        tick_timeout: Duration,
        now: Instant,
    ) -> Result<bool, Abort> {
        let c = st.controller;
        let other = st.active && c != GuidPrefix::default() && c != self.own_process;
        if !other {
            if self.not_controller_since.take().is_some() {
                info!(
                    "{}: the world accepts this process now (tick {})",
                    self.name, st.tick
                );
            }
            return Ok(true);
        }
        let patience = tick_timeout + Duration::from_secs(2);
        let since = *self.not_controller_since.get_or_insert_with(|| {
            warn!(
                "{}: the world accepts u for agent {} from another process ({}); waiting up to {:.0} s for it to be counted lost",
                self.name,
                self.me,
                hex(&c),
                patience.as_secs_f64()
            );
            now
        });
        if now.saturating_duration_since(since) > patience {
            return Err(Abort::BadInput(format!(
                "two processes claim agent id {}: the world accepts participant {} and rejects this one ({}); is another agent_node --id {} running on ROS domain {}?",
                self.me,
                hex(&c),
                hex(&self.own_process),
                self.me,
                self.domain
            )));
        }
        Ok(false)
    }

    /// Whether the terms of some other agent are overdue (`note_overdue`).
    pub fn any_overdue(&self) -> bool {
        !self.overdue.is_empty()
    }

    /// Logs once when an active agent's terms stop coming, and once when they come back.
    pub fn note_overdue(&mut self, id: AgentId, overdue: bool, what: &str) {
        if overdue && self.overdue.insert(id) {
            warn!("{}: {what}: going on without the terms of /agent_{id} (the world decides whether it is lost)", self.name);
        } else if !overdue && self.overdue.remove(&id) {
            info!("{}: the terms of /agent_{id} come again", self.name);
        }
    }
}
