//! One control cycle's worth of protocol work on the gateway side: emit a SYNC, encode the four
//! RPDOs (controlword + target velocity for three drives in CSV, controlword + target torque
//! for the one in CST), and decode the eight TPDOs (statusword + position, velocity + torque),
//! with the compiled mappings of the default layout. Target: at most 1 us in total.

use std::hint::black_box;

use canopen::od::{DataType, Value};
use canopen::pdo::{CompiledMapping, MappingEntry};
use canopen::wire::sync::SyncRepr;
use canopen::{CanId, Frame};
use criterion::{Criterion, criterion_group, criterion_main};

fn mapping(entries: &[(u16, u8, DataType)]) -> CompiledMapping {
    CompiledMapping::from_typed(
        entries
            .iter()
            .map(|&(i, b, t)| (MappingEntry::new(i, 0, b), t)),
    )
    .expect("valid mapping")
}

fn cycle(c: &mut Criterion) {
    let rpdo_csv = mapping(&[
        (0x6040, 16, DataType::Unsigned16),
        (0x60FF, 32, DataType::Integer32),
    ]);
    let rpdo_cst = mapping(&[
        (0x6040, 16, DataType::Unsigned16),
        (0x6071, 16, DataType::Integer16),
    ]);
    let tpdo1 = mapping(&[
        (0x6041, 16, DataType::Unsigned16),
        (0x6064, 32, DataType::Integer32),
    ]);
    let tpdo2 = mapping(&[
        (0x606C, 32, DataType::Integer32),
        (0x6077, 16, DataType::Integer16),
    ]);
    // What the drives would send: encoded once, decoded every iteration.
    let mut rx = Vec::new();
    for node in 1..=4u16 {
        let t1 = tpdo1
            .encode_frame(
                CanId::std(0x180 + node),
                &[Value::U16(0x1237), Value::I32(123_456 * node as i32)],
            )
            .unwrap();
        let t2 = tpdo2
            .encode_frame(
                CanId::std(0x280 + node),
                &[Value::I32(-40_000), Value::I16(-12)],
            )
            .unwrap();
        rx.push(t1);
        rx.push(t2);
    }
    let mut out = [0u64; 2];
    c.bench_function("cycle: SYNC + 4 RPDO encode + 4 x 2 TPDO decode", |b| {
        b.iter(|| {
            let mut frames: [Frame; 5] = [Frame::from_array(CanId::std(0), [0u8; 0]); 5];
            frames[0] = SyncRepr { counter: None }.emit();
            for node in 1..=3u16 {
                let v = black_box(250_000i32 * node as i32);
                frames[node as usize] = rpdo_csv
                    .encode_frame(
                        CanId::std(0x200 + node),
                        &[Value::U16(0x000F), Value::I32(v)],
                    )
                    .unwrap();
            }
            frames[4] = rpdo_cst
                .encode_frame(
                    CanId::std(0x204),
                    &[Value::U16(0x000F), Value::I16(black_box(2_345))],
                )
                .unwrap();
            let mut acc = 0u64;
            for (i, f) in rx.iter().enumerate() {
                let m = if i % 2 == 0 { &tpdo1 } else { &tpdo2 };
                m.decode_raw(black_box(f.data()), &mut out).unwrap();
                acc = acc.wrapping_add(out[0] ^ out[1]);
            }
            black_box((frames, acc))
        })
    });
}

criterion_group!(benches, cycle);
criterion_main!(benches);
