//! Fields on the wire: a field travels as its non-zero [`Unit`]s, and only when its content
//! changed (or a reader needs it); the messages in between carry the header alone and name
//! the content that is still current ([`Content`]).
//!
//! [`FieldEncoder`] is the publisher's side (a [`crate::SliceOutbox`] holds one), and
//! [`FieldCopy`] the reader's: it keeps the last content it was sent and says whether a
//! message changed it. The encoding is lossless: every non-zero activation travels with its
//! exact `f32` value, so a reader's copy equals the publisher's field bit for bit.

use crate::messages::{Content, Unit};
use std::time::{Duration, Instant};

/// The longest a publisher goes without sending its content: a reader that missed it (a
/// bridge's remote reader, a replay started mid-way) has it again within this time.
pub const KEYFRAME: Duration = Duration::from_secs(1);

/// Why a field on the wire was not taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    /// A unit index at or past the field's size.
    #[error("unit {index} is outside the field of {units} units")]
    Outside {
        /// The index.
        index: u32,
        /// The field's units.
        units: u32,
    },
    /// Indices not strictly ascending.
    #[error("unit {index} follows unit {after}: the units must ascend")]
    Order {
        /// The index.
        index: u32,
        /// The index before it.
        after: u32,
    },
    /// A value that is zero, negative zero, infinite or NaN.
    #[error("unit {index} has the value {value}, not a finite non-zero activation")]
    Value {
        /// The index.
        index: u32,
        /// The value.
        value: f32,
    },
    /// More units than the field has.
    #[error("{got} units for a field of {units}")]
    TooMany {
        /// Units sent.
        got: usize,
        /// The field's units.
        units: u32,
    },
}

/// Checks the units of a field of `units` units: ascending, inside, finite and non-zero.
pub fn check_units(units: u32, payload: &[Unit]) -> Result<(), FieldError> {
    if payload.len() > units as usize {
        return Err(FieldError::TooMany {
            got: payload.len(),
            units,
        });
    }
    let mut after = None;
    for u in payload {
        if u.index >= units {
            return Err(FieldError::Outside {
                index: u.index,
                units,
            });
        }
        if let Some(a) = after
            && u.index <= a
        {
            return Err(FieldError::Order {
                index: u.index,
                after: a,
            });
        }
        if !u.value.is_finite() || u.value == 0.0 {
            return Err(FieldError::Value {
                index: u.index,
                value: u.value,
            });
        }
        after = Some(u.index);
    }
    Ok(())
}

/// Appends the non-zero units of a dense field to `out`.
pub fn sparse_into(field: &[f32], out: &mut Vec<Unit>) {
    out.extend(
        field
            .iter()
            .enumerate()
            .filter(|(_, v)| **v != 0.0)
            .map(|(i, &value)| Unit {
                index: i as u32,
                value,
            }),
    );
}

/// Writes `payload` into the dense field `out` (every other unit zero).
pub fn dense_into(payload: &[Unit], out: &mut [f32]) {
    out.fill(0.0);
    for u in payload {
        if let Some(v) = out.get_mut(u.index as usize) {
            *v = u.value;
        }
    }
}

/// The publisher's side: the current content, its count, and when it must be sent again.
#[derive(Debug, Clone)]
pub struct FieldEncoder {
    units: u32,
    origin: u64,
    seq: u64,
    current: Vec<Unit>,
    next: Vec<Unit>,
    /// The content changed since it was last carried.
    dirty: bool,
    last_carried: Option<Instant>,
}

impl FieldEncoder {
    /// A field of `units` units with no content yet, counted under this process's
    /// incarnation.
    pub fn new(units: usize) -> Self {
        Self {
            units: u32::try_from(units).unwrap_or(u32::MAX),
            origin: crate::incarnation(),
            seq: 0,
            current: Vec::new(),
            next: Vec::new(),
            dirty: false,
            last_carried: None,
        }
    }

    /// Units of the field.
    pub fn units(&self) -> usize {
        self.units as usize
    }

    /// Takes the dense field `field` as the content; true if it differs from the current one
    /// (then it gets the next count).
    pub fn set_dense(&mut self, field: &[f32]) -> bool {
        self.next.clear();
        sparse_into(field, &mut self.next);
        self.take_next()
    }

    /// Takes the non-zero units `units` (ascending) as the content; true if it differs.
    pub fn set_units(&mut self, units: impl IntoIterator<Item = Unit>) -> bool {
        self.next.clear();
        self.next
            .extend(units.into_iter().filter(|u| u.value != 0.0));
        self.take_next()
    }

    fn take_next(&mut self) -> bool {
        // Bitwise: a value that changed by any amount is a change.
        let same = self.seq > 0
            && bytemuck::cast_slice::<Unit, u8>(&self.next)
                == bytemuck::cast_slice::<Unit, u8>(&self.current);
        if same {
            return false;
        }
        std::mem::swap(&mut self.current, &mut self.next);
        self.seq += 1;
        self.dirty = true;
        true
    }

    /// The payload of a message with `content`: the current units if it carries them, else
    /// none.
    pub fn payload(&self, content: &Content) -> &[Unit] {
        if content.carried.get() {
            &self.current
        } else {
            &[]
        }
    }

    /// What the next message says: it carries the content ([`FieldEncoder::payload`]) if it
    /// changed since it was last carried, if a reader `joined` since the last message, or if
    /// [`KEYFRAME`] has passed; else the header goes alone.
    pub fn next_message(&mut self, joined: bool, now: Instant) -> Content {
        let carry = self.seq > 0
            && (self.dirty
                || joined
                || self
                    .last_carried
                    .is_none_or(|t| now.duration_since(t) >= KEYFRAME));
        if carry {
            self.dirty = false;
            self.last_carried = Some(now);
        }
        Content {
            seq: self.seq,
            origin: self.origin,
            units: self.units,
            carried: carry.into(),
        }
    }
}

/// What a message did to a [`FieldCopy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Update {
    /// It carried a content other than the one held.
    Changed,
    /// The content held is still current.
    Unchanged,
    /// It names a content this copy was never sent (it connected after it, or the message
    /// holds no field yet): nothing is held.
    Unknown,
}

/// The reader's side: the last content a publisher sent.
#[derive(Debug, Clone, Default)]
pub struct FieldCopy {
    key: Option<(u64, u64)>,
    units: Vec<Unit>,
}

impl FieldCopy {
    /// Nothing held.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes one message's content and payload. A carried content is checked
    /// ([`check_units`]) before it replaces the one held; on an error nothing changes. A
    /// message naming another content without carrying it leaves nothing held.
    pub fn apply(&mut self, c: &Content, payload: &[Unit]) -> Result<Update, FieldError> {
        let key = (c.origin, c.seq);
        if c.seq == 0 || !c.carried.get() && self.key != Some(key) {
            // Another content than the one held, not carried: hold none.
            self.clear();
            return Ok(Update::Unknown);
        }
        if !c.carried.get() {
            return Ok(Update::Unchanged);
        }
        check_units(c.units, payload)?;
        if self.key == Some(key) {
            return Ok(Update::Unchanged);
        }
        self.key = Some(key);
        self.units.clear();
        self.units.extend_from_slice(payload);
        Ok(Update::Changed)
    }

    /// The content held (its non-zero units), if any.
    pub fn units(&self) -> Option<&[Unit]> {
        self.key.map(|_| self.units.as_slice())
    }

    /// Forgets the content held.
    fn clear(&mut self) {
        self.key = None;
        self.units.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn content_of(e: &mut FieldEncoder, joined: bool, now: Instant) -> (Content, Vec<Unit>) {
        let c = e.next_message(joined, now);
        (c, e.payload(&c).to_vec())
    }

    #[test]
    fn a_field_travels_when_it_changes_and_is_equal_on_arrival() {
        let t0 = Instant::now();
        let mut enc = FieldEncoder::new(6);
        let mut copy = FieldCopy::new();
        let (c, p) = content_of(&mut enc, true, t0);
        assert_eq!(c.seq, 0, "no content before the first field");
        assert_eq!(copy.apply(&c, &p), Ok(Update::Unknown));
        let field = [0.0, 0.5, 0.0, 1e-30, -0.0, 0.25];
        assert!(enc.set_dense(&field));
        let (c, p) = content_of(&mut enc, false, t0);
        assert!(c.carried.get());
        assert_eq!(p.len(), 3, "negative zero is zero");
        assert_eq!(copy.apply(&c, &p), Ok(Update::Changed));
        let mut back = [9.0; 6];
        dense_into(copy.units().unwrap(), &mut back);
        assert_eq!(back.map(f32::to_bits), field.map(|v| (v + 0.0).to_bits()));
        // The same field again: the header alone.
        assert!(!enc.set_dense(&field));
        let (c, p) = content_of(&mut enc, false, t0 + Duration::from_millis(10));
        assert!(!c.carried.get() && p.is_empty());
        assert_eq!(copy.apply(&c, &p), Ok(Update::Unchanged));
        // Any change of a value is a change.
        let mut f2 = field;
        f2[5] = f32::from_bits(field[5].to_bits() + 1);
        assert!(enc.set_dense(&f2));
        let (c, p) = content_of(&mut enc, false, t0 + Duration::from_millis(20));
        assert_eq!((c.seq, c.carried.get()), (2, true));
        assert_eq!(copy.apply(&c, &p), Ok(Update::Changed));
    }

    #[test]
    fn a_reader_that_joins_or_missed_it_gets_the_content_again() {
        let t0 = Instant::now();
        let mut enc = FieldEncoder::new(4);
        enc.set_dense(&[1.0, 0.0, 0.0, 2.0]);
        assert!(enc.next_message(false, t0).carried.get());
        assert!(!enc.next_message(false, t0).carried.get());
        // A reader connects: the next message carries it.
        assert!(enc.next_message(true, t0).carried.get());
        assert!(!enc.next_message(false, t0).carried.get());
        // A late reader holding nothing sees an unknown content until the keyframe.
        let mut late = FieldCopy::new();
        let (c, p) = content_of(&mut enc, false, t0 + KEYFRAME / 2);
        assert_eq!(late.apply(&c, &p), Ok(Update::Unknown));
        assert!(late.units().is_none());
        let (c, p) = content_of(&mut enc, false, t0 + KEYFRAME);
        assert!(c.carried.get());
        assert_eq!(late.apply(&c, &p), Ok(Update::Changed));
    }

    #[test]
    fn another_publisher_with_the_same_count_is_another_content() {
        let mut a = FieldEncoder::new(2);
        let mut b = FieldEncoder::new(2);
        b.origin = a.origin + 1;
        a.set_dense(&[1.0, 0.0]);
        b.set_dense(&[0.0, 1.0]);
        let t = Instant::now();
        let mut copy = FieldCopy::new();
        let (c, p) = content_of(&mut a, false, t);
        copy.apply(&c, &p).unwrap();
        let (mut c, _) = content_of(&mut b, false, t);
        c.carried = false.into();
        assert_eq!(copy.apply(&c, &[]), Ok(Update::Unknown));
    }

    #[test]
    fn bad_units_are_refused_and_change_nothing() {
        let u = |index, value| Unit { index, value };
        let c = Content {
            seq: 1,
            origin: 7,
            units: 4,
            carried: true.into(),
        };
        let mut copy = FieldCopy::new();
        assert!(matches!(
            copy.apply(&c, &[u(4, 1.0)]),
            Err(FieldError::Outside { index: 4, .. })
        ));
        assert!(matches!(
            copy.apply(&c, &[u(2, 1.0), u(2, 1.0)]),
            Err(FieldError::Order { .. })
        ));
        assert!(matches!(
            copy.apply(&c, &[u(1, f32::NAN)]),
            Err(FieldError::Value { .. })
        ));
        assert!(matches!(
            copy.apply(&c, &[u(1, 0.0)]),
            Err(FieldError::Value { .. })
        ));
        assert!(copy.units().is_none());
        assert_eq!(copy.apply(&c, &[u(0, 1.0), u(3, 0.5)]), Ok(Update::Changed));
    }
}
