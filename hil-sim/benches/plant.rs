//! Simulated time per wall time of the whole plant (four drives, four compliant chains, the
//! mechanism) at the default sub-step (100 us): target at least 1000 times real time.
//!
//! Each iteration is one 2 ms gateway cycle (20 sub-steps) with the inputs of that cycle
//! set first, so `2 ms / time per iteration` is the real-time factor. Before criterion runs,
//! the bench times 10 simulated seconds of each scenario directly and prints the factor.
//!
//! `cargo bench -p hil-sim --bench plant -- --warm-up-time 1 --measurement-time 3`

use std::f64::consts::PI;
use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use hil_sim::plant::{Chain, DriveInput, Plant};
use hilgate_config::Config;

const CYCLE_US: u64 = 2000;
const KP: f64 = 20.0;

#[derive(Clone, Copy)]
enum Scenario {
    /// The four drives hold the assembled pose (P loop on the motor angle): every slider
    /// near zero velocity, where friction is the costliest.
    Hold,
    /// The paper's circle (r = 50 mm, pi rad/s), chains 1-3 in CSV with velocity
    /// feed-forward and chain 4 in CSV too (its CST needs the exact rotor inertia).
    Circle,
}

struct Run {
    config: Config,
    plant: Plant,
    hold: [f64; 4],
    k: u64,
}

impl Run {
    fn new() -> Self {
        let config = hilgate_config::load_default().expect("default config");
        let plant = Plant::new(&config).expect("plant");
        let hold = Chain::ALL.map(|c| plant.drive(c).position_rad);
        Self {
            config,
            plant,
            hold,
            k: 0,
        }
    }

    /// Sets the inputs of the next cycle and advances 2 ms.
    fn cycle(&mut self, scenario: Scenario) {
        let t = (self.k * CYCLE_US) as f64 * 1e-6;
        let (targets, rates) = match scenario {
            Scenario::Hold => (self.hold, [0.0; 4]),
            Scenario::Circle => {
                let g = self.config.geometry_si();
                let (s, c) = (PI * t).sin_cos();
                let r = 0.05;
                let pose = mechanism::Pose::new(r * s, r * (1.0 - c), 0.0);
                let cfg = g.configure(&pose).expect("in the workspace");
                let home = g.home_sliders().expect("valid");
                let per_m = 2.0 * PI / g.pitch;
                let qd = mechanism::nalgebra::Vector3::new(r * PI * c, r * PI * s, 0.0);
                let w = cfg.jacobian() * qd * per_m;
                let z = cfg.sliders();
                (
                    [0, 1, 2, 3].map(|i| (z[i] - home[i]) * per_m),
                    [w[0], w[1], w[2], w[3]],
                )
            }
        };
        for c in Chain::ALL {
            let i = c.index();
            let rad_s = rates[i] + KP * (targets[i] - self.plant.drive(c).position_rad);
            self.plant
                .set_drive_input(c, DriveInput::Velocity { rad_s })
                .expect("finite");
        }
        self.k += 1;
        self.plant
            .advance_to(self.k * CYCLE_US)
            .expect("plant runs");
    }
}

/// CPU time of this thread (s), from Linux's `/proc/thread-self/schedstat`; `None` elsewhere.
/// On a loaded machine the wall time includes waiting for a core, the CPU time does not.
fn thread_cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

fn real_time_factor(scenario: Scenario, name: &str) {
    let mut run = Run::new();
    for _ in 0..50 {
        run.cycle(scenario); // warm up
    }
    let cycles = 5000; // 10 s simulated
    let cpu0 = thread_cpu_s();
    let start = Instant::now();
    for _ in 0..cycles {
        run.cycle(scenario);
    }
    let wall = start.elapsed().as_secs_f64();
    let cpu = thread_cpu_s().zip(cpu0).map(|(b, a)| b - a);
    let simulated = cycles as f64 * CYCLE_US as f64 * 1e-6;
    let steps = simulated * 1e4;
    println!(
        "{name}: {simulated:.0} s simulated in {:.1} ms wall: {:.0} simulated seconds per wall \
         second ({:.0} ns per 100 us sub-step)",
        wall * 1e3,
        simulated / wall,
        wall / steps * 1e9
    );
    if let Some(cpu) = cpu {
        println!(
            "{name}: {:.1} ms of CPU time: {:.0} simulated seconds per CPU second ({:.0} ns per \
             sub-step)",
            cpu * 1e3,
            simulated / cpu,
            cpu / steps * 1e9
        );
    }
}

fn benches(c: &mut Criterion) {
    for (scenario, name) in [
        (Scenario::Hold, "plant: 2 ms cycle, hold"),
        (Scenario::Circle, "plant: 2 ms cycle, circle"),
    ] {
        let mut run = Run::new();
        c.bench_function(name, |b| {
            b.iter(|| {
                run.cycle(black_box(scenario));
                black_box(run.plant.pose())
            });
        });
    }
}

fn main() {
    real_time_factor(Scenario::Hold, "hold");
    real_time_factor(Scenario::Circle, "circle");
    let mut c = Criterion::default().configure_from_args();
    benches(&mut c);
    c.final_summary();
}
