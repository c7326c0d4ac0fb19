use formation_core::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args[1].parse().unwrap();
    let cp: f64 = args.get(2).map(|x| x.parse().unwrap()).unwrap_or(0.01);
    let mut s = campaign::scenario(&generate::Spec::default(), 1.0, seed).unwrap();
    s.control_period = cp;
    s.physics_step = cp / 10.0;
    let delay: usize = args.get(3).map(|x| x.parse().unwrap()).unwrap_or(0);
    let mut agents = sim::Agents::new(&s).with_term_delay(delay);
    let mut w = World::new(&s).without_recording();
    let (mut up_layer, mut up_free, mut down_layer, mut down_free) = (0.0, 0.0, 0.0, 0.0);
    let (mut n_layer, mut n_free) = (0, 0);
    let mut v_prev = sim::lyapunov(&s, w.states()).unwrap();
    while !w.done() {
        let before = agents.log().records.len();
        let u = agents.controls(&w);
        let acted = agents.log().records.len() > before;
        if w.step(&u).is_err() {
            break;
        }
        let v = sim::lyapunov(&s, w.states()).unwrap_or(f64::NAN);
        let dv = v - v_prev;
        v_prev = v;
        if w.time() < 2.0 {
            continue;
        }
        if acted {
            n_layer += 1;
            if dv > 0.0 {
                up_layer += dv
            } else {
                down_layer += dv
            }
        } else {
            n_free += 1;
            if dv > 0.0 {
                up_free += dv
            } else {
                down_free += dv
            }
        }
    }
    println!("after 2 s: ticks with layer {n_layer}: +{up_layer:.1} {down_layer:.1}; ticks without {n_free}: +{up_free:.1} {down_free:.1}");
}
