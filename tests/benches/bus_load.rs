//! Bus load harness: what the paper's Exp. 2 system (config/systems/icub_exp2.toml: reach and
//! joint limits) puts on the bus while it reaches, through the real binaries.
//!
//! `cargo bench -p skillfield-tests --bench bus_load` launches the system, records every topic
//! for a window of `SKILLFIELD_BENCH_WINDOW` seconds (default 6) while the reach target moves
//! to a new point every 2 s (so responses change as well as repeat), and reports:
//! - bytes per second and messages per second on each topic (the recorded message bytes:
//!   header and payload, as they travelled), and the skills' responses together,
//! - CPU (% of one core) and RSS of each process over the window,
//! - state -> command latency p50/p99/max (the simulator's distribution, whole run).
//!
//! Prints a table and writes `target/bus-load-bench.csv` (`SKILLFIELD_BENCH_TAG` names the
//! run in the file, e.g. `before` and `after` of a change).
#![allow(clippy::unwrap_used)] // a harness: a panic is a failed run
#![allow(clippy::too_many_lines)] // a harness reads as one scenario

use skillfield_tests::{
    Group, Namespace, TempDir, find_processes, launch_for_bench, logged_latency, ok_in, proc_usage,
    repo, skillfield_in,
};
use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, Instant};

/// The targets the reach moves through during the window: reachable points, from
/// `skillfield babble --robot config/robots/icub_right_arm.toml --random 3 --seed 1 --targets`.
const TARGETS: [&str; 3] = [
    "hand=-0.1744,0.4058,0.2719",
    "hand=0.0595,0.2420,0.4315",
    "hand=-0.2299,0.3733,0.0868",
];

/// The content and units of a recorded field message (`None` for other topics).
fn field_of(
    decl: &skillfield_bus::TopicDecl,
    bytes: &[u8],
) -> Option<(skillfield_bus::Content, Vec<skillfield_bus::Unit>)> {
    use skillfield_bus::raw::slice_parts;
    use skillfield_bus::{DnfInputHeader, ResponseHeader, SelectionHeader, SliceHeader, topics};
    fn parts<H: SliceHeader>(
        bytes: &[u8],
    ) -> Option<(skillfield_bus::Content, Vec<skillfield_bus::Unit>)> {
        slice_parts::<H>(bytes).map(|(h, u)| (*h.content(), u))
    }
    match decl.pattern {
        p if p == topics::RESPONSE.pattern => parts::<ResponseHeader>(bytes),
        p if p == topics::SELECTION.pattern => parts::<SelectionHeader>(bytes),
        p if p == topics::DNF_INPUT.pattern => parts::<DnfInputHeader>(bytes),
        _ => None,
    }
}

fn main() {
    let window: f64 = std::env::var("SKILLFIELD_BENCH_WINDOW")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(6.0);
    let tag = std::env::var("SKILLFIELD_BENCH_TAG").unwrap_or_else(|_| "run".into());
    let dir = TempDir::new("busload");
    let cache = dir.join("cache");
    let ns = Namespace::new("busload");
    let sys = repo("config/systems/icub_exp2.toml");
    let log_path = dir.join("launch.log");
    let mut group = launch_for_bench(&cache, &sys, ns.name(), &["reach", "limits"], &log_path);
    let file = dir.join("run.mcap");
    let mut rec = Group::spawn(
        &mut skillfield_in(
            &cache,
            &[
                "record",
                "--namespace",
                ns.name(),
                "--out",
                file.to_str().unwrap(),
                "--duration",
                &format!("{}", window + 1.0),
            ],
        ),
        &dir.join("record.log"),
    );
    std::thread::sleep(Duration::from_millis(500));
    let procs: Vec<(&str, Vec<String>)> = vec![
        ("simulator", vec!["service simulator".into()]),
        ("arbiter", vec!["service arbiter".into()]),
        (
            "skill reach",
            vec!["service skill".into(), "--name reach".into()],
        ),
        (
            "skill limits",
            vec!["service skill".into(), "--name limits".into()],
        ),
        ("recorder", vec!["record --namespace".into()]),
    ];
    let pids: Vec<(&str, u32)> = procs
        .iter()
        .map(|(label, parts)| {
            let mut parts: Vec<&str> = parts.iter().map(String::as_str).collect();
            parts.push(ns.name());
            (*label, *find_processes(&parts).first().unwrap_or(&0))
        })
        .collect();
    let before: Vec<_> = pids
        .iter()
        .map(|(_, p)| proc_usage(*p).unwrap_or_default())
        .collect();
    let t0 = Instant::now();
    let mut k = 0;
    while t0.elapsed().as_secs_f64() < window {
        ok_in(
            &cache,
            &[
                "task",
                "set",
                TARGETS[k % TARGETS.len()],
                "--namespace",
                ns.name(),
            ],
        );
        k += 1;
        let next = Duration::from_secs_f64((2.0 * k as f64).min(window));
        std::thread::sleep(next.saturating_sub(t0.elapsed()));
    }
    let dt = t0.elapsed().as_secs_f64();
    let after: Vec<_> = pids
        .iter()
        .map(|(_, p)| proc_usage(*p).unwrap_or_default())
        .collect();
    rec.stop(Duration::from_secs(30));
    group.stop(Duration::from_secs(20));

    let mut rows: Vec<(String, String)> = Vec::new();
    let log = std::fs::read_to_string(&log_path).unwrap_or_default();
    let field = |k: &str| logged_latency(&log, k);
    rows.push((
        "state->command latency p50 / p99 / max (us)".into(),
        format!(
            "{} / {} / {}",
            field("p50_us"),
            field("p99_us"),
            field("max_us")
        ),
    ));
    for (((label, _), b), a) in pids.iter().zip(&before).zip(&after) {
        let hz = 100.0; // USER_HZ
        rows.push((
            format!("{label}: CPU % of a core / RSS MB"),
            format!(
                "{:.1} / {:.1}",
                100.0 * a.0.saturating_sub(b.0) as f64 / hz / dt,
                a.1 as f64 / 1024.0
            ),
        ));
    }
    // The recording: bytes and messages per topic over the state topic's span.
    let bytes = std::fs::read(&file).unwrap();
    let mut per: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    // Per field topic, over the messages that carry a content: (messages, units, runs of
    // consecutive units, the field's units): what other encodings would cost.
    let mut forms: BTreeMap<String, (u64, u64, u64, u64)> = BTreeMap::new();
    let (mut first, mut last) = (u64::MAX, 0);
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if let Some(topic) = m.channel.topic.strip_prefix("/bus/") {
            let e = per.entry(topic.to_string()).or_default();
            e.0 += 1;
            e.1 += m.data.len() as u64;
            if let Some((decl, _)) = skillfield_bus::topics::topic_of(topic)
                && let Some((content, units)) = field_of(decl, &m.data)
                && content.carried.get()
            {
                let f = forms.entry(topic.to_string()).or_default();
                f.0 += 1;
                f.1 += units.len() as u64;
                f.2 += units
                    .iter()
                    .enumerate()
                    .filter(|(k, u)| *k == 0 || units[k - 1].index + 1 != u.index)
                    .count() as u64;
                f.3 += u64::from(content.units);
            }
            if topic == "state" {
                first = first.min(m.log_time);
                last = last.max(m.log_time);
            }
        }
    }
    let span = (last.saturating_sub(first)) as f64 * 1e-9;
    assert!(
        span > 0.5,
        "the recording holds under half a second of state"
    );
    rows.push(("recorded span (s)".into(), format!("{span:.2}")));
    let mut responses = (0, 0);
    let mut total = 0;
    for (topic, (n, b)) in &per {
        total += b;
        if topic.ends_with("/response") {
            responses.0 += n;
            responses.1 += b;
        }
        rows.push((
            format!("bus {topic}: bytes/s / messages/s"),
            format!("{:.0} / {:.1}", *b as f64 / span, *n as f64 / span),
        ));
    }
    rows.push((
        "bus: skills' responses together: bytes/s / messages/s".into(),
        format!(
            "{:.0} / {:.1}",
            responses.1 as f64 / span,
            responses.0 as f64 / span
        ),
    ));
    rows.push((
        "bus: every topic together: bytes/s".into(),
        format!("{:.0}", total as f64 / span),
    ));
    for (topic, (n, units, runs, field)) in &forms {
        let n = (*n).max(1) as f64;
        rows.push((
            format!("{topic}, per carried content: units / runs / field units"),
            format!(
                "{:.0} / {:.0} / {:.0}",
                *units as f64 / n,
                *runs as f64 / n,
                *field as f64 / n
            ),
        ));
        rows.push((
            format!("{topic}, payload bytes as units / as runs / dense"),
            format!(
                "{:.0} / {:.0} / {:.0}",
                8.0 * *units as f64 / n,
                (4.0 * *units as f64 + 8.0 * *runs as f64) / n,
                4.0 * *field as f64 / n
            ),
        ));
    }

    println!("bus load, config/systems/icub_exp2.toml, window {window} s, run {tag}");
    let width = rows.iter().map(|r| r.0.len()).max().unwrap_or(0);
    for (k, v) in &rows {
        println!("  {k:<width$}  {v}");
    }
    let out = repo("target/bus-load-bench.csv");
    let new = !out.exists();
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&out)
        .unwrap();
    if new {
        writeln!(f, "run,what,value").unwrap();
    }
    for (k, v) in &rows {
        writeln!(f, "{tag},\"{k}\",\"{v}\"").unwrap();
    }
    println!("appended to {}", out.display());
}
