//! The SDO server: the device side of CiA 301 SDO (7.2.4.3).

use core::fmt;

use heapless::{Deque, Vec};

use super::crc::crc16;
use super::{Mux, block_segments, check_not_above, check_size, last_unused, segment_of};
use crate::abort::AbortCode;
use crate::access::ObjectAccess;
use crate::frame::{CanId, Frame};
use crate::node::{NodeId, cob};
use crate::time::{Duration, Instant};
use crate::wire::sdo::{
    self as wire, Abort, BlockSegment, ClientRepr, InitiateData, MAX_BLOCK_SIZE, Packet,
    SEGMENT_LEN, Segment, ServerRepr,
};

/// Settings of an [`SdoServer`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServerConfig {
    /// How long the server waits for the client's next frame in a segmented or block transfer
    /// before it aborts the transfer with [`AbortCode::Timeout`]. Default 1 s.
    pub timeout: Duration,
    /// Segments per sub-block the server asks for in block downloads, 1..=127 (clamped).
    /// Default 127.
    pub block_size: u8,
    /// Whether the server offers a CRC in block transfers (used when the client offers it too).
    /// Default `true`.
    pub crc: bool,
}

impl Default for ServerConfig {
    fn default() -> Self {
        ServerConfig {
            timeout: Duration::from_millis(1000),
            block_size: MAX_BLOCK_SIZE,
            crc: true,
        }
    }
}

/// Which end aborted a transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AbortOrigin {
    /// This state machine sent the abort.
    Local,
    /// The peer sent the abort.
    Remote,
}

/// What an [`SdoServer`] reports to the device application.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ServerEvent {
    /// A download completed: `len` bytes were written to `index:sub` through the
    /// [`ObjectAccess`] (the application may react to the new value).
    Downloaded { index: u16, sub: u8, len: usize },
    /// An upload of `len` bytes from `index:sub` completed.
    Uploaded { index: u16, sub: u8, len: usize },
    /// A transfer ended with an abort, sent by this server or by the client. Includes refusals
    /// by the object dictionary (e.g. [`AbortCode::ReadOnly`]) and answers to stray frames.
    Aborted {
        index: u16,
        sub: u8,
        code: AbortCode,
        origin: AbortOrigin,
    },
}

/// Where the server is in a transfer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    /// No transfer; expecting an initiate request.
    Idle,
    /// Segmented download: expecting the download segment with toggle bit `toggle`; the
    /// segments so far are in the buffer.
    Download {
        mux: Mux,
        size: Option<u32>,
        toggle: bool,
    },
    /// Segmented upload: the value is in the buffer and `pos` bytes of it are sent; expecting
    /// the upload segment request with toggle bit `toggle`.
    Upload { mux: Mux, pos: usize, toggle: bool },
    /// Block download, inside a sub-block: `ackseq` is the last sequence number received in
    /// order in this sub-block. The final segment (`c = 1`) is kept apart in `last` until the
    /// end request says how many of its bytes are data.
    BlockDownload {
        mux: Mux,
        size: Option<u32>,
        crc: bool,
        ackseq: u8,
        last: Option<[u8; 7]>,
    },
    /// Block download: every segment is acknowledged; expecting the end request.
    BlockDownloadEnd {
        mux: Mux,
        size: Option<u32>,
        crc: bool,
        last: [u8; 7],
    },
    /// Block upload initiated (value in the buffer); expecting the start request.
    BlockUploadStart { mux: Mux, crc: bool, blksize: u8 },
    /// Block upload, in a sub-block: `acked` segments of the value are acknowledged; this
    /// sub-block has `count` segments, of which `next - 1` are sent (the rest come out of
    /// [`SdoServer::poll_transmit`]); then expecting the client's acknowledge.
    BlockUpload {
        mux: Mux,
        crc: bool,
        acked: usize,
        next: u8,
        count: u8,
    },
    /// Block upload: end request sent; expecting the client's end response.
    BlockUploadEnd { mux: Mux },
}

impl State {
    fn mux(&self) -> Option<Mux> {
        match *self {
            State::Idle => None,
            State::Download { mux, .. }
            | State::Upload { mux, .. }
            | State::BlockDownload { mux, .. }
            | State::BlockDownloadEnd { mux, .. }
            | State::BlockUploadStart { mux, .. }
            | State::BlockUpload { mux, .. }
            | State::BlockUploadEnd { mux } => Some(mux),
        }
    }
}

/// The device side of SDO: answers requests on COB-ID 0x600 + node on 0x580 + node.
///
/// A sans-IO state machine (see the crate docs); one transfer at a time. Methods by kind:
///
/// - **inputs**: [`handle_frame`](Self::handle_frame)`(now, &frame, &mut od)` with every frame
///   received (it returns `false` for frames not on this server's COB-ID) and
///   [`handle_timeout`](Self::handle_timeout)`(now)` when the deadline from `poll_timeout`
///   passes;
/// - **mutators**: [`reset`](Self::reset);
/// - **outputs**, polled in this order after every input, each until `None`:
///   [`poll_transmit`](Self::poll_transmit), [`poll_timeout`](Self::poll_timeout),
///   [`poll_event`](Self::poll_event);
/// - **getters**: [`node`](Self::node), [`is_idle`](Self::is_idle), ...
///
/// The object dictionary is not owned: each `handle_frame` borrows an [`ObjectAccess`]. Reads
/// happen at the initiate request (the whole value is copied into the transfer buffer), writes
/// once the whole value is received (nothing is written for an aborted download).
///
/// `N` is the capacity of the transfer buffer, the largest value the server moves. A download
/// announcing more, or sending more, is aborted with [`AbortCode::OutOfMemory`]; an object
/// longer than `N` should be refused by the `ObjectAccess` with the same code.
///
/// Behaviour the standard leaves open:
/// - a new initiate request replaces a transfer in progress (the client gave up on it, e.g.
///   after its abort frame was lost); inside a block-download sub-block every frame but an
///   abort is a segment, so there it cannot be recognised;
/// - inside a sub-block, a segment out of sequence (one was lost) is ignored and the block
///   acknowledge reports the last one received in order, so the client repeats from there;
///   in block transfers only progress (a segment received in sequence, an acknowledge of at
///   least one segment) re-arms the timeout, so two confused ends cannot keep each other alive;
///   sequence number 0 or above the block size is aborted with
///   [`AbortCode::InvalidSequence`];
/// - frames with a DLC other than 8, and remote frames, are ignored;
/// - a block upload whose value is at most the client's protocol switch threshold is answered
///   as an expedited or segmented upload.
pub struct SdoServer<const N: usize = 1024> {
    node: NodeId,
    config: ServerConfig,
    state: State,
    /// The value being transferred.
    buf: Vec<u8, N>,
    deadline: Option<Instant>,
    tx: Deque<Frame, 2>,
    events: Deque<ServerEvent, 4>,
    dropped_events: u32,
}

impl<const N: usize> fmt::Debug for SdoServer<N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SdoServer")
            .field("node", &self.node)
            .field("capacity", &N)
            .field("state", &self.state)
            .field("buffered", &self.buf.len())
            .field("deadline", &self.deadline)
            .finish_non_exhaustive()
    }
}

impl<const N: usize> SdoServer<N> {
    /// A server for `node`, idle.
    pub fn new(node: NodeId, config: ServerConfig) -> Self {
        const { assert!(N <= u32::MAX as usize, "SDO sizes are 32-bit") };
        SdoServer {
            node,
            config,
            state: State::Idle,
            buf: Vec::new(),
            deadline: None,
            tx: Deque::new(),
            events: Deque::new(),
            dropped_events: 0,
        }
    }

    // ---- getters ----

    pub fn node(&self) -> NodeId {
        self.node
    }

    pub fn config(&self) -> &ServerConfig {
        &self.config
    }

    /// The COB-ID the server listens on: 0x600 + node.
    pub fn rx_id(&self) -> CanId {
        CanId::std(cob::SDO_RX_BASE + self.node.get() as u16)
    }

    /// The COB-ID the server answers on: 0x580 + node.
    pub fn tx_id(&self) -> CanId {
        CanId::std(cob::SDO_TX_BASE + self.node.get() as u16)
    }

    /// No transfer in progress.
    pub fn is_idle(&self) -> bool {
        self.state == State::Idle
    }

    /// Events dropped because the queue (4) was full: poll events after every input.
    pub fn dropped_events(&self) -> u32 {
        self.dropped_events
    }

    // ---- mutators ----

    /// Drop any transfer in progress without sending anything (NMT reset communication).
    pub fn reset(&mut self) {
        self.idle();
        self.tx.clear();
    }

    // ---- inputs ----

    /// Feed a received frame. Returns `false` (and does nothing) unless it is on this server's
    /// COB-ID 0x600 + node; frames on it are consumed even when ignored.
    pub fn handle_frame(
        &mut self,
        now: Instant,
        frame: &Frame,
        od: &mut impl ObjectAccess,
    ) -> bool {
        if frame.id() != self.rx_id() {
            return false;
        }
        let Ok(data) = wire::frame_bytes(frame) else {
            return true;
        };
        if matches!(self.state, State::BlockDownload { .. }) && !wire::is_abort(data) {
            self.on_block_segment(now, data);
            return true;
        }
        match ClientRepr::parse_bytes(data) {
            Ok(repr) => self.on_request(now, repr, od),
            Err(e) => {
                let mux = self.state.mux().unwrap_or_else(|| frame_mux(data));
                if let Some(code) = e.abort_code() {
                    self.abort(mux, code);
                }
            }
        }
        true
    }

    /// Abort a stalled transfer with [`AbortCode::Timeout`] once its deadline has passed.
    pub fn handle_timeout(&mut self, now: Instant) {
        if let (Some(deadline), Some(mux)) = (self.deadline, self.state.mux())
            && now >= deadline
        {
            self.abort(mux, AbortCode::Timeout);
        }
    }

    // ---- outputs ----

    /// The next frame to send (on 0x580 + node). Block-upload segments are generated here, one
    /// per call.
    pub fn poll_transmit(&mut self) -> Option<Frame> {
        if let Some(frame) = self.tx.pop_front() {
            return Some(frame);
        }
        let tx_id = self.tx_id();
        if let State::BlockUpload {
            acked, next, count, ..
        } = &mut self.state
            && *next <= *count
        {
            let k = *acked + usize::from(*next) - 1;
            let last = k + 1 == block_segments(self.buf.len());
            let seg = BlockSegment::new(*next, segment_of(&self.buf, k), last);
            *next += 1;
            return Some(seg.emit_with_cob_id(tx_id));
        }
        None
    }

    /// When [`handle_timeout`](Self::handle_timeout) must be called next: the deadline of the
    /// transfer in progress, if any.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.deadline
    }

    /// The next event for the application.
    pub fn poll_event(&mut self) -> Option<ServerEvent> {
        self.events.pop_front()
    }

    // ---- internals ----

    fn block_size(&self) -> u8 {
        self.config.block_size.clamp(1, MAX_BLOCK_SIZE)
    }

    fn idle(&mut self) {
        self.state = State::Idle;
        self.deadline = None;
    }

    fn arm(&mut self, now: Instant) {
        self.deadline = Some(now + self.config.timeout);
    }

    fn send(&mut self, repr: ServerRepr) {
        let frame = repr.emit_with_cob_id(self.tx_id());
        if self.tx.is_full() {
            self.tx.pop_front();
        }
        let _ = self.tx.push_back(frame);
    }

    fn event(&mut self, event: ServerEvent) {
        if self.events.is_full() {
            self.events.pop_front();
            self.dropped_events = self.dropped_events.saturating_add(1);
        }
        let _ = self.events.push_back(event);
    }

    /// Send an abort for `mux`, report it, and go idle.
    fn abort(&mut self, mux: Mux, code: AbortCode) {
        self.send(ServerRepr::Abort(Abort {
            index: mux.index,
            sub: mux.sub,
            code,
        }));
        self.event(ServerEvent::Aborted {
            index: mux.index,
            sub: mux.sub,
            code,
            origin: AbortOrigin::Local,
        });
        self.idle();
    }

    fn done(&mut self, event: ServerEvent) {
        self.event(event);
        self.idle();
    }

    fn on_request(&mut self, now: Instant, repr: ClientRepr, od: &mut impl ObjectAccess) {
        // Frames that are only valid in one state; anything else there is an invalid command.
        let state = self.state;
        match (state, repr) {
            (_, ClientRepr::Abort(a)) => {
                if let Some(mux) = state.mux() {
                    self.event(ServerEvent::Aborted {
                        index: mux.index,
                        sub: mux.sub,
                        code: a.code,
                        origin: AbortOrigin::Remote,
                    });
                    self.idle();
                }
            }
            (_, ClientRepr::InitiateDownload { index, sub, data }) => {
                self.initiate_download(now, Mux { index, sub }, data, od)
            }
            (_, ClientRepr::InitiateUpload { index, sub }) => {
                self.initiate_upload(now, Mux { index, sub }, None, od)
            }
            (
                _,
                ClientRepr::BlockDownloadInitiate {
                    index,
                    sub,
                    crc,
                    size,
                },
            ) => self.initiate_block_download(now, Mux { index, sub }, crc, size),
            (
                _,
                ClientRepr::BlockUploadInitiate {
                    index,
                    sub,
                    crc,
                    blksize,
                    pst,
                },
            ) => self.initiate_upload(now, Mux { index, sub }, Some((crc, blksize, pst)), od),
            (State::Download { mux, size, toggle }, ClientRepr::DownloadSegment(seg)) => {
                self.download_segment(now, mux, size, toggle, seg, od)
            }
            (State::Upload { mux, pos, toggle }, ClientRepr::UploadSegment { toggle: t }) => {
                self.upload_segment(now, mux, pos, toggle, t)
            }
            (State::BlockDownloadEnd { .. }, ClientRepr::BlockDownloadEnd { unused, crc }) => {
                self.block_download_end(unused, crc, od)
            }
            (State::BlockUploadStart { mux, crc, blksize }, ClientRepr::BlockUploadStart) => {
                let count = blksize.min(block_segments(self.buf.len()).min(127) as u8);
                self.state = State::BlockUpload {
                    mux,
                    crc,
                    acked: 0,
                    next: 1,
                    count,
                };
                self.arm(now);
            }
            (State::BlockUpload { .. }, ClientRepr::BlockUploadAck { ackseq, blksize }) => {
                self.block_upload_ack(now, ackseq, blksize)
            }
            (State::BlockUploadEnd { mux }, ClientRepr::BlockUploadEnd) => {
                self.done(ServerEvent::Uploaded {
                    index: mux.index,
                    sub: mux.sub,
                    len: self.buf.len(),
                });
            }
            (_, _) => {
                let mux = state.mux().unwrap_or_default();
                self.abort(mux, AbortCode::InvalidCommand);
            }
        }
    }

    fn initiate_download(
        &mut self,
        now: Instant,
        mux: Mux,
        data: InitiateData,
        od: &mut impl ObjectAccess,
    ) {
        self.idle();
        self.buf.clear();
        match data {
            InitiateData::Expedited { .. } => {
                let value = data.expedited_value().unwrap_or_default();
                match od.write(mux.index, mux.sub, value) {
                    Ok(()) => {
                        self.send(ServerRepr::InitiateDownload {
                            index: mux.index,
                            sub: mux.sub,
                        });
                        self.done(ServerEvent::Downloaded {
                            index: mux.index,
                            sub: mux.sub,
                            len: value.len(),
                        });
                    }
                    Err(code) => self.abort(mux, code),
                }
            }
            InitiateData::Segmented { size } => {
                if size.is_some_and(|s| s as usize > N) {
                    return self.abort(mux, AbortCode::OutOfMemory);
                }
                self.send(ServerRepr::InitiateDownload {
                    index: mux.index,
                    sub: mux.sub,
                });
                self.state = State::Download {
                    mux,
                    size,
                    toggle: false,
                };
                self.arm(now);
            }
        }
    }

    fn download_segment(
        &mut self,
        now: Instant,
        mux: Mux,
        size: Option<u32>,
        toggle: bool,
        seg: Segment,
        od: &mut impl ObjectAccess,
    ) {
        if seg.toggle != toggle {
            return self.abort(mux, AbortCode::ToggleBit);
        }
        if self.buf.extend_from_slice(seg.data()).is_err() {
            return self.abort(mux, AbortCode::OutOfMemory);
        }
        if let Err(code) = check_not_above(size, self.buf.len()) {
            return self.abort(mux, code);
        }
        if !seg.last {
            self.send(ServerRepr::DownloadSegment { toggle });
            self.state = State::Download {
                mux,
                size,
                toggle: !toggle,
            };
            self.arm(now);
            return;
        }
        if let Err(code) = check_size(size, self.buf.len()) {
            return self.abort(mux, code);
        }
        match od.write(mux.index, mux.sub, &self.buf) {
            Ok(()) => {
                self.send(ServerRepr::DownloadSegment { toggle });
                self.done(ServerEvent::Downloaded {
                    index: mux.index,
                    sub: mux.sub,
                    len: self.buf.len(),
                });
            }
            Err(code) => self.abort(mux, code),
        }
    }

    /// Initiate upload, or block upload when `block` holds the client's (crc, blksize, pst).
    fn initiate_upload(
        &mut self,
        now: Instant,
        mux: Mux,
        block: Option<(bool, u8, u8)>,
        od: &mut impl ObjectAccess,
    ) {
        self.idle();
        self.buf.clear();
        // Cannot fail: the length is the capacity.
        let _ = self.buf.resize(N, 0);
        let len = match od.read(mux.index, mux.sub, &mut self.buf) {
            Ok(len) if len <= N => len,
            Ok(_) => {
                self.buf.clear();
                return self.abort(mux, AbortCode::OutOfMemory);
            }
            Err(code) => {
                self.buf.clear();
                return self.abort(mux, code);
            }
        };
        self.buf.truncate(len);
        match block {
            Some((crc, blksize, pst)) if pst == 0 || len > usize::from(pst) => {
                self.send(ServerRepr::BlockUploadInitiate {
                    index: mux.index,
                    sub: mux.sub,
                    crc: self.config.crc,
                    size: Some(len as u32),
                });
                self.state = State::BlockUploadStart {
                    mux,
                    crc: crc && self.config.crc,
                    blksize,
                };
                self.arm(now);
            }
            // Plain upload, or a block upload switched to it (value at most `pst` bytes).
            _ => {
                if let Some(data) = InitiateData::expedited(&self.buf) {
                    self.send(ServerRepr::InitiateUpload {
                        index: mux.index,
                        sub: mux.sub,
                        data,
                    });
                    self.done(ServerEvent::Uploaded {
                        index: mux.index,
                        sub: mux.sub,
                        len,
                    });
                } else {
                    self.send(ServerRepr::InitiateUpload {
                        index: mux.index,
                        sub: mux.sub,
                        data: InitiateData::Segmented {
                            size: Some(len as u32),
                        },
                    });
                    self.state = State::Upload {
                        mux,
                        pos: 0,
                        toggle: false,
                    };
                    self.arm(now);
                }
            }
        }
    }

    fn upload_segment(&mut self, now: Instant, mux: Mux, pos: usize, toggle: bool, got: bool) {
        if got != toggle {
            return self.abort(mux, AbortCode::ToggleBit);
        }
        let end = (pos + SEGMENT_LEN).min(self.buf.len());
        let last = end == self.buf.len();
        let seg = Segment::new(toggle, &self.buf[pos..end], last);
        self.send(ServerRepr::UploadSegment(seg));
        if last {
            self.done(ServerEvent::Uploaded {
                index: mux.index,
                sub: mux.sub,
                len: self.buf.len(),
            });
        } else {
            self.state = State::Upload {
                mux,
                pos: end,
                toggle: !toggle,
            };
            self.arm(now);
        }
    }

    fn initiate_block_download(&mut self, now: Instant, mux: Mux, crc: bool, size: Option<u32>) {
        self.idle();
        self.buf.clear();
        if size.is_some_and(|s| s as usize > N) {
            return self.abort(mux, AbortCode::OutOfMemory);
        }
        self.send(ServerRepr::BlockDownloadInitiate {
            index: mux.index,
            sub: mux.sub,
            crc: self.config.crc,
            blksize: self.block_size(),
        });
        self.state = State::BlockDownload {
            mux,
            size,
            crc: crc && self.config.crc,
            ackseq: 0,
            last: None,
        };
        self.arm(now);
    }

    fn on_block_segment(&mut self, now: Instant, data: &[u8]) {
        let State::BlockDownload {
            mux,
            size,
            crc,
            mut ackseq,
            mut last,
        } = self.state
        else {
            return;
        };
        let seg = match BlockSegment::parse_bytes(data) {
            Ok(seg) => seg,
            Err(e) => return self.abort(mux, e.abort_code().unwrap_or(AbortCode::InvalidSequence)),
        };
        let blksize = self.block_size();
        if seg.seqno > blksize {
            return self.abort(mux, AbortCode::InvalidSequence);
        }
        let in_sequence = seg.seqno == ackseq + 1;
        if in_sequence {
            ackseq = seg.seqno;
            if seg.last {
                last = Some(seg.data);
            } else {
                if self.buf.extend_from_slice(&seg.data).is_err() {
                    return self.abort(mux, AbortCode::OutOfMemory);
                }
                if let Err(code) = check_not_above(size, self.buf.len()) {
                    return self.abort(mux, code);
                }
            }
        }
        // Else a segment was lost (or this one is repeated): ignore it; the acknowledge
        // reports `ackseq` and the client repeats from there.
        if seg.seqno == blksize || seg.last {
            self.send(ServerRepr::BlockDownloadAck { ackseq, blksize });
            self.state = match last {
                Some(last) => State::BlockDownloadEnd {
                    mux,
                    size,
                    crc,
                    last,
                },
                None => State::BlockDownload {
                    mux,
                    size,
                    crc,
                    ackseq: 0,
                    last: None,
                },
            };
        } else {
            self.state = State::BlockDownload {
                mux,
                size,
                crc,
                ackseq,
                last,
            };
        }
        // Only progress re-arms the timeout, so a sub-block that never advances times out even
        // while frames keep coming.
        if in_sequence {
            self.arm(now);
        }
    }

    fn block_download_end(&mut self, unused: u8, sent_crc: u16, od: &mut impl ObjectAccess) {
        let State::BlockDownloadEnd {
            mux,
            size,
            crc,
            last,
        } = self.state
        else {
            return;
        };
        let n = SEGMENT_LEN - usize::from(unused.min(SEGMENT_LEN as u8));
        if self.buf.extend_from_slice(&last[..n]).is_err() {
            return self.abort(mux, AbortCode::OutOfMemory);
        }
        if let Err(code) = check_size(size, self.buf.len()) {
            return self.abort(mux, code);
        }
        if crc && crc16(&self.buf) != sent_crc {
            return self.abort(mux, AbortCode::CrcError);
        }
        match od.write(mux.index, mux.sub, &self.buf) {
            Ok(()) => {
                self.send(ServerRepr::BlockDownloadEnd);
                self.done(ServerEvent::Downloaded {
                    index: mux.index,
                    sub: mux.sub,
                    len: self.buf.len(),
                });
            }
            Err(code) => self.abort(mux, code),
        }
    }

    fn block_upload_ack(&mut self, now: Instant, ackseq: u8, blksize: u8) {
        let State::BlockUpload {
            mux,
            crc,
            acked,
            count,
            ..
        } = self.state
        else {
            return;
        };
        if ackseq > count {
            return self.abort(mux, AbortCode::InvalidSequence);
        }
        let acked = acked + usize::from(ackseq);
        let total = block_segments(self.buf.len());
        if acked >= total {
            let crc_value = if crc { crc16(&self.buf) } else { 0 };
            self.send(ServerRepr::BlockUploadEnd {
                unused: last_unused(self.buf.len()),
                crc: crc_value,
            });
            self.state = State::BlockUploadEnd { mux };
        } else {
            let count = usize::from(blksize).min(total - acked) as u8;
            self.state = State::BlockUpload {
                mux,
                crc,
                acked,
                next: 1,
                count,
            };
        }
        // An acknowledge of no segment is no progress and leaves the timeout running.
        if ackseq > 0 {
            self.arm(now);
        }
    }
}

/// The multiplexer bytes of a frame, for an abort answering a frame outside any transfer.
fn frame_mux(data: &[u8]) -> Mux {
    let p = Packet::new_unchecked(data);
    Mux {
        index: p.index(),
        sub: p.sub_index(),
    }
}
