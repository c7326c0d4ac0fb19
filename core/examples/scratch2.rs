use formation_core::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args[1].parse().unwrap();
    let law = if args.get(2).map(|s| s.as_str()) == Some("paper") {
        scenario::Law::Paper
    } else {
        scenario::Law::Safe
    };
    let cp: f64 = args.get(3).map(|x| x.parse().unwrap()).unwrap_or(0.01);
    let mut s = campaign::scenario(&generate::Spec::default(), 1.0, seed).unwrap();
    s.law = law;
    s.control_period = cp;
    s.physics_step = cp / 10.0;
    let switch: f64 = args.get(4).map(|x| x.parse().unwrap()).unwrap_or(1e9);
    let mut agents = sim::Agents::new(&s);
    let mut w = World::new(&s).without_recording();
    let mut last_log = 0;
    let mut switched = false;
    while !w.done() {
        if !switched && w.time() >= switch {
            switched = true;
            let mut s2 = s.clone();
            s2.law = scenario::Law::Paper;
            let st: Vec<_> = w.states().to_vec();
            let t = w.tick();
            w = World::new(&s2).without_recording();
            w.set_state_for_test(t, &st);
            agents = sim::Agents::new(&s2);
            println!("switched to paper law");
        }
        let u = agents.controls(&w);
        let k = w.tick();
        if k % (10.0 / (cp * 100.0)).max(1.0) as u64 == 0 && k as f64 * cp < 3.0
            || k % ((1.0 / cp) as u64) == 0
        {
            let v = sim::lyapunov(&s, w.states());
            let ke: f64 = s
                .agents
                .iter()
                .zip(w.states())
                .map(|(a, st)| dynamics::kinetic_energy(a, st))
                .sum();
            let n = agents.log().records.len();
            println!(
                "t {:6.2} V {:?} KE {:.3e} maxerr {:.3e} layer records +{}",
                w.time(),
                v,
                ke,
                w.edge_errors().iter().cloned().fold(0.0, f64::max),
                n - last_log
            );
            last_log = n;
        }
        if w.step(&u).is_err() || !w.monitor().violations.is_empty() {
            println!("stop {:?}", w.monitor().violations);
            break;
        }
    }
}
