//! The judge: bodies' pose samples (and, if heard, the agents' wrenches) in, a [`World`] that
//! observes them tick by tick out ([`World::observe_start`], [`World::observe_tick`]), so that
//! the core's spec monitor,
//! recorder and summary judge a run whose plant is somewhere else. No I/O.

use formation_core::observe::{Observer, Refusals, Sample};
use formation_core::{AgentState, Scenario, World};
use nalgebra::Vector6;
use std::collections::BTreeMap;

/// What the judge could not use, and what it did not see.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Pose samples turned into states.
    pub samples: u64,
    /// Refused: a stamp before the body's last one, a NaN or infinite number, a quaternion
    /// far from unit length (a repeat of the last stamp is ignored, not refused).
    pub refused: Refusals,
    /// Refused: a stamp before 0 or after the run's last tick.
    pub out_of_run: u64,
    /// Ticks between two judged ticks for which no complete set of states came.
    pub missing_ticks: u64,
    /// Judged ticks recorded without every agent's wrench (its `u` columns are empty).
    pub ticks_without_u: u64,
}

/// The judge of one run.
pub struct Judge {
    world: World,
    period: f64,
    observers: Vec<Observer>,
    /// States by tick, until every body's is in.
    states: BTreeMap<u64, Vec<Option<AgentState>>>,
    /// Wrenches by the tick they were sent for.
    wrenches: BTreeMap<u64, Vec<Option<Vector6<f64>>>>,
    started: bool,
    pub counters: Counters,
}

impl Judge {
    pub fn new(s: &Scenario) -> Judge {
        Judge {
            world: World::new(s),
            period: s.control_period,
            observers: s.agents.iter().map(|_| Observer::new(0.0)).collect(),
            states: BTreeMap::new(),
            wrenches: BTreeMap::new(),
            started: false,
            counters: Counters::default(),
        }
    }

    fn n(&self) -> usize {
        self.observers.len()
    }

    fn tick_of(&self, t: f64) -> Option<u64> {
        let k = (t / self.period).round();
        (t >= 0.0 && k <= self.world.scenario().ticks() as f64).then_some(k as u64)
    }

    /// Body j's sample (odometry: pose and twist).
    pub fn on_sample(&mut self, j: usize, sample: &Sample) {
        let Some(k) = self.tick_of(sample.t) else {
            self.counters.out_of_run += 1;
            return;
        };
        match self.observers[j].observe(sample) {
            Ok(st) => {
                self.counters.samples += 1;
                let n = self.n();
                self.states.entry(k).or_insert_with(|| vec![None; n])[j] = Some(st);
            }
            Err(why) => self.counters.refused.count(why),
        }
    }

    /// Agent j's wrench for tick `k` (world frame), as it sent it.
    pub fn on_wrench(&mut self, j: usize, k: u64, u: Vector6<f64>) {
        let n = self.n();
        self.wrenches.entry(k).or_insert_with(|| vec![None; n])[j] = Some(u);
    }

    /// Judges every tick whose states are all in, in order; returns how many. A complete tick
    /// after an incomplete one moves the judge past the incomplete one (counted missing).
    pub fn advance(&mut self) -> usize {
        let mut judged = 0;
        loop {
            let Some((&k, _)) = self
                .states
                .iter()
                .find(|(_, v)| v.iter().all(Option::is_some))
            else {
                return judged;
            };
            let states: Vec<AgentState> = self.states[&k].iter().flatten().copied().collect();
            let now = self.world.tick();
            let ok = if !self.started {
                // the first complete tick: tick 0 normally; later if the judge started late
                self.counters.missing_ticks += k;
                self.started = true;
                self.world.observe_start(k, &states)
            } else {
                self.counters.missing_ticks += k.saturating_sub(now + 1);
                let u: Option<Vec<Vector6<f64>>> = self
                    .wrenches
                    .get(&now)
                    .and_then(|v| v.iter().copied().collect());
                if u.is_none() {
                    self.counters.ticks_without_u += 1;
                }
                self.world.observe_tick(k, &states, u.as_deref())
            };
            // every tick up to k is settled: what is older will never be judged
            self.states = self.states.split_off(&(k + 1));
            self.wrenches = self.wrenches.split_off(&k);
            if ok.is_ok() {
                judged += 1;
            }
        }
    }

    /// Whether the run's last tick was judged.
    pub fn done(&self) -> bool {
        self.started && self.world.done()
    }

    pub fn world(&self) -> &World {
        &self.world
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::observe::sample_of;
    use formation_core::{generate, sim};

    /// A run integrated by the core's own world, its odometry (pose and body-frame twist)
    /// and wrenches handed to the judge out of order and with a few samples lost and spoiled:
    /// the judge's rows agree with the world's to 1e-9 wherever it saw the tick.
    #[test]
    fn the_judge_sees_what_the_integrating_world_saw() {
        let mut s = generate::lattice(3, 1);
        s.t_final = 0.5;
        let mut agents = sim::Agents::new(&s);
        let mut w = World::new(&s);
        let mut judge = Judge::new(&s);
        let n = s.agents.len();
        let lost_tick = 20;
        let feed = |judge: &mut Judge, w: &World| {
            let k = w.tick();
            if k == lost_tick {
                // body 1's sample of this tick is lost; a spoiled copy of body 0's comes too
                let mut bad = sample_of(w.time(), &w.states()[0], true);
                bad.position[0] = f64::NAN;
                judge.on_sample(0, &bad);
                judge.on_sample(0, &sample_of(w.time(), &w.states()[0], true));
                judge.on_sample(2, &sample_of(w.time(), &w.states()[2], true));
                return;
            }
            for j in (0..n).rev() {
                judge.on_sample(j, &sample_of(w.time(), &w.states()[j], true));
            }
        };
        feed(&mut judge, &w);
        while !w.done() {
            let c = agents.controls(&w);
            for (j, u) in c.u.iter().enumerate() {
                judge.on_wrench(j, w.tick(), *u);
            }
            w.step_with(&c.u, &c.potentials).unwrap();
            feed(&mut judge, &w);
            judge.advance();
        }
        assert!(judge.done());
        let c = judge.counters;
        assert_eq!(c.missing_ticks, 1, "{c:?}");
        assert_eq!(c.refused.not_finite, 1, "{c:?}");
        assert_eq!(c.samples, (n as u64) * (s.ticks() + 1) - 1, "{c:?}");
        // the lost tick has no row in the judge's trajectory: rows are compared by time
        let rows = |csv: String| -> BTreeMap<String, Vec<f64>> {
            csv.lines()
                .skip(1)
                .map(|l| {
                    let f: Vec<&str> = l.split(',').collect();
                    (
                        f[0].to_string(),
                        f[1..]
                            .iter()
                            .map(|x| x.parse().unwrap_or(f64::NAN))
                            .collect(),
                    )
                })
                .collect()
        };
        let (a, b) = (
            rows(w.trajectory_csv()),
            rows(judge.world().trajectory_csv()),
        );
        assert_eq!(b.len(), a.len() - 1);
        for (t, rb) in &b {
            let ra = &a[t];
            for (c, (x, y)) in ra.iter().zip(rb).enumerate() {
                let same = x == y || (x.is_nan() && y.is_nan());
                assert!(
                    same || (x - y).abs() <= 1e-9 * (1.0 + x.abs()),
                    "t = {t}, column {c}: {x} vs {y}"
                );
            }
        }
        let (ea, eb) = (w.edge_errors(), judge.world().edge_errors());
        for (x, y) in ea.iter().zip(&eb) {
            assert!((x - y).abs() < 1e-9);
        }
    }

    #[test]
    fn samples_outside_the_run_are_counted_and_left_out() {
        let mut s = generate::lattice(2, 1);
        s.t_final = 0.1;
        let mut judge = Judge::new(&s);
        let st = World::new(&s).states()[0];
        judge.on_sample(0, &sample_of(-0.01, &st, true));
        judge.on_sample(0, &sample_of(0.5, &st, true));
        assert_eq!(judge.counters.out_of_run, 2);
        assert_eq!(judge.advance(), 0);
        assert!(!judge.done());
    }
}
