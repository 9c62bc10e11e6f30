//! The adapter: the namespace's system as a ROS 2 node.
//!
//! Out: `/joint_states` (every simulator state, or at `--rate`) and `/skillfield/status` (the
//! document `status --json` prints, 10 Hz). In: `/skillfield/target` (a point in the
//! robot's base frame: the hand task) and `/skillfield/task` (`FIELD=v1,...`,
//! `FIELD>=v1,...` or `clear FIELD`). It declares the liveliness tokens of its node, its
//! publishers and its subscriptions, so ROS 2 tools discover it.
//!
//! What arrives is checked before it is acted on: the key must carry the topic's type and
//! Jazzy's type hash, the attachment must be Jazzy's, the CDR must decode to exactly one
//! message, a target's frame must be the base frame (or empty) and its values finite and
//! inside the hand field, a task must parse and name a field some skill serves. Anything
//! else is dropped with a log line that names the topic and the publisher (its gid and, as
//! discovery knows it, its node).

use crate::msgs::{Header, JointState, Message, PointStamped, StringMsg, Time};
use crate::rmw::{self, Attachment, EntityKind, Node, TypeInfo};
use anyhow::{Context as _, Result, bail};
use skillfield_bus::view::StatusView;
use skillfield_bus::{Bus, Command, Name, State, Wake, now_ns, wait_once};
use skillfield_client::Client;
use skillfield_kinematics::Robot;
use skillfield_skill::Target;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Options of `skillfield ros2`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Namespace of the running system.
    #[arg(long, default_value = skillfield_bus::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// Accept ROS 2 peers (or a zenoh router) on this zenoh endpoint (`tcp/127.0.0.1:7447`);
    /// repeatable.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Connect to this zenoh endpoint (a `rmw_zenohd` router: `tcp/127.0.0.1:7447`);
    /// repeatable.
    #[arg(long)]
    pub connect: Vec<String>,
    /// The ROS domain (default: `$ROS_DOMAIN_ID`, else 0).
    #[arg(long)]
    pub domain_id: Option<u32>,
    /// The ROS node's name.
    #[arg(long, default_value = "skillfield")]
    pub node_name: String,
    /// The ROS node's namespace (relative topic names resolve under it; the adapter's topics
    /// are relative: `joint_states`, `skillfield/status`, ...).
    #[arg(long, default_value = "/")]
    pub ros_namespace: String,
    /// The system file (default: the one the namespace's launcher runs).
    #[arg(long)]
    pub system: Option<PathBuf>,
    /// Publish `/joint_states` at most this often (Hz; default: every state).
    #[arg(long)]
    pub rate: Option<f64>,
    /// The name of the robot's base frame, in which targets are given (default: the root
    /// link of a URDF robot file, else `base_link`).
    #[arg(long)]
    pub base_frame: Option<String>,
    /// The task field a `/skillfield/target` point sets.
    #[arg(long, default_value = "hand")]
    pub target_field: String,
    /// A ROS 2 robot is the body: no simulator runs; the robot's `/joint_states` become the
    /// state and the arbiter's commands go to its forward position controller.
    #[arg(long)]
    pub body: bool,
    /// Body: the forward position controller's name (commands on `/<controller>/commands`).
    #[arg(long, default_value = "forward_position_controller")]
    pub controller: String,
    /// Body: the controller's joints in its order (default: the learned joints).
    #[arg(long, value_delimiter = ',')]
    pub controller_joints: Option<Vec<String>>,
    /// Body: the value of a controller joint the system does not learn, NAME=VALUE (rad);
    /// repeatable.
    #[arg(long, value_parser = parse_hold, allow_hyphen_values = true)]
    pub hold: Vec<(String, f64)>,
    /// Body: no robot state for this long stops the commands (ms).
    #[arg(long, default_value_t = 100)]
    pub stale_ms: u64,
    /// Body: joint speed limit of the commands (rad/s; default: the system's simulator's).
    #[arg(long)]
    pub max_velocity: Option<f64>,
    /// Body: log the commands instead of sending them.
    #[arg(long)]
    pub dry_run: bool,
    /// Stop after this many seconds (default: at SIGINT or SIGTERM).
    #[arg(long)]
    pub duration: Option<f64>,
    /// The launcher that started this process (PID:START): the adapter stops when it is gone.
    #[arg(long, hide = true)]
    pub launcher: Option<skillfield_bus::process::ProcessId>,
}

/// The adapter's topics (relative to the node's namespace).
pub mod topics {
    /// Joint states out.
    pub const JOINT_STATES: &str = "joint_states";
    /// The status document out.
    pub const STATUS: &str = "skillfield/status";
    /// Hand targets in.
    pub const TARGET: &str = "skillfield/target";
    /// Tasks in.
    pub const TASK: &str = "skillfield/task";
}

/// `NAME=VALUE` of `--hold`.
fn parse_hold(s: &str) -> Result<(String, f64), String> {
    let (n, v) = s
        .split_once('=')
        .ok_or_else(|| format!("`{}`: expected NAME=VALUE", short(s)))?;
    let v: f64 = v
        .trim()
        .parse()
        .map_err(|_| format!("`{}`: the value is not a number", short(s)))?;
    if !v.is_finite() {
        return Err(format!("`{}`: the value is not finite", short(s)));
    }
    Ok((n.trim().to_string(), v))
}

/// How often the status goes out.
const STATUS_PERIOD: Duration = Duration::from_millis(100);

/// The ROS domain: `--domain-id`, else `$ROS_DOMAIN_ID`, else 0.
pub fn domain_id(arg: Option<u32>, env: Option<&str>) -> Result<u32> {
    if let Some(d) = arg {
        return Ok(d);
    }
    match env.map(str::trim).filter(|s| !s.is_empty()) {
        None => Ok(0),
        Some(s) => s
            .parse()
            .map_err(|_| anyhow::anyhow!("$ROS_DOMAIN_ID is `{s}`: not a domain id (0, 1, ...)")),
    }
}

/// A zenoh configuration: peer mode, no multicast scouting, the given endpoints.
pub fn zenoh_config(listen: &[String], connect: &[String]) -> Result<zenoh::Config> {
    if listen.is_empty() && connect.is_empty() {
        bail!("give at least one --listen or --connect endpoint (tcp/ADDR:PORT)");
    }
    let mut c = zenoh::Config::default();
    let json = |v: &[String]| serde_json::to_string(v).unwrap_or_default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v)
            .map_err(|e| anyhow::anyhow!("zenoh configuration {k} = {v}: {e}"))
    };
    set(&mut c, "mode", "\"peer\"")?;
    set(&mut c, "scouting/multicast/enabled", "false")?;
    set(&mut c, "listen/endpoints", &json(listen))?;
    set(&mut c, "connect/endpoints", &json(connect))?;
    set(&mut c, "connect/timeout_ms", "-1")?;
    set(&mut c, "connect/exit_on_failure", "false")?;
    Ok(c)
}

/// The system file: `--system`, else the launcher's.
fn system_file(client: &Client, arg: Option<&Path>) -> Result<PathBuf> {
    if let Some(f) = arg {
        return Ok(f.to_path_buf());
    }
    match client.launcher()?.and_then(|i| i.system_file()) {
        Some(f) => Ok(f),
        None => bail!(
            "no launcher in namespace `{}` names its system file: give --system",
            client.namespace()
        ),
    }
}

/// Who sent a message, for the log lines: the attachment's gid (if it has one) and the nodes
/// that discovery says publish on the topic.
#[derive(Debug, Clone)]
pub struct Origin {
    /// The topic (fully qualified).
    pub topic: String,
    /// The publisher's gid (hex), or `unknown` without a readable attachment.
    pub publisher: String,
    /// The nodes publishing on the topic, as discovery knows them.
    pub nodes: String,
    /// The source timestamp (ns since the epoch), if the attachment gave one.
    pub sent_ns: Option<i64>,
    /// When the adapter took it from the network (ns since the epoch).
    pub received_ns: i64,
}

/// Counts and logs a message that is dropped.
fn dropped(counters: &mut Counters, o: &Origin, why: impl std::fmt::Display) {
    counters.dropped += 1;
    tracing::warn!(
        topic = o.topic,
        publisher = o.publisher,
        nodes = o.nodes,
        "dropped a message: {why}"
    );
}

/// What the adapter did, for the log line at the end and the tests.
#[derive(Debug, Clone, Default)]
pub struct Counters {
    /// `/joint_states` messages sent.
    pub joint_states: u64,
    /// Status messages sent.
    pub status: u64,
    /// Targets and tasks taken.
    pub taken: u64,
    /// Messages dropped.
    pub dropped: u64,
}

/// A request for the task worker.
#[derive(Debug)]
enum Request {
    /// Set a target.
    Set(Target, Origin),
    /// Clear a field's task.
    Clear(String, Origin),
    /// A message on `/skillfield/target` or `/skillfield/task`, handed over by zenoh's
    /// callback as it arrives (not at the next turn of the adapter's loop), to be checked.
    Sample(Input, zenoh::sample::Sample),
}

/// Which input a sample came on.
#[derive(Debug, Clone, Copy)]
enum Input {
    Target,
    Task,
}

/// What the task worker checks incoming targets and tasks with.
struct Inputs {
    arm: Arm,
    target: String,
    task: String,
    endpoints: Endpoints,
    own_zid: String,
}

impl Inputs {
    /// A sample checked and turned into a request (`None`: dropped, with its log line).
    fn request(&self, kind: Input, s: &zenoh::sample::Sample, c: &mut Counters) -> Option<Request> {
        let (fqn, ty) = match kind {
            Input::Target => (&self.target, &rmw::POINT_STAMPED),
            Input::Task => (&self.task, &rmw::STRING),
        };
        let nodes = || publishers_of(&self.endpoints, &self.own_zid, fqn);
        let r = match kind {
            Input::Target => check_sample::<PointStamped>(s, fqn, ty, nodes).and_then(|(p, o)| {
                match self.arm.target(&p) {
                    Ok(t) => Ok(Request::Set(t, o)),
                    Err(why) => Err((o, why)),
                }
            }),
            Input::Task => check_sample::<StringMsg>(s, fqn, ty, nodes).and_then(|(m, o)| {
                match parse_task(&m.data) {
                    Ok(TaskMsg::Clear(f)) => Ok(Request::Clear(f, o)),
                    Ok(TaskMsg::Set(t)) => Ok(Request::Set(t, o)),
                    Err(why) => Err((o, why)),
                }
            }),
        };
        match r {
            Ok(r) => {
                c.taken += 1;
                Some(r)
            }
            Err((o, why)) => {
                dropped(c, &o, why);
                None
            }
        }
    }
}

/// The running skills' fields, shared by the task worker and the thread that reads them
/// again every second (reading them takes tens of milliseconds: not on a target's path).
type Infos = std::sync::Arc<std::sync::Mutex<Vec<skillfield_bus::SkillInfo>>>;

/// Reads the running skills' fields into `infos` every second until `stop` is dropped.
fn refresh_infos(namespace: String, infos: Infos, stop: mpsc::Receiver<()>) {
    let client = match Client::open_as(&namespace, "ros2-skills") {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("cannot read the running skills' fields: {e}");
            return;
        }
    };
    // Reading the skills' fields lists the bus's services (files): done again only when the
    // arbiter's list of skills changed (a skill joined, left or restarted), else every 30 s.
    let mut listed: Option<Vec<(Name, u64, u64)>> = None;
    let mut read_at: Option<Instant> = None;
    loop {
        let now_listed = client.latest_status().ok().flatten().map(|s| {
            let n = (s.skill_count as usize).min(s.skills.len());
            s.skills[..n]
                .iter()
                .map(|k| (k.name, k.origin, k.field_hash))
                .collect::<Vec<_>>()
        });
        if now_listed.is_none()
            || now_listed != listed
            || read_at.is_none_or(|t| t.elapsed() >= Duration::from_secs(30))
        {
            if let Ok(v) = client.skill_infos()
                && let Ok(mut g) = infos.lock()
            {
                *g = v;
                read_at = Some(Instant::now());
            }
            listed = now_listed;
        }
        match stop.recv_timeout(Duration::from_secs(1)) {
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            _ => return,
        }
    }
}

/// Targets and tasks waiting for the task worker; more are dropped (see [`queue_full`]).
const INPUT_QUEUE: usize = 64;

/// A target or task dropped because [`INPUT_QUEUE`] requests already wait: logged at most
/// once a second.
fn queue_full(kind: Input) {
    static LAST: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let now = now_ns() / 1_000_000_000;
    if LAST.swap(now, std::sync::atomic::Ordering::Relaxed) != now {
        tracing::warn!(
            input = ?kind,
            "dropped: {INPUT_QUEUE} targets and tasks already wait for the arbiter"
        );
    }
}

/// The worker that sets and clears tasks (each waits for the arbiter's acknowledgement, so it
/// runs beside the loop that publishes the states). It refuses what the running skills do not
/// serve (an unknown field, a value outside its field) with a log line.
fn task_worker(
    namespace: String,
    rx: mpsc::Receiver<Request>,
    inputs: Inputs,
    halt: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> Counters {
    let mut counters = Counters::default();
    let client = match Client::open_as(&namespace, "ros2-tasks") {
        Ok(c) => c,
        Err(e) => {
            tracing::error!("the task worker cannot open the namespace: {e}");
            return counters;
        }
    };
    // Connect to the arbiter's task table now, not at the first target.
    let _ = client.tasks();
    let infos: Infos = Default::default();
    if let (Ok(v), Ok(mut g)) = (client.skill_infos(), infos.lock()) {
        *g = v;
    }
    let (stop, stopped) = mpsc::channel::<()>();
    let refresher = {
        let (ns, infos) = (namespace.clone(), infos.clone());
        std::thread::Builder::new()
            .name("ros2-skills".into())
            .spawn(move || refresh_infos(ns, infos, stopped))
    };
    // A target that does not fit the fields as last read is checked again against the
    // fields read now (a skill may have joined since).
    let check = |t: &Target| -> skillfield_client::Result<()> {
        let cached = infos.lock().map(|g| g.clone()).unwrap_or_default();
        if skillfield_client::check_task(&cached, &t.field, &t.values).is_ok() {
            return Ok(());
        }
        let now = client.skill_infos()?;
        let r = skillfield_client::check_task(&now, &t.field, &t.values);
        if let Ok(mut g) = infos.lock() {
            *g = now;
        }
        r
    };
    loop {
        if halt.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
        let r = match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(Request::Sample(kind, s)) => match inputs.request(kind, &s, &mut counters) {
                Some(r) => r,
                None => continue,
            },
            Ok(r) => r,
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if halt.load(std::sync::atomic::Ordering::Relaxed) {
                    break;
                }
                continue;
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        };
        let (what, o, res) = match r {
            Request::Set(t, o) => {
                let res = check(&t)
                    .and_then(|()| client.send_task(&t.field, Some((&t.values, t.relation))));
                (t.to_string(), o, res)
            }
            Request::Clear(f, o) => (format!("clear {f}"), o, client.clear_task(&f)),
            Request::Sample(..) => continue,
        };
        match res {
            Ok(table) => {
                // From the publisher's source timestamp (the network's share, then the
                // adapter's and the arbiter's) to the table that holds the task.
                let ack_ns = now_ns() as i64;
                let latency_ms = o.sent_ns.map(|s| (ack_ns - s) as f64 / 1e6);
                let network_ms = o.sent_ns.map(|s| (o.received_ns - s) as f64 / 1e6);
                let adapter_ms = (ack_ns - o.received_ns) as f64 / 1e6;
                tracing::info!(
                    topic = o.topic,
                    publisher = o.publisher,
                    task = what,
                    table = table.seq,
                    latency_ms,
                    network_ms,
                    adapter_ms,
                    "task acknowledged"
                );
            }
            Err(e) => tracing::warn!(
                topic = o.topic,
                publisher = o.publisher,
                nodes = o.nodes,
                "dropped a message: {what}: {e}"
            ),
        }
    }
    drop(stop);
    if let Ok(h) = refresher {
        let _ = h.join();
    }
    counters
}

/// The ROS side: the zenoh session, the node's tokens, its publishers and subscribers.
struct Ros {
    session: zenoh::Session,
    node: Node,
    domain: u32,
    /// Tokens held for as long as the adapter runs.
    tokens: Vec<zenoh::liveliness::LivelinessToken>,
    /// `/joint_states` out (not in body mode).
    joint_states: Option<Out>,
    /// `/joint_states` in (body mode).
    robot_states: Option<In>,
    /// `/<controller>/commands` out (body mode).
    commands: Option<Out>,
    status: Option<Out>,
    /// `/skillfield/target` and `/skillfield/task`: zenoh hands each message to the task
    /// worker as it arrives.
    inputs: Vec<zenoh::pubsub::Subscriber<()>>,
    /// Their fully qualified names.
    target_fqn: String,
    task_fqn: String,
    /// Discovery: the endpoints others declared, by token key.
    discovery: Sub,
    endpoints: Endpoints,
    next_entity: u32,
}

/// The endpoints discovery knows, by token key (shared with the task worker).
type Endpoints = std::sync::Arc<std::sync::Mutex<BTreeMap<String, rmw::Endpoint>>>;

/// The nodes that publish on `fqn` (other than this session), as discovery knows them.
fn publishers_of(endpoints: &Endpoints, own_zid: &str, fqn: &str) -> String {
    let Ok(map) = endpoints.lock() else {
        return "unknown".into();
    };
    let mut v: Vec<&str> = map
        .values()
        .filter(|e| e.kind == "MP" && e.topic == fqn && e.zid != own_zid)
        .map(|e| e.node.as_str())
        .collect();
    v.sort_unstable();
    v.dedup();
    if v.is_empty() {
        "none discovered".into()
    } else {
        v.join(",")
    }
}

/// A zenoh subscriber read by polling.
type Sub = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// A publisher with its sequence number and gid.
struct Out {
    publisher: zenoh::pubsub::Publisher<'static>,
    seq: i64,
    gid: [u8; 16],
}

impl Out {
    fn put(&mut self, payload: Vec<u8>) -> Result<()> {
        self.seq += 1;
        let att = Attachment {
            seq: self.seq,
            timestamp_ns: now_ns() as i64,
            gid: self.gid,
        };
        self.publisher
            .put(payload)
            .attachment(att.encode().to_vec())
            .wait()
            .map_err(|e| anyhow::anyhow!("publishing on {}: {e}", self.publisher.key_expr()))
    }
}

/// A subscription: every type and hash on the topic's key, so a wrong one is seen (and
/// dropped with a log line) rather than missed.
struct In {
    fqn: String,
    ty: &'static TypeInfo,
    subscriber: Sub,
}

impl Ros {
    fn open(args: &Args, domain: u32, tx: &mpsc::SyncSender<Request>) -> Result<Self> {
        let ns = if args.ros_namespace.is_empty() {
            "/".to_string()
        } else {
            args.ros_namespace.clone()
        };
        // The system file's `[ros2]` section is checked by the same rules when it is read.
        skillfield_system::check_ros_namespace(&ns)
            .map_err(|e| anyhow::anyhow!("--ros-namespace {e}"))?;
        skillfield_system::check_ros_name(&args.node_name)
            .map_err(|e| anyhow::anyhow!("--node-name {e}"))?;
        if args.body {
            skillfield_system::check_ros_relative(&args.controller)
                .map_err(|e| anyhow::anyhow!("--controller {e}"))?;
        }
        let session = zenoh::open(zenoh_config(&args.listen, &args.connect)?)
            .wait()
            .map_err(|e| anyhow::anyhow!("opening the zenoh session: {e}"))?;
        let node = Node {
            domain,
            zid: session.zid().to_string(),
            id: 0,
            namespace: ns,
            name: args.node_name.clone(),
        };
        let discovery = session
            .liveliness()
            .declare_subscriber(format!("{}/{domain}/**", rmw::ADMIN_SPACE))
            .history(true)
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to discovery: {e}"))?;
        let token = session
            .liveliness()
            .declare_token(node.token())
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring the node's token: {e}"))?;
        let mut ros = Self {
            session,
            node,
            domain,
            tokens: vec![token],
            joint_states: None,
            robot_states: None,
            commands: None,
            status: None,
            inputs: Vec::new(),
            target_fqn: String::new(),
            task_fqn: String::new(),
            discovery,
            endpoints: Default::default(),
            next_entity: 1,
        };
        if args.body {
            ros.robot_states = Some(ros.subscription(topics::JOINT_STATES, &rmw::JOINT_STATE)?);
            let commands = format!("{}/commands", args.controller);
            ros.commands = Some(ros.publisher(&commands, &rmw::FLOAT64_MULTI_ARRAY, true)?);
        } else {
            ros.joint_states =
                Some(ros.publisher(topics::JOINT_STATES, &rmw::JOINT_STATE, true)?);
        }
        ros.status = Some(ros.publisher(topics::STATUS, &rmw::STRING, false)?);
        ros.target_fqn = ros.handed_over(topics::TARGET, &rmw::POINT_STAMPED, Input::Target, tx)?;
        ros.task_fqn = ros.handed_over(topics::TASK, &rmw::STRING, Input::Task, tx)?;
        Ok(ros)
    }

    fn fqn(&self, topic: &str) -> String {
        rmw::qualify(&self.node.namespace, topic)
    }

    fn token(&mut self, kind: EntityKind, fqn: &str, ty: &TypeInfo) -> Result<u32> {
        let entity = self.next_entity;
        self.next_entity += 1;
        let t = self
            .session
            .liveliness()
            .declare_token(self.node.endpoint_token(entity, kind, fqn, ty))
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring the token of {fqn}: {e}"))?;
        self.tokens.push(t);
        Ok(entity)
    }

    /// A publisher on `topic` with its token; `block`: a subscriber that falls behind slows
    /// the adapter rather than lose messages.
    fn publisher(&mut self, topic: &str, ty: &TypeInfo, block: bool) -> Result<Out> {
        let fqn = self.fqn(topic);
        // Reliable, as the tokens' QoS says, for the joint states and the robot's commands:
        // a subscriber that falls behind for a moment slows the adapter instead of losing
        // messages (zenoh closes a session that blocks it for 5 s). The status is the newest
        // value, sent 10 times a second: a slow status subscriber loses some rather than
        // holding up the loop that carries the robot's states and commands.
        let congestion = if block {
            zenoh::qos::CongestionControl::Block
        } else {
            zenoh::qos::CongestionControl::Drop
        };
        let publisher = self
            .session
            .declare_publisher(rmw::topic_key(self.domain, &fqn, ty))
            .encoding(zenoh::bytes::Encoding::APPLICATION_CDR)
            .express(true)
            .congestion_control(congestion)
            .wait()
            .map_err(|e| anyhow::anyhow!("declaring the publisher of {fqn}: {e}"))?;
        let entity = self.token(EntityKind::Publisher, &fqn, ty)?;
        Ok(Out {
            publisher,
            seq: 0,
            gid: rmw::gid_of(&self.session.zid().to_le_bytes(), entity),
        })
    }

    /// A subscription on `topic` with its token.
    fn subscription(&mut self, topic: &str, ty: &'static TypeInfo) -> Result<In> {
        let fqn = self.fqn(topic);
        let key = format!("{}/{}/*/*", self.domain, fqn.trim_start_matches('/'));
        let subscriber = self
            .session
            .declare_subscriber(key)
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {fqn}: {e}"))?;
        self.token(EntityKind::Subscription, &fqn, ty)?;
        Ok(In {
            fqn,
            ty,
            subscriber,
        })
    }

    /// A subscription on `topic` with its token whose messages zenoh hands to the task
    /// worker as they arrive; returns the topic's fully qualified name.
    fn handed_over(
        &mut self,
        topic: &str,
        ty: &'static TypeInfo,
        kind: Input,
        tx: &mpsc::SyncSender<Request>,
    ) -> Result<String> {
        let fqn = self.fqn(topic);
        let key = format!("{}/{}/*/*", self.domain, fqn.trim_start_matches('/'));
        let tx = tx.clone();
        let subscriber = self
            .session
            .declare_subscriber(key)
            .callback(move |s| {
                if let Err(mpsc::TrySendError::Full(_)) = tx.try_send(Request::Sample(kind, s)) {
                    queue_full(kind);
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {fqn}: {e}"))?;
        self.inputs.push(subscriber);
        self.token(EntityKind::Subscription, &fqn, ty)?;
        Ok(fqn)
    }

    /// Takes in what discovery reports.
    fn discover(&mut self) {
        while let Ok(Some(s)) = self.discovery.try_recv() {
            let key = s.key_expr().as_str().to_string();
            let Ok(mut map) = self.endpoints.lock() else {
                return;
            };
            match s.kind() {
                zenoh::sample::SampleKind::Put => {
                    if let Some(e) = rmw::parse_endpoint_token(&key) {
                        map.insert(key, e);
                    }
                }
                zenoh::sample::SampleKind::Delete => {
                    map.remove(&key);
                }
            }
        }
    }
}

/// One message checked up to its CDR (its key's type and hash, its attachment, its
/// bytes): the message and who sent it, or who sent it and why it is dropped.
fn check_sample<M: Message>(
    s: &zenoh::sample::Sample,
    fqn: &str,
    ty: &TypeInfo,
    nodes: impl FnOnce() -> String,
) -> Result<(M, Origin), (Origin, String)> {
    let att = s.attachment().map(|a| Attachment::decode(&a.to_bytes()));
    let mut o = Origin {
        topic: fqn.to_string(),
        publisher: match &att {
            Some(Ok(a)) => rmw::gid_hex(&a.gid),
            _ => "unknown".into(),
        },
        nodes: nodes(),
        sent_ns: None,
        received_ns: now_ns() as i64,
    };
    let key = s.key_expr().as_str();
    let mut parts = key.rsplitn(3, '/');
    let (hash, dds) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    if dds != ty.dds {
        return Err((o, format!("type {dds}, expected {}", ty.dds)));
    }
    if hash != ty.hash {
        return Err((o, format!("type hash {hash}, expected Jazzy's {}", ty.hash)));
    }
    match att {
        Some(Ok(a)) => o.sent_ns = Some(a.timestamp_ns),
        Some(Err(e)) => return Err((o, e.to_string())),
        None => {
            let why = "no attachment (rmw_zenoh sends one with every message)";
            return Err((o, why.into()));
        }
    }
    match M::decode(&s.payload().to_bytes()) {
        Ok(m) => Ok((m, o)),
        Err(e) => Err((o, format!("malformed {}: {e}", ty.ros))),
    }
}

/// The messages that arrived on a polled subscription, checked ([`check_sample`]); the
/// others dropped with their log lines.
fn receive<M: Message>(ros: &Ros, input: Option<&In>, counters: &mut Counters) -> Vec<(M, Origin)> {
    let mut out = Vec::new();
    let Some(input) = input else {
        return out;
    };
    while let Ok(Some(s)) = input.subscriber.try_recv() {
        let nodes = || publishers_of(&ros.endpoints, &ros.node.zid, &input.fqn);
        match check_sample::<M>(&s, &input.fqn, input.ty, nodes) {
            Ok(x) => out.push(x),
            Err((o, why)) => dropped(counters, &o, why),
        }
    }
    out
}

/// The robot side: the joint names, the base frame and what the last state was.
#[derive(Clone)]
struct Arm {
    names: Vec<String>,
    base_frame: String,
    target_field: String,
    last: Option<State>,
    last_sent: Option<u64>,
    min_period_ns: u64,
}

impl Arm {
    /// The joint state of `s` (velocity from the state before it).
    fn joint_state(&self, s: &State) -> JointState {
        let dof = self.names.len();
        let q = &s.joints[..dof];
        let velocity = match &self.last {
            Some(p) if s.time_ns > p.time_ns && p.origin == s.origin => {
                let dt = (s.time_ns - p.time_ns) as f64 * 1e-9;
                q.iter()
                    .zip(&p.joints[..dof])
                    .map(|(a, b)| (a - b) / dt)
                    .collect()
            }
            _ => vec![0.0; dof],
        };
        JointState {
            header: Header {
                stamp: Time::from_ns(s.sent_ns),
                frame_id: String::new(),
            },
            name: self.names.clone(),
            position: q.to_vec(),
            velocity,
            effort: Vec::new(),
        }
    }

    /// A target point: in the base frame (or none named), finite.
    fn target(&self, p: &PointStamped) -> Result<Target, String> {
        let f = &p.header.frame_id;
        if !f.is_empty() && *f != self.base_frame {
            return Err(format!(
                "frame_id `{}`: targets are in the base frame `{}` (or give none)",
                short(f),
                self.base_frame
            ));
        }
        if let Some(k) = p.point.iter().position(|v| !v.is_finite()) {
            return Err(format!("point.{} is {}", ["x", "y", "z"][k], p.point[k]));
        }
        Ok(Target {
            field: self.target_field.clone(),
            values: p.point.to_vec(),
            relation: Default::default(),
        })
    }
}

/// At most 60 characters of `s` (a long value is not echoed in full).
fn short(s: &str) -> String {
    skillfield_population::shorten(s, 60)
}

/// What a `/skillfield/task` message asks for.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskMsg {
    /// Set a target (`FIELD=v1,...` or `FIELD>=v1,...`).
    Set(Target),
    /// Clear a field's task (`clear FIELD`).
    Clear(String),
}

/// Reads a task message: `clear FIELD`, or `FIELD=v1,...` / `FIELD>=v1,...` as the CLI's
/// `task set` takes it.
pub fn parse_task(text: &str) -> Result<TaskMsg, String> {
    let t = text.trim();
    if let Some(f) = t.strip_prefix("clear ") {
        let f = f.trim();
        if f.is_empty() || f.contains(char::is_whitespace) {
            return Err(format!("`{}`: expected `clear FIELD`", short(t)));
        }
        return Ok(TaskMsg::Clear(f.to_string()));
    }
    Target::parse(t).map(TaskMsg::Set)
}

/// The body of a run in body mode: the robot, its bus ports and the role lock that keeps a
/// simulator out.
struct BodyMode {
    body: crate::body::Body,
    state_out: skillfield_bus::Outbox<State>,
    commands: skillfield_bus::Inbox<Command>,
    _role: skillfield_bus::process::RoleLock,
    /// Robot states dropped so far, and their log line (at most one a second: a robot
    /// sends hundreds of states a second).
    refused: (u64, skillfield_bus::SparseLog),
}

impl BodyMode {
    fn new(args: &Args, bus: &Bus, robot: Robot, sys: &skillfield_system::System) -> Result<Self> {
        let role = skillfield_bus::process::RoleLock::acquire(
            &args.namespace,
            "simulator",
            &format!(
                "the ROS 2 body of system `{}` (skillfield ros2 --body)",
                sys.name
            ),
        )
        .context("the ROS 2 body takes the simulator's place (one per namespace)")?;
        let cfg = crate::body::BodyConfig {
            controller_joints: args
                .controller_joints
                .clone()
                .unwrap_or_else(|| robot.joint_names().iter().map(|s| s.to_string()).collect()),
            hold: args.hold.clone(),
            max_velocity: args.max_velocity.unwrap_or(sys.simulator.max_velocity),
            stale: Duration::from_millis(args.stale_ms),
            dry_run: args.dry_run,
        };
        let body = crate::body::Body::new(robot, cfg).context("the ROS 2 body")?;
        Ok(Self {
            body,
            state_out: bus.publisher::<State>()?,
            commands: bus.subscriber::<Command>()?,
            _role: role,
            refused: (0, skillfield_bus::SparseLog::default()),
        })
    }

    /// One round: commands in, robot states in (each published as a state and answered by
    /// a command), staleness.
    fn step(&mut self, ros: &mut Ros, counters: &mut Counters) -> Result<()> {
        while let Some(c) = self.commands.next()? {
            self.body.command(&c);
        }
        for (js, o) in receive::<JointState>(ros, ros.robot_states.as_ref(), counters) {
            let q = match self.body.positions(&js) {
                Ok(q) => q,
                Err(e) => {
                    self.body.refuse(&e);
                    self.refused.0 += 1;
                    if self.refused.1.say(Duration::from_secs(1)).is_some() {
                        dropped(
                            counters,
                            &o,
                            format_args!("joint states {e} ({} so far)", self.refused.0),
                        );
                    } else {
                        counters.dropped += 1;
                    }
                    continue;
                }
            };
            let s = self.body.take(q)?;
            self.state_out.send(s)?;
            counters.joint_states += 1;
            if let Some(m) = self.body.next_command() {
                if self.body.dry_run() {
                    let topic = ros
                        .commands
                        .as_ref()
                        .map_or("", |c| c.publisher.key_expr().as_str())
                        .to_string();
                    self.body.log_dry(&m, &topic);
                } else if let Some(out) = &mut ros.commands {
                    out.put(m.encode())?;
                }
            }
        }
        self.body.check_stale();
        Ok(())
    }
}

/// `skillfield ros2`: runs until `--duration`, SIGINT/SIGTERM or the launcher's end.
pub fn run(args: &Args) -> Result<Counters> {
    let domain = domain_id(
        args.domain_id,
        std::env::var("ROS_DOMAIN_ID").ok().as_deref(),
    )?;
    if let Some(r) = args.rate
        && !(r.is_finite() && r > 0.0)
    {
        bail!("--rate {r}: must be > 0");
    }
    if args.listen.is_empty() && args.connect.is_empty() {
        bail!("give at least one --listen or --connect endpoint (tcp/ADDR:PORT)");
    }
    if !args.body && (args.dry_run || !args.hold.is_empty() || args.controller_joints.is_some()) {
        bail!(
            "--dry-run, --hold and --controller-joints drive a ROS 2 robot as the body: give --body"
        );
    }
    let client = Client::open_as(&args.namespace, "ros2")?;
    let file = system_file(&client, args.system.as_deref())?;
    let sys = skillfield_system::System::load(&file)?;
    let robot = Robot::load(&sys.robot)
        .with_context(|| format!("{}: robot {}", file.display(), sys.robot.display()))?;
    let mut arm = Arm {
        names: robot.joint_names().iter().map(|s| s.to_string()).collect(),
        base_frame: args.base_frame.clone().unwrap_or_else(|| sys.base_frame()),
        target_field: args.target_field.clone(),
        last: None,
        last_sent: None,
        min_period_ns: args.rate.map_or(0, |r| (1e9 / r) as u64),
    };
    // The system's `[realtime]`, as the simulator and the arbiter take it: before zenoh's and
    // the task worker's threads start, which inherit it. The adapter relays the targets (and,
    // as the body, the states and commands) on the control path.
    skillfield_bus::process::realtime_or_warn(sys.realtime.map(|r| r.priority), "ros2 adapter");
    let bus = Bus::open(&args.namespace, "ros2")?;
    let mut body = if args.body {
        Some(BodyMode::new(args, &bus, robot, &sys)?)
    } else {
        None
    };
    // Bounded: a publisher faster than the arbiter's acknowledgements (or an arbiter that
    // restarts) must not queue targets that would be applied seconds later.
    let (tx, rx) = mpsc::sync_channel(INPUT_QUEUE);
    let mut ros = Ros::open(args, domain, &tx)?;
    tracing::info!(
        namespace = args.namespace,
        domain,
        node = ros.node.name,
        ros_namespace = ros.node.namespace,
        base_frame = arm.base_frame,
        joints = ?arm.names,
        body = args.body,
        dry_run = args.dry_run,
        listen = ?args.listen,
        connect = ?args.connect,
        "ROS 2 (Jazzy, rmw_zenoh) adapter up"
    );
    let ns = args.namespace.clone();
    let inputs = Inputs {
        arm: arm.clone(),
        target: ros.target_fqn.clone(),
        task: ros.task_fqn.clone(),
        endpoints: ros.endpoints.clone(),
        own_zid: ros.node.zid.clone(),
    };
    let halt = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let worker = {
        let halt = halt.clone();
        std::thread::Builder::new()
            .name("ros2-tasks".into())
            .spawn(move || task_worker(ns, rx, inputs, halt))
            .context("starting the task worker")?
    };
    let served = serve(args, &client, &bus, &mut ros, &mut arm, body.as_mut());
    // The inputs' callbacks hold senders: undeclare them, then let the worker finish.
    ros.inputs.clear();
    drop(tx);
    halt.store(true, std::sync::atomic::Ordering::Relaxed);
    let taken = worker.join().unwrap_or_default();
    let mut counters = served?;
    counters.taken += taken.taken;
    counters.dropped += taken.dropped;
    tracing::info!(
        joint_states = counters.joint_states,
        status = counters.status,
        taken = counters.taken,
        dropped = counters.dropped,
        commands = body.as_ref().map_or(0, |b| b.body.commands),
        "stopped"
    );
    let _ = ros.session.close().wait();
    Ok(counters)
}

/// The adapter's loop: woken by each state (as a ROS 2 view) or each command (as the
/// body), at least every millisecond for what comes from the network.
fn serve(
    args: &Args,
    client: &Client,
    bus: &Bus,
    ros: &mut Ros,
    arm: &mut Arm,
    mut body: Option<&mut BodyMode>,
) -> Result<Counters> {
    // The body publishes the states itself: it reads none.
    let states = match body {
        None => Some(bus.subscriber::<State>()?),
        Some(_) => None,
    };
    let wake = if body.is_some() {
        bus.waker::<Command>()?
    } else {
        bus.waker::<State>()?
    };
    let ws = bus.wait_set()?;
    let _g = ws
        .attach_notification(&wake)
        .context("attaching the wake-up listener")?;
    let mut counters = Counters::default();
    let until = args
        .duration
        .map(|d| Instant::now() + Duration::from_secs_f64(d.max(0.0)));
    let mut watch = skillfield_bus::process::LauncherWatch::new(args.launcher);
    let mut last_status: Option<Instant> = None;
    let launcher_info = client.launcher()?;
    loop {
        if wait_once(&ws, Duration::from_millis(1), |_| {})? == Wake::Stop {
            break;
        }
        skillfield_bus::drain(&wake);
        match &mut body {
            Some(b) => b.step(ros, &mut counters)?,
            None => {
                while let Some(s) = states.as_ref().map_or(Ok(None), |i| i.next())? {
                    publish_state(ros, arm, &s, &mut counters)?;
                }
            }
        }
        if last_status.is_none_or(|t| t.elapsed() >= STATUS_PERIOD) {
            last_status = Some(Instant::now());
            if let Some(st) = client.latest_status()? {
                let mut v = StatusView::new(&args.namespace, &st, launcher_info.as_ref());
                v.base_frame = Some(arm.base_frame.clone());
                let data = serde_json::to_string(&v)?;
                if let Some(out) = &mut ros.status {
                    out.put(StringMsg { data }.encode())?;
                }
                counters.status += 1;
            }
        }
        ros.discover();
        if until.is_some_and(|u| Instant::now() >= u) {
            break;
        }
        if watch.gone(Instant::now()) {
            tracing::info!("the launcher is gone: stopping");
            break;
        }
    }
    Ok(counters)
}

/// Publishes `/joint_states` for a simulator state (at most at `--rate`).
fn publish_state(ros: &mut Ros, arm: &mut Arm, s: &State, counters: &mut Counters) -> Result<()> {
    if s.dof as usize != arm.names.len() {
        tracing::warn!(
            dof = s.dof,
            joints = arm.names.len(),
            "a state of another arm: not published"
        );
        return Ok(());
    }
    let due = arm
        .last_sent
        .is_none_or(|t| s.time_ns.saturating_sub(t) >= arm.min_period_ns || s.time_ns < t);
    if due {
        let js = arm.joint_state(s);
        if let Some(out) = &mut ros.joint_states {
            out.put(js.encode())?;
        }
        counters.joint_states += 1;
        arm.last_sent = Some(s.time_ns);
    }
    arm.last = Some(*s);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_domain_is_the_flag_else_the_environment_else_zero() {
        assert_eq!(domain_id(Some(7), Some("3")).unwrap(), 7);
        assert_eq!(domain_id(None, Some(" 3 ")).unwrap(), 3);
        assert_eq!(domain_id(None, Some("")).unwrap(), 0);
        assert_eq!(domain_id(None, None).unwrap(), 0);
        let e = domain_id(None, Some("lab")).unwrap_err().to_string();
        assert!(e.contains("$ROS_DOMAIN_ID is `lab`"), "{e}");
    }

    #[test]
    fn task_messages_are_the_clis_syntax_or_clear() {
        assert_eq!(
            parse_task(" clear hand ").unwrap(),
            TaskMsg::Clear("hand".into())
        );
        match parse_task("quality>=0.4").unwrap() {
            TaskMsg::Set(t) => {
                assert_eq!(
                    (t.field.as_str(), t.values.as_slice()),
                    ("quality", &[0.4][..])
                );
                assert_eq!(t.relation, skillfield_skill::Relation::AtLeast);
            }
            m => panic!("{m:?}"),
        }
        assert!(
            parse_task("clear a b")
                .unwrap_err()
                .contains("expected `clear FIELD`")
        );
        assert!(
            parse_task("hand: up")
                .unwrap_err()
                .contains("expected FIELD=v1,v2")
        );
    }

    #[test]
    fn a_target_must_be_in_the_base_frame_and_finite() {
        let arm = Arm {
            names: vec!["a".into()],
            base_frame: "root_link".into(),
            target_field: "hand".into(),
            last: None,
            last_sent: None,
            min_period_ns: 0,
        };
        let p = |frame: &str, point: [f64; 3]| PointStamped {
            header: Header {
                frame_id: frame.into(),
                ..Default::default()
            },
            point,
        };
        let t = arm.target(&p("", [0.1, 0.2, 0.3])).unwrap();
        assert_eq!((t.field.as_str(), t.values), ("hand", vec![0.1, 0.2, 0.3]));
        assert!(arm.target(&p("root_link", [0.1, 0.2, 0.3])).is_ok());
        let e = arm.target(&p("world", [0.1, 0.2, 0.3])).unwrap_err();
        assert!(
            e.contains("frame_id `world`") && e.contains("`root_link`"),
            "{e}"
        );
        let e = arm.target(&p("", [0.1, f64::INFINITY, 0.3])).unwrap_err();
        assert_eq!(e, "point.y is inf");
    }
}
