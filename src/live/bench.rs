//! `hilgate bench live`: does a connected Foxglove client lengthen the real-time cycle? One
//! paced in-process run served live; a client connects about halfway, subscribes to every
//! topic and reads everything; the cycles before and after its connection, from the same
//! run, are compared.
//!
//! The split is exact: the server notes the log time of the last message the tap handed on
//! when the client connected ([`super::LiveServer::first_client_log_ns`]); the cycle timing
//! is the run's own `/cycle` records (compute wake-up latency, compute, SYNC to the last
//! RPDO; docs/realtime.md), read back from its run.mcap. It prints figures; it asserts
//! nothing about them.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use hilgate_config::Config;
use serde::Serialize;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

use super::{LiveError, LiveServer};
use crate::gateway::Pacing;
use crate::run::timing::Spread;
use crate::run::{self, RunError, RunPlan, Target};

/// The WebSocket subprotocol the `foxglove` crate's server negotiates.
const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// What to measure.
#[derive(Debug, Clone)]
pub struct Options {
    pub config: Config,
    /// Motion of the run (s).
    pub duration_s: f64,
    /// The run's folder.
    pub folder: PathBuf,
}

/// The cycles on one side of the client's connection.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Side {
    pub cycles: u64,
    pub compute_wake_latency: Option<Spread>,
    pub compute: Option<Spread>,
    pub sync_to_last_rpdo: Option<Spread>,
    pub overruns: u64,
}

/// The bench's result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub duration_s: f64,
    pub cycle_us: u32,
    /// Run time (s of log time) at which the client connected; `None` if it never did.
    pub client_at_s: Option<f64>,
    /// Messages the client received.
    pub client_messages: u64,
    pub without_client: Side,
    pub with_client: Side,
    /// What the live tap dropped.
    pub live_dropped: u64,
    pub outcome: String,
}

/// Why the bench failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    #[error(transparent)]
    Live(#[from] LiveError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error("reading the run's log back: {0}")]
    Read(#[from] runlog::ReadError),
}

/// The client: connects to `port` once `go` is set, subscribes to every advertised channel,
/// reads until the server closes; returns the messages received.
async fn client(port: u16, go: Arc<AtomicBool>) -> u64 {
    while !go.load(Ordering::Relaxed) {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let Ok(mut req) = format!("ws://127.0.0.1:{port}").into_client_request() else {
        return 0;
    };
    if let Ok(v) = SUBPROTOCOL.parse() {
        req.headers_mut().insert("Sec-WebSocket-Protocol", v);
    }
    let Ok((mut ws, _)) = tokio_tungstenite::connect_async(req).await else {
        return 0;
    };
    let mut received = 0;
    let mut next_sub = 1u64;
    while let Some(Ok(msg)) = ws.next().await {
        match msg {
            Message::Text(t) => {
                let Ok(v) = serde_json::from_str::<serde_json::Value>(&t) else {
                    continue;
                };
                if v["op"] != "advertise" {
                    continue;
                }
                let subs: Vec<_> = v["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .map(|c| {
                        next_sub += 1;
                        serde_json::json!({ "id": next_sub, "channelId": c["id"] })
                    })
                    .collect();
                let m = serde_json::json!({ "op": "subscribe", "subscriptions": subs });
                if ws.send(Message::Text(m.to_string().into())).await.is_err() {
                    break;
                }
            }
            Message::Binary(_) => received += 1,
            Message::Close(_) => break,
            _ => {}
        }
    }
    received
}

fn side(cycles: &[runlog::CycleTiming]) -> Side {
    let wake = cycles
        .iter()
        .filter_map(|c| c.compute_wake_latency_ns)
        .map(|ns| ns.max(0) as u64)
        .collect();
    Side {
        cycles: cycles.len() as u64,
        compute_wake_latency: Spread::of(wake),
        compute: Spread::of(cycles.iter().filter_map(|c| c.compute_ns).collect()),
        sync_to_last_rpdo: Spread::of(cycles.iter().filter_map(|c| c.sync_to_tx_ns).collect()),
        overruns: cycles.iter().filter(|c| c.overrun == Some(true)).count() as u64,
    }
}

/// Runs the bench; see the module doc.
pub fn measure(opts: &Options) -> Result<Report, BenchError> {
    let addr = super::parse_addr("127.0.0.1:0")?;
    let server = LiveServer::start(addr)?;
    let go = Arc::new(AtomicBool::new(false));
    let port = server.addr().port();
    let client_thread = {
        let go = Arc::clone(&go);
        std::thread::Builder::new()
            .name("hilgate-bench-client".to_string())
            .spawn(move || {
                tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                    .map_or(0, |rt| rt.block_on(client(port, go)))
            })
            .map_err(|e| LiveError::Server(format!("cannot start the bench client: {e}")))?
    };
    // The client connects about halfway through the motion (the split is measured, not
    // assumed: see the module doc).
    let timer = {
        let go = Arc::clone(&go);
        let lead = Duration::from_secs_f64(opts.duration_s / 2.0 + 1.0);
        std::thread::spawn(move || {
            std::thread::sleep(lead);
            go.store(true, Ordering::Relaxed);
        })
    };
    let plan = RunPlan {
        config: opts.config.clone(),
        target: Target::InProcess,
        pacing: Pacing::RealTime,
        duration_s: Some(opts.duration_s),
        steady_after_s: 0.0,
        folder: opts.folder.clone(),
        mcap: true,
        quiet: true,
        trajectory_name: "bench".to_string(),
        require_rt: false,
    };
    let result = run::execute_live(&plan, Arc::new(AtomicBool::new(false)), server.attach());
    let _ = timer.join();
    go.store(true, Ordering::Relaxed);
    let split_ns = server.first_client_log_ns();
    let live = server.stop();
    let client_messages = client_thread.join().unwrap_or(0);
    let (summary, _) = result?;
    let mut reader = runlog::RecordReader::open(plan.folder.join("run.mcap"))?
        .only(&[runlog::RecordKind::Cycle]);
    let (mut before, mut after) = (Vec::new(), Vec::new());
    while let Some(r) = reader.next_record()? {
        if let runlog::Record::Cycle(c) = r.record {
            if split_ns.is_some_and(|s| r.log_time_ns > s) {
                after.push(c);
            } else {
                before.push(c);
            }
        }
    }
    Ok(Report {
        duration_s: opts.duration_s,
        cycle_us: opts.config.canopen.cycle_us,
        client_at_s: split_ns.map(|ns| ns as f64 * 1e-9),
        client_messages,
        without_client: side(&before),
        with_client: side(&after),
        live_dropped: live.dropped,
        outcome: summary.fault.unwrap_or(summary.outcome),
    })
}

/// The report as text.
pub fn render(r: &Report) -> String {
    let mut out = format!(
        "hilgate bench live: one paced run of {} s motion, {} us cycle; outcome {}\n",
        r.duration_s, r.cycle_us, r.outcome
    );
    out += &match r.client_at_s {
        Some(t) => format!(
            "client connected at t = {t:.3} s, received {} messages; live tap dropped {}\n",
            r.client_messages, r.live_dropped
        ),
        None => "the client never connected: every cycle is without a client\n".to_string(),
    };
    out +=
        "figure (us)                 side            cycles      p50      p99    p99.9      max\n";
    type Pick = fn(&Side) -> &Option<Spread>;
    let figures: [(&str, Pick); 3] = [
        ("compute wake latency", |s| &s.compute_wake_latency),
        ("compute", |s| &s.compute),
        ("SYNC to last RPDO", |s| &s.sync_to_last_rpdo),
    ];
    for (name, pick) in figures {
        for (label, s) in [
            ("without client", &r.without_client),
            ("with client", &r.with_client),
        ] {
            match pick(s) {
                Some(x) => {
                    out += &format!(
                        "{name:<27} {label:<15} {:>6} {:>8.1} {:>8.1} {:>8.1} {:>8.1}\n",
                        x.samples, x.p50, x.p99, x.p999, x.max
                    );
                }
                None => out += &format!("{name:<27} {label:<15}      0 (none measured)\n"),
            }
        }
    }
    out += &format!(
        "overruns: {} without client, {} with\n",
        r.without_client.overruns, r.with_client.overruns
    );
    out
}
