//! Colours, fonts, and the legend strip shared by every figure.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::sync::Once;

/// The font family every text uses; registered from the embedded DejaVu Sans.
pub const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Registers the embedded font with plotters (idempotent, thread-safe).
pub fn init_fonts() {
    REGISTER.call_once(|| {
        // The font is compiled in: a failure here is a build defect, and plotters then reports
        // a missing font on the first text drawn, which `render` turns into an error.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// Font sizes in pixels.
pub const TITLE_SIZE: u32 = 28;
pub const SUBTITLE_SIZE: u32 = 17;
pub const PANEL_TITLE_SIZE: u32 = 19;
pub const AXIS_DESC_SIZE: u32 = 18;
pub const LABEL_SIZE: u32 = 15;
pub const LEGEND_SIZE: u32 = 17;

pub fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).color(&BLACK)
}

/// The first four follow the paper's Fig. 2 caption: agent 1 blue, 2 green, 3 cyan, 4 purple.
/// Red is kept for obstacles and violations.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 92, 214),   // blue
    RGBColor(34, 150, 34),   // green
    RGBColor(0, 170, 190),   // cyan
    RGBColor(140, 70, 180),  // purple
    RGBColor(245, 130, 20),  // orange
    RGBColor(140, 86, 75),   // brown
    RGBColor(225, 100, 190), // pink
    RGBColor(150, 150, 20),  // olive
    RGBColor(20, 40, 110),   // navy
    RGBColor(110, 110, 110), // grey
];

/// Colour of the agent at scenario index `index` (agents sorted by id), the same in every figure.
pub fn agent_color(index: usize) -> RGBColor {
    if index < PALETTE.len() {
        return PALETTE[index];
    }
    // Beyond the palette: golden-angle hues, skipping the reds (kept for obstacles).
    let h = (0.08 + 0.84 * ((index as f64 * 0.618_034) % 1.0)) * 360.0;
    let l = if index.is_multiple_of(2) { 0.40 } else { 0.55 };
    hsl(h, 0.70, l)
}

fn hsl(h: f64, s: f64, l: f64) -> RGBColor {
    let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
    let hp = h / 60.0;
    let x = c * (1.0 - (hp % 2.0 - 1.0).abs());
    let (r, g, b) = match hp as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = l - c / 2.0;
    let to = |v: f64| ((v + m).clamp(0.0, 1.0) * 255.0).round() as u8;
    RGBColor(to(r), to(g), to(b))
}

/// Obstacles (red, as in the paper).
pub const OBSTACLE: RGBColor = RGBColor(210, 35, 35);
/// Spec thresholds and violations.
pub const VIOLATION: RGBColor = RGBColor(200, 0, 0);
/// Workspace boundary.
pub const WORKSPACE: RGBColor = RGBColor(90, 90, 90);
/// Margin curves (not per agent).
pub const MARGIN: RGBColor = RGBColor(20, 20, 20);

/// Blends `c` towards white (`k` > 0) or black (`k` < 0), `|k|` in [0, 1].
pub fn shade(c: RGBColor, k: f64) -> RGBColor {
    let f = |v: u8| -> u8 {
        let v = v as f64;
        let out = if k >= 0.0 {
            v + (255.0 - v) * k
        } else {
            v * (1.0 + k)
        };
        out.round().clamp(0.0, 255.0) as u8
    };
    RGBColor(f(c.0), f(c.1), f(c.2))
}

/// What a legend entry shows in front of its label.
#[derive(Debug, Clone)]
pub enum Swatch {
    Line(RGBColor),
    Dashed(RGBColor),
    Disc(RGBColor),
    Ring(RGBColor),
}

/// One legend entry.
#[derive(Debug, Clone)]
pub struct LegendItem {
    pub swatch: Swatch,
    pub label: String,
}

impl LegendItem {
    pub fn new(swatch: Swatch, label: impl Into<String>) -> Self {
        LegendItem {
            swatch,
            label: label.into(),
        }
    }
}

/// One legend entry per agent: "agent <id>" plus an optional note, in the agent's colour.
pub fn agent_legend(
    ids: &[u32],
    note: impl Fn(usize) -> Option<String>,
    disc: bool,
) -> Vec<LegendItem> {
    ids.iter()
        .enumerate()
        .map(|(k, id)| {
            let label = match note(k) {
                Some(n) => format!("agent {id} ({n})"),
                None => format!("agent {id}"),
            };
            let c = agent_color(k);
            LegendItem::new(
                if disc {
                    Swatch::Disc(c)
                } else {
                    Swatch::Line(c)
                },
                label,
            )
        })
        .collect()
}

const SWATCH_W: i32 = 34;
const GAP: i32 = 26;
const ROW_H: i32 = 28;

/// Lays the items out in centred rows that fit `width`; returns the rows (item indices, widths).
fn legend_rows<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[LegendItem],
    width: i32,
) -> Vec<(Vec<usize>, i32)> {
    let style = font(LEGEND_SIZE);
    let mut rows: Vec<(Vec<usize>, i32)> = vec![(Vec::new(), 0)];
    for (k, it) in items.iter().enumerate() {
        let tw = area
            .estimate_text_size(&it.label, &style)
            .map(|(w, _)| w as i32)
            .unwrap_or(8 * it.label.len() as i32);
        let w = SWATCH_W + 8 + tw;
        let last = rows.last_mut().expect("one row");
        let add = if last.0.is_empty() { w } else { w + GAP };
        if last.1 + add > width - 20 && !last.0.is_empty() {
            rows.push((vec![k], w));
        } else {
            last.0.push(k);
            last.1 += add;
        }
    }
    rows
}

/// Height the legend of `items` needs on `area`.
pub fn legend_height<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[LegendItem],
) -> u32 {
    if items.is_empty() {
        return 0;
    }
    let w = area.dim_in_pixel().0 as i32;
    (legend_rows(area, items, w).len() as i32 * ROW_H + 8) as u32
}

/// Draws the legend rows, centred, filling `area` from its top.
pub fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[LegendItem],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, _) = area.dim_in_pixel();
    let w = w as i32;
    let style = font(LEGEND_SIZE).pos(Pos::new(HPos::Left, VPos::Center));
    for (r, (idx, row_w)) in legend_rows(area, items, w).iter().enumerate() {
        let mut x = (w - row_w) / 2;
        let y = 4 + r as i32 * ROW_H + ROW_H / 2;
        for &k in idx {
            let it = &items[k];
            match it.swatch {
                Swatch::Line(c) => {
                    area.draw(&PathElement::new(
                        vec![(x, y), (x + SWATCH_W, y)],
                        c.stroke_width(3),
                    ))?;
                }
                Swatch::Dashed(c) => {
                    for s in 0..3 {
                        let x0 = x + s * 13;
                        area.draw(&PathElement::new(
                            vec![(x0, y), (x0 + 8, y)],
                            c.stroke_width(3),
                        ))?;
                    }
                }
                Swatch::Disc(c) => {
                    area.draw(&Circle::new((x + SWATCH_W / 2, y), 9, c.filled()))?;
                    area.draw(&Circle::new(
                        (x + SWATCH_W / 2, y),
                        9,
                        shade(c, -0.4).stroke_width(1),
                    ))?;
                }
                Swatch::Ring(c) => {
                    area.draw(&Circle::new((x + SWATCH_W / 2, y), 6, c.stroke_width(2)))?;
                }
            }
            area.draw(&Text::new(
                it.label.clone(),
                (x + SWATCH_W + 8, y),
                style.clone(),
            ))?;
            let tw = area
                .estimate_text_size(&it.label, &font(LEGEND_SIZE))
                .map(|(w, _)| w as i32)
                .unwrap_or(8 * it.label.len() as i32);
            x += SWATCH_W + 8 + tw + GAP;
        }
    }
    Ok(())
}

/// Draws the figure title and subtitle centred at the top of `root` and returns the area below.
pub fn title_block<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    subtitle: &str,
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, _) = root.dim_in_pixel();
    let (top, rest) = root.split_vertically(74);
    let center = Pos::new(HPos::Center, VPos::Center);
    top.draw(&Text::new(
        title.to_string(),
        (w as i32 / 2, 24),
        font(TITLE_SIZE).pos(center),
    ))?;
    top.draw(&Text::new(
        subtitle.to_string(),
        (w as i32 / 2, 56),
        font(SUBTITLE_SIZE).color(&RGBColor(70, 70, 70)).pos(center),
    ))?;
    Ok(rest)
}

/// Title, subtitle and legend; returns the area left for the charts.
pub fn header<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    subtitle: &str,
    legend: &[LegendItem],
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let rest = title_block(root, title, subtitle)?;
    let h = legend_height(&rest, legend);
    if h == 0 {
        return Ok(rest);
    }
    let (leg, body) = rest.split_vertically(h);
    draw_legend(&leg, legend)?;
    Ok(body)
}

/// A panel title strip; returns the area below it.
pub fn panel_title<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, _) = area.dim_in_pixel();
    let (top, rest) = area.split_vertically(34);
    top.draw(&Text::new(
        title.to_string(),
        (w as i32 / 2, 20),
        font(PANEL_TITLE_SIZE).pos(Pos::new(HPos::Center, VPos::Center)),
    ))?;
    Ok(rest)
}
