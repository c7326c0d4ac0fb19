//! The formation graph as data: the distinct agents, their edges, a spanning forest with the
//! configuration it implies, its connected [`components`] and the fundamental cycles, of which
//! [`inconsistent_cycles`] are those whose desired displacements do not sum to zero.

use crate::scenario::{AgentId, Scenario};
use nalgebra::Vector6;
use std::collections::{HashMap, HashSet, VecDeque};

/// A fundamental cycle of the formation graph whose desired displacements do not sum to zero.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    /// The agents in cycle order, starting at the smallest id, without repeating it:
    /// `[2, 3, 4]` is the cycle 2 -> 3 -> 4 -> 2.
    pub agents: Vec<AgentId>,
    /// Sum of `x_des` along the cycle in that direction
    /// (`x_23,des + x_34,des + x_42,des` for `[2, 3, 4]`), `[x, y, z, phi, theta, psi]`.
    pub residual: Vector6<f64>,
}

/// Connected components of the formation graph: each sorted by id, ordered by smallest id.
/// Every agent is in exactly one component (an agent without edges is its own component).
/// Edges that name an unknown agent or join an agent to itself are ignored.
pub fn components(s: &Scenario) -> Vec<Vec<AgentId>> {
    let edges: Vec<usize> = usable_edges(s);
    let g = Graph::new(s, &edges);
    let forest = g.spanning_forest();
    forest
        .components
        .iter()
        .map(|c| {
            let mut ids: Vec<AgentId> = c.iter().map(|&n| g.ids[n]).collect();
            ids.sort_unstable();
            ids
        })
        .collect()
}

/// Fundamental cycles of the formation graph whose residual, the sum of `x_des` around the cycle, has a component larger than
/// `tol` in absolute value (or not finite). Empty when the desired displacements are
/// consistent, i.e. when some configuration makes every `gamma_i` zero. The spanning forest
/// takes the edges in `Scenario::edges` order: each edge that joins two agents already
/// connected by earlier edges closes one fundamental cycle. Two edges between the
/// same pair form a cycle of two agents. Edges that name an unknown agent or join an agent to
/// itself are ignored.
pub fn inconsistent_cycles(s: &Scenario, tol: f64) -> Vec<Cycle> {
    let edges = usable_edges(s);
    let g = Graph::new(s, &edges);
    let forest = g.spanning_forest();
    forest
        .cycles(&g, s)
        .into_iter()
        .filter(|(_, c)| c.residual.iter().any(|r| r.abs() > tol || !r.is_finite()))
        .map(|(_, c)| c)
        .collect()
}

/// Edges of `s` whose two ends are distinct known agents.
fn usable_edges(s: &Scenario) -> Vec<usize> {
    let ids: HashSet<AgentId> = s.agents.iter().map(|a| a.id).collect();
    s.edges
        .iter()
        .enumerate()
        .filter(|(_, e)| e.i != e.j && ids.contains(&e.i) && ids.contains(&e.j))
        .map(|(k, _)| k)
        .collect()
}

/// The formation graph on the distinct agent ids.
pub(super) struct Graph {
    /// Distinct ids, sorted.
    pub(super) ids: Vec<AgentId>,
    /// Index in `Scenario::agents` of the first agent with that id.
    pub(super) agent: Vec<usize>,
    /// For each node: (neighbour node, edge index, desired x_self - x_neighbour).
    pub(super) adj: Vec<Vec<(usize, usize, Vector6<f64>)>>,
    /// (node i, node j, edge index) in edge order.
    pub(super) edge_list: Vec<(usize, usize, usize)>,
}

impl Graph {
    pub(super) fn new(s: &Scenario, edges: &[usize]) -> Self {
        let mut ids = Vec::new();
        let mut agent = Vec::new();
        let mut node_of: HashMap<AgentId, usize> = HashMap::new();
        let mut order: Vec<usize> = (0..s.agents.len()).collect();
        order.sort_by_key(|&k| s.agents[k].id);
        for k in order {
            let id = s.agents[k].id;
            if let std::collections::hash_map::Entry::Vacant(e) = node_of.entry(id) {
                e.insert(ids.len());
                ids.push(id);
                agent.push(k);
            }
        }
        let mut adj = vec![Vec::new(); ids.len()];
        let mut edge_list = Vec::new();
        let mut edges = edges.to_vec();
        edges.sort_unstable();
        for &k in &edges {
            let e = &s.edges[k];
            let (Some(&a), Some(&b)) = (node_of.get(&e.i), node_of.get(&e.j)) else {
                continue;
            };
            if a == b {
                continue;
            }
            adj[a].push((b, k, e.x_des));
            adj[b].push((a, k, -e.x_des));
            edge_list.push((a, b, k));
        }
        Graph {
            ids,
            agent,
            adj,
            edge_list,
        }
    }
}

/// A breadth-first spanning forest with the configuration it implies: `rel[n]` is the desired
/// `x_n - x_root` along the tree.
pub(super) struct Forest {
    pub(super) components: Vec<Vec<usize>>,
    pub(super) component_of: Vec<usize>,
    pub(super) parent: Vec<Option<usize>>,
    pub(super) depth: Vec<usize>,
    pub(super) rel: Vec<Vector6<f64>>,
    /// Edges outside the forest, each closing one fundamental cycle.
    pub(super) non_tree: Vec<usize>,
}

impl Graph {
    /// Tree edges are taken in file order (an edge joining two nodes already connected
    /// closes a cycle), then each tree is rooted at its smallest id and walked breadth first.
    pub(super) fn spanning_forest(&self) -> Forest {
        let n = self.ids.len();
        let mut f = Forest {
            components: Vec::new(),
            component_of: vec![usize::MAX; n],
            parent: vec![None; n],
            depth: vec![0; n],
            rel: vec![Vector6::zeros(); n],
            non_tree: Vec::new(),
        };
        // Union-find in edge order.
        let mut up: Vec<usize> = (0..n).collect();
        fn find(up: &mut [usize], mut x: usize) -> usize {
            while up[x] != x {
                up[x] = up[up[x]];
                x = up[x];
            }
            x
        }
        let mut tree: HashSet<usize> = HashSet::new();
        for &(a, b, k) in &self.edge_list {
            let (ra, rb) = (find(&mut up, a), find(&mut up, b));
            if ra == rb {
                f.non_tree.push(k);
            } else {
                up[ra] = rb;
                tree.insert(k);
            }
        }
        for root in 0..n {
            if f.component_of[root] != usize::MAX {
                continue;
            }
            let c = f.components.len();
            let mut members = vec![root];
            f.component_of[root] = c;
            let mut queue = VecDeque::from([root]);
            while let Some(u) = queue.pop_front() {
                for &(w, k, d) in &self.adj[u] {
                    if tree.contains(&k) && f.component_of[w] == usize::MAX {
                        f.component_of[w] = c;
                        f.parent[w] = Some(u);
                        f.depth[w] = f.depth[u] + 1;
                        // d = x_u - x_w desired, so x_w = x_u - d.
                        f.rel[w] = f.rel[u] - d;
                        members.push(w);
                        queue.push_back(w);
                    }
                }
            }
            f.components.push(members);
        }
        f
    }
}

impl Forest {
    /// Every fundamental cycle, with the index of the edge that closes it.
    pub(super) fn cycles(&self, g: &Graph, s: &Scenario) -> Vec<(usize, Cycle)> {
        let node_of: HashMap<AgentId, usize> =
            g.ids.iter().enumerate().map(|(n, &id)| (id, n)).collect();
        let mut out = Vec::new();
        for &k in &self.non_tree {
            let e = &s.edges[k];
            let (a, b) = (node_of[&e.i], node_of[&e.j]);
            // Cycle a -> b -> (tree path) -> a; its x_des sum is
            // x_ab,des + (x_b - x_a along the tree).
            let residual = e.x_des - (self.rel[a] - self.rel[b]);
            // Tree paths up to the lowest common ancestor.
            let (mut pa, mut pb) = (vec![a], vec![b]);
            let (mut ua, mut ub) = (a, b);
            while self.depth[ua] > self.depth[ub] {
                ua = self.parent[ua].expect("depth > 0 has a parent");
                pa.push(ua);
            }
            while self.depth[ub] > self.depth[ua] {
                ub = self.parent[ub].expect("depth > 0 has a parent");
                pb.push(ub);
            }
            while ua != ub {
                ua = self.parent[ua].expect("same component");
                ub = self.parent[ub].expect("same component");
                pa.push(ua);
                pb.push(ub);
            }
            // b up to the lca, then back down to a (the lca once); the edge a -> b closes it.
            let mut nodes = pb.clone();
            nodes.extend(pa[..pa.len() - 1].iter().rev().copied());
            let mut agents: Vec<AgentId> = nodes.iter().map(|&n| g.ids[n]).collect();
            let start = agents
                .iter()
                .enumerate()
                .min_by_key(|(_, &id)| id)
                .map(|(p, _)| p)
                .unwrap_or(0);
            agents.rotate_left(start);
            out.push((k, Cycle { agents, residual }));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::validate::testing::*;
    use crate::validate::{load, Severity};
    use std::f64::consts::PI;

    #[test]
    fn consistent_has_no_cycles_and_one_component() {
        let (s, _) = load(BASE, "t").unwrap();
        assert!(inconsistent_cycles(&s, 1e-9).is_empty());
        assert_eq!(components(&s), vec![vec![1, 2, 3, 4]]);
    }

    #[test]
    fn cycle_direction_and_reversed_edges() {
        // Writing 4-3 instead of 3-4 (with the sign flipped) is the same formation.
        let text = with(
            r#"{i: 3, j: 4, p_des: [1, 1, 0], q_des: ["5pi/24", 0, 0]}"#,
            r#"{i: 4, j: 3, p_des: [-1, -1, 0], q_des: ["-5pi/24", 0, 0]}"#,
        );
        assert!(report(&text).findings.is_empty());
        // A position inconsistency shows up in z, named by component.
        let text = with("p_des: [1, 1, 0]", "p_des: [1, 1, 0.5]");
        let (s, r) = load(&text, "t").unwrap();
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].agents, vec![2, 3, 4]);
        // Sum along 2->3->4->2 = p23 + p34 + p42.
        assert!((c[0].residual[2] - 0.5).abs() < 1e-12);
        assert!(has(
            &r,
            Severity::Error,
            "edges[3] (3-4)",
            "z residual 0.5 m"
        ));
    }

    #[test]
    fn duplicate_edge_is_a_two_cycle_for_the_public_helper() {
        let text =
            format!("{BASE}  - {{i: 2, j: 1, p_des: [1, 1, 2], q_des: [\"pi/4\", 0, \"pi/2\"]}}\n");
        let (s, r) = load(&text, "t").unwrap();
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].agents, vec![1, 2]);
        assert!((c[0].residual[5].abs() - PI / 4.0).abs() < 1e-12);
        // validate reports the duplicate, not a second cycle.
        assert!(has(
            &r,
            Severity::Error,
            "edges[4] (2-1)",
            "duplicates edges[0] (1-2)"
        ));
        assert_eq!(r.errors().count(), 1, "{r}");
    }

    #[test]
    fn duplicate_edge_from_the_root() {
        // The closing edge starts at the lowest common ancestor (the root).
        let text = format!("{BASE}  - {{i: 1, j: 2, p_des: [-1, -1, -2.5]}}\n");
        let (s, _) = load(&text, "t").unwrap();
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].agents, vec![1, 2]);
        assert!((c[0].residual[2] + 0.5).abs() < 1e-12, "{}", c[0].residual);
        // A longer cycle, closed by the last edge: 1-2-3 plus 1-3.
        let text = format!("{BASE}  - {{i: 1, j: 3, p_des: [-3, -4, -2], q_des: [0, 0, 0]}}\n");
        let (s, r) = load(&text, "t").unwrap();
        let c = inconsistent_cycles(&s, 1e-9);
        assert_eq!(c.len(), 1, "{c:?}");
        assert_eq!(c[0].agents, vec![1, 3, 2]);
        // Along 1->3->2->1: x13 + x32 + x21 = 0 + pi/12 + pi/4 = pi/3 in roll, pi/4 in yaw.
        assert!(
            has(
                &r,
                Severity::Error,
                "edges[4] (1-3)",
                "cycle 1-3-2: roll residual 1.047198 rad (pi/3), yaw residual 0.785398 rad (pi/4)"
            ),
            "{r}"
        );
        // (The extra edge 1-3 is also too long for d = 5 m; those are its other two errors.)
        assert_eq!(r.errors().count(), 3, "{r}");
    }
}
