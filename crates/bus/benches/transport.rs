//! Transport benchmark: the one-way latency of a skill's response (a [`ResponseHeader`] plus
//! the field's non-zero units; here every unit is non-zero and every message a new content:
//! the worst case, twice the bytes of a dense `f32` field) from a publisher process to a
//! subscriber process, over
//!
//! * **iceoryx2**, through the bus API exactly as in production: [`ResponseOutbox::publish`]
//!   (which also notifies `arbiter/wake`) in the parent, and in the child a `WaitSet` on the
//!   `arbiter/wake` listener, [`drain`], then [`ResponseInbox::latest_into`] and the field
//!   copied out dense;
//! * a **Unix domain socket** (`UnixStream`), the same message as a serde struct with a
//!   `Vec<f32>`, bincode-encoded in length-prefixed frames and decoded on the receiving side.
//!
//! Latency = the receiver's wall clock ([`now_ns`]) once the payload is copied out / decoded,
//! minus the sender's wall clock taken just before it fills (iceoryx2) or encodes (socket) the
//! message. Messages are sent at a fixed rate after a warm-up; the receiver keeps the newest
//! message on each wake-up (as the arbiter does), so a message overtaken by the next is lost.
//!
//! The parent publishes; it re-executes itself as the subscriber with
//! `--child-subscriber <transport> <size> <namespace> <warmup> <count>`. Run it with
//! `cargo bench -p skillfield-bus --bench transport`; without `--bench` (e.g. from
//! `cargo test --benches`) it does a short smoke run. The table goes to stdout; a full run also
//! writes it as CSV to `$CARGO_TARGET_DIR/transport-bench.csv` (default: the workspace's
//! `target/`), and every measured message to `transport-bench-raw.csv` next to it.
//!
//! [`ResponseOutbox::publish`]: skillfield_bus::SliceOutbox::publish
//! [`ResponseInbox::latest_into`]: skillfield_bus::SliceInbox::latest_into

use serde::{Deserialize, Serialize};
use skillfield_bus::{Bus, ResponseHeader, Wake, drain, now_ns, wait_once};
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// Payload sizes (f32 values): 40 KB, 248 KB (the iCub field), 640 KB.
const SIZES: [usize; 3] = [10_000, 61_992, 160_000];
/// Send rate.
const RATE_HZ: f64 = 1000.0;
/// Messages per case in a full run (after the warm-up) and the warm-up.
const FULL: (u64, u64) = (300, 3000);
/// The same for a smoke run (no `--bench` argument).
const SMOKE: (u64, u64) = (20, 100);
/// Bound on the child's start-up (READY) and on its result after the last send.
const HANDSHAKE: Duration = Duration::from_secs(10);
/// Bound on any socket read or write (a stuck peer).
const IO_TIMEOUT: Duration = Duration::from_secs(5);
/// Prefix of the child's protocol lines on stdout (anything else is passed through).
const TAG: &str = "@@";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transport {
    Iceoryx2,
    Socket,
}

impl Transport {
    fn name(self) -> &'static str {
        match self {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::Socket => "socket",
        }
    }
    fn parse(s: &str) -> Option<Self> {
        match s {
            "iceoryx2" => Some(Transport::Iceoryx2),
            "socket" => Some(Transport::Socket),
            _ => None,
        }
    }
}

/// The response as a serde message for the socket: the header's fields and the activation.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct WireResponse {
    name: [u8; 32],
    skill_id: u64,
    field_hash: u64,
    seq: u64,
    sent_ns: u64,
    state_seq: u64,
    selection_seq: u64,
    priority: f32,
    flags: u32,
    units: u32,
    targets_seq: u64,
    task_error: f32,
    task_dims: u32,
    jacobian: [[f32; 8]; 8],
    error: [f32; 8],
    activation: Vec<f32>,
}

fn bincode_config() -> bincode::config::Configuration {
    bincode::config::standard()
}

fn skill_name(size: usize) -> String {
    format!("bench{size}")
}

fn socket_path(namespace: &str, size: usize) -> PathBuf {
    std::env::temp_dir().join(format!("skillfield-{namespace}-{size}.sock"))
}

/// A header like a skill's, for message `seq`.
fn header(seq: u64) -> ResponseHeader {
    ResponseHeader {
        name: skillfield_bus::name("bench").unwrap_or_default(),
        skill_id: 0x5eed,
        field_hash: 0xf1e1d,
        seq,
        priority: 1.0,
        ..ResponseHeader::default()
    }
}

/// Marks message `seq` in the payload's first and last value (checked by the receiver).
fn mark(payload: &mut [f32], seq: u64) {
    let n = payload.len();
    payload[0] = seq as f32;
    payload[n - 1] = seq as f32;
}

fn marked(payload: &[f32], seq: u64) -> bool {
    payload.first() == Some(&(seq as f32)) && payload.last() == Some(&(seq as f32))
}

// ---------------------------------------------------------------------------------------------
// Child: the subscriber.

/// One measured message as the receiver saw it.
#[derive(Debug, Clone, Copy)]
struct Sample {
    seq: u64,
    /// Receive-complete minus the sender's stamp, ns.
    latency: u64,
    /// The receiver's own work once the data was there, ns: iceoryx2 `latest` (receive and
    /// copy out), socket bincode decode.
    rx_work: u64,
}

/// What the child measured: the measured messages received, in order, and how many of those
/// carried a wrong payload mark.
#[derive(Default)]
struct Received {
    samples: Vec<Sample>,
    bad: u64,
}

impl Received {
    /// Records message `seq`, stamped `sent_ns`, whose receiver work ran from `t0` to `t`
    /// (receive complete); true once the last one arrived.
    fn record(
        &mut self,
        seq: u64,
        sent_ns: u64,
        (t0, t): (u64, u64),
        ok: bool,
        warmup: u64,
        count: u64,
    ) -> bool {
        if seq > warmup {
            self.samples.push(Sample {
                seq,
                latency: t.saturating_sub(sent_ns),
                rx_work: t.saturating_sub(t0),
            });
            if !ok {
                self.bad += 1;
            }
        }
        seq >= warmup + count
    }
}

fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{TAG}{line}");
    let _ = out.flush();
}

fn child_main(args: &[String]) -> Res<()> {
    let [transport, size, namespace, warmup, count] = args else {
        return Err(
            "usage: --child-subscriber <transport> <size> <namespace> <warmup> <count>".into(),
        );
    };
    let transport = Transport::parse(transport).ok_or("unknown transport")?;
    let size: usize = size.parse()?;
    let warmup: u64 = warmup.parse()?;
    let count: u64 = count.parse()?;
    // Ends the run even if the parent vanished: twice the sending time plus a margin.
    let deadline = Instant::now()
        + Duration::from_secs_f64(2.0 * (warmup + count) as f64 / RATE_HZ)
        + HANDSHAKE;
    let got = match transport {
        Transport::Iceoryx2 => child_iceoryx2(size, namespace, warmup, count, deadline)?,
        Transport::Socket => child_socket(size, namespace, warmup, count, deadline)?,
    };
    let lat: Vec<String> = got
        .samples
        .iter()
        .map(|x| format!("{}:{}:{}", x.seq, x.latency, x.rx_work))
        .collect();
    say(&format!("RESULT {} {}", got.bad, lat.join(",")));
    Ok(())
}

/// The arbiter's path: WaitSet on `arbiter/wake`, drain, `latest` (copies the payload out).
fn child_iceoryx2(
    size: usize,
    namespace: &str,
    warmup: u64,
    count: u64,
    deadline: Instant,
) -> Res<Received> {
    let bus = Bus::open(namespace, &format!("bench-sub-{size}"))?;
    let inbox = bus.slice_subscriber_of::<ResponseHeader>(&skill_name(size))?;
    let wake = bus.waker::<ResponseHeader>()?;
    let ws = bus.wait_set()?;
    let on_wake = ws
        .attach_notification(&wake)
        .map_err(|e| format!("attaching the wake listener: {e:?}"))?;
    let mut response = vec![0f32; size];
    let mut copy = skillfield_bus::field::FieldCopy::new();
    let mut got = Received::default();
    say("READY");
    while Instant::now() < deadline {
        let stop = wait_once(&ws, Duration::from_millis(100), |id| {
            if id.has_event_from(&on_wake) {
                drain(&wake);
            }
        })?;
        if stop == Wake::Stop {
            break;
        }
        let t0 = now_ns();
        if let Some((h, update)) = inbox.latest_into(&mut copy)? {
            if let Some(units) = copy.units().filter(|_| update.is_ok()) {
                skillfield_bus::field::dense_into(units, &mut response);
            }
            let t = now_ns();
            let ok = response.len() == size && marked(&response, h.seq);
            if got.record(h.seq, h.sent_ns, (t0, t), ok, warmup, count) {
                break;
            }
        }
    }
    Ok(got)
}

/// Length-prefixed bincode frames over a Unix stream, decoded into a [`WireResponse`].
fn child_socket(
    size: usize,
    namespace: &str,
    warmup: u64,
    count: u64,
    deadline: Instant,
) -> Res<Received> {
    let mut stream = UnixStream::connect(socket_path(namespace, size))?;
    stream.set_read_timeout(Some(IO_TIMEOUT))?;
    let mut frame = Vec::new();
    let mut got = Received::default();
    say("READY");
    while Instant::now() < deadline {
        let mut len = [0u8; 4];
        match stream.read_exact(&mut len) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
            Err(e) => return Err(format!("reading a frame length: {e}").into()),
        }
        let len = u32::from_le_bytes(len) as usize;
        if len > 64 << 20 {
            return Err(format!("frame of {len} bytes").into());
        }
        frame.resize(len, 0);
        stream.read_exact(&mut frame)?;
        let t0 = now_ns();
        let (msg, _): (WireResponse, usize) =
            bincode::serde::decode_from_slice(&frame, bincode_config())?;
        let t = now_ns();
        let ok = msg.activation.len() == size && marked(&msg.activation, msg.seq);
        if got.record(msg.seq, msg.sent_ns, (t0, t), ok, warmup, count) {
            break;
        }
    }
    Ok(got)
}

// ---------------------------------------------------------------------------------------------
// Parent: the publisher.

/// The subscriber process: killed and reaped on every path.
struct ChildGuard {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl ChildGuard {
    fn spawn(
        transport: Transport,
        size: usize,
        namespace: &str,
        warmup: u64,
        count: u64,
    ) -> Res<Self> {
        let mut child = Command::new(std::env::current_exe()?)
            .arg("--child-subscriber")
            .arg(transport.name())
            .arg(size.to_string())
            .arg(namespace)
            .arg(warmup.to_string())
            .arg(count.to_string())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()?;
        let stdout = child.stdout.take().ok_or("no child stdout")?;
        let (tx, lines) = mpsc::channel();
        // Ends when the child's stdout closes (it exited or was killed).
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                match line.strip_prefix(TAG) {
                    Some(msg) => {
                        if tx.send(msg.to_string()).is_err() {
                            break;
                        }
                    }
                    None => println!("[child] {line}"),
                }
            }
        });
        Ok(Self { child, lines })
    }

    /// The child's next protocol line starting with `word`, within `timeout`.
    fn expect(&mut self, word: &str, timeout: Duration) -> Res<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    if let Some(rest) = line.strip_prefix(word) {
                        return Ok(rest.trim().to_string());
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    return Err(format!("no {word} from the child within {timeout:?}").into());
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    let status = self.child.try_wait().ok().flatten();
                    return Err(format!("child exited before {word} ({status:?})").into());
                }
            }
        }
    }

    /// Waits for the child to exit by itself, up to `timeout`.
    fn finish(&mut self, timeout: Duration) -> Res<()> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait()? {
                return if status.success() {
                    Ok(())
                } else {
                    Err(format!("child failed: {status}").into())
                };
            }
            if Instant::now() > deadline {
                return Err("child did not exit".into());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        // SIGKILL: the child's WaitSet has taken over SIGTERM (notes §8). A no-op once reaped.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Sends message 1..=n at `RATE_HZ` (at least a period apart); `send(seq)` sends one.
fn paced(n: u64, mut send: impl FnMut(u64) -> Res<()>) -> Res<()> {
    let period = Duration::from_secs_f64(1.0 / RATE_HZ);
    let mut next = Instant::now();
    for seq in 1..=n {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            // Late (descheduled): no catch-up, so two messages never go out back to back
            // (the receiver keeps the newest, which would turn a sender stall into a loss).
            next = now;
        }
        send(seq)?;
        next += period;
    }
    Ok(())
}

struct CaseResult {
    transport: Transport,
    size: usize,
    sent: u64,
    /// Sorted latencies, ns.
    latencies: Vec<u64>,
    /// The measured messages in the order received.
    raw: Vec<Sample>,
    /// The sender's work per measured message, ns, sorted: iceoryx2 `ResponseOutbox::send`
    /// (loan, fill, send, notify), socket bincode encode (before the write).
    tx_work: Vec<u64>,
    /// The sender's work by seq, ns.
    tx_by_seq: std::collections::HashMap<u64, u64>,
    /// The receiver's work per message, ns, sorted (see [`Sample::rx_work`]).
    rx_work: Vec<u64>,
    bad: u64,
}

impl CaseResult {
    fn lost(&self) -> u64 {
        self.sent.saturating_sub(self.latencies.len() as u64)
    }
    /// Nearest-rank percentile in µs.
    fn pct_us(&self, p: f64) -> f64 {
        if self.latencies.is_empty() {
            return f64::NAN;
        }
        let n = self.latencies.len();
        let rank = ((p / 100.0) * n as f64).ceil() as usize;
        self.latencies[rank.clamp(1, n) - 1] as f64 / 1e3
    }
    fn median_us(sorted: &[u64]) -> f64 {
        sorted
            .get(sorted.len() / 2)
            .map_or(f64::NAN, |&x| x as f64 / 1e3)
    }
    fn max_us(&self) -> f64 {
        self.latencies.last().map_or(f64::NAN, |&x| x as f64 / 1e3)
    }
}

fn parse_result(line: &str) -> Res<(u64, Vec<Sample>)> {
    let mut parts = line.splitn(2, ' ');
    let bad = parts.next().ok_or("empty RESULT")?.parse()?;
    let mut lat = Vec::new();
    for x in parts
        .next()
        .unwrap_or("")
        .split(',')
        .filter(|s| !s.is_empty())
    {
        let mut f = x.splitn(3, ':');
        let mut next = || -> Res<u64> { Ok(f.next().ok_or("malformed RESULT")?.parse()?) };
        lat.push(Sample {
            seq: next()?,
            latency: next()?,
            rx_work: next()?,
        });
    }
    Ok((bad, lat))
}

fn run_case(
    transport: Transport,
    size: usize,
    namespace: &str,
    warmup: u64,
    count: u64,
) -> Res<CaseResult> {
    let total = warmup + count;
    let mut payload = vec![0.25f32; size];
    // (seq, sender work ns) of the measured messages.
    let mut tx_raw = Vec::with_capacity(count as usize);
    let mut tx = |seq: u64, sent_ns: u64| {
        if seq > warmup {
            tx_raw.push((seq, now_ns().saturating_sub(sent_ns)));
        }
    };
    let result = match transport {
        Transport::Iceoryx2 => {
            let bus = Bus::open(namespace, &format!("bench-pub-{size}"))?;
            // The service exists before the child opens it.
            let mut outbox = bus.slice_publisher_of::<ResponseHeader>(&skill_name(size), size)?;
            let mut child = ChildGuard::spawn(transport, size, namespace, warmup, count)?;
            child.expect("READY", HANDSHAKE)?;
            paced(total, |seq| {
                mark(&mut payload, seq);
                let mut h = header(seq);
                h.sent_ns = now_ns();
                outbox.publish(&mut h, &payload)?;
                tx(seq, h.sent_ns);
                Ok(())
            })?;
            let r = child.expect("RESULT", HANDSHAKE)?;
            child.finish(HANDSHAKE)?;
            r
        }
        Transport::Socket => {
            let path = socket_path(namespace, size);
            let _ = std::fs::remove_file(&path);
            let listener = UnixListener::bind(&path)?;
            let _unlink = Unlink(path.clone());
            let mut child = ChildGuard::spawn(transport, size, namespace, warmup, count)?;
            let mut stream = accept_within(&listener, HANDSHAKE)?;
            stream.set_write_timeout(Some(IO_TIMEOUT))?;
            child.expect("READY", HANDSHAKE)?;
            let h = header(0);
            let mut msg = WireResponse {
                name: h.name,
                skill_id: h.skill_id,
                field_hash: h.field_hash,
                priority: h.priority,
                units: size as u32,
                activation: payload,
                ..WireResponse::default()
            };
            let mut frame: Vec<u8> = Vec::with_capacity(size * 4 + 256);
            paced(total, |seq| {
                // The skill computes into the message's own Vec; timing starts at encoding.
                mark(&mut msg.activation, seq);
                msg.seq = seq;
                msg.sent_ns = now_ns();
                frame.clear();
                frame.extend_from_slice(&[0; 4]);
                bincode::serde::encode_into_std_write(&msg, &mut frame, bincode_config())?;
                let len = u32::try_from(frame.len() - 4)?;
                frame[..4].copy_from_slice(&len.to_le_bytes());
                tx(seq, msg.sent_ns);
                stream.write_all(&frame)?;
                Ok(())
            })?;
            stream.shutdown(std::net::Shutdown::Write)?;
            let r = child.expect("RESULT", HANDSHAKE)?;
            child.finish(HANDSHAKE)?;
            r
        }
    };
    let (bad, raw) = parse_result(&result)?;
    let mut latencies: Vec<u64> = raw.iter().map(|x| x.latency).collect();
    latencies.sort_unstable();
    let mut rx_work: Vec<u64> = raw.iter().map(|x| x.rx_work).collect();
    rx_work.sort_unstable();
    let tx_by_seq: std::collections::HashMap<u64, u64> = tx_raw.iter().copied().collect();
    let mut tx_work: Vec<u64> = tx_raw.iter().map(|&(_, ns)| ns).collect();
    tx_work.sort_unstable();
    Ok(CaseResult {
        transport,
        size,
        sent: count,
        latencies,
        raw,
        tx_work,
        tx_by_seq,
        rx_work,
        bad,
    })
}

/// Removes a socket file when dropped.
struct Unlink(PathBuf);

impl Drop for Unlink {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn accept_within(listener: &UnixListener, timeout: Duration) -> Res<UnixStream> {
    listener.set_nonblocking(true)?;
    let deadline = Instant::now() + timeout;
    loop {
        match listener.accept() {
            Ok((stream, _)) => {
                stream.set_nonblocking(false)?;
                return Ok(stream);
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                if Instant::now() > deadline {
                    return Err("the child did not connect".into());
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            Err(e) => return Err(e.into()),
        }
    }
}

/// Removes what the namespace left in `/dev/shm` (the per-prefix management segment stays by
/// design); every process of the run has exited by now.
fn remove_shm_leftovers(namespace: &str) {
    let prefix = format!("sf_{namespace}_");
    if let Ok(dir) = std::fs::read_dir("/dev/shm") {
        for e in dir.flatten() {
            if e.file_name().to_string_lossy().starts_with(&prefix) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

fn csv_path() -> PathBuf {
    let dir = std::env::var_os("CARGO_TARGET_DIR").map_or_else(
        || {
            let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
            manifest
                .ancestors()
                .nth(2)
                .unwrap_or(manifest)
                .join("target")
        },
        PathBuf::from,
    );
    dir.join("transport-bench.csv")
}

fn report(results: &[CaseResult]) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "{:<9} {:>8} {:>7} {:>6} {:>5} {:>4} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8}\n",
        "transport",
        "f32",
        "KB",
        "sent",
        "lost",
        "bad",
        "p50 µs",
        "p90 µs",
        "p99 µs",
        "max µs",
        "tx50 µs",
        "rx50 µs"
    ));
    for r in results {
        s.push_str(&format!(
            "{:<9} {:>8} {:>7.0} {:>6} {:>5} {:>4} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8.1} {:>8.1}\n",
            r.transport.name(),
            r.size,
            (r.size * 4) as f64 / 1000.0,
            r.sent,
            r.lost(),
            r.bad,
            r.pct_us(50.0),
            r.pct_us(90.0),
            r.pct_us(99.0),
            r.max_us(),
            CaseResult::median_us(&r.tx_work),
            CaseResult::median_us(&r.rx_work)
        ));
    }
    s.push_str(
        "(lost: overtaken by a newer message before being read, or never read; tx50: median \
         sender work until handed over (iceoryx2: the whole send incl. notify; socket: encode); \
         rx50: median receiver work once the data was there (iceoryx2: latest, copy out; \
         socket: decode))\n",
    );
    s.push_str("\nratio socket / iceoryx2\n");
    s.push_str(&format!(
        "{:>8} {:>7} {:>6} {:>6} {:>6} {:>6}\n",
        "f32", "KB", "p50", "p90", "p99", "max"
    ));
    for &size in &SIZES {
        let find = |t| results.iter().find(|r| r.size == size && r.transport == t);
        if let (Some(i), Some(u)) = (find(Transport::Iceoryx2), find(Transport::Socket)) {
            s.push_str(&format!(
                "{:>8} {:>7.0} {:>6.2} {:>6.2} {:>6.2} {:>6.2}\n",
                size,
                (size * 4) as f64 / 1000.0,
                u.pct_us(50.0) / i.pct_us(50.0),
                u.pct_us(90.0) / i.pct_us(90.0),
                u.pct_us(99.0) / i.pct_us(99.0),
                u.max_us() / i.max_us()
            ));
        }
    }
    s
}

fn write_csv(results: &[CaseResult], path: &Path) -> Res<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut s = String::from(
        "transport,size_f32,bytes,sent,received,lost,bad,p50_us,p90_us,p99_us,max_us,tx_work_p50_us,rx_work_p50_us\n",
    );
    for r in results {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{:.2},{:.2},{:.2},{:.2},{:.2},{:.2}\n",
            r.transport.name(),
            r.size,
            r.size * 4,
            r.sent,
            r.latencies.len(),
            r.lost(),
            r.bad,
            r.pct_us(50.0),
            r.pct_us(90.0),
            r.pct_us(99.0),
            r.max_us(),
            CaseResult::median_us(&r.tx_work),
            CaseResult::median_us(&r.rx_work)
        ));
    }
    std::fs::write(path, s)?;
    let mut raw = String::from("transport,size_f32,seq,latency_ns,tx_work_ns,rx_work_ns\n");
    for r in results {
        for x in &r.raw {
            raw.push_str(&format!(
                "{},{},{},{},{},{}\n",
                r.transport.name(),
                r.size,
                x.seq,
                x.latency,
                r.tx_by_seq.get(&x.seq).copied().unwrap_or(0),
                x.rx_work
            ));
        }
    }
    std::fs::write(path.with_file_name("transport-bench-raw.csv"), raw)?;
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--child-subscriber") {
        let rest: Vec<String> = args[i + 1..].iter().take(5).cloned().collect();
        if let Err(e) = child_main(&rest) {
            eprintln!("transport bench subscriber: {e}");
            std::process::exit(1);
        }
        return;
    }
    let full = args.iter().any(|a| a == "--bench");
    let (warmup, count) = if full { FULL } else { SMOKE };
    let namespace = format!("bench{}", std::process::id());
    println!(
        "transport bench ({}): {count} messages per case at {RATE_HZ} Hz after {warmup} warm-up, namespace {namespace}",
        if full {
            "full"
        } else {
            "smoke run; pass --bench for the full one"
        }
    );
    let started = Instant::now();
    let mut results = Vec::new();
    let mut failed = false;
    for &size in &SIZES {
        for transport in [Transport::Iceoryx2, Transport::Socket] {
            match run_case(transport, size, &namespace, warmup, count) {
                Ok(r) => results.push(r),
                Err(e) => {
                    eprintln!("{} at {size} f32 failed: {e}", transport.name());
                    failed = true;
                }
            }
        }
    }
    remove_shm_leftovers(&namespace);
    println!("\n{}", report(&results));
    if full {
        let path = csv_path();
        match write_csv(&results, &path) {
            Ok(()) => println!(
                "CSV: {} (every message: transport-bench-raw.csv next to it)",
                path.display()
            ),
            Err(e) => eprintln!("writing {}: {e}", path.display()),
        }
    }
    println!("took {:.1} s", started.elapsed().as_secs_f64());
    if failed || results.iter().any(|r| r.bad > 0) {
        std::process::exit(1);
    }
}
