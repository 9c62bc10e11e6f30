//! Any topic's messages as plain bytes, for a recorder, a replay and a bridge: they move
//! messages they need not understand. A message is its type's `#[repr(C)]` layout, little
//! endian as on this machine, with no padding (the message types are [`bytemuck::Pod`], which
//! checks that at compile time); a slice topic's sample is its header followed by the
//! field's non-zero [`Unit`]s (8 bytes each: `u32` index, `f32` value), or by nothing when the
//! header says the content is unchanged ([`crate::field`]). The bytes are exactly what the shared memory holds, so a replayed message equals
//! the recorded one.
//!
//! [`Bus::raw_subscriber`] and [`Bus::raw_publisher`] pick the message type from the topic's
//! declaration ([`crate::topics::TOPICS`]); a unit test checks that every declared topic has
//! both.

use crate::error::BusError;
use crate::messages::*;
use crate::ports::{Inbox, Outbox, SliceInbox, SliceOutbox};
use crate::topics::{Message, Qos, SliceHeader, TopicDecl};
use crate::{Bus, LiveTopic};

/// One received message as bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMessage {
    /// When its publisher sent it (wall clock, ns), if its type carries that.
    pub sent_ns: Option<u64>,
    /// Its bytes ([`crate::raw`]).
    pub bytes: Vec<u8>,
    /// The id of the publisher that sent it (a bridge leaves out what its own
    /// [`RawOutbox`] published: [`RawOutbox::publisher_id`]).
    pub publisher: u128,
}

/// The size a topic's samples have: fixed (a message), or a header plus [`Unit`]s.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// Exactly this many bytes.
    Fixed(usize),
    /// A header of this many bytes, then any number of [`Unit`]s.
    Slice(usize),
}

impl Layout {
    /// Checks `n` bytes against the layout; for a slice, returns its number of units.
    pub fn check(self, n: usize) -> Option<usize> {
        let unit = size_of::<Unit>();
        match self {
            Self::Fixed(size) => (n == size).then_some(0),
            Self::Slice(header) => {
                (n >= header && (n - header).is_multiple_of(unit)).then(|| (n - header) / unit)
            }
        }
    }

    /// "144 bytes", "a 400-byte header and 8-byte units".
    pub fn describe(self) -> String {
        match self {
            Self::Fixed(size) => format!("{size} bytes"),
            Self::Slice(h) => format!("a {h}-byte header and 8-byte units"),
        }
    }
}

/// The header and the units of a slice message's bytes (checked against `H`'s layout).
pub fn slice_parts<H: SliceHeader>(bytes: &[u8]) -> Option<(H, Vec<Unit>)> {
    let hsize = size_of::<H>();
    Layout::Slice(hsize).check(bytes.len())?;
    let header: H = bytemuck::pod_read_unaligned(&bytes[..hsize]);
    let units = bytes[hsize..]
        .chunks_exact(size_of::<Unit>())
        .map(bytemuck::pod_read_unaligned)
        .collect();
    Some((header, units))
}

/// What [`Bus::raw_subscriber`] returns: a reader of one live topic.
pub struct RawInbox {
    topic: &'static TopicDecl,
    service: String,
    reader: Box<dyn Reader>,
}

/// What [`Bus::raw_publisher`] returns: a writer of one topic (it uses the bus it came from).
pub struct RawOutbox<'b> {
    topic: &'static TopicDecl,
    service: String,
    writer: Box<dyn Writer + 'b>,
}

trait Reader {
    fn next(&self) -> Result<Option<RawMessage>, BusError>;
    fn has_publisher(&self) -> bool;
}

trait Writer {
    fn send(&mut self, service: &str, bytes: &[u8]) -> Result<(), BusError>;
    fn id(&self) -> Option<u128>;
    fn update_connections(&self) -> Result<(), BusError>;
}

struct MessageReader<T: Message>(Inbox<T>);

impl<T: Message> Reader for MessageReader<T> {
    fn next(&self) -> Result<Option<RawMessage>, BusError> {
        Ok(self.0.next_from()?.map(|(m, publisher)| RawMessage {
            sent_ns: m.sent_ns(),
            bytes: bytemuck::bytes_of(&m).to_vec(),
            publisher,
        }))
    }
    fn has_publisher(&self) -> bool {
        self.0.has_publisher()
    }
}

struct SliceReader<H: SliceHeader>(SliceInbox<H>);

impl<H: SliceHeader> Reader for SliceReader<H> {
    fn next(&self) -> Result<Option<RawMessage>, BusError> {
        self.0.next_with(|h, v, publisher| {
            let mut bytes = Vec::with_capacity(size_of::<H>() + size_of_val(v));
            bytes.extend_from_slice(bytemuck::bytes_of(h));
            bytes.extend_from_slice(bytemuck::cast_slice(v));
            RawMessage {
                sent_ns: h.sent_ns(),
                bytes,
                publisher,
            }
        })
    }
    fn has_publisher(&self) -> bool {
        self.0.has_publisher()
    }
}

struct MessageWriter<T: Message>(Outbox<T>);

impl<T: Message> Writer for MessageWriter<T> {
    fn send(&mut self, service: &str, bytes: &[u8]) -> Result<(), BusError> {
        if bytes.len() != size_of::<T>() {
            return Err(bytes_error(T::TOPIC, service, bytes.len()));
        }
        self.0.send(bytemuck::pod_read_unaligned(bytes)).map(|_| ())
    }
    fn id(&self) -> Option<u128> {
        Some(self.0.id())
    }
    fn update_connections(&self) -> Result<(), BusError> {
        self.0.update_connections()
    }
}

/// A slice writer: its publisher is made on the first message (whose header gives the
/// field's units).
struct SliceWriter<'b, H: SliceHeader> {
    bus: &'b Bus,
    skill: Option<String>,
    out: Option<(SliceOutbox<H>, usize)>,
}

impl<H: SliceHeader> Writer for SliceWriter<'_, H> {
    fn send(&mut self, service: &str, bytes: &[u8]) -> Result<(), BusError> {
        let (header, payload) =
            slice_parts::<H>(bytes).ok_or_else(|| bytes_error(H::TOPIC, service, bytes.len()))?;
        let units = header.content().units as usize;
        if self.out.as_ref().is_none_or(|(_, u)| *u != units) {
            // A new field size needs a new publisher (a replayed skill retrained in between).
            self.out = None;
            let svc = self.bus.slice_service::<H>(self.skill.as_deref(), true)?;
            let (wake, announce) = self.bus.notifiers(H::TOPIC)?;
            self.out = Some((SliceOutbox::new(svc, units, wake, announce)?, units));
        }
        let (out, _) = self.out.as_ref().expect("made above");
        out.send_raw(&header, &payload)
    }
    fn id(&self) -> Option<u128> {
        self.out.as_ref().map(|(o, _)| o.id())
    }
    fn update_connections(&self) -> Result<(), BusError> {
        self.out
            .as_ref()
            .map_or(Ok(()), |(o, _)| o.update_connections())
    }
}

fn bytes_error(t: &'static TopicDecl, service: &str, got: usize) -> BusError {
    BusError::Bytes {
        topic: service.to_string(),
        type_name: t.type_name,
        got,
        expected: layout(t).map_or_else(|| "an undeclared type".into(), Layout::describe),
    }
}

/// Calls `$m!(Type)` for every sized message type and `$s!(Type)` for every slice header,
/// one per declared topic (kept next to [`crate::topics::TOPICS`] by the unit test below).
macro_rules! each_topic_type {
    ($m:ident, $s:ident) => {
        $m!(State);
        $m!(Command);
        $m!(Task);
        $m!(TaskTable);
        $m!(Status);
        $m!(SkillInfo);
        $m!(SystemInfo);
        $m!(LaunchRequest);
        $m!(LaunchReply);
        $s!(SelectionHeader);
        $s!(DnfInputHeader);
        $s!(ResponseHeader);
    };
}

/// The byte layout of topic `t`'s samples in this build.
pub fn layout(t: &TopicDecl) -> Option<Layout> {
    macro_rules! m {
        ($ty:ty) => {
            if t.pattern == <$ty as crate::Topic>::TOPIC.pattern {
                return Some(Layout::Fixed(size_of::<$ty>()));
            }
        };
    }
    macro_rules! s {
        ($ty:ty) => {
            if t.pattern == <$ty as crate::Topic>::TOPIC.pattern {
                return Some(Layout::Slice(size_of::<$ty>()));
            }
        };
    }
    each_topic_type!(m, s);
    None
}

impl Bus {
    /// A reader of every message of live topic `live` as bytes. It buffers more than the
    /// control processes' readers ([`TopicDecl::observer_buffer`]) and gets the topic's
    /// history on connect; poll it at least every few milliseconds.
    pub fn raw_subscriber(&self, live: &LiveTopic) -> Result<RawInbox, BusError> {
        let t = live.topic;
        let skill = live.skill.as_deref();
        let qos = Qos {
            buffer: t.observer_buffer(),
            ..t.qos
        };
        let mut reader: Option<Box<dyn Reader>> = None;
        macro_rules! m {
            ($ty:ty) => {
                if reader.is_none() && t.pattern == <$ty as crate::Topic>::TOPIC.pattern {
                    let svc = self.message_service::<$ty>(skill)?;
                    reader = Some(Box::new(MessageReader(Inbox::<$ty>::new(svc, qos)?)));
                }
            };
        }
        macro_rules! s {
            ($ty:ty) => {
                if reader.is_none() && t.pattern == <$ty as crate::Topic>::TOPIC.pattern {
                    let svc = self.slice_service::<$ty>(skill, false)?;
                    reader = Some(Box::new(SliceReader(SliceInbox::<$ty>::new(svc, qos)?)));
                }
            };
        }
        each_topic_type!(m, s);
        Ok(RawInbox {
            topic: t,
            service: live.service.clone(),
            reader: reader.ok_or_else(|| bytes_error(t, &live.service, 0))?,
        })
    }

    /// A writer of topic `t` (for `skill`, if per skill) that takes messages as bytes: it
    /// checks their size and publishes them as the typed publishers do (with the topic's
    /// wake-up and announce events).
    pub fn raw_publisher(
        &self,
        t: &'static TopicDecl,
        skill: Option<&str>,
    ) -> Result<RawOutbox<'_>, BusError> {
        let service = t.service(skill)?;
        let mut writer: Option<Box<dyn Writer + '_>> = None;
        macro_rules! m {
            ($ty:ty) => {
                if writer.is_none() && t.pattern == <$ty as crate::Topic>::TOPIC.pattern {
                    writer = Some(Box::new(MessageWriter(self.make_publisher::<$ty>(skill)?)));
                }
            };
        }
        macro_rules! s {
            ($ty:ty) => {
                if writer.is_none() && t.pattern == <$ty as crate::Topic>::TOPIC.pattern {
                    writer = Some(Box::new(SliceWriter::<$ty> {
                        bus: self,
                        skill: skill.map(str::to_string),
                        out: None,
                    }));
                }
            };
        }
        each_topic_type!(m, s);
        Ok(RawOutbox {
            topic: t,
            writer: writer.ok_or_else(|| bytes_error(t, &service, 0))?,
            service,
        })
    }
}

impl RawInbox {
    /// The topic's declaration.
    pub fn topic(&self) -> &'static TopicDecl {
        self.topic
    }
    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }
    /// The next pending message, if any.
    pub fn next(&self) -> Result<Option<RawMessage>, BusError> {
        self.reader.next()
    }
    /// True while the topic has a publisher.
    pub fn has_publisher(&self) -> bool {
        self.reader.has_publisher()
    }
}

impl RawOutbox<'_> {
    /// The topic's declaration.
    pub fn topic(&self) -> &'static TopicDecl {
        self.topic
    }
    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }
    /// Publishes one message given as bytes; an error if they are not one of the topic's.
    pub fn send(&mut self, bytes: &[u8]) -> Result<(), BusError> {
        self.writer.send(&self.service, bytes)
    }
    /// Connects readers that appeared since the last message and hands them the topic's
    /// history (call it now and then on a topic that publishes rarely).
    pub fn update_connections(&self) -> Result<(), BusError> {
        self.writer.update_connections()
    }
    /// The id of its publisher, once it has one (a slice topic's is made by its first
    /// message): the origin its messages carry ([`RawMessage::publisher`]).
    pub fn publisher_id(&self) -> Option<u128> {
        self.writer.id()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topics::{Shape, TOPICS};

    #[test]
    fn every_declared_topic_has_a_layout_of_its_shape() {
        for t in TOPICS {
            let l =
                layout(t).unwrap_or_else(|| panic!("{} has no type in each_topic_type", t.pattern));
            assert_eq!(
                matches!(l, Layout::Slice(_)),
                t.shape == Shape::Slice,
                "{}",
                t.pattern
            );
        }
        assert_eq!(Layout::Fixed(144).check(144), Some(0));
        assert_eq!(Layout::Fixed(144).check(143), None);
        assert_eq!(Layout::Slice(8).check(8 + 24), Some(3));
        assert_eq!(Layout::Slice(8).check(8 + 20), None);
        assert_eq!(Layout::Slice(8).check(4), None);
    }

    /// Bytes written by a raw publisher arrive as the same bytes at a raw subscriber, and as
    /// the same value at a typed one; bytes of the wrong size are refused, naming the topic.
    #[test]
    fn raw_messages_round_trip_exactly() {
        let ns = format!("busraw{}", std::process::id());
        let _cleanup = crate::tests::Cleanup(ns.clone());
        let bus = Bus::open(&ns, "probe").unwrap();
        let typed = bus.subscriber::<State>().unwrap();
        let live = bus.topic("state").unwrap().unwrap();
        let raw_in = bus.raw_subscriber(&live).unwrap();
        let mut out = bus.raw_publisher(&crate::topics::STATE, None).unwrap();
        let s = State {
            seq: 7,
            sent_ns: 123,
            dof: 4,
            joints: [0.5, -1.0, 2.0, f64::NAN, 0.0, 0.0, 0.0, 0.0],
            ..Default::default()
        };
        let bytes = bytemuck::bytes_of(&s).to_vec();
        out.send(&bytes).unwrap();
        let got = raw_in.next().unwrap().unwrap();
        assert_eq!(got.bytes, bytes);
        assert_eq!(got.sent_ns, Some(123));
        assert_eq!(
            Some(got.publisher),
            out.publisher_id(),
            "the message names its publisher"
        );
        let t = typed.next().unwrap().unwrap();
        assert_eq!(
            bytemuck::bytes_of(&t),
            &bytes[..],
            "NaN included, bit for bit"
        );
        let err = out.send(&bytes[1..]).unwrap_err().to_string();
        assert!(
            err.contains("topic `state`") && err.contains("skillfield::State/2"),
            "{err}"
        );

        // A slice topic: header and values; a skill's topic made by its first message.
        let mut resp = bus
            .raw_publisher(&crate::topics::RESPONSE, Some("probe"))
            .unwrap();
        let h = ResponseHeader {
            seq: 3,
            sent_ns: 9,
            content: Content {
                seq: 1,
                origin: 5,
                units: 3,
                carried: true.into(),
            },
            ..Default::default()
        };
        let mut sample = bytemuck::bytes_of(&h).to_vec();
        let units = [
            Unit {
                index: 0,
                value: 1.0,
            },
            Unit {
                index: 2,
                value: 0.25,
            },
        ];
        sample.extend_from_slice(bytemuck::cast_slice(&units));
        resp.send(&sample[..sample.len() - 2]).unwrap_err();
        let mut too_many = sample.clone();
        too_many.extend_from_slice(bytemuck::cast_slice(&units));
        assert!(
            resp.send(&too_many).is_err(),
            "four units for a field of three"
        );
        resp.send(&sample).unwrap();
        let live = bus.topic("skills/probe/response").unwrap().unwrap();
        let r_in = bus.raw_subscriber(&live).unwrap();
        resp.send(&sample).unwrap();
        assert_eq!(r_in.next().unwrap().unwrap().bytes, sample);
        assert!(r_in.has_publisher());
    }
}
