//! The bridge's frame around a bus message on the network: a magic word, the sending host's
//! name (as it declares itself; the bridge goes by the key's host segment instead, which over
//! TLS is the certificate's), the message type with its version, then the message's bytes
//! ([`skillfield_bus::raw`]).
//!
//! `SFB1` | host length (u8) | host | type length (u8) | type | message

use skillfield_bus::raw::layout;
use skillfield_bus::topics::TopicDecl;

const MAGIC: &[u8; 4] = b"SFB1";

/// A decoded frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// The sending host's name.
    pub host: &'a str,
    /// The message type with its version.
    pub type_name: &'a str,
    /// The message's bytes.
    pub payload: &'a [u8],
}

/// Why a frame was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Not a bridge frame (or cut before its header ends).
    #[error("not a skillfield bridge frame ({0} bytes)")]
    NotAFrame(usize),
    /// Another message type or version than this build's for the topic.
    #[error("type {got}, this build has {expected}")]
    Type {
        /// What the frame says.
        got: String,
        /// This build's type for the topic.
        expected: &'static str,
    },
    /// A size the type's layout does not allow.
    #[error("{got} bytes, a {type_name} has {expected}")]
    Size {
        /// Bytes of the message.
        got: usize,
        /// The type.
        type_name: &'static str,
        /// What its layout needs.
        expected: String,
    },
    /// A float that is NaN or infinite, or a field's units that are not ascending, inside
    /// the field and non-zero: what and where (e.g. `joints[2] is NaN`, or the unit).
    #[error("a bad value: {0}")]
    NotFinite(String),
}

/// Splits `n` bytes off the front of `b`.
fn take(b: &[u8], n: usize) -> Option<(&[u8], &[u8])> {
    (b.len() >= n).then(|| b.split_at(n))
}

/// A short string field: its length byte, then its bytes.
fn field(b: &[u8]) -> Option<(&str, &[u8])> {
    let (len, rest) = take(b, 1)?;
    let (s, rest) = take(rest, len[0] as usize)?;
    Some((std::str::from_utf8(s).ok()?, rest))
}

/// `s` cut to at most 255 bytes on a character boundary.
fn short(s: &str) -> &str {
    let mut end = s.len().min(255);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

impl<'a> Frame<'a> {
    /// The frame of `payload` (a message of `type_name`) sent by `host`.
    pub fn encode(host: &str, type_name: &str, payload: &[u8]) -> Vec<u8> {
        let (host, type_name) = (short(host), short(type_name));
        let mut out = Vec::with_capacity(6 + host.len() + type_name.len() + payload.len());
        out.extend_from_slice(MAGIC);
        out.push(host.len() as u8);
        out.extend_from_slice(host.as_bytes());
        out.push(type_name.len() as u8);
        out.extend_from_slice(type_name.as_bytes());
        out.extend_from_slice(payload);
        out
    }

    /// Parses a frame without checking it against a topic.
    pub fn parse(b: &'a [u8]) -> Result<Self, FrameError> {
        let bad = || FrameError::NotAFrame(b.len());
        let (magic, rest) = take(b, 4).ok_or_else(bad)?;
        if magic != MAGIC {
            return Err(bad());
        }
        let (host, rest) = field(rest).ok_or_else(bad)?;
        let (type_name, payload) = field(rest).ok_or_else(bad)?;
        Ok(Self {
            host,
            type_name,
            payload,
        })
    }

    /// Parses a frame for topic `decl` and checks it: this build's type, the type's size,
    /// finite floats.
    pub fn decode(b: &'a [u8], decl: &TopicDecl) -> Result<Self, FrameError> {
        let f = Self::parse(b)?;
        if f.type_name != decl.type_name {
            return Err(FrameError::Type {
                got: f.type_name.to_string(),
                expected: decl.type_name,
            });
        }
        let l = layout(decl).ok_or(FrameError::NotAFrame(b.len()))?;
        if l.check(f.payload.len()).is_none() {
            return Err(FrameError::Size {
                got: f.payload.len(),
                type_name: decl.type_name,
                expected: l.describe(),
            });
        }
        crate::check_values(decl, f.payload).map_err(FrameError::NotFinite)?;
        Ok(f)
    }

    /// The host a frame says it comes from, for a log line ("unknown" if it is no frame).
    pub fn peer_of(b: &[u8]) -> String {
        Frame::parse(b).map_or_else(|_| "unknown (not a frame)".into(), |f| f.host.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skillfield_bus::topics::{RESPONSE, STATE};
    use skillfield_bus::{ResponseHeader, State};

    #[test]
    fn frames_round_trip_and_bad_ones_are_refused_saying_why() {
        let s = State {
            seq: 4,
            dof: 4,
            ..Default::default()
        };
        let bytes = bytemuck::bytes_of(&s);
        let f = Frame::encode("hostB", STATE.type_name, bytes);
        let d = Frame::decode(&f, &STATE).unwrap();
        assert_eq!(
            (d.host, d.type_name, d.payload),
            ("hostB", STATE.type_name, bytes)
        );
        // Another type, another size, a NaN, garbage, a cut header.
        let other = Frame::encode("hostB", "skillfield::State/1", bytes);
        assert!(matches!(
            Frame::decode(&other, &STATE),
            Err(FrameError::Type { .. })
        ));
        let cut = Frame::encode("hostB", STATE.type_name, &bytes[..100]);
        let e = Frame::decode(&cut, &STATE).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("100 bytes, a skillfield::State/2 has {} bytes", bytes.len())
        );
        let nan = State {
            joints: [f64::NAN; 8],
            ..s
        };
        let f = Frame::encode("hostB", STATE.type_name, bytemuck::bytes_of(&nan));
        assert_eq!(
            Frame::decode(&f, &STATE).unwrap_err().to_string(),
            "a bad value: joints[0] is NaN"
        );
        assert_eq!(
            Frame::decode(b"garbage", &STATE),
            Err(FrameError::NotAFrame(7))
        );
        assert_eq!(
            Frame::decode(b"SFB1\x09ho", &STATE),
            Err(FrameError::NotAFrame(7))
        );
        assert_eq!(Frame::peer_of(b"xx"), "unknown (not a frame)");
        // A response: header plus units; an infinite value, a unit outside the field and
        // units out of order are refused.
        let mut h = ResponseHeader::default();
        h.content.units = 4;
        h.content.carried = true.into();
        let unit = |index, value| skillfield_bus::Unit { index, value };
        let framed_with = |h: &ResponseHeader, units: &[skillfield_bus::Unit]| {
            let mut r = bytemuck::bytes_of(h).to_vec();
            r.extend_from_slice(bytemuck::cast_slice(units));
            Frame::encode("hostB", RESPONSE.type_name, &r)
        };
        let framed = |units: &[skillfield_bus::Unit]| framed_with(&h, units);
        assert!(Frame::decode(&framed(&[unit(0, 0.5), unit(3, 1.0)]), &RESPONSE).is_ok());
        for (bad, why) in [
            (
                [unit(0, 0.5), unit(1, f32::INFINITY)],
                "units: unit 1 has the value inf, not a finite non-zero activation",
            ),
            (
                [unit(0, 0.5), unit(4, 1.0)],
                "units: unit 4 is outside the field of 4 units",
            ),
            (
                [unit(2, 0.5), unit(1, 1.0)],
                "units: unit 1 follows unit 2: the units must ascend",
            ),
        ] {
            assert_eq!(
                Frame::decode(&framed(&bad), &RESPONSE),
                Err(FrameError::NotFinite(why.into()))
            );
        }
        let mut inf = h;
        inf.jacobian[1][2] = f32::NEG_INFINITY;
        assert_eq!(
            Frame::decode(&framed_with(&inf, &[unit(0, 0.5)]), &RESPONSE),
            Err(FrameError::NotFinite("jacobian[1][2] is -inf".into()))
        );
    }
}
