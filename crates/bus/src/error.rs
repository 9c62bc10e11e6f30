//! The bus's errors. iceoryx2's own error stays typed as the `source` of each, so a caller can
//! tell "does not exist yet" from a fault ([`BusError::is_missing`]) and a limit from both
//! ([`BusError::is_full`]).

use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::ConnectionFailure;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::{EventOpenError, EventOpenOrCreateError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::service::{ServiceDetailsError, ServiceListError};
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetCreateError, WaitSetRunError};
use skillfield_population::shorten;

/// Errors of the bus, each saying what it was doing.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BusError {
    /// A namespace with characters that cannot be a file prefix.
    #[error("namespace `{}`: use 1 to 40 letters, digits, `-` or `_` (it becomes a file prefix)", shorten(.0, 40))]
    BadNamespace(String),
    /// A skill name that cannot be a service name.
    #[error("skill name `{}`: use 1 to 32 letters, digits, `-` or `_`", shorten(.0, 40))]
    BadName(String),
    /// The namespace's files belong to another user.
    #[error(
        "namespace `{namespace}`: permission denied: its files belong to uid {owner} (this is uid {me}); use another --namespace"
    )]
    NotYours {
        /// The namespace.
        namespace: String,
        /// Who owns it.
        owner: u32,
        /// This process's uid.
        me: u32,
    },
    /// A per-skill topic used without a skill name, or a namespace-wide one with one.
    #[error("topic `{topic}` {}", if *.per_skill { "belongs to one skill: name it" } else { "is namespace-wide: it takes no skill name" })]
    Scope {
        /// The topic's service-name pattern.
        topic: &'static str,
        /// Whether the topic is per skill.
        per_skill: bool,
    },
    /// A slice whose length is not the field's.
    #[error("sending {what}: {got} values for a field of {units} units")]
    Length {
        /// What was sent ("a response").
        what: &'static str,
        /// Values given.
        got: usize,
        /// Units of the field.
        units: usize,
    },
    /// Bytes that are no message of a topic (a recording, a peer): wrong size.
    #[error("topic `{topic}`: {got} bytes are no {type_name} ({expected})")]
    Bytes {
        /// The service name.
        topic: String,
        /// The topic's message type.
        type_name: &'static str,
        /// Bytes given.
        got: usize,
        /// What the type needs.
        expected: String,
    },
    /// iceoryx2 refused.
    #[error("{what}")]
    Ipc {
        /// What the bus was doing (names the service).
        what: String,
        /// iceoryx2's error.
        #[source]
        source: IpcError,
    },
}

impl BusError {
    /// True if the error says that a service does not exist (yet, or any more): a skill that
    /// has not started, or has stopped.
    pub fn is_missing(&self) -> bool {
        matches!(
            self,
            Self::Ipc {
                source: IpcError::OpenTopic(PublishSubscribeOpenError::DoesNotExist)
                    | IpcError::OpenEvent(EventOpenError::DoesNotExist),
                ..
            }
        )
    }

    /// True if the error says that a service already has as many ports or nodes as it was
    /// sized for (see [`crate::MAX_SKILLS`]).
    pub fn is_full(&self) -> bool {
        matches!(
            self,
            Self::Ipc {
                source: IpcError::Publisher(PublisherCreateError::ExceedsMaxSupportedPublishers)
                    | IpcError::Subscriber(SubscriberCreateError::ExceedsMaxSupportedSubscribers)
                    | IpcError::Listener(ListenerCreateError::ExceedsMaxSupportedListeners)
                    | IpcError::Notifier(NotifierCreateError::ExceedsMaxSupportedNotifiers)
                    | IpcError::Topic(
                        PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                            PublishSubscribeOpenError::ExceedsMaxNumberOfNodes
                        )
                    )
                    | IpcError::Event(EventOpenOrCreateError::EventOpenError(
                        EventOpenError::ExceedsMaxNumberOfNodes
                    )),
                ..
            }
        )
    }
}

/// iceoryx2's error, as it reported it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
#[allow(missing_docs)] // each variant is the iceoryx2 error it names
pub enum IpcError {
    #[error("iceoryx2: {0:?}")]
    Node(#[from] NodeCreationFailure),
    #[error("iceoryx2: {0:?}")]
    NodeList(#[from] NodeListFailure),
    #[error("iceoryx2: {0:?}")]
    Name(#[from] ServiceNameError),
    #[error("iceoryx2: {0:?}")]
    NodeName(#[from] SemanticStringError),
    #[error("iceoryx2: {0:?}")]
    Topic(#[from] PublishSubscribeOpenOrCreateError),
    #[error("iceoryx2: {0:?}")]
    OpenTopic(#[from] PublishSubscribeOpenError),
    #[error("iceoryx2: {0:?}")]
    Event(#[from] EventOpenOrCreateError),
    #[error("iceoryx2: {0:?}")]
    OpenEvent(#[from] EventOpenError),
    #[error("iceoryx2: {0:?}")]
    Publisher(#[from] PublisherCreateError),
    #[error("iceoryx2: {0:?}")]
    Subscriber(#[from] SubscriberCreateError),
    #[error("iceoryx2: {0:?}")]
    Listener(#[from] ListenerCreateError),
    #[error("iceoryx2: {0:?}")]
    Notifier(#[from] NotifierCreateError),
    #[error("iceoryx2: {0:?}")]
    Notify(#[from] NotifierNotifyError),
    #[error("iceoryx2: {0:?}")]
    Loan(#[from] LoanError),
    #[error("iceoryx2: {0:?}")]
    Send(#[from] SendError),
    #[error("iceoryx2: {0:?}")]
    Receive(#[from] ReceiveError),
    #[error("iceoryx2: {0:?}")]
    Connections(#[from] ConnectionFailure),
    #[error("iceoryx2: {0:?}")]
    List(#[from] ServiceListError),
    #[error("iceoryx2: {0:?}")]
    Details(#[from] ServiceDetailsError),
    #[error("iceoryx2: {0:?}")]
    WaitSet(#[from] WaitSetCreateError),
    #[error("iceoryx2: {0:?}")]
    Attach(#[from] WaitSetAttachmentError),
    #[error("iceoryx2: {0:?}")]
    Wait(#[from] WaitSetRunError),
}

/// `map_err` for "`what`" (a static text, so the success path allocates nothing).
pub(crate) fn ipc<E: Into<IpcError>>(what: &'static str) -> impl FnOnce(E) -> BusError {
    move |e| BusError::Ipc {
        what: what.to_string(),
        source: e.into(),
    }
}

/// `map_err` for "`doing` `service`", put together only on error.
pub(crate) fn ipc_at<'a, E: Into<IpcError>>(
    doing: &'static str,
    service: &'a str,
) -> impl FnOnce(E) -> BusError + 'a {
    move |e| BusError::Ipc {
        what: format!("{doing} `{service}`"),
        source: e.into(),
    }
}
