//! `monitor_node` (ROS 2 node `/monitor`): judges a formation run from the standard per-robot
//! topics alone, whoever integrates the bodies (`world_node`, another simulator, real robots).
//!
//! It reads every body's `nav_msgs/Odometry` on `/agent_<j>/odom` (remappable with
//! `--ros-args -r`; frames as REP 103/105 define them, `formation_core::observe`) and, if they
//! are heard, the agents' `/agent_<j>/wrench`. Each tick whose states are all in is judged by
//! the core's spec monitor and recorder ([`judge::Judge`]); at the end it writes the same run
//! folder as a `world_node` run (`summary.json`, `summary.txt`, `trajectory.csv`,
//! `scenario.yaml`; `formation plot DIR` draws the figures), with `observed` in the summary
//! saying what it saw and could not use.
//!
//! It judges at the control ticks only: the world's own monitor also checks every physics step
//! between two ticks, so the run-wide margins here can only be larger (docs/distributed.md,
//! "The monitor").

use anyhow::Context as _;
use clap::Parser;
use formation_core::run::{Mode, RunMeta};
use formation_core::safety_log::SafetyLog;
use formation_core::summary::{Observed, Summary};
use formation_msgs::geometry_msgs::WrenchStamped;
use formation_msgs::nav_msgs::Odometry;
use log::{error, info, warn};
use ros_shell::convert as cv;
use ros_shell::names::{self, agent_topic};
use ros_shell::node::{self as nd, NodeArgs};
use ros_shell::process::{self, exit, Abort};
use ros_shell::{qos, Shell, Sub, TickClock};
use std::path::PathBuf;
use std::time::{Duration, Instant};

mod judge;

#[derive(Parser, Debug)]
#[command(
    name = "monitor_node",
    about = "Judges a formation run from the bodies' odometry topics (ROS 2 node /monitor)"
)]
struct Args {
    #[command(flatten)]
    node: NodeArgs,
    /// Output folder: summary.json, summary.txt, trajectory.csv, scenario.yaml (created).
    #[arg(long, default_value = "out/monitor")]
    out: PathBuf,
    /// The processes of the run, for summary.json's `processes` (`formation launch` passes
    /// them; alone, the monitor counts itself).
    #[arg(long, default_value_t = 1)]
    processes: u32,
}

fn main() {
    process::init_logging();
    process::install_signal_handlers();
    let (argv, ros) = nd::command_line();
    let args = Args::parse_from(argv);
    let code = match ros
        .map_err(|e| Abort::BadInput(format!("{e:#}")))
        .and_then(|ros| run(&args, ros))
    {
        Ok(code) => code,
        Err(abort) => {
            match &abort {
                Abort::BadInput(m) | Abort::Failed(m) => error!("/monitor: {m}"),
                Abort::Interrupted(sig) => info!("/monitor: stopped by signal {sig}"),
            }
            abort.exit_code()
        }
    };
    std::process::exit(code);
}

fn run(args: &Args, ros: ros_shell::ros_args::RosArgs) -> Result<i32, Abort> {
    let bad = |e: anyhow::Error| Abort::BadInput(format!("{e:#}"));
    let s = args.node.load().map_err(bad)?;
    let clock = TickClock::new(s.control_period).map_err(bad)?;
    let domain = args.node.domain().map_err(bad)?;
    let mut sh = Shell::with_ros_args("monitor", domain, ros, None)?;
    let ids: Vec<u32> = s.agents.iter().map(|a| a.id).collect();
    let mut odom: Vec<Sub<Odometry>> = Vec::new();
    let mut wrench: Vec<Sub<WrenchStamped>> = Vec::new();
    for &id in &ids {
        // Reliable, as the plant's odometry writer (`qos::tools`): a judge should miss nothing.
        odom.push(sh.subscription(&agent_topic(id, names::ODOM), qos::tools())?);
        wrench.push(sh.subscription(&agent_topic(id, names::WRENCH), qos::best_effort())?);
    }
    info!(
        "/monitor: scenario {:?}, {} bodies, {} ticks of {} s, domain {domain}",
        s.name,
        ids.len(),
        s.ticks(),
        s.control_period
    );
    let mut judge = judge::Judge::new(&s);
    let t0 = Instant::now();
    let mut first: Option<Instant> = None;
    let mut last_sample = Instant::now();
    let mut last_progress = Instant::now();
    let idle = args.node.tick_timeout;
    let outcome = loop {
        if ros_shell::stop_requested() {
            break Err(Abort::Interrupted(ros_shell::stop_signal()));
        }
        sh.wait(Duration::from_millis(50))?;
        for (j, sub) in odom.iter().enumerate() {
            for m in sub.take_all()? {
                judge.on_sample(j, &cv::sample_of_odometry(&m));
                last_sample = Instant::now();
                first.get_or_insert(last_sample);
            }
        }
        for (j, sub) in wrench.iter().enumerate() {
            for m in sub.take_all()? {
                if let Some(k) = clock.tick_of(m.header.stamp) {
                    let (f, t) = (&m.wrench.force, &m.wrench.torque);
                    judge.on_wrench(j, k, nalgebra::Vector6::new(f.x, f.y, f.z, t.x, t.y, t.z));
                }
            }
        }
        if judge.advance() > 0 && last_progress.elapsed() >= Duration::from_secs(1) {
            last_progress = Instant::now();
            // what `formation launch --plant` shows as the run's progress
            let since = first.map_or(Duration::ZERO, |f| f.elapsed());
            eprintln!("{}", process::Progress::of(judge.world(), since));
        }
        if judge.done() {
            break Ok(());
        }
        match first {
            None if t0.elapsed() > args.node.startup_timeout => {
                break Err(Abort::Failed(format!(
                    "no odometry within {:.0} s on {}",
                    args.node.startup_timeout.as_secs_f64(),
                    sh.resolve(&agent_topic(ids[0], names::ODOM))
                )))
            }
            Some(_) if last_sample.elapsed() > idle => {
                warn!(
                    "/monitor: no odometry for {:.1} s before the run's last tick: judging what came",
                    idle.as_secs_f64()
                );
                break Ok(());
            }
            _ => {}
        }
    };
    // Stopped by a signal after some ticks were judged: what was judged is still written.
    let interrupted = match outcome {
        Ok(()) => false,
        Err(Abort::Interrupted(_)) if judge.counters.samples > 0 => true,
        Err(a) => return Err(a),
    };
    let w = judge.world();
    let c = judge.counters;
    let mut summary = Summary::of(
        w,
        RunMeta {
            mode: Mode::Distributed,
            clock: args.node.clock,
            wall_s: first.map_or(0.0, |f| f.elapsed().as_secs_f64()),
            processes: args.processes,
        },
    );
    summary.observed = Some(Observed {
        source: "odometry".into(),
        samples: c.samples,
        refused_stale: c.refused.stale,
        refused_not_finite: c.refused.not_finite,
        refused_not_unit: c.refused.not_unit,
        outside_the_run: c.out_of_run,
        missing_ticks: c.missing_ticks,
        ticks_without_u: c.ticks_without_u,
        complete: judge.done(),
    });
    process::write_run_folder(&args.out, &s, w, &SafetyLog::default(), &summary)
        .context("writing the run folder")?;
    info!(
        "/monitor: judged {} ticks ({} samples; {} missing ticks, {} refused); all specs held: {}; wrote {}",
        w.tick(),
        c.samples,
        c.missing_ticks,
        c.refused.total() + c.out_of_run,
        summary.all_specs_held,
        args.out.display()
    );
    if interrupted {
        return Ok(exit::INTERRUPTED);
    }
    if !judge.done() {
        warn!("/monitor: the run's last tick was not seen: the summary covers what came");
        return Ok(exit::RUN_FAILED);
    }
    Ok(exit::OK)
}
