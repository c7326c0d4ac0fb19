//! `formation plot DIR`: the figures of a finished run (also written at the end of `simulate`
//! and `launch`). See the `formation_plots` crate for what each figure shows.

use anyhow::Result;
use clap::Args;
use std::path::{Path, PathBuf};

/// Arguments of `formation plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// Run folder written by `formation simulate` or `formation launch` (holds scenario.yaml,
    /// trajectory.csv and summary.json); the figures go to DIR/figures/.
    pub dir: PathBuf,
}

/// Renders every figure of `args.dir` and prints the written paths. Exit status 0, or an error
/// (exit 2) naming the missing or bad file.
pub fn run(args: PlotArgs) -> Result<i32> {
    let written = formation_plots::render_run(&args.dir)?;
    for p in &written {
        println!("{}", p.display());
    }
    Ok(0)
}

/// Renders the figures at the end of a run. A failure to draw does not change the outcome of
/// the run: it is reported on stderr (the run's files are already written) and `false` returned.
pub fn after_run(out: &Path, quiet: bool) -> bool {
    match formation_plots::render_run(out) {
        Ok(written) => {
            if !quiet {
                println!(
                    "wrote {} figures (PNG and SVG) to {}",
                    written.len() / 2,
                    out.join(formation_plots::FIGURES_DIR).display()
                );
            }
            true
        }
        Err(e) => {
            eprintln!(
                "warning: no figures: {e} (retry with `formation plot {}`)",
                out.display()
            );
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_run_folder_is_an_error_naming_the_file() {
        let e = run(PlotArgs {
            dir: PathBuf::from("/nonexistent/run"),
        })
        .unwrap_err();
        let m = format!("{e:#}");
        assert!(m.contains("/nonexistent/run/scenario.yaml"), "{m}");
        assert!(!after_run(Path::new("/nonexistent/run"), true));
    }
}
