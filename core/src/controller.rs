//! One agent's controller, as every agent runs it (in-process and in `agent_node`): from its
//! summed gradient, its own state and the agents it senses, the wrench it commands for the next
//! held step, and what the safety layer did.
//!
//! * law `paper`: Theorem 1 exactly as printed ([`control::control_from_total`]), clipped to the
//!   actuator bounds; the fail-safe wrench where its potential is undefined;
//! * law `safe`: Theorem 1 made for a held step ([`control::sampled`], from the curvature the
//!   agent measured along its last step), then the safety layer ([`safety::filter`]); braking
//!   where its potential is undefined.
//!
//! It keeps what the sampled-data law needs from the previous tick, so one `Controller` lives
//! for a whole run.

use crate::control::{self, Gradient, LastTick};
use crate::safety::{self, Action, Constraint, Limits, Neighbour, Outcome};
use crate::scenario::{AgentParams, Law, Scenario};
use crate::state::AgentState;

/// One agent's controller state.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    limits: Limits,
    /// The last ticks (oldest first, at most [`control::HISTORY`]).
    history: Vec<LastTick>,
}

impl Controller {
    /// The controller of agent `me` (its planning constants are O(N) to compute: once per run).
    pub fn new(s: &Scenario, me: &AgentParams) -> Controller {
        Controller {
            limits: Limits::new(s, me),
            history: Vec::new(),
        }
    }

    /// The safety layer's planning constants of this agent.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// The wrench for the coming held step. `grad` is the summed gradient (`None`: the
    /// potential is undefined); `neighbours` are the agents `me` senses (any order).
    pub fn command(
        &mut self,
        s: &Scenario,
        me: &AgentParams,
        own: &AgentState,
        grad: Option<&Gradient>,
        neighbours: &[Neighbour<'_>],
    ) -> Outcome {
        match (s.law, grad) {
            (Law::Paper, None) => Outcome::untouched(control::fail_safe(s, me.id, own)),
            (Law::Paper, Some(g)) => {
                let theorem1 = control::control_from_total(s, me, own, &g.total);
                let (u, saturated) = safety::saturate(&self.limits, &theorem1);
                Outcome {
                    u,
                    action: Action {
                        saturated,
                        ..Action::NONE
                    },
                }
            }
            (Law::Safe, None) => {
                self.history.clear();
                safety::braking(s, me, &self.limits, own, Constraint::Undefined)
            }
            (Law::Safe, Some(grad)) => {
                let kappa = control::curvature(&self.history, &own.x, grad);
                if self.history.len() == control::HISTORY {
                    self.history.remove(0);
                }
                self.history.push(LastTick {
                    x: own.x,
                    total: grad.total,
                    own: grad.own,
                });
                let nominal = control::sampled(s, me, own, grad, &kappa);
                safety::filter(s, me, &self.limits, own, neighbours, &nominal)
            }
        }
    }
}
