//! Definition 1, the feasibility of the goal formation: the desired displacements agree around
//! every cycle, and each consistent component has a goal shape that fits in the workspace,
//! puts no two agents in collision, keeps pitch away from the singularity and can be placed
//! clear of the obstacles.

use super::format::{angle, capped, num};
use super::graph::{Forest, Graph};
use super::validator::Validator;
use crate::scenario::{AgentId, Scenario};
use nalgebra::Vector3;
use std::collections::HashSet;
use std::f64::consts::PI;

/// Names of the six components of `x = [p; q]`, and their units.
const COMPONENT: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];
const SYMBOL: [&str; 6] = ["x", "y", "z", "phi", "theta", "psi"];
const UNIT: [&str; 6] = ["m", "m", "m", "rad", "rad", "rad"];

/// Absolute tolerance (scaled by the largest |x_des| component) of the cycle consistency check.
const CYCLE_TOL: f64 = 1e-9;

impl Validator<'_> {
    /// Definition 1: consistency around every cycle, then (per consistent component) a goal
    /// shape that fits in the workspace, puts no two agents in collision, keeps pitch away
    /// from the singularity and can be placed clear of the obstacles.
    pub(super) fn check_formation(&mut self, graph: &[usize]) {
        let s = self.s;
        let g = Graph::new(s, graph);
        let forest = g.spanning_forest();
        let scale = graph
            .iter()
            .flat_map(|&k| s.edges[k].x_des.iter().map(|x| x.abs()))
            .fold(1.0, f64::max);
        let tol = CYCLE_TOL * scale;
        let mut bad_component = vec![false; forest.components.len()];
        for (k, c) in forest.cycles(&g, s) {
            if c.residual.iter().all(|r| r.abs() <= tol) {
                continue;
            }
            let e = &s.edges[k];
            let node = g.ids.binary_search(&e.i).unwrap_or(0);
            bad_component[forest.component_of[node]] = true;
            let name = capped(&c.agents, "-");
            let mut round = c.agents.clone();
            round.push(c.agents[0]);
            let path = capped(&round, "->");
            let parts: Vec<String> = (0..6)
                .filter(|&m| c.residual[m].abs() > tol)
                .map(|m| {
                    let v = c.residual[m];
                    if m < 3 {
                        format!("{} residual {} m", COMPONENT[m], num(v))
                    } else {
                        format!("{} residual {}", COMPONENT[m], angle(v))
                    }
                })
                .collect();
            let vector = (0..6)
                .map(|m| {
                    let v = c.residual[m];
                    format!("{} {}", SYMBOL[m], num(if v.abs() > tol { v } else { 0.0 }))
                })
                .collect::<Vec<_>>()
                .join(", ");
            self.error(
                self.edge_field(k),
                format!(
                    "inconsistent desired displacements around cycle {name}: {}; the sum of \
                     x_des along {path} is [{vector}] ({}) and must be 0, else no configuration \
                     makes every gamma_i zero (infeasible formation, Definition 1)",
                    parts.join(", "),
                    UNIT.join(", ")
                ),
            );
        }
        for (c, members) in forest.components.iter().enumerate() {
            if bad_component[c] || members.len() < 2 {
                continue;
            }
            self.check_shape(&g, &forest, members, graph);
        }
    }

    /// Goal-shape checks of one consistent component.
    pub(super) fn check_shape(
        &mut self,
        g: &Graph,
        forest: &Forest,
        members: &[usize],
        graph: &[usize],
    ) {
        let s = self.s;
        let mut sorted = members.to_vec();
        sorted.sort_by_key(|&n| g.ids[n]);
        let ids: Vec<AgentId> = sorted.iter().map(|&n| g.ids[n]).collect();
        let names = format!("{{{}}}", capped(&ids, ", "));
        let edge_pairs: HashSet<(AgentId, AgentId)> = graph
            .iter()
            .map(|&k| {
                let e = &s.edges[k];
                (e.i.min(e.j), e.i.max(e.j))
            })
            .collect();
        let radius = |n: usize| s.agents[g.agent[n]].radius;
        let pos = |n: usize| {
            let r = forest.rel[n];
            Vector3::new(r[0], r[1], r[2])
        };
        // Pitch: an offset keeping every theta_i in (-pi/2, pi/2) exists iff the spread < pi.
        let (mut lo, mut hi) = (members[0], members[0]);
        for &n in members {
            if forest.rel[n][4] < forest.rel[lo][4] {
                lo = n;
            }
            if forest.rel[n][4] > forest.rel[hi][4] {
                hi = n;
            }
        }
        let spread = forest.rel[hi][4] - forest.rel[lo][4];
        if spread >= PI {
            self.error(
                "edges",
                format!(
                    "the goal formation of agents {names} needs theta_{} - theta_{} = {}; no \
                     realisation keeps every |theta_i| < pi/2 (the spread must be < pi, \
                     Problem 1 and Definition 1)",
                    g.ids[hi],
                    g.ids[lo],
                    angle(spread)
                ),
            );
        }
        let mut widest: Option<(f64, usize, usize)> = None;
        let mut collide = false;
        for (x, &a) in sorted.iter().enumerate() {
            for &b in &sorted[x + 1..] {
                let dist = (pos(a) - pos(b)).norm();
                let span = dist + radius(a) + radius(b);
                if widest.is_none_or(|(w, _, _)| span > w) {
                    widest = Some((span, a, b));
                }
                let (i, j) = (g.ids[a], g.ids[b]);
                let need = radius(a) + radius(b);
                if !edge_pairs.contains(&(i, j)) && dist <= need {
                    collide = true;
                    self.error(
                        "edges",
                        format!(
                            "the goal formation puts agents {i} and {j} (no edge between them) \
                             {} m apart, must be > r_{i} + r_{j} = {} m: reaching the formation \
                             would be a collision (Definition 1)",
                            num(dist),
                            num(need)
                        ),
                    );
                }
            }
        }
        let diameter = 2.0 * s.workspace_radius;
        if let Some((span, a, b)) = widest {
            if span >= diameter {
                self.error(
                    "edges",
                    format!(
                        "the goal formation of agents {names} cannot fit in the workspace: \
                         agents {} and {} are {} m apart in it, {} m with their radii, \
                         which must be < 2 r_w = {} m (Definition 1)",
                        g.ids[a],
                        g.ids[b],
                        num((pos(a) - pos(b)).norm()),
                        num(span),
                        num(diameter)
                    ),
                );
                return;
            }
        }
        if collide {
            return;
        }
        let bodies: Vec<(Vector3<f64>, f64)> =
            members.iter().map(|&n| (pos(n), radius(n))).collect();
        if find_placement(&bodies, s).is_none() {
            self.warning(
                "edges",
                format!(
                    "found no placement of the goal formation of agents {names} inside the \
                     workspace clear of every obstacle (grid search over translations); \
                     Definition 1 may not hold"
                ),
            );
        }
    }
}

/// A translation `t` such that every body `(p + t, r)` is inside the workspace and clear of
/// every obstacle, if one is found: first the translation centring the bounding box, then a
/// grid over the workspace.
fn find_placement(bodies: &[(Vector3<f64>, f64)], s: &Scenario) -> Option<Vector3<f64>> {
    if bodies.is_empty() {
        return Some(Vector3::zeros());
    }
    let rw = s.workspace_radius;
    let fits = |t: &Vector3<f64>| {
        bodies.iter().all(|(p, r)| {
            let q = p + t;
            q.norm() + r < rw
                && s.obstacles
                    .iter()
                    .all(|o| (q - o.center).norm() > r + o.radius)
        })
    };
    let mut lo = bodies[0].0;
    let mut hi = bodies[0].0;
    for (p, _) in bodies {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let centre = -(lo + hi) / 2.0;
    if fits(&centre) {
        return Some(centre);
    }
    // Keep the search cheap: about 2e6 body-obstacle tests.
    let work = (bodies.len() * (s.obstacles.len() + 1)) as f64;
    let per_axis = ((2.0e6 / work).cbrt().floor() as i64).clamp(5, 41);
    let half = per_axis / 2;
    let step = rw / half as f64;
    for ix in -half..=half {
        for iy in -half..=half {
            for iz in -half..=half {
                let t = centre + Vector3::new(ix as f64, iy as f64, iz as f64) * step;
                if fits(&t) {
                    return Some(t);
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::lattice;
    use crate::validate::testing::*;
    use crate::validate::{inconsistent_cycles, load, validate, Severity};

    #[test]
    fn paper_as_printed_cycle() {
        let text = with(r#"q_des: ["pi/8", 0, 0]"#, r#"q_des: ["-pi/8", 0, 0]"#);
        let (s, r) = load(&text, "t").unwrap();
        let cycles = inconsistent_cycles(&s, 1e-9);
        assert_eq!(cycles.len(), 1);
        assert_eq!(cycles[0].agents, vec![2, 3, 4]);
        let res = cycles[0].residual;
        assert!((res[3] - PI / 4.0).abs() < 1e-12, "{res}");
        for m in [0, 1, 2, 4, 5] {
            assert!(res[m].abs() < 1e-12);
        }
        assert!(!r.is_ok());
        let e: Vec<_> = r.errors().collect();
        assert_eq!(e.len(), 1, "{r}");
        assert_eq!(e[0].field, "edges[3] (3-4)");
        assert!(e[0].message.contains("cycle 2-3-4"), "{}", e[0].message);
        assert!(e[0].message.contains("roll residual 0.785398 rad (pi/4)"));
        assert!(e[0].message.contains("2->3->4->2"));
    }

    #[test]
    fn goal_collision_between_non_neighbours() {
        // p3 = p1 in the goal shape.
        let text = with("p_des: [-2, -3, 0]", "p_des: [1, 1, 2]");
        let text = text.replacen("p_des: [1, 1, 0]", "p_des: [-2, -3, -2]", 1);
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "edges",
                "puts agents 1 and 3 (no edge between them) 0 m apart"
            ),
            "{r}"
        );
    }

    #[test]
    fn formation_too_wide_for_workspace() {
        let text = with("sensing_radius: 5.0", "sensing_radius: 11.0")
            .replacen("p_des: [-1, -1, -2]", "p_des: [-10.5, 0, 0]", 1)
            .replacen("p_des: [-2, -3, 0]", "p_des: [-10.5, 0, 0]", 1)
            .replacen("p_des: [1, 1, 0]", "p_des: [9.5, -2, 0]", 1);
        let r = report(&text);
        assert!(
            has(&r, Severity::Error, "edges", "cannot fit in the workspace"),
            "{r}"
        );
        assert_eq!(r.errors().count(), 1, "{r}");
    }

    #[test]
    fn pitch_spread() {
        // theta_2 = -3pi/5, theta_3 = theta_4 = -6pi/5 relative to agent 1: spread 6pi/5.
        let text = with(r#"["-pi/4", 0, "-pi/4"]"#, r#"["-pi/4", "3pi/5", "-pi/4"]"#)
            .replacen(r#"["-pi/12", 0, 0]"#, r#"["-pi/12", "3pi/5", 0]"#, 1)
            .replacen(r#"["pi/8", 0, 0]"#, r#"["pi/8", "3pi/5", 0]"#, 1);
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "edges",
                "theta_1 - theta_3 = 3.769911 rad (6pi/5)"
            ),
            "{r}"
        );
        assert_eq!(r.errors().count(), 1, "{r}");
    }

    #[test]
    fn placement_search() {
        let (s, _) = load(BASE, "t").unwrap();
        let small = vec![
            (Vector3::zeros(), 0.25),
            (Vector3::new(1.0, 0.0, 0.0), 0.25),
        ];
        let t = find_placement(&small, &s).expect("fits");
        for (p, r) in &small {
            let q = p + t;
            assert!(q.norm() + r < s.workspace_radius);
            for o in &s.obstacles {
                assert!((q - o.center).norm() > r + o.radius);
            }
        }
        // A shape wider than the workspace has no placement.
        let wide = vec![
            (Vector3::zeros(), 0.25),
            (Vector3::new(19.8, 0.0, 0.0), 0.25),
        ];
        assert!(find_placement(&wide, &s).is_none());
    }

    /// The goal formation of a large component is named by its first agents and how many more.
    #[test]
    fn a_large_component_is_named_shortly() {
        // Pitch offsets that add up along the lattice: theta_i = 0.2 i, a spread of 5.2 rad.
        let mut s = lattice(27, 1);
        for e in &mut s.edges {
            e.x_des[4] = 0.2 * (e.i as f64 - e.j as f64);
        }
        let r = validate(&s.to_file(), &s);
        assert!(
            has(
                &r,
                Severity::Error,
                "edges",
                "the goal formation of agents {1, 2, 3 and 24 more} needs theta_27 - theta_1 = \
                 5.2 rad"
            ),
            "{r}"
        );
        assert_eq!(r.errors().count(), 1, "{r}");
    }

    /// A long inconsistent cycle is named by its first agents and how many more.
    #[test]
    fn a_long_cycle_is_named_shortly() {
        // The ring around a 3 x 3 layer: eight agents, the centre (agent 5) removed.
        let mut s = lattice(9, 1);
        s.agents.retain(|a| a.id != 5);
        s.edges.retain(|e| e.i != 5 && e.j != 5);
        s.edges[0].x_des[2] += 0.5;
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].agents.len(), 8);
        let r = validate(&s.to_file(), &s);
        let e: Vec<_> = r.errors().collect();
        assert_eq!(e.len(), 1, "{r}");
        assert!(
            e[0].message.contains(
                "around cycle 1-4-7 and 5 more: z residual -0.5 m; the sum of x_des along \
                 1->4->7 and 6 more is [x 0, y 0, z -0.5, phi 0, theta 0, psi 0]"
            ),
            "{}",
            e[0].message
        );
    }
}
