//! A finished run read back from its folder: the resolved scenario, the trajectory columns and
//! the summary.

use crate::PlotError;
use formation_core::{AgentId, Scenario, ScenarioFile};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The per-agent fields of `trajectory.csv`, in file order (`a<id>_<field>`).
pub const AGENT_FIELDS: [&str; 20] = [
    "px", "py", "pz", "phi", "theta", "psi", "vx", "vy", "vz", "wx", "wy", "wz", "gamma", "beta",
    "fx", "fy", "fz", "tx", "ty", "tz",
];

/// One agent's time series (one value per CSV row; NaN where the file has an empty field).
#[derive(Debug, Clone)]
pub struct AgentSeries {
    pub id: AgentId,
    /// Position p_i = [px, py, pz] [m].
    pub p: [Vec<f64>; 3],
    /// Euler angles q_i = [phi, theta, psi] [rad].
    pub q: [Vec<f64>; 3],
    pub gamma: Vec<f64>,
    pub beta: Vec<f64>,
    /// Input u_i = [fx, fy, fz, tx, ty, tz] [N, N m]; NaN on the final row (no input there).
    pub u: [Vec<f64>; 6],
}

/// The spec margins, in the order of the margins figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarginKind {
    AgentCollision,
    ObstacleCollision,
    WorkspaceBoundary,
    Connectivity,
    Singularity,
    /// Not a margin but the formation error: max over edges of ||x_i - x_j - x_ij,des||.
    Formation,
}

impl MarginKind {
    pub const ALL: [MarginKind; 6] = [
        MarginKind::AgentCollision,
        MarginKind::ObstacleCollision,
        MarginKind::WorkspaceBoundary,
        MarginKind::Connectivity,
        MarginKind::Singularity,
        MarginKind::Formation,
    ];
    /// The key in `summary.json` `specs`.
    pub fn key(self) -> &'static str {
        match self {
            MarginKind::AgentCollision => "agent_collision",
            MarginKind::ObstacleCollision => "obstacle_collision",
            MarginKind::WorkspaceBoundary => "workspace_boundary",
            MarginKind::Connectivity => "connectivity",
            MarginKind::Singularity => "singularity",
            MarginKind::Formation => "formation",
        }
    }
    /// The column of `trajectory.csv` (`None` for the formation error, computed from states).
    pub fn column(self) -> Option<&'static str> {
        match self {
            MarginKind::AgentCollision => Some("m_agent_collision"),
            MarginKind::ObstacleCollision => Some("m_obstacle_collision"),
            MarginKind::WorkspaceBoundary => Some("m_workspace_boundary"),
            MarginKind::Connectivity => Some("m_connectivity"),
            MarginKind::Singularity => Some("m_singularity"),
            MarginKind::Formation => None,
        }
    }
    /// Panel title.
    pub fn title(self) -> &'static str {
        match self {
            MarginKind::AgentCollision => "agent collision: min ‖p_i − p_j‖ − (r_i + r_j)",
            MarginKind::ObstacleCollision => "obstacle collision: min ‖p_i − p_o‖ − (r_i + r_o)",
            MarginKind::WorkspaceBoundary => "workspace boundary: min r_w − (‖p_i‖ + r_i)",
            MarginKind::Connectivity => "connectivity: min over edges d_i − ‖p_i − p_j‖",
            MarginKind::Singularity => "singularity: π/2 − max |θ_i|",
            MarginKind::Formation => "formation: max over edges ‖x_i − x_j − x_ij,des‖",
        }
    }
    /// Unit of the values.
    pub fn unit(self) -> &'static str {
        match self {
            MarginKind::Singularity => "rad",
            MarginKind::Formation => "m, rad",
            _ => "m",
        }
    }
    /// Why the margin can be +inf for a whole run.
    pub fn why_infinite(self) -> &'static str {
        match self {
            MarginKind::AgentCollision => "fewer than two agents",
            MarginKind::ObstacleCollision => "no obstacles",
            MarginKind::WorkspaceBoundary => "no workspace boundary",
            MarginKind::Connectivity => "no formation edges",
            MarginKind::Singularity => "nothing to measure",
            MarginKind::Formation => "no formation edges",
        }
    }
}

/// One spec's series over time.
#[derive(Debug, Clone)]
pub struct MarginSeries {
    pub kind: MarginKind,
    /// One value per row; `None` when `trajectory.csv` has no such column.
    pub values: Option<Vec<f64>>,
}

/// What `summary.json` says about one spec (for annotating the margins figure).
#[derive(Debug, Clone, Default)]
pub struct SpecSummary {
    pub held: Option<bool>,
    /// `min_margin`, `max_final_error` or, for singularity, `pi/2 - max_abs_theta`.
    pub value: Option<f64>,
}

/// The parts of `summary.json` the figures use. Every field is optional: the figures do not
/// depend on the summary, they only quote it.
#[derive(Debug, Clone, Default)]
pub struct SummaryInfo {
    pub mode: Option<String>,
    pub clock: Option<String>,
    pub all_specs_held: Option<bool>,
    pub specs: HashMap<String, SpecSummary>,
}

impl SummaryInfo {
    /// Reads the keys of the summary contract; unknown or missing keys are ignored.
    pub fn from_json(text: &str) -> Result<Self, String> {
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| e.to_string())?;
        let s = |k: &str| v.get(k).and_then(|x| x.as_str()).map(str::to_string);
        let mut specs = HashMap::new();
        if let Some(obj) = v.get("specs").and_then(|x| x.as_object()) {
            for (k, spec) in obj {
                let num = |n: &str| spec.get(n).and_then(|x| x.as_f64());
                let value = num("min_margin")
                    .or_else(|| num("max_final_error"))
                    .or_else(|| num("max_abs_theta").map(|a| std::f64::consts::FRAC_PI_2 - a));
                specs.insert(
                    k.clone(),
                    SpecSummary {
                        held: spec.get("held").and_then(|x| x.as_bool()),
                        value,
                    },
                );
            }
        }
        Ok(SummaryInfo {
            mode: s("mode"),
            clock: s("clock"),
            all_specs_held: v.get("all_specs_held").and_then(|x| x.as_bool()),
            specs,
        })
    }
}

/// One row of `safety.csv`: a tick where an agent's safety layer acted or a bound clipped its
/// wrench.
#[derive(Debug, Clone, PartialEq)]
pub struct SafetyRow {
    pub t: f64,
    pub agent: AgentId,
    pub lambda_force: f64,
    pub lambda_torque: f64,
    pub certified: bool,
    pub saturated: bool,
}

/// Reads the text of `safety.csv` (the columns `formation_core::safety_log::SafetyLog::csv`
/// writes); the error names the line.
pub fn parse_safety_csv(text: &str) -> Result<Vec<SafetyRow>, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or("the file is empty (no header line)")?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |n: &str| {
        names
            .iter()
            .position(|x| *x == n)
            .ok_or_else(|| format!("no column `{n}` in the header"))
    };
    let (t, agent, lf, lt, cert, sat) = (
        col("t")?,
        col("agent")?,
        col("lambda_force")?,
        col("lambda_torque")?,
        col("certified")?,
        col("saturated")?,
    );
    let mut rows = Vec::new();
    for (k, line) in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != names.len() {
            return Err(format!(
                "line {}: {} fields, the header has {}",
                k + 1,
                f.len(),
                names.len()
            ));
        }
        let num = |c: usize| {
            f[c].trim().parse::<f64>().map_err(|_| {
                format!(
                    "line {}, column `{}`: {:?} is not a number",
                    k + 1,
                    names[c],
                    f[c]
                )
            })
        };
        let flag = |c: usize| match f[c].trim() {
            "true" => Ok(true),
            "false" => Ok(false),
            v => Err(format!(
                "line {}, column `{}`: {v:?} is not true or false",
                k + 1,
                names[c]
            )),
        };
        rows.push(SafetyRow {
            t: num(t)?,
            agent: f[agent]
                .trim()
                .parse()
                .map_err(|_| format!("line {}: agent {:?} is not an id", k + 1, f[agent]))?,
            lambda_force: num(lf)?,
            lambda_torque: num(lt)?,
            certified: flag(cert)?,
            saturated: flag(sat)?,
        });
    }
    Ok(rows)
}

/// A finished run: everything the figures draw.
#[derive(Debug, Clone)]
pub struct Run {
    pub scenario: Scenario,
    /// Time of each row [s].
    pub t: Vec<f64>,
    /// One entry per scenario agent, in scenario order (ascending id).
    pub agents: Vec<AgentSeries>,
    /// One entry per [`MarginKind::ALL`], same order.
    pub margins: Vec<MarginSeries>,
    pub summary: SummaryInfo,
    /// `safety.csv`, when the run folder has one (runs before the safety layer do not).
    pub safety: Option<Vec<SafetyRow>>,
}

impl Run {
    /// Reads `dir/scenario.yaml`, `dir/trajectory.csv` and `dir/summary.json`.
    pub fn load(dir: &Path) -> Result<Run, PlotError> {
        let read = |name: &str| -> Result<(PathBuf, String), PlotError> {
            let path = dir.join(name);
            std::fs::read_to_string(&path)
                .map(|text| (path.clone(), text))
                .map_err(|error| PlotError::Read { path, error })
        };
        let (spath, stext) = read("scenario.yaml")?;
        let scenario = parse_scenario(&stext, &spath)?;
        let (jpath, jtext) = read("summary.json")?;
        let summary = SummaryInfo::from_json(&jtext).map_err(|message| PlotError::Summary {
            path: jpath,
            message,
        })?;
        // The trajectory can be large: read it line by line.
        let cpath = dir.join("trajectory.csv");
        let file = std::fs::File::open(&cpath).map_err(|error| PlotError::Read {
            path: cpath.clone(),
            error,
        })?;
        let mut io_error = None;
        let lines = std::io::BufRead::lines(std::io::BufReader::new(file)).map_while(|l| match l {
            Ok(l) => Some(l),
            Err(e) => {
                io_error = Some(e);
                None
            }
        });
        let run = Run::from_csv_lines(scenario, lines, summary);
        if let Some(error) = io_error {
            return Err(PlotError::Read { path: cpath, error });
        }
        let mut run = run.map_err(|message| PlotError::Csv {
            path: cpath,
            message,
        })?;
        let safety = dir.join("safety.csv");
        if safety.is_file() {
            let (path, text) = read("safety.csv")?;
            run.safety =
                Some(parse_safety_csv(&text).map_err(|message| PlotError::Csv { path, message })?);
        }
        Ok(run)
    }

    /// Builds a run from a resolved scenario and the text of `trajectory.csv`.
    /// The error is a message naming the line or column (the caller adds the file name).
    pub fn from_csv(scenario: Scenario, csv: &str, summary: SummaryInfo) -> Result<Run, String> {
        Run::from_csv_lines(scenario, csv.lines().map(str::to_string), summary)
    }

    /// [`Run::from_csv`] over the lines of the file; keeps only the columns the figures use.
    pub fn from_csv_lines(
        scenario: Scenario,
        lines: impl Iterator<Item = String>,
        summary: SummaryInfo,
    ) -> Result<Run, String> {
        let mut lines = lines.enumerate().filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or("the file is empty (no header line)")?;
        let names: Vec<String> = header.split(',').map(|n| n.trim().to_string()).collect();
        let index: HashMap<&str, usize> = names
            .iter()
            .enumerate()
            .map(|(k, n)| (n.as_str(), k))
            .collect();
        if index.len() != names.len() {
            return Err("the header names a column twice".into());
        }
        let col = |name: &str| -> Result<usize, String> {
            index.get(name).copied().ok_or_else(|| {
                format!("no column `{name}` in the header (does the file belong to this scenario.yaml?)")
            })
        };
        // Which file columns are kept, and where.
        let mut keep: Vec<Option<usize>> = vec![None; names.len()];
        let mut kept = 0usize;
        let mut slot = |c: usize| -> usize {
            if let Some(s) = keep[c] {
                return s;
            }
            keep[c] = Some(kept);
            kept += 1;
            kept - 1
        };
        let t_slot = slot(col("t")?);
        let used = |f: &str| !matches!(f, "vx" | "vy" | "vz" | "wx" | "wy" | "wz");
        let mut agent_slots: Vec<HashMap<&str, usize>> = Vec::new();
        for a in &scenario.agents {
            let mut m = HashMap::new();
            for f in AGENT_FIELDS {
                let c = col(&format!("a{}_{f}", a.id))?;
                if used(f) {
                    m.insert(f, slot(c));
                }
            }
            agent_slots.push(m);
        }
        let margin_slots: Vec<Option<usize>> = MarginKind::ALL
            .iter()
            .map(|k| {
                k.column()
                    .and_then(|c| index.get(c).copied())
                    .map(&mut slot)
            })
            .collect();
        let mut columns: Vec<Vec<f64>> = vec![Vec::new(); kept];
        for (lineno, line) in lines {
            let mut n = 0;
            for (k, f) in line.split(',').enumerate() {
                n += 1;
                let v = parse_field(f).map_err(|()| {
                    let name = names.get(k).map(String::as_str).unwrap_or("?");
                    format!(
                        "line {}, column `{name}`: cannot read {f:?} as a number",
                        lineno + 1
                    )
                })?;
                if let Some(Some(s)) = keep.get(k) {
                    columns[*s].push(v);
                }
            }
            if n != names.len() {
                return Err(format!(
                    "line {}: {n} fields, the header has {}",
                    lineno + 1,
                    names.len()
                ));
            }
        }
        if columns[t_slot].is_empty() {
            return Err("no data rows after the header".into());
        }
        let mut take = |s: usize| std::mem::take(&mut columns[s]);
        let t = take(t_slot);
        let agents = scenario
            .agents
            .iter()
            .zip(&agent_slots)
            .map(|(a, m)| {
                let mut f = |name: &str| take(m[name]);
                AgentSeries {
                    id: a.id,
                    p: [f("px"), f("py"), f("pz")],
                    q: [f("phi"), f("theta"), f("psi")],
                    gamma: f("gamma"),
                    beta: f("beta"),
                    u: [f("fx"), f("fy"), f("fz"), f("tx"), f("ty"), f("tz")],
                }
            })
            .collect::<Vec<_>>();
        let mut margins: Vec<MarginSeries> = MarginKind::ALL
            .iter()
            .zip(&margin_slots)
            .map(|(kind, s)| MarginSeries {
                kind: *kind,
                values: s.map(&mut take),
            })
            .collect();
        let formation = formation_error(&scenario, &agents, t.len());
        if let Some(m) = margins.iter_mut().find(|m| m.kind == MarginKind::Formation) {
            m.values = Some(formation);
        }
        Ok(Run {
            scenario,
            t,
            agents,
            margins,
            summary,
            safety: None,
        })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether the run has no rows (never true for a loaded run).
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The margin series of `kind`.
    pub fn margin(&self, kind: MarginKind) -> &MarginSeries {
        &self.margins[MarginKind::ALL.iter().position(|k| *k == kind).unwrap_or(0)]
    }

    /// Position of agent `a` (scenario index) at row `k`.
    pub fn position(&self, a: usize, k: usize) -> [f64; 3] {
        let p = &self.agents[a].p;
        [p[0][k], p[1][k], p[2][k]]
    }

    /// A short description for figure subtitles: scenario name, mode and clock.
    pub fn subtitle(&self) -> String {
        let mut s = format!(
            "scenario \"{}\": {} agents, {} obstacles, {} edges",
            self.scenario.name,
            self.scenario.agents.len(),
            self.scenario.obstacles.len(),
            self.scenario.edges.len()
        );
        match (&self.summary.mode, &self.summary.clock) {
            (Some(m), Some(c)) => s.push_str(&format!(" · {m}, {c}")),
            (Some(m), None) => s.push_str(&format!(" · {m}")),
            _ => {}
        }
        if let (Some(t0), Some(t1)) = (self.t.first(), self.t.last()) {
            s.push_str(&format!(" · t ∈ [{}, {}] s", fmt_num(*t0), fmt_num(*t1)));
        }
        s
    }
}

/// Reads `scenario.yaml` text; `path` names it in errors.
pub fn parse_scenario(text: &str, path: &Path) -> Result<Scenario, PlotError> {
    let origin = path.display().to_string();
    ScenarioFile::from_yaml(text, &origin)
        .and_then(|f| f.resolve(&origin))
        .map_err(|e| PlotError::Scenario {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// A CSV field: a number, `inf`/`-inf`/`NaN` in any case, or empty (NaN).
fn parse_field(f: &str) -> Result<f64, ()> {
    let f = f.trim();
    if f.is_empty() {
        return Ok(f64::NAN);
    }
    f.parse::<f64>().map_err(|_| ())
}

/// Max over the scenario's edges of ||x_i - x_j - x_ij,des|| (positions and angles together,
/// as in the summary contract), per row. NaN where a state is missing; NaN without edges.
pub fn formation_error(scenario: &Scenario, agents: &[AgentSeries], rows: usize) -> Vec<f64> {
    let pairs: Vec<(usize, usize, [f64; 6])> = scenario
        .edges
        .iter()
        .filter_map(|e| {
            let i = agents.iter().position(|a| a.id == e.i)?;
            let j = agents.iter().position(|a| a.id == e.j)?;
            let mut d = [0.0; 6];
            for (k, v) in d.iter_mut().enumerate() {
                *v = e.x_des[k];
            }
            Some((i, j, d))
        })
        .collect();
    (0..rows)
        .map(|k| {
            let mut worst = f64::NAN;
            for (i, j, des) in &pairs {
                let (a, b) = (&agents[*i], &agents[*j]);
                let mut sq = 0.0;
                for c in 0..3 {
                    sq += (a.p[c][k] - b.p[c][k] - des[c]).powi(2);
                    sq += (a.q[c][k] - b.q[c][k] - des[c + 3]).powi(2);
                }
                let e = sq.sqrt();
                if e.is_finite() && (worst.is_nan() || e > worst) {
                    worst = e;
                }
            }
            worst
        })
        .collect()
}

/// Formats a number compactly (up to 4 significant digits, no trailing zeros).
pub fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return if v.is_nan() {
            "NaN".into()
        } else if v > 0.0 {
            "∞".into()
        } else {
            "−∞".into()
        };
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.2e}");
    }
    let s = format!("{v:.4}");
    let digits = 4i32 - (a.log10().floor() as i32 + 1);
    let s = if digits >= 0 {
        format!("{v:.*}", digits as usize)
    } else {
        s
    };
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}
