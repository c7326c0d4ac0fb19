//! `formation launch`: the distributed runtime launcher (being written).
use clap::Args;

/// Arguments of `formation launch`.
#[derive(Debug, Args)]
pub struct LaunchArgs {
    /// Scenario file (YAML).
    pub scenario: std::path::PathBuf,
}

/// Runs the distributed system; returns the process exit code.
pub fn run(_args: LaunchArgs) -> anyhow::Result<i32> {
    anyhow::bail!("`formation launch` is not built yet")
}
