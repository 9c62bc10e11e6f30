//! Recording, replay and the live view through the real binaries: `skillfield record` on a
//! running system (a task, a skill joining and leaving), the file read back with the `mcap`
//! crate, `replay` into a fresh namespace, a killed recorder's file, and `view` checked with a
//! Foxglove WebSocket client.
//!
//! Same rules as the runtime tests: a namespace per test, hard deadlines, guards that stop
//! every process, one test at a time.
#![allow(clippy::unwrap_used)]
#![allow(clippy::too_many_lines)] // a test or a harness reads as one scenario // test helpers may unwrap: a panic is a test failure

use skillfield_bus::raw::RawMessage;
use skillfield_bus::{Bus, State};
use skillfield_tests::{Group, Namespace, TempDir, recorded_seq, signal, wait_for};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

mod common;
use common::*;

/// One channel of a recording as the `mcap` crate reads it.
#[derive(Debug, Default)]
struct Channel {
    message_encoding: String,
    schema_name: String,
    schema_encoding: String,
    schema: Vec<u8>,
    messages: Vec<(u64, Vec<u8>)>,
}

/// Every channel of an MCAP file by topic; panics unless the file reads to its end.
fn read_mcap(path: &Path) -> BTreeMap<String, Channel> {
    let bytes = std::fs::read(path).unwrap();
    let mut out: BTreeMap<String, Channel> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let ch = out.entry(m.channel.topic.clone()).or_insert_with(|| {
            let s = m.channel.schema.as_ref();
            Channel {
                message_encoding: m.channel.message_encoding.clone(),
                schema_name: s.map(|s| s.name.clone()).unwrap_or_default(),
                schema_encoding: s.map(|s| s.encoding.clone()).unwrap_or_default(),
                schema: s.map(|s| s.data.to_vec()).unwrap_or_default(),
                ..Default::default()
            }
        });
        ch.messages.push((m.log_time, m.data.to_vec()));
    }
    out
}

/// The cached reach skill file (trained by the first launch of this binary).
fn reach_file() -> PathBuf {
    std::fs::read_dir(cache())
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|x| x == "skill"))
        .expect("a trained skill in the cache")
}

fn record(ns: &str, out: &Path, log: &Path, extra: &[&str]) -> Group {
    let mut args = vec!["record", "--namespace", ns, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    Group::spawn(&mut sf(&args), log)
}

/// A recorder's log says it has started reading (its first scan listed the topics).
fn wait_file(path: &Path) {
    wait_for(DEADLINE, "the recorder's file", || {
        path.exists().then_some(())
    });
    std::thread::sleep(Duration::from_millis(500));
}

#[test]
fn a_recording_holds_every_topic_and_replays_exactly() {
    let _serial = serial();
    let dir = TempDir::new("record");
    let ns = Namespace::new("record");
    let mut sys = launch(&ns, &dir);
    let file = dir.join("run.mcap");
    let mut rec = record(&sys.ns, &file, &dir.join("record.log"), &[]);
    wait_file(&PathBuf::from(format!("{}.part", file.display())));

    // A task, a skill that joins and leaves, another target.
    let t = targets();
    reach_target(&sys.ns, t[0]);
    let out = ok(&[
        "skill",
        "start",
        reach_file().to_str().unwrap(),
        "--name",
        "late",
        "--priority",
        "0.5",
        "--namespace",
        &sys.ns,
    ]);
    let _late = KillOnDrop(skill_pid(&out));
    std::thread::sleep(Duration::from_millis(600));
    stop_skill(&sys.ns, "late", &skill_log(&out));
    reach_target(&sys.ns, t[1]);
    let status = rec.stop(Duration::from_secs(10));
    assert!(
        status.is_some_and(|s| s.success()),
        "SIGTERM closes the recording cleanly: {}",
        std::fs::read_to_string(dir.join("record.log")).unwrap_or_default()
    );
    let summary = std::fs::read_to_string(dir.join("record.log")).unwrap();
    assert!(
        !Path::new(&format!("{}.part", file.display())).exists(),
        "renamed when closed"
    );

    let chans = read_mcap(&file);
    // Every topic of the namespace, the late skill's included.
    for topic in [
        "state",
        "command",
        "selection",
        "dnf/input",
        "tasks/request",
        "tasks",
        "status",
        "system",
        "skills/reach/response",
        "skills/reach/info",
        "skills/late/response",
        "skills/late/info",
    ] {
        let ch = chans
            .get(&format!("/bus/{topic}"))
            .unwrap_or_else(|| panic!("/bus/{topic} missing: {:?}", chans.keys()));
        assert_eq!(ch.message_encoding, "skillfield-bus");
        assert!(
            ch.schema_name.starts_with("skillfield::"),
            "{topic}: {}",
            ch.schema_name
        );
        let layout: serde_json::Value = serde_json::from_slice(&ch.schema).unwrap();
        assert_eq!(layout["type"], ch.schema_name.as_str());
        // Its count is what the summary printed.
        assert!(
            summary.contains(&format!("  {topic}: {}\n", ch.messages.len())),
            "{topic}: {} messages, summary:\n{summary}",
            ch.messages.len()
        );
    }
    for (topic, ch) in &chans {
        assert!(
            ch.messages.windows(2).all(|w| w[0].0 <= w[1].0),
            "{topic}: log times go back"
        );
        match ch.message_encoding.as_str() {
            "json" => {
                assert_eq!(ch.schema_encoding, "jsonschema", "{topic}");
                let schema: serde_json::Value = serde_json::from_slice(&ch.schema).unwrap();
                assert_eq!(schema["type"], "object", "{topic}");
                for (_, m) in &ch.messages {
                    let _: serde_json::Value = serde_json::from_slice(m).unwrap();
                }
            }
            "protobuf" => {
                assert_eq!(ch.schema_encoding, "protobuf", "{topic}");
                assert!(
                    ch.schema_name.starts_with("foxglove."),
                    "{topic}: {}",
                    ch.schema_name
                );
                assert!(!ch.schema.is_empty());
            }
            "skillfield-bus" => {}
            other => panic!("{topic}: encoding {other}"),
        }
    }
    // No message lost: the counted topics' sequence numbers are consecutive, and the late
    // skill was recorded from its first response on.
    for topic in [
        "state",
        "command",
        "selection",
        "dnf/input",
        "status",
        "skills/reach/response",
        "skills/late/response",
    ] {
        let seqs: Vec<u64> = chans[&format!("/bus/{topic}")]
            .messages
            .iter()
            .map(|(_, m)| recorded_seq(topic, m))
            .collect();
        let gaps: Vec<_> = seqs.windows(2).filter(|w| w[1] != w[0] + 1).collect();
        assert!(
            gaps.is_empty(),
            "{topic}: {} messages, gaps {:?}",
            seqs.len(),
            &gaps[..gaps.len().min(5)]
        );
    }
    // The late skill is taken in at its announcement: its recording starts with the response
    // current when the recorder subscribed (the topic's history of 1) and goes on without a
    // gap (above). Nothing makes the skill wait for the recorder, so that first response is
    // its first only if the recorder subscribed before the second went out (10 ms later at
    // 100 Hz); it failed as 2 in 2 of about 6 full runs on a loaded machine. The bound is
    // the announcement's promise: within 200 ms (20 responses) of the skill's start.
    let first_late = recorded_seq(
        "late/response",
        &chans["/bus/skills/late/response"].messages[0].1,
    );
    assert!(
        (1..=20).contains(&first_late),
        "the late skill's first recorded response is its {first_late}th"
    );
    // The viewer channels: the arm, the field images, the plots and the table.
    for (topic, schema) in [
        ("/arm/frames", "foxglove.FrameTransforms"),
        ("/arm/scene", "foxglove.SceneUpdate"),
        ("/dnf/input", "foxglove.RawImage"),
        ("/dnf/output", "foxglove.RawImage"),
        ("/skills/reach/response", "foxglove.RawImage"),
        ("/arm/joints", "skillfield.Joints"),
        ("/arm/command", "skillfield.Joints"),
        ("/arm/hand_error", "skillfield.HandError"),
        ("/skills", "skillfield.Skills"),
        ("/status", "skillfield.Status"),
    ] {
        let ch = chans
            .get(topic)
            .unwrap_or_else(|| panic!("{topic} missing"));
        assert_eq!(ch.schema_name, schema, "{topic}");
        assert!(!ch.messages.is_empty(), "{topic}");
    }
    // The hand error ends below 2 mm (the last target was reached).
    let last: serde_json::Value =
        serde_json::from_slice(&chans["/arm/hand_error"].messages.last().unwrap().1).unwrap();
    assert!(last["error_mm"].as_f64().unwrap() < 2.0, "{last}");
    // Images are drawn at about 20 Hz, not at the control rate.
    let img = &chans["/dnf/output"].messages;
    let span = (img.last().unwrap().0 - img[0].0) as f64 * 1e-9;
    assert!(
        (img.len() as f64) < 25.0 * span + 2.0,
        "{} images in {span} s",
        img.len()
    );
    sys.group.stop(Duration::from_secs(10));

    // Replay into a fresh namespace: a reader sees the recorded states, same bytes, same
    // order, at the recorded pace.
    let ns2 = Namespace::new("replay");
    let bus = Bus::open(ns2.name(), "test").unwrap();
    // The reader exists before the replay (the topic is made here, the replay opens it).
    let _make = bus.subscriber::<State>().unwrap();
    let live = bus.topic("state").unwrap().unwrap();
    let reader = bus.raw_subscriber(&live).unwrap();
    let mut replay = Group::spawn(
        &mut sf(&["replay", file.to_str().unwrap(), "--namespace", ns2.name()]),
        &dir.join("replay.log"),
    );
    let recorded = &chans["/bus/state"].messages;
    let mut got: Vec<(Instant, RawMessage)> = Vec::new();
    let until = Instant::now() + Duration::from_secs(120);
    while got.len() < recorded.len() && Instant::now() < until {
        while let Some(m) = reader.next().unwrap() {
            got.push((Instant::now(), m));
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    wait_for(DEADLINE, "the replay to end", || {
        (!replay.running()).then_some(())
    });
    let _ = replay.stop(Duration::from_secs(1));
    assert_eq!(got.len(), recorded.len(), "every state arrives");
    for (k, ((_, m), (_, r))) in got.iter().zip(recorded).enumerate() {
        assert!(&m.bytes == r, "state {k} differs");
    }
    let played = got.last().unwrap().0.duration_since(got[0].0).as_secs_f64();
    let was = (recorded.last().unwrap().0 - recorded[0].0) as f64 * 1e-9;
    assert!(
        (played - was).abs() < 0.05 * was + 0.25,
        "replayed {played:.3} s of states recorded over {was:.3} s"
    );
    let text = std::fs::read_to_string(dir.join("replay.log")).unwrap();
    let total: usize = chans
        .values()
        .filter(|c| c.message_encoding == "skillfield-bus")
        .map(|c| c.messages.len())
        .sum();
    assert!(
        text.contains(&format!("replayed {total} messages")),
        "{text}"
    );

    // A truncated copy replays what it holds and says so; a file that is no MCAP is refused.
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let out = ok(&[
        "replay",
        cut.to_str().unwrap(),
        "--namespace",
        ns2.name(),
        "--speed",
        "50",
    ]);
    assert!(out.contains("truncated"), "{out}");
    let err = fails(&[
        "replay",
        dir.join("record.log").to_str().unwrap(),
        "--namespace",
        ns2.name(),
    ]);
    assert!(err.contains("record.log: not an MCAP file"), "{err}");
}

#[test]
fn a_killed_recorder_leaves_a_file_readable_up_to_its_last_chunk() {
    let _serial = serial();
    let dir = TempDir::new("killrec");
    let ns = Namespace::new("killrec");
    let mut sys = launch(&ns, &dir);
    let file = dir.join("run.mcap");
    let part = PathBuf::from(format!("{}.part", file.display()));
    let mut rec = record(&sys.ns, &file, &dir.join("record.log"), &[]);
    wait_file(&part);
    reach_target(&sys.ns, targets()[0]);
    std::thread::sleep(Duration::from_millis(1500));
    signal(rec.pid(), nix::sys::signal::Signal::SIGKILL);
    wait_for(DEADLINE, "the recorder to die", || {
        (!rec.running()).then_some(())
    });
    assert!(
        !file.exists() && part.exists(),
        "the killed recorder left {}",
        part.display()
    );
    // Replayed: what the flushed chunks hold (at least the first second's states), and the
    // end is reported.
    let ns2 = Namespace::new("killrep");
    let out = ok(&[
        "replay",
        part.to_str().unwrap(),
        "--namespace",
        ns2.name(),
        "--speed",
        "50",
    ]);
    assert!(out.contains("truncated"), "{out}");
    let n: u64 = out.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!(n > 1000, "{out}");
    // The system never noticed.
    assert!(sys.group.running());
    reach_target(&sys.ns, targets()[1]);
    sys.group.stop(Duration::from_secs(10));
}

/// A Foxglove WebSocket client: connects with the `foxglove.sdk.v1` subprotocol.
fn connect(url: &str) -> tungstenite::WebSocket<std::net::TcpStream> {
    use tungstenite::client::IntoClientRequest;
    let mut req = url.into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let addr = url.trim_start_matches("ws://");
    let stream = std::net::TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let (ws, resp) = tungstenite::client(req, stream).unwrap();
    assert_eq!(
        resp.headers().get("Sec-WebSocket-Protocol").unwrap(),
        "foxglove.sdk.v1"
    );
    ws
}

#[test]
fn the_live_view_speaks_the_foxglove_protocol() {
    use tungstenite::Message;
    let _serial = serial();
    let dir = TempDir::new("view");
    let ns = Namespace::new("view");
    let mut sys = launch(&ns, &dir);
    let log = dir.join("view.log");
    let mut view = Group::spawn(
        &mut sf(&["view", "--namespace", &sys.ns, "--port", "0"]),
        &log,
    );
    let url = wait_for(DEADLINE, "the view's URL", || {
        let text = std::fs::read_to_string(&log).ok()?;
        let at = text.find("ws://")?;
        Some(text[at..].split_whitespace().next()?.to_string())
    });
    let mut ws = connect(&url);
    // serverInfo, then the advertisements (channels appear as their first message is logged).
    let mut channels: BTreeMap<String, u64> = BTreeMap::new();
    let mut server_info = false;
    wait_for(DEADLINE, "channels advertised", || {
        if let Ok(Message::Text(t)) = ws.read() {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            match v["op"].as_str() {
                Some("serverInfo") => server_info = true,
                Some("advertise") => {
                    for c in v["channels"].as_array().unwrap() {
                        channels.insert(
                            c["topic"].as_str().unwrap().into(),
                            c["id"].as_u64().unwrap(),
                        );
                    }
                }
                _ => {}
            }
        }
        (channels.contains_key("/arm/frames") && channels.contains_key("/dnf/output")).then_some(())
    });
    assert!(server_info, "serverInfo came first");
    let sub = serde_json::json!({"op": "subscribe", "subscriptions": [
        {"id": 1, "channelId": channels["/arm/frames"]},
        {"id": 2, "channelId": channels["/dnf/output"]},
    ]});
    ws.send(Message::Text(sub.to_string().into())).unwrap();
    // Move the arm; count the messages of both subscriptions meanwhile.
    ok(&[
        "task",
        "set",
        &{
            let t = targets()[1];
            format!("hand={},{},{}", t[0], t[1], t[2])
        },
        "--namespace",
        &sys.ns,
    ]);
    let mut counts = [0usize; 3];
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(2) {
        if let Ok(Message::Binary(b)) = ws.read() {
            assert_eq!(b[0], 1, "a message data frame");
            let id = u32::from_le_bytes(b[1..5].try_into().unwrap()) as usize;
            assert!(id == 1 || id == 2, "subscription {id}");
            counts[id] += 1;
        }
    }
    assert!(
        counts[1] > 20 && counts[2] > 5,
        "frames {} / images {} in 2 s",
        counts[1],
        counts[2]
    );
    drop(ws);
    // A port in use is refused, naming it.
    let port: u16 = url.rsplit(':').next().unwrap().parse().unwrap();
    let err = fails(&[
        "view",
        "--namespace",
        &sys.ns,
        "--port",
        &port.to_string(),
        "--duration",
        "1",
    ]);
    assert!(err.contains(&format!("port {port}")), "{err}");
    let status = view.stop(Duration::from_secs(10));
    assert!(
        status.is_some_and(|s| s.success()),
        "SIGTERM stops the view cleanly"
    );
    assert!(sys.group.running());
    sys.group.stop(Duration::from_secs(10));
}

#[test]
fn reach_records_the_run_it_drives() {
    let _serial = serial();
    let dir = TempDir::new("reachrec");
    let ns = Namespace::new("reachrec");
    let t = targets();
    let csv = dir.join("targets.csv");
    std::fs::write(
        &csv,
        format!("x,y,z\n{},{},{}\n", t[0][0], t[0][1], t[0][2]),
    )
    .unwrap();
    let sys = system_with(&dir, |_| {});
    let file = dir.join("reach.mcap");
    let out = ok(&[
        "reach",
        "--system",
        sys.to_str().unwrap(),
        "--targets",
        csv.to_str().unwrap(),
        "--out",
        dir.join("results.csv").to_str().unwrap(),
        "--record",
        file.to_str().unwrap(),
        "--namespace",
        ns.name(),
    ]);
    let chans = read_mcap(&file);
    let states = &chans
        .get("/bus/state")
        .unwrap_or_else(|| panic!("{out}"))
        .messages;
    assert!(states.len() > 500, "{} states", states.len());
    assert!(
        !chans["/arm/frames"].messages.is_empty(),
        "the arm is drawn"
    );
    // The last recorded hand is on the target.
    let last: serde_json::Value =
        serde_json::from_slice(&chans["/arm/joints"].messages.last().unwrap().1).unwrap();
    let hand: Vec<f64> = last["hand"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(dist([hand[0], hand[1], hand[2]], t[0]) < 2e-3, "{last}");
}
