use formation_core::validate::load;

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

fn edit(pairs: &[(&str, &str)]) -> String {
    let mut t = BASE.to_string();
    for (from, to) in pairs {
        assert!(t.contains(from), "base has no {from:?}");
        t = t.replacen(from, to, 1);
    }
    t
}

#[test]
fn dump() {
    let cases: Vec<(&str, String)> = vec![
        ("syntax", edit(&[("{id: 1, position: [-3.0, 0.0, 5.0]}", "{id: 1, position: [-3.0, 0.0, 5.0}")])),
        ("unknown top", edit(&[("name: base\n", "name: base\ncolour: red\n")])),
        ("unknown agent", edit(&[("{id: 2, position: [-1.0, 4.0, 4.0]}", "{id: 2, position: [-1.0, 4.0, 4.0], colour: red}")])),
        ("missing workspace", edit(&[("workspace: {radius: 10.0}\n", "")])),
        ("missing radius", edit(&[("{radius: 0.25, sensing_radius: 5.0}", "{sensing_radius: 5.0}")])),
        ("wrong type", edit(&[("{radius: 10.0}", "{radius: ten}")])),
        ("nan", edit(&[("{radius: 10.0}", "{radius: .nan}")])),
        ("inf", edit(&[("[-3.0, 4.0, 2.0]", "[-3.0, 4.0, .inf]")])),
        ("dup id", edit(&[("{id: 3,", "{id: 2,")])),
        ("unknown edge id", edit(&[("{i: 3, j: 4,", "{i: 3, j: 7,")])),
        ("dup edge", edit(&[("{i: 3, j: 4, p_des: [1, 1, 0], q_des: [\"5pi/24\", 0, 0]}", "{i: 3, j: 4, p_des: [1, 1, 0], q_des: [\"5pi/24\", 0, 0]}\n  - {i: 4, j: 3, p_des: [-1, -1, 0], q_des: [\"-5pi/24\", 0, 0]}")])),
        ("self edge", edit(&[("{i: 3, j: 4, p_des: [1, 1, 0], q_des: [\"5pi/24\", 0, 0]}", "{i: 3, j: 4, p_des: [1, 1, 0], q_des: [\"5pi/24\", 0, 0]}\n  - {i: 4, j: 4, p_des: [1, 0, 0]}")])),
        ("assumption 1", edit(&[("{id: 4, position: [-4.0, 3.0, 6.0],", "{id: 4, position: [-4.0, 3.0, 6.0], sensing_radius: 0.45,")])),
        ("assumption 2 sep", edit(&[("[-1.0, 1.0, 3.0]", "[-3.0, 3.0, 3.2]")])),
        ("assumption 2 gap", edit(&[("[-1.0, 1.0, 3.0]", "[0.0, 0.0, 9.0]")])),
        ("agent collision", edit(&[("[-3.0, 4.0, 2.0]", "[-1.0, 4.3, 4.0]")])),
        ("obstacle collision", edit(&[("[-4.0, 3.0, 6.0]", "[-3.5, 3.0, 5.5]")])),
        ("outside", edit(&[("[-4.0, 3.0, 6.0]", "[-4.0, 3.0, 8.9]")])),
        ("theta0", edit(&[("orientation: [0, 0, 0]", "orientation: [0, \"pi/2\", 0]")])),
        ("edge range", edit(&[("[-3.0, 0.0, 5.0]", "[-4.0, -1.0, 5.0]")])),
        ("desired short", edit(&[("p_des: [-1, -1, -2]", "p_des: [-0.3, 0, 0]")])),
        ("desired long", edit(&[("p_des: [-1, -1, -2]", "p_des: [-5, 0, 0]")])),
        ("theta des", edit(&[("[\"-pi/4\", 0, \"-pi/4\"]", "[\"-pi/4\", \"pi\", \"-pi/4\"]")])),
        ("cycle", edit(&[("[\"pi/8\", 0, 0]", "[\"-pi/8\", 0, 0]")])),
        ("cycle pos", edit(&[("p_des: [1, 1, 0]", "p_des: [1, 1, 0.5]")])),
        ("disconnected", edit(&[("  - {i: 2, j: 3, p_des: [-2, -3, 0], q_des: [\"-pi/12\", 0, 0]}\n  - {i: 2, j: 4, p_des: [-1, -2, 0], q_des: [\"pi/8\", 0, 0]}\n", "")])),
        ("no edge", edit(&[("  - {id: 4, position: [-4.0, 3.0, 6.0], orientation: [0, 0, 0]}\n", "  - {id: 4, position: [-4.0, 3.0, 6.0], orientation: [0, 0, 0]}\n  - {id: 5, position: [3.0, 3.0, 3.0]}\n")])),
        ("one agent", edit(&[("  - {id: 2, position: [-1.0, 4.0, 4.0]}\n  - {id: 3, position: [-3.0, 4.0, 2.0]}\n  - {id: 4, position: [-4.0, 3.0, 6.0], orientation: [0, 0, 0]}\n", ""), ("edges:\n", "edges: []\nx_edges:\n")])),
        ("physics step", edit(&[("physics_step: 0.001", "physics_step: 0.003")])),
        ("physics step big", edit(&[("physics_step: 0.001", "physics_step: 0.02")])),
        ("bad angle", edit(&[("\"5pi/24\"", "\"5pi/zero\"")])),
        ("negative mass", edit(&[("{radius: 0.25, sensing_radius: 5.0}", "{radius: 0.25, sensing_radius: 5.0, mass: -2}")])),
        ("negative gravity", edit(&[("physics_step: 0.001}", "physics_step: 0.001, gravity: -9.81}")])),
        ("t_final", edit(&[("t_final: 30.0", "t_final: 30.005")])),
        ("barrier", edit(&[("{id: 4, position: [-4.0, 3.0, 6.0],", "{id: 4, position: [-4.0, 3.0, 6.0], sensing_radius: 0.9,")])),
        ("goal collision", edit(&[("p_des: [-2, -3, 0]", "p_des: [1, 1, 2]"), ("p_des: [1, 1, 0]", "p_des: [-2, -3, -2]")])),
        ("too wide", edit(&[("sensing_radius: 5.0", "sensing_radius: 11.0"), ("p_des: [-1, -1, -2]", "p_des: [-10.5, 0, 0]"), ("p_des: [-2, -3, 0]", "p_des: [-10.5, 0, 0]"), ("p_des: [1, 1, 0]", "p_des: [9.5, -2, 0]")])),
        ("negative id", edit(&[("{id: 3,", "{id: -3,")])),
    ];
    for (name, text) in cases {
        println!("=== {name}");
        match load(&text, "case.yaml") {
            Err(e) => println!("PARSE {e}"),
            Ok((_, r)) => println!("{r}"),
        }
    }
}
