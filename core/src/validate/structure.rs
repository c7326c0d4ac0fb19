//! Checks of the formation graph's structure: unique agent ids, edges between known and
//! distinct agents given once, every agent on an edge (N >= 2), and a warning when the graph is
//! not connected.

use super::format::capped;
use super::graph::Graph;
use super::validator::Validator;
use crate::scenario::AgentId;
use std::collections::{BTreeMap, HashMap, HashSet};

impl Validator<'_> {
    /// Agent ids, edge endpoints, self/duplicate edges, N >= 2, every agent has an edge.
    /// Returns the edges that form the formation graph (known distinct ends, first of a pair).
    pub(super) fn check_structure(&mut self) -> Vec<usize> {
        let f = self.file;
        if f.agents.len() < 2 {
            self.error(
                "agents",
                format!(
                    "{} agent(s) given; the formation needs N >= 2 agents",
                    f.agents.len()
                ),
            );
        }
        let mut first: BTreeMap<AgentId, usize> = BTreeMap::new();
        for (k, a) in f.agents.iter().enumerate() {
            if let Some(&m) = first.get(&a.id) {
                self.error(
                    format!("agents[{k}].id"),
                    format!(
                        "id {} is already used by agents[{m}]; every agent needs a unique id",
                        a.id
                    ),
                );
            } else {
                first.insert(a.id, k);
            }
        }
        let known = capped(&first.keys().collect::<Vec<_>>(), ", ");
        let mut pairs: HashMap<(AgentId, AgentId), usize> = HashMap::new();
        let mut graph = Vec::new();
        for (k, e) in f.edges.iter().enumerate() {
            let base = format!("edges[{k}] ({}-{})", e.i, e.j);
            let mut ok = true;
            for (end, id) in [("i", e.i), ("j", e.j)] {
                if !first.contains_key(&id) {
                    self.error(
                        format!("{base}.{end}"),
                        format!("agent {id} is not in `agents` (known ids: {known})"),
                    );
                    ok = false;
                }
            }
            if e.i == e.j {
                self.error(
                    base.clone(),
                    format!(
                        "self-edge: i = j = {}; an edge joins two different agents",
                        e.i
                    ),
                );
                ok = false;
            }
            if !ok {
                continue;
            }
            let key = (e.i.min(e.j), e.i.max(e.j));
            if let Some(&m) = pairs.get(&key) {
                let o = &f.edges[m];
                self.error(
                    base,
                    format!(
                        "duplicates edges[{m}] ({}-{}): the pair {{{}, {}}} is already an edge \
                         (x_ji,des = -x_ij,des is implied); give each pair once",
                        o.i, o.j, key.0, key.1
                    ),
                );
                continue;
            }
            pairs.insert(key, k);
            graph.push(k);
        }
        let mut has_edge: HashSet<AgentId> = HashSet::new();
        for &k in &graph {
            has_edge.insert(f.edges[k].i);
            has_edge.insert(f.edges[k].j);
        }
        for (&id, &k) in &first {
            if !has_edge.contains(&id) {
                self.error(
                    format!("agents[{k}]"),
                    format!(
                        "agent {id} has no formation edge; N_{id}(0) must be nonempty \
                         (Problem 1): add an edge with i: {id} or j: {id} to `edges`"
                    ),
                );
            }
        }
        graph
    }

    pub(super) fn check_connected(&mut self, graph: &[usize]) {
        let s = self.s;
        let g = Graph::new(s, graph);
        let forest = g.spanning_forest();
        if forest.components.len() > 1 {
            let list = forest
                .components
                .iter()
                .map(|c| {
                    let mut ids: Vec<AgentId> = c.iter().map(|&n| g.ids[n]).collect();
                    ids.sort_unstable();
                    format!("{{{}}}", capped(&ids, ", "))
                })
                .collect::<Vec<_>>();
            let list = capped(&list, ", ");
            self.warning(
                "edges",
                format!(
                    "the formation graph is not connected: {} components {list}; each component \
                     converges to its own formation, with no desired displacement between \
                     components",
                    forest.components.len()
                ),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::generate::lattice;
    use crate::scenario::Edge;
    use crate::validate::testing::*;
    use crate::validate::{components, load, validate, Severity};
    use nalgebra::Vector6;

    #[test]
    fn components_of_a_split_graph() {
        let text = with(
            "  - {i: 2, j: 3, p_des: [-2, -3, 0], q_des: [\"-pi/12\", 0, 0]}\n  - {i: 2, j: 4, p_des: [-1, -2, 0], q_des: [\"pi/8\", 0, 0]}\n",
            "",
        );
        let (s, r) = load(&text, "t").unwrap();
        assert_eq!(components(&s), vec![vec![1, 2], vec![3, 4]]);
        assert!(r.is_ok(), "{r}");
        assert!(has(
            &r,
            Severity::Warning,
            "edges",
            "2 components {1, 2}, {3, 4}"
        ));
    }

    #[test]
    fn duplicate_ids_map_to_file_indices() {
        let text = with(
            "  - {id: 4, position: [-4.0, 3.0, 6.0]}\n",
            "  - {id: 4, position: [-4.0, 3.0, 6.0]}\n  - {id: 2, position: [4.0, 4.0, 4.0]}\n",
        );
        let r = report(&text);
        assert!(
            has(
                &r,
                Severity::Error,
                "agents[4].id",
                "id 2 is already used by agents[1]"
            ),
            "{r}"
        );
    }

    /// A 3,150-agent file whose graph fell apart once printed a 20 KB warning. Rows of the
    /// lattice alone (15 agents each, 210 components): the warning names how many there are
    /// and the first three, each shortened too.
    #[test]
    fn many_components_give_a_short_warning() {
        let mut s = lattice(3150, 1);
        // Keep the edges along x: each row of the lattice is a chain of its own.
        s.edges.retain(|e| e.j == e.i + 1);
        assert_eq!(components(&s).len(), 210);
        let r = validate(&s.to_file(), &s);
        assert!(r.is_ok(), "{r}");
        let w: Vec<_> = r.warnings().collect();
        assert_eq!(w.len(), 1, "{r}");
        assert!(
            w[0].message.contains(
                "210 components {1, 2, 3 and 12 more}, {16, 17, 18 and 12 more}, \
                 {31, 32, 33 and 12 more} and 207 more; each component"
            ),
            "{}",
            w[0]
        );
        assert!(w[0].to_string().len() < 300, "{}", w[0]);
    }

    /// An edge to an unknown agent names a few known ids, not all of them.
    #[test]
    fn unknown_agent_lists_a_few_known_ids() {
        let mut s = lattice(100, 1);
        s.edges.push(Edge {
            i: 1,
            j: 1000,
            x_des: Vector6::zeros(),
        });
        let k = s.edges.len() - 1;
        let r = validate(&s.to_file(), &s);
        assert!(
            has(
                &r,
                Severity::Error,
                &format!("edges[{k}] (1-1000).j"),
                "agent 1000 is not in `agents` (known ids: 1, 2, 3 and 97 more)"
            ),
            "{r}"
        );
    }
}
