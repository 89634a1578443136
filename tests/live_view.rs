//! The live view (docs/live.md) through the binary and a Foxglove WebSocket client (the
//! `foxglove` crate's server negotiates the subprotocol `foxglove.sdk.v1`, the successor of
//! `foxglove.websocket.v1`, which it no longer accepts): a paced run is advertised with run.mcap's topics and schemas,
//! serves poses and the scene at the run's pace and finishes normally; a recorded file is
//! served at `--speed`; a client that never reads does not hold the run up.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::client::IntoClientRequest;

mod support;
use support::scratch;

const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// A port nobody listens on right now (the OS picks it; freed at once for the server).
fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_hilgate"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start hilgate")
}

type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Connects to the server on `port`, retrying while it is not listening yet.
async fn connect(port: u16) -> Ws {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let mut req = format!("ws://127.0.0.1:{port}")
            .into_client_request()
            .unwrap();
        req.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            SUBPROTOCOL.parse().expect("a header value"),
        );
        match tokio_tungstenite::connect_async(req).await {
            Ok((ws, resp)) => {
                assert_eq!(
                    resp.headers()
                        .get("Sec-WebSocket-Protocol")
                        .and_then(|v| v.to_str().ok()),
                    Some(SUBPROTOCOL)
                );
                return ws;
            }
            Err(e) if Instant::now() < deadline => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(e) => panic!("no live server on port {port}: {e}"),
        }
    }
}

/// The advertised channels by topic: (channel id, the advertisement).
async fn advertised(ws: &mut Ws) -> BTreeMap<String, (u64, Value)> {
    let mut channels = BTreeMap::new();
    let deadline = Instant::now() + Duration::from_secs(30);
    while channels.len() < runlog::TOPICS.len() {
        let left = deadline.saturating_duration_since(Instant::now());
        let msg = tokio::time::timeout(left, ws.next())
            .await
            .expect("the server advertises its channels")
            .expect("the connection stays open")
            .unwrap();
        if let Message::Text(t) = msg {
            let v: Value = serde_json::from_str(&t).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    let topic = c["topic"].as_str().unwrap().to_string();
                    channels.insert(topic, (c["id"].as_u64().unwrap(), c.clone()));
                }
            }
        }
    }
    channels
}

/// Subscribes to `topics` (subscription id = position + 1); returns the ids by topic.
async fn subscribe(
    ws: &mut Ws,
    channels: &BTreeMap<String, (u64, Value)>,
    topics: &[&str],
) -> BTreeMap<u32, String> {
    let subs: Vec<Value> = topics
        .iter()
        .enumerate()
        .map(|(i, t)| json!({ "id": i + 1, "channelId": channels[*t].0 }))
        .collect();
    let msg = json!({ "op": "subscribe", "subscriptions": subs }).to_string();
    ws.send(Message::Text(msg.into())).await.unwrap();
    topics
        .iter()
        .enumerate()
        .map(|(i, t)| (i as u32 + 1, t.to_string()))
        .collect()
}

/// One received message: its topic, time stamp (ns), arrival, payload.
struct Received {
    topic: String,
    t_ns: u64,
    at: Instant,
    payload: Value,
}

/// Every message data frame until the server closes the connection (or `limit`).
async fn receive_all(ws: &mut Ws, subs: &BTreeMap<u32, String>, limit: Duration) -> Vec<Received> {
    let mut out = Vec::new();
    let deadline = Instant::now() + limit;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let Ok(next) = tokio::time::timeout(left, ws.next()).await else {
            panic!("the server did not close the connection within {limit:?}");
        };
        match next {
            Some(Ok(Message::Binary(b))) if b.first() == Some(&1) && b.len() >= 13 => {
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
                let t_ns = u64::from_le_bytes(b[5..13].try_into().unwrap());
                let payload = serde_json::from_slice(&b[13..]).expect("JSON payload");
                out.push(Received {
                    topic: subs[&sub].clone(),
                    t_ns,
                    at: Instant::now(),
                    payload,
                });
            }
            Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return out,
            Some(Ok(_)) => {}
        }
    }
}

fn topic_counts(path: &Path) -> BTreeMap<String, u64> {
    runlog::info(path)
        .unwrap()
        .topics
        .into_iter()
        .map(|t| (t.topic, t.message_count))
        .collect()
}

fn check_advertised_schemas(channels: &BTreeMap<String, (u64, Value)>) {
    for t in &runlog::TOPICS {
        let (_, c) = channels
            .get(t.topic)
            .unwrap_or_else(|| panic!("{} not advertised", t.topic));
        assert_eq!(c["encoding"], "json", "{}", t.topic);
        assert_eq!(c["schemaName"], t.schema_name, "{}", t.topic);
        assert_eq!(c["schemaEncoding"], "jsonschema", "{}", t.topic);
        let schema: Value = serde_json::from_str(c["schema"].as_str().unwrap()).unwrap();
        assert_eq!(Some(schema), runlog::schema(t.schema_name), "{}", t.topic);
    }
}

fn finish(child: Child, limit: Duration) -> (std::process::ExitStatus, Value, String) {
    let started = Instant::now();
    let mut child = child;
    loop {
        if let Some(_status) = child.try_wait().unwrap() {
            break;
        }
        assert!(
            started.elapsed() < limit,
            "hilgate still running after {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let v = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("no JSON on stdout ({e}): {stderr}"));
    (out.status, v, stderr)
}

/// The default configuration with the missed-TPDO limit of the other paced tests and a wide
/// following-error limit: a loaded test machine misses TPDOs and SYNC periods now and then,
/// and the safety stops that follow are not what these tests are about.
fn tolerant_config(dir: &Path) -> PathBuf {
    let text = include_str!("../config/default.toml")
        .replacen(
            "max_missed_tpdo_cycles = 3",
            "max_missed_tpdo_cycles = 50",
            1,
        )
        .replacen(
            "max_following_error_mm = 2.0",
            "max_following_error_mm = 50.0",
            1,
        );
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("config.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// One hilgate process at a time in this binary (two cores shared with other builds: a
/// paced run competing with a lockstep one misses its deadlines).
static ONE_AT_A_TIME: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

fn run_args<'a>(config: &'a str, out: &'a str, port: &'a str, duration: &'a str) -> Vec<&'a str> {
    vec![
        "run",
        "--config",
        config,
        "--realtime",
        "--duration-s",
        duration,
        "--foxglove",
        port,
        "--no-plots",
        "--json",
        "--out",
        out,
        "--name",
        "live",
    ]
}

#[tokio::test(flavor = "current_thread")]
async fn a_client_of_a_paced_run_gets_the_topics_and_poses_at_the_run_pace() {
    let dir = scratch("live", "paced");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let _one = ONE_AT_A_TIME.lock().await;
    let config = tolerant_config(&scratch("live", "paced-config"));
    let config = config.to_str().unwrap();
    let out = dir.to_str().unwrap().to_string();
    let child = spawn(&run_args(config, &out, &addr, "3"));
    let mut ws = connect(port).await;
    let channels = advertised(&mut ws).await;
    check_advertised_schemas(&channels);
    let subs = subscribe(
        &mut ws,
        &channels,
        &["/pose/desired", "/pose/measured", "/tf"],
    )
    .await;
    let got = receive_all(&mut ws, &subs, Duration::from_secs(120)).await;
    let (status, summary, stderr) = finish(child, Duration::from_secs(60));
    assert!(status.success(), "{stderr}");
    assert_eq!(summary["outcome"], "completed", "{summary}");
    assert_eq!(summary["live"]["clients"], 1, "{summary}");
    let file = topic_counts(&PathBuf::from(&out).join("live/run.mcap"));
    for topic in ["/pose/desired", "/pose/measured", "/tf"] {
        let mine: Vec<&Received> = got.iter().filter(|r| r.topic == topic).collect();
        let logged = file[topic];
        // All but what went out before the subscription (the start-up, before the motion).
        assert!(
            mine.len() as u64 * 10 >= logged * 8 && mine.len() as u64 <= logged,
            "{topic}: {} received of {logged} logged",
            mine.len()
        );
        assert!(
            mine.windows(2).all(|w| w[0].t_ns < w[1].t_ns),
            "{topic}: time stamps advance"
        );
        // At the run's pace: the time stamps span about the wall time they arrived over.
        let stamped = (mine.last().unwrap().t_ns - mine[0].t_ns) as f64 * 1e-9;
        let arrived = (mine.last().unwrap().at - mine[0].at).as_secs_f64();
        assert!(stamped > 2.5, "{topic}: {stamped} s of time stamps");
        assert!(
            (arrived - stamped).abs() < 0.25 * stamped,
            "{topic}: {stamped:.3} s of time stamps arrived over {arrived:.3} s"
        );
    }
    let pose = &got
        .iter()
        .find(|r| r.topic == "/pose/measured")
        .unwrap()
        .payload;
    assert_eq!(pose["which"], "measured");
    let tf = &got.iter().rfind(|r| r.topic == "/tf").unwrap().payload;
    let frames: Vec<&str> = tf["transforms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["child_frame_id"].as_str().unwrap())
        .collect();
    for f in [
        "platform",
        "platform_desired",
        "slider_1",
        "slider_4",
        "leg_3",
    ] {
        assert!(frames.contains(&f), "{f} in {frames:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "current_thread")]
async fn a_recorded_file_is_served_at_ten_times_its_pace_with_its_scene() {
    let _one = ONE_AT_A_TIME.lock().await;
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/circle/run.mcap");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let child = spawn(&[
        "replay",
        file.to_str().unwrap(),
        "--foxglove",
        &addr,
        "--speed",
        "10",
        "--json",
    ]);
    let mut ws = connect(port).await;
    let channels = advertised(&mut ws).await;
    check_advertised_schemas(&channels);
    let subs = subscribe(
        &mut ws,
        &channels,
        &["/pose/desired", "/chain/4", "/tf", "/scene"],
    )
    .await;
    let started = Instant::now();
    let got = receive_all(&mut ws, &subs, Duration::from_secs(120)).await;
    let took = started.elapsed().as_secs_f64();
    let (status, v, stderr) = finish(child, Duration::from_secs(30));
    assert!(status.success(), "{stderr}");
    let counts = topic_counts(&file);
    let n = |t: &str| got.iter().filter(|r| r.topic == t).count() as u64;
    // Every message, but for a few the server's per-client backlog may drop when the test
    // client falls behind on a loaded machine.
    for t in ["/pose/desired", "/chain/4"] {
        assert!(
            n(t) <= counts[t] && n(t) * 100 >= counts[t] * 95,
            "{t}: {} served of {}",
            n(t),
            counts[t]
        );
    }
    // The fixture predates the scene: derived on the fly, 50 Hz of the recorded time.
    let span_s = v["played"]["recorded_span_us"].as_f64().unwrap() * 1e-6;
    assert!(
        n("/tf") as f64 > 0.9 * span_s * 50.0,
        "{} /tf for {span_s} s",
        n("/tf")
    );
    assert!(n("/scene") > 0);
    assert!(
        took > 0.8 * span_s / 10.0,
        "played {span_s} s in {took} s at speed 10"
    );
    assert!(
        took < 5.0 + span_s / 10.0,
        "played {span_s} s in {took} s at speed 10"
    );
    assert_eq!(v["played"]["clients"], 1, "{v}");
}

#[tokio::test(flavor = "current_thread")]
async fn a_client_that_never_reads_does_not_hold_the_run_up() {
    let dir = scratch("live", "stalled");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let _one = ONE_AT_A_TIME.lock().await;
    let config = tolerant_config(&scratch("live", "stalled-config"));
    let config = config.to_str().unwrap();
    let out = dir.to_str().unwrap().to_string();
    let started = Instant::now();
    let child = spawn(&run_args(config, &out, &addr, "2"));
    let mut ws = connect(port).await;
    let channels = advertised(&mut ws).await;
    let all: Vec<&str> = runlog::TOPICS.iter().map(|t| t.topic).collect();
    subscribe(&mut ws, &channels, &all).await;
    // Never read again: the server's send buffer and the client's receive buffer fill.
    let (status, summary, stderr) = finish(child, Duration::from_secs(90));
    let took = started.elapsed().as_secs_f64();
    assert!(status.success(), "{stderr}");
    assert_eq!(summary["outcome"], "completed", "{summary}");
    assert_eq!(summary["live"]["clients"], 1, "{summary}");
    // It ended on time (2 s of motion, the start-up, the calibration hold): the server did
    // not wait for the client, at the end either.
    assert!(took < 30.0, "{took} s");
    drop(ws);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_foxglove_address_is_exit_2_naming_the_flag() {
    let _one = ONE_AT_A_TIME.blocking_lock();
    let o = support::hilgate(&["run", "--foxglove", "localhost", "--duration-s", "1"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("--foxglove localhost") && e.contains("IP:PORT"),
        "{e}"
    );
    let o = support::hilgate(&["replay", "x.mcap", "--foxglove", "--speed", "0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--speed 0"));
}

#[test]
fn a_port_in_use_is_exit_2_before_the_run_starts() {
    let _one = ONE_AT_A_TIME.blocking_lock();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let dir = scratch("live", "port-in-use");
    let o = support::hilgate(&[
        "run",
        "--foxglove",
        &addr,
        "--duration-s",
        "1",
        "--out",
        dir.to_str().unwrap(),
        "--name",
        "x",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("--foxglove") && e.contains("cannot listen"),
        "{e}"
    );
    assert!(!e.contains("panicked"), "{e}");
    assert!(!dir.join("x/run.mcap").exists(), "the run did not start");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every topic of the layout and every plotted field path, as (topic, fields).
fn layout_references(layout: &Value, topics: &[String]) -> Vec<(String, Vec<String>)> {
    let split = |path: &str| -> (String, Vec<String>) {
        let topic = topics
            .iter()
            .filter(|t| path == t.as_str() || path.starts_with(&format!("{t}.")))
            .max_by_key(|t| t.len())
            .unwrap_or_else(|| panic!("layout path {path}: no such topic in run.mcap"))
            .clone();
        let rest = path[topic.len()..].trim_start_matches('.');
        let fields = rest
            .split('.')
            .filter(|f| !f.is_empty())
            .map(str::to_string);
        (topic, fields.collect())
    };
    let mut refs = Vec::new();
    for (id, panel) in layout["configById"].as_object().unwrap() {
        if id.starts_with("Plot!") {
            for p in panel["paths"].as_array().unwrap() {
                refs.push(split(p["value"].as_str().unwrap()));
            }
        } else if id.starts_with("RosOut!") {
            refs.push(split(panel["topicToRender"].as_str().unwrap()));
        } else if id.starts_with("3D!") {
            for t in panel["topics"].as_object().unwrap().keys() {
                refs.push(split(t));
            }
        }
    }
    refs
}

#[test]
fn every_topic_and_field_the_layout_plots_is_in_a_run_mcap() {
    let _one = ONE_AT_A_TIME.blocking_lock();
    let dir = scratch("live", "layout");
    let o = support::hilgate(&[
        "run",
        "--duration-s",
        "0.3",
        "--no-plots",
        "--json",
        "--out",
        dir.to_str().unwrap(),
        "--name",
        "layout",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(dir.join("layout/run.mcap")).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let mut schemas = BTreeMap::new();
    for c in summary.channels.values() {
        let s = c.schema.as_ref().expect("every channel has a schema");
        let doc: Value = serde_json::from_slice(&s.data).unwrap();
        schemas.insert(c.topic.clone(), doc);
    }
    let topics: Vec<String> = schemas.keys().cloned().collect();
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("foxglove/hilgate-layout.json"),
    )
    .unwrap();
    let layout: Value = serde_json::from_str(&text).unwrap();
    let refs = layout_references(&layout, &topics);
    assert!(refs.len() >= 20, "{refs:?}");
    for (topic, fields) in &refs {
        let mut at = &schemas[topic];
        for f in fields {
            at = at["properties"]
                .get(f)
                .unwrap_or_else(|| panic!("layout: {topic}.{} has no field {f}", fields.join(".")));
        }
    }
    // The panels the note promises: the scene, each axis, each chain, the cycle, the log.
    let plotted: Vec<String> = refs
        .iter()
        .map(|(t, f)| format!("{t}.{}", f.join(".")))
        .collect();
    for want in [
        "/pose/measured.y_mm",
        "/pose/desired.z_mm",
        "/pose/measured.beta_deg",
        "/chain/1.u",
        "/chain/4.force_n",
        "/cycle.compute_ns",
        "/log.",
        "/scene.",
        "/tf.",
    ] {
        assert!(
            plotted.iter().any(|p| p == want),
            "{want} not in the layout: {plotted:?}"
        );
    }
    for n in 1..=4 {
        assert!(
            plotted
                .iter()
                .any(|p| p.starts_with(&format!("/chain/{n}."))),
            "chain {n}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
