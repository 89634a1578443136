//! Lockstep determinism: the same seed and the same frame sequence give bit-identical
//! states; another seed differs; integrating the plant ahead of its SYNC
//! (`Simulator::advance_ahead`, as `run_realtime` does) changes nothing.

mod sim_support;

use canopen::Frame;
use hilgate_config::Config;
use sim_support::*;

/// Commissioning, then 400 cycles of motion with a frame-loss fault; returns the digest
/// after every cycle and every frame the simulator sent.
fn run(config: &Config) -> (Vec<u64>, Vec<Frame>) {
    let mut m = commissioned(config);
    let mut digests = vec![m.sim.state_digest()];
    for k in 0..400i32 {
        let v = k * 700;
        let rpdos = rpdos_for(config, 0x0F, v, (k % 50) as i16);
        m.cycle(&rpdos);
        digests.push(m.sim.state_digest());
    }
    (digests, m.log.iter().map(|(_, f)| *f).collect())
}

fn config(seed: u64) -> Config {
    let text = format!(
        "{}\n[[simulation.fault]]\nkind = \"frame_loss\"\nat_s = 0.1\nfraction = 0.05\n",
        hilgate_config::DEFAULT_TOML
    );
    let mut c = hilgate_config::from_toml_str(&text, "test").unwrap();
    c.simulation.seed = seed;
    c
}

#[test]
fn same_seed_same_frames_same_state() {
    let (a, fa) = run(&config(7));
    let (b, fb) = run(&config(7));
    assert_eq!(a, b, "digests after every cycle");
    assert_eq!(fa, fb, "every frame sent");
    assert!(
        a.windows(2).all(|w| w[0] != w[1]),
        "the state moves every cycle"
    );
}

#[test]
fn another_seed_differs() {
    let (a, _) = run(&config(7));
    let (b, _) = run(&config(8));
    assert_ne!(a.last(), b.last());
}

#[test]
fn digest_sees_the_object_dictionary() {
    let c = config(1);
    let mut m = Master::new(&c);
    m.boot();
    let before = m.sim.state_digest();
    m.sdo_write(2, 0x1017, 0, &100u16.to_le_bytes()).unwrap();
    assert_ne!(m.sim.state_digest(), before);
}

/// Commissioning, 300 cycles of motion with frame loss, a drive fault on the protocol clock
/// that lands between two SYNCs (its fault reaction changes that drive's input mid-interval),
/// 50 cycles more; the digest after every cycle, every frame sent with its time, and what the
/// look-ahead did.
fn run_ahead(
    lookahead: bool,
) -> (
    Vec<u64>,
    Vec<(canopen::Instant, Frame)>,
    hil_sim::sim::LookaheadStats,
) {
    let text = format!(
        "{}\n[[simulation.fault]]\nkind = \"frame_loss\"\nat_s = 0.1\nfraction = 0.05\n\
         [[simulation.fault]]\nkind = \"drive_fault\"\nclock = \"protocol\"\nnode = 2\n\
         code = 0x2310\nat_s = 0.7011\n",
        hilgate_config::DEFAULT_TOML
    );
    let config = hilgate_config::from_toml_str(&text, "test").unwrap();
    let mut m = Master::new(&config);
    m.lookahead = lookahead;
    let mut m = commission(m, &config);
    let mut digests = vec![m.sim.state_digest()];
    for k in 0..350i32 {
        let rpdos = rpdos_for(&config, 0x0F, k * 700, (k % 50) as i16);
        m.cycle(&rpdos);
        digests.push(m.sim.state_digest());
    }
    (digests, m.log.clone(), m.sim.lookahead_stats())
}

#[test]
fn integrating_ahead_of_the_sync_gives_the_same_run() {
    let (a, fa, off) = run_ahead(false);
    let (b, fb, on) = run_ahead(true);
    assert_eq!(off, hil_sim::sim::LookaheadStats::default());
    assert_eq!(a, b, "digests after every cycle");
    assert_eq!(fa, fb, "every frame and its time");
    // The fault happened mid-run, and the look-ahead was used and also dropped.
    let emcy = fa
        .iter()
        .filter(|(_, f)| f.id() == canopen::CanId::std(0x082))
        .count();
    assert!(emcy >= 1, "node 2's EMCY");
    assert!(on.used >= 340, "{on:?}");
    assert!(on.dropped >= 1, "the fault reaction's input change: {on:?}");
    assert_eq!(on.integrated, on.used + on.dropped + 1, "{on:?}");
}
