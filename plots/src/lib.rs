//! `formation_plots`: the figures of a finished run.
//!
//! [`render_run`] reads the three files that `formation simulate` and `formation launch` leave in
//! their output folder (`scenario.yaml`, `trajectory.csv`, `summary.json`) and writes into
//! `DIR/figures/`, as PNG and SVG:
//!
//! | file stem | what | paper |
//! | --- | --- | --- |
//! | `fig2_initial_workspace` | agents, obstacles and workspace at t = 0 (3D view + projections) | Fig. 2 |
//! | `fig3_inputs` | u_i(t): force and torque components, one panel each | Fig. 3 |
//! | `fig4_gamma` | goal functions gamma_i(t), log scale | Fig. 4 |
//! | `fig5_beta` | obstacle functions beta_i(t) | Fig. 5 |
//! | `fig6_trajectories` | paths, obstacles and the final formation (3D view + projections) | Fig. 6 |
//! | `margins` | the six spec margins over time | — |
//!
//! Agent i has the same colour in every figure ([`style::agent_color`]); the first four follow
//! the paper's captions (blue, green, cyan, purple) and obstacles are red as in the paper.
//!
//! Text is drawn with DejaVu Sans compiled into the library (`fonts/`), so rendering needs no
//! system fonts or fontconfig.

pub mod campaign;
pub mod data;
mod figures;
mod scene;
pub mod series;
pub mod style;

use std::path::{Path, PathBuf};

pub use data::Run;
pub use figures::{Figure, Panel};

/// What can go wrong reading a run folder or writing its figures. Every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// A file of the run folder is missing or unreadable.
    #[error("cannot read {}: {error} (a run folder holds scenario.yaml, trajectory.csv and summary.json, as written by `formation simulate` or `formation launch`)", path.display())]
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    /// `scenario.yaml` does not parse or resolve.
    #[error("bad scenario file {}: {message}", path.display())]
    Scenario { path: PathBuf, message: String },
    /// `trajectory.csv` is malformed (or does not match the scenario).
    #[error("bad trajectory file {}: {message}", path.display())]
    Csv { path: PathBuf, message: String },
    /// `summary.json` is not JSON.
    #[error("bad summary file {}: {message}", path.display())]
    Summary { path: PathBuf, message: String },
    /// The figures folder cannot be created.
    #[error("cannot create {}: {error}", path.display())]
    CreateDir {
        path: PathBuf,
        error: std::io::Error,
    },
    /// Drawing or encoding a figure failed.
    #[error("cannot draw {}: {message}", path.display())]
    Draw { path: PathBuf, message: String },
}

/// The folder inside a run folder that receives the figures.
pub const FIGURES_DIR: &str = "figures";

/// Reads the run folder `dir` and writes every figure as `dir/figures/<stem>.png` and `.svg`.
/// Returns the written paths (PNG then SVG for each figure, in [`Figure::ALL`] order).
pub fn render_run(dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let run = Run::load(dir)?;
    render(&run, &dir.join(FIGURES_DIR))
}

/// Writes every figure of `run` into `out` (created if missing).
pub fn render(run: &Run, out: &Path) -> Result<Vec<PathBuf>, PlotError> {
    std::fs::create_dir_all(out).map_err(|error| PlotError::CreateDir {
        path: out.to_path_buf(),
        error,
    })?;
    let mut written = Vec::new();
    for fig in Figure::ALL {
        let png = out.join(format!("{}.png", fig.stem()));
        figures::write_png(fig, run, &png)?;
        written.push(png);
        let svg = out.join(format!("{}.svg", fig.stem()));
        figures::write_svg(fig, run, &svg)?;
        written.push(svg);
    }
    Ok(written)
}

/// Renders one figure as an SVG document in memory; also returns where each chart panel sits
/// (pixel rectangle and data ranges), so that a test can map the drawn polylines back to data.
pub fn render_svg_string(fig: Figure, run: &Run) -> Result<(String, Vec<Panel>), PlotError> {
    figures::svg_string(fig, run)
}

#[cfg(test)]
mod tests;
