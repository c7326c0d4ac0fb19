//! A uniform spatial hash grid, so that neighbour queries cost O(neighbours) instead of O(N):
//! the in-process simulator and the spec monitor use it for large teams.

use crate::control::Observation;
use crate::monitor::GRID_MIN_AGENTS;
use crate::scenario::Scenario;
use nalgebra::Vector3;
use std::borrow::Cow;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Cells are keyed by one u64 mixed from the three cell coordinates. Two cells may share a
/// key; that only adds candidates, and every query returns a superset anyway.
#[derive(Default, Clone, Copy)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ *b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = v;
    }
}

type CellMap = HashMap<u64, Vec<usize>, BuildHasherDefault<KeyHasher>>;

fn mix([x, y, z]: [i64; 3]) -> u64 {
    let h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^ (h >> 29)
}

/// Points bucketed into cubic cells of side `cell`.
#[derive(Debug, Clone)]
pub struct Grid {
    cell: f64,
    buckets: CellMap,
}

impl Grid {
    /// Buckets `points` (by index) into cells of side `cell` (> 0).
    pub fn new<'a>(cell: f64, points: impl IntoIterator<Item = &'a Vector3<f64>>) -> Grid {
        let mut buckets = CellMap::default();
        for (k, p) in points.into_iter().enumerate() {
            buckets.entry(mix(key(cell, p))).or_default().push(k);
        }
        Grid { cell, buckets }
    }

    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Indices of every point in the 27 cells around `p`: a superset of the points within
    /// distance `cell` of `p`, in a deterministic order (an index may repeat when two cells
    /// share a key).
    pub fn around(&self, p: &Vector3<f64>) -> impl Iterator<Item = usize> + '_ {
        let [x, y, z] = key(self.cell, p);
        (-1..=1).flat_map(move |dx| {
            (-1..=1).flat_map(move |dy| {
                (-1..=1).flat_map(move |dz| {
                    self.buckets
                        .get(&mix([x + dx, y + dy, z + dz]))
                        .map(|v| v.as_slice())
                        .unwrap_or(&[])
                        .iter()
                        .copied()
                })
            })
        })
    }
}

/// What each agent could sense: all observations for small teams; for large ones only those in
/// the grid cells around it (a superset of its sensed set, since the cell is the largest
/// sensing radius). The sensing model itself ([`crate::control::sensed`]) still decides, so the
/// result is the same as with every observation.
#[derive(Debug, Clone)]
pub struct Candidates {
    obs: Vec<Observation>,
    grid: Option<Grid>,
}

impl Candidates {
    pub fn new(s: &Scenario, obs: Vec<Observation>) -> Candidates {
        let finite = obs.iter().all(|o| o.x.iter().all(|v| v.is_finite()));
        let grid = (obs.len() > GRID_MIN_AGENTS && finite).then(|| {
            let cell = s
                .agents
                .iter()
                .map(|a| a.sensing_radius)
                .fold(0.0, f64::max);
            let pos: Vec<Vector3<f64>> = obs
                .iter()
                .map(|o| o.x.fixed_rows::<3>(0).into_owned())
                .collect();
            Grid::new(cell, &pos)
        });
        Candidates { obs, grid }
    }

    pub fn all(&self) -> &[Observation] {
        &self.obs
    }

    /// The observations agent number `k` (index into the observations) could sense.
    pub fn of(&self, k: usize) -> Cow<'_, [Observation]> {
        match &self.grid {
            None => Cow::Borrowed(&self.obs),
            Some(g) => {
                let p = self.obs[k].x.fixed_rows::<3>(0).into_owned();
                Cow::Owned(g.around(&p).map(|j| self.obs[j]).collect())
            }
        }
    }
}

fn key(cell: f64, p: &Vector3<f64>) -> [i64; 3] {
    // Non-finite coordinates all land in one cell; callers treat them as violations anyway.
    let f = |v: f64| {
        if v.is_finite() {
            (v / cell).floor() as i64
        } else {
            i64::MIN
        }
    };
    [f(p.x), f(p.y), f(p.z)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{lattice, Rng};
    use crate::monitor::margins;
    use crate::state::AgentState;

    /// The grid-based inter-agent margin equals the all-pairs one, dense team or sparse.
    #[test]
    fn grid_margin_equals_all_pairs() {
        for spread in [1.0, 6.0] {
            let mut s = lattice(300, 9);
            let states: Vec<AgentState> = s
                .agents
                .iter()
                .map(|a| AgentState::at_rest(a.p0 * spread, a.q0))
                .collect();
            s.workspace_radius *= spread;
            let fast = margins(&s, &states).agent_collision;
            let mut brute = f64::INFINITY;
            for i in 0..states.len() {
                for j in i + 1..states.len() {
                    let gap = (states[i].position() - states[j].position()).norm()
                        - (s.agents[i].radius + s.agents[j].radius);
                    brute = brute.min(gap);
                }
            }
            assert_eq!(fast.value, brute, "spread {spread}");
        }
    }

    /// The in-process run of a large team is the same with and without the grid.
    #[test]
    fn candidates_do_not_change_the_controls() {
        let s = lattice(250, 4);
        let w = crate::World::new(&s);
        let near = Candidates::new(&s, w.observations());
        assert!(near.grid.is_some());
        for (k, a) in s.agents.iter().enumerate().step_by(7) {
            let x = near.all()[k].x;
            let full = crate::control::gradient_terms(&s, a.id, &x, near.all());
            let fast = crate::control::gradient_terms(&s, a.id, &x, &near.of(k));
            assert_eq!(full, fast);
        }
    }

    /// Every point within `cell` of a query is among `around`.
    #[test]
    fn around_is_a_superset_of_the_ball() {
        let mut rng = Rng::new(3);
        let pts: Vec<Vector3<f64>> = (0..500)
            .map(|_| {
                Vector3::new(
                    rng.uniform(-10.0, 10.0),
                    rng.uniform(-10.0, 10.0),
                    rng.uniform(-10.0, 10.0),
                )
            })
            .collect();
        let g = Grid::new(2.5, &pts);
        for q in pts.iter().take(50) {
            let near: Vec<usize> = g.around(q).collect();
            for (k, p) in pts.iter().enumerate() {
                if (p - q).norm() <= 2.5 {
                    assert!(near.contains(&k));
                }
            }
        }
    }
}
