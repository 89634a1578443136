//! Each service's frames and events moved into the node's queues, in a fixed order (NMT,
//! SDO, EMCY, TPDOs), and the node's reactions to the services' events.

use super::{CanopenNode, NodeEvent, ResetKind, TxKind, WriteSource};
use crate::heartbeat::HeartbeatEvent;
use crate::nmt::{NmtSlaveEvent, NmtState};
use crate::pdo::{PdoEvent, PdoId, TransmissionType};
use crate::sdo::ServerEvent;
use crate::{CanId, Instant};

impl CanopenNode {
    /// Move every service's frames into the transmit queue, in a fixed order.
    pub(super) fn pump(&mut self, now: Instant) {
        while let Some(f) = self.nmt.poll_transmit() {
            let boot_up = f.data().first() == Some(&0);
            if boot_up {
                self.push_tx(TxKind::BootUp, f);
            } else if !self.heartbeat_muted {
                self.push_tx(TxKind::Heartbeat, f);
            }
        }
        while let Some(f) = self.sdo.poll_transmit() {
            self.push_tx(TxKind::Sdo, f);
        }
        while let Some(f) = self.emcy.poll_transmit() {
            if self.may_send_emcy() {
                self.push_tx(TxKind::Emcy, f);
            }
        }
        let sync_ids = self.sync_tpdo_ids();
        while let Some(f) = self.pdo.poll_transmit(now, &self.od) {
            let sync = sync_ids.contains(&Some(f.id()));
            self.push_tx(TxKind::Tpdo { sync }, f);
        }
        self.drain_pdo(now);
    }

    /// The CAN-IDs of the active synchronous TPDOs 1..=4.
    fn sync_tpdo_ids(&self) -> [Option<CanId>; 4] {
        [1u16, 2, 3, 4].map(|n| {
            let params = self.pdo.params(PdoId::tpdo(n))?;
            if params.transmission_type.is_synchronous()
                || params.transmission_type == TransmissionType::SyncRtr
            {
                params.cob_id.can_id()
            } else {
                None
            }
        })
    }

    pub(super) fn drain_nmt(&mut self, now: Instant) {
        while let Some(e) = self.nmt.poll_event() {
            match e {
                NmtSlaveEvent::StateChanged { from, to } => {
                    self.pdo
                        .set_operational(to == NmtState::Operational, &self.od);
                    if to == NmtState::Operational {
                        self.rpdos_since_sync = 0;
                    }
                    self.push_event(NodeEvent::NmtChanged { from, to });
                }
                NmtSlaveEvent::ResetNode => {
                    self.od.reset_application();
                    self.od.reset_communication();
                    self.restart(now, ResetKind::Node);
                }
                NmtSlaveEvent::ResetCommunication => {
                    self.od.reset_communication();
                    self.restart(now, ResetKind::Communication);
                }
            }
        }
    }

    pub(super) fn drain_sdo(&mut self, now: Instant) {
        while let Some(e) = self.sdo.poll_event() {
            match e {
                ServerEvent::Downloaded { index, sub, .. } => {
                    self.on_written(now, index, sub, WriteSource::Sdo);
                }
                ServerEvent::Aborted {
                    index,
                    sub,
                    code,
                    origin,
                } => self.push_event(NodeEvent::SdoAborted {
                    index,
                    sub,
                    code,
                    origin,
                }),
                ServerEvent::Uploaded { .. } => {}
            }
        }
    }

    pub(super) fn drain_pdo(&mut self, now: Instant) {
        while let Some(e) = self.pdo.poll_event() {
            match e {
                PdoEvent::RpdoWritten {
                    pdo,
                    written,
                    at_sync,
                    ..
                } => {
                    self.rpdos_since_sync += 1;
                    let mut objects = [(0u16, 0u8); crate::pdo::MAX_MAPPED];
                    let mut n = 0;
                    for (index, sub) in self.pdo.rpdo_objects(pdo, written) {
                        if n < objects.len() {
                            objects[n] = (index, sub);
                            n += 1;
                        }
                    }
                    for &(index, sub) in &objects[..n] {
                        self.on_written(now, index, sub, WriteSource::Rpdo { at_sync });
                    }
                }
                PdoEvent::RpdoLength {
                    pdo,
                    expected,
                    received,
                } => {
                    if let Some(code) = e.emcy_code() {
                        self.signal_pdo_emcy(now, code);
                    }
                    self.push_event(NodeEvent::PdoLength {
                        pdo,
                        expected,
                        received,
                    });
                }
                PdoEvent::RpdoTimeout { pdo } => {
                    if let Some(code) = e.emcy_code() {
                        self.signal_pdo_emcy(now, code);
                    }
                    self.push_event(NodeEvent::RpdoTimeout { pdo });
                }
                PdoEvent::Misconfigured { pdo, error } => {
                    self.push_event(NodeEvent::PdoMisconfigured { pdo, error });
                }
            }
        }
    }

    pub(super) fn drain_heartbeats(&mut self, now: Instant) {
        while let Some(e) = self.heartbeats.poll_event() {
            match e {
                HeartbeatEvent::TimedOut { node, timeout, .. } => {
                    let mut data = [0u8; 5];
                    data[0] = node.get();
                    self.signal_emcy(now, 0x8130, data);
                    self.push_event(NodeEvent::HeartbeatLost { node, timeout });
                }
                HeartbeatEvent::Resumed { node, .. } => {
                    self.clear_error(now, Some(0x8130));
                    self.push_event(NodeEvent::HeartbeatResumed { node });
                }
                HeartbeatEvent::Started { .. } | HeartbeatEvent::BootTimeout { .. } => {}
            }
        }
    }
}
