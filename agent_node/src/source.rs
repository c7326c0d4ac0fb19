//! Where the agent takes the bodies' states from (`--state-source`).
//!
//! * `world` (the default): `/world/states`, every body's state of a tick in one message, from
//!   `world_node` (lockstep or realtime).
//! * `odometry`: one `nav_msgs/Odometry` per body, `/agent_<j>/odom` (remappable with
//!   `--ros-args -r`), from any plant: `world_node`, another simulator, a motion-capture driver
//!   that gives a twist.
//! * `pose`: one `geometry_msgs/PoseStamped` per body, `/agent_<j>/pose` (motion capture,
//!   `vrpn_mocap`): the velocities are estimated. The agent's own body by its model
//!   ([`formation_core::observe::Predictor`]: its mass and inertia, the wrench it commanded,
//!   corrected by the pose); the others by filtered finite differences
//!   ([`formation_core::observe::Differentiator`], time constant [`OTHERS_TAU`]), which only
//!   the safety layer's prediction of a neighbour uses. Finite differences for the own body
//!   too made the paper scenario leave the workspace after 19 s (measured before the NaN fix
//!   of `observe::rotation_vector`; not measured again).
//!
//! The per-body source runs realtime only: a sample's stamp gives its tick
//! (`round(stamp / control period)`), and the realtime protocol starts a tick once it holds a
//! state of that tick for every body. Each sample goes through a
//! [`formation_core::observe::Observer`] first: stale stamps, non-finite numbers and
//! non-unit quaternions are refused and counted, never turned into a state.

use formation_core::observe::{Observer, Predictor, Refusal, Refusals, Sample};
use formation_core::{AgentId, Scenario};
use formation_msgs::builtin_interfaces::Time;
use formation_msgs::formation_msgs::AgentState as StateMsg;
use ros_shell::TickClock;

pub use ros_shell::node::StateSource;

/// Time constant [s] of the finite-difference velocity of the other bodies (pose source).
pub const OTHERS_TAU: f64 = 0.02;

/// Correction gain of the own body's model-based velocity (pose source): with the model
/// exact it changes nothing; it takes up what the model misses in a few samples.
pub const OWN_MODEL_GAIN: f64 = 0.3;

/// One observer per body, turning samples into the state messages the protocol takes.
pub struct Bodies {
    /// The agent's own body, if its observer has a model.
    me: Option<usize>,
    ids: Vec<AgentId>,
    clock: TickClock,
    observers: Vec<Observer>,
    pub refused: Refusals,
    /// Refused: a stamp before the run's time 0.
    pub before_start: u64,
    /// The last state of each body, given again when its tick comes again.
    last: Vec<Option<StateMsg>>,
}

impl Bodies {
    /// Observers for the bodies `ids` (in scenario order); `tau` is the time constant [s] of
    /// the velocity estimate for samples without a twist, and `own` the index and model of
    /// the agent's own body, whose velocity (without a twist) comes from the model instead.
    pub fn new(
        ids: &[AgentId],
        clock: TickClock,
        tau: f64,
        own: Option<(usize, Predictor)>,
    ) -> Bodies {
        let mut observers: Vec<Observer> = ids.iter().map(|_| Observer::new(tau)).collect();
        let mut me = None;
        if let Some((i, model)) = own {
            observers[i] = Observer::with_model(model);
            me = Some(i);
        }
        Bodies {
            me,
            ids: ids.to_vec(),
            clock,
            observers,
            refused: Refusals::default(),
            before_start: 0,
            last: vec![None; ids.len()],
        }
    }

    /// The observers a per-body `source` needs for agent `s.agents[me]`: odometry carries the
    /// twist (nothing to estimate); a pose alone gives my own body's velocity from my model and
    /// the others' by filtered differences.
    pub fn for_source(source: StateSource, s: &Scenario, me: usize, clock: TickClock) -> Bodies {
        let ids: Vec<AgentId> = s.agents.iter().map(|a| a.id).collect();
        match source {
            StateSource::Pose => {
                let model =
                    Predictor::new(&s.agents[me], s.gravity, s.physics_step, OWN_MODEL_GAIN);
                Bodies::new(&ids, clock, OTHERS_TAU, Some((me, model)))
            }
            StateSource::World | StateSource::Odometry => Bodies::new(&ids, clock, 0.0, None),
        }
    }

    /// Body `j`'s state after `sample`, stamped with the tick its stamp falls on; `None` (and
    /// counted) when the sample is refused. A repeat of the last stamp gives the last state
    /// again (the plant asks for a u it did not get).
    pub fn observe(&mut self, j: usize, sample: &Sample) -> Option<StateMsg> {
        if sample.t < 0.0 {
            self.before_start += 1;
            return None;
        }
        match self.observers[j].observe(sample) {
            Ok(st) => {
                let period = self.clock.period_ns as f64 * 1e-9;
                let tick = (sample.t / period).round() as u64;
                let mut m = ros_shell::convert::state_msg(
                    &self.clock,
                    tick,
                    self.ids[j],
                    &st,
                    true,
                    ros_shell::GuidPrefix::default(),
                );
                m.header.stamp = stamp_of(sample.t);
                self.last[j] = Some(m.clone());
                Some(m)
            }
            Err(Refusal::Repeat) => self.last[j].clone(),
            Err(why) => {
                self.refused.count(why);
                None
            }
        }
    }

    /// The wrench the agent just commanded: its own body's model holds it.
    pub fn hold(&mut self, u: &nalgebra::Vector6<f64>) {
        if let Some(i) = self.me {
            self.observers[i].hold(u);
        }
    }

    /// Samples refused, every reason.
    pub fn refused_total(&self) -> u64 {
        self.refused.total() + self.before_start
    }
}

/// The stamp of `t` seconds (non-negative).
fn stamp_of(t: f64) -> Time {
    Time::from_nanos((t * 1e9).round() as u64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::observe::sample_of;
    use formation_core::AgentState;
    use nalgebra::Vector3;

    fn bodies() -> Bodies {
        Bodies::new(&[1, 2], TickClock::new(0.01).unwrap(), 0.0, None)
    }

    #[test]
    fn a_sample_becomes_the_state_of_the_tick_its_stamp_falls_on() {
        let mut b = bodies();
        let st = AgentState::at_rest(Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.1, 0.2, 0.3));
        // a plant's stamp a little off the grid still lands on its tick
        let m = b.observe(1, &sample_of(0.0700004, &st, true)).unwrap();
        assert_eq!((m.tick, m.id, m.active), (7, 2, true));
        for k in 0..6 {
            assert!((m.x[k] - st.x[k]).abs() < 1e-12);
        }
        assert_eq!(m.controller, ros_shell::GuidPrefix::default());
        assert_eq!(b.refused_total(), 0);
        // the same stamp again gives the same state again, and is no refusal
        let again = b.observe(1, &sample_of(0.0700004, &st, true)).unwrap();
        assert_eq!((again.tick, again.x), (m.tick, m.x));
        assert_eq!(b.refused_total(), 0);
    }

    #[test]
    fn refused_samples_are_counted_by_why() {
        let mut b = bodies();
        let st = AgentState::at_rest(Vector3::zeros(), Vector3::zeros());
        assert!(b.observe(0, &sample_of(0.02, &st, true)).is_some());
        assert!(b.observe(0, &sample_of(0.01, &st, true)).is_none());
        let mut nan = sample_of(0.03, &st, true);
        nan.position[0] = f64::NAN;
        assert!(b.observe(0, &nan).is_none());
        let mut long = sample_of(0.03, &st, true);
        long.orientation = [2.0, 0.0, 0.0, 0.0];
        assert!(b.observe(0, &long).is_none());
        assert!(b.observe(1, &sample_of(-0.01, &st, true)).is_none());
        assert_eq!(
            b.refused,
            Refusals {
                stale: 1,
                not_finite: 1,
                not_unit: 1,
            }
        );
        assert_eq!(b.before_start, 1);
        // the other body is unaffected
        assert!(b.observe(1, &sample_of(0.0, &st, true)).is_some());
    }
}
