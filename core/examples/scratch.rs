use formation_core::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args[1].parse().unwrap();
    let rtol: f64 = args.get(2).map(|x| x.parse().unwrap()).unwrap_or(1e-8);
    let s = campaign::scenario(&generate::Spec::default(), 1.0, seed).unwrap();
    println!("{}", s);
    let w = World::new(&s);
    let m = w.margins();
    println!("initial margins {:?}", m);
    for (i, a) in s.agents.iter().enumerate() {
        let obs = w.observations();
        let ev = control::evaluate(&s, a.id, &w.states()[i].x, &obs);
        if let Ok(ev) = ev {
            println!(
                "agent {} gamma {:.3e} beta {:.3e} P {:.3e}",
                a.id, ev.gamma, ev.beta, ev.potential
            );
        }
    }
    let mut o = reference::Options::default();
    o.rtol = rtol;
    o.atol = rtol * 1e-2;
    o.stop_at_violation = true;
    let r = reference::run(&s, &o);
    println!("ct: t_end {} steps {} rejected {} evals {} violations {:?} failure {:?} rtol {} growth {:e}", r.t_end, r.steps, r.rejected, r.evaluations, r.monitor.violations, r.failure, r.rtol, r.energy_growth);
}
