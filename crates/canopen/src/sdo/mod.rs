//! Service data objects (CiA 301, 7.2.4): the SDO client (master side) and server (device
//! side) as sans-IO state machines.
//!
//! - [`SdoServer`] answers on 0x580 + node the requests it gets on 0x600 + node, reading and
//!   writing through an [`ObjectAccess`](crate::ObjectAccess) passed into each
//!   [`handle_frame`](SdoServer::handle_frame) call, so the object dictionary stays owned by the
//!   device.
//! - [`SdoClient`] talks to one server node: it queues [`upload`](SdoClient::upload) and
//!   [`download`](SdoClient::download) requests, runs one transfer at a time with per-request
//!   timeout and retries, and reports each result as a [`ClientEvent`] carrying the request's
//!   [`RequestId`].
//!
//! Both support the expedited (up to 4 bytes in the initiate frame), segmented (7 bytes per
//! segment, toggle bit) and block (up to 127 segments per sub-block, CRC-16 [`crc`]) protocols.
//! Frame formats live in [`crate::wire::sdo`].
//!
//! Both follow the crate's method kinds and poll order (see the crate docs): `handle_frame` /
//! `handle_timeout` in; `poll_transmit`, `poll_timeout`, `poll_event` out, polled in that order
//! after every input until they return `None`. Neither allocates: every buffer is a const-generic
//! capacity fixed at construction.
//!
//! ```
//! use canopen::sdo::{ClientConfig, ClientEvent, SdoClient, SdoServer, ServerConfig};
//! use canopen::{AbortCode, Instant, NodeId, ObjectAccess};
//!
//! /// A device with one object: 0x1017 producer heartbeat time.
//! struct Od(u16);
//!
//! impl ObjectAccess for Od {
//!     fn read(&mut self, index: u16, sub: u8, buf: &mut [u8]) -> Result<usize, AbortCode> {
//!         if (index, sub) != (0x1017, 0) {
//!             return Err(AbortCode::NoObject);
//!         }
//!         buf[..2].copy_from_slice(&self.0.to_le_bytes());
//!         Ok(2)
//!     }
//!     fn write(&mut self, _: u16, _: u8, data: &[u8]) -> Result<(), AbortCode> {
//!         self.0 = u16::from_le_bytes(data.try_into().map_err(|_| AbortCode::LengthMismatch)?);
//!         Ok(())
//!     }
//! }
//!
//! let node = NodeId::new(5).unwrap();
//! let mut client: SdoClient = SdoClient::new(node, ClientConfig::default());
//! let mut server: SdoServer = SdoServer::new(node, ServerConfig::default());
//! let mut od = Od(100);
//! let now = Instant::ZERO;
//!
//! let id = client.upload(now, 0x1017, 0).unwrap();
//! // The shell moves frames (here directly) and arms one timer from `poll_timeout`.
//! while let Some(request) = client.poll_transmit() {
//!     server.handle_frame(now, &request, &mut od);
//!     while let Some(response) = server.poll_transmit() {
//!         client.handle_frame(now, &response);
//!     }
//! }
//! match client.poll_event() {
//!     Some(ClientEvent::Uploaded { id: done, data, .. }) => {
//!         assert_eq!(done, id);
//!         assert_eq!(&data[..], &100u16.to_le_bytes());
//!     }
//!     other => panic!("{other:?}"),
//! }
//! ```

pub mod client;
pub mod crc;
pub mod server;

pub use client::{ClientConfig, ClientEvent, RequestError, RequestId, RequestOptions, SdoClient};
pub use server::{AbortOrigin, SdoServer, ServerConfig, ServerEvent};

use crate::abort::AbortCode;
use crate::node::NodeId;
use crate::wire::sdo::SEGMENT_LEN;

/// Why an SDO request failed (client side). Every variant names the server node and the
/// object (`index:sub`) of the request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum SdoError {
    /// The server aborted the transfer with `code` (an object dictionary refusal such as
    /// [`AbortCode::NoObject`] or [`AbortCode::ReadOnly`], or a protocol error it detected).
    #[error("{node}: SDO {index:04X}:{sub:02X} aborted by the server: {code}")]
    RemoteAbort {
        node: NodeId,
        index: u16,
        sub: u8,
        code: AbortCode,
    },
    /// No answer within the timeout, on each of `attempts` attempts (1 + retries). The client
    /// sent an abort with [`AbortCode::Timeout`] each time. Check that the node is powered and
    /// on the bus, and its node ID; raise the timeout for slow objects (e.g. store parameters).
    #[error("{node}: SDO {index:04X}:{sub:02X} timed out after {attempts} attempt(s)")]
    Timeout {
        node: NodeId,
        index: u16,
        sub: u8,
        attempts: u8,
    },
    /// The server broke the protocol (wrong command, toggle bit, sequence number, block size,
    /// CRC, length, or a value larger than the client's buffer); the client sent an abort with
    /// `code` and gave up on the request (no retry).
    #[error("{node}: SDO {index:04X}:{sub:02X} protocol error, aborted with {code}")]
    Protocol {
        node: NodeId,
        index: u16,
        sub: u8,
        code: AbortCode,
    },
}

impl SdoError {
    /// The abort code sent or received, [`AbortCode::Timeout`] for a timeout.
    pub const fn abort_code(&self) -> AbortCode {
        match *self {
            SdoError::RemoteAbort { code, .. } | SdoError::Protocol { code, .. } => code,
            SdoError::Timeout { .. } => AbortCode::Timeout,
        }
    }

    /// The object of the failed request.
    pub const fn object(&self) -> (u16, u8) {
        match *self {
            SdoError::RemoteAbort { index, sub, .. }
            | SdoError::Timeout { index, sub, .. }
            | SdoError::Protocol { index, sub, .. } => (index, sub),
        }
    }
}

/// The object a transfer is about ("multiplexer" in CiA 301).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub(crate) struct Mux {
    pub(crate) index: u16,
    pub(crate) sub: u8,
}

/// Segments a value of `len` bytes takes in a block transfer (at least one, even when empty).
pub(crate) const fn block_segments(len: usize) -> usize {
    if len == 0 {
        1
    } else {
        len.div_ceil(SEGMENT_LEN)
    }
}

/// Segment `k` (0-based) of `data`: up to 7 bytes.
pub(crate) fn segment_of(data: &[u8], k: usize) -> &[u8] {
    let start = (k * SEGMENT_LEN).min(data.len());
    let end = (start + SEGMENT_LEN).min(data.len());
    &data[start..end]
}

/// Unused bytes (`n`) of the last segment of a `len`-byte block transfer.
pub(crate) const fn last_unused(len: usize) -> u8 {
    (block_segments(len) * SEGMENT_LEN - len) as u8
}

/// Compare a received length with the indicated size.
pub(crate) fn check_size(size: Option<u32>, got: usize) -> Result<(), AbortCode> {
    match size {
        Some(s) if (got as u64) > u64::from(s) => Err(AbortCode::LengthTooHigh),
        Some(s) if (got as u64) < u64::from(s) => Err(AbortCode::LengthTooLow),
        _ => Ok(()),
    }
}

/// `Err(LengthTooHigh)` once more bytes arrived than were indicated.
pub(crate) fn check_not_above(size: Option<u32>, got: usize) -> Result<(), AbortCode> {
    match size {
        Some(s) if (got as u64) > u64::from(s) => Err(AbortCode::LengthTooHigh),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_arithmetic() {
        assert_eq!(block_segments(0), 1);
        assert_eq!(block_segments(7), 1);
        assert_eq!(block_segments(8), 2);
        assert_eq!(last_unused(0), 7);
        assert_eq!(last_unused(7), 0);
        assert_eq!(last_unused(8), 6);
        assert_eq!(segment_of(&[1, 2, 3, 4, 5, 6, 7, 8, 9], 1), &[8, 9]);
        assert_eq!(segment_of(&[], 0), &[] as &[u8]);
        assert_eq!(check_size(Some(3), 4), Err(AbortCode::LengthTooHigh));
        assert_eq!(check_size(Some(3), 2), Err(AbortCode::LengthTooLow));
        assert_eq!(check_size(None, 2), Ok(()));
    }

    #[test]
    fn error_display_and_fields() {
        let node = NodeId::new(5).unwrap();
        let e = SdoError::Timeout {
            node,
            index: 0x1008,
            sub: 0,
            attempts: 3,
        };
        assert_eq!(e.to_string(), "5: SDO 1008:00 timed out after 3 attempt(s)");
        assert_eq!(e.abort_code(), AbortCode::Timeout);
        let e = SdoError::RemoteAbort {
            node,
            index: 0x6040,
            sub: 0,
            code: AbortCode::ReadOnly,
        };
        assert_eq!(e.object(), (0x6040, 0));
        assert!(e.to_string().contains("0x06010002"));
    }
}
