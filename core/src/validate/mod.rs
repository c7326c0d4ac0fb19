//! Validation of a scenario against the paper's assumptions.
//!
//! [`validate`] checks every condition the paper states for its guarantees to hold
//! (Assumptions 1-2, Definition 1, the initial conditions of Problem 1) plus the sanity of the
//! numbers (finite, positive where they must be, a physics step that divides the control
//! period). Each [`Finding`] names the offending field as it is written in the file
//! (`agents[2].position`, `edges[1] (2-3)`), the values involved and what would be valid.
//!
//! Graph helpers: [`components`] (connected components of the formation graph) and
//! [`inconsistent_cycles`] (fundamental cycles whose desired displacements do not sum to zero,
//! so no configuration makes every `gamma_i` vanish).
//!
//! The parts (files of this folder), in the order a scenario meets them:
//! * `precheck`: the raw text, before the YAML parser runs;
//! * `validator`: the state the checks share. The checks, in the order [`validate`] runs them:
//!   `parameters` (finite, positive, actuators, safety layer, timing), `structure` (ids, edges,
//!   connectivity), `geometry` (Assumptions 1-2, Problem 1 at t = 0, each edge) and
//!   `feasibility` (Definition 1: consistent cycles, a goal shape that fits);
//! * `graph`: the formation graph's components and cycles, shared by the checks and the public
//!   helpers;
//! * `report`: what was found; `format`: numbers, angles and lists as the messages print them.

mod feasibility;
mod format;
mod geometry;
mod graph;
mod parameters;
mod precheck;
mod report;
mod structure;
#[cfg(test)]
mod testing;
mod validator;

pub use graph::{components, inconsistent_cycles, Cycle};
pub use parameters::MAX_TICKS;
pub use precheck::{MAX_FILE_BYTES, MAX_FLOW_NESTING};
pub use report::{Finding, Report, Severity};

use crate::scenario::{ParseError, Scenario, ScenarioFile};
use precheck::precheck;
use validator::{file_index_of_sorted, Validator};

/// Parse + resolve + validate in one go; returns the scenario and report, or the parse error.
pub fn load(text: &str, origin: &str) -> Result<(Scenario, Report), ParseError> {
    precheck(text, origin)?;
    let file = ScenarioFile::from_yaml(text, origin)?;
    let scenario = file.resolve(origin)?;
    let report = validate(&file, &scenario);
    Ok((scenario, report))
}

/// Checks a resolved scenario (and the file it came from, for field names and for the values
/// that were set explicitly) against the paper. When some number is NaN or infinite, only that
/// is reported together with the checks that do not need it (ids, edges, signs, timing): the
/// geometric checks would only repeat it.
pub fn validate(file: &ScenarioFile, s: &Scenario) -> Report {
    let mut v = Validator {
        file,
        s,
        findings: Vec::new(),
        file_index: file_index_of_sorted(file, s),
    };
    let all_finite = v.check_finite();
    v.check_positive();
    v.check_timing();
    v.check_actuators_and_safety();
    let graph_edges = v.check_structure();
    if all_finite {
        v.check_assumptions();
        v.check_initial_conditions();
        v.check_edges(&graph_edges);
        v.check_formation(&graph_edges);
    }
    v.check_connected(&graph_edges);
    Report {
        findings: v.findings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use testing::*;

    #[test]
    fn base_is_clean() {
        let r = report(BASE);
        assert!(r.findings.is_empty(), "{r}");
        assert!(r.is_ok());
        assert_eq!(r.to_string(), "");
    }

    #[test]
    fn non_finite_values_skip_geometry() {
        let text = with("position: [-3.0, 0.0, 5.0]", "position: [-3.0, .nan, 5.0]");
        let r = report(&text);
        assert_eq!(r.findings.len(), 1, "{r}");
        assert_eq!(
            r.to_string(),
            "error: agents[0].position: y component is NaN, not a finite number \
             (value [-3, NaN, 5]); give finite values"
        );
    }
}
