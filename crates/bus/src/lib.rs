//! The processes' bus: service names, messages, and iceoryx2 ports. This is the only crate
//! that uses iceoryx2.
//!
//! Every process opens a [`Bus`] for a *namespace*. The namespace becomes the iceoryx2 file
//! prefix (`sf_<namespace>_`), so two runs on one machine never see each other's services,
//! shared memory or nodes. Services inside a namespace:
//!
//! | service | pattern | from -> to |
//! |---|---|---|
//! | `state` | pub/sub [`State`] + event | simulator -> skills, arbiter |
//! | `command` | pub/sub [`Command`] + event | arbiter -> simulator |
//! | `skills/<name>/response` | pub/sub `[f32]` + [`ResponseHeader`] | skill -> arbiter |
//! | `skills/<name>/control` | event (stop) | CLI -> skill |
//! | `skills/announce` | event (notifier created/dropped/dead) | skills -> arbiter |
//! | `arbiter/wake` | event | skills -> arbiter |
//! | `selection` | pub/sub `[f32]` + [`SelectionHeader`] | arbiter -> skills |
//! | `tasks/request` | pub/sub [`Task`] | CLI -> arbiter |
//! | `tasks` | pub/sub [`TaskTable`] (history 1) + event | arbiter -> skills, CLI |
//! | `status` | pub/sub [`Status`] (history 1) | arbiter -> CLI |
//!
//! Pub/sub wakes nobody: the publishers that others wait on also notify an event service of
//! the same name. Skills are discovered at run time: each creates a notifier on
//! `skills/announce`, which wakes the arbiter's listener, which then lists the response
//! services. Dead processes are noticed only when someone looks: [`Housekeeper::sweep_dead_nodes`]
//! (the arbiter calls it periodically, off its control loop) removes their resources.
//!
//! Signals: the bus's nodes and wait sets leave SIGINT/SIGTERM to iceoryx2's handler, which
//! only records them; event loops return [`Wake::Stop`] and the process exits cleanly. Other
//! signals that handler records (SIGCONT, SIGTSTP, SIGURG, ...) only wake the loop.

mod messages;

pub use messages::*;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The iceoryx2 service flavour: inter-process, single-threaded ports.
pub type Svc = ipc::Service;

/// The default namespace, so that a user's commands meet without the flag.
pub const DEFAULT_NAMESPACE: &str = "skillfield";

/// Event ids on `skills/<name>/control`.
const CONTROL_STOP: usize = 1;
const ANNOUNCE_CREATED: usize = 252;
const ANNOUNCE_DROPPED: usize = 253;
const ANNOUNCE_DEAD: usize = 254;

/// Errors of the bus, each saying what it was doing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BusError {
    /// A namespace with characters that cannot be a file prefix.
    #[error("namespace `{0}`: use 1 to 40 letters, digits, `-` or `_` (it becomes a file prefix)")]
    BadNamespace(String),
    /// A skill name that cannot be a service name.
    #[error("skill name `{0}`: use 1 to 32 letters, digits, `-` or `_`")]
    BadName(String),
    /// iceoryx2 refused.
    #[error("{what}: {message}")]
    Ipc {
        /// What the bus was doing.
        what: String,
        /// iceoryx2's error.
        message: String,
    },
}

/// [`ipc`] for "`doing` `what`" (e.g. "sending" "a response"), both static: the message is
/// put together only on error.
fn ipc_doing<E: std::fmt::Debug>(
    doing: &'static str,
    what: &'static str,
) -> impl FnOnce(E) -> BusError {
    move |e| BusError::Ipc {
        what: format!("{doing} {what}"),
        message: format!("{e:?}"),
    }
}

fn ipc<E: std::fmt::Debug, W: Into<String>>(what: W) -> impl FnOnce(E) -> BusError {
    // `what` becomes a String only on error: the success path (every send and receive) must
    // not allocate.
    move |e| BusError::Ipc {
        what: what.into(),
        message: format!("{e:?}"),
    }
}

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

/// A process's connection to one namespace.
pub struct Bus {
    node: Node<Svc>,
    config: Config,
}

/// Why an event loop woke.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// A tick or an event: keep going.
    Continue,
    /// SIGINT or SIGTERM: shut down.
    Stop,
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

fn service_name(s: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(s).map_err(ipc(format!("service name `{s}`")))
}

impl Bus {
    /// Opens namespace `namespace` as node `node_name`.
    pub fn open(namespace: &str, node_name: &str) -> Result<Self, BusError> {
        set_log_level_from_env_or(LogLevel::Error);
        let config = namespace_config(namespace)?;
        let node = NodeBuilder::new()
            .name(&NodeName::new(node_name).map_err(ipc(format!("node name `{node_name}`")))?)
            .config(&config)
            .create::<Svc>()
            .map_err(ipc(format!("opening namespace `{namespace}`")))?;
        Ok(Self { node, config })
    }

    fn sized<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        name: &str,
        history: usize,
    ) -> Result<publish_subscribe::PortFactory<Svc, T, ()>, BusError> {
        self.node
            .service_builder(&service_name(name)?)
            .publish_subscribe::<T>()
            .max_publishers(4)
            .max_subscribers(16)
            .max_nodes(40)
            .history_size(history)
            .subscriber_max_buffer_size(history.max(4))
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(ipc(format!("service `{name}`")))
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, BusError> {
        self.node
            .service_builder(&service_name(name)?)
            .event()
            .max_notifiers(64)
            .max_listeners(16)
            .max_nodes(80)
            .event_id_max_value(255)
            .notifier_created_event(EventId::new(ANNOUNCE_CREATED))
            .notifier_dropped_event(EventId::new(ANNOUNCE_DROPPED))
            .notifier_dead_event(EventId::new(ANNOUNCE_DEAD))
            .open_or_create()
            .map_err(ipc(format!("event `{name}`")))
    }

    fn slice(
        &self,
        name: &str,
    ) -> Result<publish_subscribe::PortFactory<Svc, [f32], ResponseHeader>, BusError> {
        self.node
            .service_builder(&service_name(name)?)
            .publish_subscribe::<[f32]>()
            .user_header::<ResponseHeader>()
            .max_publishers(1)
            .max_subscribers(8)
            .max_nodes(16)
            .history_size(0)
            .subscriber_max_buffer_size(4)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(ipc(format!("service `{name}`")))
    }

    fn selection_service(
        &self,
    ) -> Result<publish_subscribe::PortFactory<Svc, [f32], SelectionHeader>, BusError> {
        self.node
            .service_builder(&service_name("selection")?)
            .publish_subscribe::<[f32]>()
            .user_header::<SelectionHeader>()
            .max_publishers(2)
            .max_subscribers(32)
            .max_nodes(40)
            .history_size(1)
            .subscriber_max_buffer_size(2)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(ipc("service `selection`"))
    }

    /// Simulator side of `state`.
    pub fn state_publisher(&self) -> Result<Outbox<State>, BusError> {
        Outbox::new(self.sized::<State>("state", 1)?, Some(self.event("state")?))
    }
    /// Reader of `state`.
    pub fn state_subscriber(&self) -> Result<Inbox<State>, BusError> {
        Inbox::new(self.sized::<State>("state", 1)?, 1)
    }
    /// A listener woken by every state (attach it to a wait set).
    pub fn state_listener(&self) -> Result<Listener<Svc>, BusError> {
        self.event("state")?
            .listener_builder()
            .create()
            .map_err(ipc("listener on `state`"))
    }

    /// Arbiter side of `command` (notifies the `command` event after each).
    pub fn command_publisher(&self) -> Result<Outbox<Command>, BusError> {
        Outbox::new(
            self.sized::<Command>("command", 0)?,
            Some(self.event("command")?),
        )
    }
    /// A listener woken by every command (the simulator takes commands as they arrive).
    pub fn command_listener(&self) -> Result<Listener<Svc>, BusError> {
        self.event("command")?
            .listener_builder()
            .create()
            .map_err(ipc("listener on `command`"))
    }
    /// Simulator side of `command`.
    pub fn command_subscriber(&self) -> Result<Inbox<Command>, BusError> {
        Inbox::new(self.sized::<Command>("command", 0)?, 0)
    }

    /// CLI side of `tasks/request`.
    pub fn task_request_publisher(&self) -> Result<Outbox<Task>, BusError> {
        Outbox::new(self.sized::<Task>("tasks/request", 0)?, None)
    }
    /// Arbiter side of `tasks/request`.
    pub fn task_request_subscriber(&self) -> Result<Inbox<Task>, BusError> {
        Inbox::new(self.sized::<Task>("tasks/request", 0)?, 0)
    }
    /// Arbiter side of `tasks` (notifies the `tasks` event on every change).
    pub fn task_table_publisher(&self) -> Result<Outbox<TaskTable>, BusError> {
        Outbox::new(
            self.sized::<TaskTable>("tasks", 1)?,
            Some(self.event("tasks")?),
        )
    }
    /// Reader of `tasks` (gets the current table on connect).
    pub fn task_table_subscriber(&self) -> Result<Inbox<TaskTable>, BusError> {
        Inbox::new(self.sized::<TaskTable>("tasks", 1)?, 1)
    }
    /// A listener woken when the task table changes.
    pub fn task_listener(&self) -> Result<Listener<Svc>, BusError> {
        self.event("tasks")?
            .listener_builder()
            .create()
            .map_err(ipc("listener on `tasks`"))
    }

    /// Arbiter side of `status`.
    pub fn status_publisher(&self) -> Result<Outbox<Status>, BusError> {
        Outbox::new(self.sized::<Status>("status", 1)?, None)
    }
    /// Reader of `status` (gets the newest on connect).
    pub fn status_subscriber(&self) -> Result<Inbox<Status>, BusError> {
        Inbox::new(self.sized::<Status>("status", 1)?, 1)
    }

    /// Arbiter side of `selection`, for a motor field of `units` units.
    pub fn selection_publisher(&self, units: usize) -> Result<SelectionOutbox, BusError> {
        let svc = self.selection_service()?;
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(units)
            .create()
            .map_err(ipc("publisher on `selection`"))?;
        Ok(SliceOutbox {
            _svc: svc,
            publisher,
            wake: None,
            _announce: None,
            units,
            what: "the selection",
        })
    }
    /// Reader of `selection`.
    pub fn selection_subscriber(&self) -> Result<SelectionInbox, BusError> {
        let svc = self.selection_service()?;
        let subscriber = svc
            .subscriber_builder()
            .buffer_size(2)
            .history_request(1)
            .create()
            .map_err(ipc("subscriber on `selection`"))?;
        Ok(SliceInbox {
            svc,
            subscriber,
            what: "the selection",
        })
    }

    /// A skill's side: its response publisher (`units` motor units), its announce notifier
    /// (which wakes the arbiter's discovery) and its wake notifier.
    pub fn response_publisher(
        &self,
        skill: &str,
        units: usize,
    ) -> Result<ResponseOutbox, BusError> {
        check_skill_name(skill)?;
        let name = format!("skills/{skill}/response");
        let svc = self.slice(&name)?;
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(units)
            .create()
            .map_err(ipc(format!(
                "publisher on `{name}` (is a skill named `{skill}` already running?)"
            )))?;
        let wake = self
            .event("arbiter/wake")?
            .notifier_builder()
            .create()
            .map_err(ipc("notifier on `arbiter/wake`"))?;
        let announce = self
            .event("skills/announce")?
            .notifier_builder()
            .create()
            .map_err(ipc("notifier on `skills/announce`"))?;
        Ok(SliceOutbox {
            _svc: svc,
            publisher,
            wake: Some(wake),
            _announce: Some(announce),
            units,
            what: "a response",
        })
    }

    /// The arbiter's side of one skill's responses.
    pub fn response_subscriber(&self, skill: &str) -> Result<ResponseInbox, BusError> {
        let name = format!("skills/{skill}/response");
        let svc = self
            .node
            .service_builder(&service_name(&name)?)
            .publish_subscribe::<[f32]>()
            .user_header::<ResponseHeader>()
            .open()
            .map_err(ipc(format!("opening `{name}`")))?;
        let subscriber = svc
            .subscriber_builder()
            .buffer_size(4)
            .create()
            .map_err(ipc(format!("subscriber on `{name}`")))?;
        Ok(SliceInbox {
            svc,
            subscriber,
            what: "a response",
        })
    }

    /// Names of the skills whose response services exist now.
    pub fn list_skills(&self) -> Result<Vec<String>, BusError> {
        self.housekeeper().list_skills()
    }

    /// A skill's description publisher (`skills/<name>/info`, history 1).
    pub fn info_publisher(&self, skill: &str) -> Result<Outbox<SkillInfo>, BusError> {
        check_skill_name(skill)?;
        Outbox::new(
            self.sized::<SkillInfo>(&format!("skills/{skill}/info"), 1)?,
            None,
        )
    }
    /// Reads skill `skill`'s description, if it is running.
    pub fn skill_info(&self, skill: &str) -> Result<Option<SkillInfo>, BusError> {
        check_skill_name(skill)?;
        let name = format!("skills/{skill}/info");
        let exists = Svc::does_exist(
            &service_name(&name)?,
            &self.config,
            MessagingPattern::PublishSubscribe,
        )
        .map_err(ipc(format!("looking up `{name}`")))?;
        if !exists {
            return Ok(None);
        }
        let inbox = Inbox::new(self.sized::<SkillInfo>(&name, 1)?, 1)?;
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

    /// The arbiter's listener on `skills/announce` (wakes when skills start, stop or die).
    pub fn announce_listener(&self) -> Result<Listener<Svc>, BusError> {
        self.event("skills/announce")?
            .listener_builder()
            .create()
            .map_err(ipc("listener on `skills/announce`"))
    }
    /// The arbiter's listener on `arbiter/wake` (skills notify it after each response).
    pub fn wake_listener(&self) -> Result<Listener<Svc>, BusError> {
        self.event("arbiter/wake")?
            .listener_builder()
            .create()
            .map_err(ipc("listener on `arbiter/wake`"))
    }

    /// A skill's listener on its control service.
    pub fn control_listener(&self, skill: &str) -> Result<Listener<Svc>, BusError> {
        check_skill_name(skill)?;
        let name = format!("skills/{skill}/control");
        self.event(&name)?
            .listener_builder()
            .create()
            .map_err(ipc(format!("listener on `{name}`")))
    }
    /// Asks skill `skill` to stop.
    pub fn stop_skill(&self, skill: &str) -> Result<StopRequest, BusError> {
        check_skill_name(skill)?;
        let name = format!("skills/{skill}/control");
        let exists = Svc::does_exist(&service_name(&name)?, &self.config, MessagingPattern::Event)
            .map_err(ipc(format!("looking up `{name}`")))?;
        if !exists {
            return Ok(StopRequest::NoSuchSkill);
        }
        let notifier = self
            .event(&name)?
            .notifier_builder()
            .create()
            .map_err(ipc(format!("notifier on `{name}`")))?;
        let reached = notifier
            .notify_with_custom_event_id(EventId::new(CONTROL_STOP))
            .map_err(ipc(format!("notifying `{name}`")))?;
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
    /// Names of the skills whose response services exist now.
    pub fn list_skills(&self) -> Result<Vec<String>, BusError> {
        let mut out = Vec::new();
        Svc::list(&self.config, |d| {
            let n = d.static_details.name().as_str();
            let is_pubsub = matches!(
                d.static_details.messaging_pattern(),
                iceoryx2::service::static_config::messaging_pattern::MessagingPattern::PublishSubscribe(_)
            );
            if let Some(rest) = n.strip_prefix("skills/")
                && let Some(skill) = rest.strip_suffix("/response")
                && is_pubsub
                && !out.iter().any(|s: &String| s == skill)
            {
                out.push(skill.to_string());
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
pub fn drain(listener: &Listener<Svc>) {
    let _ = listener.try_wait(|_| {});
}

/// Consumes the pending notifications of a skill's control listener
/// ([`Bus::control_listener`]) and tells whether one of them is a stop request
/// ([`Bus::stop_skill`]). The others are the notifier created, dropped and dead events
/// every event service of the bus sends, which ask for nothing.
pub fn stop_requested(control: &Listener<Svc>) -> bool {
    let mut stop = false;
    let _ = control.try_wait(|e| {
        tracing::debug!(event = e.id.as_value(), "control event");
        stop |= e.id.as_value() == CONTROL_STOP;
    });
    stop
}

/// A publisher of sized messages, with an optional event to notify after each send.
pub struct Outbox<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    _svc: publish_subscribe::PortFactory<Svc, T, ()>,
    publisher: Publisher<Svc, T, ()>,
    notifier: Option<Notifier<Svc>>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Outbox<T> {
    fn new(
        svc: publish_subscribe::PortFactory<Svc, T, ()>,
        event: Option<iceoryx2::service::port_factory::event::PortFactory<Svc>>,
    ) -> Result<Self, BusError> {
        let publisher = svc
            .publisher_builder()
            .create()
            .map_err(ipc(format!("publisher on `{}`", svc.name())))?;
        let notifier = match event {
            Some(e) => Some(
                e.notifier_builder()
                    .create()
                    .map_err(ipc(format!("notifier on `{}`", e.name())))?,
            ),
            None => None,
        };
        Ok(Self {
            _svc: svc,
            publisher,
            notifier,
        })
    }

    /// Sends a copy of `msg` (and notifies the event); returns the subscribers reached.
    pub fn send(&self, msg: T) -> Result<usize, BusError> {
        let n = self.publisher.send_copy(msg).map_err(ipc("sending"))?;
        if let Some(nt) = &self.notifier {
            nt.notify().map_err(ipc("notifying"))?;
        }
        Ok(n)
    }

    /// Connects subscribers that appeared since the last send and delivers the history to
    /// them. Publishers that send rarely (the task table, skill descriptions) call this
    /// periodically, since connections are otherwise only made when sending.
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.publisher
            .update_connections()
            .map_err(ipc("updating connections"))
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self._svc.dynamic_config().number_of_subscribers()
    }
}

/// A subscriber of sized messages.
pub struct Inbox<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    _svc: publish_subscribe::PortFactory<Svc, T, ()>,
    subscriber: Subscriber<Svc, T, ()>,
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Inbox<T> {
    fn new(
        svc: publish_subscribe::PortFactory<Svc, T, ()>,
        history: usize,
    ) -> Result<Self, BusError> {
        let mut b = svc.subscriber_builder().buffer_size(history.max(4));
        if history > 0 {
            b = b.history_request(history);
        }
        let subscriber = b
            .create()
            .map_err(ipc(format!("subscriber on `{}`", svc.name())))?;
        Ok(Self {
            _svc: svc,
            subscriber,
        })
    }

    /// The next pending message, if any.
    pub fn next(&self) -> Result<Option<T>, BusError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(ipc("receiving"))?
            .map(|s| *s.payload()))
    }

    /// The newest pending message (older ones are consumed), if any.
    pub fn latest(&self) -> Result<Option<T>, BusError> {
        let mut last = None;
        while let Some(m) = self.next()? {
            last = Some(m);
        }
        Ok(last)
    }
}

/// A publisher of field-sized `[f32]` samples with a header `H` (responses, the selection),
/// with optional notifiers: one to wake a reader after each send, one held for discovery.
pub struct SliceOutbox<H: std::fmt::Debug + Default + ZeroCopySend + Copy + 'static> {
    _svc: publish_subscribe::PortFactory<Svc, [f32], H>,
    publisher: Publisher<Svc, [f32], H>,
    wake: Option<Notifier<Svc>>,
    _announce: Option<Notifier<Svc>>,
    units: usize,
    /// What is sent, for error messages ("a response").
    what: &'static str,
}

/// A skill's response publisher: wakes the arbiter after each send, and its announce
/// notifier tells the arbiter's discovery that the skill exists.
pub type ResponseOutbox = SliceOutbox<ResponseHeader>;
/// The arbiter's selection publisher.
pub type SelectionOutbox = SliceOutbox<SelectionHeader>;

impl<H: std::fmt::Debug + Default + ZeroCopySend + Copy + 'static> SliceOutbox<H> {
    /// Publishes one sample (`values.len()` must be the field's units) and notifies the
    /// wake-up event, if any.
    pub fn send(&self, header: &H, values: &[f32]) -> Result<(), BusError> {
        if values.len() != self.units {
            return Err(BusError::Ipc {
                what: format!("sending {}", self.what),
                message: format!(
                    "{} values for a field of {} units",
                    values.len(),
                    self.units
                ),
            });
        }
        let mut s = self
            .publisher
            .loan_slice_uninit(self.units)
            .map_err(ipc_doing("loaning a sample for", self.what))?;
        *s.user_header_mut() = *header;
        s.write_from_slice(values)
            .send()
            .map_err(ipc_doing("sending", self.what))?;
        if let Some(w) = &self.wake {
            w.notify()
                .map_err(ipc_doing("waking the reader of", self.what))?;
        }
        Ok(())
    }
}

/// A reader of field-sized `[f32]` samples with a header `H`.
pub struct SliceInbox<H: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    svc: publish_subscribe::PortFactory<Svc, [f32], H>,
    subscriber: Subscriber<Svc, [f32], H>,
    what: &'static str,
}

/// The arbiter's view of one skill's responses.
pub type ResponseInbox = SliceInbox<ResponseHeader>;
/// A reader of the arbiter's selection.
pub type SelectionInbox = SliceInbox<SelectionHeader>;

impl<H: std::fmt::Debug + ZeroCopySend + Copy + 'static> SliceInbox<H> {
    /// Copies the newest pending sample into `out` (resized) and returns its header; `None`
    /// if nothing new arrived.
    pub fn latest(&self, out: &mut Vec<f32>) -> Result<Option<H>, BusError> {
        let mut header = None;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(ipc_doing("receiving", self.what))?
        {
            out.clear();
            out.extend_from_slice(s.payload());
            header = Some(*s.user_header());
        }
        Ok(header)
    }

    /// True while the service has a publisher (for a skill's responses: false once the skill
    /// stopped or was cleaned up).
    pub fn has_publisher(&self) -> bool {
        self.svc.dynamic_config().number_of_publishers() > 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Removes what a test namespace leaves in the file system.
    struct Cleanup(String);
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
        let control = skill_side.control_listener("probe").unwrap();
        assert!(!stop_requested(&control), "nothing sent yet");

        let cli_side = Bus::open(&ns, "cli").unwrap();
        let notifier = cli_side
            .event("skills/probe/control")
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
}
