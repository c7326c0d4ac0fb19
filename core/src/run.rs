//! How a run is made: in-process or distributed, and how its clock advances. `summary.json`
//! writes these as `mode` and `clock`.

use serde::Serialize;
use std::fmt;
use std::str::FromStr;

/// Where the agents' controllers run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// One process, no middleware (`formation simulate`).
    InProcess,
    /// One process per agent and one for the world, over ROS 2 / DDS (`formation launch`).
    Distributed,
}

impl Mode {
    /// The name in `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::InProcess => "in_process",
            Mode::Distributed => "distributed",
        }
    }
}

/// How the world advances time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// Each tick waits for every u_i of that tick (reproducible, as fast as possible).
    Lockstep,
    /// The world steps on the wall clock holding the last u_i; agents run their own timers.
    Realtime,
}

impl ClockMode {
    /// The name on the command line and in `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime => "realtime",
        }
    }
}

impl FromStr for ClockMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "lockstep" => Ok(ClockMode::Lockstep),
            "realtime" => Ok(ClockMode::Realtime),
            _ => Err(format!("unknown clock mode {s:?} (lockstep | realtime)")),
        }
    }
}

impl fmt::Display for ClockMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// How a run was made, for its summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunMeta {
    pub mode: Mode,
    pub clock: ClockMode,
    pub wall_s: f64,
    /// OS processes that took part.
    pub processes: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_serialize_as_the_summary_writes_them() {
        for c in [ClockMode::Lockstep, ClockMode::Realtime] {
            assert_eq!(c.as_str().parse::<ClockMode>(), Ok(c));
            assert_eq!(serde_json::to_string(&c).unwrap(), format!("\"{c}\""));
        }
        assert!("fast"
            .parse::<ClockMode>()
            .unwrap_err()
            .contains("lockstep | realtime"));
        assert_eq!(
            serde_json::to_string(&Mode::InProcess).unwrap(),
            "\"in_process\""
        );
        assert_eq!(
            serde_json::to_string(&Mode::Distributed).unwrap(),
            "\"distributed\""
        );
    }
}
