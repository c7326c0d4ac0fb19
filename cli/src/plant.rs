//! `formation launch --plant`: which process integrates the bodies, and how the launcher
//! finds and checks the MuJoCo plant (`plants/mujoco_plant.py`, an rclpy node run by a Python
//! that has `mujoco` and the ROS 2 Jazzy wheels; docs/plants.md).

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::Command;

/// `--plant`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PlantKind {
    /// `world_node`: this project's integrator and spec monitor (lockstep or realtime).
    World,
    /// `plants/mujoco_plant.py`: MuJoCo integrates the bodies (realtime, agents on odometry,
    /// judged by `monitor_node`).
    Mujoco,
}

/// The modules the MuJoCo plant imports (what `tests/setup_venv.sh` installs).
const PLANT_MODULES: &str =
    "import mujoco, rclpy, yaml, nav_msgs.msg, geometry_msgs.msg, rosgraph_msgs.msg";

/// How to run the MuJoCo plant.
#[derive(Debug, Clone)]
pub struct MujocoPlant {
    pub python: PathBuf,
    pub script: PathBuf,
}

impl MujocoPlant {
    /// The plant script of the repository that built `bin_dir` (`target/release` ->
    /// `plants/mujoco_plant.py`), run by `python` if given, else `FORMATION_PYTHON`, else the
    /// repository's `.venv/bin/python`.
    pub fn find(python: Option<&Path>, bin_dir: &Path) -> Result<MujocoPlant> {
        let repo = bin_dir
            .ancestors()
            .find(|d| d.join("plants/mujoco_plant.py").is_file())
            .with_context(|| {
                format!(
                    "plants/mujoco_plant.py not found above {} (run the formation binary of a \
                     checkout of this repository)",
                    bin_dir.display()
                )
            })?;
        let python = match python {
            Some(p) => p.to_path_buf(),
            None => match std::env::var_os("FORMATION_PYTHON") {
                Some(p) if !p.is_empty() => PathBuf::from(p),
                _ => repo.join(".venv/bin/python"),
            },
        };
        Ok(MujocoPlant {
            python,
            script: repo.join("plants/mujoco_plant.py"),
        })
    }

    /// Fails, saying what to do, unless the interpreter imports every module the plant needs.
    pub fn check(&self) -> Result<()> {
        let hint = "the MuJoCo plant needs Python 3.11 with mujoco and the ROS 2 Jazzy wheels: \
                    run tests/setup_venv.sh (it builds .venv), or pass --python / set \
                    FORMATION_PYTHON to an interpreter that has them";
        if !self.python.exists() {
            bail!("{} not found: {hint}", self.python.display());
        }
        let out = Command::new(&self.python)
            .args(["-c", PLANT_MODULES])
            .output()
            .with_context(|| format!("cannot run {}: {hint}", self.python.display()))?;
        if !out.status.success() {
            let err = String::from_utf8_lossy(&out.stderr);
            let last = err.lines().last().unwrap_or("").trim();
            bail!("{}: {last}: {hint}", self.python.display());
        }
        Ok(())
    }

    /// The plant's command line (after the interpreter): it starts once every odometry topic
    /// has `odom_readers` readers and every pose topic `pose_readers`.
    pub fn args(
        &self,
        resolved: &Path,
        domain: u16,
        odom_readers: usize,
        pose_readers: usize,
        startup_timeout: f64,
    ) -> Vec<String> {
        vec![
            self.script.display().to_string(),
            "--scenario".into(),
            resolved.display().to_string(),
            "--domain".into(),
            domain.to_string(),
            "--odom-readers".into(),
            odom_readers.to_string(),
            "--pose-readers".into(),
            pose_readers.to_string(),
            "--startup-timeout".into(),
            startup_timeout.to_string(),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_script_is_found_from_the_build_folder() {
        let bin = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/release");
        let p = MujocoPlant::find(Some(Path::new("/usr/bin/python3")), &bin).unwrap();
        assert!(p.script.is_file(), "{}", p.script.display());
        assert_eq!(p.python, Path::new("/usr/bin/python3"));
    }

    #[test]
    fn a_missing_interpreter_is_an_error_that_says_what_to_do() {
        let p = MujocoPlant {
            python: PathBuf::from("/nonexistent/python"),
            script: PathBuf::from("plants/mujoco_plant.py"),
        };
        let e = format!("{:#}", p.check().unwrap_err());
        assert!(e.contains("/nonexistent/python not found"), "{e}");
        assert!(e.contains("tests/setup_venv.sh"), "{e}");
    }

    #[test]
    fn outside_a_checkout_the_plant_is_not_found() {
        let e = format!("{:#}", MujocoPlant::find(None, Path::new("/")).unwrap_err());
        assert!(e.contains("plants/mujoco_plant.py not found"), "{e}");
    }
}
