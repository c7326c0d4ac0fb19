//! The sampled-data safety layer: what keeps the paper's guarantees at the rate the system
//! really runs (a zero-order hold of one control period, bounded actuators, a latency bound).
//! docs/safety.md has the derivation, what is proven and what is measured.
//!
//! The paper's law (Theorem 1) is safe in continuous time. Sampled, it is not: the wrench is
//! held for a period `T`, and near a barrier the potential's gradient is so steep that one held
//! step can carry a body through it. The layer changes the nominal wrench only where the held
//! step could leave the safe set, and it does so from what the agent itself knows: its own state
//! and parameters, the states of the agents it senses, the static map.
//!
//! # Translation
//!
//! Over a held step a body's translation is exactly predictable from its mass: with the force
//! `f` held, `p(t) = p + v t + a t^2 / 2`, `a = f / m - g e3` (the world's RK4 is exact on this).
//! Every agent plans with a braking deceleration `a_b` (its `max_force / m - g`, or the scenario's
//! `controller.safety.braking`) and its *stopping reach* `D(v) = |v|^2 / (2 a_b) + |v| t_r`
//! (`t_r` = [`Limits::reaction`]): how far it can still travel if it brakes from now on under a
//! zero-order hold. For every constraint there is a margin `h`:
//!
//! * agents i, j sensing each other (`|p_i - p_j| < min(d_i, d_j)`):
//!   `h = |p_i - p_j| - r_i - r_j - D_i - D_j`, shared half and half;
//! * obstacle o: `h = |p_i - p_o| - r_i - r_o - D_i`; boundary: `h = r_w - r_i - |p_i| - D_i`;
//! * formation edge (i, j): `h = min(d_i, d_j) - |p_i - p_j| - D_i - D_j`, half and half;
//! * every agent keeps `D_i` and its motion within a step below a *reach cap*, a quarter of the
//!   smallest `min(d_i, d_k) - r_i - r_k` over all others (times 0.9): that is what keeps two
//!   agents safe while they do not sense each other, and makes `h > 0` when they start to.
//!
//! Each agent picks its force so that over the step its own share of every margin holds at every
//! instant and `h(k+1) >= (1 - decay) h(k)` at the end (a discrete-time control barrier
//! function, Agrawal and Sreenath 2017, with the pairwise split of Wang, Ames and Egerstedt 2017).
//! Braking (at `a_b` or harder, never past rest within the step) always satisfies these, so
//! starting from `h > 0` every margin stays positive at every instant: the specs hold for any
//! nominal wrench, however stiff. The layer blends the nominal force with braking,
//! `f = lambda f_nom + (1 - lambda) f_brake`, with the largest `lambda` in [0, 1] that passes
//! (the constraints are convex in `f`, so the passing `lambda` form an interval from 0).
//!
//! # Rotation (the Euler-angle singularity)
//!
//! The angular momentum `L = I_w omega` obeys `dL/dt = tau` exactly, `|thetadot| <= |omega|` and
//! `|omega| <= |L| / I_min`; so the pitch moves at most `T (|L| + |L'|) / (2 I_min)` over a step.
//! The same construction with the stopping angle `S(L) = |L|^2 / (2 tau_b I_min) + |L| t_r / I_min`
//! and `h = pi/2 - |theta| - S(L)` blends the nominal torque with a brake torque.
//!
//! # Where it cannot certify
//!
//! If a margin is already non-positive when a step begins (a state that left the set through
//! something the layer does not control: a latency beyond its bound, a body not running it), the
//! agent brakes and the outcome says `certified: false`; the run reports it.
//!
//! Why one file of this size: the layer's guarantee is one argument (the margins, their one-step
//! bounds, the clamp and the brake), kept together so that it can be checked against
//! docs/safety.md in one reading; about a third of the lines are its property tests.

use crate::dynamics::world_inertia;
use crate::scenario::{AgentId, AgentParams, Scenario};
use crate::state::AgentState;
use nalgebra::{Vector3, Vector6};
use std::f64::consts::FRAC_PI_2;

/// Fraction of every margin kept in reserve within a step (strict inequalities, rounding).
const RESERVE: f64 = 1e-3;
/// Each agent's reach cap is this share of its smallest pair slack `min(d_i, d_k) - r_i - r_k`:
/// a quarter, times 0.9, so that two agents entering each other's range start with `h > 0`.
const REACH_SHARE: f64 = 0.9 / 4.0;
/// Bisection steps on the blend factor (resolution 2^-40).
const BISECTION_STEPS: u32 = 40;
/// A commanded wrench is clipped this far inside an actuator bound, so that the world's own
/// check of the bound never clips it again by rounding.
const BOUND_INSIDE: f64 = 1.0 - 1e-9;

/// What limited the wrench: the constraint that bound the blend (or, uncertified, the margin
/// that was already used up when the step began).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Constraint {
    /// Collision with the agent of this id.
    Agent(AgentId),
    /// Collision with the obstacle of this index into `Scenario::obstacles` (file order, from
    /// 0; [`Constraint::key`] names it from 1).
    Obstacle(usize),
    /// The workspace boundary.
    Boundary,
    /// The formation edge to the agent of this id (its sensing limit).
    Edge(AgentId),
    /// The reach cap (the speed limit that keeps agents that do not sense each other apart).
    Reach,
    /// The Euler-angle singularity (pitch).
    Pitch,
    /// The potential is undefined or an input is not finite: there is no nominal to keep.
    Undefined,
}

impl Constraint {
    /// A short stable name: `agent_3`, `obstacle_1`, `boundary`, `edge_2`, `reach`, `pitch`,
    /// `undefined`. Obstacles are named from 1 in file order (`obstacle_1` is
    /// `Constraint::Obstacle(0)`), as agents and the paper's O_1..O_Z count.
    pub fn key(self) -> String {
        match self {
            Constraint::Agent(id) => format!("agent_{id}"),
            Constraint::Obstacle(z) => format!("obstacle_{}", z + 1),
            Constraint::Boundary => "boundary".into(),
            Constraint::Edge(id) => format!("edge_{id}"),
            Constraint::Reach => "reach".into(),
            Constraint::Pitch => "pitch".into(),
            Constraint::Undefined => "undefined".into(),
        }
    }

    /// The small integer code the wire format carries (`key` is derived from it and the id).
    pub fn code(self) -> (u8, u32) {
        match self {
            Constraint::Agent(id) => (1, id),
            Constraint::Obstacle(z) => (2, z as u32),
            Constraint::Boundary => (3, 0),
            Constraint::Edge(id) => (4, id),
            Constraint::Reach => (5, 0),
            Constraint::Pitch => (6, 0),
            Constraint::Undefined => (7, 0),
        }
    }

    /// The inverse of [`Constraint::code`]; `None` for an unknown code.
    pub fn from_code(kind: u8, index: u32) -> Option<Constraint> {
        Some(match kind {
            1 => Constraint::Agent(index),
            2 => Constraint::Obstacle(index as usize),
            3 => Constraint::Boundary,
            4 => Constraint::Edge(index),
            5 => Constraint::Reach,
            6 => Constraint::Pitch,
            7 => Constraint::Undefined,
            _ => return None,
        })
    }
}

/// What the layer did to one agent's wrench at one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Action {
    /// Share of the nominal force kept: 1 untouched, 0 full braking.
    pub lambda_force: f64,
    /// Share of the nominal torque kept.
    pub lambda_torque: f64,
    /// What limited the force (`None`: nothing).
    pub force_binding: Option<Constraint>,
    /// What limited the torque (`None`: nothing).
    pub torque_binding: Option<Constraint>,
    /// False when the step could not be certified (a margin was already used up): the agent
    /// brakes.
    pub certified: bool,
    /// The nominal wrench exceeded an actuator bound and was clipped to it.
    pub saturated: bool,
}

impl Action {
    /// Nothing done: the nominal wrench kept as it is.
    pub const NONE: Action = Action {
        lambda_force: 1.0,
        lambda_torque: 1.0,
        force_binding: None,
        torque_binding: None,
        certified: true,
        saturated: false,
    };

    /// Whether the layer changed the wrench (beyond clipping it to an actuator bound).
    pub fn acted(&self) -> bool {
        self.lambda_force < 1.0 || self.lambda_torque < 1.0 || !self.certified
    }
}

/// The layer's result for one agent at one tick: the wrench to command and what was done.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    pub u: Vector6<f64>,
    pub action: Action,
}

impl Outcome {
    /// The nominal wrench unchanged (law `paper`, or the layer found nothing to do).
    pub fn untouched(u: Vector6<f64>) -> Outcome {
        Outcome {
            u,
            action: Action::NONE,
        }
    }
}

/// One agent's planning constants, fixed for a run: computed once from the scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Braking deceleration `a_b` [m/s^2].
    pub braking: f64,
    /// Brake torque `tau_b` [N m].
    pub brake_torque: f64,
    /// Smallest principal moment of inertia [kg m^2].
    pub inertia_min: f64,
    /// Largest stopping reach and motion per step [m] ([`REACH_SHARE`] of the smallest pair
    /// slack).
    pub reach_cap: f64,
    /// The force bound the layer commands within [N] (infinite: unbounded).
    pub force_bound: f64,
    /// The torque bound [N m].
    pub torque_bound: f64,
    /// The reaction time of the plan [s]: half the control period (a held step reacts to a
    /// new state on average that late) plus the scenario's latency bound
    /// (`controller.safety.delay`).
    pub reaction: f64,
}

impl Limits {
    /// The planning constants of agent `me` (O(N): once per run, not per tick).
    pub fn new(s: &Scenario, me: &AgentParams) -> Limits {
        let force_bound = me.max_force.map_or(f64::INFINITY, |f| f * BOUND_INSIDE);
        let torque_bound = me.max_torque.map_or(f64::INFINITY, |t| t * BOUND_INSIDE);
        let braking = if force_bound.is_finite() {
            force_bound / me.mass - s.gravity
        } else {
            s.safety.braking
        };
        let inertia_min = me.inertia.min();
        let brake_torque = if torque_bound.is_finite() {
            torque_bound
        } else {
            s.safety.angular_braking * inertia_min
        };
        let slack = s
            .agents
            .iter()
            .filter(|o| o.id != me.id)
            .map(|o| me.sensing_radius.min(o.sensing_radius) - me.radius - o.radius)
            .fold(f64::INFINITY, f64::min);
        // A lone agent: its sensing radius bounds nothing, the boundary still does.
        let slack = if slack.is_finite() {
            slack
        } else {
            me.sensing_radius
        };
        Limits {
            braking,
            brake_torque,
            inertia_min,
            reach_cap: REACH_SHARE * slack,
            force_bound,
            torque_bound,
            reaction: 0.5 * s.control_period + s.safety.delay,
        }
    }

    /// Stopping reach `D(v) = |v|^2 / (2 a_b) + |v| t_r` at speed `speed` [m], `t_r` the
    /// [`Limits::reaction`] time (`T / 2` in lockstep).
    pub fn reach(&self, speed: f64) -> f64 {
        speed * speed / (2.0 * self.braking) + speed * self.reaction
    }

    /// Stopping angle `S(L) = |L|^2 / (2 tau_b I_min) + |L| t_r / I_min` [rad].
    pub fn stopping_angle(&self, momentum: f64) -> f64 {
        (momentum * momentum / (2.0 * self.brake_torque) + momentum * self.reaction)
            / self.inertia_min
    }
}

/// Another agent as the layer sees it.
#[derive(Debug, Clone, Copy)]
pub struct Neighbour<'a> {
    pub params: &'a AgentParams,
    pub limits: Limits,
    pub state: AgentState,
}

/// Clips a wrench to the agent's actuator bounds (force and torque norms); whether it did.
pub fn saturate(limits: &Limits, u: &Vector6<f64>) -> (Vector6<f64>, bool) {
    let f = clip(&force(u), limits.force_bound);
    let t = clip(&torque(u), limits.torque_bound);
    let out = wrench(&f.0, &t.0);
    (out, f.1 || t.1)
}

fn clip(v: &Vector3<f64>, bound: f64) -> (Vector3<f64>, bool) {
    let n = v.norm();
    if n > bound {
        (v * (bound / n), true)
    } else {
        (*v, false)
    }
}

fn force(u: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(u[0], u[1], u[2])
}

fn torque(u: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(u[3], u[4], u[5])
}

fn wrench(f: &Vector3<f64>, t: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(f[0], f[1], f[2], t[0], t[1], t[2])
}

/// The brake the layer blends towards: along `-v/|v|` at the plan's rate `a_b`, or harder where
/// the nominal itself decelerates harder (`nominal . v/|v| < -a_b`), up to `limit` (what the
/// actuator gives in that direction), and never past rest within the period (`-v/T` when the
/// body stops within it: a constant deceleration held longer would reverse it). With a zero
/// nominal it is the plan's own brake.
///
/// A brake weaker than the nominal's own deceleration would let the body climb further into a
/// barrier than the nominal would: the potential rises faster than the brake removes kinetic
/// energy, and the run circles instead of converging. Braking harder than `a_b` without
/// reversing keeps every certificate of the plan (it shortens the path and the reach).
fn brake_towards(
    v: &Vector3<f64>,
    nominal: &Vector3<f64>,
    a_b: f64,
    limit: f64,
    period: f64,
) -> Vector3<f64> {
    let speed = v.norm();
    if speed == 0.0 {
        return Vector3::zeros();
    }
    let along = -nominal.dot(v) / speed;
    let rate = a_b.max(along.min(limit)).min(speed / period);
    -v * (rate / speed)
}

/// The largest deceleration along `-dir` (a unit vector) with `|g e3 - a dir| <= reach`:
/// what a force bound of `m reach` leaves after gravity compensation in that direction.
fn decel_limit(dir: &Vector3<f64>, gravity: f64, reach: f64) -> f64 {
    if !reach.is_finite() {
        return f64::INFINITY;
    }
    let c = gravity * dir[2];
    let disc = reach * reach - gravity * gravity + c * c;
    if disc < 0.0 {
        return 0.0;
    }
    c + disc.sqrt()
}

/// The braking wrench: gravity compensation plus the plan's braking acceleration, and the
/// torque that brings the angular momentum to rest at the plan's rate. Certified safe from
/// any state whose margins are positive (module docs).
pub fn brake(s: &Scenario, me: &AgentParams, limits: &Limits, own: &AgentState) -> Vector6<f64> {
    let t = s.control_period;
    let a = brake_towards(
        &own.linear_velocity(),
        &Vector3::zeros(),
        limits.braking,
        f64::INFINITY,
        t,
    );
    let f = me.mass * (a + Vector3::new(0.0, 0.0, s.gravity));
    let l = momentum(me, own);
    let tau = brake_towards(&l, &Vector3::zeros(), limits.brake_torque, f64::INFINITY, t);
    wrench(&f, &tau)
}

/// Angular momentum in the inertial frame, `I_w omega`.
fn momentum(me: &AgentParams, own: &AgentState) -> Vector3<f64> {
    world_inertia(me, &own.angles()) * own.angular_velocity()
}

/// The translational motion over one held step under a constant acceleration `a` from
/// velocity `v`: `delta(t) = v t + a t^2 / 2`, `t` in [0, T].
#[derive(Debug, Clone, Copy)]
struct Step {
    v: Vector3<f64>,
    a: Vector3<f64>,
    period: f64,
}

impl Step {
    /// `delta(T)`.
    fn end(&self) -> Vector3<f64> {
        let t = self.period;
        self.v * t + self.a * (0.5 * t * t)
    }

    /// `v + a T`.
    fn end_velocity(&self) -> Vector3<f64> {
        self.v + self.a * self.period
    }

    /// `max over t in [0, T] of n . delta(t)` (a quadratic in t).
    fn max_along(&self, n: &Vector3<f64>) -> f64 {
        let (b, c) = (n.dot(&self.v), 0.5 * n.dot(&self.a));
        let g = |t: f64| b * t + c * t * t;
        let mut best = g(self.period).max(0.0);
        if c < 0.0 {
            let t = -b / (2.0 * c);
            if t > 0.0 && t < self.period {
                best = best.max(g(t));
            }
        }
        best
    }

    /// `max over t in [0, T] of |delta(t)|`: `|delta|^2 = t^2 |v|^2 + t^3 v.a + t^4 |a|^2 / 4`,
    /// whose interior critical points solve `|a|^2 t^2 + 3 (v.a) t + 2 |v|^2 = 0`.
    fn max_norm(&self) -> f64 {
        let (vv, va, aa) = (
            self.v.norm_squared(),
            self.v.dot(&self.a),
            self.a.norm_squared(),
        );
        let f = |t: f64| t * t * (vv + t * (va + 0.25 * t * aa));
        let mut best = f(self.period);
        for t in quadratic_roots(aa, 3.0 * va, 2.0 * vv) {
            if t > 0.0 && t < self.period {
                best = best.max(f(t));
            }
        }
        best.max(0.0).sqrt()
    }
}

/// Real roots of `a x^2 + b x + c` (none, one or two), without cancellation.
fn quadratic_roots(a: f64, b: f64, c: f64) -> Vec<f64> {
    if a == 0.0 {
        return if b != 0.0 { vec![-c / b] } else { Vec::new() };
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return Vec::new();
    }
    let q = -0.5 * (b + b.signum() * disc.sqrt());
    if q == 0.0 {
        return vec![0.0];
    }
    vec![q / a, c / q]
}

/// One translational constraint on the held step (module docs). `within` bounds the motion at
/// every instant of the step, `end` the state at its end.
#[derive(Debug, Clone, Copy)]
enum Rule {
    /// `max_t (-n . delta(t)) <= within` and `-n . delta(T) + D(v') <= end`: approach along n
    /// (agents, obstacles).
    Approach {
        n: Vector3<f64>,
        within: f64,
        end: f64,
    },
    /// `|p|^2 + 2 max_t p . delta(t) + max_t |delta(t)|^2 <= within` and
    /// `|p + delta(T)| + D(v') <= end`: the workspace boundary.
    Boundary {
        p: Vector3<f64>,
        within: f64,
        end: f64,
    },
    /// A distance `dist` along `n` (from the partner to this agent) that must not grow too
    /// much (formation edges). This agent's share of the growth is bounded either by its whole
    /// motion `|delta|` or by `n . delta + |delta|^2 / dist` (the distance grows only to second
    /// order under motion across `n`); each is a valid bound whatever the partner uses, so each
    /// of the two conditions may take the smaller: `share(within) <= within` at every instant and
    /// `share(end) + D(v') <= end`.
    Spread {
        n: Vector3<f64>,
        dist: f64,
        within: f64,
        end: f64,
    },
    /// `max_t |delta(t)| <= cap` and `D(v') <= end` (a hair below the cap, so that rounding in
    /// the world's integration cannot put the next step's reach above it): the reach cap.
    Reach { cap: f64, end: f64 },
}

/// What one candidate step does, computed once for all rules.
struct Motion {
    step: Step,
    end: Vector3<f64>,
    end_reach: f64,
    max_norm: f64,
}

impl Motion {
    fn new(step: Step, limits: &Limits) -> Motion {
        Motion {
            end: step.end(),
            end_reach: limits.reach(step.end_velocity().norm()),
            max_norm: step.max_norm(),
            step,
        }
    }
}

impl Rule {
    fn holds(&self, m: &Motion) -> bool {
        match *self {
            Rule::Approach { n, within, end } => {
                m.step.max_along(&-n) <= within && -n.dot(&m.end) + m.end_reach <= end
            }
            Rule::Boundary { p, within, end } => {
                let inner = p.norm_squared() + 2.0 * m.step.max_along(&p) + m.max_norm * m.max_norm;
                inner <= within && (p + m.end).norm() + m.end_reach <= end
            }
            Rule::Spread {
                n,
                dist,
                within,
                end,
            } => {
                let curved = |along: f64, norm: f64| along + norm * norm / dist;
                let during = m.max_norm.min(curved(m.step.max_along(&n), m.max_norm));
                let after = m.end.norm().min(curved(n.dot(&m.end), m.end.norm()));
                during <= within && after + m.end_reach <= end
            }
            Rule::Reach { cap, end } => m.max_norm <= cap && m.end_reach <= end,
        }
    }
}

/// The translational rules of agent `me` at the start of a step, or the constraint whose
/// margin is already used up.
fn force_rules(
    s: &Scenario,
    me: &AgentParams,
    limits: &Limits,
    own: &AgentState,
    neighbours: &[Neighbour<'_>],
) -> Result<Vec<(Constraint, Rule)>, Constraint> {
    let (decay, keep) = (s.safety.decay, 1.0 - RESERVE);
    let p = own.position();
    let reach = limits.reach(own.linear_velocity().norm());
    let mut rules = Vec::with_capacity(neighbours.len() + s.obstacles.len() + 3);
    let positive = |h: f64, c: Constraint| if h > 0.0 { Ok(h) } else { Err(c) };

    // Reach cap.
    if reach > limits.reach_cap {
        return Err(Constraint::Reach);
    }
    rules.push((
        Constraint::Reach,
        Rule::Reach {
            cap: limits.reach_cap,
            end: keep * limits.reach_cap,
        },
    ));
    // Boundary.
    let big_r = s.workspace_radius - me.radius;
    let h = positive(big_r - p.norm() - reach, Constraint::Boundary)?;
    let inner = p.norm() + keep * h + reach;
    rules.push((
        Constraint::Boundary,
        Rule::Boundary {
            p,
            within: inner * inner,
            end: big_r - (1.0 - decay) * h,
        },
    ));
    // Obstacles.
    for (z, o) in s.obstacles.iter().enumerate() {
        let delta = p - o.center;
        let dist = delta.norm();
        let c = Constraint::Obstacle(z);
        let h = positive(dist - me.radius - o.radius - reach, c)?;
        rules.push((
            c,
            Rule::Approach {
                n: delta / dist,
                within: keep * h + reach,
                end: decay * h + reach,
            },
        ));
    }
    // Agents sensing each other, and formation edges.
    for nb in neighbours {
        let other = nb.params;
        let q = nb.state.position();
        let delta = p - q;
        let dist = delta.norm();
        if dist >= me.sensing_radius.min(other.sensing_radius) {
            continue; // not mutual: the reach caps keep the pair apart
        }
        let their_reach = nb.limits.reach(nb.state.linear_velocity().norm());
        let c = Constraint::Agent(other.id);
        let h = positive(dist - me.radius - other.radius - reach - their_reach, c)?;
        rules.push((
            c,
            Rule::Approach {
                n: delta / dist,
                within: 0.5 * keep * h + reach,
                end: 0.5 * decay * h + reach,
            },
        ));
    }
    for (partner, _) in s.edges_of(me.id) {
        let Some(nb) = neighbours.iter().find(|nb| nb.params.id == partner) else {
            return Err(Constraint::Edge(partner));
        };
        let limit = me.sensing_radius.min(nb.params.sensing_radius);
        let delta = p - nb.state.position();
        let dist = delta.norm();
        let their_reach = nb.limits.reach(nb.state.linear_velocity().norm());
        let c = Constraint::Edge(partner);
        let h = positive(limit - dist - reach - their_reach, c)?;
        rules.push((
            c,
            Rule::Spread {
                n: delta / dist,
                dist,
                within: 0.5 * keep * h + reach,
                end: 0.5 * decay * h + reach,
            },
        ));
    }
    Ok(rules)
}

/// The largest `lambda` in [0, 1] with `passes(lambda)`, given that `passes(0)` (bisection; the
/// passing set is an interval from 0), and the smallest failing one found: `(1, 1)` when
/// `passes(1)`.
fn largest_passing(passes: impl Fn(f64) -> bool) -> (f64, f64) {
    if passes(1.0) {
        return (1.0, 1.0);
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if passes(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo, hi)
}

/// The force part: blends the (clipped) nominal force with braking.
fn filter_force(
    s: &Scenario,
    me: &AgentParams,
    limits: &Limits,
    own: &AgentState,
    neighbours: &[Neighbour<'_>],
    f_nom: &Vector3<f64>,
) -> (Vector3<f64>, f64, Option<Constraint>, bool) {
    let period = s.control_period;
    let v = own.linear_velocity();
    let weight = Vector3::new(0.0, 0.0, me.mass * s.gravity);
    let a_nom = (f_nom - weight) / me.mass;
    let speed = v.norm();
    let limit = if speed > 0.0 {
        decel_limit(&(v / speed), s.gravity, limits.force_bound / me.mass)
    } else {
        0.0
    };
    let f_brake = me.mass * brake_towards(&v, &a_nom, limits.braking, limit, period) + weight;
    let rules = match force_rules(s, me, limits, own, neighbours) {
        Ok(r) => r,
        Err(c) => return (f_brake, 0.0, Some(c), false),
    };
    let blend = |lambda: f64| f_nom * lambda + f_brake * (1.0 - lambda);
    let motion = |lambda: f64| {
        let a = (blend(lambda) - weight) / me.mass;
        Motion::new(Step { v, a, period }, limits)
    };
    let first_failing = |lambda: f64| {
        let m = motion(lambda);
        rules.iter().find(|(_, r)| !r.holds(&m)).map(|(c, _)| *c)
    };
    let (lambda, failing) = largest_passing(|l| first_failing(l).is_none());
    if lambda == 1.0 {
        return (*f_nom, 1.0, None, true);
    }
    (blend(lambda), lambda, first_failing(failing), true)
}

/// The torque part: blends the (clipped) nominal torque with a brake torque so that the pitch
/// stays away from pi/2.
fn filter_torque(
    s: &Scenario,
    me: &AgentParams,
    limits: &Limits,
    own: &AgentState,
    tau_nom: &Vector3<f64>,
) -> (Vector3<f64>, f64, Option<Constraint>, bool) {
    let period = s.control_period;
    let l = momentum(me, own);
    let tau_brake = brake_towards(
        &l,
        tau_nom,
        limits.brake_torque,
        limits.torque_bound,
        period,
    );
    let s0 = limits.stopping_angle(l.norm());
    let h = FRAC_PI_2 - own.x[4].abs() - s0;
    if h.is_nan() || h <= 0.0 {
        return (tau_brake, 0.0, Some(Constraint::Pitch), false);
    }
    let blend = |lambda: f64| tau_nom * lambda + tau_brake * (1.0 - lambda);
    let passes = |lambda: f64| {
        let l_end = l + blend(lambda) * period;
        let swept = period * (l.norm() + l_end.norm()) / (2.0 * limits.inertia_min);
        let s_end = limits.stopping_angle(l_end.norm());
        swept <= (1.0 - RESERVE) * h + s0 && swept + s_end <= s.safety.decay * h + s0
    };
    let (lambda, _) = largest_passing(passes);
    if lambda == 1.0 {
        return (*tau_nom, 1.0, None, true);
    }
    (blend(lambda), lambda, Some(Constraint::Pitch), true)
}

/// The layer: agent `me`'s wrench for the coming held step, from its nominal `u_nom`, its own
/// state and the agents it senses (`neighbours`, any order). Deterministic: the same inputs give
/// the same bits in-process and in the agent process.
pub fn filter(
    s: &Scenario,
    me: &AgentParams,
    limits: &Limits,
    own: &AgentState,
    neighbours: &[Neighbour<'_>],
    u_nom: &Vector6<f64>,
) -> Outcome {
    if !own.is_finite()
        || !u_nom.iter().all(|x| x.is_finite())
        || !neighbours.iter().all(|nb| nb.state.is_finite())
    {
        return braking(s, me, limits, own, Constraint::Undefined);
    }
    let (u_clipped, saturated) = saturate(limits, u_nom);
    let (f, lambda_force, force_binding, f_ok) =
        filter_force(s, me, limits, own, neighbours, &force(&u_clipped));
    let (tau, lambda_torque, torque_binding, t_ok) =
        filter_torque(s, me, limits, own, &torque(&u_clipped));
    Outcome {
        u: wrench(&f, &tau),
        action: Action {
            lambda_force,
            lambda_torque,
            force_binding,
            torque_binding,
            certified: f_ok && t_ok,
            saturated,
        },
    }
}

/// The outcome of an agent that has no nominal wrench to keep (its potential is undefined, or an
/// input is not finite): it brakes, uncertified.
pub fn braking(
    s: &Scenario,
    me: &AgentParams,
    limits: &Limits,
    own: &AgentState,
    why: Constraint,
) -> Outcome {
    let u = if own.is_finite() {
        brake(s, me, limits, own)
    } else {
        Vector6::zeros()
    };
    Outcome {
        u,
        action: Action {
            lambda_force: 0.0,
            lambda_torque: 0.0,
            force_binding: Some(why),
            torque_binding: Some(why),
            certified: false,
            saturated: false,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Barriers;
    use crate::scenario::{Edge, Obstacle, SafetyParams};
    use crate::world::World;
    use proptest::prelude::*;

    fn body(id: AgentId, radius: f64, sensing: f64, mass: f64, inertia: [f64; 3]) -> AgentParams {
        AgentParams {
            id,
            radius,
            sensing_radius: sensing,
            mass,
            inertia: Vector3::from(inertia),
            k: 3.0 * mass,
            p0: Vector3::zeros(),
            q0: Vector3::zeros(),
            max_force: None,
            max_torque: None,
        }
    }

    /// Four bodies of different sizes, two obstacles, a tight workspace, edges 1-2, 2-3, 3-4.
    fn scenario(bounded: bool, decay: f64) -> Scenario {
        let mut agents = vec![
            body(1, 0.25, 3.0, 10.0, [0.3, 0.4, 0.5]),
            body(2, 0.4, 4.0, 30.0, [2.0, 2.5, 3.0]),
            body(3, 0.2, 2.5, 5.0, [0.05, 0.06, 0.08]),
            body(4, 0.3, 5.0, 20.0, [1.0, 1.0, 1.5]),
        ];
        if bounded {
            for a in &mut agents {
                a.max_force = Some(4.0 * 9.81 * a.mass);
                a.max_torque = Some(20.0 * a.inertia.max());
            }
        }
        let edge = |i, j| Edge {
            i,
            j,
            x_des: Vector6::new(1.0, 0.0, 0.0, 0.1, 0.0, 0.2),
        };
        Scenario {
            name: "layer".into(),
            description: None,
            workspace_radius: 6.0,
            obstacles: vec![
                Obstacle {
                    center: Vector3::new(1.5, 1.5, 0.0),
                    radius: 0.6,
                },
                Obstacle {
                    center: Vector3::new(-2.0, -0.5, 1.0),
                    radius: 0.4,
                },
            ],
            agents,
            edges: vec![edge(1, 2), edge(2, 3), edge(3, 4)],
            kappa: 1.0,
            law: crate::scenario::Law::Safe,
            safety: SafetyParams {
                decay,
                ..SafetyParams::default()
            },
            barriers: Barriers::default(),
            edge_index: Default::default(),
            t_final: 10.0,
            control_period: 0.01,
            physics_step: 0.001,
            tolerance: 1e-3,
            gravity: 9.81,
        }
    }

    fn neighbours<'a>(
        s: &'a Scenario,
        limits: &[Limits],
        states: &[AgentState],
        i: usize,
    ) -> Vec<Neighbour<'a>> {
        (0..s.agents.len())
            .filter(|&j| {
                j != i
                    && (states[j].position() - states[i].position()).norm()
                        < s.agents[i].sensing_radius
            })
            .map(|j| Neighbour {
                params: &s.agents[j],
                limits: limits[j],
                state: states[j],
            })
            .collect()
    }

    /// Every agent's margins positive at `states` (the layer can certify a step from there).
    fn all_certifiable(s: &Scenario, limits: &[Limits], states: &[AgentState]) -> bool {
        (0..s.agents.len()).all(|i| {
            let nb = neighbours(s, limits, states, i);
            let pitch = FRAC_PI_2
                - states[i].x[4].abs()
                - limits[i].stopping_angle(momentum(&s.agents[i], &states[i]).norm());
            force_rules(s, &s.agents[i], &limits[i], &states[i], &nb).is_ok() && pitch > 0.0
        })
    }

    /// Where the four bodies of [`scenario`] sit, give or take: a chain whose edges are in range.
    const BASE: [[f64; 3]; 4] = [
        [-2.5, -0.5, -2.0],
        [-1.0, -0.5, -2.0],
        [0.4, -0.5, -2.3],
        [1.6, -0.3, -2.5],
    ];

    /// The four states: positions within 0.6 m of [`BASE`] per axis, speeds up to 2 m/s and
    /// 4 rad/s per axis, pitch up to 1.2 rad.
    fn states_strategy() -> impl Strategy<Value = Vec<AgentState>> {
        prop::collection::vec(
            (
                prop::array::uniform3(-0.6..0.6f64),
                prop::array::uniform3(-0.6..0.6f64),
                prop::array::uniform3(-2.0..2.0f64),
                prop::array::uniform3(-4.0..4.0f64),
            ),
            4,
        )
        .prop_map(|v| {
            v.into_iter()
                .zip(BASE)
                .map(|((dp, q, v, w), b)| AgentState {
                    x: Vector6::new(
                        b[0] + dp[0],
                        b[1] + dp[1],
                        b[2] + dp[2],
                        q[0],
                        2.0 * q[1],
                        q[2],
                    ),
                    v: Vector6::new(v[0], v[1], v[2], w[0], w[1], w[2]),
                })
                .collect()
        })
    }

    fn wrench_strategy() -> impl Strategy<Value = Vector6<f64>> {
        (prop::array::uniform6(-1.0..1.0f64), 0.0..6.0f64)
            .prop_map(|(u, e)| Vector6::from_row_slice(&u) * 10f64.powf(e))
    }

    proptest! {
        // Fixed seed: the same cases on every run. About four random states in five have a
        // margin used up already and are drawn again; 300 certified cases are compared.
        #![proptest_config(ProptestConfig {
            cases: 300,
            max_global_rejects: 20_000,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5afe_0001),
            ..ProptestConfig::default()
        })]

        /// The one-step guarantee: from any state where every margin is positive, whatever
        /// the nominal wrenches (up to 1e6 N, N m), the filtered held step keeps every body
        /// clear of every other, the obstacles and the boundary, every edge inside range and
        /// every pitch below pi/2 at every physics substep, and ends where every margin is
        /// still positive (so the next step is certified too). Twenty steps in a row, each
        /// with fresh adversarial nominals.
        #[test]
        fn held_steps_stay_safe_under_any_nominal(
            start in states_strategy(),
            nominals in prop::collection::vec(prop::collection::vec(wrench_strategy(), 4), 20),
            bounded in any::<bool>(),
            decay in prop::sample::select(vec![0.2, 0.5, 0.9]),
        ) {
            let s = scenario(bounded, decay);
            let limits: Vec<Limits> = s.agents.iter().map(|a| Limits::new(&s, a)).collect();
            prop_assume!(all_certifiable(&s, &limits, &start));
            // The edges start inside range (the scenario's graph), else there is nothing to keep.
            let mut w = World::new(&s).with_states(&start);
            prop_assume!(w.monitor().violations.is_empty());
            for u_nom in &nominals {
                let states = w.states().to_vec();
                let u: Vec<Vector6<f64>> = (0..4)
                    .map(|i| {
                        let nb = neighbours(&s, &limits, &states, i);
                        let o = filter(&s, &s.agents[i], &limits[i], &states[i], &nb, &u_nom[i]);
                        assert!(o.action.certified, "agent {i} not certified from a certified state");
                        o.u
                    })
                    .collect();
                w.step(&u).unwrap();
                prop_assert!(w.monitor().violations.is_empty(), "{:?}", w.monitor().violations);
                prop_assert!(all_certifiable(&s, &limits, w.states()), "a margin used up");
                for (i, ui) in u.iter().enumerate() {
                    let a = &s.agents[i];
                    let f = Vector3::new(ui[0], ui[1], ui[2]).norm();
                    let t = Vector3::new(ui[3], ui[4], ui[5]).norm();
                    prop_assert!(a.max_force.is_none_or(|b| f <= b), "force {f} above the bound");
                    prop_assert!(a.max_torque.is_none_or(|b| t <= b), "torque {t} above the bound");
                }
                prop_assert_eq!(w.stats().iter().map(|st| st.clipped_ticks).sum::<u64>(), 0);
            }
        }

        /// Braking alone passes every rule from any certifiable state (what makes the blend
        /// always find a lambda).
        #[test]
        #[allow(clippy::needless_range_loop)]
        fn braking_passes_every_rule(start in states_strategy()) {
            let s = scenario(false, 0.5);
            let limits: Vec<Limits> = s.agents.iter().map(|a| Limits::new(&s, a)).collect();
            prop_assume!(all_certifiable(&s, &limits, &start));
            for i in 0..4 {
                let nb = neighbours(&s, &limits, &start, i);
                let rules = force_rules(&s, &s.agents[i], &limits[i], &start[i], &nb).unwrap();
                let v = start[i].linear_velocity();
                let a = brake_towards(&v, &Vector3::zeros(), limits[i].braking, f64::INFINITY, s.control_period);
                let m = Motion::new(Step { v, a, period: s.control_period }, &limits[i]);
                for (c, r) in &rules {
                    prop_assert!(r.holds(&m), "braking fails {c:?} for agent {i}");
                }
            }
        }

        /// The closed forms of the step's extremes against dense sampling.
        #[test]
        fn step_extremes_match_sampling(
            v in prop::array::uniform3(-5.0..5.0f64),
            a in prop::array::uniform3(-2000.0..2000.0f64),
            n in prop::array::uniform3(-1.0..1.0f64),
        ) {
            let step = Step { v: Vector3::from(v), a: Vector3::from(a), period: 0.01 };
            let n = Vector3::from(n);
            let (mut norm, mut along) = (0.0f64, 0.0f64);
            for k in 0..=10_000 {
                let t = 0.01 * k as f64 / 10_000.0;
                let d = step.v * t + step.a * (0.5 * t * t);
                norm = norm.max(d.norm());
                along = along.max(n.dot(&d));
            }
            prop_assert!(step.max_norm() >= norm - 1e-12 && step.max_norm() <= norm + 1e-7);
            prop_assert!(step.max_along(&n) >= along - 1e-12 && step.max_along(&n) <= along + 1e-7);
        }
    }

    /// Far from everything, at rest, the layer leaves a moderate nominal alone, bit for bit;
    /// a nominal that would ram an obstacle is blended with braking and says why.
    #[test]
    fn acts_only_where_needed() {
        let s = scenario(false, 0.5);
        let limits: Vec<Limits> = s.agents.iter().map(|a| Limits::new(&s, a)).collect();
        let mut states: Vec<AgentState> = [
            [-0.5, -1.5, -2.0],
            [0.5, -0.5, -1.0],
            [1.5, -0.5, -1.5],
            [2.5, -0.5, -1.0],
        ]
        .iter()
        .map(|p| AgentState::at_rest(Vector3::from(*p), Vector3::zeros()))
        .collect();
        let nb = neighbours(&s, &limits, &states, 0);
        let gentle = Vector6::new(1.0, 2.0, 100.0, 0.1, 0.0, -0.1);
        let o = filter(&s, &s.agents[0], &limits[0], &states[0], &nb, &gentle);
        assert_eq!(o, Outcome::untouched(gentle));
        // Agent 3 heading for obstacle 1 (obstacles[0]) at 1 m/s, 0.1 m from it, with a
        // nominal that keeps pushing it on (500 N on 5 kg): the layer lets it speed up only
        // while braking can still stop it, then brakes; it stops short of the obstacle and
        // stays there.
        states[2] = AgentState {
            x: Vector6::new(1.5, 0.6, 0.0, 0.0, 0.0, 0.0),
            v: Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0),
        };
        let ram = Vector6::new(0.0, 500.0, 5.0 * 9.81, 0.0, 0.0, 0.0);
        let mut w = World::new(&s).with_states(&states);
        let (mut acted, mut first) = (0, None);
        for _ in 0..100 {
            let st = w.states().to_vec();
            let u: Vec<Vector6<f64>> = (0..4)
                .map(|i| {
                    let nb = neighbours(&s, &limits, &st, i);
                    let nominal = if i == 2 {
                        ram
                    } else {
                        Vector6::new(0.0, 0.0, s.agents[i].mass * 9.81, 0.0, 0.0, 0.0)
                    };
                    let o = filter(&s, &s.agents[i], &limits[i], &st[i], &nb, &nominal);
                    assert!(o.action.certified);
                    if i == 2 && o.action.acted() {
                        acted += 1;
                        first.get_or_insert(o.action.force_binding);
                    }
                    o.u
                })
                .collect();
            w.step(&u).unwrap();
        }
        assert!(
            w.monitor().violations.is_empty(),
            "{:?}",
            w.monitor().violations
        );
        assert!(acted > 50, "the layer acted on {acted} ticks");
        assert_eq!(first, Some(Some(Constraint::Obstacle(0))));
        let gap = (w.states()[2].position() - s.obstacles[0].center).norm() - 0.2 - 0.6;
        assert!(
            gap > 0.0 && gap < 0.1,
            "stopped {gap} m short of the obstacle"
        );
        assert!(w.states()[2].linear_velocity().norm() < 0.05);
    }

    /// An actuator bound clips the nominal and gives the braking deceleration; a state that
    /// already left the set is braked, uncertified.
    #[test]
    fn bounds_clip_and_a_used_up_margin_is_braked_uncertified() {
        let s = scenario(true, 0.5);
        let a = &s.agents[0];
        let limits = Limits::new(&s, a);
        assert!((limits.braking - (4.0 * 9.81 * (1.0 - 1e-9) - 9.81)).abs() < 1e-9);
        let (u, clipped) = saturate(&limits, &Vector6::new(1e6, 0.0, 0.0, 0.0, 1e6, 0.0));
        assert!(clipped);
        assert!((u.fixed_rows::<3>(0).norm() - limits.force_bound).abs() < 1e-6);
        assert!((u.fixed_rows::<3>(3).norm() - limits.torque_bound).abs() < 1e-6);
        // Agent 1 inside the margin of obstacle 1 (obstacles[0]), moving towards it.
        let own = AgentState {
            x: Vector6::new(1.5, 0.6, 0.0, 0.0, 0.0, 0.0),
            v: Vector6::new(0.0, 5.0, 0.0, 0.0, 0.0, 0.0),
        };
        let o = filter(&s, a, &limits, &own, &[], &Vector6::zeros());
        assert!(!o.action.certified);
        assert_eq!(o.action.lambda_force, 0.0);
        assert_eq!(o.action.force_binding, Some(Constraint::Obstacle(0)));
        assert!(
            o.u[1] < 0.0 && o.u.fixed_rows::<3>(0).norm() <= limits.force_bound * (1.0 + 1e-12)
        );
        // Non-finite input: brake, uncertified, never NaN out.
        let o = filter(&s, a, &limits, &own, &[], &Vector6::repeat(f64::NAN));
        assert!(!o.action.certified && o.u.iter().all(|x| x.is_finite()));
    }

    #[test]
    fn decel_limit_is_what_the_bound_leaves() {
        let up = Vector3::new(0.0, 0.0, 1.0);
        // Braking an upward motion needs a downward push: gravity helps.
        assert!((decel_limit(&up, 9.81, 40.0) - (40.0 + 9.81)).abs() < 1e-12);
        assert!((decel_limit(&-up, 9.81, 40.0) - (40.0 - 9.81)).abs() < 1e-12);
        let side = Vector3::new(1.0, 0.0, 0.0);
        let a = decel_limit(&side, 9.81, 40.0);
        assert!(((a * a + 9.81 * 9.81).sqrt() - 40.0).abs() < 1e-9);
        assert_eq!(decel_limit(&side, 9.81, f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn constraint_codes_round_trip() {
        for c in [
            Constraint::Agent(3),
            Constraint::Obstacle(1),
            Constraint::Boundary,
            Constraint::Edge(9),
            Constraint::Reach,
            Constraint::Pitch,
            Constraint::Undefined,
        ] {
            let (k, i) = c.code();
            assert_eq!(Constraint::from_code(k, i), Some(c));
        }
        assert_eq!(Constraint::from_code(0, 0), None);
        assert_eq!(Constraint::from_code(8, 0), None);
    }

    /// The names written to safety.csv and the summary count obstacles from 1, as agents and
    /// the paper's O_1..O_Z do; the wire code keeps the index into the file's list.
    #[test]
    fn keys_number_obstacles_from_1() {
        assert_eq!(Constraint::Obstacle(0).key(), "obstacle_1");
        assert_eq!(Constraint::Obstacle(2).key(), "obstacle_3");
        assert_eq!(Constraint::Agent(3).key(), "agent_3");
        assert_eq!(Constraint::Obstacle(0).code(), (2, 0));
    }
}
