//! Shared test harness for the SDO tests: an object dictionary map, frame helpers, and a
//! client/server [`Pair`] over a virtual link with a virtual clock (after quinn-proto's test
//! `Pair`): `step()` delivers the next due frame or jumps to the earliest wakeup, `drive()`
//! runs until both ends are idle and nothing is in flight.
#![allow(dead_code, unreachable_pub)]

use std::collections::{BTreeMap, VecDeque};

use canopen::sdo::{ClientConfig, ClientEvent, SdoClient, SdoServer, ServerConfig, ServerEvent};
use canopen::{AbortCode, CanId, Duration, Frame, Instant, NodeId, ObjectAccess};

pub const NODE: u8 = 5;

pub fn node() -> NodeId {
    NodeId::new(NODE).unwrap()
}

/// Client to server, 0x600 + node.
pub fn rx(bytes: [u8; 8]) -> Frame {
    Frame::from_array(CanId::std(0x600 + NODE as u16), bytes)
}

/// Server to client, 0x580 + node.
pub fn tx(bytes: [u8; 8]) -> Frame {
    Frame::from_array(CanId::std(0x580 + NODE as u16), bytes)
}

pub fn ms(ms: u64) -> Instant {
    Instant::from_millis(ms)
}

/// The abort frame bytes for `index:sub`, `code`.
pub fn abort(index: u16, sub: u8, code: AbortCode) -> [u8; 8] {
    let i = index.to_le_bytes();
    let c = code.code().to_le_bytes();
    [0x80, i[0], i[1], sub, c[0], c[1], c[2], c[3]]
}

/// A deterministic test value.
pub fn pattern(len: usize, seed: u8) -> Vec<u8> {
    (0..len)
        .map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed))
        .collect()
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    Rw,
    Ro,
    Wo,
}

/// An object dictionary as a map, with access rights.
#[derive(Debug, Default, Clone)]
pub struct MapOd {
    pub objects: BTreeMap<(u16, u8), (Access, Vec<u8>)>,
    pub writes: usize,
}

impl MapOd {
    pub fn with(mut self, index: u16, sub: u8, access: Access, value: &[u8]) -> Self {
        self.objects.insert((index, sub), (access, value.to_vec()));
        self
    }

    pub fn value(&self, index: u16, sub: u8) -> &[u8] {
        &self.objects[&(index, sub)].1
    }
}

impl ObjectAccess for MapOd {
    fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, AbortCode> {
        match self.objects.get(&(index, sub)) {
            None => Err(AbortCode::NoObject),
            Some((Access::Wo, _)) => Err(AbortCode::WriteOnly),
            Some((_, v)) if v.len() > buf.len() => Err(AbortCode::OutOfMemory),
            Some((_, v)) => {
                buf[..v.len()].copy_from_slice(v);
                Ok(v.len())
            }
        }
    }

    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), AbortCode> {
        match self.objects.get_mut(&(index, sub)) {
            None => Err(AbortCode::NoObject),
            Some((Access::Ro, _)) => Err(AbortCode::ReadOnly),
            Some((_, v)) => {
                *v = data.to_vec();
                self.writes += 1;
                Ok(())
            }
        }
    }
}

/// SplitMix64: a tiny seeded generator for the lossy link.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// True with probability `per_mille` / 1000.
    pub fn chance(&mut self, per_mille: u32) -> bool {
        (self.next_u64() % 1000) < u64::from(per_mille)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dir {
    ToServer,
    ToClient,
}

/// A client and a server over a virtual link: fixed latency, seeded random frame loss.
#[derive(Debug)]
pub struct Pair<const N: usize = 1024, const Q: usize = 4> {
    pub now: Instant,
    pub client: SdoClient<N, Q>,
    pub server: SdoServer<N>,
    pub od: MapOd,
    pub latency: Duration,
    /// Probability of losing a frame, per mille.
    pub loss: u32,
    pub rng: Rng,
    in_flight: VecDeque<(Instant, Dir, Frame)>,
    pub client_events: Vec<ClientEvent<N>>,
    pub server_events: Vec<ServerEvent>,
    /// Every frame put on the link, with its fate (`true` = delivered).
    pub log: Vec<(Instant, Dir, Frame, bool)>,
    /// Indices (into `log`) of frames to lose, for scripted losses.
    pub drop: Vec<usize>,
}

impl<const N: usize, const Q: usize> Pair<N, Q> {
    pub fn new(od: MapOd) -> Self {
        Self::with_config(od, ClientConfig::default(), ServerConfig::default())
    }

    pub fn with_config(od: MapOd, client: ClientConfig, server: ServerConfig) -> Self {
        Pair {
            now: Instant::ZERO,
            client: SdoClient::new(node(), client),
            server: SdoServer::new(node(), server),
            od,
            latency: Duration::from_micros(200),
            loss: 0,
            rng: Rng::new(1),
            in_flight: VecDeque::new(),
            client_events: Vec::new(),
            server_events: Vec::new(),
            log: Vec::new(),
            drop: Vec::new(),
        }
    }

    pub fn lossy(mut self, per_mille: u32, seed: u64) -> Self {
        self.loss = per_mille;
        self.rng = Rng::new(seed);
        self
    }

    /// Move every output of both ends onto the link and into the event lists.
    fn flush(&mut self) {
        while let Some(f) = self.client.poll_transmit() {
            self.put(Dir::ToServer, f);
        }
        while let Some(f) = self.server.poll_transmit() {
            self.put(Dir::ToClient, f);
        }
        while let Some(e) = self.client.poll_event() {
            self.client_events.push(e);
        }
        while let Some(e) = self.server.poll_event() {
            self.server_events.push(e);
        }
    }

    fn put(&mut self, dir: Dir, frame: Frame) {
        let scripted = self.drop.contains(&self.log.len());
        let delivered = !scripted && !self.rng.chance(self.loss);
        self.log.push((self.now, dir, frame, delivered));
        if delivered {
            self.in_flight
                .push_back((self.now + self.latency, dir, frame));
        }
    }

    /// One step: deliver the next due frame, or jump to the earliest wakeup (frame arrival or
    /// timeout). `false` once nothing is left to do.
    pub fn step(&mut self) -> bool {
        self.flush();
        if let Some(&(at, dir, frame)) = self.in_flight.front()
            && at <= self.now
        {
            self.in_flight.pop_front();
            let consumed = match dir {
                Dir::ToServer => self.server.handle_frame(self.now, &frame, &mut self.od),
                Dir::ToClient => self.client.handle_frame(self.now, &frame),
            };
            assert!(consumed, "{frame:?} should be consumed");
            self.flush();
            return true;
        }
        let next = [
            self.in_flight.front().map(|f| f.0),
            self.client.poll_timeout(),
            self.server.poll_timeout(),
        ]
        .into_iter()
        .flatten()
        .min();
        let Some(next) = next else {
            return false;
        };
        self.now = self.now.max(next);
        self.client.handle_timeout(self.now);
        self.server.handle_timeout(self.now);
        self.flush();
        true
    }

    /// Step until both ends are idle and the link is empty.
    pub fn drive(&mut self) {
        for _ in 0..1_000_000 {
            if !self.step() {
                return;
            }
        }
        panic!(
            "the pair did not settle: {:?} / {:?}",
            self.client, self.server
        );
    }

    /// The frames delivered, in order, as (direction, bytes).
    pub fn delivered(&self) -> Vec<(Dir, Vec<u8>)> {
        self.log
            .iter()
            .filter(|l| l.3)
            .map(|l| (l.1, l.2.data().to_vec()))
            .collect()
    }
}

/// CRC-16/CCITT (poly 0x1021, init 0), bit by bit: an independent reference for the tests.
pub fn ref_crc(data: &[u8]) -> u16 {
    let mut crc = 0u16;
    for &b in data {
        crc ^= (b as u16) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Block segment bytes: `seqno` (| 0x80 when last) and up to 7 data bytes.
pub fn block_seg(seqno: u8, last: bool, chunk: &[u8]) -> [u8; 8] {
    let mut out = [0u8; 8];
    out[0] = seqno | if last { 0x80 } else { 0 };
    out[1..1 + chunk.len()].copy_from_slice(chunk);
    out
}

/// Segment bytes for a segmented transfer with command specifier `cs` (0 for both the
/// download segment request and the upload segment response).
pub fn seg(toggle: bool, chunk: &[u8], last: bool) -> [u8; 8] {
    let mut out = [0u8; 8];
    let n = 7 - chunk.len() as u8;
    out[0] = (if toggle { 0x10 } else { 0 }) | (n << 1) | u8::from(last);
    out[1..1 + chunk.len()].copy_from_slice(chunk);
    out
}

/// `[cmd, index LE, sub, data...]`.
pub fn mux(cmd: u8, index: u16, sub: u8, data: [u8; 4]) -> [u8; 8] {
    let i = index.to_le_bytes();
    [cmd, i[0], i[1], sub, data[0], data[1], data[2], data[3]]
}

/// Property-test case count: `default`, or `PROPTEST_CASES` from the environment.
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
