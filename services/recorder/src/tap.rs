//! Reading every topic of a namespace as it runs ([`record`], [`view`]).

use crate::channels::Channels;
use anyhow::{Context as _, Result, bail};
use foxglove::{Context, WebSocketServer};
use skillfield_bus::raw::{RawInbox, RawMessage};
use skillfield_bus::topics::{self, TOPICS, TopicDecl};
use skillfield_bus::{
    Bus, DEFAULT_NAMESPACE, LiveTopic, Notification, SystemInfo, Wake, now_ns, wait_once,
};
use skillfield_kinematics::Robot;
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{RecvTimeoutError, Sender};
use std::time::{Duration, Instant};

/// Nice steps the recorder's and the viewer's heavy threads (decoding, drawing, compressing,
/// serving) run below the control processes; the thread that reads the bus keeps its normal
/// priority, so that it empties the subscriber buffers in time.
const OBSERVER_NICE: i32 = 10;

/// What `record` and `view` read, and for how long.
#[derive(Debug, Clone, clap::Args)]
pub struct TapArgs {
    /// Namespace of the running system.
    #[arg(long, default_value = DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// Topics to take, comma-separated (`state`, `skills/*/response`, `skills/reach/info`;
    /// default: all).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// System file whose robot draws the arm (default: the one the namespace's launcher
    /// announces; without either the arm channels are left out).
    #[arg(long)]
    pub system: Option<PathBuf>,
}

/// Options of `skillfield record`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write (written as FILE.part, renamed when closed).
    #[arg(long)]
    pub out: PathBuf,
    /// What to read.
    #[command(flatten)]
    pub tap: TapArgs,
}

/// Options of `skillfield view`.
#[derive(Debug, Clone, clap::Args)]
pub struct ViewArgs {
    /// Port of the WebSocket server on 127.0.0.1 (0: any free one).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// What to read.
    #[command(flatten)]
    pub tap: TapArgs,
}

/// What a recording holds when it ends.
#[derive(Debug, Clone)]
pub struct RecordReport {
    /// The file written.
    pub path: PathBuf,
    /// Messages per bus service.
    pub counts: BTreeMap<String, u64>,
    /// Seconds recorded.
    pub seconds: f64,
    /// Bytes of the file.
    pub bytes: u64,
}

/// `pattern` as users write it: `{skill}` as `*`.
fn shown(pattern: &str) -> String {
    pattern.replace("{skill}", "*")
}

/// Which topics to take: all, or those named (a declared topic, with `*` for a skill's name,
/// or one skill's service).
#[derive(Debug, Clone)]
pub(crate) struct Filter(Option<Vec<String>>);

impl Filter {
    pub(crate) fn new(names: &[String]) -> Result<Self> {
        if names.is_empty() {
            return Ok(Self(None));
        }
        let mut out = Vec::new();
        for n in names.iter().map(|n| n.trim()).filter(|n| !n.is_empty()) {
            let n = n
                .trim_start_matches('/')
                .replace(['<', '>'], "")
                .replace("name", "*");
            let known =
                TOPICS.iter().any(|t| shown(t.pattern) == n) || topics::topic_of(&n).is_some();
            if !known {
                bail!(
                    "unknown topic `{}`; the topics are: {}",
                    skillfield_population::shorten(&n, 60),
                    TOPICS
                        .iter()
                        .map(|t| shown(t.pattern))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            out.push(n);
        }
        Ok(Self(Some(out)))
    }

    pub(crate) fn takes(&self, t: &TopicDecl, service: &str) -> bool {
        match &self.0 {
            None => true,
            Some(names) => names
                .iter()
                .any(|n| *n == service || *n == shown(t.pattern)),
        }
    }
}

/// The launcher's report, if one runs in the namespace (history 1: at once if so).
fn system_info(bus: &Bus) -> Option<SystemInfo> {
    let sub = bus.subscriber::<SystemInfo>().ok()?;
    let until = Instant::now() + Duration::from_millis(300);
    while Instant::now() < until {
        if let Ok(Some(i)) = sub.latest() {
            return Some(i);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

/// The robot to draw: from `--system`, else from the launcher's system file.
fn robot(bus: &Bus, system: Option<&Path>) -> Result<Option<Robot>> {
    let file = match system {
        Some(f) => f.to_path_buf(),
        None => match system_info(bus).and_then(|i| i.system_file()) {
            Some(f) => f,
            None => {
                tracing::warn!(
                    "no launcher announces a system file here and no --system was given: the arm is not drawn"
                );
                return Ok(None);
            }
        },
    };
    let sys = skillfield_system::System::load(&file)?;
    let robot = Robot::load(&sys.robot)
        .with_context(|| format!("{}: robot {}", file.display(), sys.robot.display()))?;
    Ok(Some(robot))
}

/// A live topic's reader and its service name (shared with the messages it hands on).
struct Reader {
    inbox: RawInbox,
    service: Arc<str>,
}

impl std::ops::Deref for Reader {
    type Target = RawInbox;
    fn deref(&self) -> &RawInbox {
        &self.inbox
    }
}

/// The readers of a namespace's live topics, rescanned when a skill announces itself.
struct Tap {
    bus: Bus,
    filter: Filter,
    readers: Vec<Reader>,
    last_scan: Option<Instant>,
    burst_until: Instant,
}

impl Tap {
    fn new(namespace: &str, node: &str, filter: Filter) -> Result<Self> {
        Ok(Self {
            bus: Bus::open(namespace, node)?,
            filter,
            readers: Vec::new(),
            last_scan: None,
            burst_until: Instant::now(),
        })
    }

    /// Opens readers for topics that appeared; drops those of skills that left.
    fn scan(&mut self) -> Result<()> {
        self.last_scan = Some(Instant::now());
        let live: Vec<LiveTopic> = self.bus.topics()?;
        for t in live {
            if !self.filter.takes(t.topic, &t.service)
                || self.readers.iter().any(|r| *r.service == *t.service)
            {
                continue;
            }
            if t.type_name != t.topic.type_name {
                tracing::warn!(
                    service = t.service,
                    found = t.type_name,
                    expected = t.topic.type_name,
                    "a topic of another build: not recorded"
                );
                continue;
            }
            match self.bus.raw_subscriber(&t) {
                Ok(inbox) => {
                    tracing::debug!(service = t.service, "reading");
                    self.readers.push(Reader {
                        inbox,
                        service: t.service.as_str().into(),
                    });
                }
                // A skill that left between listing and opening.
                Err(e) if e.is_missing() => {}
                Err(e) => return Err(e.into()),
            }
        }
        Ok(())
    }

    /// Drains every reader into `channels`; drops a skill's readers once it has no publisher
    /// (it stopped: holding its services open would keep it listed).
    fn drain(&mut self, out: &Sender<Vec<Item>>, announced: bool) -> Result<()> {
        // A skill announces itself with its response topic and creates its info topic just
        // after: list the topics again every 50 ms for half a second after an announcement.
        let now = Instant::now();
        if announced {
            self.burst_until = now + Duration::from_millis(500);
        }
        let since = self.last_scan.map(|t| now.duration_since(t));
        if announced
            || since.is_none_or(|d| d >= SCAN_EVERY)
            || (now < self.burst_until && since.is_some_and(|d| d >= Duration::from_millis(50)))
        {
            self.scan()?;
        }
        let mut gone = Vec::new();
        let mut batch = Vec::new();
        for (k, r) in self.readers.iter().enumerate() {
            while let Some(m) = r.next()? {
                let t = m.sent_ns.unwrap_or_else(now_ns);
                batch.push((r.topic(), r.service.clone(), m, t));
            }
            if r.topic().per_skill() && !r.has_publisher() {
                gone.push(k);
            }
        }
        for k in gone.into_iter().rev() {
            let r = self.readers.remove(k);
            tracing::debug!(service = &*r.service, "its publisher left");
        }
        // One hand-over per poll, not per message (each wakes the writing thread). If the
        // writer stopped (it failed), pump reports its error.
        if !batch.is_empty() {
            let _ = out.send(batch);
        }
        Ok(())
    }
}

/// How often the topics are listed (a skill's announcement lists them at once): listing
/// reads every service's static configuration.
const SCAN_EVERY: Duration = Duration::from_secs(1);

/// One message on its way from the reading thread to the writing one.
type Item = (&'static TopicDecl, Arc<str>, RawMessage, u64);

/// Runs `tap` into `channels` until `duration` or SIGINT/SIGTERM, calling `every_second`.
/// Two threads: this one only reads the bus (copies each message and hands it on), another
/// logs into the channels (decoding, drawing, compressing, writing), so a slow write never
/// delays reading and no subscriber buffer overflows meanwhile.
fn pump(
    tap: &mut Tap,
    channels: &mut Channels,
    duration: Option<f64>,
    mut every_second: impl FnMut() -> Result<()> + Send,
) -> Result<f64> {
    let start = Instant::now();
    let until = duration.map(|d| start + Duration::from_secs_f64(d.max(0.0)));
    let announce = tap.bus.listener(&topics::ANNOUNCE)?;
    let ws = tap.bus.wait_set()?;
    let _guard = ws
        .attach_notification(&announce)
        .context("attaching the announce listener")?;
    let (tx, rx) = std::sync::mpsc::channel::<Vec<Item>>();
    std::thread::scope(|scope| {
        let writer = scope.spawn(move || -> Result<()> {
            skillfield_bus::process::yield_to_control(OBSERVER_NICE);
            let mut last_flush = Instant::now();
            loop {
                match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok(batch) => {
                        for (t, service, m, t_ns) in batch {
                            channels.on_message(t, &service, &m, t_ns);
                        }
                    }
                    Err(RecvTimeoutError::Timeout) => {}
                    Err(RecvTimeoutError::Disconnected) => return Ok(()),
                }
                if last_flush.elapsed() >= Duration::from_secs(1) {
                    last_flush = Instant::now();
                    every_second()?;
                }
            }
        });
        let read = (|| -> Result<()> {
            tap.scan()?;
            loop {
                let announced = skillfield_bus::drain_for(&announce, Notification::NotifierCreated);
                tap.drain(&tx, announced)?;
                if writer.is_finished() || until.is_some_and(|u| Instant::now() >= u) {
                    break;
                }
                // Wakes at a skill's announcement or after 1 ms (the topics buffer 32
                // messages; a field-sized one its own few).
                if wait_once(&ws, Duration::from_millis(1), |_| {})? == Wake::Stop {
                    break;
                }
            }
            tap.drain(&tx, false)
        })();
        drop(tx);
        let written = writer
            .join()
            .unwrap_or_else(|_| Err(anyhow::anyhow!("the writing thread panicked")));
        written.and(read)
    })?;
    Ok(start.elapsed().as_secs_f64())
}

fn part_path(out: &Path) -> PathBuf {
    let mut p = out.as_os_str().to_owned();
    p.push(".part");
    PathBuf::from(p)
}

/// `skillfield record`: the namespace's topics into an MCAP file until `--duration` or
/// SIGINT/SIGTERM. The file is written as `OUT.part`, chunks flushed every second, and
/// renamed to `OUT` when closed: a killed recorder leaves `OUT.part`, readable up to its
/// last flushed chunk.
pub fn record(args: &RecordArgs) -> Result<RecordReport> {
    let filter = Filter::new(&args.tap.topics)?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("{}: cannot create", dir.display()))?;
    }
    let mut tap = Tap::new(&args.tap.namespace, "recorder", filter)?;
    let robot = robot(&tap.bus, args.tap.system.as_deref())?;
    let part = part_path(&args.out);
    let file = std::fs::File::create(&part)
        .with_context(|| format!("{}: cannot create", part.display()))?;
    let ctx = Context::new();
    // zstd in this thread (the default uses a thread per core, which the control loop needs).
    let options = foxglove::McapWriteOptions::new()
        .compression(Some(foxglove::McapCompression::Zstd))
        .compression_threads(0);
    let writer = ctx
        .mcap_writer_with_options(options)
        .create(BufWriter::new(file))
        .with_context(|| format!("{}: cannot start an MCAP file", part.display()))?;
    let mut meta = BTreeMap::new();
    meta.insert("namespace".to_string(), args.tap.namespace.clone());
    meta.insert(
        "skillfield".to_string(),
        env!("CARGO_PKG_VERSION").to_string(),
    );
    writer.write_metadata("skillfield", meta)?;
    let mut channels = Channels::new(&ctx, &args.tap.namespace, robot);
    let pumped = pump(&mut tap, &mut channels, args.tap.duration, || {
        writer.flush().context("flushing the MCAP file")
    });
    let closed = writer
        .close()
        .with_context(|| format!("{}: cannot close", part.display()));
    let seconds = pumped.with_context(|| {
        format!(
            "recording stopped; what was recorded is in {}",
            part.display()
        )
    })?;
    closed?;
    std::fs::rename(&part, &args.out).with_context(|| {
        format!(
            "{}: cannot rename to {}",
            part.display(),
            args.out.display()
        )
    })?;
    let bytes = std::fs::metadata(&args.out).map_or(0, |m| m.len());
    Ok(RecordReport {
        path: args.out.clone(),
        counts: channels.counts(),
        seconds,
        bytes,
    })
}

/// `skillfield view`: the namespace's channels live over the Foxglove WebSocket protocol on
/// 127.0.0.1 until `--duration` or SIGINT/SIGTERM. `on_ready` gets the URL once it listens.
pub fn view(args: &ViewArgs, on_ready: impl FnOnce(&str)) -> Result<()> {
    let filter = Filter::new(&args.tap.topics)?;
    let mut tap = Tap::new(&args.tap.namespace, "viewer", filter)?;
    let robot = robot(&tap.bus, args.tap.system.as_deref())?;
    let ctx = Context::new();
    // The server's threads are started by a thread of lower priority, whose priority they
    // inherit.
    let started = std::thread::scope(|s| {
        s.spawn(|| {
            skillfield_bus::process::yield_to_control(OBSERVER_NICE);
            WebSocketServer::new()
                .name(format!("skillfield {}", args.tap.namespace))
                .bind("127.0.0.1", args.port)
                .context(&ctx)
                .start_blocking()
        })
        .join()
    })
    .map_err(|_| anyhow::anyhow!("the thread starting the WebSocket server panicked"))?;
    let server = started.map_err(|e| match e {
        foxglove::FoxgloveError::Bind(io) => anyhow::anyhow!(
            "port {} on 127.0.0.1: {io} (choose another with --port)",
            args.port
        ),
        e => anyhow::Error::new(e).context("starting the WebSocket server"),
    })?;
    let url = format!("ws://127.0.0.1:{}", server.port());
    on_ready(&url);
    let mut channels = Channels::new(&ctx, &args.tap.namespace, robot);
    pump(&mut tap, &mut channels, args.tap.duration, || Ok(()))?;
    server.stop().wait_blocking();
    Ok(())
}
