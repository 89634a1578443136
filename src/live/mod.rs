//! The live view (docs/live.md): a run, or a recorded file, served over the Foxglove
//! WebSocket protocol with the `foxglove` crate, on the topics and schemas of run.mcap
//! (including the 3D scene, `/tf` and `/scene`, see `crate::scene`).
//!
//! ```text
//!  RT thread ─ wait-free queue ─> log writer thread ─ LiveTap::message ─┐ try_send, bounded:
//!                                  (run.mcap, the scene)                │ full = dropped, counted
//!                                                                       v
//!                                          "hilgate-live" thread ─> RawChannel::log ─> clients
//! ```
//!
//! The cycle never waits on a client: the real-time thread only pushes into the log queue as
//! always; the writer thread hands each message to [`LiveTap`], which drops it (and counts)
//! when its bounded queue is full, and skips it when no client subscribes to its topic; the
//! publisher thread logs it on the server's channel, whose per-client backlog drops the
//! oldest messages of a client that does not read (the `foxglove` crate's policy).
//!
//! The server runs on a tokio runtime: the supervisor's (`crate::supervisor`, one worker
//! thread) for `hilgate run` and `hilgate replay`, or one of its own ([`runtime`]).

pub mod bench;
mod playback;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::thread::JoinHandle;

use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use runlog::{MESSAGE_ENCODING, SCHEMA_ENCODING, TOPICS, Tap};

use crate::run::{LiveAttach, LiveSummary};

pub use playback::{PlayStats, play_file};

/// The default address of `--foxglove`.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Messages the tap's queue holds between the writer thread and the publisher (about 0.2 s
/// of a 2 ms cycle's messages).
pub const TAP_QUEUE_CAPACITY: usize = 4096;

/// How long stopping waits for the clients' connections to close.
const SHUTDOWN_GRACE: std::time::Duration = std::time::Duration::from_secs(1);

/// The publisher thread's name.
pub const PUBLISHER_THREAD_NAME: &str = "hilgate-live";

/// Why the live server could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LiveError {
    /// `--foxglove ADDR` is not a `HOST:PORT` socket address.
    #[error(
        "--foxglove {given}: not an address; give IP:PORT, e.g. --foxglove {DEFAULT_ADDR} (or 0.0.0.0:8765 to serve other hosts)"
    )]
    Address {
        /// What was given.
        given: String,
    },
    /// The port could not be bound (in use, or not allowed).
    #[error(
        "--foxglove {addr}: cannot listen there ({source}); is another hilgate or Foxglove bridge on it? Give another port, e.g. --foxglove {}:8766",
        addr.ip()
    )]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// The OS error.
        source: std::io::Error,
    },
    /// The server failed in another way (a channel, the runtime).
    #[error("the live server: {0}")]
    Server(String),
}

/// Parses `--foxglove [ADDR]` (empty: [`DEFAULT_ADDR`]).
pub fn parse_addr(given: &str) -> Result<SocketAddr, LiveError> {
    let text = if given.is_empty() {
        DEFAULT_ADDR
    } else {
        given
    };
    text.parse::<SocketAddr>().map_err(|_| LiveError::Address {
        given: given.to_string(),
    })
}

/// A tokio runtime for a live server started without one ([`LiveServer::start`]: the bench,
/// tests); the CLI commands serve on the supervisor's (`crate::supervisor`) instead.
pub fn runtime() -> Result<tokio::runtime::Runtime, LiveError> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("hilgate-live-rt")
        .enable_all()
        .build()
        .map_err(|e| LiveError::Server(format!("cannot build its tokio runtime: {e}")))
}

/// What the server and the tap count, shared by the listener, the tap and the handle.
#[derive(Debug, Default)]
struct Counters {
    /// Clients that connected, cumulative.
    clients: AtomicU64,
    /// Clients connected now.
    connected: AtomicU64,
    /// Subscriptions made, cumulative.
    subscriptions: AtomicU64,
    /// Messages the tap could not queue.
    dropped: AtomicU64,
    /// Messages logged on the server's channels.
    published: AtomicU64,
    /// Log time (ns) of the last message the tap had seen when the first client connected:
    /// for the bench, where "before the client" ends (`u64::MAX` until then).
    first_client_log_ns: AtomicU64,
    /// Log time (ns) of the last message the tap saw.
    last_log_ns: AtomicU64,
}

impl ServerListener for Listener {
    fn on_client_connect(&self) {
        self.0.clients.fetch_add(1, Ordering::Relaxed);
        self.0.connected.fetch_add(1, Ordering::Relaxed);
        let _ = self.0.first_client_log_ns.compare_exchange(
            u64::MAX,
            self.0.last_log_ns.load(Ordering::Relaxed),
            Ordering::Relaxed,
            Ordering::Relaxed,
        );
        tracing::info!(
            clients = self.0.connected.load(Ordering::Relaxed),
            "live client connected"
        );
    }

    fn on_client_disconnect(&self) {
        self.0.connected.fetch_sub(1, Ordering::Relaxed);
        tracing::info!(
            clients = self.0.connected.load(Ordering::Relaxed),
            "live client disconnected"
        );
    }

    fn on_subscribe(&self, _client: Client, channel: ChannelView) {
        self.0.subscriptions.fetch_add(1, Ordering::Relaxed);
        tracing::debug!(topic = %channel.topic(), "live client subscribed");
    }
}

struct Listener(Arc<Counters>);

/// One message on its way to the server: topic index, log time (ns), JSON.
type Item = (usize, u64, Vec<u8>);

/// The log writer's tap of the live view: hands every message a client subscribes to on to
/// the publisher thread through a bounded queue; never blocks (a full queue drops and
/// counts).
pub struct LiveTap {
    tx: SyncSender<Item>,
    channels: Arc<[Arc<RawChannel>]>,
    counters: Arc<Counters>,
}

impl std::fmt::Debug for LiveTap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveTap")
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl Tap for LiveTap {
    fn message(&mut self, topic: usize, log_time_ns: u64, json: &[u8]) {
        self.counters
            .last_log_ns
            .store(log_time_ns, Ordering::Relaxed);
        if !self.channels.get(topic).is_some_and(|c| c.has_sinks()) {
            return;
        }
        match self.tx.try_send((topic, log_time_ns, json.to_vec())) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
            // The publisher is gone (the server stopped): nothing more to serve.
            Err(TrySendError::Disconnected(_)) => {}
        }
    }
}

/// A running live server: the WebSocket server, one raw channel per topic of run.mcap, and
/// the publisher thread.
pub struct LiveServer {
    addr: SocketAddr,
    /// The channels' context: the server holds it weakly, so it lives here.
    context: Arc<Context>,
    handle: Option<foxglove::WebSocketServerHandle>,
    channels: Arc<[Arc<RawChannel>]>,
    counters: Arc<Counters>,
    tx: Option<SyncSender<Item>>,
    publisher: Option<JoinHandle<()>>,
    /// The runtime the server runs on, and the one it owns if it built it ([`Self::start`]).
    handle_rt: tokio::runtime::Handle,
    runtime: Option<tokio::runtime::Runtime>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("addr", &self.addr)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

/// The foxglove raw channels of every topic of the contract, in [`TOPICS`] order, with the
/// schemas run.mcap declares (the same bytes).
fn channels(ctx: &Arc<Context>) -> Result<Arc<[Arc<RawChannel>]>, LiveError> {
    let mut list = Vec::with_capacity(TOPICS.len());
    for t in &TOPICS {
        let schema = runlog::schema(t.schema_name).unwrap_or_default();
        let data = serde_json::to_vec_pretty(&schema).unwrap_or_default();
        let ch = ctx
            .channel_builder(t.topic)
            .message_encoding(MESSAGE_ENCODING)
            .schema(Schema::new(t.schema_name, SCHEMA_ENCODING, data))
            .build_raw()
            .map_err(|e| LiveError::Server(format!("channel {}: {e}", t.topic)))?;
        list.push(ch);
    }
    Ok(list.into())
}

impl LiveServer {
    /// Binds `addr` and starts serving, on its own runtime ([`runtime`]).
    pub fn start(addr: SocketAddr) -> Result<LiveServer, LiveError> {
        let rt = runtime()?;
        let mut server = LiveServer::start_on(rt.handle(), addr)?;
        server.runtime = Some(rt);
        Ok(server)
    }

    /// Binds `addr` and starts serving on the tokio runtime `rt`.
    pub fn start_on(
        rt: &tokio::runtime::Handle,
        addr: SocketAddr,
    ) -> Result<LiveServer, LiveError> {
        let ctx = Context::new();
        let channels = channels(&ctx)?;
        let counters = Arc::new(Counters {
            first_client_log_ns: AtomicU64::new(u64::MAX),
            ..Counters::default()
        });
        let server = WebSocketServer::new()
            .name(format!("hilgate {}", env!("CARGO_PKG_VERSION")))
            .bind(addr.ip().to_string(), addr.port())
            .context(&ctx)
            .listener(Arc::new(Listener(Arc::clone(&counters))))
            .tokio_runtime(rt);
        let handle = rt.block_on(server.start()).map_err(|e| match e {
            foxglove::FoxgloveError::Bind(source) => LiveError::Bind { addr, source },
            other => LiveError::Server(other.to_string()),
        })?;
        let bound = SocketAddr::new(addr.ip(), handle.port());
        let (tx, rx) = std::sync::mpsc::sync_channel(TAP_QUEUE_CAPACITY);
        let publisher = {
            let channels = Arc::clone(&channels);
            let counters = Arc::clone(&counters);
            std::thread::Builder::new()
                .name(PUBLISHER_THREAD_NAME.to_string())
                .spawn(move || publish(&rx, &channels, &counters))
                .map_err(|e| LiveError::Server(format!("cannot start the publisher: {e}")))?
        };
        tracing::info!(url = %format!("ws://{bound}"), "live view serving (Foxglove: open connection, Foxglove WebSocket)");
        Ok(LiveServer {
            addr: bound,
            context: ctx,
            handle: Some(handle),
            channels,
            counters,
            tx: Some(tx),
            publisher: Some(publisher),
            handle_rt: rt.clone(),
            runtime: None,
        })
    }

    /// The address it listens on (the real port when asked for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// A tap for the run log's writer thread (see [`LiveTap`]).
    pub fn tap(&self) -> LiveTap {
        LiveTap {
            tx: self.tx.clone().unwrap_or_else(|| {
                // Stopped: a queue nobody reads, so every message is dropped at once.
                std::sync::mpsc::sync_channel(0).0
            }),
            channels: Arc::clone(&self.channels),
            counters: Arc::clone(&self.counters),
        }
    }

    /// The tap and the summary probe for `run::execute_live`.
    pub fn attach(&self) -> LiveAttach {
        let counters = Arc::clone(&self.counters);
        LiveAttach {
            tap: Box::new(self.tap()),
            summary: Box::new(move || summary_of(&counters)),
        }
    }

    /// Clients and drops so far.
    pub fn summary(&self) -> LiveSummary {
        summary_of(&self.counters)
    }

    /// Clients connected now.
    pub fn connected(&self) -> u64 {
        self.counters.connected.load(Ordering::Relaxed)
    }

    /// Subscriptions made so far (all clients).
    pub fn subscriptions(&self) -> u64 {
        self.counters.subscriptions.load(Ordering::Relaxed)
    }

    /// Messages logged on the channels so far.
    pub fn published(&self) -> u64 {
        self.counters.published.load(Ordering::Relaxed)
    }

    /// Log time (ns) of the last message the tap saw before the first client connected
    /// (`None` if none connected).
    pub fn first_client_log_ns(&self) -> Option<u64> {
        let t = self.counters.first_client_log_ns.load(Ordering::Relaxed);
        (t != u64::MAX).then_some(t)
    }

    /// Logs one message on topic `topic` (an index of [`TOPICS`]) at `log_time_ns`, from a
    /// non-RT thread (file playback).
    pub(crate) fn log(&self, topic: usize, log_time_ns: u64, json: &[u8]) {
        if let Some(ch) = self.channels.get(topic) {
            ch.log_with_meta(json, PartialMetadata::with_log_time(log_time_ns));
            self.counters.published.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Stops the publisher (after it served what is queued) and the server.
    pub fn stop(mut self) -> LiveSummary {
        self.shutdown();
        summary_of(&self.counters)
    }

    fn shutdown(&mut self) {
        // Every tap holds a sender too: the publisher ends once the run's writer dropped its
        // tap (the log is finished) and this one is gone.
        self.tx = None;
        if let Some(p) = self.publisher.take() {
            let _ = p.join();
        }
        if let Some(h) = self.handle.take() {
            let done = h.stop();
            // A client that does not read never completes the close handshake: wait a little
            // for the others, then drop the connections.
            let _ = self
                .handle_rt
                .block_on(async { tokio::time::timeout(SHUTDOWN_GRACE, done.wait()).await });
        }
        if let Some(rt) = self.runtime.take() {
            rt.shutdown_timeout(SHUTDOWN_GRACE);
        }
        for ch in self.channels.iter() {
            ch.close();
        }
        let _ = &self.context;
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn summary_of(c: &Counters) -> LiveSummary {
    LiveSummary {
        clients: c.clients.load(Ordering::Relaxed),
        dropped: c.dropped.load(Ordering::Relaxed),
    }
}

/// The publisher thread: every queued message onto its channel, until every sender is gone.
fn publish(rx: &Receiver<Item>, channels: &[Arc<RawChannel>], counters: &Counters) {
    while let Ok((topic, log_time_ns, json)) = rx.recv() {
        if let Some(ch) = channels.get(topic) {
            ch.log_with_meta(&json, PartialMetadata::with_log_time(log_time_ns));
            counters.published.fetch_add(1, Ordering::Relaxed);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tap whose publisher never drains: after the queue's capacity every message is
    /// dropped and counted, and no call waits.
    #[test]
    fn a_full_tap_queue_drops_and_counts_without_blocking() {
        let ctx = Context::new();
        let channels = channels(&ctx).unwrap();
        // A sink subscribed to every channel, so the tap hands messages on.
        struct Sink(foxglove::SinkId);
        impl foxglove::Sink for Sink {
            fn id(&self) -> foxglove::SinkId {
                self.0
            }
            fn log(
                &self,
                _channel: &RawChannel,
                _msg: &[u8],
                _metadata: &foxglove::Metadata,
            ) -> Result<(), foxglove::FoxgloveError> {
                Ok(())
            }
        }
        assert!(ctx.add_sink(Arc::new(Sink(foxglove::SinkId::next()))));
        let (tx, rx) = std::sync::mpsc::sync_channel(8);
        let counters = Arc::new(Counters::default());
        let mut tap = LiveTap {
            tx,
            channels,
            counters: Arc::clone(&counters),
        };
        let started = std::time::Instant::now();
        for k in 0..1000u64 {
            tap.message(runlog::TF, k * 1000, b"{}");
        }
        assert!(started.elapsed() < std::time::Duration::from_secs(1));
        assert_eq!(counters.dropped.load(Ordering::Relaxed), 1000 - 8);
        assert_eq!(rx.try_iter().count(), 8);
    }

    #[test]
    fn a_bad_address_names_the_flag_and_the_fix() {
        let e = parse_addr("localhost").unwrap_err().to_string();
        assert!(e.contains("--foxglove localhost"), "{e}");
        assert!(e.contains("IP:PORT"), "{e}");
        assert_eq!(parse_addr("").unwrap().to_string(), DEFAULT_ADDR);
        assert_eq!(parse_addr("0.0.0.0:9000").unwrap().port(), 9000);
    }

    #[test]
    fn a_port_in_use_is_a_clear_error() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = taken.local_addr().unwrap();
        let e = LiveServer::start(addr).unwrap_err();
        assert!(matches!(e, LiveError::Bind { .. }), "{e}");
        assert!(e.to_string().contains("--foxglove"), "{e}");
    }
}
