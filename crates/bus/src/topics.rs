//! Every topic and event service of a namespace, each declared once: its message type, its
//! service-name pattern, its QoS, the event it wakes after each message, and who publishes and
//! who listens. The ports ([`crate::Bus::publisher`], [`crate::Bus::subscriber`], ...) are
//! generic over the message type and take all of that from here; [`crate::Bus::topics`] lists
//! the live ones for a recorder or a bridge to iterate.
//!
//! | topic | message | from -> to | wakes |
//! |---|---|---|---|
//! | `state` | [`State`] | simulator -> arbiter, skills | `state` |
//! | `command` | [`Command`] | arbiter -> simulator | `command` |
//! | `selection` | `[Unit]` + [`SelectionHeader`] (history 1) | arbiter -> skills, CLI | |
//! | `dnf/input` | `[Unit]` + [`DnfInputHeader`] (history 1, about 20 Hz) | arbiter -> recorder, viewer | |
//! | `tasks/request` | [`Task`] | CLI -> arbiter | |
//! | `tasks` | [`TaskTable`] (history 1) | arbiter -> skills, CLI | `tasks` |
//! | `status` | [`Status`] (history 1) | arbiter -> CLI | |
//! | `skills/<name>/response` | `[Unit]` + [`ResponseHeader`] (history 1) | skill -> arbiter | `arbiter/wake` |
//! | `skills/<name>/info` | [`SkillInfo`] (history 1) | skill -> CLI | |
//! | `system` | [`SystemInfo`] (history 1) | launcher -> CLI, skills started by `skill start` | |
//! | `launcher/request` | [`LaunchRequest`] | CLI (`skill start|stop`), client library -> launcher | |
//! | `launcher/reply` | [`LaunchReply`] | launcher -> CLI, client library | |
//!
//! | event service | ids | from -> to |
//! |---|---|---|
//! | `state`, `command`, `tasks`, `arbiter/wake` | [`Notification::Wake`] | the topic's publisher -> its readers |
//! | `skills/announce` | [`Notification::NotifierCreated`], `NotifierDropped`, `NotifierDead` (sent by iceoryx2) | skills -> arbiter (discovery) |
//! | `skills/<name>/control` | [`Notification::Stop`] | CLI -> skill |
//!
//! Every event service also carries iceoryx2's notifier created / dropped / dead ids; they ask
//! for nothing except on `skills/announce`.
//!
//! Adding a message type: define it in `messages.rs` (`#[repr(C)]`, `ZeroCopySend`, a pinned
//! `#[type_name("skillfield::Name/1")]`), declare its topic here with `message_topic!` or
//! `slice_topic!` (pattern, QoS, wake-up, who sends it), and add the declaration to
//! [`TOPICS`]. Publishers and subscribers then come from the generic ports; nothing else in
//! the bus changes.

use crate::error::BusError;
use crate::messages::*;
use iceoryx2::prelude::{EventId, ZeroCopySend};

/// Readers of a topic besides the skills and the arbiter that the services are sized for:
/// CLI commands (`status`, `reach`, `skill start`), a recorder, a viewer, a bridge.
pub const OBSERVERS: usize = 8;

/// Quality of service of a topic, as its creator sets it (openers ask for the same).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Publishers at once.
    pub max_publishers: usize,
    /// Subscribers at once.
    pub max_subscribers: usize,
    /// Messages a subscriber that connects late gets (0: none).
    pub history: usize,
    /// Messages a subscriber buffers (the oldest is overwritten when full).
    pub buffer: usize,
    /// Messages an observer's subscriber buffers (a recorder, a viewer, a bridge: they read
    /// every message and poll): half a second of the 1 kHz topics, 80 ms of the 100 Hz
    /// field-sized ones (the publisher keeps that many samples for each possible reader, so
    /// field-sized topics get few).
    pub observer_buffer: usize,
}

/// What a topic's samples carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// The message type itself.
    Message,
    /// A slice of `f32` (one value per unit of the motor field) with the message type as its
    /// header.
    Slice,
}

/// One publish-subscribe topic.
#[derive(Debug, PartialEq, Eq)]
pub struct TopicDecl {
    /// The service name; `{skill}` stands for a skill's name in per-skill topics.
    pub pattern: &'static str,
    /// The message type's pinned iceoryx2 type name, with its version (`skillfield::State/2`).
    pub type_name: &'static str,
    /// What a sample carries.
    pub shape: Shape,
    /// Its QoS.
    pub qos: Qos,
    /// The event service notified after every message (pub/sub wakes nobody).
    pub wakes: Option<&'static EventDecl>,
    /// An event service on which each publisher holds a notifier for its lifetime, so that
    /// listeners learn when one appears or goes (discovery).
    pub announces: Option<&'static EventDecl>,
    /// Who publishes.
    pub publishers: &'static str,
    /// Who reads.
    pub readers: &'static str,
}

/// One event service.
#[derive(Debug, PartialEq, Eq)]
pub struct EventDecl {
    /// The service name; `{skill}` stands for a skill's name.
    pub pattern: &'static str,
    /// Notifiers at once.
    pub max_notifiers: usize,
    /// Listeners at once.
    pub max_listeners: usize,
    /// Who notifies.
    pub notifiers: &'static str,
    /// Who listens.
    pub listeners: &'static str,
}

const SKILL: &str = "{skill}";

/// `pattern` with `{skill}` replaced, checked against the pattern's scope.
fn instance(pattern: &'static str, skill: Option<&str>) -> Result<String, BusError> {
    let per_skill = pattern.contains(SKILL);
    match (per_skill, skill) {
        (true, Some(s)) => {
            crate::check_skill_name(s)?;
            Ok(pattern.replace(SKILL, s))
        }
        (false, None) => Ok(pattern.to_string()),
        _ => Err(BusError::Scope {
            topic: pattern,
            per_skill,
        }),
    }
}

/// Whether `service` is an instance of `pattern`: `Some(None)` for the namespace-wide one,
/// `Some(Some(skill))` for a skill's.
fn matches(pattern: &str, service: &str) -> Option<Option<String>> {
    match pattern.split_once(SKILL) {
        None => (pattern == service).then_some(None),
        Some((head, tail)) => {
            let skill = service.strip_prefix(head)?.strip_suffix(tail)?;
            crate::check_skill_name(skill).ok()?;
            Some(Some(skill.to_string()))
        }
    }
}

impl TopicDecl {
    /// True for a topic each skill has its own of (`skills/{skill}/...`).
    pub fn per_skill(&self) -> bool {
        self.pattern.contains(SKILL)
    }

    /// The service name of this topic (for `skill`, if it is per skill).
    pub fn service(&self, skill: Option<&str>) -> Result<String, BusError> {
        instance(self.pattern, skill)
    }

    /// Whether `service` is an instance of this topic, and for which skill.
    pub fn instance_of(&self, service: &str) -> Option<Option<String>> {
        matches(self.pattern, service)
    }

    /// Nodes the service is sized for: every port in its own process, and room for one
    /// more (a restarted process opens it before its dead predecessor is cleaned up).
    pub fn max_nodes(&self) -> usize {
        self.qos.max_publishers + self.qos.max_subscribers + 1
    }

    /// The buffer of an observer's subscriber ([`Qos::observer_buffer`], at least the
    /// topic's own).
    pub fn observer_buffer(&self) -> usize {
        self.qos.observer_buffer.max(self.qos.buffer)
    }
}

impl EventDecl {
    /// The service name of this event (for `skill`, if it is per skill).
    pub fn service(&self, skill: Option<&str>) -> Result<String, BusError> {
        instance(self.pattern, skill)
    }

    /// Nodes the service is sized for.
    pub fn max_nodes(&self) -> usize {
        self.max_notifiers + self.max_listeners + 1
    }
}

/// A message type that travels on one topic.
pub trait Topic: std::fmt::Debug + ZeroCopySend + bytemuck::Pod + Default + 'static {
    /// Its topic.
    const TOPIC: &'static TopicDecl;
    /// When the message was sent (wall clock, ns), for types that carry it: a recorder logs
    /// the message at this time.
    fn sent_ns(&self) -> Option<u64>;
}

/// A [`Topic`] whose samples are the message itself.
pub trait Message: Topic {}

/// A [`Topic`] whose samples are a field's non-zero [`Unit`]s with the message as header
/// ([`crate::field`]).
pub trait SliceHeader: Topic {
    /// What the header says about the field's content.
    fn content(&self) -> &Content;
    /// The same, to set.
    fn content_mut(&mut self) -> &mut Content;
}

/// Declares a topic whose samples are `$ty` itself.
macro_rules! message_topic {
    ($(#[$doc:meta])* $name:ident: $ty:ty $(, stamp $stamp:ident)? = $decl:expr) => {
        $(#[$doc])*
        pub const $name: TopicDecl = $decl;
        impl Topic for $ty {
            const TOPIC: &'static TopicDecl = &$name;
            fn sent_ns(&self) -> Option<u64> {
                stamp!(self $(, $stamp)?)
            }
        }
        impl Message for $ty {}
    };
}

/// The `sent_ns` of a topic declaration: the named field, else none.
macro_rules! stamp {
    ($m:ident) => {{
        let _ = $m;
        None
    }};
    ($m:ident, $field:ident) => {
        Some($m.$field)
    };
}

/// Declares a topic whose samples are `[Unit]` with `$ty` (which has a `content` field) as
/// header.
macro_rules! slice_topic {
    ($(#[$doc:meta])* $name:ident: $ty:ty $(, stamp $stamp:ident)? = $decl:expr) => {
        $(#[$doc])*
        pub const $name: TopicDecl = $decl;
        impl Topic for $ty {
            const TOPIC: &'static TopicDecl = &$name;
            fn sent_ns(&self) -> Option<u64> {
                stamp!(self $(, $stamp)?)
            }
        }
        impl SliceHeader for $ty {
            fn content(&self) -> &Content {
                &self.content
            }
            fn content_mut(&mut self) -> &mut Content {
                &mut self.content
            }
        }
    };
}

/// The readers a namespace-wide topic that every skill reads is sized for: each skill, the
/// arbiter and the observers.
const EVERYONE: usize = MAX_SKILLS + 1 + OBSERVERS;

/// Woken by each new [`State`].
pub const STATE_WAKE: EventDecl = EventDecl {
    pattern: "state",
    max_notifiers: 4,
    max_listeners: EVERYONE,
    notifiers: "simulator",
    listeners: "arbiter",
};
/// Woken by each new [`Command`].
pub const COMMAND_WAKE: EventDecl = EventDecl {
    pattern: "command",
    max_notifiers: 4,
    max_listeners: 1 + OBSERVERS,
    notifiers: "arbiter",
    listeners: "simulator",
};
/// Woken when the [`TaskTable`] changes.
pub const TASKS_WAKE: EventDecl = EventDecl {
    pattern: "tasks",
    max_notifiers: 2,
    max_listeners: EVERYONE,
    notifiers: "arbiter",
    listeners: "skills",
};
/// Woken by each skill's response.
pub const ARBITER_WAKE: EventDecl = EventDecl {
    pattern: "arbiter/wake",
    max_notifiers: MAX_SKILLS + OBSERVERS,
    max_listeners: 1 + OBSERVERS,
    notifiers: "skills",
    listeners: "arbiter",
};
/// Each skill holds a notifier here while it runs: creating, dropping or leaving one dead
/// wakes the arbiter's discovery.
pub const ANNOUNCE: EventDecl = EventDecl {
    pattern: "skills/announce",
    max_notifiers: MAX_SKILLS + OBSERVERS,
    max_listeners: 1 + OBSERVERS,
    notifiers: "skills (by holding a notifier)",
    listeners: "arbiter",
};
/// Requests to one skill: [`Notification::Stop`].
pub const CONTROL: EventDecl = EventDecl {
    pattern: "skills/{skill}/control",
    max_notifiers: 2 * OBSERVERS,
    max_listeners: 2,
    notifiers: "CLI (`skill stop`)",
    listeners: "the skill",
};

message_topic! {
    /// The simulator's state, every tick.
    STATE: State, stamp sent_ns = TopicDecl {
        pattern: "state",
        type_name: "skillfield::State/2",
        shape: Shape::Message,
        qos: Qos { max_publishers: 4, max_subscribers: EVERYONE, history: 1, buffer: 4, observer_buffer: 512 },
        wakes: Some(&STATE_WAKE),
        announces: None,
        publishers: "simulator",
        readers: "arbiter, skills",
    }
}

message_topic! {
    /// The arbiter's joint command.
    COMMAND: Command, stamp sent_ns = TopicDecl {
        pattern: "command",
        type_name: "skillfield::Command/2",
        shape: Shape::Message,
        qos: Qos { max_publishers: 4, max_subscribers: 1 + OBSERVERS, history: 0, buffer: 4, observer_buffer: 512 },
        wakes: Some(&COMMAND_WAKE),
        announces: None,
        publishers: "arbiter",
        readers: "simulator",
    }
}

slice_topic! {
    /// The DNF output, the selected posture and the command, every tenth tick.
    SELECTION: SelectionHeader, stamp sent_ns = TopicDecl {
        pattern: "selection",
        type_name: "skillfield::SelectionHeader/4",
        shape: Shape::Slice,
        qos: Qos { max_publishers: 2, max_subscribers: EVERYONE, history: 1, buffer: 2, observer_buffer: 16 },
        wakes: None,
        announces: None,
        publishers: "arbiter",
        readers: "skills, CLI (`reach`)",
    }
}

slice_topic! {
    /// The DNF's input, for viewers (the selection carries its output).
    DNF_INPUT: DnfInputHeader, stamp sent_ns = TopicDecl {
        pattern: "dnf/input",
        type_name: "skillfield::DnfInputHeader/2",
        shape: Shape::Slice,
        qos: Qos { max_publishers: 2, max_subscribers: 2 * OBSERVERS, history: 1, buffer: 2, observer_buffer: 4 },
        wakes: None,
        announces: None,
        publishers: "arbiter (about 20 Hz)",
        readers: "recorder, viewer",
    }
}

message_topic! {
    /// A request to set or clear one task.
    TASK_REQUEST: Task = TopicDecl {
        pattern: "tasks/request",
        type_name: "skillfield::Task/2",
        shape: Shape::Message,
        qos: Qos { max_publishers: 2 * OBSERVERS, max_subscribers: 1 + OBSERVERS, history: 0, buffer: 4, observer_buffer: 32 },
        wakes: None,
        announces: None,
        publishers: "CLI (`task set|clear`, `reach`)",
        readers: "arbiter",
    }
}

message_topic! {
    /// Every current task, republished on each change.
    TASK_TABLE: TaskTable = TopicDecl {
        pattern: "tasks",
        type_name: "skillfield::TaskTable/3",
        shape: Shape::Message,
        qos: Qos { max_publishers: 2, max_subscribers: EVERYONE, history: 1, buffer: 4, observer_buffer: 32 },
        wakes: Some(&TASKS_WAKE),
        announces: None,
        publishers: "arbiter",
        readers: "skills, CLI",
    }
}

message_topic! {
    /// The arbiter's status, every 10 ms.
    STATUS: Status, stamp sent_ns = TopicDecl {
        pattern: "status",
        type_name: "skillfield::Status/4",
        shape: Shape::Message,
        qos: Qos { max_publishers: 2, max_subscribers: 2 * OBSERVERS, history: 1, buffer: 4, observer_buffer: 32 },
        wakes: None,
        announces: None,
        publishers: "arbiter",
        readers: "CLI",
    }
}

slice_topic! {
    /// A skill's response on the motor field and its local model.
    RESPONSE: ResponseHeader, stamp sent_ns = TopicDecl {
        pattern: "skills/{skill}/response",
        type_name: "skillfield::ResponseHeader/7",
        shape: Shape::Slice,
        // History 1: a reader that connects after a response was sent (a recorder opening a
        // skill that just joined) still gets it, on the skill's next send.
        qos: Qos { max_publishers: 1, max_subscribers: 1 + OBSERVERS, history: 1, buffer: 4, observer_buffer: 8 },
        wakes: Some(&ARBITER_WAKE),
        announces: Some(&ANNOUNCE),
        publishers: "the skill",
        readers: "arbiter",
    }
}

message_topic! {
    /// What a running skill offers: its task fields and their domains.
    SKILL_INFO: SkillInfo = TopicDecl {
        pattern: "skills/{skill}/info",
        type_name: "skillfield::SkillInfo/1",
        shape: Shape::Message,
        qos: Qos { max_publishers: 1, max_subscribers: 1 + OBSERVERS, history: 1, buffer: 4, observer_buffer: 4 },
        wakes: None,
        announces: None,
        publishers: "the skill",
        readers: "CLI (checks task targets)",
    }
}

message_topic! {
    /// The launcher's report: the system, its processes and their restarts.
    SYSTEM: SystemInfo, stamp sent_ns = TopicDecl {
        pattern: "system",
        type_name: "skillfield::SystemInfo/5",
        shape: Shape::Message,
        qos: Qos { max_publishers: 2, max_subscribers: EVERYONE, history: 1, buffer: 4, observer_buffer: 8 },
        wakes: None,
        announces: None,
        publishers: "launcher",
        readers: "CLI (`status`, `skill start`)",
    }
}

message_topic! {
    /// A request to the launcher: start or stop a supervised skill.
    LAUNCH_REQUEST: LaunchRequest = TopicDecl {
        pattern: "launcher/request",
        type_name: "skillfield::LaunchRequest/1",
        shape: Shape::Message,
        qos: Qos { max_publishers: 2 * OBSERVERS, max_subscribers: 1 + OBSERVERS, history: 0, buffer: 8, observer_buffer: 8 },
        wakes: None,
        announces: None,
        publishers: "CLI (`skill start|stop`), client library",
        readers: "launcher",
    }
}

message_topic! {
    /// The launcher's answer to each request.
    LAUNCH_REPLY: LaunchReply = TopicDecl {
        pattern: "launcher/reply",
        type_name: "skillfield::LaunchReply/1",
        shape: Shape::Message,
        qos: Qos { max_publishers: 2, max_subscribers: 2 * OBSERVERS, history: 0, buffer: 8, observer_buffer: 8 },
        wakes: None,
        announces: None,
        publishers: "launcher",
        readers: "CLI (`skill start|stop`), client library",
    }
}

/// Every topic, for a recorder or a bridge to iterate.
pub const TOPICS: &[&TopicDecl] = &[
    &STATE,
    &COMMAND,
    &SELECTION,
    &DNF_INPUT,
    &TASK_REQUEST,
    &TASK_TABLE,
    &STATUS,
    &RESPONSE,
    &SKILL_INFO,
    &SYSTEM,
    &LAUNCH_REQUEST,
    &LAUNCH_REPLY,
];

/// Every event service.
pub const EVENTS: &[&EventDecl] = &[
    &STATE_WAKE,
    &COMMAND_WAKE,
    &TASKS_WAKE,
    &ARBITER_WAKE,
    &ANNOUNCE,
    &CONTROL,
];

/// What an event id on the bus means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Notification {
    /// A new message on the topic the event belongs to (iceoryx2's default id, 0).
    Wake,
    /// A request to stop (on `skills/<name>/control`).
    Stop,
    /// A notifier was created on the service (sent by iceoryx2).
    NotifierCreated,
    /// A notifier was dropped (sent by iceoryx2).
    NotifierDropped,
    /// A notifier's process died and a sweep removed it (sent by iceoryx2).
    NotifierDead,
    /// An id the bus does not use.
    Unknown(usize),
}

const ID_WAKE: usize = 0;
const ID_STOP: usize = 1;
pub(crate) const ID_CREATED: usize = 252;
pub(crate) const ID_DROPPED: usize = 253;
pub(crate) const ID_DEAD: usize = 254;
/// Largest event id of the bus's event services.
pub(crate) const ID_MAX: usize = 255;

impl From<EventId> for Notification {
    fn from(id: EventId) -> Self {
        match id.as_value() {
            ID_WAKE => Self::Wake,
            ID_STOP => Self::Stop,
            ID_CREATED => Self::NotifierCreated,
            ID_DROPPED => Self::NotifierDropped,
            ID_DEAD => Self::NotifierDead,
            other => Self::Unknown(other),
        }
    }
}

impl From<Notification> for EventId {
    fn from(n: Notification) -> Self {
        EventId::new(match n {
            Notification::Wake => ID_WAKE,
            Notification::Stop => ID_STOP,
            Notification::NotifierCreated => ID_CREATED,
            Notification::NotifierDropped => ID_DROPPED,
            Notification::NotifierDead => ID_DEAD,
            Notification::Unknown(v) => v,
        })
    }
}

/// The topic a service name belongs to, and its skill (for per-skill topics).
pub fn topic_of(service: &str) -> Option<(&'static TopicDecl, Option<String>)> {
    TOPICS
        .iter()
        .find_map(|t| t.instance_of(service).map(|skill| (*t, skill)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_made_and_matched_by_the_pattern() {
        assert_eq!(STATE.service(None).unwrap(), "state");
        assert_eq!(
            RESPONSE.service(Some("reach")).unwrap(),
            "skills/reach/response"
        );
        assert!(matches!(
            RESPONSE.service(None),
            Err(BusError::Scope {
                per_skill: true,
                ..
            })
        ));
        assert!(matches!(
            STATE.service(Some("reach")),
            Err(BusError::Scope {
                per_skill: false,
                ..
            })
        ));
        assert!(RESPONSE.service(Some("a/b")).is_err());
        let (t, skill) = topic_of("skills/reach/info").unwrap();
        assert_eq!((t, skill.as_deref()), (&SKILL_INFO, Some("reach")));
        assert_eq!(topic_of("state").unwrap().0, &STATE);
        assert!(topic_of("skills/a/b/response").is_none());
        assert!(topic_of("skills/announce").is_none());
        assert!(topic_of("nothing").is_none());
    }

    #[test]
    fn every_topic_is_declared_once_and_in_the_table_of_the_module_doc() {
        let doc = include_str!("topics.rs");
        for (k, t) in TOPICS.iter().enumerate() {
            assert!(
                TOPICS[k + 1..].iter().all(|o| o.pattern != t.pattern),
                "{} twice",
                t.pattern
            );
            let row = format!("//! | `{}` |", t.pattern.replace("{skill}", "<name>"));
            assert!(doc.contains(&row), "the module doc lacks {row}");
        }
        for e in EVENTS {
            assert!(
                doc.contains(&format!("`{}`", e.pattern.replace("{skill}", "<name>"))),
                "the module doc lacks event {}",
                e.pattern
            );
        }
    }

    #[test]
    fn event_ids_convert_both_ways() {
        for n in [
            Notification::Wake,
            Notification::Stop,
            Notification::NotifierCreated,
            Notification::NotifierDropped,
            Notification::NotifierDead,
            Notification::Unknown(7),
        ] {
            assert_eq!(Notification::from(EventId::from(n)), n);
        }
    }
}
