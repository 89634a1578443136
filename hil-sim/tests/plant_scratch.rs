mod plant_support;
use hil_sim::plant::Plant;
use plant_support::{CYCLE_US, Circle, config, track};

#[test]
fn scratch() {
    for (jpct, f4) in [(0.0, None), (0.0, Some(20.0)), (20.0, Some(20.0))] {
        let mut c = config();
        c.simulation.perturbation.j_pct = jpct;
        let mut plant = Plant::new(&c).expect("plant");
        let circle = Circle::PAPER;
        let mut fmax = [0.0f64; 4];
        let mut emax = 0.0f64;
        for k in 0..1000u64 {
            let t = (k * CYCLE_US) as f64 * 1e-6;
            track(&mut plant, &c, &circle, t, f4);
            if k % 250 == 0 { println!("t {t:.2} pose {:?} want {:?} F {:?} w4 {}", plant.pose(), circle.pose(t+2e-3), plant.chain_forces(), plant.drive(hil_sim::plant::Chain::Four).velocity_rad_s); }
            plant.advance_to((k + 1) * CYCLE_US).expect("plant runs");
            let f = plant.chain_forces();
            for i in 0..4 { fmax[i] = fmax[i].max(f[i].abs()); }
            let qd = circle.pose((k + 1) as f64 * 2e-3).to_vector();
            emax = emax.max((plant.pose().to_vector() - qd).amax());
        }
        println!("j_pct {jpct}: max |F| {fmax:?}, max pose err {:.3} mm", emax * 1e3);
    }
}
