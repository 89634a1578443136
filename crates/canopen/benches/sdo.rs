//! 1 KiB SDO uploads, client <-> server in memory (frames passed directly, no link model):
//! segmented (147 request/segment round trips) and block (one initiate, 127 + 20 segments).

use std::collections::VecDeque;
use std::hint::black_box;

use canopen::sdo::{ClientConfig, ClientEvent, RequestOptions, SdoClient, SdoServer, ServerConfig};
use canopen::{AbortCode, Frame, Instant, NodeId, ObjectAccess};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

const LEN: usize = 1024;

/// One 1 KiB object at 0x2000:01.
struct Od {
    value: [u8; LEN],
}

impl ObjectAccess for Od {
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, AbortCode> {
        if (index, sub) != (0x2000, 1) {
            return Err(AbortCode::NoObject);
        }
        buf[..LEN].copy_from_slice(&self.value);
        Ok(LEN)
    }

    fn write(&mut self, _: u16, _: u8, _: &[u8]) -> Result<(), AbortCode> {
        Err(AbortCode::ReadOnly)
    }
}

struct Bench {
    client: SdoClient<LEN, 1>,
    server: SdoServer<LEN>,
    od: Od,
    to_server: VecDeque<Frame>,
    to_client: VecDeque<Frame>,
}

impl Bench {
    fn new() -> Bench {
        let node = NodeId::new(5).unwrap();
        let mut value = [0u8; LEN];
        for (i, b) in value.iter_mut().enumerate() {
            *b = i as u8;
        }
        Bench {
            client: SdoClient::new(node, ClientConfig::default()),
            server: SdoServer::new(node, ServerConfig::default()),
            od: Od { value },
            to_server: VecDeque::with_capacity(256),
            to_client: VecDeque::with_capacity(256),
        }
    }

    /// One upload to completion; the number of bytes received.
    fn upload(&mut self, block: bool) -> usize {
        let now = Instant::ZERO;
        let options = RequestOptions::new().with_block(block);
        self.client
            .upload_with(now, 0x2000, 1, options)
            .expect("idle client");
        loop {
            while let Some(f) = self.client.poll_transmit() {
                self.to_server.push_back(f);
            }
            while let Some(f) = self.to_server.pop_front() {
                self.server.handle_frame(now, &f, &mut self.od);
                while let Some(f) = self.server.poll_transmit() {
                    self.to_client.push_back(f);
                }
            }
            if self.to_client.is_empty() {
                break;
            }
            while let Some(f) = self.to_client.pop_front() {
                self.client.handle_frame(now, &f);
            }
        }
        while self.server.poll_event().is_some() {}
        match self.client.poll_event() {
            Some(ClientEvent::Uploaded { data, .. }) => data.len(),
            other => panic!("upload failed: {other:?}"),
        }
    }
}

fn uploads(c: &mut Criterion) {
    let mut group = c.benchmark_group("sdo_upload_1KiB");
    group.throughput(Throughput::Bytes(LEN as u64));
    let mut bench = Bench::new();
    assert_eq!(bench.upload(false), LEN);
    assert_eq!(bench.upload(true), LEN);
    group.bench_function("segmented", |b| b.iter(|| black_box(bench.upload(false))));
    group.bench_function("block", |b| b.iter(|| black_box(bench.upload(true))));
    group.finish();
}

criterion_group!(benches, uploads);
criterion_main!(benches);
