//! CDR (OMG CDR version 1, little-endian, as ROS 2's rmw_zenoh sends it): a writer and a
//! reader for exactly what the adapter's messages hold: signed and unsigned 32-bit integers,
//! 64-bit floats, strings, and sequences of strings and floats.
//!
//! A message starts with the 4-byte encapsulation header `00 01 00 00` (CDR_LE, no options);
//! every value is aligned to its size counted from the end of that header; a string is a
//! `u32` length that counts its terminating NUL, the bytes and the NUL; a sequence is a `u32`
//! count and its elements.

/// The encapsulation header of a little-endian CDR message.
pub const HEADER_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why a CDR message could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// Shorter than the encapsulation header.
    #[error("{len} bytes: shorter than the 4-byte CDR header")]
    NoHeader {
        /// The message's length.
        len: usize,
    },
    /// Not little-endian CDR (`00 01 ...`).
    #[error("encapsulation {0:02x?}: only little-endian CDR (00 01) is read")]
    Encapsulation([u8; 2]),
    /// The message ends inside a value.
    #[error("`{what}`: needs {need} bytes at offset {at}, the message has {len}")]
    Truncated {
        /// The value being read.
        what: &'static str,
        /// Its offset (after the header).
        at: usize,
        /// Bytes it needs.
        need: usize,
        /// Bytes after the header.
        len: usize,
    },
    /// A string without its terminating NUL, with a NUL inside, of length 0, or not UTF-8.
    #[error("`{what}`: {why}")]
    BadString {
        /// The value being read.
        what: &'static str,
        /// What is wrong.
        why: &'static str,
    },
    /// Bytes left after the message (more than the alignment padding).
    #[error("{0} bytes after the end of the message")]
    Trailing(usize),
    /// The padding after the message is not zero.
    #[error("padding after the end of the message is {0:?}, not zero")]
    Padding(Vec<u8>),
}

/// Writes one CDR message.
#[derive(Debug, Clone)]
pub struct Writer {
    buf: Vec<u8>,
}

impl Default for Writer {
    fn default() -> Self {
        Self::new()
    }
}

impl Writer {
    /// A message with its header and nothing else yet.
    pub fn new() -> Self {
        let mut buf = Vec::with_capacity(256);
        buf.extend_from_slice(&HEADER_LE);
        Self { buf }
    }

    /// Pads with zeros to a multiple of `n` counted after the header.
    fn align(&mut self, n: usize) {
        let off = self.buf.len() - HEADER_LE.len();
        let pad = (n - off % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// A `u32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `i32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `f64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A string (its length counts the NUL written after it).
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A sequence of strings.
    pub fn strings<S: AsRef<str>>(&mut self, v: &[S]) {
        self.u32(v.len() as u32);
        for s in v {
            self.string(s.as_ref());
        }
    }

    /// A sequence of `f64`.
    pub fn f64s(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
    }

    /// The message's bytes.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one CDR message.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    body: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// A reader of `bytes`, after checking its header.
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        if bytes.len() < HEADER_LE.len() {
            return Err(CdrError::NoHeader { len: bytes.len() });
        }
        if bytes[..2] != HEADER_LE[..2] {
            return Err(CdrError::Encapsulation([bytes[0], bytes[1]]));
        }
        Ok(Self {
            body: &bytes[HEADER_LE.len()..],
            at: 0,
        })
    }

    /// `n` bytes at the next multiple of `align`.
    fn take(&mut self, what: &'static str, align: usize, n: usize) -> Result<&'a [u8], CdrError> {
        let start = self.at.div_ceil(align) * align;
        let end = start.checked_add(n).filter(|&e| e <= self.body.len());
        let Some(end) = end else {
            return Err(CdrError::Truncated {
                what,
                at: start,
                need: n,
                len: self.body.len(),
            });
        };
        self.at = end;
        Ok(&self.body[start..end])
    }

    /// A `u32`.
    pub fn u32(&mut self, what: &'static str) -> Result<u32, CdrError> {
        let b = self.take(what, 4, 4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// An `i32`.
    pub fn i32(&mut self, what: &'static str) -> Result<i32, CdrError> {
        Ok(self.u32(what)? as i32)
    }

    /// An `f64`.
    pub fn f64(&mut self, what: &'static str) -> Result<f64, CdrError> {
        let b = self.take(what, 8, 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }

    /// A string.
    pub fn string(&mut self, what: &'static str) -> Result<String, CdrError> {
        let n = self.u32(what)? as usize;
        if n == 0 {
            return Err(CdrError::BadString {
                what,
                why: "length 0 (a string counts its terminating NUL)",
            });
        }
        let b = self.take(what, 1, n)?;
        let (text, nul) = b.split_at(n - 1);
        if nul != [0] {
            return Err(CdrError::BadString {
                what,
                why: "no terminating NUL",
            });
        }
        if text.contains(&0) {
            return Err(CdrError::BadString {
                what,
                why: "a NUL before its end",
            });
        }
        String::from_utf8(text.to_vec()).map_err(|_| CdrError::BadString {
            what,
            why: "not UTF-8",
        })
    }

    /// A sequence count, checked against the bytes left (each element takes at least
    /// `min_size` bytes), so a corrupt count never allocates much.
    fn count(&mut self, what: &'static str, min_size: usize) -> Result<usize, CdrError> {
        let n = self.u32(what)? as usize;
        let left = self.body.len() - self.at;
        if n.saturating_mul(min_size) > left {
            return Err(CdrError::Truncated {
                what,
                at: self.at,
                need: n.saturating_mul(min_size),
                len: self.body.len(),
            });
        }
        Ok(n)
    }

    /// A sequence of strings.
    pub fn strings(&mut self, what: &'static str) -> Result<Vec<String>, CdrError> {
        let n = self.count(what, 5)?;
        (0..n).map(|_| self.string(what)).collect()
    }

    /// A sequence of `f64`.
    pub fn f64s(&mut self, what: &'static str) -> Result<Vec<f64>, CdrError> {
        let n = self.count(what, 8)?;
        (0..n).map(|_| self.f64(what)).collect()
    }

    /// Checks that nothing but alignment padding (at most 3 zero bytes) follows. (Padding
    /// inside the message is skipped unread, as CDR readers do.)
    pub fn finish(self) -> Result<(), CdrError> {
        let rest = &self.body[self.at..];
        if rest.len() > 3 {
            return Err(CdrError::Trailing(rest.len()));
        }
        if rest.iter().any(|b| *b != 0) {
            return Err(CdrError::Padding(rest.to_vec()));
        }
        Ok(())
    }
}
