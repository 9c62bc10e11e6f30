//! Recording and live-view benchmark harness: the 3-skill system (simulator and arbiter at
//! 1 kHz, reach, shoulder roll and joint limits at 100 Hz each), through the real binaries.
//!
//! `cargo bench -p skillfield-tests --bench recording` runs the system four times in one
//! session, alternating plain and with a recorder (every topic) and a viewer (a WebSocket
//! client subscribed to the arm and the field images) attached, each for a window of
//! `SKILLFIELD_BENCH_WINDOW` seconds (default 60), and reports:
//! - messages recorded per topic against the publishers' sequence numbers (lost = gaps),
//! - recorder and viewer CPU (% of one core) and RSS, the file size per minute,
//! - state -> command latency p50/p99 (the simulator's distribution) plain against attached,
//! - the rates the viewer delivered the arm frames and the field images at.
//!
//! Prints a table and writes `target/recording-bench.csv`.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // a harness: a panic is a failed run

use skillfield_tests::{
    Group, Namespace, TempDir, find_processes, launch_for_bench, logged_latency, proc_usage,
    recorded_seq, repo, skillfield_in, three_skill_system, wait_for,
};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Counts the binary messages per subscription of a Foxglove WebSocket client until `stop`.
fn client(
    url: &str,
    topics: &[&str],
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> Vec<(String, usize, f64)> {
    use tungstenite::Message;
    use tungstenite::client::IntoClientRequest;
    let mut req = url.into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let stream = std::net::TcpStream::connect(url.trim_start_matches("ws://")).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let (mut ws, _) = tungstenite::client(req, stream).unwrap();
    let mut ids: BTreeMap<String, u64> = BTreeMap::new();
    let t0 = Instant::now();
    while ids.len() < topics.len() && t0.elapsed() < Duration::from_secs(30) {
        if let Ok(Message::Text(t)) = ws.read() {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            if v["op"] == "advertise" {
                for c in v["channels"].as_array().unwrap() {
                    let topic = c["topic"].as_str().unwrap();
                    if topics.contains(&topic) {
                        ids.insert(topic.into(), c["id"].as_u64().unwrap());
                    }
                }
            }
        }
    }
    let subs: Vec<_> = topics
        .iter()
        .enumerate()
        .filter_map(|(k, t)| Some(serde_json::json!({"id": k, "channelId": ids.get(*t)?})))
        .collect();
    ws.send(Message::Text(
        serde_json::json!({"op": "subscribe", "subscriptions": subs})
            .to_string()
            .into(),
    ))
    .unwrap();
    let mut counts = vec![0usize; topics.len()];
    let start = Instant::now();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        if let Ok(Message::Binary(b)) = ws.read() {
            let id = u32::from_le_bytes(b[1..5].try_into().unwrap()) as usize;
            if let Some(c) = counts.get_mut(id) {
                *c += 1;
            }
        }
    }
    let dt = start.elapsed().as_secs_f64();
    topics
        .iter()
        .zip(counts)
        .map(|(t, n)| (t.to_string(), n, n as f64 / dt))
        .collect()
}

/// One run: the measured rows.
fn measure(dir: &TempDir, attach: bool, window: Duration, tag: &str) -> Vec<(String, String)> {
    let cache = dir.join("cache");
    let ns = Namespace::new("recbench");
    let sys = dir.join("system.toml");
    three_skill_system(None).save(&sys).unwrap();
    let log_path = dir.join(&format!("launch-{tag}.log"));
    let mut group = launch_for_bench(
        &cache,
        &sys,
        ns.name(),
        &["reach", "roll", "limits"],
        &log_path,
    );
    let mut rows: Vec<(String, String)> = Vec::new();
    let file = dir.join(&format!("run-{tag}.mcap"));
    let mut attached = None;
    if attach {
        let rec = Group::spawn(
            &mut skillfield_in(
                &cache,
                &[
                    "record",
                    "--namespace",
                    ns.name(),
                    "--out",
                    file.to_str().unwrap(),
                ],
            ),
            &dir.join(&format!("record-{tag}.log")),
        );
        let view_log = dir.join(&format!("view-{tag}.log"));
        let view = Group::spawn(
            &mut skillfield_in(&cache, &["view", "--namespace", ns.name(), "--port", "0"]),
            &view_log,
        );
        let url = wait_for(Duration::from_secs(30), "the view's URL", || {
            let text = std::fs::read_to_string(&view_log).ok()?;
            let at = text.find("ws://")?;
            Some(text[at..].split_whitespace().next()?.to_string())
        });
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let s2 = stop.clone();
        let client = std::thread::spawn(move || {
            client(
                &url,
                &[
                    "/arm/frames",
                    "/arm/scene",
                    "/dnf/input",
                    "/dnf/output",
                    "/skills/reach/response",
                ],
                s2,
            )
        });
        std::thread::sleep(Duration::from_secs(2));
        attached = Some((rec, view, stop, client));
    }
    let pid = |parts: &[&str]| *find_processes(parts).first().unwrap_or(&0);
    let rec_pid = pid(&["skillfield record --namespace", ns.name()]);
    let view_pid = pid(&["skillfield view --namespace", ns.name()]);
    let before = (
        proc_usage(rec_pid).unwrap_or_default(),
        proc_usage(view_pid).unwrap_or_default(),
    );
    let t0 = Instant::now();
    std::thread::sleep(window);
    let dt = t0.elapsed().as_secs_f64();
    let after = (
        proc_usage(rec_pid).unwrap_or_default(),
        proc_usage(view_pid).unwrap_or_default(),
    );
    if let Some((mut rec, mut view, stop, client)) = attached {
        let hz = 100.0; // USER_HZ
        rows.push((
            "recorder: CPU % of a core / RSS MB".into(),
            format!(
                "{:.1} / {:.1}",
                100.0 * (after.0.0 - before.0.0) as f64 / hz / dt,
                after.0.1 as f64 / 1024.0
            ),
        ));
        rows.push((
            "viewer (1 client): CPU % of a core / RSS MB".into(),
            format!(
                "{:.1} / {:.1}",
                100.0 * (after.1.0 - before.1.0) as f64 / hz / dt,
                after.1.1 as f64 / 1024.0
            ),
        ));
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for (topic, n, rate) in client.join().unwrap() {
            rows.push((
                format!("view: {topic} (messages, per s)"),
                format!("{n}, {rate:.1}"),
            ));
        }
        let started = Instant::now();
        rec.stop(Duration::from_secs(30));
        let secs = started.elapsed().as_secs_f64();
        view.stop(Duration::from_secs(10));
        rows.push((
            "recorder: SIGTERM -> file closed (s)".into(),
            format!("{secs:.2}"),
        ));
        // The file: every topic, counts against the sequence numbers.
        let bytes = std::fs::read(&file).unwrap();
        let mut per: BTreeMap<String, (Vec<u64>, u64, u64)> = BTreeMap::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if let Some(topic) = m.channel.topic.strip_prefix("/bus/") {
                let e = per
                    .entry(topic.to_string())
                    .or_insert((Vec::new(), u64::MAX, 0));
                e.1 = e.1.min(m.log_time);
                e.2 = e.2.max(m.log_time);
                if ["state", "command", "selection", "dnf/input", "status"].contains(&topic)
                    || topic.ends_with("/response")
                {
                    e.0.push(recorded_seq(topic, &m.data));
                }
            }
        }
        let span = per.get("state").map_or(1.0, |e| (e.2 - e.1) as f64 * 1e-9);
        rows.push((
            "file: MB / MB per minute (zstd chunks)".into(),
            format!(
                "{:.1} / {:.1}",
                bytes.len() as f64 / 1e6,
                bytes.len() as f64 / 1e6 * 60.0 / span
            ),
        ));
        for (topic, (seqs, _, _)) in &per {
            if seqs.is_empty() {
                continue;
            }
            let expected = seqs.last().unwrap() - seqs[0] + 1;
            rows.push((
                format!("recorded {topic}: messages / sent in the window / lost"),
                format!(
                    "{} / {expected} / {}",
                    seqs.len(),
                    expected - seqs.len() as u64
                ),
            ));
        }
    }
    group.stop(Duration::from_secs(20));
    let log = std::fs::read_to_string(&log_path).unwrap_or_default();
    let field = |k: &str| logged_latency(&log, k);
    rows.insert(
        0,
        (
            "state->command latency p50 / p99 / max (us)".into(),
            format!(
                "{} / {} / {}",
                field("p50_us"),
                field("p99_us"),
                field("max_us")
            ),
        ),
    );
    rows
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo bench -- --list` and test discovery
    }
    let window = Duration::from_secs(
        std::env::var("SKILLFIELD_BENCH_WINDOW")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(60),
    );
    let dir = TempDir::new("recording-bench");
    let runs = [
        ("plain", measure(&dir, false, window, "plain1")),
        ("attached", measure(&dir, true, window, "attached1")),
        ("plain", measure(&dir, false, window, "plain2")),
        ("attached", measure(&dir, true, window, "attached2")),
    ];
    println!(
        "recording benchmark: 3 skills at 1 kHz, {window:?} per run, plain and with a recorder and a viewer attached"
    );
    let mut csv = String::from("run,metric,value\n");
    for (k, (name, rows)) in runs.iter().enumerate() {
        println!("run {} ({name}):", k + 1);
        for (metric, v) in rows {
            println!("  {metric:<64} {v}");
            csv.push_str(&format!("{},\"{metric}\",\"{v}\"\n", k + 1));
        }
    }
    let out = repo("target/recording-bench.csv");
    let _ = std::fs::create_dir_all(out.parent().unwrap());
    let _ = std::fs::write(&out, csv);
    println!("wrote {}", out.display());
}
