//! The wire types through RustDDS's own CDR encoder: exact round trips (every f64 bit for
//! bit) and the byte sizes a ROS 2 (Fast DDS / Cyclone) peer expects for the same .msg layout.

use byteorder::LittleEndian;
use formation_msgs::formation_msgs::{AgentState, GradientTerm, GradientTerms};
use ros_shell::ros2_client::dds::rustdds::cdr_encoding::{from_bytes, to_vec};
use ros_shell::{header, odometry, TickClock};

fn round_trip<T: serde::Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug>(
    v: &T,
) -> usize {
    let bytes = to_vec::<T, LittleEndian>(v).unwrap();
    let (back, used) = from_bytes::<T, LittleEndian>(&bytes).unwrap();
    assert_eq!(&back, v);
    assert_eq!(used, bytes.len());
    bytes.len()
}

#[test]
fn agent_state_is_exact_and_has_the_ros_layout() {
    let c = TickClock::new(0.01).unwrap();
    let m = AgentState {
        header: header(c.stamp(1234), "world"),
        tick: 1234,
        id: 3,
        x: [
            0.1,
            -2.5e-300,
            f64::MIN_POSITIVE,
            std::f64::consts::PI,
            -0.0,
            1e308,
        ],
        v: [1.0 / 3.0, 2.0, -7.25, 5e-324, 0.3, -0.7],
        active: true,
        controller: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
    };
    // header: stamp 8 + frame_id (4 + "world\0") = 18; pad to 24; tick 8 = 32; id 4 = 36;
    // pad to 40; x 48 = 88; v 48 = 136; active 1 = 137; controller 12 = 149. No length
    // prefix on the fixed arrays.
    assert_eq!(round_trip(&m), 149);
    let bytes = to_vec::<AgentState, LittleEndian>(&m).unwrap();
    let (back, _) = from_bytes::<AgentState, LittleEndian>(&bytes).unwrap();
    for (a, b) in back.x.iter().chain(&back.v).zip(m.x.iter().chain(&m.v)) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
}

#[test]
fn gradient_terms_round_trip() {
    let m = GradientTerms {
        header: header(Default::default(), "world"),
        tick: 7,
        source: 2,
        terms: vec![
            GradientTerm {
                target: 1,
                grad: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            },
            GradientTerm {
                target: 2,
                grad: [-1e-9, 0.0, 1e9, 0.5, 0.25, 0.125],
            },
        ],
    };
    // 18 -> pad 24, tick 8 = 32, source 4 = 36, sequence length 4 = 40,
    // each term: target 4, pad 4, grad 48 = 56.
    assert_eq!(round_trip(&m), 40 + 2 * 56);
}

#[test]
fn odometry_has_the_ros_layout() {
    let c = TickClock::new(0.01).unwrap();
    let m = odometry(
        c.stamp(5),
        "agent_1",
        &[1.0, 2.0, 3.0, 0.1, 0.2, 0.3],
        &[0.5; 6],
    );
    // header 18; child_frame_id 4 + 8 = 30; pad 32; pose 56 + covariance 288 = 376;
    // twist 48 + covariance 288 = 712.
    assert_eq!(round_trip(&m), 712);
}
