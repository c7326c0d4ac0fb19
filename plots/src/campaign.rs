//! The campaign figure (`formation campaign`): per configuration and kappa, the fraction of
//! runs that stayed safe, converged and stalled (grouped bars), and the fraction where the
//! safety layer acted; `DIR/campaign.png` and `.svg`.

use crate::style::{self, font};
use crate::PlotError;
use formation_core::campaign::Aggregate;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

const WIDTH: u32 = 1400;
const HEIGHT: u32 = 640;

/// The bars of one group, in drawing order: (label, colour, value of an aggregate).
fn bars() -> [(&'static str, RGBColor, fn(&Aggregate) -> f64); 4] {
    [
        ("safe", RGBColor(34, 150, 34), |g| g.safe),
        ("converged", RGBColor(31, 92, 214), |g| g.converged),
        ("stalled", RGBColor(245, 130, 20), |g| g.stalled),
        ("layer acted", RGBColor(110, 110, 110), |g| {
            g.layer_acted_runs
        }),
    ]
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    aggs: &[Aggregate],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let runs = aggs.iter().map(|g| g.runs).max().unwrap_or(0);
    let groups = aggs.len().max(1);
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("campaign: {runs} generated scenarios per configuration"),
            font(style::TITLE_SIZE),
        )
        .margin(20)
        .x_label_area_size(70)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..groups as f64, 0.0..1.05)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc("fraction of runs")
        .y_label_style(font(style::LABEL_SIZE))
        .axis_desc_style(font(style::AXIS_DESC_SIZE))
        .draw()?;
    let kinds = bars();
    let width = 0.8 / kinds.len() as f64;
    for (k, g) in aggs.iter().enumerate() {
        for (b, (_, color, value)) in kinds.iter().enumerate() {
            let v = value(g);
            if b == 3 && !g.config.starts_with("safe") {
                continue;
            }
            let x0 = k as f64 + 0.1 + b as f64 * width;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, 0.0), (x0 + width * 0.9, v)],
                color.filled(),
            )))?;
        }
        let label = format!("{} k={}", g.config, g.kappa);
        chart.draw_series(std::iter::once(Text::new(
            label,
            (k as f64 + 0.1, -0.04),
            font(style::LABEL_SIZE),
        )))?;
    }
    for (b, (name, color, _)) in kinds.iter().enumerate() {
        let c = *color;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.0, 2.0), (0.0, 2.0)],
                c.filled(),
            )))?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 14, y + 6)], c.filled()));
        let _ = b;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(font(style::LEGEND_SIZE))
        .background_style(WHITE.mix(0.85))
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
