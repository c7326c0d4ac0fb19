//! Rendering tests on synthetic run folders: every figure is written, has the right size, and
//! the drawn curves sit where the CSV values say.

use crate::data::{MarginKind, AGENT_FIELDS};
use crate::series::YScale;
use crate::{render_run, render_svg_string, Figure, Panel, PlotError, Run};
use std::fmt::Write as _;
use std::path::Path;

/// Options of a synthetic run.
struct Synth {
    agents: usize,
    obstacles: bool,
    rows: usize,
    /// Put NaN / inf into some values.
    holes: bool,
}

fn scenario_yaml(s: &Synth) -> String {
    let mut y = String::from("name: synth\nworkspace:\n  radius: 10.0\n");
    if s.obstacles {
        y.push_str("obstacles:\n  - center: [0.0, 0.0, 4.0]\n    radius: 0.7\n  - center: [3.0, -2.0, 1.0]\n    radius: 0.5\n");
    }
    y.push_str("agent_defaults:\n  radius: 0.25\n  sensing_radius: 5.0\nagents:\n");
    for a in 0..s.agents {
        let ang = a as f64 / s.agents as f64 * std::f64::consts::TAU;
        writeln!(
            y,
            "  - id: {}\n    position: [{:.3}, {:.3}, 1.0]",
            a + 1,
            3.0 * ang.cos(),
            3.0 * ang.sin()
        )
        .unwrap();
    }
    y.push_str("edges:\n");
    for a in 1..s.agents {
        writeln!(
            y,
            "  - i: {}\n    j: {}\n    p_des: [1.0, 0.0, 0.0]",
            a,
            a + 1
        )
        .unwrap();
    }
    y
}

/// Value of agent `a`, field `f` at time `t` (the synthetic truth the figures must show).
fn value(a: usize, f: &str, t: f64) -> f64 {
    let af = a as f64;
    match f {
        "px" => 3.0 * (af + t * 0.1).cos(),
        "py" => 3.0 * (af + t * 0.1).sin(),
        "pz" => 1.0 + 0.2 * t,
        "phi" | "theta" | "psi" => 0.01 * t * (af + 1.0),
        "gamma" => 10.0 * (af + 1.0) * (-(1.0 + 0.2 * af) * t).exp(),
        "beta" => 0.1 + 0.05 * (t * (1.0 + af)).sin() + 0.01 * af,
        "fx" => 2000.0 * (-3.0 * t).exp() * (5.0 * t + af).cos(),
        "fy" => -50.0 * (t + af).sin(),
        "fz" => 196.2 + 500.0 * (-t).exp(),
        "tx" | "ty" | "tz" => 0.5 * (t * 2.0 + af).sin(),
        _ => 0.0,
    }
}

fn csv(s: &Synth) -> String {
    let mut out = String::from("t");
    for a in 0..s.agents {
        for f in AGENT_FIELDS {
            write!(out, ",a{}_{f}", a + 1).unwrap();
        }
    }
    out.push_str(",m_agent_collision,m_obstacle_collision,m_workspace_boundary,m_connectivity,m_singularity\n");
    for k in 0..s.rows {
        let t = k as f64 * 0.01;
        write!(out, "{t}").unwrap();
        for a in 0..s.agents {
            for f in AGENT_FIELDS {
                let last = k + 1 == s.rows;
                let is_u = matches!(f, "fx" | "fy" | "fz" | "tx" | "ty" | "tz");
                let hole = s.holes && a == 0 && f == "beta" && (100..110).contains(&k);
                if (last && is_u) || hole {
                    out.push(',');
                } else if s.holes && a == 0 && f == "gamma" && k == 50 {
                    out.push_str(",NaN");
                } else if s.holes && a == 0 && f == "fx" && k == 70 {
                    out.push_str(",inf");
                } else {
                    write!(out, ",{}", value(a, f, t)).unwrap();
                }
            }
        }
        let obstacle = if s.obstacles {
            format!("{}", 0.4 + 0.1 * t)
        } else {
            "inf".into()
        };
        let agent = if s.holes && k % 7 == 0 {
            "inf".to_string()
        } else {
            format!("{}", 0.8 - 0.01 * t)
        };
        writeln!(
            out,
            ",{agent},{obstacle},{},{},{}",
            1.5 + 0.01 * t,
            0.4,
            1.5
        )
        .unwrap();
    }
    out
}

const SUMMARY: &str = r#"{"scenario": "synth", "mode": "in_process", "clock": "lockstep",
  "all_specs_held": true,
  "specs": {"formation": {"held": true, "max_final_error": 1e-4},
            "agent_collision": {"held": true, "min_margin": 0.5},
            "singularity": {"held": true, "max_abs_theta": 0.1}}}"#;

fn write_run(dir: &Path, s: &Synth) {
    std::fs::write(dir.join("scenario.yaml"), scenario_yaml(s)).unwrap();
    std::fs::write(dir.join("trajectory.csv"), csv(s)).unwrap();
    std::fs::write(dir.join("summary.json"), SUMMARY).unwrap();
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

fn check_render(s: Synth) {
    let tmp = tempfile::tempdir().unwrap();
    write_run(tmp.path(), &s);
    let written = render_run(tmp.path()).unwrap();
    assert_eq!(written.len(), 2 * Figure::ALL.len());
    for fig in Figure::ALL {
        let (w, h) = fig.size();
        let png = tmp
            .path()
            .join("figures")
            .join(format!("{}.png", fig.stem()));
        let svg = tmp
            .path()
            .join("figures")
            .join(format!("{}.svg", fig.stem()));
        assert!(written.contains(&png) && written.contains(&svg));
        let bytes = std::fs::read(&png).unwrap();
        assert!(
            bytes.len() > 20_000,
            "{} is only {} bytes",
            png.display(),
            bytes.len()
        );
        assert_eq!(png_size(&bytes), (w, h), "{}", png.display());
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(
            text.len() > 5_000,
            "{} is only {} bytes",
            svg.display(),
            text.len()
        );
        assert!(
            text.starts_with(&format!("<svg width=\"{w}\" height=\"{h}\"")),
            "{}",
            svg.display()
        );
        assert!(text.trim_end().ends_with("</svg>"));
        assert!(text.contains("<text"), "{} has text", svg.display());
    }
}

#[test]
fn renders_two_agents_without_obstacles() {
    check_render(Synth {
        agents: 2,
        obstacles: false,
        rows: 400,
        holes: false,
    });
}

#[test]
fn renders_eight_agents_with_obstacles_nan_and_inf() {
    check_render(Synth {
        agents: 8,
        obstacles: true,
        rows: 3001,
        holes: true,
    });
}

#[test]
fn renders_a_single_row_and_constant_values() {
    // One row: flat ranges, no lines (single points), u all empty.
    check_render(Synth {
        agents: 2,
        obstacles: false,
        rows: 1,
        holes: false,
    });
}

#[test]
fn renders_many_agents() {
    check_render(Synth {
        agents: 14,
        obstacles: true,
        rows: 200,
        holes: true,
    });
}

/// Polylines of the SVG stroked in `color` (`#RRGGBB`) with `stroke-width="2"` (curves; the
/// legend swatches are width 3), as pixel points.
fn polylines(svg: &str, color: &str) -> Vec<Vec<(f64, f64)>> {
    let needle = format!("stroke=\"{color}\" stroke-width=\"2\" points=\"");
    svg.match_indices(&needle)
        .map(|(i, _)| {
            let rest = &svg[i + needle.len()..];
            let end = rest.find('"').unwrap();
            rest[..end]
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect()
        })
        .collect()
}

fn hex(c: plotters::style::RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// Every drawn point of `curves` is within 1.5 px of a data sample (t_k, y_k) of the panel,
/// and the curves cover the whole time span of the finite data.
fn assert_on_data(panel: &Panel, curves: &[Vec<(f64, f64)>], t: &[f64], y: &[f64]) {
    assert!(!curves.is_empty(), "{}: no curve drawn", panel.name);
    let samples: Vec<(f64, f64)> = t
        .iter()
        .zip(y)
        .filter(|(_, v)| v.is_finite())
        .map(|(t, v)| panel.to_pixel(*t, *v))
        .collect();
    let mut n = 0;
    for (px, py) in curves.iter().flatten() {
        let best = samples
            .iter()
            .map(|(sx, sy)| (sx - px).abs().max((sy - py).abs()))
            .fold(f64::INFINITY, f64::min);
        assert!(
            best <= 1.5,
            "{}: point ({px}, {py}) is {best} px from the data",
            panel.name
        );
        n += 1;
    }
    let xs: Vec<f64> = curves.iter().flatten().map(|p| p.0).collect();
    let (lo, hi) = (
        xs.iter().copied().fold(f64::INFINITY, f64::min),
        xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let (tlo, thi) = (samples.first().unwrap().0, samples.last().unwrap().0);
    assert!(
        (lo - tlo).abs() <= 1.5 && (hi - thi).abs() <= 1.5,
        "{}: spans the data",
        panel.name
    );
    assert!(n > 50, "{}: {n} points", panel.name);
    // And back: the inverse mapping recovers data values (tolerance: one pixel in axis units).
    let (sx, sy) = panel.scale();
    let (p0x, p0y) = samples[samples.len() / 2];
    let (tb, vb) = panel.from_pixel(p0x, p0y);
    let k = t
        .iter()
        .zip(y)
        .filter(|(_, v)| v.is_finite())
        .nth(samples.len() / 2)
        .unwrap();
    assert!((tb - k.0).abs() <= 1.0 / sx);
    let fwd = |v: f64| panel.y_scale.fwd(v).unwrap();
    assert!((fwd(vb) - fwd(*k.1)).abs() <= 1.0 / sy);
}

fn synth_run(s: &Synth) -> Run {
    let tmp = tempfile::tempdir().unwrap();
    write_run(tmp.path(), s);
    Run::load(tmp.path()).unwrap()
}

#[test]
fn curves_agree_with_the_csv() {
    let s = Synth {
        agents: 4,
        obstacles: true,
        rows: 3001,
        holes: true,
    };
    let run = synth_run(&s);
    // gamma (log axis) and beta (linear), one curve per agent in its colour.
    for fig in [Figure::Gamma, Figure::Beta] {
        let (svg, panels) = render_svg_string(fig, &run).unwrap();
        assert_eq!(panels.len(), 1);
        let p = &panels[0];
        assert_eq!(p.y_scale.is_log(), fig == Figure::Gamma);
        for (k, a) in run.agents.iter().enumerate() {
            let series = if fig == Figure::Gamma {
                &a.gamma
            } else {
                &a.beta
            };
            let curves = polylines(&svg, &hex(crate::style::agent_color(k)));
            assert_on_data(p, &curves, &run.t, series);
        }
        // The holes of agent 1 (NaN gamma at row 50, 10 empty beta rows) split its curve.
        let c0 = polylines(&svg, &hex(crate::style::agent_color(0)));
        assert_eq!(c0.len(), 2, "{fig:?}: one gap");
    }
    // inputs: the six panels are symmetric-log; check f_x and f_z.
    let (svg, panels) = render_svg_string(Figure::Inputs, &run).unwrap();
    assert_eq!(panels.len(), 6);
    assert!(matches!(panels[0].y_scale, YScale::SymLog { .. }));
    for (panel, comp) in [(&panels[0], 0), (&panels[2], 2)] {
        // Curves of one colour exist in every panel: pick those inside this panel's box.
        for (k, a) in run.agents.iter().enumerate() {
            let curves: Vec<_> = polylines(&svg, &hex(crate::style::agent_color(k)))
                .into_iter()
                .filter(|c| inside(panel, c[0]))
                .collect();
            assert_on_data(panel, &curves, &run.t, &a.u[comp]);
        }
    }
    // margins: agent collision has inf every 7th row (gaps), formation error is computed.
    let (svg, panels) = render_svg_string(Figure::Margins, &run).unwrap();
    assert_eq!(panels.len(), 6);
    let margin = &panels[0];
    assert_eq!(margin.name, "margins/agent_collision");
    let values = run
        .margin(MarginKind::AgentCollision)
        .values
        .clone()
        .unwrap();
    let curves: Vec<_> = polylines(&svg, &hex(crate::style::MARGIN))
        .into_iter()
        .filter(|c| inside(margin, c[0]))
        .collect();
    assert_on_data(margin, &curves, &run.t, &values);
    let formation = panels
        .iter()
        .find(|p| p.name == "margins/formation")
        .unwrap();
    let fe = run.margin(MarginKind::Formation).values.clone().unwrap();
    let curves: Vec<_> = polylines(&svg, "#006EC8")
        .into_iter()
        .filter(|c| inside(formation, c[0]))
        .collect();
    assert_on_data(formation, &curves, &run.t, &fe);
}

fn inside(p: &Panel, (x, y): (f64, f64)) -> bool {
    let (x0, x1) = (
        p.px_lo.0.min(p.px_hi.0) as f64,
        p.px_lo.0.max(p.px_hi.0) as f64,
    );
    let (y0, y1) = (
        p.px_lo.1.min(p.px_hi.1) as f64,
        p.px_lo.1.max(p.px_hi.1) as f64,
    );
    x >= x0 - 1.0 && x <= x1 + 1.0 && y >= y0 - 1.0 && y <= y1 + 1.0
}

#[test]
fn formation_error_matches_the_states() {
    let run = synth_run(&Synth {
        agents: 3,
        obstacles: false,
        rows: 10,
        holes: false,
    });
    let fe = run.margin(MarginKind::Formation).values.clone().unwrap();
    for (k, t) in run.t.iter().enumerate() {
        let mut worst: f64 = 0.0;
        for a in 0..2 {
            let mut sq = 0.0;
            for (f, des) in [
                ("px", 1.0),
                ("py", 0.0),
                ("pz", 0.0),
                ("phi", 0.0),
                ("theta", 0.0),
                ("psi", 0.0),
            ] {
                sq += (value(a, f, *t) - value(a + 1, f, *t) - des).powi(2);
            }
            worst = worst.max(sq.sqrt());
        }
        assert!(
            (fe[k] - worst).abs() < 1e-9,
            "row {k}: {} vs {worst}",
            fe[k]
        );
    }
}

#[test]
fn inf_margins_are_reported_not_drawn() {
    let run = synth_run(&Synth {
        agents: 2,
        obstacles: false,
        rows: 100,
        holes: false,
    });
    let (svg, panels) = render_svg_string(Figure::Margins, &run).unwrap();
    assert!(!panels
        .iter()
        .any(|p| p.name == "margins/obstacle_collision"));
    assert!(svg.contains("+∞ throughout (no obstacles)"));
}

#[test]
fn errors_name_the_file() {
    let s = Synth {
        agents: 2,
        obstacles: false,
        rows: 10,
        holes: false,
    };
    let tmp = tempfile::tempdir().unwrap();
    // Missing files.
    let e = render_run(tmp.path()).unwrap_err();
    assert!(matches!(e, PlotError::Read { .. }));
    assert!(e.to_string().contains("scenario.yaml"), "{e}");
    write_run(tmp.path(), &s);
    std::fs::remove_file(tmp.path().join("trajectory.csv")).unwrap();
    let e = render_run(tmp.path()).unwrap_err();
    assert!(e.to_string().contains("trajectory.csv"), "{e}");
    // A bad number.
    let mut text = csv(&s);
    text = text.replacen("\n0.01,", "\n0.01x,", 1);
    std::fs::write(tmp.path().join("trajectory.csv"), &text).unwrap();
    let e = render_run(tmp.path()).unwrap_err();
    let m = e.to_string();
    assert!(
        m.contains("trajectory.csv") && m.contains("line 3") && m.contains("`t`"),
        "{m}"
    );
    // A short row.
    std::fs::write(tmp.path().join("trajectory.csv"), "t,a1_px\n0,1\n").unwrap();
    let e = render_run(tmp.path()).unwrap_err();
    assert!(e.to_string().contains("no column `a1_py`"), "{e}");
    // A scenario that does not parse.
    write_run(tmp.path(), &s);
    std::fs::write(tmp.path().join("scenario.yaml"), "name: [").unwrap();
    let e = render_run(tmp.path()).unwrap_err();
    assert!(
        matches!(e, PlotError::Scenario { .. }) && e.to_string().contains("scenario.yaml"),
        "{e}"
    );
    // Bad summary.
    write_run(tmp.path(), &s);
    std::fs::write(tmp.path().join("summary.json"), "{").unwrap();
    let e = render_run(tmp.path()).unwrap_err();
    assert!(e.to_string().contains("summary.json"), "{e}");
}

#[test]
fn agent_colours_are_distinct_and_stable() {
    let cs: Vec<_> = (0..24).map(crate::style::agent_color).collect();
    for i in 0..cs.len() {
        for j in 0..i {
            assert_ne!(cs[i], cs[j], "agents {i} and {j}");
        }
    }
    assert_eq!(crate::style::agent_color(3), crate::style::agent_color(3));
}

/// `safety.csv` as the core writes it reads back row for row; the figure draws one dot per
/// acting tick where its `1 - lambda` says; a bad file is an error naming it; a run folder
/// without one still renders (runs from before the layer).
#[test]
fn the_safety_figure_reads_safety_csv() {
    use formation_core::safety::{Action, Constraint};
    use formation_core::safety_log::{Record, SafetyLog};
    let s = Synth {
        agents: 3,
        obstacles: true,
        rows: 60,
        holes: false,
    };
    let tmp = tempfile::tempdir().unwrap();
    write_run(tmp.path(), &s);
    let scenario = synth_run(&s).scenario;
    let mut log = SafetyLog::default();
    for k in 0..10u64 {
        log.push(Record {
            tick: k,
            id: 2,
            action: Action {
                lambda_force: 0.1 * k as f64,
                force_binding: Some(Constraint::Obstacle(1)),
                certified: k != 4,
                ..Action::NONE
            },
        });
    }
    std::fs::write(tmp.path().join("safety.csv"), log.csv(&scenario)).unwrap();
    let run = Run::load(tmp.path()).unwrap();
    let rows = run.safety.as_ref().unwrap();
    assert_eq!(rows.len(), 10);
    assert_eq!(
        (rows[3].agent, rows[3].lambda_force, rows[4].certified),
        (2, 0.30000000000000004, false)
    );
    let (svg, panels) = render_svg_string(Figure::SafetyLayer, &run).unwrap();
    assert_eq!(panels.len(), 2);
    // Agent 2 is the second colour; its dots sit at (t_k, 1 - lambda_k) on the force panel.
    let color = hex(crate::style::agent_color(1));
    let dots: Vec<(f64, f64)> = svg
        .split("<circle")
        .skip(1)
        .filter(|c| c.contains(&color))
        .map(|c| {
            let num = |k: &str| {
                let i = c.find(&format!("{k}=\"")).unwrap() + k.len() + 2;
                c[i..].split('"').next().unwrap().parse::<f64>().unwrap()
            };
            panels[0].from_pixel(num("cx"), num("cy"))
        })
        .collect();
    // Ticks 0-9 but 4 (uncertified, drawn as a cross) and 9 ... all have 1 - lambda > 0.
    assert_eq!(dots.len(), 9, "{dots:?}");
    for (t, y) in dots {
        let k = (t / 0.01).round();
        assert!((y - (1.0 - 0.1 * k)).abs() < 0.02, "tick {k}: {y}");
    }
    // Bad file, missing file.
    std::fs::write(tmp.path().join("safety.csv"), "t,tick,agent\n0,0,x\n").unwrap();
    let e = render_run(tmp.path()).unwrap_err();
    assert!(e.to_string().contains("safety.csv"), "{e}");
    std::fs::remove_file(tmp.path().join("safety.csv")).unwrap();
    assert_eq!(render_run(tmp.path()).unwrap().len(), 2 * Figure::ALL.len());
}
