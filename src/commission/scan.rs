//! `can scan`: which nodes are on the bus, and in which NMT state.
//!
//! Listens for boot-up and heartbeat frames for the given window and, when asked, probes every
//! node ID 1..=127 with an SDO upload of the device type 0x1000 (a node that answers, or
//! aborts, is there even if it sends no heartbeat).

use canbus::{Bus, BusError};
use canopen::sdo::{ClientConfig, ClientEvent, SdoClient};
use canopen::wire::heartbeat::{HeartbeatRepr, HeartbeatState};
use canopen::{Duration, NodeId};

/// How a node made itself known.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeenBy {
    pub boot_up: bool,
    pub heartbeat: bool,
    pub sdo: bool,
}

/// One node found by [`scan`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeSeen {
    pub node: NodeId,
    pub seen_by: SeenBy,
    /// The NMT state of its last heartbeat.
    pub state: Option<HeartbeatState>,
    /// 0x1000 when the SDO probe read it.
    pub device_type: Option<u32>,
}

/// Listens for `window` (probing by SDO when `probe`) and returns the nodes seen, by node ID.
pub fn scan<B: Bus>(bus: &mut B, window: Duration, probe: bool) -> Result<Vec<NodeSeen>, BusError> {
    let mut seen: Vec<NodeSeen> = Vec::new();
    let entry = |seen: &mut Vec<NodeSeen>, node: NodeId| -> usize {
        match seen.iter().position(|s| s.node == node) {
            Some(i) => i,
            None => {
                seen.push(NodeSeen {
                    node,
                    seen_by: SeenBy::default(),
                    state: None,
                    device_type: None,
                });
                seen.len() - 1
            }
        }
    };
    let start = bus.now();
    let deadline = start + window;
    let config = ClientConfig {
        timeout: window,
        retries: 0,
        ..ClientConfig::default()
    };
    let mut clients: Vec<SdoClient<8, 1>> = if probe {
        (1..=127)
            .filter_map(NodeId::new)
            .map(|n| SdoClient::new(n, config))
            .collect()
    } else {
        Vec::new()
    };
    for c in &mut clients {
        // A fresh client with capacity 1 always accepts its first request.
        let _ = c.upload(start, 0x1000, 0);
    }
    loop {
        for c in &mut clients {
            while let Some(f) = c.poll_transmit() {
                bus.send(&f)?;
            }
            while let Some(ev) = c.poll_event() {
                let i = entry(&mut seen, c.node());
                match ev {
                    ClientEvent::Uploaded { data, .. } => {
                        seen[i].seen_by.sdo = true;
                        if data.len() == 4 {
                            seen[i].device_type =
                                Some(u32::from_le_bytes([data[0], data[1], data[2], data[3]]));
                        }
                    }
                    // A timeout means nobody is there; an abort means somebody is.
                    ClientEvent::Failed { error, .. } => {
                        let by = seen[i].seen_by;
                        if matches!(error, canopen::sdo::SdoError::Timeout { .. }) {
                            if !(by.boot_up || by.heartbeat) {
                                seen.remove(i);
                            }
                        } else {
                            seen[i].seen_by.sdo = true;
                        }
                    }
                    ClientEvent::Downloaded { .. } => {}
                }
            }
        }
        let now = bus.now();
        if now >= deadline && clients.iter().all(|c| c.is_idle()) {
            break;
        }
        let wait = deadline
            .saturating_duration_since(now)
            .max(Duration::from_millis(1));
        match bus.recv(Some(wait))? {
            Some(r) => {
                if let Ok(hb) = HeartbeatRepr::parse(&r.frame) {
                    let i = entry(&mut seen, hb.node);
                    if hb.state == HeartbeatState::BootUp {
                        seen[i].seen_by.boot_up = true;
                    } else {
                        seen[i].seen_by.heartbeat = true;
                        seen[i].state = Some(hb.state);
                    }
                }
                for c in &mut clients {
                    if c.handle_frame(r.at, &r.frame) {
                        break;
                    }
                }
            }
            None => {
                let now = bus.now();
                for c in &mut clients {
                    c.handle_timeout(now);
                }
            }
        }
    }
    seen.sort_by_key(|s| s.node);
    Ok(seen)
}
