use formation_core::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args[1].parse().unwrap();
    let from: f64 = args[2].parse().unwrap();
    let n_ticks: u64 = args[3].parse().unwrap();
    let s = campaign::scenario(&generate::Spec::default(), 1.0, seed).unwrap();
    let delay: usize = args.get(4).map(|x| x.parse().unwrap()).unwrap_or(0);
    let mut agents = sim::Agents::new(&s).with_term_delay(delay);
    let mut w = World::new(&s).without_recording();
    let mut v_prev = sim::lyapunov(&s, w.states()).unwrap();
    let mut shown = 0;
    while !w.done() && shown < n_ticks {
        let before = agents.log().records.len();
        let u = agents.controls(&w);
        let recs: Vec<_> = agents.log().records[before..].to_vec();
        let states = w.states().to_vec();
        w.step(&u).unwrap();
        let v = sim::lyapunov(&s, w.states()).unwrap_or(f64::NAN);
        if w.time() > from {
            shown += 1;
            let obs = w.observations();
            let ps: Vec<String> = s
                .agents
                .iter()
                .enumerate()
                .map(|(i, a)| {
                    let ev = control::evaluate(&s, a.id, &w.states()[i].x, &obs).unwrap();
                    format!("{:.0}", ev.potential)
                })
                .collect();
            let ke: Vec<String> = s
                .agents
                .iter()
                .zip(w.states())
                .map(|(a, st)| format!("{:.0}", dynamics::kinetic_energy(a, st)))
                .collect();
            println!(
                "t {:.2} dV {:+8.1} P [{}] KE [{}]",
                w.time(),
                v - v_prev,
                ps.join(" "),
                ke.join(" ")
            );
            for r in &recs {
                println!(
                    "    a{} lf {:.3} lt {:.3} {:?} {:?} |f|nom? |v| {:.2}",
                    r.id,
                    r.lambda_force,
                    r.lambda_torque,
                    r.force_binding,
                    r.torque_binding,
                    states[s.index_of(r.id).unwrap()]
                        .v
                        .fixed_rows::<3>(0)
                        .norm()
                );
            }
        }
        v_prev = v;
    }
}
