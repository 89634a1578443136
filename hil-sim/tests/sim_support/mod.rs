//! A lockstep master for the simulator tests: a virtual clock, direct frame exchange, a real
//! `SdoClient`, and helpers for the commissioning sequence.
#![allow(dead_code, unreachable_pub)]

use canopen::cia402::State;
use canopen::nmt::{Command, NmtRepr, Target};
use canopen::pdo::{MappingEntry, PdoConfig, PdoId, TransmissionType};
use canopen::sdo::{ClientConfig, ClientEvent, SdoClient, SdoError};
use canopen::{CanId, Duration, Frame, Instant, NodeId};
use hil_sim::sim::Simulator;
use hilgate_config::{Config, DriveMode};

pub const CYCLE: Duration = Duration::from_micros(2000);

/// The default configuration; `tweak` edits the TOML text first.
pub fn config_with(tweaks: &[(&str, &str)]) -> Config {
    let mut text = hilgate_config::DEFAULT_TOML.to_string();
    for (from, to) in tweaks {
        assert!(text.contains(from), "default.toml has no `{from}`");
        text = text.replacen(from, to, 1);
    }
    let config = hilgate_config::from_toml_str(&text, "test").expect("test configuration");
    assert_eq!(
        config.simulation.drive.encoder_increments_per_rev,
        1 << 20,
        "the tests' REV constant follows config/default.toml"
    );
    config
}

pub fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

/// The master side of the bus in lockstep with one simulator.
pub struct Master {
    pub sim: Simulator,
    pub now: Instant,
    /// Every frame the simulator sent, stamped.
    pub log: Vec<(Instant, Frame)>,
    /// After every input, [`Simulator::advance_ahead`], as `run_realtime` does.
    pub lookahead: bool,
}

impl Master {
    pub fn new(config: &Config) -> Self {
        let now = Instant::from_millis(1);
        let sim = Simulator::new(config, now).expect("simulator");
        let mut m = Master {
            sim,
            now,
            log: Vec::new(),
            lookahead: false,
        };
        m.drain();
        m
    }

    /// The simulator's frames into the log; returns how many.
    fn drain(&mut self) -> usize {
        let mut n = 0;
        while let Some(f) = self.sim.poll_transmit() {
            self.log.push((self.now, f));
            n += 1;
        }
        if self.lookahead {
            self.sim.advance_ahead();
        }
        n
    }

    /// Fire every simulator timer up to `t`, then set the clock to `t`.
    pub fn run_until(&mut self, t: Instant) {
        while let Some(due) = self.sim.poll_timeout() {
            if due > t {
                break;
            }
            self.now = self.now.max(due);
            self.sim.handle_timeout(self.now);
            self.drain();
        }
        self.now = self.now.max(t);
    }

    pub fn advance(&mut self, d: Duration) {
        let t = self.now + d;
        self.run_until(t);
    }

    /// Send `frame` to the simulator now; returns the frames it answered with.
    pub fn send(&mut self, frame: Frame) -> Vec<Frame> {
        let mark = self.log.len();
        self.sim.handle_frame(self.now, &frame);
        self.drain();
        self.log[mark..].iter().map(|(_, f)| *f).collect()
    }

    pub fn mark(&self) -> usize {
        self.log.len()
    }

    pub fn since(&self, mark: usize) -> Vec<Frame> {
        self.log[mark..].iter().map(|(_, f)| *f).collect()
    }

    /// One SYNC (no counter); returns the frames produced.
    pub fn sync(&mut self) -> Vec<Frame> {
        self.send(Frame::from_array(CanId::std(0x080), []))
    }

    /// `rpdos` sent, then one cycle later a SYNC; returns the SYNC's frames.
    pub fn cycle(&mut self, rpdos: &[Frame]) -> Vec<Frame> {
        for f in rpdos {
            self.send(*f);
        }
        self.advance(CYCLE);
        self.sync()
    }

    pub fn nmt(&mut self, command: Command, target: u8) {
        let target = if target == 0 {
            Target::All
        } else {
            Target::Node(node(target))
        };
        self.send(NmtRepr { command, target }.emit());
    }

    fn sdo(&mut self, n: u8, request: impl FnOnce(&mut SdoClient, Instant)) -> ClientEvent<1024> {
        let config = ClientConfig {
            retries: 0,
            ..ClientConfig::default()
        };
        let mut client: SdoClient = SdoClient::new(node(n), config);
        request(&mut client, self.now);
        for _ in 0..10_000 {
            while let Some(f) = client.poll_transmit() {
                let mark = self.log.len();
                self.sim.handle_frame(self.now, &f);
                self.drain();
                for (_, r) in &self.log[mark..] {
                    client.handle_frame(self.now, r);
                }
            }
            if let Some(ev) = client.poll_event() {
                return ev;
            }
            let next = canopen::time::earliest(client.poll_timeout(), self.sim.poll_timeout())
                .expect("an SDO transfer has a deadline");
            self.run_until(next);
            client.handle_timeout(self.now);
        }
        panic!("SDO transfer with node {n} did not finish");
    }

    pub fn sdo_read(&mut self, n: u8, index: u16, sub: u8) -> Result<Vec<u8>, SdoError> {
        match self.sdo(n, |c, now| {
            c.upload(now, index, sub).unwrap();
        }) {
            ClientEvent::Uploaded { data, .. } => Ok(data.to_vec()),
            ClientEvent::Failed { error, .. } => Err(error),
            other => panic!("{other:?}"),
        }
    }

    pub fn sdo_write(&mut self, n: u8, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoError> {
        let data = data.to_vec();
        match self.sdo(n, |c, now| {
            c.download(now, index, sub, &data).unwrap();
        }) {
            ClientEvent::Downloaded { .. } => Ok(()),
            ClientEvent::Failed { error, .. } => Err(error),
            other => panic!("{other:?}"),
        }
    }

    pub fn read_u16(&mut self, n: u8, index: u16, sub: u8) -> u16 {
        let d = self.sdo_read(n, index, sub).expect("SDO read");
        u16::from_le_bytes([d[0], d[1]])
    }

    pub fn read_u32(&mut self, n: u8, index: u16, sub: u8) -> u32 {
        let d = self.sdo_read(n, index, sub).expect("SDO read");
        u32::from_le_bytes([d[0], d[1], d[2], d[3]])
    }

    pub fn read_i32(&mut self, n: u8, index: u16, sub: u8) -> i32 {
        self.read_u32(n, index, sub) as i32
    }

    /// Boot: wait past the boot delay.
    pub fn boot(&mut self) {
        self.advance(Duration::from_millis(300));
    }

    /// Configure the PDOs of every drive and of the vision node from the configuration's
    /// layout, by SDO in the CiA 301 order.
    pub fn configure_pdos(&mut self, config: &Config) {
        for d in &config.canopen.drive {
            let set = match d.mode {
                DriveMode::Csv => &config.canopen.pdo.csv,
                DriveMode::Cst => &config.canopen.pdo.cst,
            };
            for (rx, list) in [(true, &set.rpdo), (false, &set.tpdo)] {
                for p in list {
                    self.configure_pdo(d.node_id, rx, p);
                }
            }
        }
        let v = config.canopen.vision.node_id;
        for p in &config.canopen.pdo.vision.tpdo {
            self.configure_pdo(v, false, p);
        }
    }

    pub fn configure_pdo(&mut self, n: u8, rx: bool, p: &hilgate_config::PdoConfig) {
        let number = u16::from(p.number);
        let pdo = if rx {
            PdoId::rpdo(number)
        } else {
            PdoId::tpdo(number)
        };
        let cob = pdo.default_cob_id(node(n)).unwrap();
        let entries: Vec<MappingEntry> = p
            .map
            .iter()
            .map(|e| MappingEntry::new(e.index, e.sub, e.bits))
            .collect();
        let cfg = PdoConfig::new(pdo, cob, TransmissionType::from_u8(p.transmission))
            .with_mapping(&entries)
            .unwrap();
        cfg.validate().unwrap();
        for w in cfg.writes() {
            self.sdo_write(n, w.index, w.sub, w.data())
                .unwrap_or_else(|e| panic!("node {n}: {w:?}: {e}"));
        }
    }

    /// The CiA 402 state of the drive with node ID `n`.
    pub fn state(&self, n: u8) -> State {
        self.sim.drive_by_node(node(n)).unwrap().state()
    }

    /// Frames of the log from `mark` with COB-ID `id`.
    pub fn frames_with_id(&self, mark: usize, id: u16) -> Vec<(Instant, Frame)> {
        self.log[mark..]
            .iter()
            .filter(|(_, f)| f.id() == CanId::std(id))
            .copied()
            .collect()
    }
}

/// RPDO1 of a CSV drive: controlword + target velocity.
pub fn csv_rpdo(n: u8, controlword: u16, velocity: i32) -> Frame {
    let mut d = [0u8; 6];
    d[..2].copy_from_slice(&controlword.to_le_bytes());
    d[2..].copy_from_slice(&velocity.to_le_bytes());
    Frame::new(CanId::std(0x200 + u16::from(n)), &d).unwrap()
}

/// RPDO1 of a CST drive: controlword + target torque.
pub fn cst_rpdo(n: u8, controlword: u16, torque: i16) -> Frame {
    let mut d = [0u8; 4];
    d[..2].copy_from_slice(&controlword.to_le_bytes());
    d[2..].copy_from_slice(&torque.to_le_bytes());
    Frame::new(CanId::std(0x200 + u16::from(n)), &d).unwrap()
}

/// `(statusword, position)` of a TPDO1 frame.
pub fn tpdo1(f: &Frame) -> (u16, i32) {
    let d = f.data();
    (
        u16::from_le_bytes([d[0], d[1]]),
        i32::from_le_bytes([d[2], d[3], d[4], d[5]]),
    )
}

/// `(velocity, torque)` of a TPDO2 frame.
pub fn tpdo2(f: &Frame) -> (i32, i16) {
    let d = f.data();
    (
        i32::from_le_bytes([d[0], d[1], d[2], d[3]]),
        i16::from_le_bytes([d[4], d[5]]),
    )
}

/// The code of an SDO abort.
pub fn abort(e: SdoError) -> u32 {
    e.abort_code().code()
}

/// Boot, configure every PDO, NMT start, select the modes (9 / 10) and enable every drive
/// through its RPDOs (shutdown, switch on, enable operation).
pub fn commissioned(config: &Config) -> Master {
    commission(Master::new(config), config)
}

/// [`commissioned`] from the master `m`.
pub fn commission(mut m: Master, config: &Config) -> Master {
    m.boot();
    m.configure_pdos(config);
    for d in &config.canopen.drive {
        let mode: i8 = match d.mode {
            DriveMode::Csv => 9,
            DriveMode::Cst => 10,
        };
        m.sdo_write(d.node_id, 0x6060, 0, &mode.to_le_bytes())
            .unwrap();
    }
    m.nmt(Command::Start, 0);
    for cw in [0x06u16, 0x07, 0x0F, 0x0F] {
        let rpdos = rpdos_for(config, cw, 0, 0);
        m.cycle(&rpdos);
    }
    m
}

/// One RPDO per drive: `cw` and the target (velocity for CSV, torque for CST).
pub fn rpdos_for(config: &Config, cw: u16, velocity: i32, torque: i16) -> Vec<Frame> {
    config
        .canopen
        .drive
        .iter()
        .map(|d| match d.mode {
            DriveMode::Csv => csv_rpdo(d.node_id, cw, velocity),
            DriveMode::Cst => cst_rpdo(d.node_id, cw, torque),
        })
        .collect()
}
