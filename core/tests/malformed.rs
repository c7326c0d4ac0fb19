//! Malformed scenario files: each case is a small edit of a valid 4-agent base (Section V of the
//! paper with the corrected q24 = +pi/8) and must be rejected with the exact message below.
//! Also: the shipped paper files, and a property test that `load` never panics.

use formation_core::validate::{load, Severity};
use proptest::prelude::*;

/// A valid scenario: the paper's example, compact.
const BASE: &str = r#"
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
  - {id: 4, position: [-4.0, 3.0, 6.0], orientation: [0, 0, 0]}
edges:
  - {i: 1, j: 2, p_des: [-1, -1, -2], q_des: ["-pi/4", 0, "-pi/4"]}
  - {i: 2, j: 3, p_des: [-2, -3, 0], q_des: ["-pi/12", 0, 0]}
  - {i: 2, j: 4, p_des: [-1, -2, 0], q_des: ["pi/8", 0, 0]}
  - {i: 3, j: 4, p_des: [1, 1, 0], q_des: ["5pi/24", 0, 0]}
simulation: {t_final: 30.0, control_period: 0.01, physics_step: 0.001}
"#;

const EDGE_34: &str = r#"{i: 3, j: 4, p_des: [1, 1, 0], q_des: ["5pi/24", 0, 0]}"#;
const AGENT_4: &str = "{id: 4, position: [-4.0, 3.0, 6.0],";

/// Applies each (from, to) replacement once; `from` must occur in the text.
fn edit(pairs: &[(&str, &str)]) -> String {
    let mut t = BASE.to_string();
    for (from, to) in pairs {
        assert!(t.contains(from), "base has no {from:?}");
        t = t.replacen(from, to, 1);
    }
    t
}

enum Expect {
    /// `load` fails with exactly this error text.
    Parse(&'static str),
    /// The report contains exactly this line, and has this many errors in all.
    Line(&'static str, usize),
}
use Expect::{Line, Parse};

struct Case {
    name: &'static str,
    edits: Vec<(String, String)>,
    expect: Expect,
}

fn case(name: &'static str, edits: &[(&str, &str)], expect: Expect) -> Case {
    Case {
        name,
        edits: edits
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect(),
        expect,
    }
}

fn cases() -> Vec<Case> {
    let last_edge = format!("edges:\n  - {EDGE_34}\n");
    let dup_edge =
        format!("{EDGE_34}\n  - {{i: 4, j: 3, p_des: [-1, -1, 0], q_des: [\"-5pi/24\", 0, 0]}}");
    let self_edge = format!("{EDGE_34}\n  - {{i: 4, j: 4, p_des: [1, 0, 0]}}");
    vec![
        case(
            "YAML syntax error (unclosed flow sequence)",
            &[("[-3.0, 0.0, 5.0]}", "[-3.0, 0.0, 5.0}")],
            Parse("case.yaml: did not find expected ',' or ']' at line 9 column 38, while parsing a flow sequence at line 9 column 23"),
        ),
        case(
            "unknown top-level key",
            &[("name: base\n", "name: base\ncolour: red\n")],
            Parse("case.yaml: unknown field `colour`, expected one of `name`, `description`, `workspace`, `obstacles`, `agent_defaults`, `agents`, `edges`, `controller`, `simulation` at line 3 column 1"),
        ),
        case(
            "unknown key inside an agent",
            &[("[-1.0, 4.0, 4.0]}", "[-1.0, 4.0, 4.0], colour: red}")],
            Parse("case.yaml: agents[1]: unknown field `colour`, expected one of `id`, `position`, `orientation`, `radius`, `sensing_radius`, `mass`, `inertia`, `k`, `max_force`, `max_torque` at line 10 column 41"),
        ),
        case(
            "missing required key (workspace)",
            &[("workspace: {radius: 10.0}\n", "")],
            Parse("case.yaml: missing field `workspace` at line 2 column 1"),
        ),
        case(
            "radius set neither on the agent nor in agent_defaults",
            &[("{radius: 0.25, sensing_radius: 5.0}", "{sensing_radius: 5.0}")],
            Parse("case.yaml: agents[0] (id 1): `radius` is not set; give it on the agent or in `agent_defaults`"),
        ),
        case(
            "wrong type (string for a number)",
            &[("{radius: 10.0}", "{radius: ten}")],
            Parse("case.yaml: workspace.radius: invalid type: string \"ten\", expected f64 at line 3 column 21"),
        ),
        case(
            "wrong type (negative agent id)",
            &[("{id: 3,", "{id: -3,")],
            Parse("case.yaml: agents[2].id: invalid type: integer `-3`, expected u32 at line 11 column 10"),
        ),
        case(
            "bad angle string",
            &[("\"5pi/24\"", "\"5pi/zero\"")],
            Parse("case.yaml: edges[3].q_des: cannot read angle \"5pi/zero\": write radians as a number, a multiple of pi (\"pi/4\", \"-5pi/24\", \"3*pi/8\") or degrees (\"30 deg\") at line 17 column 43"),
        ),
        case(
            "NaN workspace radius",
            &[("{radius: 10.0}", "{radius: .nan}")],
            Line("error: workspace.radius: NaN is not a finite number; give a finite value", 1),
        ),
        case(
            "infinite position component",
            &[("[-3.0, 4.0, 2.0]", "[-3.0, 4.0, .inf]")],
            Line("error: agents[2].position: z component is inf, not a finite number (value [-3, 4, inf]); give finite values", 1),
        ),
        case(
            "duplicate agent id",
            &[("{id: 3,", "{id: 2,")],
            Line("error: agents[2].id: id 2 is already used by agents[1]; every agent needs a unique id", 3),
        ),
        case(
            "edge to an unknown id",
            &[("{i: 3, j: 4,", "{i: 3, j: 7,")],
            Line("error: edges[3] (3-7).j: agent 7 is not in `agents` (known ids: 1, 2, 3, 4)", 1),
        ),
        case(
            "duplicate edge (reverse direction)",
            &[(EDGE_34, &dup_edge)],
            Line("error: edges[4] (4-3): duplicates edges[3] (3-4): the pair {3, 4} is already an edge (x_ji,des = -x_ij,des is implied); give each pair once", 1),
        ),
        case(
            "self edge",
            &[(EDGE_34, &self_edge)],
            Line("error: edges[4] (4-4): self-edge: i = j = 4; an edge joins two different agents", 1),
        ),
        case(
            "fewer than 2 agents",
            &[
                ("  - {id: 2, position: [-1.0, 4.0, 4.0]}\n  - {id: 3, position: [-3.0, 4.0, 2.0]}\n  - {id: 4, position: [-4.0, 3.0, 6.0], orientation: [0, 0, 0]}\n", ""),
                ("  - {i: 1, j: 2, p_des: [-1, -1, -2], q_des: [\"-pi/4\", 0, \"-pi/4\"]}\n  - {i: 2, j: 3, p_des: [-2, -3, 0], q_des: [\"-pi/12\", 0, 0]}\n  - {i: 2, j: 4, p_des: [-1, -2, 0], q_des: [\"pi/8\", 0, 0]}\n", ""),
                (&last_edge, "edges: []\n"),
            ],
            Line("error: agents: 1 agent(s) given; the formation needs N >= 2 agents", 2),
        ),
        case(
            "agent without a formation edge (N_i(0) empty)",
            &[("orientation: [0, 0, 0]}\n", "orientation: [0, 0, 0]}\n  - {id: 5, position: [3.0, 3.0, 3.0]}\n")],
            Line("error: agents[4]: agent 5 has no formation edge; N_5(0) must be nonempty (Problem 1): add an edge with i: 5 or j: 5 to `edges`", 1),
        ),
        case(
            "Assumption 1: sensing radius below max r_i + r_j",
            &[(AGENT_4, "{id: 4, position: [-4.0, 3.0, 6.0], sensing_radius: 0.45,")],
            Line("error: agents[3].sensing_radius: d_4 = 0.45 m must be > max over pairs of r_i + r_j = 0.5 m (r_1 + r_2) (Assumption 1)", 7),
        ),
        case(
            "sensing radius too small for the obstacle barrier",
            &[(AGENT_4, "{id: 4, position: [-4.0, 3.0, 6.0], sensing_radius: 0.9,")],
            Line("error: agents[3].sensing_radius: d_4 = 0.9 m must be > r_4 + r_o = 1 m for obstacle 1 (obstacles[0]), else its obstacle barrier never activates (breakpoint d_i^2 - (r_i + r_o)^2 = -0.19 m^2 is not positive)", 6),
        ),
        case(
            "Assumption 2.1: obstacles too close to each other",
            &[("[-1.0, 1.0, 3.0]", "[-3.0, 3.0, 3.2]")],
            Line("error: obstacles[1]: obstacle 1 (obstacles[0]) and obstacle 2 (obstacles[1]) are 1.8 m apart (centres); Assumption 2 needs > 2 max r_i + r_o1 + r_o2 = 2 m so that agents can pass between them", 1),
        ),
        case(
            "Assumption 2.2: obstacle too close to the boundary",
            &[("[-1.0, 1.0, 3.0]", "[0.0, 0.0, 9.0]")],
            Line("error: obstacles[1]: gap to the workspace boundary r_w - (||p_o|| + r_o) = 0.25 m; Assumption 2 needs > 2 max r_i = 0.5 m so that agents can pass", 1),
        ),
        case(
            "initial agent-agent collision",
            &[("[-3.0, 4.0, 2.0]", "[-1.0, 4.3, 4.0]")],
            Line("error: agents[2].position: agents 2 and 3 collide at t = 0: ||p_2(0) - p_3(0)|| = 0.3 m, must be > r_2 + r_3 = 0.5 m (Problem 1)", 1),
        ),
        case(
            "initial agent-obstacle collision",
            &[("[-4.0, 3.0, 6.0]", "[-3.5, 3.0, 5.5]")],
            Line("error: agents[3].position: agent 4 collides with obstacle 1 (obstacles[0]) at t = 0: ||p_4(0) - p_o|| = 0.707107 m, must be > r_4 + r_o = 1 m (Problem 1)", 1),
        ),
        case(
            "initially outside the workspace",
            &[("[-4.0, 3.0, 6.0]", "[-4.0, 3.0, 8.9]")],
            Line("error: agents[3].position: agent 4 is not inside the workspace at t = 0: ||p_4(0)|| + r_4 = 10.45833 m, must be < r_w = 10 m (Problem 1)", 3),
        ),
        case(
            "|theta_i(0)| >= pi/2",
            &[("orientation: [0, 0, 0]", "orientation: [0, \"pi/2\", 0]")],
            Line("error: agents[3].orientation: pitch theta_4(0) = 1.570796 rad (pi/2); |theta_i(0)| must be < pi/2 = 1.570796 rad (representation singularity of J_i, Problem 1)", 1),
        ),
        case(
            "edge out of sensing range at t = 0",
            &[("[-3.0, 0.0, 5.0]", "[-4.0, -1.0, 5.0]")],
            Line("error: edges[0] (1-2): agents 1 and 2 are 5.91608 m apart at t = 0, must be < min(d_1, d_2) = 5 m: an edge must start inside sensing range (N_i(0), Problem 1)", 1),
        ),
        case(
            "desired distance too short",
            &[("p_des: [-1, -1, -2]", "p_des: [-0.3, 0, 0]")],
            Line("error: edges[0] (1-2).p_des: desired distance ||p_des|| = 0.3 m must lie in (r_1 + r_2, min(d_1, d_2)) = (0.5, 5) m (Problem 1)", 1),
        ),
        case(
            "desired distance too long",
            &[("p_des: [-1, -1, -2]", "p_des: [-5, 0, 0]")],
            Line("error: edges[0] (1-2).p_des: desired distance ||p_des|| = 5 m must lie in (r_1 + r_2, min(d_1, d_2)) = (0.5, 5) m (Problem 1)", 1),
        ),
        case(
            "|theta_ij,des| >= pi",
            &[("[\"-pi/4\", 0, \"-pi/4\"]", "[\"-pi/4\", \"pi\", \"-pi/4\"]")],
            Line("error: edges[0] (1-2).q_des: desired pitch offset theta_12,des = 3.141593 rad (pi); Definition 1 needs |theta_ij,des| < pi", 2),
        ),
        case(
            "inconsistent orientation offsets around a cycle (the printed paper)",
            &[("[\"pi/8\", 0, 0]", "[\"-pi/8\", 0, 0]")],
            Line("error: edges[3] (3-4): inconsistent desired displacements around cycle 2-3-4: roll residual 0.785398 rad (pi/4); the sum of x_des along 2->3->4->2 is [x 0, y 0, z 0, phi 0.785398, theta 0, psi 0] (m, m, m, rad, rad, rad) and must be 0, else no configuration makes every gamma_i zero (infeasible formation, Definition 1)", 1),
        ),
        case(
            "inconsistent positions around a cycle",
            &[("p_des: [1, 1, 0]", "p_des: [1, 1, 0.5]")],
            Line("error: edges[3] (3-4): inconsistent desired displacements around cycle 2-3-4: z residual 0.5 m; the sum of x_des along 2->3->4->2 is [x 0, y 0, z 0.5, phi 0, theta 0, psi 0] (m, m, m, rad, rad, rad) and must be 0, else no configuration makes every gamma_i zero (infeasible formation, Definition 1)", 1),
        ),
        case(
            "goal formation puts two non-neighbours in collision",
            &[("p_des: [-2, -3, 0]", "p_des: [1, 1, 2]"), ("p_des: [1, 1, 0]", "p_des: [-2, -3, -2]")],
            Line("error: edges: the goal formation puts agents 1 and 3 (no edge between them) 0 m apart, must be > r_1 + r_3 = 0.5 m: reaching the formation would be a collision (Definition 1)", 1),
        ),
        case(
            "goal formation wider than the workspace",
            &[
                ("sensing_radius: 5.0", "sensing_radius: 11.0"),
                ("p_des: [-1, -1, -2]", "p_des: [-10.5, 0, 0]"),
                ("p_des: [-2, -3, 0]", "p_des: [-10.5, 0, 0]"),
                ("p_des: [1, 1, 0]", "p_des: [9.5, -2, 0]"),
            ],
            Line("error: edges: the goal formation of agents {1, 2, 3, 4} cannot fit in the workspace: agents 1 and 3 are 21 m apart in it, 21.5 m with their radii, which must be < 2 r_w = 20 m (Definition 1)", 1),
        ),
        case(
            "disconnected formation graph (warning only)",
            &[("  - {i: 2, j: 3, p_des: [-2, -3, 0], q_des: [\"-pi/12\", 0, 0]}\n  - {i: 2, j: 4, p_des: [-1, -2, 0], q_des: [\"pi/8\", 0, 0]}\n", "")],
            Line("warning: edges: the formation graph is not connected: 2 components {1, 2}, {3, 4}; each component converges to its own formation, with no desired displacement between components", 0),
        ),
        case(
            "physics_step does not divide control_period",
            &[("physics_step: 0.001", "physics_step: 0.003")],
            Line("error: simulation.physics_step: physics_step = 0.003 s must divide control_period = 0.01 s (their ratio 3.333333 is not an integer); e.g. 0.0025 s (4 substeps) or 0.003333 s (3 substeps)", 1),
        ),
        case(
            "physics_step longer than control_period",
            &[("physics_step: 0.001", "physics_step: 0.02")],
            Line("error: simulation.physics_step: physics_step = 0.02 s must be <= control_period = 0.01 s (the integrator takes whole steps inside one control period)", 1),
        ),
        case(
            "t_final not a multiple of control_period (warning only)",
            &[("t_final: 30.0", "t_final: 30.005")],
            Line("warning: simulation.t_final: t_final = 30.005 s is not a multiple of control_period = 0.01 s (ratio 3000.5); the run covers 3001 ticks = 30.01 s", 0),
        ),
        case(
            "non-positive mass",
            &[("{radius: 0.25, sensing_radius: 5.0}", "{radius: 0.25, sensing_radius: 5.0, mass: -2}")],
            Line("error: agent_defaults.mass: mass = -2 kg must be > 0", 1),
        ),
        case(
            "non-positive gain on one agent",
            &[(AGENT_4, "{id: 4, position: [-4.0, 3.0, 6.0], k: 0,")],
            Line("error: agents[3].k: velocity gain k_i = 0 (N s/m) must be > 0", 1),
        ),
        case(
            "negative gravity",
            &[("physics_step: 0.001}", "physics_step: 0.001, gravity: -9.81}")],
            Line("error: simulation.gravity: gravity = -9.81 m/s^2 must be >= 0 (it acts along -z; 9.81 on Earth)", 1),
        ),
        case(
            "max_force below the weight (default mass 20 kg)",
            &[("{radius: 0.25, sensing_radius: 5.0}", "{radius: 0.25, sensing_radius: 5.0, max_force: 150}")],
            Line("error: agent_defaults.max_force: max_force = 150 N of agent 1 does not exceed its weight m g = 196.2 N: the body could not hover, let alone brake; give more than 196.2 N", 4),
        ),
        case(
            "max_force below the weight on one agent",
            &[(AGENT_4, "{id: 4, position: [-4.0, 3.0, 6.0], mass: 30, max_force: 200,")],
            Line("error: agents[3].max_force: max_force = 200 N of agent 4 does not exceed its weight m g = 294.3 N: the body could not hover, let alone brake; give more than 294.3 N", 1),
        ),
        case(
            "non-positive max_torque",
            &[(AGENT_4, "{id: 4, position: [-4.0, 3.0, 6.0], max_torque: 0,")],
            Line("error: agents[3].max_torque: max_torque [N m] = 0 must be a positive finite number", 1),
        ),
        case(
            "unknown control law",
            &[("simulation: {", "controller: {law: fast}\nsimulation: {")],
            Parse("case.yaml: controller.law: unknown variant `fast`, expected `safe` or `paper` at line 18 column 19"),
        ),
        case(
            "safety decay outside (0, 1)",
            &[("simulation: {", "controller: {safety: {decay: 1.0}}\nsimulation: {")],
            Line("error: controller.safety.decay: decay = 1 must lie in (0, 1): the share of a safety margin one control period may use up (0.5 by default)", 1),
        ),
        case(
            "negative safety delay",
            &[("simulation: {", "controller: {safety: {delay: -0.01}}\nsimulation: {")],
            Line("error: controller.safety.delay: delay = -0.01 s must be a finite number >= 0 (0 in lockstep)", 1),
        ),
        case(
            "unknown key in the safety block",
            &[("simulation: {", "controller: {safety: {gamma: 0.5}}\nsimulation: {")],
            Parse("case.yaml: controller.safety: unknown field `gamma`, expected one of `decay`, `braking`, `angular_braking`, `delay` at line 18 column 23"),
        ),
    ]
}

#[test]
fn base_is_valid_and_clean() {
    let (s, r) = load(BASE, "base.yaml").expect("base parses");
    assert!(r.findings.is_empty(), "{r}");
    assert_eq!(s.agents.len(), 4);
}

#[test]
fn malformed_table() {
    let cases = cases();
    assert!(cases.len() >= 18);
    let mut failures = Vec::new();
    for c in &cases {
        let edits: Vec<(&str, &str)> = c
            .edits
            .iter()
            .map(|(a, b)| (a.as_str(), b.as_str()))
            .collect();
        let text = edit(&edits);
        let got = load(&text, "case.yaml");
        let problem = match (&c.expect, got) {
            (Parse(want), Err(e)) if e.to_string() == *want => None,
            (Parse(want), Err(e)) => Some(format!("want parse error\n  {want}\ngot\n  {e}")),
            (Parse(want), Ok((_, r))) => {
                Some(format!("want parse error\n  {want}\ngot a report\n{r}"))
            }
            (Line(_, _), Err(e)) => Some(format!("want a report, got parse error {e}")),
            (Line(want, errors), Ok((_, r))) => {
                let text = r.to_string();
                let has = text.lines().any(|l| l == *want);
                let n = r.errors().count();
                if has && n == *errors && r.is_ok() == (*errors == 0) {
                    None
                } else {
                    Some(format!(
                        "want line (and {errors} errors)\n  {want}\ngot {n} errors:\n{text}"
                    ))
                }
            }
        };
        if let Some(p) = problem {
            failures.push(format!("case `{}`: {p}", c.name));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

fn config(name: &str) -> String {
    let path = format!("{}/../config/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn paper_yaml_validates_clean() {
    let (s, r) = load(&config("paper.yaml"), "config/paper.yaml").expect("parses");
    assert!(r.findings.is_empty(), "{r}");
    assert_eq!(s.agents.len(), 4);
    assert_eq!(s.edges.len(), 4);
    assert_eq!(s.obstacles.len(), 2);
    assert_eq!(s.substeps(), 10);
    assert_eq!(s.ticks(), 3000);
    // q24 = +pi/8 (the correction).
    let e24 = s.edges.iter().find(|e| (e.i, e.j) == (2, 4)).unwrap();
    assert_eq!(e24.x_des[3], std::f64::consts::PI / 8.0);
}

#[test]
fn paper_as_printed_fails_on_cycle_2_3_4() {
    let (_, r) = load(
        &config("paper_as_printed.yaml"),
        "config/paper_as_printed.yaml",
    )
    .expect("parses");
    assert!(!r.is_ok());
    let errors: Vec<_> = r.errors().collect();
    assert_eq!(errors.len(), 1, "{r}");
    let line = errors[0].to_string();
    assert!(line.contains("2-3-4"), "{line}");
    assert!(line.contains("pi/4"), "{line}");
    assert!(line.contains("roll residual 0.785398 rad (pi/4)"), "{line}");
    assert_eq!(errors[0].severity, Severity::Error);
}

#[test]
fn the_two_paper_files_differ_only_in_q24() {
    // Keeps the two files in step: same model except the name, description and q24.
    let (a, _) = load(&config("paper.yaml"), "a").unwrap();
    let (mut b, _) = load(&config("paper_as_printed.yaml"), "b").unwrap();
    b.name = a.name.clone();
    b.description = a.description.clone();
    let k = b.edges.iter().position(|e| (e.i, e.j) == (2, 4)).unwrap();
    assert_eq!(b.edges[k].x_des[3], -std::f64::consts::PI / 8.0);
    b.edges[k].x_des[3] = -b.edges[k].x_des[3];
    assert_eq!(a, b);
}

// ---------------------------------------------------------------------------------------------
// load never panics.

/// A number as YAML, including the special values.
fn yaml_num(v: f64) -> String {
    if v.is_nan() {
        ".nan".into()
    } else if v == f64::INFINITY {
        ".inf".into()
    } else if v == f64::NEG_INFINITY {
        "-.inf".into()
    } else {
        format!("{v:?}")
    }
}

fn any_number() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -12.0..12.0f64,
        1 => Just(0.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(f64::MIN_POSITIVE),
        1 => Just(5e-324),
        1 => Just(1e300),
        1 => Just(-1e300),
        1 => any::<f64>(),
    ]
}

fn any_angle() -> BoxedStrategy<String> {
    // Mostly readable angles, so that most random scenarios reach `validate`.
    prop_oneof![
        12 => any_number().prop_map(yaml_num),
        4 => (-50i32..50, -5i32..50).prop_map(|(m, n)| format!("\"{m}pi/{n}\"")),
        2 => (-400.0..400.0f64).prop_map(|d| format!("\"{d} deg\"")),
        1 => "\"[-+*/ a-z0-9.]{0,8}\"".prop_map(|s| s),
    ]
    .boxed()
}

fn vec3(n: BoxedStrategy<String>) -> impl Strategy<Value = String> {
    (n.clone(), n.clone(), n).prop_map(|(a, b, c)| format!("[{a}, {b}, {c}]"))
}

fn num_str() -> BoxedStrategy<String> {
    any_number().prop_map(yaml_num).boxed()
}

/// A structurally valid scenario with random values, ids and edge endpoints.
fn random_scenario() -> impl Strategy<Value = String> {
    let agent = (
        0u32..6,
        vec3(num_str()),
        vec3(any_angle()),
        proptest::option::of(num_str()),
    );
    let edge = (0u32..6, 0u32..6, vec3(num_str()), vec3(any_angle()));
    let obstacle = (vec3(num_str()), num_str());
    (
        num_str(),
        proptest::collection::vec(obstacle, 0..4),
        (num_str(), num_str(), num_str(), vec3(num_str()), num_str()),
        proptest::collection::vec(agent, 0..7),
        proptest::collection::vec(edge, 0..9),
        num_str(),
        (num_str(), num_str(), num_str(), num_str(), num_str()),
    )
        .prop_map(|(rw, obstacles, defaults, agents, edges, kappa, sim)| {
            let mut t = format!("name: random\nworkspace: {{radius: {rw}}}\nobstacles:\n");
            for (c, r) in obstacles {
                t += &format!("  - {{center: {c}, radius: {r}}}\n");
            }
            if obstacles_empty(&t) {
                t = t.replace("obstacles:\n", "obstacles: []\n");
            }
            let (r, d, m, i, k) = defaults;
            t += &format!(
                "agent_defaults: {{radius: {r}, sensing_radius: {d}, mass: {m}, inertia: {i}, k: {k}}}\n"
            );
            t += if agents.is_empty() { "agents: []\n" } else { "agents:\n" };
            for (id, p, q, rad) in agents {
                let extra = rad.map(|r| format!(", radius: {r}")).unwrap_or_default();
                t += &format!("  - {{id: {id}, position: {p}, orientation: {q}{extra}}}\n");
            }
            t += if edges.is_empty() { "edges: []\n" } else { "edges:\n" };
            for (i, j, p, q) in edges {
                t += &format!("  - {{i: {i}, j: {j}, p_des: {p}, q_des: {q}}}\n");
            }
            let (tf, cp, ps, tol, g) = sim;
            t += &format!(
                "controller: {{kappa: {kappa}}}\nsimulation: {{t_final: {tf}, control_period: {cp}, \
                 physics_step: {ps}, tolerance: {tol}, gravity: {g}}}\n"
            );
            t
        })
}

fn obstacles_empty(t: &str) -> bool {
    t.ends_with("obstacles:\n")
}

/// Runs `load` and renders the outcome (so Display is exercised too).
fn exercise(text: &str) {
    match load(text, "random.yaml") {
        Ok((s, r)) => {
            let _ = r.to_string();
            let _ = s.to_string();
            let _ = formation_core::validate::components(&s);
            let _ = formation_core::validate::inconsistent_cycles(&s, 1e-9);
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 256,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0003),
        ..ProptestConfig::default()
    })]

    #[test]
    fn load_never_panics_on_garbage(text in "\\PC{0,300}") {
        exercise(&text);
    }

    #[test]
    fn load_never_panics_on_yaml_ish_text(text in "[a-z_:{}\\[\\],.\\-+ 0-9\"'#&*!|>\n]{0,400}") {
        exercise(&text);
    }

    #[test]
    fn load_never_panics_on_mutated_base(
        at in 0usize..BASE.len(),
        cut in 0usize..40,
        insert in "[a-z_:{}\\[\\],.\\- 0-9\"\n]{0,20}",
    ) {
        let bytes = BASE.as_bytes();
        let end = (at + cut).min(bytes.len());
        let mut text = String::from_utf8_lossy(&bytes[..at]).into_owned();
        text.push_str(&insert);
        text.push_str(&String::from_utf8_lossy(&bytes[end..]));
        exercise(&text);
    }

    #[test]
    fn load_never_panics_on_random_values(text in random_scenario()) {
        exercise(&text);
    }

    #[test]
    fn base_with_one_random_number_never_panics(
        which in 0usize..40,
        value in any_number(),
    ) {
        // Replace the `which`-th numeric literal of the base by `value`.
        let mut out = String::new();
        let mut n = 0;
        let mut chars = BASE.char_indices().peekable();
        let b = BASE.as_bytes();
        while let Some((k, ch)) = chars.next() {
            let starts = (ch == '-' || ch.is_ascii_digit())
                && (k == 0 || matches!(b[k - 1], b' ' | b'[' | b'{'));
            if starts {
                let mut end = k + ch.len_utf8();
                while let Some(&(j, c)) = chars.peek() {
                    if c.is_ascii_digit() || c == '.' || c == 'e' || c == '-' {
                        end = j + c.len_utf8();
                        chars.next();
                    } else {
                        break;
                    }
                }
                if n == which {
                    out.push_str(&yaml_num(value));
                } else {
                    out.push_str(&BASE[k..end]);
                }
                n += 1;
            } else {
                out.push(ch);
            }
        }
        exercise(&out);
    }
}

/// Hostile sizes are refused before the YAML parser runs, with the reason.
#[test]
fn deep_nesting_huge_files_and_endless_runs_are_refused() {
    let deep = format!(
        "name: x\nworkspace: {}1{}\n",
        "[".repeat(100),
        "]".repeat(100)
    );
    let err = formation_core::validate::load(&deep, "deep.yaml")
        .unwrap_err()
        .to_string();
    assert_eq!(
        err,
        "deep.yaml: line 2: brackets nested more than 64 deep; a scenario needs at most 3"
    );
    let huge = "#".repeat(formation_core::validate::MAX_FILE_BYTES + 1);
    let err = formation_core::validate::load(&huge, "huge.yaml")
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("huge.yaml: the file is 16777217 bytes"),
        "{err}"
    );
    // brackets inside quotes and comments do not count
    let path = format!("{}/../config/paper.yaml", env!("CARGO_MANIFEST_DIR"));
    let paper = std::fs::read_to_string(path).unwrap();
    let quoted = paper.replace(
        "name: paper",
        &format!("name: \"{}\" # {}", "[".repeat(100), "{".repeat(100)),
    );
    assert!(formation_core::validate::load(&quoted, "q.yaml").is_ok());
    let endless = paper.replace("t_final: 30.0", "t_final: 1.0e300");
    let (_, report) = formation_core::validate::load(&endless, "e.yaml").unwrap();
    assert!(
        report
            .to_string()
            .contains("error: simulation.t_final: t_final = 1e300 s"),
        "{report}"
    );
}
