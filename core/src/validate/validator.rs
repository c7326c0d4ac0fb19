//! The [`Validator`] the checks share: the file and the resolved scenario, the findings so
//! far, and how to name an agent or an edge as the file writes it. The checks themselves are
//! `impl Validator` blocks in [`super::parameters`], [`super::structure`], [`super::geometry`]
//! and [`super::feasibility`].

use super::report::Finding;
use crate::scenario::{Scenario, ScenarioFile};

/// For each index of `s.agents` (sorted by id), the index of the same agent in `file.agents`.
/// `resolve` sorts stably, so equal ids keep file order.
pub(super) fn file_index_of_sorted(file: &ScenarioFile, s: &Scenario) -> Option<Vec<usize>> {
    if file.agents.len() != s.agents.len() {
        return None;
    }
    let mut order: Vec<usize> = (0..file.agents.len()).collect();
    order.sort_by_key(|&k| file.agents[k].id);
    let same = order
        .iter()
        .zip(&s.agents)
        .all(|(&k, a)| file.agents[k].id == a.id);
    same.then_some(order)
}

pub(super) struct Validator<'a> {
    pub(super) file: &'a ScenarioFile,
    pub(super) s: &'a Scenario,
    pub(super) findings: Vec<Finding>,
    pub(super) file_index: Option<Vec<usize>>,
}

impl Validator<'_> {
    pub(super) fn error(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.findings.push(Finding::error(field, message));
    }

    pub(super) fn warning(&mut self, field: impl Into<String>, message: impl Into<String>) {
        self.findings.push(Finding::warning(field, message));
    }

    /// Field name of resolved agent `k`: `agents[FILE_INDEX]`.
    pub(super) fn agent_field(&self, k: usize) -> String {
        match &self.file_index {
            Some(map) => format!("agents[{}]", map[k]),
            None => format!("agent {}", self.s.agents[k].id),
        }
    }

    pub(super) fn edge_field(&self, k: usize) -> String {
        let e = &self.s.edges[k];
        format!("edges[{k}] ({}-{})", e.i, e.j)
    }

    /// Of two resolved agents, the one that comes later in the file.
    pub(super) fn later(&self, a: usize, b: usize) -> usize {
        match &self.file_index {
            Some(map) if map[a] > map[b] => a,
            Some(_) => b,
            None => b,
        }
    }
}
