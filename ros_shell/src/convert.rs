//! Conversions between the core's types and the wire types, in one place: states, gradient
//! terms, wrenches, safety reports, node status and odometry.

use crate::clock::{header, TickClock};
use formation_core::control::{GradientTerm, Observation};
use formation_core::safety::{Action, Constraint};
use formation_core::safety_log::Record;
use formation_core::{geometry, observe, AgentId, AgentState};
use formation_msgs::formation_msgs as fm;
use formation_msgs::geometry_msgs::{Vector3, Wrench, WrenchStamped};
use formation_msgs::std_msgs::WORLD;
use nalgebra::Vector6;

pub use formation_core::run::ClockMode;

fn arr(v: &Vector6<f64>) -> [f64; 6] {
    [v[0], v[1], v[2], v[3], v[4], v[5]]
}

/// The wire form of agent `id`'s exact state at tick `tick`.
/// A `formation_msgs/AgentState`; `active` and `controller` as the world's roster has them
/// (see `msg/AgentState.msg`).
pub fn state_msg(
    clock: &TickClock,
    tick: u64,
    id: AgentId,
    st: &AgentState,
    active: bool,
    controller: crate::GuidPrefix,
) -> fm::AgentState {
    fm::AgentState {
        header: header(clock.stamp(tick), WORLD),
        tick,
        id,
        x: arr(&st.x),
        v: arr(&st.v),
        active,
        controller,
    }
}

/// Every number of a state message is finite.
pub fn state_is_finite(m: &fm::AgentState) -> bool {
    m.x.iter().chain(&m.v).all(|v| v.is_finite())
}

/// The state carried by a message (bit for bit).
pub fn state_of(m: &fm::AgentState) -> AgentState {
    AgentState {
        x: Vector6::from_row_slice(&m.x),
        v: Vector6::from_row_slice(&m.v),
    }
}

/// The observation an agent makes of a state message.
pub fn observation_of(m: &fm::AgentState) -> Observation {
    Observation {
        id: m.id,
        x: Vector6::from_row_slice(&m.x),
    }
}

/// The wire form of agent `source`'s gradient terms of tick `tick`.
pub fn terms_msg(
    clock: &TickClock,
    tick: u64,
    source: AgentId,
    terms: &[GradientTerm],
) -> fm::GradientTerms {
    fm::GradientTerms {
        header: header(clock.stamp(tick), WORLD),
        tick,
        source,
        terms: terms
            .iter()
            .map(|t| fm::GradientTerm {
                target: t.target,
                grad: arr(&t.grad),
            })
            .collect(),
    }
}

/// The terms of a message addressed to `me`.
pub fn terms_for(m: &fm::GradientTerms, me: AgentId) -> impl Iterator<Item = GradientTerm> + '_ {
    m.terms
        .iter()
        .filter(move |t| t.target == me)
        .map(move |t| GradientTerm {
            source: m.source,
            target: t.target,
            grad: Vector6::from_row_slice(&t.grad),
        })
}

/// u_i of tick `tick` as `geometry_msgs/WrenchStamped` (inertial frame `world`; the stamp is
/// the tick's simulation time, which is how the world knows the tick).
pub fn wrench_msg(clock: &TickClock, tick: u64, u: &Vector6<f64>) -> WrenchStamped {
    WrenchStamped {
        header: header(clock.stamp(tick), WORLD),
        wrench: Wrench {
            force: Vector3 {
                x: u[0],
                y: u[1],
                z: u[2],
            },
            torque: Vector3 {
                x: u[3],
                y: u[4],
                z: u[5],
            },
        },
    }
}

/// The wrench of a message as `[f; tau]`.
pub fn wrench_of(m: &WrenchStamped) -> Vector6<f64> {
    let (f, t) = (&m.wrench.force, &m.wrench.torque);
    Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z)
}

/// Agent `id`'s safety-layer records of a run as a `formation_msgs/SafetyReport` (`ticks`: how
/// many ticks it answered).
pub fn safety_report_msg(
    clock: &TickClock,
    id: AgentId,
    ticks: u64,
    records: &[Record],
) -> fm::SafetyReport {
    let code = |c: Option<Constraint>| c.map_or((0, 0), Constraint::code);
    fm::SafetyReport {
        header: header(clock.stamp(ticks), WORLD),
        id,
        ticks,
        actions: records
            .iter()
            .map(|r| {
                let a = &r.action;
                let (fk, fi) = code(a.force_binding);
                let (tk, ti) = code(a.torque_binding);
                fm::SafetyAction {
                    tick: r.tick,
                    lambda_force: a.lambda_force,
                    lambda_torque: a.lambda_torque,
                    force_limit: fk,
                    force_limit_index: fi,
                    torque_limit: tk,
                    torque_limit_index: ti,
                    certified: a.certified,
                    saturated: a.saturated,
                }
            })
            .collect(),
    }
}

/// The records of a `SafetyReport`, or what is wrong with it (an unknown constraint code, a
/// blend factor that is not a number in [0, 1]).
pub fn safety_records(m: &fm::SafetyReport) -> Result<Vec<Record>, String> {
    let limit = |kind: u8, index: u32, tick: u64| match kind {
        0 => Ok(None),
        k => Constraint::from_code(k, index)
            .map(Some)
            .ok_or_else(|| format!("tick {tick}: unknown constraint code {k}")),
    };
    m.actions
        .iter()
        .map(|a| {
            for (name, v) in [
                ("lambda_force", a.lambda_force),
                ("lambda_torque", a.lambda_torque),
            ] {
                if !(0.0..=1.0).contains(&v) {
                    return Err(format!("tick {}: {name} = {v}, not in [0, 1]", a.tick));
                }
            }
            Ok(Record {
                tick: a.tick,
                id: m.id,
                action: Action {
                    lambda_force: a.lambda_force,
                    lambda_torque: a.lambda_torque,
                    force_binding: limit(a.force_limit, a.force_limit_index, a.tick)?,
                    torque_binding: limit(a.torque_limit, a.torque_limit_index, a.tick)?,
                    certified: a.certified,
                    saturated: a.saturated,
                },
            })
        })
        .collect()
}

/// A `formation_msgs/NodeStatus`.
pub fn status_msg(
    clock: &TickClock,
    node: &str,
    id: AgentId,
    state: u8,
    tick: u64,
    message: impl Into<String>,
) -> fm::NodeStatus {
    fm::NodeStatus {
        header: header(clock.stamp(tick), WORLD),
        node: node.to_string(),
        id,
        state,
        tick,
        message: message.into(),
        clock: fm::NodeStatus::CLOCK_UNSET,
    }
}

/// The `NodeStatus.clock` code of a clock mode: the world announces its mode in its STARTING
/// and RUNNING statuses; an agent started with another `--clock` stops with an error
/// ([`clock_of_status`]).
pub fn clock_code(mode: ClockMode) -> u8 {
    match mode {
        ClockMode::Lockstep => fm::NodeStatus::CLOCK_LOCKSTEP,
        ClockMode::Realtime => fm::NodeStatus::CLOCK_REALTIME,
    }
}

/// The clock mode a status announces: `Ok(None)` when it announces none (`CLOCK_UNSET`),
/// `Err(code)` for a code this build does not know.
pub fn clock_of_status(m: &fm::NodeStatus) -> Result<Option<ClockMode>, u8> {
    match m.clock {
        fm::NodeStatus::CLOCK_UNSET => Ok(None),
        fm::NodeStatus::CLOCK_LOCKSTEP => Ok(Some(ClockMode::Lockstep)),
        fm::NodeStatus::CLOCK_REALTIME => Ok(Some(ClockMode::Realtime)),
        other => Err(other),
    }
}

/// `nav_msgs/Odometry` of a rigid body: pose in frame `world`, twist in the body frame
/// `child` (the ROS convention: `R^T pdot`, `R^T omega`).
pub fn odometry(
    stamp: formation_msgs::builtin_interfaces::Time,
    child: &str,
    x: &[f64; 6],
    v: &[f64; 6],
) -> formation_msgs::nav_msgs::Odometry {
    use formation_msgs::geometry_msgs::{
        Point, Pose, PoseWithCovariance, Quaternion, Twist, TwistWithCovariance, Vector3,
    };
    let q = nalgebra::Vector3::new(x[3], x[4], x[5]);
    let r = geometry::rotation(&q);
    let rt = |a: &[f64]| {
        let b = r.transpose() * nalgebra::Vector3::new(a[0], a[1], a[2]);
        Vector3 {
            x: b[0],
            y: b[1],
            z: b[2],
        }
    };
    let [qw, qx, qy, qz] = geometry::quaternion(&q);
    formation_msgs::nav_msgs::Odometry {
        header: header(stamp, WORLD),
        child_frame_id: child.to_string(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: x[0],
                    y: x[1],
                    z: x[2],
                },
                orientation: Quaternion {
                    w: qw,
                    x: qx,
                    y: qy,
                    z: qz,
                },
            },
            covariance: [0.0; 36],
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: rt(&v[0..3]),
                angular: rt(&v[3..6]),
            },
            covariance: [0.0; 36],
        },
    }
}

/// The pose sample of a `nav_msgs/Odometry` (pose in the world frame, twist in the child
/// frame, REP 105), for [`formation_core::observe::Observer`].
pub fn sample_of_odometry(m: &formation_msgs::nav_msgs::Odometry) -> observe::Sample {
    let t = &m.twist.twist;
    let mut s = sample_of_pose(m.header.stamp, &m.pose.pose);
    s.twist = Some(nalgebra::Vector6::new(
        t.linear.x,
        t.linear.y,
        t.linear.z,
        t.angular.x,
        t.angular.y,
        t.angular.z,
    ));
    s
}

/// The pose sample of a `geometry_msgs/PoseStamped` (no twist: the observer estimates the
/// velocities).
pub fn sample_of_pose_stamped(m: &formation_msgs::geometry_msgs::PoseStamped) -> observe::Sample {
    sample_of_pose(m.header.stamp, &m.pose)
}

fn sample_of_pose(
    stamp: formation_msgs::builtin_interfaces::Time,
    pose: &formation_msgs::geometry_msgs::Pose,
) -> observe::Sample {
    let (p, q) = (&pose.position, &pose.orientation);
    observe::Sample {
        t: stamp.as_secs_f64(),
        position: nalgebra::Vector3::new(p.x, p.y, p.z),
        orientation: [q.w, q.x, q.y, q.z],
        twist: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What `/world` publishes on `/agent_<i>/odom` reads back, through the observer that a
    /// per-robot state source uses, as the state the world integrated: the frames of
    /// `odometry` and of `observe` agree (REP 105), with and without the twist.
    #[test]
    fn the_worlds_odometry_reads_back_as_its_state() {
        let clock = TickClock::new(0.01).unwrap();
        let x = [1.0, -2.0, 3.0, 3.0, -1.2, -3.1];
        let v = [0.5, -0.25, 0.125, 1.5, -2.0, 0.75];
        let m = odometry(clock.stamp(7), "agent_1", &x, &v);
        let mut o = formation_core::observe::Observer::new(0.0);
        let st = o.observe(&sample_of_odometry(&m)).unwrap();
        for k in 0..6 {
            assert!(
                (st.x[k] - x[k]).abs() < 1e-12,
                "x[{k}]: {} vs {}",
                st.x[k],
                x[k]
            );
            assert!(
                (st.v[k] - v[k]).abs() < 1e-12,
                "v[{k}]: {} vs {}",
                st.v[k],
                v[k]
            );
        }
        let pose = formation_msgs::geometry_msgs::PoseStamped {
            header: m.header.clone(),
            pose: m.pose.pose,
        };
        let s = sample_of_pose_stamped(&pose);
        assert_eq!(s.twist, None);
        assert!((s.t - 0.07).abs() < 1e-12);
        let st = formation_core::observe::Observer::new(0.0)
            .observe(&s)
            .unwrap();
        assert!((st.x - nalgebra::Vector6::from_row_slice(&x)).amax() < 1e-12);
    }

    /// The world's clock mode reads back from its status; other statuses announce none, and a
    /// code this build does not know is an error, not a guess.
    #[test]
    fn the_clock_mode_crosses_the_status_and_unknown_codes_are_refused() {
        let clock = TickClock::new(0.01).unwrap();
        let mut m = status_msg(&clock, "/world", 0, fm::NodeStatus::STARTING, 0, "");
        assert_eq!(clock_of_status(&m), Ok(None));
        for mode in [ClockMode::Lockstep, ClockMode::Realtime] {
            m.clock = clock_code(mode);
            assert_eq!(clock_of_status(&m), Ok(Some(mode)));
        }
        m.clock = 7;
        assert_eq!(clock_of_status(&m), Err(7));
    }

    /// Every constraint crosses the wire and back unchanged, the codes are those of
    /// `msg/SafetyAction.msg`, and a report with an unknown code or a bad blend is refused.
    #[test]
    fn safety_reports_round_trip_and_refuse_nonsense() {
        let all = [
            None,
            Some(Constraint::Agent(7)),
            Some(Constraint::Obstacle(2)),
            Some(Constraint::Boundary),
            Some(Constraint::Edge(3)),
            Some(Constraint::Reach),
            Some(Constraint::Pitch),
            Some(Constraint::Undefined),
        ];
        let records: Vec<Record> = all
            .iter()
            .enumerate()
            .map(|(k, c)| Record {
                tick: k as u64,
                id: 4,
                action: Action {
                    lambda_force: 0.25,
                    lambda_torque: 1.0,
                    force_binding: *c,
                    torque_binding: all[(k + 1) % all.len()],
                    certified: k != 3,
                    saturated: k == 5,
                },
            })
            .collect();
        let clock = TickClock::new(0.01).unwrap();
        let m = safety_report_msg(&clock, 4, 100, &records);
        assert_eq!(safety_records(&m), Ok(records));
        let text = include_str!("../../msgs/msg/SafetyAction.msg");
        for (name, c) in [
            ("AGENT", Constraint::Agent(0)),
            ("OBSTACLE", Constraint::Obstacle(0)),
            ("BOUNDARY", Constraint::Boundary),
            ("EDGE", Constraint::Edge(0)),
            ("REACH", Constraint::Reach),
            ("PITCH", Constraint::Pitch),
            ("UNDEFINED", Constraint::Undefined),
        ] {
            assert!(
                text.contains(&format!("uint8 {name}={}", c.code().0)),
                "{name} is not {} in SafetyAction.msg",
                c.code().0
            );
        }
        let mut bad = m.clone();
        bad.actions[1].force_limit = 99;
        assert!(safety_records(&bad)
            .unwrap_err()
            .contains("unknown constraint code 99"));
        let mut bad = m;
        bad.actions[0].lambda_torque = f64::NAN;
        assert!(safety_records(&bad).unwrap_err().contains("lambda_torque"));
    }
}
