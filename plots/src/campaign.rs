//! The campaign figure (`formation campaign`): one stacked bar per configuration and kappa,
//! the share of runs that converged, stalled, had not settled, violated a safety spec, or (the
//! continuous-time reference only) could not be resolved; above each bar, how often the safety
//! layer acted. `DIR/campaign.png` and `.svg`.

use crate::style::{self, font};
use crate::PlotError;
use formation_core::campaign::Aggregate;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

const WIDTH: u32 = 1400;
const HEIGHT: u32 = 700;

/// One stacked part: legend, colour, share of the runs.
type Part = (&'static str, RGBColor, fn(&Aggregate) -> f64);

/// The stacked parts, bottom to top.
fn parts() -> [Part; 5] {
    [
        ("converged", RGBColor(31, 92, 214), |g| g.converged),
        ("stalled", RGBColor(245, 130, 20), |g| g.stalled),
        ("not settled by t_final", RGBColor(150, 190, 240), |g| {
            g.not_settled
        }),
        ("violated a safety spec", RGBColor(200, 30, 30), |g| {
            (1.0 - g.safe - failed(g)).max(0.0)
        }),
        ("reference not resolved", RGBColor(170, 170, 170), failed),
    ]
}

fn failed(g: &Aggregate) -> f64 {
    g.failed as f64 / g.runs.max(1) as f64
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    aggs: &[Aggregate],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let runs = aggs.iter().map(|g| g.runs).max().unwrap_or(0);
    let groups = aggs.len().max(1) as f64;
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("campaign: {runs} generated scenarios, each in every configuration"),
            font(style::TITLE_SIZE),
        )
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..groups, 0.0..1.42)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_labels(6)
        .light_line_style(WHITE)
        .y_desc("share of runs")
        .y_label_style(font(style::LABEL_SIZE))
        .axis_desc_style(font(style::AXIS_DESC_SIZE))
        .draw()?;
    let below = Pos::new(HPos::Center, VPos::Top);
    let above = Pos::new(HPos::Center, VPos::Bottom);
    for (k, g) in aggs.iter().enumerate() {
        let (x0, x1) = (k as f64 + 0.2, k as f64 + 0.8);
        let mut base = 0.0;
        for (_, color, share) in parts() {
            let v = share(g);
            if v > 0.0 {
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x0, base), (x1, base + v)],
                    color.filled(),
                )))?;
            }
            base += v;
        }
        let centre = k as f64 + 0.5;
        chart.draw_series(std::iter::once(Text::new(
            format!("{} (kappa {})", g.config, g.kappa),
            (centre, -0.02),
            font(style::LABEL_SIZE).pos(below),
        )))?;
        if g.config.starts_with("safe") {
            chart.draw_series(std::iter::once(Text::new(
                format!("layer acted in {:.0}%", 100.0 * g.layer_acted_runs),
                (centre, base.max(1.0) + 0.01),
                font(style::LABEL_SIZE).pos(above),
            )))?;
        }
    }
    for (name, color, _) in parts() {
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.0, 2.0), (0.0, 2.0)],
                color.filled(),
            )))?
            .label(name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], color.filled()));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(font(style::LEGEND_SIZE))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

/// Draws the campaign figure into `dir/campaign.png` and `dir/campaign.svg`.
pub fn draw(dir: &Path, aggs: &[Aggregate]) -> Result<Vec<PathBuf>, PlotError> {
    style::init_fonts();
    let png = dir.join("campaign.png");
    let svg = dir.join("campaign.svg");
    let fail = |path: &Path, e: String| PlotError::Draw {
        path: path.to_path_buf(),
        message: e,
    };
    {
        let root = BitMapBackend::new(&png, (WIDTH, HEIGHT)).into_drawing_area();
        draw_on(&root, aggs).map_err(|e| fail(&png, e.to_string()))?;
        root.present().map_err(|e| fail(&png, e.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg, (WIDTH, HEIGHT)).into_drawing_area();
        draw_on(&root, aggs).map_err(|e| fail(&svg, e.to_string()))?;
        root.present().map_err(|e| fail(&svg, e.to_string()))?;
    }
    Ok(vec![png, svg])
}
