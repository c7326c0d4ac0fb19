//! Random feasible scenarios for benchmarks and property tests (deterministic from a seed).
//!
//! Agents sit on a jittered cubic lattice; the formation is a jittered copy of the lattice, and
//! the formation graph joins lattice neighbours (so every edge starts inside sensing range, its
//! desired distance is inside (r_i + r_j, d_i), and the displacements are consistent around every
//! cycle because they all come from one target configuration).

use crate::potential::Barriers;
use crate::scenario::{AgentParams, Edge, Scenario};
use nalgebra::{Vector3, Vector6};

/// SplitMix64: a small, good, dependency-free generator.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Lattice spacing [m] of the generated scenarios.
pub const SPACING: f64 = 2.0;

/// A random feasible scenario of `n` agents (radius 0.25 m, sensing radius 3 m, mass 10 kg).
pub fn lattice(n: usize, seed: u64) -> Scenario {
    let mut rng = Rng::new(seed);
    let side = (n as f64).cbrt().ceil() as usize;
    let cell = |k: usize| {
        Vector3::new(
            (k % side) as f64,
            ((k / side) % side) as f64,
            (k / (side * side)) as f64,
        )
    };
    let centre = Vector3::repeat((side as f64 - 1.0) / 2.0);
    let jitter = |rng: &mut Rng, a: f64| {
        Vector3::new(rng.uniform(-a, a), rng.uniform(-a, a), rng.uniform(-a, a))
    };
    let mut agents = Vec::with_capacity(n);
    let mut target = Vec::with_capacity(n);
    for k in 0..n {
        let base = (cell(k) - centre) * SPACING;
        agents.push(AgentParams {
            id: k as u32 + 1,
            radius: 0.25,
            sensing_radius: 3.0,
            mass: 10.0,
            inertia: Vector3::new(1.0, 1.2, 1.4),
            k: 30.0,
            p0: base + jitter(&mut rng, 0.3),
            q0: jitter(&mut rng, 0.2),
        });
        let p = base * 0.9 + jitter(&mut rng, 0.2);
        let q = jitter(&mut rng, 0.3);
        target.push(Vector6::new(p.x, p.y, p.z, q.x, q.y, q.z));
    }
    let mut edges = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let d = cell(i) - cell(j);
            // lattice neighbours along one axis
            if (d.abs().sum() - 1.0).abs() < 1e-9 {
                edges.push(Edge {
                    i: i as u32 + 1,
                    j: j as u32 + 1,
                    x_des: target[i] - target[j],
                });
            }
        }
    }
    let extent = side as f64 * SPACING;
    Scenario {
        name: format!("lattice{n}_seed{seed}"),
        description: None,
        workspace_radius: extent + 5.0,
        obstacles: Vec::new(),
        agents,
        edges,
        kappa: 1.0,
        barriers: Barriers::default(),
        edge_index: Default::default(),
        t_final: 10.0,
        control_period: 0.01,
        physics_step: 0.001,
        tolerance: 1e-3,
        gravity: 9.81,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_sized() {
        let a = lattice(27, 7);
        assert_eq!(a, lattice(27, 7));
        assert_ne!(a, lattice(27, 8));
        assert_eq!(a.agents.len(), 27);
        assert_eq!(a.edges.len(), 54); // 3 x 3 x 3 grid: 3 * 3 * 3 * 2
    }

    /// Generated scenarios pass validation, and survive a YAML round trip unchanged.
    #[test]
    fn generated_scenarios_are_valid() {
        for (n, seed) in [(2, 1), (8, 2), (16, 3), (64, 4), (100, 5)] {
            let s = lattice(n, seed);
            let report = crate::validate::validate(&s.to_file(), &s);
            assert!(report.is_ok(), "lattice({n}, {seed}):\n{report}");
            let back = crate::ScenarioFile::from_yaml(&s.to_yaml(), "gen")
                .and_then(|f| f.resolve("gen"))
                .unwrap();
            assert_eq!(back, s);
        }
    }

    /// A generated team holds every safety spec over its horizon (it is what the benchmark runs).
    #[test]
    fn generated_scenario_is_safe() {
        let w = crate::sim::run(&lattice(8, 11), |_| {});
        let m = w.monitor();
        assert!(m.violations.is_empty(), "{:?}", m.violations);
    }
}
