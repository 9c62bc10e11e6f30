//! The processes' bus: namespaces, topics, messages and iceoryx2 ports. This is the only crate
//! that uses iceoryx2.
//!
//! Every process opens a [`Bus`] for a *namespace*. The namespace becomes the iceoryx2 file
//! prefix (`sf_<namespace>_`), so two runs on one machine never see each other's services,
//! shared memory or nodes. The topics and event services inside a namespace are declared in
//! [`topics`], one declaration each (message type, service name, QoS, wake-up event, who
//! sends and who reads); the ports are generic over the message type:
//!
//! ```no_run
//! use skillfield_bus::{Bus, State};
//! let bus = Bus::open("demo", "probe")?;
//! let states = bus.subscriber::<State>()?;   // `state`, with its QoS and history
//! let woken = bus.waker::<State>()?;         // the event the simulator notifies per state
//! for t in bus.topics()? {
//!     println!("{} ({})", t.service, t.topic.type_name);
//! }
//! # Ok::<(), skillfield_bus::BusError>(())
//! ```
//!
//! Pub/sub wakes nobody: a publisher whose topic declares a wake-up event notifies it after
//! each message. Skills are discovered at run time: each holds a notifier on
//! `skills/announce`, which wakes the arbiter's listener, which then lists the response
//! services. Dead processes are noticed only when someone looks:
//! [`Housekeeper::sweep_dead_nodes`] (the arbiter calls it periodically, off its control loop)
//! removes their resources.
//!
//! Signals: the bus's nodes and wait sets leave SIGINT/SIGTERM to iceoryx2's handler, which
//! only records them; event loops return [`Wake::Stop`] and the process exits cleanly. Other
//! signals that handler records (SIGCONT, SIGTSTP, SIGURG, ...) only wake the loop.

mod error;
pub mod field;
mod messages;
mod ports;
pub mod process;
pub mod raw;
mod sparse_log;
pub mod topics;
pub mod view;

pub use error::{BusError, IpcError};
pub use messages::*;
pub use ports::{FieldUpdate, Inbox, Outbox, SliceInbox, SliceOutbox};
pub use sparse_log::SparseLog;
pub use topics::{EventDecl, Message, Notification, Shape, SliceHeader, Topic, TopicDecl};

use error::{ipc, ipc_at};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Pattern;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The iceoryx2 service flavour: inter-process, single-threaded ports.
pub type Svc = ipc::Service;

/// An event listener of the bus (attach it to a [`Bus::wait_set`]).
pub type EventListener = Listener<Svc>;

/// The default namespace, so that a user's commands meet without the flag.
pub const DEFAULT_NAMESPACE: &str = "skillfield";

fn valid_token(s: &str, max: usize) -> bool {
    !s.is_empty()
        && s.len() <= max
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

/// Checks a skill name (it becomes part of service names and a [`Name`]).
pub fn check_skill_name(s: &str) -> Result<(), BusError> {
    if valid_token(s, NAME_LEN) {
        Ok(())
    } else {
        Err(BusError::BadName(s.to_string()))
    }
}

/// Wall-clock nanoseconds (for latency stamps only; all control uses monotonic time).
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// This process's incarnation: a number, never 0, that differs between any two process starts
/// (a hash of the pid and the wall clock at the first call). Every stream of counted messages
/// names the incarnation of its publisher (`State::origin`, `Command::origin`, ...), so a
/// reader tells a restarted publisher, which counts from 1 again, from the one it replaced,
/// and nobody has to remember a dead process's counters.
pub fn incarnation() -> u64 {
    static ID: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *ID.get_or_init(|| {
        // SplitMix64 of the clock and the pid: two starts differ in at least one of them.
        let mut z = now_ns() ^ (u64::from(std::process::id()) << 40);
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        (z ^ (z >> 31)).max(1)
    })
}

/// What became of a request to stop a skill ([`Bus::stop_skill`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopRequest {
    /// The skill's process got it.
    Delivered,
    /// No skill of that name is registered.
    NoSuchSkill,
    /// The skill is registered but its process does not listen: it is exiting, or it died
    /// and the arbiter's dead-node sweep has not removed what it left yet.
    NobodyListens,
}

/// Why an event loop woke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A tick or an event: keep going.
    Continue,
    /// SIGINT or SIGTERM: shut down.
    Stop,
}

/// A topic that exists in a namespace now ([`Bus::topics`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveTopic {
    /// Its declaration.
    pub topic: &'static TopicDecl,
    /// The service name.
    pub service: String,
    /// The skill, for a per-skill topic.
    pub skill: Option<String>,
    /// The message type name the service was created with (the declaration's, unless a
    /// process of another build created it).
    pub type_name: String,
    /// Processes that have it open.
    pub nodes: usize,
}

/// A process's connection to one namespace.
pub struct Bus {
    node: Node<Svc>,
    config: Config,
}

/// The iceoryx2 configuration of a namespace: its own file prefix.
fn namespace_config(namespace: &str) -> Result<Config, BusError> {
    if !valid_token(namespace, 40) {
        return Err(BusError::BadNamespace(namespace.to_string()));
    }
    let mut cfg = Config::default();
    cfg.global.prefix = FileName::new(format!("sf_{namespace}_").as_bytes())
        .map_err(|_| BusError::BadNamespace(namespace.to_string()))?;
    Ok(cfg)
}

/// The shared-memory files of namespace `namespace` that iceoryx2 keeps for the life of the
/// namespace (its node counter, `..._node.<version>.global_mgmt`), which iceoryx2 creates
/// writable by everyone.
fn global_mgmt_files(namespace: &str) -> Vec<std::path::PathBuf> {
    let prefix = format!("sf_{namespace}_");
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name().is_some_and(|n| {
                        let n = n.to_string_lossy();
                        n.starts_with(&prefix) && n.ends_with(".global_mgmt")
                    })
                })
                .collect()
        })
        .unwrap_or_default()
}

/// The uid owning a file of the namespace if it is not this user.
fn foreign_owner(namespace: &str) -> Option<u32> {
    use std::os::unix::fs::MetadataExt;
    let me = nix::unistd::getuid().as_raw();
    global_mgmt_files(namespace)
        .iter()
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| m.uid())
        .find(|&u| u != me)
}

/// Makes the namespace's node counter readable and writable by its owner only (iceoryx2
/// creates it for everyone; any user could zero it and lock the owner out).
fn secure(namespace: &str) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let me = nix::unistd::getuid().as_raw();
    for p in global_mgmt_files(namespace) {
        if let Ok(m) = std::fs::metadata(&p)
            && m.uid() == me
            && m.permissions().mode() & 0o077 != 0
        {
            let _ = std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600));
        }
    }
}

/// Removes what namespace `namespace` keeps when none of its processes runs any more: the
/// resources of dead processes and iceoryx2's node counter. Returns false (and removes
/// nothing but the dead's) while some process of it is alive. The launcher calls it after a
/// clean stop.
pub fn remove_if_unused(namespace: &str) -> Result<bool, BusError> {
    let config = namespace_config(namespace)?;
    let keeper = Housekeeper {
        config: config.clone(),
    };
    keeper.sweep_dead_nodes();
    let mut alive = false;
    Node::<Svc>::list(&config, |state| {
        if matches!(state, NodeState::Alive(_)) {
            alive = true;
        }
        CallbackProgression::Continue
    })
    .map_err(ipc("listing nodes"))?;
    if alive {
        return Ok(false);
    }
    for p in global_mgmt_files(namespace) {
        let _ = std::fs::remove_file(p);
    }
    Ok(true)
}

fn service_name(s: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(s).map_err(ipc_at("naming service", s))
}

impl Bus {
    /// Opens namespace `namespace` as node `node_name`.
    pub fn open(namespace: &str, node_name: &str) -> Result<Self, BusError> {
        set_log_level_from_env_or(LogLevel::Error);
        let config = namespace_config(namespace)?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(node_name).map_err(ipc_at("naming node", node_name))?)
            .config(&config)
            .create::<Svc>()
            .map_err(|e| match foreign_owner(namespace) {
                Some(owner) => BusError::NotYours {
                    namespace: namespace.to_string(),
                    owner,
                    me: nix::unistd::getuid().as_raw(),
                },
                None => ipc_at("opening namespace", namespace)(e),
            })?;
        secure(namespace);
        Ok(Self { node, config })
    }

    /// A publish-subscribe service builder with topic `t`'s QoS.
    fn with_qos<P, H>(
        b: iceoryx2::service::builder::publish_subscribe::Builder<P, H, Svc>,
        t: &TopicDecl,
    ) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, Svc>
    where
        P: std::fmt::Debug + IceoryxSend + ?Sized,
        H: std::fmt::Debug + ZeroCopySend,
    {
        b.max_publishers(t.qos.max_publishers)
            .max_subscribers(t.qos.max_subscribers)
            .max_nodes(t.max_nodes())
            .history_size(t.qos.history)
            .subscriber_max_buffer_size(t.observer_buffer())
            .enable_safe_overflow(true)
    }

    /// The service of topic `T` (for `skill`), created with its QoS if it does not exist.
    fn message_service<T: Message>(
        &self,
        skill: Option<&str>,
    ) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, BusError> {
        let t = T::TOPIC;
        let name = t.service(skill)?;
        let b = self
            .node
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<T>();
        Self::with_qos(b, t)
            .open_or_create()
            .map_err(ipc_at("opening topic", &name))
    }

    /// The service of slice topic `H` (for `skill`), created with its QoS if it does not
    /// exist (`create`), else only opened.
    fn slice_service<H: SliceHeader>(
        &self,
        skill: Option<&str>,
        create: bool,
    ) -> Result<publish_subscribe::PortFactory<Svc, [Unit], H>, BusError> {
        let t = H::TOPIC;
        let name = t.service(skill)?;
        let builder = self
            .node
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<[Unit]>()
            .user_header::<H>();
        if create {
            Self::with_qos(builder, t)
                .open_or_create()
                .map_err(ipc_at("opening topic", &name))
        } else {
            builder.open().map_err(ipc_at("opening topic", &name))
        }
    }

    /// Event service `e` (for `skill`), created if it does not exist.
    fn event_service(
        &self,
        e: &EventDecl,
        skill: Option<&str>,
    ) -> Result<event::PortFactory<Svc>, BusError> {
        let name = e.service(skill)?;
        self.node
            .service_builder(&service_name(&name)?)
            .event()
            .max_notifiers(e.max_notifiers)
            .max_listeners(e.max_listeners)
            .max_nodes(e.max_nodes())
            .event_id_max_value(topics::ID_MAX)
            .notifier_created_event(EventId::new(topics::ID_CREATED))
            .notifier_dropped_event(EventId::new(topics::ID_DROPPED))
            .notifier_dead_event(EventId::new(topics::ID_DEAD))
            .open_or_create()
            .map_err(ipc_at("opening event", &name))
    }

    fn notifiers(
        &self,
        t: &TopicDecl,
    ) -> Result<(Option<ports::Wakeup>, Option<ports::Wakeup>), BusError> {
        let make = |e: Option<&'static EventDecl>| -> Result<Option<ports::Wakeup>, BusError> {
            e.map(|e| {
                let svc = self.event_service(e, None)?;
                let notifier = svc
                    .notifier_builder()
                    .create()
                    .map_err(ipc_at("notifying", e.pattern))?;
                Ok(ports::Wakeup::new(svc, notifier))
            })
            .transpose()
        };
        Ok((make(t.wakes)?, make(t.announces)?))
    }

    fn make_publisher<T: Message>(&self, skill: Option<&str>) -> Result<Outbox<T>, BusError> {
        let svc = self.message_service::<T>(skill)?;
        let (wake, announce) = self.notifiers(T::TOPIC)?;
        Outbox::new(svc, wake, announce)
    }

    fn make_subscriber<T: Message>(&self, skill: Option<&str>) -> Result<Inbox<T>, BusError> {
        Inbox::new(self.message_service::<T>(skill)?, T::TOPIC.qos)
    }

    /// A publisher of namespace-wide topic `T` (it notifies the topic's wake-up event after
    /// each message).
    pub fn publisher<T: Message>(&self) -> Result<Outbox<T>, BusError> {
        self.make_publisher(None)
    }
    /// A publisher of skill `skill`'s topic `T`.
    pub fn publisher_of<T: Message>(&self, skill: &str) -> Result<Outbox<T>, BusError> {
        self.make_publisher(Some(skill))
    }
    /// A subscriber of namespace-wide topic `T` (with the topic's history on connect).
    pub fn subscriber<T: Message>(&self) -> Result<Inbox<T>, BusError> {
        self.make_subscriber(None)
    }
    /// A subscriber of skill `skill`'s topic `T`.
    pub fn subscriber_of<T: Message>(&self, skill: &str) -> Result<Inbox<T>, BusError> {
        self.make_subscriber(Some(skill))
    }

    fn make_slice_publisher<H: SliceHeader>(
        &self,
        skill: Option<&str>,
        units: usize,
    ) -> Result<SliceOutbox<H>, BusError> {
        let svc = self.slice_service::<H>(skill, true)?;
        let (wake, announce) = self.notifiers(H::TOPIC)?;
        SliceOutbox::new(svc, units, wake, announce)
    }

    /// A publisher of namespace-wide slice topic `H`, for a field of `units` units.
    pub fn slice_publisher<H: SliceHeader>(
        &self,
        units: usize,
    ) -> Result<SliceOutbox<H>, BusError> {
        self.make_slice_publisher(None, units)
    }
    /// A publisher of skill `skill`'s slice topic `H` (at most one per skill: a second one
    /// fails with an error saying so).
    pub fn slice_publisher_of<H: SliceHeader>(
        &self,
        skill: &str,
        units: usize,
    ) -> Result<SliceOutbox<H>, BusError> {
        self.make_slice_publisher(Some(skill), units)
    }
    /// A subscriber of namespace-wide slice topic `H`.
    pub fn slice_subscriber<H: SliceHeader>(&self) -> Result<SliceInbox<H>, BusError> {
        SliceInbox::new(self.slice_service::<H>(None, true)?, H::TOPIC.qos)
    }
    /// A subscriber of skill `skill`'s slice topic `H`; it does not create the service: an
    /// error for which [`BusError::is_missing`] holds if the skill has not published it.
    pub fn slice_subscriber_of<H: SliceHeader>(
        &self,
        skill: &str,
    ) -> Result<SliceInbox<H>, BusError> {
        SliceInbox::new(self.slice_service::<H>(Some(skill), false)?, H::TOPIC.qos)
    }

    /// A listener woken after each message of topic `T` (its declared wake-up event).
    pub fn waker<T: Topic>(&self) -> Result<EventListener, BusError> {
        let e = T::TOPIC.wakes.ok_or(BusError::Scope {
            topic: T::TOPIC.pattern,
            per_skill: T::TOPIC.per_skill(),
        })?;
        self.listener(e)
    }

    /// A listener on namespace-wide event service `e`.
    pub fn listener(&self, e: &EventDecl) -> Result<EventListener, BusError> {
        self.make_listener(e, None)
    }
    /// A listener on skill `skill`'s event service `e`.
    pub fn listener_of(&self, e: &EventDecl, skill: &str) -> Result<EventListener, BusError> {
        self.make_listener(e, Some(skill))
    }

    fn make_listener(&self, e: &EventDecl, skill: Option<&str>) -> Result<EventListener, BusError> {
        self.event_service(e, skill)?
            .listener_builder()
            .create()
            .map_err(ipc_at("listening on", e.pattern))
    }

    /// Whether a service of `pattern` exists now.
    fn exists(&self, name: &str, pattern: MessagingPattern) -> Result<bool, BusError> {
        Svc::does_exist(&service_name(name)?, &self.config, pattern)
            .map_err(ipc_at("looking up", name))
    }

    /// Names of the skills whose response services exist now.
    pub fn list_skills(&self) -> Result<Vec<String>, BusError> {
        self.housekeeper().list_skills()
    }

    /// Every topic of this namespace that exists now, with its skill and type.
    pub fn topics(&self) -> Result<Vec<LiveTopic>, BusError> {
        self.housekeeper().topics()
    }

    /// The topic of service `service` (`state`, `skills/reach/response`), if it exists now.
    pub fn topic(&self, service: &str) -> Result<Option<LiveTopic>, BusError> {
        Ok(self.topics()?.into_iter().find(|t| t.service == service))
    }

    /// Reads skill `skill`'s description, if it is running.
    pub fn skill_info(&self, skill: &str) -> Result<Option<SkillInfo>, BusError> {
        let name = topics::SKILL_INFO.service(Some(skill))?;
        if !self.exists(&name, MessagingPattern::PublishSubscribe)? {
            return Ok(None);
        }
        let inbox = self.subscriber_of::<SkillInfo>(skill)?;
        // The history arrives once the skill updates its connections (every tick).
        let deadline = std::time::Instant::now() + Duration::from_millis(500);
        loop {
            if let Some(i) = inbox.latest()? {
                return Ok(Some(i));
            }
            if std::time::Instant::now() > deadline {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Asks skill `skill` to stop.
    pub fn stop_skill(&self, skill: &str) -> Result<StopRequest, BusError> {
        let name = topics::CONTROL.service(Some(skill))?;
        if !self.exists(&name, MessagingPattern::Event)? {
            return Ok(StopRequest::NoSuchSkill);
        }
        let notifier = self
            .event_service(&topics::CONTROL, Some(skill))?
            .notifier_builder()
            .create()
            .map_err(ipc_at("notifying", &name))?;
        let reached = notifier
            .notify_with_custom_event_id(Notification::Stop.into())
            .map_err(ipc_at("notifying", &name))?;
        Ok(if reached > 0 {
            StopRequest::Delivered
        } else {
            StopRequest::NobodyListens
        })
    }

    /// A handle for discovery and dead-node sweeps that can run on another thread (both only
    /// read the namespace's directories, which can take milliseconds: off the control loop).
    pub fn housekeeper(&self) -> Housekeeper {
        Housekeeper {
            config: self.config.clone(),
        }
    }

    /// A wait set for this process's event loop.
    pub fn wait_set(&self) -> Result<WaitSet<Svc>, BusError> {
        WaitSetBuilder::new()
            .create::<Svc>()
            .map_err(ipc("creating a wait set"))
    }
}

/// Discovery and dead-node sweeps of one namespace, usable from any thread.
#[derive(Debug, Clone)]
pub struct Housekeeper {
    config: Config,
}

impl Housekeeper {
    /// Every topic of this namespace that exists now.
    pub fn topics(&self) -> Result<Vec<LiveTopic>, BusError> {
        let mut out: Vec<LiveTopic> = Vec::new();
        Svc::list(&self.config, |d| {
            let service = d.static_details.name().as_str();
            if let Pattern::PublishSubscribe(ps) = d.static_details.messaging_pattern()
                && let Some((topic, skill)) = topics::topic_of(service)
            {
                let types = ps.message_type_details();
                let type_name = match topic.shape {
                    Shape::Message => types.payload.type_name(),
                    Shape::Slice => types.user_header.type_name(),
                }
                .to_string();
                out.push(LiveTopic {
                    topic,
                    service: service.to_string(),
                    skill,
                    type_name,
                    nodes: d.dynamic_details.as_ref().map_or(0, |x| x.nodes.len()),
                });
            }
            CallbackProgression::Continue
        })
        .map_err(ipc("listing services"))?;
        out.sort_by(|a, b| a.service.cmp(&b.service));
        Ok(out)
    }

    /// Names of the skills whose response services exist now.
    pub fn list_skills(&self) -> Result<Vec<String>, BusError> {
        let mut out: Vec<String> = Vec::new();
        Svc::list(&self.config, |d| {
            let service = d.static_details.name().as_str();
            if matches!(
                d.static_details.messaging_pattern(),
                Pattern::PublishSubscribe(_)
            ) && let Some(Some(skill)) = topics::RESPONSE.instance_of(service)
                && !out.contains(&skill)
            {
                out.push(skill);
            }
            CallbackProgression::Continue
        })
        .map_err(ipc("listing services"))?;
        out.sort();
        Ok(out)
    }

    /// Removes what dead processes left in this namespace; returns how many nodes were
    /// cleaned up. Call it periodically (the arbiter does, every 100 ms).
    pub fn sweep_dead_nodes(&self) -> usize {
        let mut n = 0;
        let _ = Node::<Svc>::list(&self.config, |state| {
            if let NodeState::Dead(view) = state
                && view.try_remove_stale_resources().is_ok()
            {
                n += 1;
            }
            CallbackProgression::Continue
        });
        n
    }
}

/// Runs one round of a wait set: waits for any attachment (or `timeout`), calls `on_event` for
/// each, and reports whether to stop (SIGINT/SIGTERM).
pub fn wait_once(
    ws: &WaitSet<Svc>,
    timeout: Duration,
    mut on_event: impl FnMut(WaitSetAttachmentId<Svc>),
) -> Result<Wake, BusError> {
    let r = ws
        .wait_and_process_once_with_timeout(
            |id| {
                on_event(id);
                CallbackProgression::Continue
            },
            timeout,
        )
        .map_err(ipc("waiting"))?;
    // `Interrupt` only says that some signal interrupted the wait: iceoryx2 handles SIGCONT,
    // SIGTSTP, SIGURG, SIGUSR1 and others too, and a SIGCONT (or Ctrl-Z) must not end a
    // process. If the signal was SIGINT or SIGTERM, the next wait returns `TerminationRequest`
    // before it sleeps, so treating an interrupt as a wake-up delays the shutdown by one tick.
    Ok(match r {
        iceoryx2::waitset::WaitSetRunResult::TerminationRequest => Wake::Stop,
        _ => Wake::Continue,
    })
}

/// Consumes all pending notifications of a listener (so its descriptor is not ready again).
pub fn drain(listener: &EventListener) {
    let _ = listener.try_wait(|_| {});
}

/// Waits up to `timeout` for a notification of `listener` and consumes what came; true if
/// one came. Unlike a wait set, it installs no signal handlers (a thread of a process that
/// handles its own signals can use it).
pub fn wait_event(listener: &EventListener, timeout: Duration) -> bool {
    listener.timed_wait(|_| {}, timeout).is_ok_and(|n| n > 0)
}

/// Consumes the pending notifications of a listener and tells whether one of them is `n`.
/// On a skill's control listener the others are the notifier created, dropped and dead
/// events every event service of the bus sends, which ask for nothing.
pub fn drain_for(listener: &EventListener, n: Notification) -> bool {
    let mut seen = false;
    let _ = listener.try_wait(|e| {
        let got = Notification::from(e.id);
        tracing::debug!(?got, "event");
        seen |= got == n;
    });
    seen
}

/// Whether the pending notifications of a skill's control listener hold a stop request
/// ([`Bus::stop_skill`]); consumes them.
pub fn stop_requested(control: &EventListener) -> bool {
    drain_for(control, Notification::Stop)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Removes what a test namespace leaves in the file system.
    pub(crate) struct Cleanup(pub(crate) String);
    impl Drop for Cleanup {
        fn drop(&mut self) {
            let prefix = format!("sf_{}_", self.0);
            for dir in ["/dev/shm", "/tmp/iceoryx2"] {
                if let Ok(rd) = std::fs::read_dir(dir) {
                    for e in rd.flatten() {
                        if e.file_name().to_string_lossy().starts_with(&prefix) {
                            let _ = std::fs::remove_file(e.path());
                        }
                    }
                }
            }
        }
    }

    /// A notifier created on a skill's control service (as `stop_skill` creates one before
    /// it notifies) sends the created and dropped events; they are not a stop request. The
    /// skill process took them for one, exited before the stop itself arrived, and
    /// `skill stop` then found nobody listening (a CI failure).
    #[test]
    fn only_a_stop_request_stops_a_skill() {
        let ns = format!("busunit{}", std::process::id());
        let _cleanup = Cleanup(ns.clone());
        let skill_side = Bus::open(&ns, "skill-probe").unwrap();
        let control = skill_side.listener_of(&topics::CONTROL, "probe").unwrap();
        assert!(!stop_requested(&control), "nothing sent yet");

        let cli_side = Bus::open(&ns, "cli").unwrap();
        let notifier = cli_side
            .event_service(&topics::CONTROL, Some("probe"))
            .unwrap()
            .notifier_builder()
            .create()
            .unwrap();
        drop(notifier);
        assert!(
            !stop_requested(&control),
            "a notifier created and dropped asks for nothing"
        );

        assert_eq!(
            cli_side.stop_skill("probe").unwrap(),
            StopRequest::Delivered
        );
        assert!(stop_requested(&control), "the stop request arrives");
        assert!(!stop_requested(&control), "and is consumed");

        assert_eq!(
            cli_side.stop_skill("nobody").unwrap(),
            StopRequest::NoSuchSkill
        );
    }

    /// The namespace's node counter is the owner's only, and a namespace nobody uses any more
    /// leaves nothing behind.
    #[test]
    fn the_node_counter_is_private_and_removed_when_unused() {
        use std::os::unix::fs::PermissionsExt;
        let ns = format!("busmgmt{}", std::process::id());
        let _cleanup = Cleanup(ns.clone());
        let bus = Bus::open(&ns, "probe").unwrap();
        let files = global_mgmt_files(&ns);
        assert_eq!(files.len(), 1, "{files:?}");
        let mode = std::fs::metadata(&files[0]).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        assert!(!remove_if_unused(&ns).unwrap(), "in use");
        assert!(files[0].exists());
        drop(bus);
        assert!(remove_if_unused(&ns).unwrap());
        assert!(global_mgmt_files(&ns).is_empty());
    }

    /// Every declared topic can be created, is listed by `topics()` with the declared type
    /// name and skill, and carries its messages; a reader of a skill's slice topic that does
    /// not exist gets an error that says so (typed, not a string).
    #[test]
    fn every_topic_is_listed_with_its_declared_type_and_carries_messages() {
        let ns = format!("bustopics{}", std::process::id());
        let _cleanup = Cleanup(ns.clone());
        let bus = Bus::open(&ns, "probe").unwrap();
        let missing = bus.slice_subscriber_of::<ResponseHeader>("probe").err();
        assert!(
            missing.as_ref().is_some_and(BusError::is_missing),
            "{missing:?}"
        );

        let state_out = bus.publisher::<State>().unwrap();
        let state_in = bus.subscriber::<State>().unwrap();
        let woken = bus.waker::<State>().unwrap();
        let _command = bus.publisher::<Command>().unwrap();
        let _request = bus.publisher::<Task>().unwrap();
        let _table = bus.publisher::<TaskTable>().unwrap();
        let _status = bus.publisher::<Status>().unwrap();
        let _info = bus.publisher_of::<SkillInfo>("probe").unwrap();
        let _system = bus.publisher::<SystemInfo>().unwrap();
        let _launch_request = bus.publisher::<LaunchRequest>().unwrap();
        let _launch_reply = bus.publisher::<LaunchReply>().unwrap();
        let _selection = bus.slice_publisher::<SelectionHeader>(3).unwrap();
        let _input = bus.slice_publisher::<DnfInputHeader>(3).unwrap();
        let mut response = bus
            .slice_publisher_of::<ResponseHeader>("probe", 3)
            .unwrap();
        let responses = bus.slice_subscriber_of::<ResponseHeader>("probe").unwrap();
        assert!(
            bus.slice_publisher_of::<ResponseHeader>("probe", 3)
                .is_err(),
            "a second publisher of one skill's response"
        );

        let live = bus.topics().unwrap();
        for t in topics::TOPICS {
            let l = live
                .iter()
                .find(|l| l.topic == *t)
                .unwrap_or_else(|| panic!("{} not listed", t.pattern));
            assert_eq!(l.type_name, t.type_name, "{}", t.pattern);
            assert_eq!(l.skill.as_deref(), t.per_skill().then_some("probe"));
            assert!(l.nodes >= 1);
        }
        assert_eq!(live.len(), topics::TOPICS.len());
        assert_eq!(bus.list_skills().unwrap(), ["probe"]);

        let s = State {
            seq: 7,
            moving: true.into(),
            ..State::default()
        };
        state_out.send(s).unwrap();
        assert_eq!(state_in.latest().unwrap(), Some(s));
        assert!(drain_for(&woken, Notification::Wake), "the state woke");

        let mut h = ResponseHeader {
            seq: 3,
            flags: ResponseFlags::new(true, false),
            ..ResponseHeader::default()
        };
        let e = response.publish(&mut h, &[1.0, 2.0]).unwrap_err();
        assert!(
            matches!(
                e,
                BusError::Length {
                    got: 2,
                    units: 3,
                    ..
                }
            ),
            "{e}"
        );
        let mut copy = field::FieldCopy::new();
        assert!(response.publish(&mut h, &[1.0, 0.0, 3.0]).unwrap());
        let (got, update) = responses.latest_into(&mut copy).unwrap().unwrap();
        assert_eq!(update, Ok(field::Update::Changed));
        assert_eq!((got.seq, got.content.units), (3, 3));
        let mut dense = [0.0; 3];
        field::dense_into(copy.units().unwrap(), &mut dense);
        assert_eq!(dense, [1.0, 0.0, 3.0]);
        // The same field again travels as the header alone.
        h.seq = 4;
        assert!(!response.publish(&mut h, &[1.0, 0.0, 3.0]).unwrap());
        let carried = responses
            .each_with(|h, v| (h.seq, h.content.carried.get(), v.len()))
            .unwrap();
        assert_eq!(carried, Some((4, false, 0)));
        // A reader that replaces another (the count unchanged: an arbiter restarted between
        // two sends) gets the content with the next send.
        drop(responses);
        let responses = bus.slice_subscriber_of::<ResponseHeader>("probe").unwrap();
        h.seq = 5;
        assert!(!response.publish(&mut h, &[1.0, 0.0, 3.0]).unwrap());
        let mut late = field::FieldCopy::new();
        let (got, update) = responses.latest_into(&mut late).unwrap().unwrap();
        assert_eq!((got.seq, update), (5, Ok(field::Update::Changed)));
        assert!(got.flags.has_task() && !got.flags.has_model());
    }

    /// A field larger than a publisher's first segment: a content of more units than it
    /// has room for (here 3 x 10^5 of a 10^6-unit field) grows the segment and arrives whole.
    #[test]
    fn a_content_larger_than_the_first_segment_arrives_whole() {
        let ns = format!("busgrow{}", std::process::id());
        let _cleanup = Cleanup(ns.clone());
        let bus = Bus::open(&ns, "probe").unwrap();
        let units = 1_000_000;
        let mut out = bus
            .slice_publisher_of::<ResponseHeader>("big", units)
            .unwrap();
        let inbox = bus.slice_subscriber_of::<ResponseHeader>("big").unwrap();
        let mut copy = field::FieldCopy::new();
        for (seq, n) in [(1u64, 1000usize), (2, 300_000), (3, 600_000)] {
            let mut h = ResponseHeader {
                seq,
                ..ResponseHeader::default()
            };
            #[allow(clippy::cast_possible_truncation, clippy::cast_precision_loss)]
            let content = (0..n).map(|i| Unit {
                index: i as u32,
                value: 0.5 + (i % 7) as f32 * 0.01,
            });
            assert!(out.publish_units(&mut h, content).unwrap());
            let (got, update) = inbox.latest_into(&mut copy).unwrap().unwrap();
            assert_eq!((got.seq, update), (seq, Ok(field::Update::Changed)));
            assert_eq!(copy.units().unwrap().len(), n, "content {seq}");
        }
    }

    #[test]
    fn typed_codes_round_trip_and_unknown_codes_are_none() {
        for s in [
            SkillState::Active,
            SkillState::Idle,
            SkillState::Stale,
            SkillState::Refused,
        ] {
            assert_eq!(SkillStateCode::from(s).get(), Some(s));
        }
        for r in [Relation::Equal, Relation::AtLeast] {
            assert_eq!(RelationCode::from(r).get(), Some(r));
        }
        let t = Task::default();
        assert_eq!(t.relation.get(), Some(Relation::Equal));
        assert!(!t.clear.get());
        let f = ResponseFlags::new(false, true);
        assert!(!f.has_task() && f.has_model());
        assert_eq!(SkillStateCode(9).get(), None);
        assert_eq!(RelationCode(2).get(), None);
        for k in [
            ProcessKind::Simulator,
            ProcessKind::Arbiter,
            ProcessKind::Skill,
        ] {
            assert_eq!(ProcessKindCode::from(k).get(), Some(k));
        }
        for p in [
            ProcessState::Running,
            ProcessState::Restarting,
            ProcessState::Ended,
        ] {
            assert_eq!(ProcessStateCode::from(p).get(), Some(p));
        }
        assert_eq!(ProcessStateCode(7).get(), None);
    }
}
