//! PDO reconfiguration end to end over SDO: the master's write sequence through the SDO
//! client, the drive's SDO server on the EDS-built object dictionary, and the abort codes
//! the client sees for a wrong order.

use canopen::od::{NoGuard, ObjectDictionary};
use canopen::pdo::{
    CompiledMapping, MappingEntry, PdoCobId, PdoConfig, PdoId, SdoWrite, TransmissionType,
};
use canopen::sdo::{ClientConfig, ClientEvent, SdoClient, SdoError, SdoServer, ServerConfig};
use canopen::{AbortCode, Instant, NodeId};

struct Bus {
    od: ObjectDictionary,
    server: SdoServer,
    client: SdoClient,
    now: Instant,
}

impl Bus {
    fn new() -> Bus {
        let node = NodeId::new(2).unwrap();
        Bus {
            od: ObjectDictionary::from_eds_str(include_str!("../../../config/drive.eds"), node)
                .unwrap(),
            server: SdoServer::new(node, ServerConfig::default()),
            client: SdoClient::new(node, ClientConfig::default()),
            now: Instant::ZERO,
        }
    }

    /// One download, run to completion; the server's answer.
    fn write(&mut self, w: SdoWrite) -> Result<(), AbortCode> {
        self.client
            .download(self.now, w.index, w.sub, w.data())
            .unwrap();
        for _ in 0..16 {
            while let Some(f) = self.client.poll_transmit() {
                self.server
                    .handle_frame(self.now, &f, &mut self.od.guarded(&mut NoGuard));
            }
            while let Some(f) = self.server.poll_transmit() {
                self.client.handle_frame(self.now, &f);
            }
            while self.server.poll_event().is_some() {}
            if let Some(ev) = self.client.poll_event() {
                return match ev {
                    ClientEvent::Downloaded { .. } => Ok(()),
                    ClientEvent::Failed {
                        error: SdoError::RemoteAbort { code, .. },
                        ..
                    } => Err(code),
                    other => panic!("unexpected {other:?}"),
                };
            }
        }
        panic!("no answer to {w:?}");
    }
}

fn config() -> PdoConfig {
    PdoConfig::new(
        PdoId::tpdo(2),
        PdoCobId::from_raw(0x282),
        TransmissionType::SyncCyclic(2),
    )
    .with_mapping(&[
        MappingEntry::new(0x606C, 0, 32),
        MappingEntry::new(0x6077, 0, 16),
    ])
    .unwrap()
}

#[test]
fn the_standard_sequence_is_accepted_over_sdo() {
    let mut bus = Bus::new();
    let cfg = config();
    for w in cfg.writes() {
        assert_eq!(bus.write(w), Ok(()), "{w:?}");
    }
    let m = CompiledMapping::read(&bus.od, PdoId::tpdo(2)).unwrap();
    assert_eq!(m.entries().collect::<Vec<_>>(), cfg.mapping.to_vec());
    assert_eq!(bus.od.get_u8(0x1801, 2), Ok(2));
}

#[test]
fn wrong_orders_are_aborted_over_sdo() {
    let mut bus = Bus::new();
    let ws: Vec<SdoWrite> = config().writes().collect();
    // Mapping while the PDO exists.
    assert_eq!(bus.write(ws[1]), Err(AbortCode::DeviceState));
    assert_eq!(bus.write(ws[2]), Err(AbortCode::DeviceState));
    // Destroyed, but entries before the count is cleared.
    assert_eq!(bus.write(ws[0]), Ok(()));
    assert_eq!(bus.write(ws[2]), Err(AbortCode::DeviceState));
    // Cleared count: creating the PDO is refused.
    assert_eq!(bus.write(ws[1]), Ok(()));
    assert_eq!(
        bus.write(*ws.last().unwrap()),
        Err(AbortCode::ParameterIncompatible)
    );
    // A non-mappable object.
    assert_eq!(
        bus.write(SdoWrite::u32(0x1A01, 1, 0x6502_0020)),
        Err(AbortCode::CannotMap)
    );
}
