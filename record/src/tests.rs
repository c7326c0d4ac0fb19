//! Round trips through the `mcap` crate's own reader.

use super::*;
use formation_core::{sim as core_sim, validate};
use formation_msgs::formation_msgs::{AgentState, GradientTerms};
use formation_msgs::geometry_msgs::WrenchStamped;
use formation_msgs::nav_msgs::Odometry;
use formation_msgs::rosgraph_msgs::Clock;
use ros_shell::{header, TickClock};
use std::collections::BTreeMap;

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap()
}

fn scenario(name: &str, t_final: Option<f64>) -> formation_core::Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../config")
        .join(name);
    let text = std::fs::read_to_string(&p).unwrap();
    let (mut s, report) = validate::load(&text, &p.display().to_string()).unwrap();
    assert!(report.is_ok(), "{report}");
    if let Some(t) = t_final {
        s.t_final = t;
    }
    s
}

#[test]
fn encoding_is_the_wire_encoding() {
    let c = TickClock::new(0.01).unwrap();
    let m = AgentState {
        header: header(c.stamp(7), "world"),
        tick: 7,
        id: 3,
        x: [0.1, -0.2, 0.3, 1e-300, -0.0, 3.5],
        v: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        active: true,
        controller: [7; 12],
    };
    let bytes = encode(&m).unwrap();
    assert_eq!(&bytes[..4], &CDR_LE_HEADER);
    // 149 bytes of ROS 2 layout (see ros_shell/tests/cdr_layout.rs) after the header.
    assert_eq!(bytes.len(), 4 + 149);
    let wire = cdr_encoding::to_vec::<AgentState, LittleEndian>(&m).unwrap();
    assert_eq!(&bytes[4..], &wire[..]);
    let back: AgentState = decode(&bytes).unwrap();
    assert_eq!(back, m);
    assert!(decode::<AgentState>(&[0, 0, 0, 0]).is_err());
}

#[test]
fn a_small_file_round_trips_through_the_mcap_reader() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub/small.mcap");
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let rec = Recorder::create(
            &path,
            &Options {
                compression,
                chunk_size: 512, // several chunks
                reorder_window_ns: 20,
                ..Options::default()
            },
        )
        .unwrap();
        rec.metadata(
            "formation",
            &BTreeMap::from([("scenario".to_string(), "x".to_string())]),
        )
        .unwrap();
        rec.attach("scenario.yaml", "application/yaml", b"name: x\n")
            .unwrap();
        let t = |ns| Time::from_nanos(ns);
        // Out of order within the window: written in log-time order.
        rec.write("/clock", &Clock { clock: t(10) }, t(10)).unwrap();
        rec.write("/clock", &Clock { clock: t(0) }, t(0)).unwrap();
        let w = WrenchStamped {
            header: header(t(5), "world"),
            ..Default::default()
        };
        rec.write("/agent_1/wrench", &w, t(5)).unwrap();
        rec.advance(t(40)).unwrap(); // flushes everything up to 20 ns
                                     // Older than what was written: still recorded, counted late.
        rec.write("/clock", &Clock { clock: t(3) }, t(3)).unwrap();
        for k in 0..50u64 {
            rec.write("/clock", &Clock { clock: t(100 + k) }, t(100 + k))
                .unwrap();
        }
        // One topic, one type.
        assert!(rec.write("/clock", &w, t(200)).is_err());
        assert!(rec.error().is_some());
        // After an error nothing more is written.
        assert!(rec.write("/x", &w, t(300)).is_err());
        let r = rec.finish();
        assert!(r.is_err(), "the kept error is reported at the end");

        // The file is complete and valid anyway.
        let bytes = read(&path);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let stats = summary.stats.as_ref().unwrap();
        assert_eq!(stats.message_count, 54);
        assert_eq!(stats.channel_count, 2);
        assert_eq!(stats.schema_count, 2);
        assert_eq!(stats.metadata_count, 1);
        assert_eq!(stats.attachment_count, 1);
        assert!(summary.chunk_indexes.len() > 1);
        let mut topics = BTreeMap::new();
        let mut times = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "ros2msg");
            assert_eq!(m.channel.message_encoding, "cdr");
            assert_eq!(m.log_time, m.publish_time);
            topics
                .entry(m.channel.topic.clone())
                .or_insert_with(|| (schema.name.clone(), 0))
                .1 += 1;
            if m.channel.topic == "/clock" {
                let c: Clock = decode(&m.data).unwrap();
                assert_eq!(nanos(c.clock), m.log_time);
            } else {
                let back: WrenchStamped = decode(&m.data).unwrap();
                assert_eq!(back, w);
            }
            times.push(m.log_time);
        }
        assert_eq!(
            topics,
            BTreeMap::from([
                (
                    "/clock".to_string(),
                    ("rosgraph_msgs/msg/Clock".to_string(), 53)
                ),
                (
                    "/agent_1/wrench".to_string(),
                    ("geometry_msgs/msg/WrenchStamped".to_string(), 1)
                ),
            ])
        );
        assert_eq!(&times[..4], &[0, 5, 10, 3]);
        assert!(times[4..].windows(2).all(|w| w[0] <= w[1]));
        let header = mcap::read::footer(&bytes).unwrap();
        let _ = header;
    }
}

#[test]
fn the_header_names_the_ros2_profile_and_schemas_hold_full_definitions() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("p.mcap");
    let rec = Recorder::create(&path, &Options::default()).unwrap();
    rec.write("/agent_2/odom", &Odometry::default(), Time::default())
        .unwrap();
    let stats = rec.finish().unwrap();
    assert_eq!(stats.messages, 1);
    assert_eq!(stats.late, 0);
    let bytes = read(&path);
    assert!(stats.bytes as usize == bytes.len());
    let mut found_header = false;
    for r in mcap::read::LinearReader::new(&bytes).unwrap() {
        match r.unwrap() {
            mcap::records::Record::Header(h) => {
                assert_eq!(h.profile, "ros2");
                found_header = true;
            }
            mcap::records::Record::Schema { header, data } => {
                assert_eq!(header.name, "nav_msgs/msg/Odometry");
                assert_eq!(header.encoding, "ros2msg");
                let text = std::str::from_utf8(&data).unwrap();
                assert_eq!(text, schema::full_text("nav_msgs/msg/Odometry").unwrap());
                assert!(text.contains("\nMSG: builtin_interfaces/Time\n"));
            }
            _ => {}
        }
    }
    assert!(found_header);
}

#[test]
fn dropping_an_unfinished_recorder_leaves_a_valid_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.mcap");
    {
        let rec = Recorder::create(
            &path,
            &Options {
                reorder_window_ns: 1_000_000_000,
                ..Options::default()
            },
        )
        .unwrap();
        for k in 0..10 {
            rec.write("/clock", &Clock::default(), Time::from_nanos(k))
                .unwrap();
        }
    }
    let bytes = read(&path);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert_eq!(summary.stats.unwrap().message_count, 10);
}

/// `formation simulate --record` steps the world exactly as the simulator does, and records
/// T + 1 world messages and T agent messages per agent and topic, each equal to the state,
/// input and terms of its tick.
#[test]
fn recorded_simulation_is_the_simulation() {
    let s = scenario("paper.yaml", Some(0.5));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let rec = Recorder::create(&path, &Options::default()).unwrap();
    sim::describe_run(&rec, &s, "in_process", "lockstep").unwrap();
    let mut ticks_seen = 0;
    let (w, _) = sim::simulate(&s, formation_core::sim::Agents::new(&s), &rec, |_| {
        ticks_seen += 1
    })
    .unwrap();
    let stats = rec.finish().unwrap();
    let reference = core_sim::run(&s, |_| {});
    assert_eq!(w.trajectory_csv(), reference.trajectory_csv());
    let t = s.ticks();
    assert_eq!(ticks_seen, t);
    assert_eq!(t, 50);
    let n = s.agents.len() as u64;
    assert_eq!(stats.messages, (t + 1) * (2 * n + 1) + t * 2 * n);
    assert_eq!(stats.late, 0);

    let clock = TickClock::new(s.control_period).unwrap();
    let rows: Vec<Vec<f64>> = reference
        .trajectory_csv()
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| {
                    if v.is_empty() {
                        f64::NAN
                    } else {
                        v.parse().unwrap()
                    }
                })
                .collect()
        })
        .collect();
    let bytes = read(&path);
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut last = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        assert!(m.log_time >= last, "log-time order");
        last = m.log_time;
        let topic = m.channel.topic.as_str();
        *counts.entry(topic.to_string()).or_default() += 1;
        let k = (m.log_time / clock.period_ns) as usize;
        let agent = |id: u32| s.index_of(id).unwrap();
        let col = |i: usize, c: usize| rows[k][1 + 20 * i + c];
        if topic.ends_with("/state") {
            let st: AgentState = decode(&m.data).unwrap();
            assert_eq!(st.tick as usize, k);
            let i = agent(st.id);
            for c in 0..6 {
                assert_eq!(st.x[c].to_bits(), col(i, c).to_bits());
                assert_eq!(st.v[c].to_bits(), col(i, 6 + c).to_bits());
            }
        } else if topic.ends_with("/wrench") {
            let u: WrenchStamped = decode(&m.data).unwrap();
            let id: u32 = topic[7..topic.len() - 7].parse().unwrap();
            let i = agent(id);
            let got = [
                u.wrench.force.x,
                u.wrench.force.y,
                u.wrench.force.z,
                u.wrench.torque.x,
                u.wrench.torque.y,
                u.wrench.torque.z,
            ];
            for (c, g) in got.iter().enumerate() {
                assert_eq!(g.to_bits(), col(i, 14 + c).to_bits());
            }
            assert_eq!(clock.tick_of(u.header.stamp), Some(k as u64));
        } else if topic.ends_with("/gradient_terms") {
            let g: GradientTerms = decode(&m.data).unwrap();
            assert_eq!(g.tick as usize, k);
            assert!(g.terms.iter().any(|x| x.target == g.source));
            assert!(g.terms.windows(2).all(|w| w[0].target < w[1].target));
        } else if topic == "/clock" {
            let c: Clock = decode(&m.data).unwrap();
            assert_eq!(nanos(c.clock), m.log_time);
        } else {
            assert!(topic.ends_with("/odom"), "{topic}");
        }
    }
    for a in &s.agents {
        let id = a.id;
        for (leaf, want) in [
            ("state", t + 1),
            ("odom", t + 1),
            ("wrench", t),
            ("gradient_terms", t),
        ] {
            assert_eq!(
                counts[&format!("/agent_{id}/{leaf}")],
                want,
                "{leaf} of {id}"
            );
        }
    }
    assert_eq!(counts["/clock"], t + 1);
}

/// `cargo test --release -p formation_record -- --ignored --nocapture cost`: what recording
/// costs the in-process paper run, per compression.
#[test]
#[ignore]
fn cost_of_recording_the_paper_run() {
    let s = scenario("paper.yaml", None);
    let t0 = std::time::Instant::now();
    let _ = core_sim::run(&s, |_| {});
    let plain = t0.elapsed().as_secs_f64();
    println!(
        "no recording: {:.3} s ({:.0} ticks/s)",
        plain,
        s.ticks() as f64 / plain
    );
    let dir = tempfile::tempdir().unwrap();
    for compression in [Compression::None, Compression::Lz4, Compression::Zstd] {
        let path = dir.path().join("run.mcap");
        let t0 = std::time::Instant::now();
        let rec = Recorder::create(
            &path,
            &Options {
                compression,
                ..Options::default()
            },
        )
        .unwrap();
        let _ = sim::simulate(&s, formation_core::sim::Agents::new(&s), &rec, |_| {}).unwrap();
        let stats = rec.finish().unwrap();
        let dt = t0.elapsed().as_secs_f64();
        println!(
            "{compression:?}: {dt:.3} s ({:.0} ticks/s), {stats}",
            s.ticks() as f64 / dt
        );
    }
}

/// (channel, sequence, log time, bytes)
type KeptMessage = (u16, u32, u64, Vec<u8>);

/// A sink that keeps what it gets, for the fan-out tests.
#[derive(Default)]
struct Kept {
    channels: std::rc::Rc<RefCell<Vec<(String, String, bool)>>>,
    messages: std::rc::Rc<RefCell<Vec<KeptMessage>>>,
    wants: bool,
}

impl Sink for Kept {
    fn describe(&self) -> String {
        "kept".into()
    }
    fn add_channel(&mut self, ch: &ChannelInfo) -> Result<()> {
        let full = ch
            .schema
            .starts_with(schema::msg_text(&ch.type_name).unwrap());
        self.channels
            .borrow_mut()
            .push((ch.topic.clone(), ch.type_name.clone(), full));
        Ok(())
    }
    fn wants(&self, _ch: &ChannelInfo) -> bool {
        self.wants
    }
    fn message(&mut self, ch: &ChannelInfo, seq: u32, log_time: u64, data: &[u8]) -> Result<()> {
        self.messages
            .borrow_mut()
            .push((ch.id, seq, log_time, data.to_vec()));
        Ok(())
    }
    fn finish(&mut self) -> Result<Stats> {
        Ok(Stats::default())
    }
}

/// One channel list, one encoding: the file and a second sink get the same channels and the
/// same bytes; a topic the file excludes goes to the other sink only; a sink that wants
/// nothing gets no bytes and costs no encoding.
#[test]
fn sinks_share_the_channels_and_the_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fan.mcap");
    let kept = Kept {
        wants: true,
        ..Kept::default()
    };
    let (channels, messages) = (kept.channels.clone(), kept.messages.clone());
    let file = McapSink::create(
        &path,
        &Options {
            exclude_topics: vec!["/tf".into()],
            ..Options::default()
        },
    )
    .unwrap();
    let rec = Recorder::new(vec![Box::new(file), Box::new(kept)]);
    let t = |ns| Time::from_nanos(ns);
    for k in 0..3 {
        rec.write("/clock", &Clock { clock: t(k) }, t(k)).unwrap();
        let tf = formation_msgs::tf2_msgs::TFMessage::default();
        rec.write("/tf", &tf, t(k)).unwrap();
    }
    let stats = rec.finish().unwrap();
    assert_eq!(stats.messages, 3);
    assert_eq!(stats.topics.len(), 1);
    assert_eq!(
        *channels.borrow(),
        vec![
            ("/clock".into(), "rosgraph_msgs/msg/Clock".into(), true),
            ("/tf".into(), "tf2_msgs/msg/TFMessage".into(), true),
        ]
    );
    let kept = messages.borrow();
    assert_eq!(kept.len(), 6);
    let bytes = read(&path);
    let in_file: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(in_file.len(), 3);
    for (m, k) in in_file.iter().zip(kept.iter().filter(|k| k.0 == 0)) {
        assert_eq!((m.sequence, m.log_time, &m.data[..]), (k.1, k.2, &k.3[..]));
    }

    // A sink that wants nothing now.
    let idle = Kept::default();
    let got = idle.messages.clone();
    let rec = Recorder::new(vec![Box::new(idle)]);
    rec.write("/clock", &Clock::default(), t(0)).unwrap();
    assert!(got.borrow().is_empty());
}
