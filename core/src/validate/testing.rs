//! What the unit tests of the validation share: a compact, clean scenario and ways to vary it
//! and to look for a finding.

use super::{load, Report, Severity};

/// Section V of the paper with q24 = +pi/8 (consistent), compact.
pub(super) const BASE: &str = r#"
name: base
workspace: {radius: 10.0}
obstacles:
  - {center: [-3.0, 3.0, 5.0], radius: 0.75}
  - {center: [-1.0, 1.0, 3.0], radius: 0.75}
agent_defaults: {radius: 0.25, sensing_radius: 5.0}
agents:
  - {id: 1, position: [-3.0, 0.0, 5.0]}
  - {id: 2, position: [-1.0, 4.0, 4.0]}
  - {id: 3, position: [-3.0, 4.0, 2.0]}
  - {id: 4, position: [-4.0, 3.0, 6.0]}
edges:
  - {i: 1, j: 2, p_des: [-1, -1, -2], q_des: ["-pi/4", 0, "-pi/4"]}
  - {i: 2, j: 3, p_des: [-2, -3, 0], q_des: ["-pi/12", 0, 0]}
  - {i: 2, j: 4, p_des: [-1, -2, 0], q_des: ["pi/8", 0, 0]}
  - {i: 3, j: 4, p_des: [1, 1, 0], q_des: ["5pi/24", 0, 0]}
"#;

pub(super) fn with(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "base has no {from:?}");
    BASE.replacen(from, to, 1)
}

pub(super) fn report(text: &str) -> Report {
    load(text, "test").expect("parses").1
}

pub(super) fn has(r: &Report, sev: Severity, field: &str, needle: &str) -> bool {
    r.findings
        .iter()
        .any(|f| f.severity == sev && f.field == field && f.message.contains(needle))
}
