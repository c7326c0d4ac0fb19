//! The decentralized navigation potential of agent i and its analytic gradients.
//!
//! * goal function `gamma_i = sum_{(i,j) edges} ||x_i - x_j - x_ij,des||^2`;
//! * obstacle function `beta_i`, the product of eq. (beta_function) of the paper, whose
//!   "increasing polynomials" are `b(s) = 1 - (1 - s/c)^3` on `[0, c)` and 1 beyond (C^2 at c);
//! * `varphi_i = gamma_i / (gamma_i^kappa + beta_i)^(1/kappa)` (Dimarogonas et al. 2006) and the
//!   potential `P_i = 1 / (1 - varphi_i)` of the paper's footnote.
//!
//! The potential is called `potential` (not `phi`, which is the roll angle).

pub use crate::scenario::Barriers;
use crate::scenario::{AgentId, AgentParams, Scenario};
use nalgebra::{Vector3, Vector6};

/// The smooth barrier `b(s)`: 0 for `s <= 0`, `1 - (1 - s/c)^3` on `(0, c)`, 1 for `s >= c`.
/// Returns `(b, db/ds)`. It is C^2 at `c` (value 1, slope 0, curvature 0) and `b(0) = 0`.
pub fn barrier(s: f64, c: f64) -> (f64, f64) {
    if s <= 0.0 {
        (0.0, 0.0)
    } else if s >= c {
        (1.0, 0.0)
    } else {
        // 1 - (1 - t)^3 = t (3 - 3t + t^2): no cancellation near contact, where t is tiny.
        let t = s / c;
        let u = 1.0 - t;
        (t * (3.0 - t * (3.0 - t)), 3.0 * u * u / c)
    }
}

/// `a^2 - b^2` as `(a - b)(a + b)` for `a, b >= 0`: accurate when `a` is close to `b`, which is
/// exactly where a barrier argument matters (contact, the sensing limit, the boundary).
fn diff_of_squares(a: f64, b: f64) -> f64 {
    (a - b) * (a + b)
}

/// Second derivative of [`barrier`] (for tests of C^2 continuity and curvature checks).
pub fn barrier_dd(s: f64, c: f64) -> f64 {
    if s <= 0.0 || s >= c {
        0.0
    } else {
        -6.0 * (1.0 - s / c) / (c * c)
    }
}

/// Workspace factor `b_iw(x) = (1 - x / (r_w - r_i)^2)^2` at `x = ||p_i||^2`, given as the
/// distance `norm = ||p_i||` (to avoid cancellation at the boundary); `(b, db/dx)`.
pub fn b_workspace(norm: f64, r_w: f64, r_i: f64) -> (f64, f64) {
    let big_r = r_w - r_i;
    let r2 = big_r * big_r;
    let u = diff_of_squares(big_r, norm) / r2;
    (u * u, -2.0 * u / r2)
}

/// Singularity factor `b_J(theta) = cos^2(theta)`; `(b, db/dtheta)`.
pub fn b_singularity(theta: f64) -> (f64, f64) {
    let (s, c) = theta.sin_cos();
    (c * c, -2.0 * s * c)
}

/// Why agent i's potential is undefined (`beta_i <= 0`): the state left the safe set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DomainError {
    #[error("agent {me} collides with agent {other}")]
    AgentCollision { me: AgentId, other: AgentId },
    /// `obstacle` is the index into `Scenario::obstacles`; the message counts from 1
    /// (`obstacle 1` is the first in the file), as agents and the paper's O_1..O_Z do.
    #[error("agent {me} collides with obstacle {}", .obstacle + 1)]
    ObstacleCollision { me: AgentId, obstacle: usize },
    #[error("agent {me} touches the workspace boundary")]
    Boundary { me: AgentId },
    #[error("agent {me} is at the Euler-angle singularity |theta| = pi/2")]
    Singularity { me: AgentId },
    #[error("agent {me} lost its edge to agent {other} (outside sensing radius)")]
    ConnectivityLost { me: AgentId, other: AgentId },
    #[error("agent {other} is not in the scenario (seen by agent {me})")]
    UnknownAgent { me: AgentId, other: AgentId },
}

/// Another agent as agent i sees it: its parameters and its state `x = [p; q]`.
#[derive(Debug, Clone, Copy)]
pub struct Sensed<'a> {
    pub params: &'a AgentParams,
    pub x: Vector6<f64>,
}

/// Agent i's potential and its gradients at one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    pub gamma: f64,
    pub beta: f64,
    /// `varphi_i` in `[0, 1)`.
    pub varphi: f64,
    /// `P_i = 1 / (1 - varphi_i)`.
    pub potential: f64,
    /// `grad_{x_t} P_i` for every agent t the potential depends on, `(t, gradient)`;
    /// the first entry is agent i itself, then the sensed agents in the order given.
    pub gradients: Vec<(AgentId, Vector6<f64>)>,
}

/// Evaluates agent `me`'s potential given its state `x` and the agents it senses (`sensed`,
/// already filtered by the sensing radius, without `me`). Every formation partner of `me` must be
/// among `sensed`; otherwise the edge is lost and the potential is undefined.
pub fn evaluate(
    s: &Scenario,
    me: &AgentParams,
    x: &Vector6<f64>,
    sensed: &[Sensed<'_>],
) -> Result<Evaluation, DomainError> {
    let n = sensed.len() + 1;
    // slot 0 is `me`, slot k + 1 is sensed[k].
    let mut grad_gamma = vec![Vector6::zeros(); n];
    // sum of (b'/b) grad(eta) over the factors: grad(beta) = beta * log_grad.
    let mut log_grad = vec![Vector6::zeros(); n];
    let mut gamma = 0.0;
    let mut log_beta = 0.0;
    let p: Vector3<f64> = x.fixed_rows::<3>(0).into_owned();
    let (d, r) = (me.sensing_radius, me.radius);

    let slot_of = |id: AgentId| sensed.iter().position(|o| o.params.id == id).map(|k| k + 1);

    // Goal function over the formation edges, and their connectivity factors.
    for (partner, x_des) in s.edges_of(me.id) {
        let k = slot_of(partner).ok_or(DomainError::ConnectivityLost {
            me: me.id,
            other: partner,
        })?;
        let other = &sensed[k - 1];
        let e = x - other.x - x_des;
        gamma += e.norm_squared();
        grad_gamma[0] += 2.0 * e;
        grad_gamma[k] -= 2.0 * e;

        let delta: Vector3<f64> = p - other.x.fixed_rows::<3>(0);
        let eta = diff_of_squares(d, delta.norm());
        let rr = r + other.params.radius;
        let (b, db) = barrier(eta, diff_of_squares(d, rr));
        if b <= 0.0 {
            return Err(DomainError::ConnectivityLost {
                me: me.id,
                other: partner,
            });
        }
        log_beta += b.ln();
        add_position(&mut log_grad[0], &(-2.0 * db / b * delta));
        add_position(&mut log_grad[k], &(2.0 * db / b * delta));
    }

    // Workspace boundary.
    let (b, db) = b_workspace(p.norm(), s.workspace_radius, r);
    if p.norm() + r >= s.workspace_radius || b <= 0.0 {
        return Err(DomainError::Boundary { me: me.id });
    }
    log_beta += b.ln();
    add_position(&mut log_grad[0], &(2.0 * db / b * p));

    // Representation singularity.
    let (b, db) = b_singularity(x[4]);
    if b <= 0.0 {
        return Err(DomainError::Singularity { me: me.id });
    }
    log_beta += b.ln();
    log_grad[0][4] += db / b;

    // Inter-agent collisions with every sensed agent.
    if s.barriers.agent {
        for (k, other) in sensed.iter().enumerate() {
            let delta: Vector3<f64> = p - other.x.fixed_rows::<3>(0);
            let rr = r + other.params.radius;
            let (b, db) = barrier(diff_of_squares(delta.norm(), rr), diff_of_squares(d, rr));
            if b <= 0.0 {
                return Err(DomainError::AgentCollision {
                    me: me.id,
                    other: other.params.id,
                });
            }
            log_beta += b.ln();
            add_position(&mut log_grad[0], &(2.0 * db / b * delta));
            add_position(&mut log_grad[k + 1], &(-2.0 * db / b * delta));
        }
    }

    // Static obstacles.
    for (z, o) in s.obstacles.iter().enumerate() {
        let delta = p - o.center;
        let rr = r + o.radius;
        let (b, db) = barrier(diff_of_squares(delta.norm(), rr), diff_of_squares(d, rr));
        if b <= 0.0 {
            return Err(DomainError::ObstacleCollision {
                me: me.id,
                obstacle: z,
            });
        }
        log_beta += b.ln();
        add_position(&mut log_grad[0], &(2.0 * db / b * delta));
    }

    let beta = log_beta.exp();
    let kappa = s.kappa;
    // 1 - varphi without cancellation: varphi = (1 + beta/gamma^kappa)^(-1/kappa).
    let one_minus_varphi = if gamma > 0.0 {
        -(-(beta / gamma.powf(kappa)).ln_1p() / kappa).exp_m1()
    } else {
        1.0
    };
    let varphi = 1.0 - one_minus_varphi;
    // grad varphi = D^(-1/kappa - 1) beta (grad gamma - gamma/kappa * log_grad), D = gamma^kappa + beta,
    // and grad P = grad varphi / (1 - varphi)^2.
    let big_d = gamma.powf(kappa) + beta;
    let scale = beta * big_d.powf(-1.0 / kappa - 1.0) / (one_minus_varphi * one_minus_varphi);
    let mut gradients = Vec::with_capacity(n);
    for k in 0..n {
        let id = if k == 0 {
            me.id
        } else {
            sensed[k - 1].params.id
        };
        let g = scale * (grad_gamma[k] - (gamma / kappa) * log_grad[k]);
        gradients.push((id, g));
    }
    Ok(Evaluation {
        gamma,
        beta,
        varphi,
        potential: 1.0 / one_minus_varphi,
        gradients,
    })
}

fn add_position(target: &mut Vector6<f64>, v: &Vector3<f64>) {
    target[0] += v[0];
    target[1] += v[1];
    target[2] += v[2];
}

/// `gamma_i` alone (no barrier), for monitoring: defined even outside the safe set.
/// `positions_of` returns the state of a formation partner.
pub fn gamma(
    s: &Scenario,
    me: AgentId,
    x: &Vector6<f64>,
    state_of: impl Fn(AgentId) -> Option<Vector6<f64>>,
) -> f64 {
    s.edges_of(me)
        .filter_map(|(j, x_des)| state_of(j).map(|xj| (x - xj - x_des).norm_squared()))
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Edge, Obstacle};
    use proptest::prelude::*;

    fn agent(id: AgentId, r: f64, d: f64) -> AgentParams {
        AgentParams {
            id,
            radius: r,
            sensing_radius: d,
            mass: 1.0,
            inertia: Vector3::new(1.0, 1.0, 1.0),
            k: 1.0,
            p0: Vector3::zeros(),
            q0: Vector3::zeros(),
            max_force: None,
            max_torque: None,
        }
    }

    /// Three agents: edges 1-2 and 3-2 (agent 3 enters agent 1's potential only through the
    /// collision barrier), one obstacle.
    fn scenario(kappa: f64) -> Scenario {
        Scenario {
            name: "t".into(),
            description: None,
            workspace_radius: 10.0,
            obstacles: vec![Obstacle {
                center: Vector3::new(1.0, 1.0, 0.5),
                radius: 0.5,
            }],
            agents: vec![agent(1, 0.25, 4.0), agent(2, 0.3, 4.0), agent(3, 0.2, 3.0)],
            edges: vec![
                Edge {
                    i: 1,
                    j: 2,
                    x_des: Vector6::new(-1.0, 0.5, 0.2, 0.3, -0.1, 0.4),
                },
                Edge {
                    i: 3,
                    j: 2,
                    x_des: Vector6::new(0.5, -1.0, 0.0, 0.0, 0.2, -0.3),
                },
            ],
            kappa,
            law: Default::default(),
            safety: Default::default(),
            barriers: Barriers::default(),
            edge_index: Default::default(),
            t_final: 1.0,
            control_period: 0.01,
            physics_step: 0.001,
            tolerance: 1e-3,
            gravity: 9.81,
        }
    }

    /// Potential of agent 1 as a function of all three states (None outside the domain).
    fn potential_of(s: &Scenario, xs: &[Vector6<f64>; 3]) -> Option<f64> {
        let sensed: Vec<Sensed> = (1..3)
            .map(|k| Sensed {
                params: &s.agents[k],
                x: xs[k],
            })
            .collect();
        evaluate(s, &s.agents[0], &xs[0], &sensed)
            .ok()
            .map(|e| e.potential)
    }

    /// Central differences with step h of the potential of agent 1 in every coordinate of
    /// every agent, compared with the analytic gradient. Returns how many coordinates were
    /// compared: 0 outside the domain, fewer where a stencil leaves it (those are skipped),
    /// so the callers can require that enough cases compared something ([`run_counted`]).
    fn check_gradients(
        s: &Scenario,
        xs: [Vector6<f64>; 3],
        h: f64,
        rel: f64,
    ) -> Result<usize, String> {
        let sensed: Vec<Sensed> = (1..3)
            .map(|k| Sensed {
                params: &s.agents[k],
                x: xs[k],
            })
            .collect();
        let Ok(ev) = evaluate(s, &s.agents[0], &xs[0], &sensed) else {
            return Ok(0); // outside the domain: nothing to compare
        };
        let mut compared = 0;
        for (slot, (_, g)) in ev.gradients.iter().enumerate() {
            for c in 0..6 {
                // fourth-order central stencil
                let at = |k: f64| {
                    let mut y = xs;
                    y[slot][c] += k * h;
                    potential_of(s, &y)
                };
                let (Some(f2), Some(f1), Some(m1), Some(m2)) =
                    (at(2.0), at(1.0), at(-1.0), at(-2.0))
                else {
                    continue; // the stencil leaves the domain
                };
                let fd = (-f2 + 8.0 * f1 - 8.0 * m1 + m2) / (12.0 * h);
                // truncation (relative) + the rounding of P itself divided by the step
                let tol =
                    rel * fd.abs().max(g[c].abs()) + 1e2 * f64::EPSILON * ev.potential / h + 1e-9;
                if (fd - g[c]).abs() > tol {
                    return Err(format!(
                        "slot {slot} coord {c}: analytic {} vs finite difference {fd} (P = {})",
                        g[c], ev.potential
                    ));
                }
                compared += 1;
            }
        }
        Ok(compared)
    }

    /// Runs `cases` cases of `strategy` from a fixed seed (CI must not find a new case by
    /// chance) through `check`, which returns how many gradient coordinates it compared (or
    /// `None` to reject the case). Fails on the first failing case, and also when fewer than
    /// `min_full` cases compared every coordinate: a property test whose inputs all fall
    /// outside the domain would otherwise pass while comparing nothing.
    fn run_counted<S: Strategy>(
        name: &str,
        seed: u8,
        cases: u32,
        strategy: S,
        min_full: u32,
        check: impl Fn(S::Value) -> Option<Result<usize, String>>,
    ) {
        use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
        use std::cell::Cell;
        let mut runner = TestRunner::new_with_rng(
            Config {
                cases,
                failure_persistence: None,
                ..Config::default()
            },
            TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]),
        );
        let (full, partial, outside, coords) =
            (Cell::new(0), Cell::new(0), Cell::new(0), Cell::new(0));
        let result = runner.run(&strategy, |v| match check(v) {
            None => Err(TestCaseError::reject("assumption")),
            Some(Err(e)) => Err(TestCaseError::fail(e)),
            Some(Ok(n)) => {
                coords.set(coords.get() + n);
                // 3 slots x 6 coordinates
                let c = match n {
                    18 => &full,
                    0 => &outside,
                    _ => &partial,
                };
                c.set(c.get() + 1);
                Ok(())
            }
        });
        println!(
            "{name}: {} cases compared all 18 coordinates, {} some, {} none (outside the \
             domain); {} coordinates in all",
            full.get(),
            partial.get(),
            outside.get(),
            coords.get()
        );
        if let Err(e) = result {
            panic!("{name}: {e}");
        }
        assert!(
            full.get() >= min_full,
            "{name}: only {} of {cases} cases compared every coordinate (at least {min_full} must)",
            full.get()
        );
    }

    fn state() -> impl Strategy<Value = Vector6<f64>> {
        (
            -1.5..1.5f64,
            -1.5..1.5f64,
            -1.5..1.5f64,
            -3.0..3.0f64,
            -1.3..1.3f64,
            -3.0..3.0f64,
        )
            .prop_map(|(a, b, c, d, e, f)| Vector6::new(a, b, c, d, e, f))
    }

    #[test]
    fn gradients_match_finite_differences() {
        let strategy = (
            state(),
            state(),
            state(),
            prop::sample::select(vec![1.0, 2.0, 3.5]),
        );
        run_counted(
            "random states",
            1,
            400,
            strategy,
            300,
            |(x1, x2, x3, kappa)| {
                let s = scenario(kappa);
                // Shift agents apart so that most samples are inside the domain.
                let xs = [
                    x1,
                    x2 + Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                    x3 - Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0),
                ];
                Some(check_gradients(&s, xs, 1e-5, 1e-4))
            },
        );
    }

    /// Barrier gradients near contact: agent 2 a hair outside collision with agent 1.
    #[test]
    fn gradients_near_collision() {
        let strategy = (1e-6..1e-2f64, state(), state());
        run_counted("near contact", 2, 400, strategy, 300, |(gap, dir, x1)| {
            let s = scenario(1.0);
            let u: Vector3<f64> = dir.fixed_rows::<3>(0).into_owned();
            if u.norm() <= 0.1 {
                return None;
            }
            let u = u.normalize();
            let mut x2 = x1;
            let dist = 0.25 + 0.3 + gap;
            x2.fixed_rows_mut::<3>(0)
                .copy_from(&(x1.fixed_rows::<3>(0) + dist * u));
            let x3 = x1 + Vector6::new(0.0, -1.2, 0.3, 0.0, 0.0, 0.0);
            Some(check_gradients(&s, [x1, x2, x3], gap * 1e-3, 1e-4))
        });
    }

    /// Around the polynomial breakpoints: agent 3 (not a formation partner) near distance
    /// d_1 = 4 where b_13,a reaches 1, and the obstacle near distance d_1 where b_1o reaches 1.
    #[test]
    fn gradients_near_breakpoint() {
        let strategy = || (-1e-3..1e-3f64, state());
        run_counted(
            "agent 3 at the breakpoint",
            3,
            400,
            strategy(),
            300,
            |(off, x1)| {
                let s = scenario(2.0);
                let mut x3 = x1;
                x3[0] += 4.0 + off;
                let x2 = x1 + Vector6::new(0.0, -1.2, 0.3, 0.0, 0.0, 0.0);
                Some(check_gradients(&s, [x1, x2, x3], 1e-5, 1e-4))
            },
        );
        run_counted(
            "the obstacle at the breakpoint",
            4,
            400,
            strategy(),
            300,
            |(off_o, x1)| {
                // move agent 1 (and its partner with it) to distance 4 + off_o of the obstacle
                let s = scenario(2.0);
                let c = s.obstacles[0].center;
                let mut y1 = x1;
                y1[0] = c[0] - (4.0 + off_o);
                y1[1] = c[1];
                y1[2] = c[2];
                let y2 = y1 + Vector6::new(0.0, -1.2, 0.3, 0.0, 0.0, 0.0);
                let y3 = y1 + Vector6::new(0.0, 1.5, 0.0, 0.0, 0.0, 0.0);
                Some(check_gradients(&s, [y1, y2, y3], 1e-5, 1e-4))
            },
        );
    }

    proptest! {
        // Fixed seed: the same cases on every run (CI must not find a new one by chance).
        #![proptest_config(ProptestConfig {
            cases: 400,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0001),
            ..ProptestConfig::default()
        })]
        /// The barrier b is C^2: value, slope and curvature continuous at 0+ and at c.
        #[test]
        fn barrier_is_c2_at_breakpoint(c in 0.1..50.0f64) {
            let e = 1e-7 * c;
            let (b_lo, db_lo) = barrier(c - e, c);
            let (b_hi, db_hi) = barrier(c + e, c);
            prop_assert!((b_hi - b_lo).abs() < 1e-12);
            prop_assert!((db_hi - db_lo).abs() < 1e-10 / c);
            prop_assert!((barrier_dd(c - e, c) - barrier_dd(c + e, c)).abs() < 1e-6 / (c * c));
            // derivatives of b are the finite differences of b
            let s0 = 0.37 * c;
            let h = 1e-6 * c;
            let fd = (barrier(s0 + h, c).0 - barrier(s0 - h, c).0) / (2.0 * h);
            prop_assert!((fd - barrier(s0, c).1).abs() < 1e-6 * (1.0 + fd.abs()));
            let fdd = (barrier(s0 + h, c).1 - barrier(s0 - h, c).1) / (2.0 * h);
            prop_assert!((fdd - barrier_dd(s0, c)).abs() < 1e-5 * (1.0 + fdd.abs()));
        }
    }

    #[test]
    fn barrier_values() {
        assert_eq!(barrier(0.0, 2.0), (0.0, 0.0));
        assert_eq!(barrier(2.0, 2.0), (1.0, 0.0));
        assert!(barrier(1.0, 2.0).0 > 0.0 && barrier(1.5, 2.0).0 > barrier(1.0, 2.0).0);
        // increasing on (0, c)
        let mut last = 0.0;
        for k in 1..100 {
            let b = barrier(k as f64 * 0.02, 2.0).0;
            assert!(b > last);
            last = b;
        }
    }

    /// Absolute values at one configuration against the formulas of the paper and DESIGN.md,
    /// evaluated by hand (the numbers below were computed on paper-and-calculator from the
    /// formulas in the comments, not from this module). Agent 1 (r = 0.5, d = 4) at
    /// p = (2, 0, 0), q = (0, 0.3, 0); its partner 2 (r = 0.5) at the origin, at rest, with
    /// x_12,des = (1.5, 0, 0, 0, 0, 0); one obstacle of radius 1 at (2, 3, 0); r_w = 10.
    #[test]
    fn gamma_beta_and_the_potential_equal_the_formulas_by_hand() {
        let mut s = scenario(1.0);
        s.agents[0].radius = 0.5;
        s.agents[1].radius = 0.5;
        s.edges[0].x_des = Vector6::new(1.5, 0.0, 0.0, 0.0, 0.0, 0.0);
        s.obstacles = vec![Obstacle {
            center: Vector3::new(2.0, 3.0, 0.0),
            radius: 1.0,
        }];
        let x1 = Vector6::new(2.0, 0.0, 0.0, 0.0, 0.3, 0.0);
        let sensed = [Sensed {
            params: &s.agents[1],
            x: Vector6::zeros(),
        }];
        // gamma = ||x1 - x2 - x_des||^2 = 0.5^2 + 0.3^2 = 0.34.
        // beta = product of, with b(s) = 1 - (1 - s/c)^3:
        //   connectivity 1-2:  b(d^2 - |p12|^2, d^2 - (r1+r2)^2) = b(12, 15) = 1 - 0.2^3 = 0.992
        //   workspace:         (1 - |p1|^2 / (r_w - r1)^2)^2 = (1 - 4/90.25)^2 = 0.913321720981
        //   singularity:       cos^2(0.3) = 0.912667807455
        //   collision 1-2:     b(|p12|^2 - (r1+r2)^2, d^2 - (r1+r2)^2) = b(3, 15) = 1 - 0.8^3 = 0.488
        //   obstacle:          b(|p1-po|^2 - (r1+ro)^2, d^2 - (r1+ro)^2) = b(6.75, 13.75)
        //                      = 1 - (7/13.75)^3 = 0.868057099925
        //   beta = 0.350280778283
        // kappa = 1: varphi = gamma / (gamma + beta) = 0.492553190958, P = 1 / (1 - varphi)
        //   = 1 + gamma / beta = 1.970649893114;
        // kappa = 2: varphi = gamma / (gamma^2 + beta)^(1/2) = 0.498128649854, P = 1.992542510564.
        for (kappa, varphi, potential) in [
            (1.0, 0.492553190958, 1.970649893114),
            (2.0, 0.498128649854, 1.992542510564),
        ] {
            s.kappa = kappa;
            let ev = evaluate(&s, &s.agents[0], &x1, &sensed).unwrap();
            assert!((ev.gamma - 0.34).abs() < 1e-12, "gamma {}", ev.gamma);
            assert!((ev.beta - 0.350280778283).abs() < 1e-11, "beta {}", ev.beta);
            assert!(
                (ev.varphi - varphi).abs() < 1e-11,
                "kappa {kappa}: varphi {}",
                ev.varphi
            );
            assert!(
                (ev.potential - potential).abs() < 1e-11,
                "kappa {kappa}: P {}",
                ev.potential
            );
        }
    }

    #[test]
    fn kappa_one_is_one_plus_gamma_over_beta() {
        let s = scenario(1.0);
        let xs = [
            Vector6::new(0.1, 0.2, -0.3, 0.1, 0.2, 0.3),
            Vector6::new(1.3, 0.0, 0.4, -0.2, 0.1, 0.0),
            Vector6::new(0.0, -1.1, 0.0, 0.3, 0.0, 0.1),
        ];
        let sensed: Vec<Sensed> = (1..3)
            .map(|k| Sensed {
                params: &s.agents[k],
                x: xs[k],
            })
            .collect();
        let ev = evaluate(&s, &s.agents[0], &xs[0], &sensed).unwrap();
        assert!((ev.potential - (1.0 + ev.gamma / ev.beta)).abs() < 1e-9 * ev.potential);
    }

    #[test]
    fn zero_gradient_at_goal() {
        let s = scenario(2.0);
        let x1 = Vector6::new(0.0, 0.0, 0.0, 0.1, 0.0, 0.0);
        let x2 = x1 - s.edges[0].x_des;
        let x3 = x1 + s.edges[1].x_des;
        let sensed = [
            Sensed {
                params: &s.agents[1],
                x: x2,
            },
            Sensed {
                params: &s.agents[2],
                x: x3,
            },
        ];
        let ev = evaluate(&s, &s.agents[0], &x1, &sensed).unwrap();
        assert!(ev.gamma < 1e-20);
        for (_, g) in &ev.gradients {
            assert!(g.norm() < 1e-9);
        }
    }

    #[test]
    fn lost_edge_and_collisions_are_domain_errors() {
        let s = scenario(1.0);
        let x1 = Vector6::zeros();
        // partner 2 not sensed at all
        let sensed = [Sensed {
            params: &s.agents[2],
            x: Vector6::new(0.0, -1.0, 0.0, 0.0, 0.0, 0.0),
        }];
        assert_eq!(
            evaluate(&s, &s.agents[0], &x1, &sensed),
            Err(DomainError::ConnectivityLost { me: 1, other: 2 })
        );
        let sensed = [
            Sensed {
                params: &s.agents[1],
                x: Vector6::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0),
            },
            Sensed {
                params: &s.agents[2],
                x: Vector6::new(0.0, -1.0, 0.0, 0.0, 0.0, 0.0),
            },
        ];
        assert_eq!(
            evaluate(&s, &s.agents[0], &x1, &sensed),
            Err(DomainError::AgentCollision { me: 1, other: 2 })
        );
    }

    /// The error keeps the index into `Scenario::obstacles`; its message counts from 1, as
    /// agents and the paper's O_1..O_Z do.
    #[test]
    fn obstacle_collision_names_the_first_obstacle_1() {
        let s = scenario(1.0);
        // Agent 1 at the centre of the only obstacle, its edge partner 2 in range.
        let x1 = Vector6::new(1.0, 1.0, 0.5, 0.0, 0.0, 0.0);
        let sensed = [Sensed {
            params: &s.agents[1],
            x: Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        }];
        let err = evaluate(&s, &s.agents[0], &x1, &sensed).unwrap_err();
        assert_eq!(err, DomainError::ObstacleCollision { me: 1, obstacle: 0 });
        assert_eq!(err.to_string(), "agent 1 collides with obstacle 1");
    }
}
