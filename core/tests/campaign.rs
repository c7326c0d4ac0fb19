//! A small campaign, as CI runs it: generated scenarios nobody tuned, at the shipped 100 Hz.
//! With the safety layer, plain, with one period of delay on the exchanged terms and with
//! actuator bounds of 4 g, not one safety spec may be violated and every step must be
//! certified; the printed law on the same scenarios is the control (it must fail on many, or
//! the scenarios would prove nothing).

use formation_core::campaign::{self, Config, RunResult};
use formation_core::generate::Spec;

/// Seeds of the CI campaign (the full campaign runs 500: README, "The campaign").
const SEEDS: u64 = 36;

fn run_all(configs: &[&str]) -> Vec<RunResult> {
    let configs: Vec<Config> = configs.iter().map(|c| Config::parse(c).unwrap()).collect();
    let spec = Spec::default();
    let next = std::sync::atomic::AtomicU64::new(0);
    let out = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let seed = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                if seed >= SEEDS {
                    break;
                }
                let s = campaign::scenario(&spec, spec.kappa, seed)
                    .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
                for c in &configs {
                    let r = campaign::run(&s, seed, *c);
                    out.lock().unwrap().push(r);
                }
            });
        }
    });
    out.into_inner().unwrap()
}

#[test]
fn the_safety_layer_keeps_every_generated_scenario_safe() {
    let results = run_all(&["safe", "safe_delay", "safe_bounds", "paper"]);
    assert_eq!(
        results.len() as u64,
        4 * SEEDS,
        "every seed ran in every configuration"
    );
    let mut layer_acted = 0;
    for r in results.iter().filter(|r| r.config.starts_with("safe")) {
        assert!(
            r.safe,
            "seed {} {}: {:?} ({})",
            r.seed, r.config, r.first_violation, r.scenario
        );
        assert_eq!(
            r.layer_uncertified, 0,
            "seed {} {}: uncertified steps",
            r.seed, r.config
        );
        assert_eq!(
            r.world_clipped, 0,
            "seed {} {}: the world clipped a wrench",
            r.seed, r.config
        );
        layer_acted += (r.layer_acted > 0) as usize;
    }
    let paper: Vec<&RunResult> = results.iter().filter(|r| r.config == "paper").collect();
    let unsafe_paper = paper.iter().filter(|r| !r.safe).count();
    assert!(
        unsafe_paper * 2 > paper.len(),
        "the printed law failed on only {unsafe_paper} of {} scenarios: too easy to prove anything",
        paper.len()
    );
    assert!(
        layer_acted * 2 > 3 * SEEDS as usize,
        "the layer acted in {layer_acted} runs"
    );
    let converged = |c: &str| {
        results
            .iter()
            .filter(|r| r.config == c && r.converged)
            .count()
    };
    eprintln!(
        "CI campaign, {SEEDS} seeds: printed law unsafe on {unsafe_paper}; with the layer every \
         run safe, converged: safe {}, safe_delay {}, safe_bounds {}",
        converged("safe"),
        converged("safe_delay"),
        converged("safe_bounds")
    );
}
