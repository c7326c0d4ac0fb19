//! The figures: which exist, their sizes, the time-series charts, and writing PNG / SVG.
//!
//! Why one file of this size: each time-series figure is a short function over the same chart
//! helpers; the workspace views are in `scene.rs`.

use crate::data::{fmt_num, MarginKind, Run};
use crate::series::{
    decade_range, finite_range, linear_label, log_floor, padded, padded_with_zero, segments,
    symlog_c, YScale,
};
use crate::style::{self, agent_color, font, LegendItem, Swatch};
use crate::PlotError;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Result of drawing on a backend `DB`.
pub(crate) type DrawResult<T, DB> =
    Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Points per polyline at most (min/max decimated); about twice the widest plot in pixels.
const MAX_POINTS: usize = 2400;

/// The figures of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Figure {
    /// Paper Fig. 2: the initial workspace.
    InitialWorkspace,
    /// Paper Fig. 3: the control inputs u_i(t).
    Inputs,
    /// Paper Fig. 4: the goal functions gamma_i(t).
    Gamma,
    /// Paper Fig. 5: the obstacle functions beta_i(t).
    Beta,
    /// Paper Fig. 6: the motion of the agents and the final formation.
    Trajectories,
    /// The six spec margins over time.
    Margins,
    /// When and how much the safety layer changed each agent's wrench (`safety.csv`).
    SafetyLayer,
}

impl Figure {
    pub const ALL: [Figure; 7] = [
        Figure::InitialWorkspace,
        Figure::Inputs,
        Figure::Gamma,
        Figure::Beta,
        Figure::Trajectories,
        Figure::Margins,
        Figure::SafetyLayer,
    ];

    /// File name without extension.
    pub fn stem(self) -> &'static str {
        match self {
            Figure::InitialWorkspace => "fig2_initial_workspace",
            Figure::Inputs => "fig3_inputs",
            Figure::Gamma => "fig4_gamma",
            Figure::Beta => "fig5_beta",
            Figure::Trajectories => "fig6_trajectories",
            Figure::Margins => "margins",
            Figure::SafetyLayer => "safety_layer",
        }
    }

    /// Size in pixels (PNG) and in SVG user units.
    pub fn size(self) -> (u32, u32) {
        match self {
            Figure::InitialWorkspace | Figure::Trajectories => (1400, 1250),
            Figure::Inputs | Figure::Margins => (1500, 950),
            Figure::Gamma | Figure::Beta => (1200, 720),
            Figure::SafetyLayer => (1400, 900),
        }
    }
}

/// Where a chart's plotting area sits and which data it spans: maps data to pixels and back.
/// `y` is in axis units (see `y_scale`: log10 or symmetric-log units for those axes).
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub name: String,
    pub x: (f64, f64),
    pub y: (f64, f64),
    pub y_scale: YScale,
    /// Pixel of the data point (x.0, y.0) (bottom left of the plotting area).
    pub px_lo: (i32, i32),
    /// Pixel of the data point (x.1, y.1) (top right of the plotting area).
    pub px_hi: (i32, i32),
}

impl Panel {
    /// The pixel of data point (t, v) (v in data units; the axis scale is applied).
    pub fn to_pixel(&self, t: f64, v: f64) -> (f64, f64) {
        let v = self.y_scale.fwd(v).unwrap_or(f64::NAN);
        let fx = (t - self.x.0) / (self.x.1 - self.x.0);
        let fy = (v - self.y.0) / (self.y.1 - self.y.0);
        (
            self.px_lo.0 as f64 + fx * (self.px_hi.0 - self.px_lo.0) as f64,
            self.px_lo.1 as f64 + fy * (self.px_hi.1 - self.px_lo.1) as f64,
        )
    }
    /// The data point (t, v) at a pixel (inverse of [`Panel::to_pixel`]).
    pub fn from_pixel(&self, px: f64, py: f64) -> (f64, f64) {
        let fx = (px - self.px_lo.0 as f64) / (self.px_hi.0 - self.px_lo.0) as f64;
        let fy = (py - self.px_lo.1 as f64) / (self.px_hi.1 - self.px_lo.1) as f64;
        let t = self.x.0 + fx * (self.x.1 - self.x.0);
        let v = self.y.0 + fy * (self.y.1 - self.y.0);
        (t, self.y_scale.inv(v))
    }
    /// Pixels per unit of t and per axis unit of y.
    pub fn scale(&self) -> (f64, f64) {
        (
            ((self.px_hi.0 - self.px_lo.0) as f64 / (self.x.1 - self.x.0)).abs(),
            ((self.px_hi.1 - self.px_lo.1) as f64 / (self.y.1 - self.y.0)).abs(),
        )
    }
}

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// What a time-series chart shows.
struct ChartSpec {
    name: String,
    title: String,
    y_desc: String,
    x: (f64, f64),
    y: (f64, f64),
    y_scale: YScale,
}

/// Builds a time-series chart with axes, grid and labels; returns it and its layout.
fn chart<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    spec: &ChartSpec,
) -> DrawResult<(Chart<'a, DB>, Panel), DB> {
    let mut b = ChartBuilder::on(area);
    b.margin(10)
        .margin_right(24)
        .x_label_area_size(56)
        .y_label_area_size(86);
    if !spec.title.is_empty() {
        b.caption(&spec.title, font(style::PANEL_TITLE_SIZE));
    }
    let mut c = b.build_cartesian_2d(spec.x.0..spec.x.1, spec.y.0..spec.y.1)?;
    let scale = spec.y_scale;
    let yfmt = move |v: &f64| scale.label(*v);
    let xfmt = |v: &f64| linear_label(*v);
    c.configure_mesh()
        .x_desc("t [s]")
        .y_desc(spec.y_desc.as_str())
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .x_labels(8)
        .y_labels(if scale.is_log() { 10 } else { 8 })
        .max_light_lines(4)
        .label_style(font(style::LABEL_SIZE))
        .axis_desc_style(font(style::AXIS_DESC_SIZE))
        .bold_line_style(RGBColor(200, 200, 200).stroke_width(1))
        .light_line_style(RGBColor(238, 238, 238).stroke_width(1))
        .draw()?;
    let spec_c = c.as_coord_spec();
    let panel = Panel {
        name: spec.name.clone(),
        x: spec.x,
        y: spec.y,
        y_scale: spec.y_scale,
        px_lo: spec_c.translate(&(spec.x.0, spec.y.0)),
        px_hi: spec_c.translate(&(spec.x.1, spec.y.1)),
    };
    Ok((c, panel))
}

fn t_range(run: &Run) -> (f64, f64) {
    match finite_range(run.t.iter().copied()) {
        Some((a, b)) if b > a => (a, b),
        other => padded(other),
    }
}

/// Draws `y(t)` (on the axis scale `scale`; NaN and ±inf are gaps) as polylines in `color`.
fn draw_curve<DB: DrawingBackend>(
    c: &mut Chart<'_, DB>,
    t: &[f64],
    y: &[f64],
    scale: YScale,
    color: RGBColor,
    width: u32,
) -> DrawResult<(), DB> {
    for seg in segments(t, y, |v| scale.fwd(v), MAX_POINTS) {
        if seg.len() == 1 {
            c.draw_series(std::iter::once(Circle::new(seg[0], 2, color.filled())))?;
        } else {
            c.draw_series(std::iter::once(PathElement::new(
                seg,
                color.stroke_width(width),
            )))?;
        }
    }
    Ok(())
}

/// A horizontal dashed line at `y` across the chart.
fn hline<DB: DrawingBackend>(c: &mut Chart<'_, DB>, y: f64, color: RGBColor) -> DrawResult<(), DB> {
    let (x0, x1) = (c.x_range().start, c.x_range().end);
    let n = 60;
    let dx = (x1 - x0) / n as f64;
    c.draw_series((0..n).map(|k| {
        let a = x0 + k as f64 * dx;
        PathElement::new(vec![(a, y), (a + 0.55 * dx, y)], color.stroke_width(2))
    }))?;
    Ok(())
}

/// A message in the middle of an empty chart area.
fn empty_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    message: &str,
) -> DrawResult<(), DB> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Rectangle::new(
        [(10, 40), (w as i32 - 10, h as i32 - 10)],
        RGBColor(200, 200, 200).stroke_width(1),
    ))?;
    let center = Pos::new(HPos::Center, VPos::Center);
    area.draw(&Text::new(
        title.to_string(),
        (w as i32 / 2, 20),
        font(style::PANEL_TITLE_SIZE).pos(center),
    ))?;
    area.draw(&Text::new(
        message.to_string(),
        (w as i32 / 2, h as i32 / 2),
        font(style::AXIS_DESC_SIZE)
            .color(&RGBColor(90, 90, 90))
            .pos(center),
    ))?;
    Ok(())
}

fn ids(run: &Run) -> Vec<u32> {
    run.agents.iter().map(|a| a.id).collect()
}

/// Paper Fig. 4: gamma_i(t) on a log axis.
fn gamma<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> DrawResult<Vec<Panel>, DB> {
    let legend = style::agent_legend(
        &ids(run),
        |k| {
            run.agents[k]
                .gamma
                .iter()
                .rev()
                .find(|v| v.is_finite())
                .map(|v| format!("final {}", fmt_num(*v)))
        },
        false,
    );
    let body = style::header(
        root,
        "Goal functions γ_i(t) (paper Fig. 4)",
        &run.subtitle(),
        &legend,
    )?;
    let all = || run.agents.iter().flat_map(|a| a.gamma.iter().copied());
    let max = finite_range(all()).map(|r| r.1).unwrap_or(1.0);
    let min_pos = all()
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold(f64::INFINITY, f64::min);
    let (min_pos, max) = if min_pos.is_finite() && max > 0.0 {
        (min_pos, max)
    } else {
        (1e-6, 1.0)
    };
    let floor = log_floor(min_pos, max);
    let (y0, y1) = decade_range(floor.log10(), max.log10());
    let spec = ChartSpec {
        name: "gamma".into(),
        title: String::new(),
        y_desc: "γ_i  [m² + rad²]  (log scale)".into(),
        x: t_range(run),
        y: (y0, y1),
        y_scale: YScale::Log10 { floor },
    };
    let (mut c, panel) = chart(&body, &spec)?;
    for (k, a) in run.agents.iter().enumerate() {
        draw_curve(&mut c, &run.t, &a.gamma, spec.y_scale, agent_color(k), 2)?;
    }
    Ok(vec![panel])
}

/// Paper Fig. 5: beta_i(t).
fn beta<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> DrawResult<Vec<Panel>, DB> {
    let legend = style::agent_legend(
        &ids(run),
        |k| {
            finite_range(run.agents[k].beta.iter().copied())
                .map(|r| format!("min {}", fmt_num(r.0)))
        },
        false,
    );
    let mut legend = legend;
    legend.push(LegendItem::new(Swatch::Dashed(style::VIOLATION), "β = 0"));
    let body = style::header(
        root,
        "Obstacle functions β_i(t) (paper Fig. 5)",
        &run.subtitle(),
        &legend,
    )?;
    let r = finite_range(run.agents.iter().flat_map(|a| a.beta.iter().copied()));
    let spec = ChartSpec {
        name: "beta".into(),
        title: String::new(),
        y_desc: "β_i  [–]".into(),
        x: t_range(run),
        y: padded_with_zero(r),
        y_scale: YScale::Linear,
    };
    let (mut c, panel) = chart(&body, &spec)?;
    hline(&mut c, 0.0, style::VIOLATION)?;
    for (k, a) in run.agents.iter().enumerate() {
        draw_curve(&mut c, &run.t, &a.beta, spec.y_scale, agent_color(k), 2)?;
    }
    Ok(vec![panel])
}

/// Paper Fig. 3: u_i(t), one panel per component.
fn inputs<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> DrawResult<Vec<Panel>, DB> {
    let legend = style::agent_legend(&ids(run), |_| None, false);
    let body = style::header(
        root,
        "Control inputs u_i(t) = [f_i; τ_i] (paper Fig. 3)",
        &format!(
            "{} · symmetric log axes: linear within ±c, logarithmic beyond · f_z includes m_i g",
            run.subtitle()
        ),
        &legend,
    )?;
    let names = ["f_x", "f_y", "f_z", "τ_x", "τ_y", "τ_z"];
    let units = ["N", "N", "N", "N m", "N m", "N m"];
    let mut panels = Vec::new();
    for (k, area) in body.split_evenly((2, 3)).iter().enumerate() {
        let max_abs = finite_range(
            run.agents
                .iter()
                .flat_map(|a| a.u[k].iter().map(|v| v.abs())),
        )
        .map(|r| r.1)
        .unwrap_or(1.0);
        let y_scale = YScale::SymLog {
            c: symlog_c(max_abs),
        };
        let r = finite_range(
            run.agents
                .iter()
                .flat_map(|a| a.u[k].iter().filter_map(|v| y_scale.fwd(*v))),
        );
        let c_label = format!("{} {}", crate::data::fmt_num(symlog_c(max_abs)), units[k]);
        let spec = ChartSpec {
            name: format!("inputs/{}", names[k]),
            title: format!("{}(t)   (linear within ±{c_label})", names[k]),
            y_desc: format!("{}  [{}]", names[k], units[k]),
            x: t_range(run),
            y: padded(r),
            y_scale,
        };
        let (mut c, panel) = chart(area, &spec)?;
        for (i, a) in run.agents.iter().enumerate() {
            draw_curve(&mut c, &run.t, &a.u[k], spec.y_scale, agent_color(i), 2)?;
        }
        panels.push(panel);
    }
    Ok(panels)
}

/// The six spec margins over time.
fn margins<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> DrawResult<Vec<Panel>, DB> {
    let legend = vec![
        LegendItem::new(
            Swatch::Line(style::MARGIN),
            "margin (trajectory.csv, per control tick)",
        ),
        LegendItem::new(Swatch::Line(FORMATION), "formation error (from the states)"),
        LegendItem::new(
            Swatch::Dashed(style::VIOLATION),
            "spec limit: margin 0 / formation tolerance",
        ),
    ];
    let held = match run.summary.all_specs_held {
        Some(true) => " · summary.json: all specs held",
        Some(false) => " · summary.json: a spec was VIOLATED",
        None => "",
    };
    let body = style::header(
        root,
        "Spec margins over time (a spec holds while its margin stays > 0)",
        &format!("{}{held}", run.subtitle()),
        &legend,
    )?;
    let mut panels = Vec::new();
    for (area, m) in body.split_evenly((2, 3)).iter().zip(&run.margins) {
        if let Some(p) = margin_panel(area, run, m)? {
            panels.push(p);
        }
    }
    Ok(panels)
}

const FORMATION: RGBColor = RGBColor(0, 110, 200);

/// When and how much the safety layer changed each agent's wrench: per tick it acted, the share
/// of the nominal force (top) and torque (bottom) it replaced by braking, `1 - lambda`; ticks
/// it could not certify (it braked) in red.
fn safety_layer<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> DrawResult<Vec<Panel>, DB> {
    let rows = run.safety.as_deref().unwrap_or(&[]);
    let acted =
        |r: &&crate::data::SafetyRow| r.lambda_force < 1.0 || r.lambda_torque < 1.0 || !r.certified;
    let count = |id: u32| rows.iter().filter(acted).filter(|r| r.agent == id).count();
    let mut legend = style::agent_legend(
        &ids(run),
        |k| Some(format!("{} ticks", count(run.agents[k].id))),
        false,
    );
    legend.push(LegendItem::new(
        Swatch::Dashed(style::VIOLATION),
        "not certified: braked",
    ));
    let total = rows.iter().filter(acted).count();
    let what = match &run.safety {
        None => "no safety.csv in this run folder".to_string(),
        Some(_) if total == 0 => "the layer never changed a wrench".to_string(),
        Some(_) => format!("the layer changed the wrench on {total} agent-ticks"),
    };
    let body = style::header(
        root,
        "Safety layer: share of the nominal wrench replaced by braking, 1 − λ",
        &format!("{} · {what}", run.subtitle()),
        &legend,
    )?;
    let mut panels = Vec::new();
    type Share = fn(&crate::data::SafetyRow) -> f64;
    let parts: [(&str, Share); 2] = [
        ("force", |r| 1.0 - r.lambda_force),
        ("torque", |r| 1.0 - r.lambda_torque),
    ];
    for (area, (name, share)) in body.split_evenly((2, 1)).iter().zip(parts) {
        let spec = ChartSpec {
            name: format!("safety/{name}"),
            title: format!("{name}: 1 − λ_{name} (0: the nominal kept, 1: full braking)"),
            y_desc: format!("1 − λ_{name}"),
            x: t_range(run),
            y: (-0.05, 1.05),
            y_scale: YScale::Linear,
        };
        let (mut c, panel) = chart(area, &spec)?;
        for (k, a) in run.agents.iter().enumerate() {
            let color = agent_color(k);
            c.draw_series(
                rows.iter()
                    .filter(|r| r.agent == a.id && r.certified && share(r) > 0.0)
                    .map(|r| Circle::new((r.t, share(r)), 3, color.filled())),
            )?;
        }
        c.draw_series(
            rows.iter()
                .filter(|r| !r.certified)
                .map(|r| Cross::new((r.t, 1.0), 6, style::VIOLATION.stroke_width(2))),
        )?;
        panels.push(panel);
    }
    Ok(panels)
}

/// One panel of the margins figure: title, a line of notes from the CSV and one from
/// summary.json, then the chart.
fn margin_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    run: &Run,
    m: &crate::data::MarginSeries,
) -> DrawResult<Option<Panel>, DB> {
    let kind = m.kind;
    let title = kind.title();
    let Some(values) = &m.values else {
        let col = kind.column().unwrap_or("?");
        empty_panel(area, title, &format!("trajectory.csv has no column {col}"))?;
        return Ok(None);
    };
    let r = finite_range(values.iter().copied());
    if r.is_none() {
        let msg = if values.contains(&f64::INFINITY) {
            format!(
                "+∞ throughout ({}): nothing to violate",
                kind.why_infinite()
            )
        } else {
            format!("no finite values ({})", kind.why_infinite())
        };
        empty_panel(area, title, &msg)?;
        return Ok(None);
    }
    let summary = run.summary.specs.get(kind.key());
    let unit = kind.unit();
    let mut lines: Vec<(String, RGBColor)> = Vec::new();
    let spec;
    if kind == MarginKind::Formation {
        let tol = run.scenario.tolerance;
        let min_pos = values
            .iter()
            .copied()
            .filter(|v| v.is_finite() && *v > 0.0)
            .fold(f64::INFINITY, f64::min);
        let max = r.map(|r| r.1).unwrap_or(1.0).max(tol);
        let min_pos = if min_pos.is_finite() {
            min_pos.min(tol)
        } else {
            tol * 1e-3
        };
        let floor = log_floor(min_pos, max);
        let (y0, y1) = decade_range(floor.log10(), max.log10());
        spec = ChartSpec {
            name: format!("margins/{}", kind.key()),
            title: String::new(),
            y_desc: format!("error [{unit}]  (log scale)"),
            x: t_range(run),
            y: (y0, y1),
            y_scale: YScale::Log10 { floor },
        };
        let last = values
            .iter()
            .rev()
            .find(|v| v.is_finite())
            .copied()
            .unwrap_or(f64::NAN);
        let ok = last < tol;
        lines.push((
            format!(
                "trajectory.csv: final {} (tolerance {}) · {}",
                fmt_num(last),
                fmt_num(tol),
                if ok { "held" } else { "NOT held" }
            ),
            if ok { BLACK } else { style::VIOLATION },
        ));
        if let Some(s) = summary {
            lines.push(summary_line(s, "final", unit));
        }
    } else {
        spec = ChartSpec {
            name: format!("margins/{}", kind.key()),
            title: String::new(),
            y_desc: format!("margin [{unit}]"),
            x: t_range(run),
            y: padded_with_zero(r),
            y_scale: YScale::Linear,
        };
        let (kmin, vmin) = values
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .fold(
                (0, f64::INFINITY),
                |acc, (k, v)| if *v < acc.1 { (k, *v) } else { acc },
            );
        let ok = vmin > 0.0;
        lines.push((
            format!(
                "trajectory.csv: min {} {unit} at t = {} s · {}",
                fmt_num(vmin),
                fmt_num(run.t[kmin]),
                if ok { "held" } else { "VIOLATED" }
            ),
            if ok { BLACK } else { style::VIOLATION },
        ));
        if let Some(s) = summary {
            lines.push(summary_line(s, "min", unit));
        }
    }
    let area = style::panel_title(area, title)?;
    let (notes, area) = area.split_vertically(8 + 21 * lines.len() as u32);
    let (w, _) = notes.dim_in_pixel();
    for (k, (text, color)) in lines.iter().enumerate() {
        notes.draw(&Text::new(
            text.clone(),
            (w as i32 / 2, 2 + 21 * k as i32),
            font(style::LABEL_SIZE)
                .color(color)
                .pos(Pos::new(HPos::Center, VPos::Top)),
        ))?;
    }
    let (mut c, panel) = chart(&area, &spec)?;
    match spec.y_scale {
        YScale::Log10 { .. } => {
            let tol = run.scenario.tolerance;
            if tol > 0.0 {
                hline(&mut c, tol.log10(), style::VIOLATION)?;
            }
            draw_curve(&mut c, &run.t, values, spec.y_scale, FORMATION, 2)?;
        }
        _ => {
            if spec.y.0 < 0.0 {
                let (x0, x1) = spec.x;
                c.draw_series(std::iter::once(Rectangle::new(
                    [(x0, spec.y.0), (x1, 0.0)],
                    style::VIOLATION.mix(0.08).filled(),
                )))?;
            }
            hline(&mut c, 0.0, style::VIOLATION)?;
            draw_curve(&mut c, &run.t, values, spec.y_scale, style::MARGIN, 2)?;
        }
    }
    Ok(Some(panel))
}

fn summary_line(s: &crate::data::SpecSummary, what: &str, unit: &str) -> (String, RGBColor) {
    let v = s
        .value
        .map(|v| format!("{what} {} {unit}", fmt_num(v)))
        .unwrap_or_default();
    let (h, color) = match s.held {
        Some(true) => ("held", RGBColor(60, 60, 60)),
        Some(false) => ("VIOLATED", style::VIOLATION),
        None => ("", RGBColor(60, 60, 60)),
    };
    let sep = if v.is_empty() || h.is_empty() {
        ""
    } else {
        " · "
    };
    (
        format!("summary.json (every physics step): {v}{sep}{h}"),
        color,
    )
}

/// Draws `fig` on `root` (already sized to `fig.size()`).
pub(crate) fn draw<DB: DrawingBackend>(
    fig: Figure,
    run: &Run,
    root: &DrawingArea<DB, Shift>,
) -> DrawResult<Vec<Panel>, DB> {
    root.fill(&WHITE)?;
    match fig {
        Figure::Gamma => gamma(root, run),
        Figure::Beta => beta(root, run),
        Figure::Inputs => inputs(root, run),
        Figure::Margins => margins(root, run),
        Figure::SafetyLayer => safety_layer(root, run),
        Figure::InitialWorkspace => crate::scene::initial_workspace(root, run).map(|()| Vec::new()),
        Figure::Trajectories => crate::scene::trajectories(root, run).map(|()| Vec::new()),
    }
}

/// Runs a drawing closure, turning plotters errors and panics into [`PlotError::Draw`].
fn guarded<T>(path: &Path, f: impl FnOnce() -> Result<T, String>) -> Result<T, PlotError> {
    style::init_fonts();
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(message)) => Err(PlotError::Draw {
            path: path.to_path_buf(),
            message,
        }),
        Err(p) => {
            let message = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "panic while drawing".into());
            Err(PlotError::Draw {
                path: path.to_path_buf(),
                message: format!("plotting panicked: {message}"),
            })
        }
    }
}

pub(crate) fn write_png(fig: Figure, run: &Run, path: &Path) -> Result<(), PlotError> {
    guarded(path, || {
        let root = BitMapBackend::new(path, fig.size()).into_drawing_area();
        draw(fig, run, &root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    })
}

pub(crate) fn write_svg(fig: Figure, run: &Run, path: &Path) -> Result<(), PlotError> {
    guarded(path, || {
        let root = SVGBackend::new(path, fig.size()).into_drawing_area();
        draw(fig, run, &root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    })
}

pub(crate) fn svg_string(fig: Figure, run: &Run) -> Result<(String, Vec<Panel>), PlotError> {
    let path = Path::new(fig.stem());
    guarded(path, || {
        let mut out = String::new();
        let panels = {
            let root = SVGBackend::with_string(&mut out, fig.size()).into_drawing_area();
            let p = draw(fig, run, &root).map_err(|e| e.to_string())?;
            root.present().map_err(|e| e.to_string())?;
            p
        };
        Ok((out, panels))
    })
}
