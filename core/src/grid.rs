//! A uniform spatial hash grid, so that neighbour queries cost O(neighbours) instead of O(N):
//! the in-process simulator and the spec monitor use it for large teams.

use crate::control::Observation;
use crate::scenario::Scenario;
use nalgebra::Vector3;
use std::borrow::Cow;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Teams larger than this use the spatial grids (the spec monitor's inter-agent margin, the
/// in-process sensing, [`Candidates`]); smaller ones compare every pair.
pub const GRID_MIN_AGENTS: usize = 200;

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

/// A dense uniform grid over the bounding box of a point set: the points sorted by cell
/// (x slowest, z fastest; ascending index inside a cell), so that a neighbourhood is 9
/// contiguous runs of indices. Built in O(N) by a counting sort; no hashing, no allocation per
/// query. `None` when a coordinate is not finite or the box would need far more cells than points.
#[derive(Debug, Clone, Default)]
pub struct CellGrid {
    cell: f64,
    origin: [i64; 3],
    dims: [usize; 3],
    /// `start[c]..start[c + 1]` is the run of cell `c` in `items`.
    start: Vec<u32>,
    items: Vec<u32>,
    /// Cell of every point (scratch, kept to avoid reallocating).
    of: Vec<u32>,
}

impl CellGrid {
    /// Buckets `points` into cubic cells of side `cell` (> 0); `false` (and an unusable grid) when
    /// a coordinate is not finite or the bounding box is too sparse to be worth a dense grid.
    pub fn rebuild(&mut self, cell: f64, points: &[Vector3<f64>]) -> bool {
        self.cell = cell;
        self.start.clear();
        self.items.clear();
        self.of.clear();
        let n = points.len();
        if n == 0 || n >= u32::MAX as usize || !(cell > 0.0 && cell.is_finite()) {
            return false;
        }
        let mut lo = [i64::MAX; 3];
        let mut hi = [i64::MIN; 3];
        for p in points {
            let k = key(cell, p);
            for a in 0..3 {
                if k[a] == i64::MIN || k[a].unsigned_abs() > 1 << 40 {
                    return false;
                }
                lo[a] = lo[a].min(k[a]);
                hi[a] = hi[a].max(k[a]);
            }
        }
        let dims = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as usize);
        let cells = dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]);
        if cells > 8 * n + 4096 {
            return false;
        }
        self.origin = lo;
        self.dims = dims;
        self.start.resize(cells + 1, 0);
        for p in points {
            let k = key(cell, p);
            let c = ((k[0] - lo[0]) as usize * dims[1] + (k[1] - lo[1]) as usize) * dims[2]
                + (k[2] - lo[2]) as usize;
            self.of.push(c as u32);
            self.start[c + 1] += 1;
        }
        for c in 0..cells {
            self.start[c + 1] += self.start[c];
        }
        self.items.resize(n, 0);
        let mut next = self.start.clone();
        for (k, &c) in self.of.iter().enumerate() {
            let slot = &mut next[c as usize];
            self.items[*slot as usize] = k as u32;
            *slot += 1;
        }
        true
    }

    pub fn cell(&self) -> f64 {
        self.cell
    }

    /// Calls `f` with every point index in the 27 cells around point number `k` of the last
    /// rebuild: a superset of the points within distance `cell` of it, each exactly once.
    pub fn for_each_around(&self, k: usize, f: impl FnMut(usize)) {
        self.for_each_within(k, 1, f)
    }

    /// Calls `f` with every point index in the `(2 reach + 1)^3` cells around point number `k`
    /// of the last rebuild: a superset of the points within distance `reach * cell` of it, each
    /// exactly once.
    pub fn for_each_within(&self, k: usize, reach: usize, mut f: impl FnMut(usize)) {
        let [nx, ny, nz] = self.dims;
        let c = self.of[k] as usize;
        let (x, y, z) = (c / (ny * nz), (c / nz) % ny, c % nz);
        let z0 = z.saturating_sub(reach);
        let z1 = (z + reach).min(nz - 1);
        for xx in x.saturating_sub(reach)..=(x + reach).min(nx - 1) {
            for yy in y.saturating_sub(reach)..=(y + reach).min(ny - 1) {
                let row = (xx * ny + yy) * nz;
                let (a, b) = (
                    self.start[row + z0] as usize,
                    self.start[row + z1 + 1] as usize,
                );
                for &j in &self.items[a..b] {
                    f(j as usize);
                }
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

    /// Every point within `reach * cell` of a point is among `for_each_within`, once; the same
    /// as the hashed grid for reach 1.
    #[test]
    fn cell_grid_covers_the_ball_once() {
        let mut rng = Rng::new(5);
        let pts: Vec<Vector3<f64>> = (0..400)
            .map(|_| {
                Vector3::new(
                    rng.uniform(-10.0, 10.0),
                    rng.uniform(-3.0, 3.0),
                    rng.uniform(-10.0, 0.0),
                )
            })
            .collect();
        let mut g = CellGrid::default();
        assert!(g.rebuild(1.25, &pts));
        for reach in [1, 2] {
            for (k, q) in pts.iter().enumerate().take(60) {
                let mut near = Vec::new();
                g.for_each_within(k, reach, |j| near.push(j));
                let mut unique = near.clone();
                unique.sort_unstable();
                unique.dedup();
                assert_eq!(unique.len(), near.len());
                for (j, p) in pts.iter().enumerate() {
                    if (p - q).norm() <= reach as f64 * 1.25 {
                        assert!(near.contains(&j));
                    }
                }
            }
        }
        assert!(!g.rebuild(1.0, &[Vector3::new(f64::NAN, 0.0, 0.0)]));
        assert!(!g.rebuild(1e-6, &pts), "too sparse for a dense grid");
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
