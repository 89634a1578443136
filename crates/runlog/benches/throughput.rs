//! Logging throughput and the real-time cost of `push`.
//!
//! - `end_to_end/can_frames`: CAN frame records pushed, serialised to JSON by the writer
//!   thread and written to an MCAP file in a temp dir, `finish` included (frames/s).
//! - `push/*`: `LogProducer::push` alone, on the producer side, while the writer drains
//!   concurrently (ns per record); `push/full_queue_drop` is the drop path.
//!
//!     CARGO_TARGET_DIR=target/h-log cargo bench -p hilgate-runlog --bench throughput

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use runlog::{
    ChainRecord, Direction, DriveMode, FrameRecord, LogConfig, LogProducer, Record, RunLogger,
    RunMetadata,
};

fn frame(k: u64) -> Record {
    Record::Frame(FrameRecord {
        t_us: k * 200,
        dir: if k.is_multiple_of(2) {
            Direction::Tx
        } else {
            Direction::Rx
        },
        id: 0x180 + (k % 4) as u32 + 1,
        extended: false,
        rtr: false,
        len: 8,
        data: [0x37, 0x16, (k & 0xFF) as u8, 2, 3, 4, 5, 6],
        bus: None,
        not_sent: None,
    })
}

fn chain(k: u64) -> Record {
    Record::Chain(ChainRecord {
        t_us: k * 2000,
        chain: (k % 4) as u8 + 1,
        theta_d_rad: 1.0,
        theta_rad: 0.999,
        theta_dot_rad_s: 0.5,
        theta_ddot_rad_s2: 0.0,
        u: 0.38,
        s: 1e-3,
        dhat: -0.5,
        switching: 0.25,
        force_n: 10.0,
        target: 1000,
        mode: DriveMode::Csv,
        following_error_rad: 1e-3,
        identification: None,
    })
}

fn meta() -> RunMetadata {
    RunMetadata {
        controller: "bench".into(),
        ..Default::default()
    }
}

/// Push, spinning while the queue is full (a throughput bench must not drop).
fn push_all(p: &mut LogProducer, n: u64) {
    for k in 0..n {
        while !p.push(frame(k)) {
            std::hint::spin_loop();
        }
    }
}

fn end_to_end(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let n = 100_000u64;
    let mut g = c.benchmark_group("end_to_end");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.throughput(Throughput::Elements(n));
    g.bench_function("can_frames", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for i in 0..iters {
                let path = dir.path().join(format!("bench-{i}.mcap"));
                let t0 = Instant::now();
                let (mut p, logger) =
                    RunLogger::create_with(&path, &meta(), &LogConfig::default()).unwrap();
                push_all(&mut p, n);
                let stats = logger.finish().unwrap();
                total += t0.elapsed();
                assert_eq!(stats.records, n);
                std::fs::remove_file(&path).unwrap();
            }
            total
        })
    });
    g.finish();
}

/// Times `push` of `make(k)` in batches that fit the queue, letting the writer drain
/// between batches (untimed).
fn bench_push(c: &mut Criterion, name: &str, make: fn(u64) -> Record) {
    let dir = tempfile::tempdir().unwrap();
    let config = LogConfig {
        queue_capacity: 1 << 16,
        ..LogConfig::default()
    };
    let (mut p, logger) =
        RunLogger::create_with(dir.path().join("push.mcap"), &meta(), &config).unwrap();
    let batch = 4096u64;
    c.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            let mut done = 0;
            while done < iters {
                let m = batch.min(iters - done);
                let t0 = Instant::now();
                for k in 0..m {
                    black_box(p.push(black_box(make(done + k))));
                }
                total += t0.elapsed();
                done += m;
                while p.free_slots() < p.capacity() {
                    std::thread::yield_now();
                }
            }
            total
        })
    });
    assert_eq!(p.dropped(), 0);
    logger.finish().unwrap();
}

fn push(c: &mut Criterion) {
    bench_push(c, "push/frame", frame);
    bench_push(c, "push/chain", chain);

    // The drop path: a full queue whose writer has stopped.
    let dir = tempfile::tempdir().unwrap();
    let config = LogConfig {
        queue_capacity: 16,
        ..LogConfig::default()
    };
    let (mut p, logger) =
        RunLogger::create_with(dir.path().join("full.mcap"), &meta(), &config).unwrap();
    logger.finish().unwrap();
    while p.push(frame(0)) {}
    c.bench_function("push/full_queue_drop", |b| {
        let mut k = 0;
        b.iter(|| {
            k += 1;
            black_box(p.push(black_box(frame(k))))
        })
    });
}

criterion_group!(benches, push, end_to_end);
criterion_main!(benches);
