//! The SDO client: the master side of CiA 301 SDO (7.2.4.3), one instance per server node.

use core::fmt;

use heapless::{Deque, Vec};

use super::crc::crc16;
use super::{Mux, SdoError, block_segments, check_not_above, check_size, last_unused, segment_of};
use crate::abort::AbortCode;
use crate::frame::{CanId, Frame};
use crate::node::{NodeId, cob};
use crate::time::{Duration, Instant};
use crate::wire::sdo::{
    self as wire, Abort, BlockSegment, ClientRepr, InitiateData, MAX_BLOCK_SIZE, SEGMENT_LEN,
    Segment, ServerRepr,
};

/// Settings of an [`SdoClient`]; [`RequestOptions`] override some per request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClientConfig {
    /// How long the client waits for each answer of the server before it aborts the attempt
    /// with [`AbortCode::Timeout`]. Default 500 ms.
    pub timeout: Duration,
    /// Further attempts after a timed-out one (each restarts the transfer from the initiate
    /// request). Default 2, so three attempts in all.
    pub retries: u8,
    /// Segments per sub-block the client asks for in block uploads, 1..=127 (clamped).
    /// Default 127.
    pub block_size: u8,
    /// Whether the client offers a CRC in block transfers. Default `true`.
    pub crc: bool,
    /// Protocol switch threshold sent with block upload requests: a server may answer a value
    /// of at most this many bytes with an expedited or segmented upload instead. 0 (the
    /// default) asks for no switch.
    pub protocol_switch_threshold: u8,
}

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            timeout: Duration::from_millis(500),
            retries: 2,
            block_size: MAX_BLOCK_SIZE,
            crc: true,
            protocol_switch_threshold: 0,
        }
    }
}

/// Per-request options; `None` fields take the [`ClientConfig`] value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RequestOptions {
    /// Timeout for each answer of the server.
    pub timeout: Option<Duration>,
    /// Retries after a timeout.
    pub retries: Option<u8>,
    /// Use the block protocol (otherwise expedited up to 4 bytes, segmented above).
    pub block: bool,
}

impl RequestOptions {
    /// The defaults: expedited or segmented, config timeout and retries.
    pub const fn new() -> RequestOptions {
        RequestOptions {
            timeout: None,
            retries: None,
            block: false,
        }
    }

    /// Block transfer, config timeout and retries.
    pub const fn block() -> RequestOptions {
        RequestOptions {
            timeout: None,
            retries: None,
            block: true,
        }
    }

    pub const fn with_block(mut self, block: bool) -> RequestOptions {
        self.block = block;
        self
    }

    pub const fn with_timeout(mut self, timeout: Duration) -> RequestOptions {
        self.timeout = Some(timeout);
        self
    }

    pub const fn with_retries(mut self, retries: u8) -> RequestOptions {
        self.retries = Some(retries);
        self
    }
}

/// The handle of a request, carried by its [`ClientEvent`]. Unique per client until the
/// 32-bit counter wraps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RequestId(u32);

impl RequestId {
    pub const fn get(self) -> u32 {
        self.0
    }
}

impl fmt::Display for RequestId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "#{}", self.0)
    }
}

/// Why a request was not accepted (nothing was sent or queued).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, thiserror::Error)]
pub enum RequestError {
    /// `capacity` requests are outstanding (queued, active, or with an event not yet polled).
    /// Poll events, or wait for transfers to finish.
    #[error("SDO client for {node} has {capacity} requests outstanding; poll its events first")]
    QueueFull { node: NodeId, capacity: usize },
    /// The download value is larger than the client's buffer; use an `SdoClient` with a
    /// larger `N`.
    #[error("SDO value of {len} bytes exceeds the client's buffer of {capacity} bytes")]
    TooLarge { len: usize, capacity: usize },
}

/// The result of a request, reported by [`SdoClient::poll_event`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientEvent<const N: usize> {
    /// An upload completed with the value `data`.
    Uploaded {
        id: RequestId,
        index: u16,
        sub: u8,
        data: Vec<u8, N>,
    },
    /// A download completed: the server confirmed the write.
    Downloaded { id: RequestId, index: u16, sub: u8 },
    /// The request failed.
    Failed { id: RequestId, error: SdoError },
}

impl<const N: usize> ClientEvent<N> {
    /// The handle of the request this event ends.
    pub fn id(&self) -> RequestId {
        match *self {
            ClientEvent::Uploaded { id, .. }
            | ClientEvent::Downloaded { id, .. }
            | ClientEvent::Failed { id, .. } => id,
        }
    }
}

/// Which way an SDO transfer moves the value: from the server (upload) or to it (download).
/// Not a frame's [`crate::Direction`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TransferKind {
    Upload,
    Download,
}

/// A request, queued or active. `data` is the value to download, or the value uploaded so far.
struct Request<const N: usize> {
    id: RequestId,
    mux: Mux,
    dir: TransferKind,
    block: bool,
    timeout: Duration,
    retries: u8,
    data: Vec<u8, N>,
}

/// Where the client is in a transfer (each phase waits for one kind of answer).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// Initiate download sent (expedited or segmented); expecting its response.
    DownloadInitiate { expedited: bool },
    /// The download segment starting at byte `pos` was sent with `toggle`; expecting its
    /// response.
    DownloadSegment { pos: usize, toggle: bool },
    /// Initiate block download sent; expecting its response.
    BlockDownloadInitiate,
    /// Sending a sub-block: `acked` segments of the value are acknowledged; this sub-block has
    /// `count` segments, of which `next - 1` are sent (the rest come out of `poll_transmit`);
    /// then expecting the acknowledge. `crc` is the negotiated CRC use.
    BlockDownload {
        crc: bool,
        acked: usize,
        next: u8,
        count: u8,
    },
    /// End block download sent; expecting its response.
    BlockDownloadEnd,
    /// Initiate upload sent; expecting its response.
    UploadInitiate,
    /// Upload segment request sent with `toggle`; expecting the segment.
    UploadSegment { size: Option<u32>, toggle: bool },
    /// Initiate block upload sent; expecting its response (or a protocol switch to a plain
    /// upload response).
    BlockUploadInitiate,
    /// Receiving a sub-block: `ackseq` is the last segment received in order in it.
    BlockUpload {
        size: Option<u32>,
        crc: bool,
        ackseq: u8,
    },
    /// The last segment is acknowledged (kept apart in `last`); expecting the end request.
    BlockUploadEnd {
        size: Option<u32>,
        crc: bool,
        last: [u8; 7],
    },
}

struct Transfer<const N: usize> {
    req: Request<N>,
    /// 1 for the first attempt.
    attempt: u8,
    deadline: Instant,
    phase: Phase,
}

/// What an answer of the server makes the client do.
enum Outcome {
    /// Not for this transfer (stale, or a multiplexer that does not match): nothing.
    Ignore,
    /// The transfer goes on: send this frame, if any, and re-arm the timeout.
    Progress(Option<ClientRepr>),
    /// Send this frame, if any, but leave the timeout: an answer that made no progress (a block
    /// acknowledge of no segment, either way). A transfer that stops progressing times out even
    /// while frames keep coming.
    Reply(Option<ClientRepr>),
    /// The transfer is complete after sending this frame, if any.
    Done(Option<ClientRepr>),
    /// The server broke the protocol: abort with this code, no retry.
    Violation(AbortCode),
    /// The server aborted.
    Aborted(AbortCode),
    /// A block download acknowledge while waiting for an initiate response: the server is still
    /// inside a sub-block of an earlier block download (it missed that transfer's abort) and
    /// read the initiate request as its last segment. Abort again and repeat the initiate.
    Resync,
}

impl<const N: usize> Transfer<N> {
    fn matches(&self, index: u16, sub: u8) -> bool {
        self.req.mux == Mux { index, sub }
    }

    fn on_frame(&mut self, config: &ClientConfig, data: &[u8]) -> Outcome {
        if matches!(self.phase, Phase::BlockUpload { .. }) && !wire::is_abort(data) {
            return self.on_block_segment(config, data);
        }
        let repr = match ServerRepr::parse_bytes(data) {
            Ok(repr) => repr,
            Err(e) => return e.abort_code().map_or(Outcome::Ignore, Outcome::Violation),
        };
        let len = self.req.data.len();
        match (self.phase, repr) {
            (_, ServerRepr::Abort(a)) => Outcome::Aborted(a.code),
            (
                Phase::DownloadInitiate { expedited },
                ServerRepr::InitiateDownload { index, sub },
            ) => {
                if !self.matches(index, sub) {
                    Outcome::Ignore
                } else if expedited {
                    Outcome::Done(None)
                } else {
                    Outcome::Progress(Some(self.download_segment(0, false)))
                }
            }
            (Phase::DownloadSegment { pos, toggle }, ServerRepr::DownloadSegment { toggle: t }) => {
                if t != toggle {
                    Outcome::Violation(AbortCode::ToggleBit)
                } else if pos + SEGMENT_LEN >= len {
                    Outcome::Done(None)
                } else {
                    Outcome::Progress(Some(self.download_segment(pos + SEGMENT_LEN, !toggle)))
                }
            }
            (
                Phase::BlockDownloadInitiate,
                ServerRepr::BlockDownloadInitiate {
                    index,
                    sub,
                    crc,
                    blksize,
                },
            ) => {
                if !self.matches(index, sub) {
                    return Outcome::Ignore;
                }
                let count = usize::from(blksize).min(block_segments(len)) as u8;
                self.phase = Phase::BlockDownload {
                    crc: crc && config.crc,
                    acked: 0,
                    next: 1,
                    count,
                };
                Outcome::Progress(None)
            }
            (
                Phase::BlockDownload {
                    crc, acked, count, ..
                },
                ServerRepr::BlockDownloadAck { ackseq, blksize },
            ) => {
                if ackseq > count {
                    return Outcome::Violation(AbortCode::InvalidSequence);
                }
                let acked = acked + usize::from(ackseq);
                let total = block_segments(len);
                if acked >= total {
                    self.phase = Phase::BlockDownloadEnd;
                    let crc = if crc { crc16(&self.req.data) } else { 0 };
                    Outcome::Progress(Some(ClientRepr::BlockDownloadEnd {
                        unused: last_unused(len),
                        crc,
                    }))
                } else {
                    let count = usize::from(blksize).min(total - acked) as u8;
                    self.phase = Phase::BlockDownload {
                        crc,
                        acked,
                        next: 1,
                        count,
                    };
                    if ackseq > 0 {
                        Outcome::Progress(None)
                    } else {
                        Outcome::Reply(None)
                    }
                }
            }
            (Phase::BlockDownloadEnd, ServerRepr::BlockDownloadEnd) => Outcome::Done(None),
            (
                Phase::DownloadInitiate { .. }
                | Phase::BlockDownloadInitiate
                | Phase::UploadInitiate
                | Phase::BlockUploadInitiate,
                ServerRepr::BlockDownloadAck { .. },
            ) => Outcome::Resync,
            (
                Phase::UploadInitiate | Phase::BlockUploadInitiate,
                ServerRepr::InitiateUpload { index, sub, data },
            ) => {
                if !self.matches(index, sub) {
                    return Outcome::Ignore;
                }
                match data {
                    InitiateData::Expedited { .. } => {
                        let value = data.expedited_value().unwrap_or_default();
                        match Vec::from_slice(value) {
                            Ok(v) => {
                                self.req.data = v;
                                Outcome::Done(None)
                            }
                            Err(_) => Outcome::Violation(AbortCode::OutOfMemory),
                        }
                    }
                    InitiateData::Segmented { size } => {
                        if size.is_some_and(|s| s as usize > N) {
                            return Outcome::Violation(AbortCode::OutOfMemory);
                        }
                        self.phase = Phase::UploadSegment {
                            size,
                            toggle: false,
                        };
                        Outcome::Progress(Some(ClientRepr::UploadSegment { toggle: false }))
                    }
                }
            }
            (Phase::UploadSegment { size, toggle }, ServerRepr::UploadSegment(seg)) => {
                if seg.toggle != toggle {
                    return Outcome::Violation(AbortCode::ToggleBit);
                }
                if self.req.data.extend_from_slice(seg.data()).is_err() {
                    return Outcome::Violation(AbortCode::OutOfMemory);
                }
                let got = self.req.data.len();
                if seg.last {
                    match check_size(size, got) {
                        Ok(()) => Outcome::Done(None),
                        Err(code) => Outcome::Violation(code),
                    }
                } else if let Err(code) = check_not_above(size, got) {
                    Outcome::Violation(code)
                } else {
                    self.phase = Phase::UploadSegment {
                        size,
                        toggle: !toggle,
                    };
                    Outcome::Progress(Some(ClientRepr::UploadSegment { toggle: !toggle }))
                }
            }
            (
                Phase::BlockUploadInitiate,
                ServerRepr::BlockUploadInitiate {
                    index,
                    sub,
                    crc,
                    size,
                },
            ) => {
                if !self.matches(index, sub) {
                    return Outcome::Ignore;
                }
                if size.is_some_and(|s| s as usize > N) {
                    return Outcome::Violation(AbortCode::OutOfMemory);
                }
                self.phase = Phase::BlockUpload {
                    size,
                    crc: crc && config.crc,
                    ackseq: 0,
                };
                Outcome::Progress(Some(ClientRepr::BlockUploadStart))
            }
            (
                Phase::BlockUploadEnd { size, crc, last },
                ServerRepr::BlockUploadEnd {
                    unused,
                    crc: sent_crc,
                },
            ) => {
                let n = SEGMENT_LEN - usize::from(unused.min(SEGMENT_LEN as u8));
                if self.req.data.extend_from_slice(&last[..n]).is_err() {
                    return Outcome::Violation(AbortCode::OutOfMemory);
                }
                if let Err(code) = check_size(size, self.req.data.len()) {
                    return Outcome::Violation(code);
                }
                if crc && crc16(&self.req.data) != sent_crc {
                    return Outcome::Violation(AbortCode::CrcError);
                }
                Outcome::Done(Some(ClientRepr::BlockUploadEnd))
            }
            (_, _) => Outcome::Violation(AbortCode::InvalidCommand),
        }
    }

    fn on_block_segment(&mut self, config: &ClientConfig, data: &[u8]) -> Outcome {
        let Phase::BlockUpload {
            size,
            crc,
            mut ackseq,
        } = self.phase
        else {
            return Outcome::Ignore;
        };
        let seg = match BlockSegment::parse_bytes(data) {
            Ok(seg) => seg,
            Err(e) => {
                return Outcome::Violation(e.abort_code().unwrap_or(AbortCode::InvalidSequence));
            }
        };
        let blksize = client_block_size(config);
        if seg.seqno > blksize {
            return Outcome::Violation(AbortCode::InvalidSequence);
        }
        let mut last = None;
        let in_sequence = seg.seqno == ackseq + 1;
        if in_sequence {
            ackseq = seg.seqno;
            if seg.last {
                last = Some(seg.data);
            } else {
                if self.req.data.extend_from_slice(&seg.data).is_err() {
                    return Outcome::Violation(AbortCode::OutOfMemory);
                }
                if let Err(code) = check_not_above(size, self.req.data.len()) {
                    return Outcome::Violation(code);
                }
            }
        }
        // Else a segment was lost (or repeated): ignore it; the acknowledge reports `ackseq`.
        if seg.seqno == blksize || seg.last {
            self.phase = match last {
                Some(last) => Phase::BlockUploadEnd { size, crc, last },
                None => Phase::BlockUpload {
                    size,
                    crc,
                    ackseq: 0,
                },
            };
            let ack = ClientRepr::BlockUploadAck { ackseq, blksize };
            if in_sequence {
                Outcome::Progress(Some(ack))
            } else {
                Outcome::Reply(Some(ack))
            }
        } else if in_sequence {
            self.phase = Phase::BlockUpload { size, crc, ackseq };
            Outcome::Progress(None)
        } else {
            Outcome::Ignore
        }
    }

    /// The download segment starting at `pos`; the phase moves to wait for its response.
    fn download_segment(&mut self, pos: usize, toggle: bool) -> ClientRepr {
        let len = self.req.data.len();
        let end = (pos + SEGMENT_LEN).min(len);
        self.phase = Phase::DownloadSegment { pos, toggle };
        ClientRepr::DownloadSegment(Segment::new(toggle, &self.req.data[pos..end], end == len))
    }
}

fn client_block_size(config: &ClientConfig) -> u8 {
    config.block_size.clamp(1, MAX_BLOCK_SIZE)
}

/// The master side of SDO for one server node: requests go out on 0x600 + node, answers come
/// in on 0x580 + node.
///
/// A sans-IO state machine (see the crate docs). Methods by kind:
///
/// - **inputs**: [`handle_frame`](Self::handle_frame)`(now, &frame)` with every frame received
///   (it returns `false` for frames not on this client's COB-ID 0x580 + node) and
///   [`handle_timeout`](Self::handle_timeout)`(now)` when the deadline from `poll_timeout`
///   passes;
/// - **mutators**: [`upload`](Self::upload), [`download`](Self::download) and their `_with`
///   forms taking [`RequestOptions`]; each returns a [`RequestId`] at once;
/// - **outputs**, polled in this order after every input and mutator, each until `None`:
///   [`poll_transmit`](Self::poll_transmit), [`poll_timeout`](Self::poll_timeout),
///   [`poll_event`](Self::poll_event);
/// - **getters**: [`node`](Self::node), [`is_idle`](Self::is_idle),
///   [`outstanding`](Self::outstanding), ...
///
/// One transfer runs at a time; further requests wait in a queue. `Q` bounds the requests
/// outstanding at once: a request counts from its submission until its event is polled, so a
/// result is never lost. `N` is the largest value the client moves (download data is copied in
/// at submission; uploads are received into the transfer buffer and handed over in
/// [`ClientEvent::Uploaded`]). Nothing is allocated.
///
/// Protocol choice: a download of 1 to 4 bytes is expedited, anything else segmented; with
/// [`RequestOptions::block`] the block protocol is used (CRC when both ends support it).
///
/// Timeouts and retries: the timeout runs from each frame sent (or sub-block) to the server's
/// answer; in block transfers only progress re-arms it (a segment received in sequence, an
/// acknowledge of at least one segment). When it passes, the client sends an abort with [`AbortCode::Timeout`] and, while
/// retries remain, restarts the whole transfer from the initiate request; an abort with
/// [`AbortCode::Timeout`] from the server (it gave up waiting for a lost frame) is retried the
/// same way. Any other abort, and any protocol violation, ends the request. **Downloads:** a
/// retry writes the whole value again, and the server may have applied it already if only its
/// confirmation was lost; use `retries: 0` for objects whose write has side effects (e.g.
/// store parameters 0x1010, or a controlword).
///
/// Answers whose multiplexer does not match the request are taken as stale and ignored. A
/// server that missed the abort of an earlier block download is still inside its sub-block and
/// reads the next initiate request as a segment (every frame there is a segment); when it
/// answers with a block acknowledge, the client sends an abort ([`AbortCode::InvalidCommand`])
/// and the initiate request again, within the same attempt and deadline.
/// Frames with a DLC other than 8, and remote frames, are ignored.
pub struct SdoClient<const N: usize = 1024, const Q: usize = 4> {
    node: NodeId,
    config: ClientConfig,
    next_id: u32,
    active: Option<Transfer<N>>,
    queue: Deque<Request<N>, Q>,
    tx: Deque<Frame, 4>,
    events: Deque<ClientEvent<N>, Q>,
}

impl<const N: usize, const Q: usize> fmt::Debug for SdoClient<N, Q> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut d = f.debug_struct("SdoClient");
        d.field("node", &self.node).field("capacity", &N);
        if let Some(t) = &self.active {
            d.field("active", &t.req.id)
                .field(
                    "object",
                    &format_args!("{:04X}:{:02X}", t.req.mux.index, t.req.mux.sub),
                )
                .field("phase", &t.phase)
                .field("attempt", &t.attempt)
                .field("deadline", &t.deadline);
        }
        d.field("queued", &self.queue.len())
            .field("events", &self.events.len())
            .finish()
    }
}

impl<const N: usize, const Q: usize> SdoClient<N, Q> {
    /// A client for the SDO server of `node`.
    pub fn new(node: NodeId, config: ClientConfig) -> Self {
        const { assert!(Q >= 1, "an SDO client needs room for at least one request") };
        const { assert!(N <= u32::MAX as usize, "SDO sizes are 32-bit") };
        SdoClient {
            node,
            config,
            next_id: 0,
            active: None,
            queue: Deque::new(),
            tx: Deque::new(),
            events: Deque::new(),
        }
    }

    // ---- getters ----

    /// The server node.
    pub fn node(&self) -> NodeId {
        self.node
    }

    pub fn config(&self) -> &ClientConfig {
        &self.config
    }

    /// The COB-ID the client listens on: 0x580 + node.
    pub fn rx_id(&self) -> CanId {
        CanId::std(cob::SDO_TX_BASE + self.node.get() as u16)
    }

    /// The COB-ID the client sends on: 0x600 + node.
    pub fn tx_id(&self) -> CanId {
        CanId::std(cob::SDO_RX_BASE + self.node.get() as u16)
    }

    /// No transfer running and none queued.
    pub fn is_idle(&self) -> bool {
        self.active.is_none() && self.queue.is_empty()
    }

    /// The request whose transfer is running.
    pub fn active_request(&self) -> Option<RequestId> {
        self.active.as_ref().map(|t| t.req.id)
    }

    /// Requests outstanding: queued, running, or finished with the event not yet polled. New
    /// requests are refused at `Q`.
    pub fn outstanding(&self) -> usize {
        self.queue.len() + usize::from(self.active.is_some()) + self.events.len()
    }

    // ---- mutators ----

    /// Read `index:sub` from the server, with the config's timeout and retries.
    pub fn upload(&mut self, now: Instant, index: u16, sub: u8) -> Result<RequestId, RequestError> {
        self.upload_with(now, index, sub, RequestOptions::new())
    }

    /// Read `index:sub` from the server.
    pub fn upload_with(
        &mut self,
        now: Instant,
        index: u16,
        sub: u8,
        options: RequestOptions,
    ) -> Result<RequestId, RequestError> {
        self.submit(now, Mux { index, sub }, TransferKind::Upload, &[], options)
    }

    /// Write `data` to `index:sub` on the server, with the config's timeout and retries.
    pub fn download(
        &mut self,
        now: Instant,
        index: u16,
        sub: u8,
        data: &[u8],
    ) -> Result<RequestId, RequestError> {
        self.download_with(now, index, sub, data, RequestOptions::new())
    }

    /// Write `data` to `index:sub` on the server. `data` is copied; at most `N` bytes.
    pub fn download_with(
        &mut self,
        now: Instant,
        index: u16,
        sub: u8,
        data: &[u8],
        options: RequestOptions,
    ) -> Result<RequestId, RequestError> {
        self.submit(
            now,
            Mux { index, sub },
            TransferKind::Download,
            data,
            options,
        )
    }

    // ---- inputs ----

    /// Feed a received frame. Returns `false` (and does nothing) unless it is on this client's
    /// COB-ID 0x580 + node; frames on it are consumed even when ignored.
    pub fn handle_frame(&mut self, now: Instant, frame: &Frame) -> bool {
        if frame.id() != self.rx_id() {
            return false;
        }
        let Ok(data) = wire::frame_bytes(frame) else {
            return true;
        };
        let config = self.config;
        let Some(t) = self.active.as_mut() else {
            return true;
        };
        match t.on_frame(&config, data) {
            Outcome::Ignore => {}
            Outcome::Progress(repr) => {
                t.deadline = now + t.req.timeout;
                if let Some(repr) = repr {
                    self.send(repr);
                }
            }
            Outcome::Reply(repr) => {
                if let Some(repr) = repr {
                    self.send(repr);
                }
            }
            Outcome::Done(repr) => {
                if let Some(repr) = repr {
                    self.send(repr);
                }
                self.complete(now);
            }
            Outcome::Violation(code) => {
                let mux = t.req.mux;
                self.send_abort(mux, code);
                self.fail(now, |node| SdoError::Protocol {
                    node,
                    index: mux.index,
                    sub: mux.sub,
                    code,
                });
            }
            Outcome::Resync => {
                // Neither an attempt nor progress: the attempt's deadline stays.
                let (mux, deadline) = (t.req.mux, t.deadline);
                self.send_abort(mux, AbortCode::InvalidCommand);
                self.initiate(now);
                if let Some(t) = self.active.as_mut() {
                    t.deadline = deadline;
                }
            }
            Outcome::Aborted(code) => {
                if code == AbortCode::Timeout && t.attempt <= t.req.retries {
                    self.retry(now);
                } else {
                    let mux = t.req.mux;
                    self.fail(now, |node| SdoError::RemoteAbort {
                        node,
                        index: mux.index,
                        sub: mux.sub,
                        code,
                    });
                }
            }
        }
        true
    }

    /// Abort the running attempt with [`AbortCode::Timeout`] once its deadline has passed, and
    /// retry it or report [`SdoError::Timeout`].
    pub fn handle_timeout(&mut self, now: Instant) {
        let Some(t) = self.active.as_ref() else {
            return;
        };
        if now < t.deadline {
            return;
        }
        let (mux, attempt, retries) = (t.req.mux, t.attempt, t.req.retries);
        self.send_abort(mux, AbortCode::Timeout);
        if attempt <= retries {
            self.retry(now);
        } else {
            self.fail(now, |node| SdoError::Timeout {
                node,
                index: mux.index,
                sub: mux.sub,
                attempts: attempt,
            });
        }
    }

    // ---- outputs ----

    /// The next frame to send (on 0x600 + node). Block-download segments are generated here,
    /// one per call.
    pub fn poll_transmit(&mut self) -> Option<Frame> {
        if let Some(frame) = self.tx.pop_front() {
            return Some(frame);
        }
        let tx_id = self.tx_id();
        let t = self.active.as_mut()?;
        if let Phase::BlockDownload {
            acked, next, count, ..
        } = &mut t.phase
            && *next <= *count
        {
            let k = *acked + usize::from(*next) - 1;
            let last = k + 1 == block_segments(t.req.data.len());
            let seg = BlockSegment::new(*next, segment_of(&t.req.data, k), last);
            *next += 1;
            return Some(seg.emit_with_cob_id(tx_id));
        }
        None
    }

    /// When [`handle_timeout`](Self::handle_timeout) must be called next.
    pub fn poll_timeout(&self) -> Option<Instant> {
        self.active.as_ref().map(|t| t.deadline)
    }

    /// The next finished request.
    pub fn poll_event(&mut self) -> Option<ClientEvent<N>> {
        self.events.pop_front()
    }

    // ---- internals ----

    fn submit(
        &mut self,
        now: Instant,
        mux: Mux,
        dir: TransferKind,
        data: &[u8],
        options: RequestOptions,
    ) -> Result<RequestId, RequestError> {
        if self.outstanding() >= Q {
            return Err(RequestError::QueueFull {
                node: self.node,
                capacity: Q,
            });
        }
        let data = Vec::from_slice(data).map_err(|_| RequestError::TooLarge {
            len: data.len(),
            capacity: N,
        })?;
        let id = RequestId(self.next_id);
        self.next_id = self.next_id.wrapping_add(1);
        let req = Request {
            id,
            mux,
            dir,
            block: options.block,
            timeout: options.timeout.unwrap_or(self.config.timeout),
            retries: options.retries.unwrap_or(self.config.retries),
            data,
        };
        if self.active.is_none() {
            self.start(now, req);
        } else if self.queue.push_back(req).is_err() {
            // Unreachable: the queue holds fewer than `outstanding() < Q` requests.
            return Err(RequestError::QueueFull {
                node: self.node,
                capacity: Q,
            });
        }
        Ok(id)
    }

    fn start(&mut self, now: Instant, req: Request<N>) {
        self.active = Some(Transfer {
            req,
            attempt: 1,
            deadline: now,
            phase: Phase::UploadInitiate,
        });
        self.initiate(now);
    }

    /// Start the next attempt of the active transfer.
    fn retry(&mut self, now: Instant) {
        if let Some(t) = self.active.as_mut() {
            t.attempt = t.attempt.saturating_add(1);
        }
        self.initiate(now);
    }

    /// (Re)start the active transfer with its initiate request.
    fn initiate(&mut self, now: Instant) {
        let config = self.config;
        let Some(t) = self.active.as_mut() else {
            return;
        };
        t.deadline = now + t.req.timeout;
        let Mux { index, sub } = t.req.mux;
        let repr = match (t.req.dir, t.req.block) {
            (TransferKind::Download, true) => {
                t.phase = Phase::BlockDownloadInitiate;
                ClientRepr::BlockDownloadInitiate {
                    index,
                    sub,
                    crc: config.crc,
                    size: Some(t.req.data.len() as u32),
                }
            }
            (TransferKind::Download, false) => {
                let expedited = InitiateData::expedited(&t.req.data);
                t.phase = Phase::DownloadInitiate {
                    expedited: expedited.is_some(),
                };
                let data = expedited.unwrap_or(InitiateData::Segmented {
                    size: Some(t.req.data.len() as u32),
                });
                ClientRepr::InitiateDownload { index, sub, data }
            }
            (TransferKind::Upload, true) => {
                t.req.data.clear();
                t.phase = Phase::BlockUploadInitiate;
                ClientRepr::BlockUploadInitiate {
                    index,
                    sub,
                    crc: config.crc,
                    blksize: client_block_size(&config),
                    pst: config.protocol_switch_threshold,
                }
            }
            (TransferKind::Upload, false) => {
                t.req.data.clear();
                t.phase = Phase::UploadInitiate;
                ClientRepr::InitiateUpload { index, sub }
            }
        };
        self.send(repr);
    }

    fn send(&mut self, repr: ClientRepr) {
        let frame = repr.emit_with_cob_id(self.tx_id());
        if self.tx.is_full() {
            self.tx.pop_front();
        }
        let _ = self.tx.push_back(frame);
    }

    fn send_abort(&mut self, mux: Mux, code: AbortCode) {
        self.send(ClientRepr::Abort(Abort {
            index: mux.index,
            sub: mux.sub,
            code,
        }));
    }

    /// Report the active transfer and start the next queued one.
    fn finish(&mut self, now: Instant, event: impl FnOnce(Request<N>) -> ClientEvent<N>) {
        if let Some(t) = self.active.take() {
            // Cannot fail: `outstanding() <= Q` counts this request.
            let _ = self.events.push_back(event(t.req));
        }
        if let Some(req) = self.queue.pop_front() {
            self.start(now, req);
        }
    }

    fn complete(&mut self, now: Instant) {
        self.finish(now, |req| match req.dir {
            TransferKind::Upload => ClientEvent::Uploaded {
                id: req.id,
                index: req.mux.index,
                sub: req.mux.sub,
                data: req.data,
            },
            TransferKind::Download => ClientEvent::Downloaded {
                id: req.id,
                index: req.mux.index,
                sub: req.mux.sub,
            },
        });
    }

    fn fail(&mut self, now: Instant, error: impl FnOnce(NodeId) -> SdoError) {
        let error = error(self.node);
        self.finish(now, |req| ClientEvent::Failed { id: req.id, error });
    }
}
