//! The generic ports: publishers and subscribers of sized messages ([`Outbox`], [`Inbox`])
//! and of fields (sparse [`Unit`] slices) with a header ([`SliceOutbox`], [`SliceInbox`]).

use crate::error::{BusError, ipc, ipc_at};
use crate::field::{FieldCopy, FieldEncoder, FieldError, Update};
use crate::messages::Unit;
use crate::topics::{Message, Qos, SliceHeader};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use std::time::Instant;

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

/// Units a field's sample has room for before its publisher's segment grows: 2^18 (2 MB), what
/// a 7-joint reach response (about 3 x 10^4 units at p95, docs/seven.md) and a joint-limit
/// answer fit with room to spare.
pub const INITIAL_UNITS: usize = 1 << 18;

/// A publisher of a field with a header `H` (responses, the selection, the DNF input): each
/// sample carries the field's non-zero [`Unit`]s when its content changed or a reader needs
/// it, else the header alone ([`crate::field`]). It notifies the topic's wake-up event after
/// each send, and holds a notifier on its announce event (discovery) for its lifetime.
pub struct SliceOutbox<H: SliceHeader> {
    svc: publish_subscribe::PortFactory<Svc, [Unit], H>,
    publisher: Publisher<Svc, [Unit], H>,
    wake: Option<Wakeup>,
    _announce: Option<Wakeup>,
    encoder: FieldEncoder,
    /// The subscribers connected at the last send (sorted ids): a new id is a reader that
    /// needs the content, even where another one left in between.
    readers: Vec<u128>,
    scratch: Vec<u128>,
}

impl<H: SliceHeader> SliceOutbox<H> {
    pub(crate) fn new(
        svc: publish_subscribe::PortFactory<Svc, [Unit], H>,
        units: usize,
        wake: Option<Wakeup>,
        announce: Option<Wakeup>,
    ) -> Result<Self, BusError> {
        // A sample's payload is the field's non-zero units: room for all of them would be
        // 80 MB per sample at 10^7 units (seven joints), times every buffered sample of every
        // reader. The segment starts at `INITIAL_UNITS` and doubles when a larger content is
        // sent (a content lost to a publisher that exits right after growing is sent again
        // within a second, as to any reader that missed it).
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(units.clamp(1, INITIAL_UNITS))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ipc_at("publishing on", H::TOPIC.pattern))?;
        Ok(Self {
            svc,
            publisher,
            wake,
            _announce: announce,
            encoder: FieldEncoder::new(units),
            readers: Vec::new(),
            scratch: Vec::new(),
        })
    }

    /// The id of this publisher (what its samples carry as their origin).
    pub fn id(&self) -> u128 {
        self.publisher.id().value()
    }

    /// Units of the field.
    pub fn units(&self) -> usize {
        self.encoder.units()
    }

    /// Connects subscribers that appeared since the last send and delivers the history.
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.publisher
            .update_connections()
            .map_err(ipc_at("connecting subscribers of", H::TOPIC.pattern))
    }

    /// Publishes the dense field `field` (one value per unit) with `header`, whose content
    /// this sets: the non-zero units if the content changed or a reader needs it, else the
    /// header alone. Notifies the wake-up event, if any. Returns whether the content changed.
    pub fn publish(&mut self, header: &mut H, field: &[f32]) -> Result<bool, BusError> {
        if field.len() != self.encoder.units() {
            return Err(BusError::Length {
                what: H::TOPIC.pattern,
                got: field.len(),
                units: self.encoder.units(),
            });
        }
        let changed = self.encoder.set_dense(field);
        self.send_current(header)?;
        Ok(changed)
    }

    /// [`SliceOutbox::publish`] with the field given as its non-zero units (ascending,
    /// inside the field).
    pub fn publish_units(
        &mut self,
        header: &mut H,
        units: impl IntoIterator<Item = Unit>,
    ) -> Result<bool, BusError> {
        let changed = self.encoder.set_units(units);
        self.send_current(header)?;
        Ok(changed)
    }

    fn send_current(&mut self, header: &mut H) -> Result<(), BusError> {
        self.scratch.clear();
        self.svc.dynamic_config().list_subscribers(|d| {
            self.scratch.push(d.subscriber_id.value());
            CallbackProgression::Continue
        });
        self.scratch.sort_unstable();
        let joined = self
            .scratch
            .iter()
            .any(|id| self.readers.binary_search(id).is_err());
        std::mem::swap(&mut self.readers, &mut self.scratch);
        *header.content_mut() = self.encoder.next_message(joined, Instant::now());
        self.send_raw(header, self.encoder.payload(header.content()))
    }

    /// Sends one sample exactly as given (header and payload: a replay, a bridge), and
    /// notifies the wake-up event, if any.
    pub fn send_raw(&self, header: &H, payload: &[Unit]) -> Result<(), BusError> {
        send_sample(&self.publisher, header, payload, self.encoder.units())?;
        if let Some(w) = &self.wake {
            w.notify()?;
        }
        Ok(())
    }
}

fn send_sample<H: SliceHeader>(
    publisher: &Publisher<Svc, [Unit], H>,
    header: &H,
    payload: &[Unit],
    units: usize,
) -> Result<(), BusError> {
    if payload.len() > units {
        return Err(BusError::Length {
            what: H::TOPIC.pattern,
            got: payload.len(),
            units,
        });
    }
    let mut s = publisher
        .loan_slice_uninit(payload.len())
        .map_err(ipc_at("loaning a sample on", H::TOPIC.pattern))?;
    *s.user_header_mut() = *header;
    s.write_from_slice(payload)
        .send()
        .map_err(ipc_at("sending on", H::TOPIC.pattern))?;
    Ok(())
}

/// What the pending samples did to a [`FieldCopy`]: an [`Update`], or the error of a sample
/// whose units were malformed.
pub type FieldUpdate = Result<Update, FieldError>;

/// A reader of a field with a header `H` ([`SliceOutbox`]); what a sample carries is the
/// field's non-zero units or nothing (its header says which: [`crate::Content`]), to be
/// kept in a [`crate::field::FieldCopy`].
pub struct SliceInbox<H: SliceHeader> {
    svc: publish_subscribe::PortFactory<Svc, [Unit], H>,
    subscriber: Subscriber<Svc, [Unit], H>,
}

impl<H: SliceHeader> SliceInbox<H> {
    pub(crate) fn new(
        svc: publish_subscribe::PortFactory<Svc, [Unit], H>,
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

    /// Calls `f` with each pending sample, the oldest first, and returns what the last call
    /// returned; `None` if nothing new arrived. A reader of a field must see every sample
    /// (one of them may carry the content the newest one only names); the units are read in
    /// place, not copied.
    pub fn each_with<R>(&self, mut f: impl FnMut(&H, &[Unit]) -> R) -> Result<Option<R>, BusError> {
        let mut last = None;
        while let Some(s) = self
            .subscriber
            .receive()
            .map_err(ipc_at("receiving on", H::TOPIC.pattern))?
        {
            last = Some(f(s.user_header(), s.payload()));
        }
        Ok(last)
    }

    /// Calls `f` with the next pending sample (the oldest first) and the id of the publisher
    /// that sent it, if any.
    pub fn next_with<R>(
        &self,
        f: impl FnOnce(&H, &[Unit], u128) -> R,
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

    /// The newest pending sample's header, and the field as `copy` holds it after every
    /// pending sample (`Ok(None)` if nothing new arrived). A sample with bad units leaves
    /// `copy` as it was and is reported as `Err` in the result.
    pub fn latest_into(&self, copy: &mut FieldCopy) -> Result<Option<(H, FieldUpdate)>, BusError> {
        let mut changed = false;
        let mut error = None;
        let last = self.each_with(|h, payload| {
            match copy.apply(h.content(), payload) {
                Ok(Update::Changed) => changed = true,
                Ok(_) => {}
                Err(e) => error = Some(e),
            }
            *h
        })?;
        Ok(last.map(|h| {
            let update = if let Some(e) = error {
                Err(e)
            } else if changed {
                Ok(Update::Changed)
            } else if copy.units().is_some() {
                Ok(Update::Unchanged)
            } else {
                Ok(Update::Unknown)
            };
            (h, update)
        }))
    }

    /// True while the service has a publisher (for a skill's responses: false once the skill
    /// stopped or was cleaned up).
    pub fn has_publisher(&self) -> bool {
        self.svc.dynamic_config().number_of_publishers() > 0
    }
}
