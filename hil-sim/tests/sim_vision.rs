//! The vision node: the true pose, delayed by the latency, plus seeded noise and bias, in
//! its TPDOs at the rate the master configures.

mod sim_support;

use canopen::nmt::Command;
use canopen::{CanId, Duration, Frame, Instant};
use hil_sim::vision::{VisionNode, VisionParams};
use mechanism::Pose;
use sim_support::*;

fn i32_at(d: &[u8], at: usize) -> i32 {
    i32::from_le_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn measured_pose_has_the_configured_bias_and_noise() {
    let config = config_with(&[
        ("noise_std_y_mm = 0.05", "noise_std_y_mm = 0.04"),
        ("noise_std_z_mm = 0.05", "noise_std_z_mm = 0.08"),
        ("noise_std_beta_deg = 0.01", "noise_std_beta_deg = 0.02"),
        ("bias_y_mm = 0.0", "bias_y_mm = 0.3"),
        ("bias_z_mm = 0.0", "bias_z_mm = -0.2"),
        ("bias_beta_deg = 0.0", "bias_beta_deg = 0.05"),
        ("bus_load_budget_pct = 80.0", "bus_load_budget_pct = 100.0"),
        // A TPDO at every SYNC.
        (
            "number = 1\ntransmission = 10",
            "number = 1\ntransmission = 1",
        ),
        (
            "number = 2\ntransmission = 10",
            "number = 2\ntransmission = 1",
        ),
    ]);
    let mut m = Master::new(&config);
    m.boot();
    for p in &config.canopen.pdo.vision.tpdo {
        m.configure_pdo(10, false, p);
    }
    // A camera frame every 2 ms: one new frame per SYNC.
    m.sdo_write(10, 0x2003, 0, &2u16.to_le_bytes()).unwrap();
    m.nmt(Command::Start, 10);
    // The drives stay disabled (brakes on): the platform does not move.
    let truth = m.sim.true_pose();
    let (mut y, mut z, mut beta) = (Vec::new(), Vec::new(), Vec::new());
    let mut counters = Vec::new();
    for k in 0..3000 {
        let frames = m.cycle(&[]);
        let t1 = frames.iter().find(|f| f.id() == CanId::std(0x18A));
        let t2 = frames.iter().find(|f| f.id() == CanId::std(0x28A));
        let (Some(t1), Some(t2)) = (t1, t2) else {
            panic!("SYNC {k}: vision TPDOs missing: {frames:?}");
        };
        let d2 = t2.data();
        if d2[4] & 1 == 0 {
            continue; // no frame available yet (latency)
        }
        let counter = u16::from_le_bytes([d2[5], d2[6]]);
        if counters.last() == Some(&counter) {
            continue; // the same frame again (before the camera period went to 2 ms)
        }
        y.push(f64::from(i32_at(t1.data(), 0)) * 1e-3 - truth.y * 1e3);
        z.push(f64::from(i32_at(t1.data(), 4)) * 1e-3 - truth.z * 1e3);
        beta.push(f64::from(i32_at(d2, 0)) * 1e-6 - truth.beta.to_degrees());
        counters.push(counter);
    }
    let end = m.sim.true_pose();
    let moved = ((end.y - truth.y).abs() + (end.z - truth.z).abs()) * 1e3;
    assert!(moved < 1e-3, "the platform stood still (moved {moved} mm)");
    assert!((end.beta - truth.beta).abs().to_degrees() < 1e-4);
    assert!(y.len() > 2900, "{} samples", y.len());
    assert!(
        counters.windows(2).all(|w| w[1] == w[0].wrapping_add(1)),
        "no frame skipped"
    );
    let (my, sy) = mean_std(&y);
    let (mz, sz) = mean_std(&z);
    let (mb, sb) = mean_std(&beta);
    // Micrometre / micro-degree rounding adds (1/sqrt 12) um of noise: negligible here.
    assert!((my - 0.3).abs() < 0.005, "mean y {my} mm, bias 0.3");
    assert!((mz + 0.2).abs() < 0.008, "mean z {mz} mm, bias -0.2");
    assert!((mb - 0.05).abs() < 0.002, "mean beta {mb} deg, bias 0.05");
    assert!((sy / 0.04 - 1.0).abs() < 0.08, "std y {sy} mm, noise 0.04");
    assert!((sz / 0.08 - 1.0).abs() < 0.08, "std z {sz} mm, noise 0.08");
    assert!(
        (sb / 0.02 - 1.0).abs() < 0.08,
        "std beta {sb} deg, noise 0.02"
    );
}

#[test]
fn tpdo_rate_follows_the_transmission_type() {
    let config = config_with(&[]);
    let mut m = Master::new(&config);
    m.boot();
    for p in &config.canopen.pdo.vision.tpdo {
        m.configure_pdo(10, false, p);
    }
    m.nmt(Command::Start, 10);
    let mut at = Vec::new();
    for k in 0..100 {
        let frames = m.cycle(&[]);
        if frames.iter().any(|f| f.id() == CanId::std(0x18A)) {
            at.push(k);
        }
    }
    assert_eq!(
        at.len(),
        10,
        "transmission type 10: every 10th SYNC: {at:?}"
    );
    assert!(at.windows(2).all(|w| w[1] - w[0] == 10));
}

fn params(latency_ms: u64, camera_ms: u16) -> VisionParams {
    VisionParams {
        node: node(10),
        vendor_id: 0xA1C,
        product_code: 0x0005_0001,
        camera_period_ms: camera_ms,
        latency_us: latency_ms * 1000,
        noise_std: Pose::ZERO,
        bias: Pose::ZERO,
        seed: 1,
        node_config: canopen::slave::NodeConfig {
            boot_delay: Duration::ZERO,
            ..Default::default()
        },
    }
}

#[test]
fn the_pose_is_delayed_by_the_latency() {
    // y(t) = t (in m per s of simulated time), so the measured y is the capture time.
    let mut v = VisionNode::new(params(10, 10)).unwrap();
    let now = Instant::ZERO;
    v.power_on(now);
    v.handle_timeout(now);
    v.handle_frame(now, &Frame::from_array(CanId::std(0), [0x01, 10]));
    while v.poll_transmit().is_some() {}
    let mut seen = Vec::new();
    for k in 0..=50u64 {
        let t_us = k * 2000;
        v.sample(now, t_us, Pose::new(t_us as f64 * 1e-6, 0.0, 0.0));
        while let Some(f) = v.poll_transmit() {
            if f.id() == CanId::std(0x18A) {
                seen.push((t_us, i32_at(f.data(), 0)));
            }
            if f.id() == CanId::std(0x28A) {
                let age = v.od().get_u16(0x2004, 0).unwrap();
                assert_eq!(age, 10_000, "frame age at publication");
            }
        }
    }
    // Event-driven TPDOs (the EDS default 255): one per camera frame, 10 ms after capture.
    assert_eq!(seen.first(), Some(&(10_000, 0)), "{seen:?}");
    assert!(
        seen.iter()
            .all(|(t, y_um)| i64::from(*y_um) == (*t as i64 - 10_000)),
        "y (um) = capture time (us) = publication - latency: {seen:?}"
    );
    assert_eq!(seen.len(), 10);
    assert_eq!(v.frames_published(), 10);
}

#[test]
fn latency_between_syncs_publishes_at_the_next_sync() {
    // 5 ms latency, SYNCs every 2 ms: frames published at the first SYNC at or after
    // capture + 5 ms, i.e. 6 ms old.
    let mut v = VisionNode::new(params(5, 10)).unwrap();
    let now = Instant::ZERO;
    v.power_on(now);
    v.handle_timeout(now);
    for k in 0..=20u64 {
        let t_us = k * 2000;
        v.sample(now, t_us, Pose::new(t_us as f64 * 1e-6, 0.0, 0.0));
        if let Some((m, at)) = v.published() {
            assert_eq!(at - m.captured_us, 6000);
            assert_eq!(v.od().get_u16(0x2004, 0).unwrap(), 6000);
        }
    }
    assert_eq!(v.frames_published(), 4, "frames of 0, 10, 20, 30 ms");
}
