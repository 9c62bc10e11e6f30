//! The generic ports: publishers and subscribers of sized messages ([`Outbox`], [`Inbox`])
//! and of field-sized `[f32]` slices with a header ([`SliceOutbox`], [`SliceInbox`]).

use crate::error::{BusError, ipc, ipc_at};
use crate::topics::{Message, Qos, SliceHeader};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::Svc;

/// A notifier on an event service, kept with its service.
pub(crate) struct Wakeup {
    _svc: event::PortFactory<Svc>,
    notifier: Notifier<Svc>,
}

impl Wakeup {
    pub(crate) fn new(svc: event::PortFactory<Svc>, notifier: Notifier<Svc>) -> Self {
        Self {
            _svc: svc,
            notifier,
        }
    }

    fn notify(&self) -> Result<(), BusError> {
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(ipc("waking the reader"))
    }
}

/// A publisher of sized messages `T`; it notifies the topic's wake-up event after each.
pub struct Outbox<T: Message> {
    svc: publish_subscribe::PortFactory<Svc, T, ()>,
    publisher: Publisher<Svc, T, ()>,
    wake: Option<Wakeup>,
    _announce: Option<Wakeup>,
}

impl<T: Message> Outbox<T> {
    pub(crate) fn new(
        svc: publish_subscribe::PortFactory<Svc, T, ()>,
        wake: Option<Wakeup>,
        announce: Option<Wakeup>,
    ) -> Result<Self, BusError> {
        let publisher = svc
            .publisher_builder()
            .create()
            .map_err(ipc_at("publishing on", T::TOPIC.pattern))?;
        Ok(Self {
            svc,
            publisher,
            wake,
            _announce: announce,
        })
    }

    /// Sends a copy of `msg` (and notifies the wake-up event); returns the subscribers
    /// reached.
    pub fn send(&self, msg: T) -> Result<usize, BusError> {
        let n = self
            .publisher
            .send_copy(msg)
            .map_err(ipc_at("sending on", T::TOPIC.pattern))?;
        if let Some(w) = &self.wake {
            w.notify()?;
        }
        Ok(n)
    }

    /// Connects subscribers that appeared since the last send and delivers the history to
    /// them. Publishers that send rarely (the task table, skill descriptions) call this
    /// periodically, since connections are otherwise only made when sending.
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.publisher
            .update_connections()
            .map_err(ipc_at("connecting subscribers of", T::TOPIC.pattern))
    }

    /// The id of this publisher (what its samples carry as their origin).
    pub fn id(&self) -> u128 {
        self.publisher.id().value()
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.svc.dynamic_config().number_of_subscribers()
    }
}

/// A subscriber of sized messages `T`.
pub struct Inbox<T: Message> {
    _svc: publish_subscribe::PortFactory<Svc, T, ()>,
    subscriber: Subscriber<Svc, T, ()>,
}

impl<T: Message> Inbox<T> {
    pub(crate) fn new(
        svc: publish_subscribe::PortFactory<Svc, T, ()>,
        qos: Qos,
    ) -> Result<Self, BusError> {
        let mut b = svc.subscriber_builder().buffer_size(qos.buffer);
        if qos.history > 0 {
            b = b.history_request(qos.history);
        }
        let subscriber = b
            .create()
            .map_err(ipc_at("subscribing to", T::TOPIC.pattern))?;
        Ok(Self {
            _svc: svc,
            subscriber,
        })
    }

    /// The next pending message, if any.
    pub fn next(&self) -> Result<Option<T>, BusError> {
        Ok(self.next_from()?.map(|(m, _)| m))
    }

    /// The next pending message and the id of the publisher that sent it, if any.
    pub(crate) fn next_from(&self) -> Result<Option<(T, u128)>, BusError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(ipc_at("receiving on", T::TOPIC.pattern))?
            .map(|s| (*s.payload(), s.header().publisher_id().value())))
    }

    /// True while the topic has a publisher.
    pub fn has_publisher(&self) -> bool {
        self._svc.dynamic_config().number_of_publishers() > 0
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

/// A publisher of field-sized `[f32]` samples with a header `H` (responses, the selection).
/// It notifies the topic's wake-up event after each send, and holds a notifier on its
/// announce event (discovery) for its lifetime.
pub struct SliceOutbox<H: SliceHeader> {
    _svc: publish_subscribe::PortFactory<Svc, [f32], H>,
    publisher: Publisher<Svc, [f32], H>,
    wake: Option<Wakeup>,
    _announce: Option<Wakeup>,
    units: usize,
}

impl<H: SliceHeader> SliceOutbox<H> {
    pub(crate) fn new(
        svc: publish_subscribe::PortFactory<Svc, [f32], H>,
        units: usize,
        wake: Option<Wakeup>,
        announce: Option<Wakeup>,
    ) -> Result<Self, BusError> {
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(units)
            .create()
            .map_err(ipc_at("publishing on", H::TOPIC.pattern))?;
        Ok(Self {
            _svc: svc,
            publisher,
            wake,
            _announce: announce,
            units,
        })
    }

    /// The id of this publisher (what its samples carry as their origin).
    pub fn id(&self) -> u128 {
        self.publisher.id().value()
    }

    /// Connects subscribers that appeared since the last send and delivers the history.
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.publisher
            .update_connections()
            .map_err(ipc_at("connecting subscribers of", H::TOPIC.pattern))
    }

    /// Publishes one sample (`values.len()` must be the field's units) and notifies the
    /// wake-up event, if any.
    pub fn send(&self, header: &H, values: &[f32]) -> Result<(), BusError> {
        if values.len() != self.units {
            return Err(BusError::Length {
                what: H::TOPIC.pattern,
                got: values.len(),
                units: self.units,
            });
        }
        let mut s = self
            .publisher
            .loan_slice_uninit(self.units)
            .map_err(ipc_at("loaning a sample on", H::TOPIC.pattern))?;
        *s.user_header_mut() = *header;
        s.write_from_slice(values)
            .send()
            .map_err(ipc_at("sending on", H::TOPIC.pattern))?;
        if let Some(w) = &self.wake {
            w.notify()?;
        }
        Ok(())
    }
}

/// A reader of field-sized `[f32]` samples with a header `H`.
pub struct SliceInbox<H: SliceHeader> {
    svc: publish_subscribe::PortFactory<Svc, [f32], H>,
    subscriber: Subscriber<Svc, [f32], H>,
}

impl<H: SliceHeader> SliceInbox<H> {
    pub(crate) fn new(
        svc: publish_subscribe::PortFactory<Svc, [f32], H>,
        qos: Qos,
    ) -> Result<Self, BusError> {
        let mut b = svc.subscriber_builder().buffer_size(qos.buffer);
        if qos.history > 0 {
            b = b.history_request(qos.history);
        }
        let subscriber = b
            .create()
            .map_err(ipc_at("subscribing to", H::TOPIC.pattern))?;
        Ok(Self { svc, subscriber })
    }

    /// Calls `f` with the newest pending sample (older ones are consumed) and returns what it
    /// returns; `None` if nothing new arrived. The values are read in place, not copied.
    pub fn latest_with<R>(&self, f: impl FnOnce(&H, &[f32]) -> R) -> Result<Option<R>, BusError> {
        let mut newest = None;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(ipc_at("receiving on", H::TOPIC.pattern))?
        {
            // At most two samples are borrowed at once: the newest so far and this one.
            newest = Some(s);
        }
        Ok(newest.map(|s| f(s.user_header(), s.payload())))
    }

    /// Calls `f` with the next pending sample (the oldest first) and the id of the publisher
    /// that sent it, if any.
    pub fn next_with<R>(
        &self,
        f: impl FnOnce(&H, &[f32], u128) -> R,
    ) -> Result<Option<R>, BusError> {
        Ok(self
            .subscriber
            .receive()
            .map_err(ipc_at("receiving on", H::TOPIC.pattern))?
            .map(|s| {
                f(
                    s.user_header(),
                    s.payload(),
                    s.header().publisher_id().value(),
                )
            }))
    }

    /// Copies the newest pending sample into `out` (resized) and returns its header; `None`
    /// if nothing new arrived.
    pub fn latest(&self, out: &mut Vec<f32>) -> Result<Option<H>, BusError> {
        self.latest_with(|h, v| {
            out.clear();
            out.extend_from_slice(v);
            *h
        })
    }

    /// True while the service has a publisher (for a skill's responses: false once the skill
    /// stopped or was cleaned up).
    pub fn has_publisher(&self) -> bool {
        self.svc.dynamic_config().number_of_publishers() > 0
    }
}
