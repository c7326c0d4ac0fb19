//! `formation generate --seed S`: a random scenario that passes `formation check`, written as
//! YAML (the campaign's scenarios, one seed at a time).

use anyhow::{bail, Context, Result};
use clap::Args;
use formation_core::generate::{self, GraphShape, Placement, Spec};
use std::path::PathBuf;

/// What a generated scenario may hold (shared by `generate` and `campaign`).
#[derive(Debug, Clone, Args)]
pub struct SpecArgs {
    /// Number of agents: N or LO-HI (each seed draws one).
    #[arg(long, default_value = "3-16", value_parser = parse_range)]
    pub agents: (usize, usize),
    /// Number of obstacles: N or LO-HI.
    #[arg(long, default_value = "0-4", value_parser = parse_range)]
    pub obstacles: (usize, usize),
    /// Formation graph shapes to draw from (comma-separated): tree, cycle, rigid.
    #[arg(long, default_value = "tree,cycle,rigid", value_delimiter = ',', value_parser = GraphShape::parse)]
    pub graph: Vec<GraphShape>,
    /// Target placements to draw from: random, grid, ring, swap (the initial mirrored: every
    /// edge swaps sides).
    #[arg(long, default_value = "random,grid,ring,swap", value_delimiter = ',', value_parser = Placement::parse)]
    pub placement: Vec<Placement>,
    /// Probability that a scenario's bodies differ from each other (radius, sensing radius,
    /// mass, inertia, gain).
    #[arg(long, default_value_t = 0.5)]
    pub heterogeneous: f64,
    /// Simulated time [s].
    #[arg(long, default_value_t = 30.0)]
    pub t_final: f64,
    /// Control period [s] (the physics step is a tenth of it).
    #[arg(long, default_value_t = 0.01)]
    pub control_period: f64,
}

impl SpecArgs {
    /// The generator's settings, with `kappa`.
    pub fn spec(&self, kappa: f64) -> Spec {
        Spec {
            agents: self.agents,
            obstacles: self.obstacles,
            graphs: self.graph.clone(),
            placements: self.placement.clone(),
            heterogeneous: self.heterogeneous,
            kappa,
            t_final: self.t_final,
            control_period: self.control_period,
        }
    }
}

/// `N` or `LO-HI`.
pub fn parse_range(text: &str) -> Result<(usize, usize), String> {
    let bad = |e: std::num::ParseIntError| format!("{text:?}: {e}; write N or LO-HI, e.g. 3-16");
    let (lo, hi) = match text.split_once('-') {
        Some((lo, hi)) => (
            lo.trim().parse().map_err(bad)?,
            hi.trim().parse().map_err(bad)?,
        ),
        None => {
            let n = text.trim().parse().map_err(bad)?;
            (n, n)
        }
    };
    if lo > hi {
        return Err(format!("{text:?}: the low end is above the high end"));
    }
    Ok((lo, hi))
}

/// Arguments of `formation generate`.
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// Seed: the same seed and settings give the same scenario, byte for byte.
    #[arg(long)]
    pub seed: u64,
    #[command(flatten)]
    pub spec: SpecArgs,
    /// Exponent kappa of the navigation function.
    #[arg(long, default_value_t = formation_core::scenario::DEFAULT_KAPPA)]
    pub kappa: f64,
    /// Actuator bounds of this many g on every agent (`max_force = G m g`; `max_torque` the
    /// same angular acceleration at the body's radius on its largest moment).
    #[arg(long, value_name = "G")]
    pub bounds: Option<f64>,
    /// The control law to write into the file: safe or paper.
    #[arg(long, default_value = "safe", value_parser = parse_law)]
    pub law: formation_core::scenario::Law,
    /// Output file (`-`: standard output).
    #[arg(long, short, default_value = "-")]
    pub out: PathBuf,
}

/// `safe` or `paper`.
pub fn parse_law(text: &str) -> Result<formation_core::scenario::Law, String> {
    use formation_core::scenario::Law;
    match text {
        "safe" => Ok(Law::Safe),
        "paper" => Ok(Law::Paper),
        _ => Err(format!(
            "unknown law {text:?}: safe (Theorem 1 with the safety layer) or paper (Theorem 1 as printed)"
        )),
    }
}

/// Writes the scenario of `--seed`; exit 0, or 2 with the reason.
pub fn run(a: GenerateArgs) -> Result<i32> {
    let mut s = generate::random(&a.spec.spec(a.kappa), a.seed)?;
    s.law = a.law;
    if let Some(g) = a.bounds {
        if !(g.is_finite() && g > 1.0) {
            bail!("--bounds {g}: must be above 1 g (a body must be able to hover)");
        }
        generate::bound_actuators(&mut s, g);
    }
    let text = format!(
        "# {}\n# Regenerate: formation generate --seed {} (same settings); check: formation check FILE\n{}",
        s.description.as_deref().unwrap_or(&s.name),
        a.seed,
        s.to_yaml()
    );
    if a.out.as_os_str() == "-" {
        print!("{text}");
    } else {
        std::fs::write(&a.out, text)
            .with_context(|| format!("cannot write {}", a.out.display()))?;
        eprintln!("wrote {} ({})", a.out.display(), s);
    }
    Ok(0)
}
