//! `can scan`: which nodes are on the bus, and in which NMT state.
//!
//! Listens for boot-up and heartbeat frames for the given window and, when asked, probes every
//! node ID 1..=127 with an SDO upload of the device type 0x1000 (a node that answers, or
//! aborts, is there even if it sends no heartbeat).
//!
//! [`Scanner`] is the scan as a sans-IO state machine (frames and the time in, frames and the
//! next deadline out); `hilgate can scan` drives it over the tokio socket
//! (`src/cli/can_cmd.rs`). Each node found is an info event.

use canopen::sdo::{ClientConfig, ClientEvent, SdoClient};
use canopen::wire::heartbeat::{HeartbeatRepr, HeartbeatState};
use canopen::{Duration, Frame, Instant, NodeId};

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

/// A scan in progress: listens until its deadline, probing every node ID by SDO when asked.
#[derive(Debug)]
pub struct Scanner {
    seen: Vec<NodeSeen>,
    clients: Vec<SdoClient<8, 1>>,
    deadline: Instant,
}

impl Scanner {
    /// A scan that started at `start` and listens for `window` (probing by SDO when `probe`).
    pub fn new(start: Instant, window: Duration, probe: bool) -> Scanner {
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
        Scanner {
            seen: Vec::new(),
            clients,
            deadline: start + window,
        }
    }

    fn entry(&mut self, node: NodeId) -> usize {
        match self.seen.iter().position(|s| s.node == node) {
            Some(i) => i,
            None => {
                self.seen.push(NodeSeen {
                    node,
                    seen_by: SeenBy::default(),
                    state: None,
                    device_type: None,
                });
                self.seen.len() - 1
            }
        }
    }

    /// The next probe to send.
    pub fn poll_transmit(&mut self) -> Option<Frame> {
        self.clients.iter_mut().find_map(SdoClient::poll_transmit)
    }

    /// A frame received at `at`: a boot-up, a heartbeat, or a probe's answer.
    pub fn handle_frame(&mut self, at: Instant, frame: &Frame) {
        if let Ok(hb) = HeartbeatRepr::parse(frame) {
            let i = self.entry(hb.node);
            let by = &mut self.seen[i].seen_by;
            let first = !(by.boot_up || by.heartbeat || by.sdo);
            if hb.state == HeartbeatState::BootUp {
                by.boot_up = true;
            } else {
                by.heartbeat = true;
                self.seen[i].state = Some(hb.state);
            }
            if first {
                tracing::info!(node = hb.node.get(), state = ?hb.state, "node heard");
            }
        }
        for c in &mut self.clients {
            if c.handle_frame(at, frame) {
                break;
            }
        }
        self.take_events();
    }

    /// The time is `now` (a deadline passed, or none did: harmless).
    pub fn handle_timeout(&mut self, now: Instant) {
        for c in &mut self.clients {
            c.handle_timeout(now);
        }
        self.take_events();
    }

    fn take_events(&mut self) {
        for k in 0..self.clients.len() {
            while let Some(ev) = self.clients[k].poll_event() {
                let node = self.clients[k].node();
                let i = self.entry(node);
                match ev {
                    ClientEvent::Uploaded { data, .. } => {
                        self.seen[i].seen_by.sdo = true;
                        if data.len() == 4 {
                            let dt = u32::from_le_bytes([data[0], data[1], data[2], data[3]]);
                            self.seen[i].device_type = Some(dt);
                        }
                        tracing::info!(
                            node = node.get(),
                            device_type = self.seen[i].device_type,
                            "node answered the SDO probe"
                        );
                    }
                    // A timeout means nobody is there; an abort means somebody is.
                    ClientEvent::Failed { error, .. } => {
                        let by = self.seen[i].seen_by;
                        if matches!(error, canopen::sdo::SdoError::Timeout { .. }) {
                            if !(by.boot_up || by.heartbeat) {
                                self.seen.remove(i);
                            }
                        } else {
                            self.seen[i].seen_by.sdo = true;
                            tracing::info!(node = node.get(), error = %error, "node aborted the SDO probe");
                        }
                    }
                    ClientEvent::Downloaded { .. } => {}
                }
            }
        }
    }

    /// When to call [`handle_timeout`](Self::handle_timeout) next (the window's end at the
    /// latest).
    pub fn poll_timeout(&self) -> Instant {
        self.clients
            .iter()
            .filter_map(SdoClient::poll_timeout)
            .fold(self.deadline, Instant::min)
    }

    /// Whether the scan is over at `now`: the window has passed and every probe ended.
    pub fn is_done(&self, now: Instant) -> bool {
        now >= self.deadline && self.clients.iter().all(SdoClient::is_idle)
    }

    /// The nodes seen, by node ID.
    pub fn finish(mut self) -> Vec<NodeSeen> {
        self.seen.sort_by_key(|s| s.node);
        tracing::info!(nodes = self.seen.len(), "scan done");
        self.seen
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use canopen::wire::heartbeat::HeartbeatRepr;

    fn at(ms: u64) -> Instant {
        Instant::ZERO + Duration::from_millis(ms)
    }

    #[test]
    fn heartbeats_and_probe_answers_find_nodes_and_timeouts_drop_the_silent() {
        let mut s = Scanner::new(at(0), Duration::from_millis(100), true);
        let mut probes = Vec::new();
        while let Some(f) = s.poll_transmit() {
            probes.push(f);
        }
        assert_eq!(probes.len(), 127, "one upload of 0x1000 per node ID");
        assert_eq!(probes[0].id().raw(), 0x601);
        assert_eq!(&probes[0].data()[..4], &[0x40, 0x00, 0x10, 0x00]);
        let n = |id| NodeId::new(id).unwrap();
        s.handle_frame(
            at(5),
            &HeartbeatRepr {
                node: n(3),
                state: HeartbeatState::BootUp,
            }
            .emit(),
        );
        s.handle_frame(
            at(6),
            &HeartbeatRepr {
                node: n(3),
                state: HeartbeatState::PreOperational,
            }
            .emit(),
        );
        // Node 10 answers the probe: expedited upload of 4 bytes, 0x00020192.
        let answer = Frame::new(
            canopen::CanId::standard(0x58A).unwrap(),
            &[0x43, 0x00, 0x10, 0x00, 0x92, 0x01, 0x02, 0x00],
        )
        .unwrap();
        s.handle_frame(at(7), &answer);
        assert!(!s.is_done(at(50)));
        assert!(s.poll_timeout() <= at(100));
        s.handle_timeout(at(100));
        assert!(s.is_done(at(100)));
        let seen = s.finish();
        let ids: Vec<u8> = seen.iter().map(|x| x.node.get()).collect();
        assert_eq!(ids, [3, 10], "{seen:?}");
        assert!(seen[0].seen_by.boot_up && seen[0].seen_by.heartbeat && !seen[0].seen_by.sdo);
        assert_eq!(seen[0].state, Some(HeartbeatState::PreOperational));
        assert!(seen[1].seen_by.sdo);
        assert_eq!(seen[1].device_type, Some(0x0002_0192));
    }

    #[test]
    fn listening_only_sends_nothing_and_ends_at_the_window() {
        let mut s = Scanner::new(at(0), Duration::from_millis(30), false);
        assert!(s.poll_transmit().is_none());
        assert_eq!(s.poll_timeout(), at(30));
        assert!(!s.is_done(at(29)));
        assert!(s.is_done(at(30)));
        assert!(s.finish().is_empty());
    }
}
