use hil_sim::plant::{Chain, DriveInput, Plant};

fn run(label: &str, f: impl Fn(&mut hilgate_config::Config)) {
    let mut config = hilgate_config::load_default().unwrap();
    f(&mut config);
    let mut plant = Plant::new(&config).unwrap();
    for c in Chain::ALL { plant.set_drive_input(c, DriveInput::Velocity { rad_s: 0.0 }).unwrap(); }
    plant.advance_to(100_000).unwrap();
    let t = std::time::Instant::now();
    plant.advance_by(2_000_000).unwrap();
    let ns = t.elapsed().as_nanos() as f64 / 20000.0;
    println!("{label}: {ns:.1} ns/sub-step -> {:.0}x", 1e5 / ns);
}

#[test]
fn scratch() {
    run("default", |_| {});
    run("default", |_| {});
    run("no friction", |c| c.simulation.friction.coulomb_n = [0.0; 4]);
    run("no dist", |c| c.simulation.disturbance_amplitude = 0.0);
    run("update 100", |c| c.simulation.dynamics_update_us = 100);
    run("update 10000", |c| c.simulation.dynamics_update_us = 10000);
    run("nothing", |c| { c.simulation.dynamics_update_us = 10000; c.simulation.disturbance_amplitude = 0.0; c.simulation.friction.coulomb_n = [0.0; 4]; });
}
