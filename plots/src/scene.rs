//! The workspace figures (paper Fig. 2 and Fig. 6): a 3D view zoomed on the agents and
//! obstacles, the whole workspace seen from above, and two zoomed side projections.
//! Spheres are drawn to scale (equal axis scales in every panel).
//!
//! Why one file of this size: the four panels share one projection and one sphere-drawing
//! routine, so the file holds the whole of one figure.

use crate::data::Run;
use crate::figures::DrawResult;
use crate::series::linear_label;
use crate::style::{self, agent_color, font, shade, LegendItem, Swatch};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::{CoordTranslate, Shift};
use plotters::element::{Drawable, PointCollection};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters_backend::{BackendCoord, DrawingErrorKind};

/// A sphere: an agent or an obstacle.
struct Ball {
    c: [f64; 3],
    r: f64,
    color: RGBColor,
    label: Option<String>,
    obstacle: bool,
}

/// A line between two points (a formation edge).
struct Edge {
    a: [f64; 3],
    b: [f64; 3],
    color: RGBColor,
    dashed: bool,
}

/// Everything a workspace figure draws.
struct Scene {
    balls: Vec<Ball>,
    /// Agent paths, in agent colours.
    paths: Vec<(Vec<[f64; 3]>, RGBColor)>,
    /// Start markers (rings).
    starts: Vec<([f64; 3], RGBColor)>,
    edges: Vec<Edge>,
    workspace_r: f64,
    /// Centre and half side of the zoomed cube.
    roi: ([f64; 3], f64),
}

const AXES: [&str; 3] = ["x", "y", "z"];

/// Points of a path kept for drawing (every k-th, ends included).
const MAX_PATH_POINTS: usize = 1500;

fn finite3(p: &[f64; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

/// The cube that holds every ball and path point, with a margin.
fn roi(balls: &[Ball], paths: &[(Vec<[f64; 3]>, RGBColor)], workspace_r: f64) -> ([f64; 3], f64) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    let mut add = |p: &[f64; 3], r: f64| {
        if !finite3(p) || !r.is_finite() {
            return;
        }
        for k in 0..3 {
            lo[k] = lo[k].min(p[k] - r);
            hi[k] = hi[k].max(p[k] + r);
        }
    };
    for b in balls {
        add(&b.c, b.r);
    }
    for (p, _) in paths {
        for q in p {
            add(q, 0.0);
        }
    }
    if !lo[0].is_finite() {
        let r = if workspace_r.is_finite() && workspace_r > 0.0 {
            workspace_r
        } else {
            1.0
        };
        return ([0.0; 3], r);
    }
    let c = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let ext = (0..3).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let half = 0.5 * ext * 1.08 + 0.4;
    (c, half)
}

fn build_scene(run: &Run, final_state: bool) -> Scene {
    let s = &run.scenario;
    let n = run.len();
    let mut balls = Vec::new();
    let mut paths = Vec::new();
    let mut starts = Vec::new();
    // The row to show the agents at: the first, or the last row with a finite position.
    let row_of = |a: usize| -> usize {
        if !final_state {
            return 0;
        }
        (0..n)
            .rev()
            .find(|&k| finite3(&run.position(a, k)))
            .unwrap_or(0)
    };
    for (k, a) in s.agents.iter().enumerate() {
        let color = agent_color(k);
        let p = if n > 0 {
            run.position(k, row_of(k))
        } else {
            [a.p0.x, a.p0.y, a.p0.z]
        };
        balls.push(Ball {
            c: p,
            r: a.radius,
            color,
            label: Some(a.id.to_string()),
            obstacle: false,
        });
        if final_state && n > 0 {
            let stride = n.div_ceil(MAX_PATH_POINTS).max(1);
            let mut path: Vec<[f64; 3]> = (0..n)
                .step_by(stride)
                .map(|r| run.position(k, r))
                .filter(finite3)
                .collect();
            let last = run.position(k, n - 1);
            if finite3(&last) {
                path.push(last);
            }
            if let Some(first) = path.first() {
                starts.push((*first, color));
            }
            paths.push((path, color));
        }
    }
    for o in &s.obstacles {
        balls.push(Ball {
            c: [o.center.x, o.center.y, o.center.z],
            r: o.radius,
            color: style::OBSTACLE,
            label: None,
            obstacle: true,
        });
    }
    let mut edges = Vec::new();
    for e in &s.edges {
        let (Some(i), Some(j)) = (s.index_of(e.i), s.index_of(e.j)) else {
            continue;
        };
        if finite3(&balls[i].c) && finite3(&balls[j].c) {
            edges.push(Edge {
                a: balls[i].c,
                b: balls[j].c,
                color: if final_state {
                    RGBColor(25, 25, 25)
                } else {
                    RGBColor(120, 120, 120)
                },
                dashed: !final_state,
            });
        }
    }
    let workspace_r = s.workspace_radius;
    let roi = roi(&balls, &paths, workspace_r);
    Scene {
        balls,
        paths,
        starts,
        edges,
        workspace_r,
        roi,
    }
}

fn legend(run: &Run, final_state: bool) -> Vec<LegendItem> {
    let ids: Vec<u32> = run.agents.iter().map(|a| a.id).collect();
    let mut items = style::agent_legend(&ids, |_| None, true);
    if !run.scenario.obstacles.is_empty() {
        items.push(LegendItem::new(Swatch::Disc(style::OBSTACLE), "obstacle"));
    }
    if final_state {
        items.push(LegendItem::new(
            Swatch::Ring(RGBColor(80, 80, 80)),
            "start p_i(0)",
        ));
        items.push(LegendItem::new(
            Swatch::Line(RGBColor(25, 25, 25)),
            "formation edge at t_final",
        ));
    } else {
        items.push(LegendItem::new(
            Swatch::Dashed(RGBColor(120, 120, 120)),
            "formation edge (i, j)",
        ));
    }
    items.push(LegendItem::new(
        Swatch::Dashed(style::WORKSPACE),
        "workspace boundary ‖p‖ = r_w",
    ));
    items
}

/// Paper Fig. 2.
pub(crate) fn initial_workspace<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> DrawResult<(), DB> {
    let scene = build_scene(run, false);
    let body = style::header(
        root,
        "Initial workspace, t = 0 (paper Fig. 2)",
        &format!("{} · spheres to scale", run.subtitle()),
        &legend(run, false),
    )?;
    draw_scene(&body, &scene, "3D view at t = 0")
}

/// Paper Fig. 6.
pub(crate) fn trajectories<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    run: &Run,
) -> DrawResult<(), DB> {
    let scene = build_scene(run, true);
    let t1 = run.t.last().copied().unwrap_or(f64::NAN);
    let body = style::header(
        root,
        "Motion of the agents and final formation (paper Fig. 6)",
        &format!(
            "{} · paths over t ∈ [0, {}] s, agents drawn at t = {} s",
            run.subtitle(),
            crate::data::fmt_num(t1),
            crate::data::fmt_num(t1)
        ),
        &legend(run, true),
    )?;
    draw_scene(&body, &scene, "3D view")
}

fn draw_scene<DB: DrawingBackend>(
    body: &DrawingArea<DB, Shift>,
    scene: &Scene,
    title3d: &str,
) -> DrawResult<(), DB> {
    let panels = body.split_evenly((2, 2));
    draw_3d(&panels[0], scene, title3d)?;
    let full = scene.workspace_r.is_finite() && scene.workspace_r > 0.0;
    let views = [
        (0, 1, 2, 1.0, full, "top view (x-y plane), whole workspace"),
        (0, 2, 1, -1.0, false, "side view (x-z plane), zoomed"),
        (1, 2, 0, 1.0, false, "side view (y-z plane), zoomed"),
    ];
    for (area, (u, v, w, sign, whole, title)) in panels[1..].iter().zip(views) {
        draw_projection(area, scene, [u, v, w], sign, whole, title)?;
    }
    Ok(())
}

fn draw_3d<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene,
    title: &str,
) -> DrawResult<(), DB> {
    let area = style::panel_title(area, title)?;
    let (c, h) = scene.roi;
    // plotters' 3D Y axis is vertical, and its frame is mirrored with respect to ours:
    // chart (X, Y, Z) = our (x, z, -y) keeps the view right-handed.
    let mut chart = ChartBuilder::on(&area).margin(16).build_cartesian_3d(
        c[0] - h..c[0] + h,
        c[2] - h..c[2] + h,
        -c[1] - h..-c[1] + h,
    )?;
    chart.with_projection(|mut pb| {
        pb.yaw = 0.6;
        pb.pitch = 0.4;
        pb.scale = 0.85;
        pb.into_matrix()
    });
    let fmt = |v: &f64| linear_label(*v);
    let fmt_neg = |v: &f64| linear_label(-*v);
    chart
        .configure_axes()
        .label_style(font(style::LABEL_SIZE - 1))
        .tick_size(6)
        .x_labels(5)
        .y_labels(5)
        .z_labels(5)
        .max_light_lines(1)
        .axis_panel_style(RGBColor(246, 246, 246).filled())
        .bold_grid_style(RGBColor(205, 205, 205).stroke_width(1))
        .light_grid_style(RGBColor(232, 232, 232).stroke_width(1))
        .x_formatter(&fmt)
        .y_formatter(&fmt)
        .z_formatter(&fmt_neg)
        .draw()?;
    let to = |p: &[f64; 3]| (p[0], p[2], -p[1]);
    let spec = chart.as_coord_spec().clone();
    // Axis names outside the middle of the box edges that carry the tick labels.
    let lo = [c[0] - h, c[2] - h, -c[1] - h];
    let hi = [c[0] + h, c[2] + h, -c[1] + h];
    let desc = font(style::AXIS_DESC_SIZE).pos(Pos::new(HPos::Center, VPos::Center));
    let centre_px = spec.translate(&(c[0], c[2], -c[1]));
    for (idx, name) in [(0, "x [m]"), (1, "z [m]"), (2, "y [m]")] {
        let (a, b) = labelled_edge(&spec, idx, lo, hi);
        let mid = [0, 1, 2].map(|k| 0.5 * (a[k] + b[k]));
        let m = spec.translate(&(mid[0], mid[1], mid[2]));
        let (dx, dy) = ((m.0 - centre_px.0) as f64, (m.1 - centre_px.1) as f64);
        let n = dx.hypot(dy).max(1.0);
        let off = (((dx / n) * 52.0) as i32, ((dy / n) * 40.0) as i32);
        chart.draw_series(std::iter::once(
            EmptyElement::at((mid[0], mid[1], mid[2])) + Text::new(name, off, desc.clone()),
        ))?;
    }
    for (path, color) in &scene.paths {
        if path.len() >= 2 {
            chart.draw_series(std::iter::once(PathElement::new(
                path.iter().map(to).collect::<Vec<_>>(),
                color.stroke_width(2),
            )))?;
        }
    }
    for (p, color) in &scene.starts {
        chart.draw_series(std::iter::once(
            EmptyElement::at(to(p)) + Circle::new((0, 0), 5, color.stroke_width(2)),
        ))?;
    }
    for e in &scene.edges {
        if e.dashed {
            let pts: Vec<_> = dashes(e.a, e.b, 14);
            chart
                .draw_series(pts.into_iter().map(|(a, b)| {
                    PathElement::new(vec![to(&a), to(&b)], e.color.stroke_width(2))
                }))?;
        } else {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![to(&e.a), to(&e.b)],
                e.color.stroke_width(3),
            )))?;
        }
    }
    // Balls far to near; pixel radius from the projected lengths of the three axes.
    let mut order: Vec<(i32, usize)> = scene
        .balls
        .iter()
        .enumerate()
        .filter(|(_, b)| finite3(&b.c))
        .map(|(k, b)| (spec.depth(&to(&b.c)), k))
        .collect();
    order.sort_by_key(|o| std::cmp::Reverse(o.0));
    for (_, k) in order {
        let b = &scene.balls[k];
        let p0 = spec.translate(&to(&b.c));
        let mut sq = 0.0;
        for axis in 0..3 {
            let mut q = b.c;
            q[axis] += b.r;
            let p1 = spec.translate(&to(&q));
            sq += ((p1.0 - p0.0) as f64).powi(2) + ((p1.1 - p0.1) as f64).powi(2);
        }
        let r_px = (sq / 2.0).sqrt().round() as i32;
        chart.draw_series(std::iter::once(ball(
            to(&b.c),
            r_px,
            b.color,
            b.label.as_deref(),
            b.obstacle,
        )))?;
    }
    Ok(())
}

/// The box edge along chart axis `idx` on which plotters puts that axis' tick labels: on a
/// back panel, the nearest such edge, ties to the lowest on screen (plotters' own rule).
fn labelled_edge<X, Y, Z>(
    spec: &plotters::coord::cartesian::Cartesian3d<X, Y, Z>,
    idx: usize,
    lo: [f64; 3],
    hi: [f64; 3],
) -> ([f64; 3], [f64; 3])
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Z: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    let depth = |p: [f64; 3]| spec.depth(&(p[0], p[1], p[2]));
    let y_px = |p: [f64; 3]| spec.translate(&(p[0], p[1], p[2])).1;
    // The far end of each axis: where plotters draws the panel perpendicular to it.
    let back = [0, 1, 2].map(|i| {
        let (mut a, mut b) = (lo, lo);
        b[i] = hi[i];
        a[i] = lo[i];
        if depth(a) >= depth(b) {
            lo[i]
        } else {
            hi[i]
        }
    });
    type Candidate = ((i32, i32), ([f64; 3], [f64; 3]));
    let mut best: Option<Candidate> = None;
    for i in (0..3).filter(|&i| i != idx) {
        let j = 3 - i - idx;
        for v in [lo[j], hi[j]] {
            let mut s = [0.0; 3];
            s[i] = back[i];
            s[j] = v;
            let mut e = s;
            s[idx] = lo[idx];
            e[idx] = hi[idx];
            let key = (depth(s) + depth(e), y_px(s) + y_px(e));
            if best.as_ref().is_none_or(|(k, _)| key < *k) {
                best = Some((key, (s, e)));
            }
        }
    }
    best.map(|(_, e)| e).unwrap_or((lo, hi))
}

/// Dashes along a segment: `n` pieces with gaps.
fn dashes(a: [f64; 3], b: [f64; 3], n: usize) -> Vec<([f64; 3], [f64; 3])> {
    let lerp = |f: f64| [0, 1, 2].map(|k| a[k] + f * (b[k] - a[k]));
    (0..n)
        .map(|k| {
            let f0 = k as f64 / n as f64;
            (lerp(f0), lerp(f0 + 0.6 / n as f64))
        })
        .collect()
}

/// A shaded ball at `at` with pixel radius `r` and an optional label; `glass` balls
/// (obstacles) are see-through so that agents behind them stay visible.
fn ball<C: Clone>(
    at: C,
    r: i32,
    color: RGBColor,
    label: Option<&str>,
    glass: bool,
) -> BallElement<C> {
    BallElement {
        at,
        r: r.max(2),
        color,
        label: label.map(str::to_string),
        glass,
    }
}

/// A shaded sphere (concentric circles towards a highlight), anchored at a chart coordinate.
struct BallElement<C> {
    at: C,
    r: i32,
    color: RGBColor,
    label: Option<String>,
    glass: bool,
}

impl<'a, C> PointCollection<'a, C> for &'a BallElement<C> {
    type Point = &'a C;
    type IntoIter = std::iter::Once<&'a C>;
    fn point_iter(self) -> Self::IntoIter {
        std::iter::once(&self.at)
    }
}

impl<C, DB: DrawingBackend> Drawable<DB> for BallElement<C> {
    fn draw<I: Iterator<Item = BackendCoord>>(
        &self,
        mut pos: I,
        backend: &mut DB,
        _: (u32, u32),
    ) -> Result<(), DrawingErrorKind<DB::ErrorType>> {
        let Some((x, y)) = pos.next() else {
            return Ok(());
        };
        let r = self.r;
        if self.glass {
            let rf = r as f64;
            backend.draw_circle(
                (x, y),
                r as u32,
                &shade(self.color, 0.1).mix(0.42).filled(),
                true,
            )?;
            let (hr, off) = ((rf * 0.45).round() as u32, (rf * 0.3).round() as i32);
            backend.draw_circle(
                (x - off, y - off),
                hr.max(1),
                &shade(self.color, 0.6).mix(0.35).filled(),
                true,
            )?;
            backend.draw_circle(
                (x, y),
                r as u32,
                &shade(self.color, -0.2).stroke_width(2),
                false,
            )?;
            return Ok(());
        }
        backend.draw_circle((x, y), r as u32, &shade(self.color, -0.25).filled(), true)?;
        let n = 8;
        for k in 1..n {
            let f = k as f64 / n as f64;
            let rk = ((r as f64) * (1.0 - 0.78 * f)).round().max(1.0) as u32;
            let off = ((r as f64) * 0.32 * f).round() as i32;
            backend.draw_circle(
                (x - off, y - off),
                rk,
                &shade(self.color, 0.55 * f).filled(),
                true,
            )?;
        }
        backend.draw_circle(
            (x, y),
            r as u32,
            &shade(self.color, -0.55).stroke_width(1),
            false,
        )?;
        if let Some(l) = &self.label {
            let d = (r as f64 * 0.75) as i32 + 3;
            let style = font(style::LABEL_SIZE + 2).pos(Pos::new(HPos::Left, VPos::Bottom));
            backend.draw_text(l, &style, (x + d, y - d))?;
        }
        Ok(())
    }
}

type Chart2<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// An orthographic projection on the plane of axes `ax[0]`, `ax[1]`; `ax[2]` is the depth axis,
/// `sign` > 0 when the viewer sits on its positive side.
fn draw_projection<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    scene: &Scene,
    ax: [usize; 3],
    sign: f64,
    whole: bool,
    title: &str,
) -> DrawResult<(), DB> {
    let area = style::panel_title(area, title)?;
    let [u, v, w] = ax;
    let (margin, xl, yl) = (12u32, 52u32, 66u32);
    let (aw, ah) = area.dim_in_pixel();
    let pw = aw.saturating_sub(2 * margin + yl).max(10) as f64;
    let ph = ah.saturating_sub(2 * margin + xl).max(10) as f64;
    let (c, h) = if whole {
        let (rc, rh) = scene.roi;
        // The whole workspace, or the zoom cube when that is larger (agents outside W).
        let r = scene.workspace_r * 1.04;
        let needs = (0..3).map(|k| rc[k].abs() + rh).fold(0.0, f64::max);
        ([0.0; 3], r.max(needs))
    } else {
        scene.roi
    };
    let (hu, hv) = if pw >= ph {
        (h * pw / ph, h)
    } else {
        (h, h * ph / pw)
    };
    let xr = (c[u] - hu, c[u] + hu);
    let yr = (c[v] - hv, c[v] + hv);
    let mut chart: Chart2<DB> = ChartBuilder::on(&area)
        .margin(margin)
        .x_label_area_size(xl)
        .y_label_area_size(yl)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
    let fmt = |x: &f64| linear_label(*x);
    // Outside the workspace is grey, inside white (the disk clipped to the view).
    let rw = scene.workspace_r;
    if rw.is_finite() && rw > 0.0 {
        chart.plotting_area().fill(&RGBColor(226, 226, 226))?;
        let disk = clip_polygon(&circle(0.0, 0.0, rw, 720), xr, yr);
        if disk.len() >= 3 {
            chart.draw_series(std::iter::once(Polygon::new(disk, WHITE.filled())))?;
        }
    }
    chart
        .configure_mesh()
        .x_desc(format!("{} [m]", AXES[u]))
        .y_desc(format!("{} [m]", AXES[v]))
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .label_style(font(style::LABEL_SIZE))
        .axis_desc_style(font(style::AXIS_DESC_SIZE))
        .bold_line_style(RGBColor(205, 205, 205).mix(0.8).stroke_width(1))
        .light_line_style(RGBColor(235, 235, 235).mix(0.6).stroke_width(1))
        .x_labels(7)
        .y_labels(7)
        .draw()?;
    if rw.is_finite() && rw > 0.0 {
        // Dashes: every other piece of a fine polygon, only where inside the view.
        let pts = circle(0.0, 0.0, rw, 240);
        let inside = |p: &(f64, f64)| p.0 >= xr.0 && p.0 <= xr.1 && p.1 >= yr.0 && p.1 <= yr.1;
        chart.draw_series(
            pts.chunks(2)
                .filter(|s| s.len() == 2 && inside(&s[0]) && inside(&s[1]))
                .map(|s| PathElement::new(s.to_vec(), style::WORKSPACE.stroke_width(2))),
        )?;
    }
    if whole {
        // Where the zoomed panels look.
        let (rc, rh) = scene.roi;
        let (a0, a1, b0, b1) = (rc[u] - rh, rc[u] + rh, rc[v] - rh, rc[v] + rh);
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(a0, b0), (a1, b0), (a1, b1), (a0, b1), (a0, b0)],
            RGBColor(60, 60, 60).stroke_width(1),
        )))?;
        chart.draw_series(std::iter::once(Text::new(
            "zoomed region",
            (a0, b1),
            font(style::LABEL_SIZE).pos(Pos::new(HPos::Left, VPos::Bottom)),
        )))?;
    }
    let pr = |p: &[f64; 3]| (p[u], p[v]);
    for (path, color) in &scene.paths {
        if path.len() >= 2 {
            chart.draw_series(std::iter::once(PathElement::new(
                path.iter().map(pr).collect::<Vec<_>>(),
                color.stroke_width(2),
            )))?;
        }
    }
    for (p, color) in &scene.starts {
        chart.draw_series(std::iter::once(
            EmptyElement::at(pr(p)) + Circle::new((0, 0), 5, color.stroke_width(2)),
        ))?;
    }
    for e in &scene.edges {
        if e.dashed {
            chart.draw_series(
                dashes(e.a, e.b, 14)
                    .into_iter()
                    .map(|(a, b)| PathElement::new(vec![pr(&a), pr(&b)], e.color.stroke_width(2))),
            )?;
        } else {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![pr(&e.a), pr(&e.b)],
                e.color.stroke_width(3),
            )))?;
        }
    }
    // Far to near along the viewing axis.
    let mut order: Vec<usize> = (0..scene.balls.len())
        .filter(|k| finite3(&scene.balls[*k].c))
        .collect();
    order.sort_by(|a, b| {
        let (da, db) = (sign * scene.balls[*a].c[w], sign * scene.balls[*b].c[w]);
        da.total_cmp(&db)
    });
    let (sx, _) = {
        let s = chart.as_coord_spec();
        let p0 = s.translate(&(xr.0, yr.0));
        let p1 = s.translate(&(xr.1, yr.0));
        (((p1.0 - p0.0) as f64 / (xr.1 - xr.0)).abs(), ())
    };
    for k in order {
        let b = &scene.balls[k];
        let poly = circle(b.c[u], b.c[v], b.r, 48);
        let (fill, edge) = if b.obstacle {
            (b.color.mix(0.45).filled(), b.color.stroke_width(2))
        } else {
            (
                b.color.mix(0.9).filled(),
                shade(b.color, -0.5).stroke_width(1),
            )
        };
        chart.draw_series(std::iter::once(Polygon::new(poly.clone(), fill)))?;
        let mut ring = poly;
        ring.push(ring[0]);
        chart.draw_series(std::iter::once(PathElement::new(ring, edge)))?;
        if let Some(l) = &b.label {
            let d = (b.r * sx * 0.75) as i32 + 3;
            chart.draw_series(std::iter::once(
                EmptyElement::at((b.c[u], b.c[v]))
                    + Text::new(
                        l.clone(),
                        (d, -d),
                        font(style::LABEL_SIZE + 1).pos(Pos::new(HPos::Left, VPos::Bottom)),
                    ),
            ))?;
        }
    }
    Ok(())
}

/// `n` points on a circle.
fn circle(cu: f64, cv: f64, r: f64, n: usize) -> Vec<(f64, f64)> {
    (0..n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            (cu + r * a.cos(), cv + r * a.sin())
        })
        .collect()
}

/// Sutherland-Hodgman: the part of polygon `poly` inside the rectangle `xr` x `yr`.
fn clip_polygon(poly: &[(f64, f64)], xr: (f64, f64), yr: (f64, f64)) -> Vec<(f64, f64)> {
    // Each edge of the rectangle: inside test and intersection with a segment.
    type Inside = dyn Fn(&(f64, f64)) -> bool;
    let edges: [(Box<Inside>, usize, f64); 4] = [
        (Box::new(move |p| p.0 >= xr.0), 0, xr.0),
        (Box::new(move |p| p.0 <= xr.1), 0, xr.1),
        (Box::new(move |p| p.1 >= yr.0), 1, yr.0),
        (Box::new(move |p| p.1 <= yr.1), 1, yr.1),
    ];
    let mut out = poly.to_vec();
    for (inside, axis, v) in &edges {
        let input = std::mem::take(&mut out);
        if input.is_empty() {
            break;
        }
        let cross = |a: (f64, f64), b: (f64, f64)| -> (f64, f64) {
            let (ca, cb) = if *axis == 0 { (a.0, b.0) } else { (a.1, b.1) };
            let f = if cb == ca { 0.0 } else { (v - ca) / (cb - ca) };
            (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
        };
        let mut prev = *input.last().expect("non-empty");
        for &cur in &input {
            match (inside(&cur), inside(&prev)) {
                (true, true) => out.push(cur),
                (true, false) => {
                    out.push(cross(prev, cur));
                    out.push(cur);
                }
                (false, true) => out.push(cross(prev, cur)),
                (false, false) => {}
            }
            prev = cur;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_a_disk_to_a_view() {
        // Whole disk inside: unchanged.
        let disk = circle(0.0, 0.0, 1.0, 64);
        assert_eq!(clip_polygon(&disk, (-2.0, 2.0), (-2.0, 2.0)).len(), 64);
        // View inside the disk: the view rectangle itself.
        let c = clip_polygon(&disk, (-0.1, 0.1), (-0.1, 0.1));
        assert!(c
            .iter()
            .all(|p| p.0.abs() <= 0.1 + 1e-12 && p.1.abs() <= 0.1 + 1e-12));
        assert!(c.len() >= 4);
        // Disjoint: empty.
        assert!(clip_polygon(&disk, (5.0, 6.0), (5.0, 6.0)).is_empty());
        // Half plane: every point at x >= 0.
        let h = clip_polygon(&disk, (0.0, 3.0), (-3.0, 3.0));
        assert!(h.iter().all(|p| p.0 >= -1e-12));
    }
}
