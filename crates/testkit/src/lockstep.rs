//! The gateway against the in-process hil-sim over the in-memory bus in lockstep, set up the
//! way the gateway tests need it: [`gateway`] with the lockstep settings, [`simulator`] at
//! the epoch, [`run`] / [`run_with`] to the end with a [`Recorder`] under the [`LIMIT`], and
//! [`in_process_plan`] for the law `hilgate run` builds.

use canopen::{Duration, Frame, Instant};
use hil_sim::sim::Simulator;
use hilgate::gateway::{CycleLaw, Gateway, GatewayEvent, Pacing, Settings};
use hilgate::harness::lockstep::{self, Direction, Observer};
use hilgate::run::{RunPlan, Target};
use hilgate_config::Config;

/// The virtual-time limit of a lockstep test run: start-up plus the longest test motion.
pub const LIMIT: Duration = Duration::from_secs(60);

/// The shipped default configuration (config/default.toml).
pub fn config() -> Config {
    hilgate_config::load_default().expect("the default configuration loads")
}

/// A gateway for `config` with the lockstep settings (the next SYNC waits for the cycle).
pub fn gateway<L: CycleLaw>(config: &Config, law: L) -> Gateway<L> {
    let settings = Settings::from_config(config, Pacing::Lockstep).in_process();
    Gateway::new(config, settings, law).expect("gateway")
}

/// The in-process simulated network of `config`, started at the epoch.
pub fn simulator(config: &Config) -> Simulator {
    Simulator::new(config, Instant::ZERO).expect("simulator")
}

/// An observer that keeps every gateway event and every frame, by direction.
#[derive(Debug, Default)]
pub struct Recorder {
    pub events: Vec<GatewayEvent>,
    /// Frames the gateway handled.
    pub rx: Vec<Frame>,
    /// Frames the gateway sent.
    pub tx: Vec<Frame>,
}

impl Observer for Recorder {
    fn frame(&mut self, _at: Instant, dir: Direction, f: &Frame) {
        match dir {
            Direction::Tx => self.tx.push(*f),
            Direction::Rx => self.rx.push(*f),
        }
    }
    fn event(&mut self, ev: &GatewayEvent, _truth: Option<[f64; 3]>) {
        self.events.push(ev.clone());
    }
}

/// [`run_with`] with one configuration for both sides.
pub fn run<L: CycleLaw>(config: &Config, law: L) -> (Gateway<L>, Simulator, Recorder) {
    run_with(config, config, law)
}

/// The gateway configured by `gw_config` against a simulator configured by `sim_config` (they
/// differ where a test makes the network disagree with the gateway's expectations), run in
/// lockstep until the gateway is done; panics past [`LIMIT`] of virtual time.
pub fn run_with<L: CycleLaw>(
    gw_config: &Config,
    sim_config: &Config,
    law: L,
) -> (Gateway<L>, Simulator, Recorder) {
    let mut gw = gateway(gw_config, law);
    let mut sim = simulator(sim_config);
    let mut log = Recorder::default();
    lockstep::run(&mut gw, &mut sim, Instant::ZERO + LIMIT, &mut log).expect("lockstep run ends");
    (gw, sim, log)
}

/// The plan `hilgate run` makes for an in-process lockstep run of `config`'s trajectory
/// (`trajectory_name`), without a log or progress lines, steady part from `steady_after_s`.
pub fn in_process_plan(config: Config, trajectory_name: &str, steady_after_s: f64) -> RunPlan {
    RunPlan {
        config,
        target: Target::InProcess,
        pacing: Pacing::Lockstep,
        duration_s: None,
        steady_after_s,
        folder: std::env::temp_dir(),
        mcap: false,
        quiet: true,
        trajectory_name: trajectory_name.into(),
        require_rt: false,
    }
}

/// The in-process simulator of `config` paced in real time on its own thread over `bus` (an
/// endpoint of a real-time in-memory bus), as `hilgate run --realtime` runs it: for the tests
/// that drive the real-time loop themselves. [`PacedSim::stop`] ends it and hands it back.
#[derive(Debug)]
pub struct PacedSim {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<Simulator>,
}

impl PacedSim {
    /// Builds the simulator at `bus`'s now and starts its thread.
    pub fn start(config: &Config, bus: impl canbus::Bus + Send + 'static) -> PacedSim {
        let mut sim = Simulator::new(config, bus.now()).expect("simulator");
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = std::sync::Arc::clone(&stop);
        let thread = std::thread::spawn(move || {
            let _ = sim.run_realtime(bus, &flag);
            sim
        });
        PacedSim { stop, thread }
    }

    /// Stops the simulator and waits for its thread; the simulator as it ended.
    pub fn stop(self) -> Simulator {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread.join().expect("the simulator thread")
    }
}
