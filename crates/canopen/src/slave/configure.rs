//! The services configured from the communication objects: at boot from the whole
//! dictionary, after a network write from the object written.

use super::{CanopenNode, NodeEvent, WriteSource};
use crate::heartbeat::HeartbeatConsumer;
use crate::sync::SyncConsumerConfig;
use crate::{CanId, Duration, Instant};

impl CanopenNode {
    /// Read the communication objects into the services (at boot).
    pub(super) fn configure_from_od(&mut self, now: Instant) {
        let period = self.od.get_u16(0x1017, 0).unwrap_or(0);
        self.nmt
            .set_heartbeat_period(now, Duration::from_millis(u64::from(period)));
        self.configure_sync();
        self.configure_heartbeat_consumer();
        if let Ok(inhibit) = self.od.get_u16(0x1015, 0) {
            self.emcy.set_inhibit_100us(inhibit);
        }
        self.emcy_enabled = self
            .od
            .get_u32(0x1014, 0)
            .map_or(true, |v| v & (1 << 31) == 0);
    }

    pub(super) fn configure_sync(&mut self) {
        let cob = self.od.get_u32(0x1005, 0).unwrap_or(0x80);
        let micros = |index| {
            let v = self.od.get_u32(index, 0).unwrap_or(0);
            (v != 0).then(|| Duration::from_micros(u64::from(v)))
        };
        let config = SyncConsumerConfig {
            cob_id: CanId::std((cob & 0x7FF) as u16),
            period: micros(0x1006),
            window: micros(0x1007),
            overflow: self.od.get_u8(0x1019, 0).unwrap_or(0),
        };
        if self.sync.reconfigure(config).is_err() {
            // A counter overflow the consumer refuses (the OD's range allows it): no counter.
            let _ = self.sync.reconfigure(SyncConsumerConfig {
                overflow: 0,
                ..config
            });
        }
    }

    pub(super) fn configure_heartbeat_consumer(&mut self) {
        self.heartbeats = HeartbeatConsumer::new();
        let count = self.od.get_u8(0x1016, 0).unwrap_or(0);
        for sub in 1..=count {
            if let Ok(raw) = self.od.get_u32(0x1016, sub) {
                let _ = self.heartbeats.monitor_entry(raw);
            }
        }
    }

    pub(super) fn on_written(&mut self, now: Instant, index: u16, sub: u8, source: WriteSource) {
        match index {
            0x1017 => {
                let ms = self.od.get_u16(0x1017, 0).unwrap_or(0);
                self.nmt
                    .set_heartbeat_period(now, Duration::from_millis(u64::from(ms)));
            }
            0x1016 => self.configure_heartbeat_consumer(),
            0x1005 | 0x1006 | 0x1007 | 0x1019 => self.configure_sync(),
            0x1015 => {
                if let Ok(v) = self.od.get_u16(0x1015, 0) {
                    self.emcy.set_inhibit_100us(v);
                }
            }
            0x1014 => {
                self.emcy_enabled = self
                    .od
                    .get_u32(0x1014, 0)
                    .map_or(true, |v| v & (1 << 31) == 0);
            }
            _ => {}
        }
        self.push_event(NodeEvent::Written { index, sub, source });
    }
}
