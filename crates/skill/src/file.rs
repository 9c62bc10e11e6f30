//! Skill files: the one place that encodes skills (bincode 2, serde).
//!
//! Layout (all integers little-endian):
//!
//! | bytes | what |
//! |---|---|
//! | 8 | magic `SKILLFLD` |
//! | 4 | format version ([`FORMAT_VERSION`]) |
//! | 8 | payload length in bytes |
//! | 4 | CRC-32 of the payload |
//! | n | payload: the bincode (standard config) encoding of the payload struct (`Payload` in this module) |
//!
//! Files are written atomically (temporary file, then rename). Reading checks, in order: the
//! magic, the version (a newer one is refused, naming both), the length (truncation), the
//! checksum (corruption), the decoding, and the consistency of the decoded skill (field-spec
//! hashes, weight shape and range).

use crate::atomic::write_atomic;
use crate::error::FileError;
use crate::{Skill, SkillMeta};
use serde::{Deserialize, Serialize};
use skillfield_population::FieldSpec;
use skillfield_sigmapi::{Layout, NetworkOptions, SigmaPi, Weights};
use std::io::{Seek, SeekFrom, Write};
use std::path::Path;

/// The magic number at the start of every skill file.
pub const MAGIC: [u8; 8] = *b"SKILLFLD";
/// The format version this build writes and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;
const HEADER: usize = 8 + 4 + 8 + 4;

/// What a skill file holds (decoding side; [`PayloadRef`] is the same layout, borrowed).
#[derive(Deserialize)]
struct Payload {
    meta: SkillMeta,
    fields: Vec<FieldSpec>,
    /// [`FieldSpec::stable_hash`] of each field at the time of writing.
    field_hashes: Vec<u64>,
    row_field: u64,
    rows: u64,
    cols: u64,
    indptr: Vec<u64>,
    indices: Vec<u32>,
    data: Vec<f32>,
}

/// [`Payload`] borrowed from a skill, so writing copies no weights. serde encodes a slice
/// exactly as a `Vec`.
#[derive(Serialize)]
struct PayloadRef<'a> {
    meta: &'a SkillMeta,
    fields: &'a [FieldSpec],
    field_hashes: Vec<u64>,
    row_field: u64,
    rows: u64,
    cols: u64,
    indptr: Vec<u64>,
    indices: &'a [u32],
    data: &'a [f32],
}

impl<'a> PayloadRef<'a> {
    fn of(skill: &'a Skill) -> Self {
        let w = skill.net.weights();
        let (rows, cols) = w.shape();
        Self {
            meta: &skill.meta,
            fields: skill.net.fields(),
            field_hashes: skill
                .net
                .fields()
                .iter()
                .map(FieldSpec::stable_hash)
                .collect(),
            row_field: skill.net.options().row_field as u64,
            rows: rows as u64,
            cols: cols as u64,
            indptr: w.indptr().raw_storage().iter().map(|&p| p as u64).collect(),
            indices: w.indices(),
            data: w.data(),
        }
    }
}

/// A writer that counts and checksums what passes through it.
struct Checksummed<W> {
    inner: W,
    crc: crc32fast::Hasher,
    len: u64,
}

impl<W: Write> Write for Checksummed<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.crc.update(&buf[..n]);
        self.len += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Writes a skill file to `w`: a header with placeholders, the payload streamed through a
/// checksum, then the real length and checksum over the placeholders.
fn write_to<W: Write + Seek>(skill: &Skill, w: &mut W) -> std::io::Result<u64> {
    let start = w.stream_position()?;
    w.write_all(&MAGIC)?;
    w.write_all(&FORMAT_VERSION.to_le_bytes())?;
    w.write_all(&[0u8; 12])?;
    let mut body = Checksummed {
        inner: &mut *w,
        crc: crc32fast::Hasher::new(),
        len: 0,
    };
    bincode::serde::encode_into_std_write(PayloadRef::of(skill), &mut body, config())
        .map_err(std::io::Error::other)?;
    let (len, crc) = (body.len, body.crc.finalize());
    w.seek(SeekFrom::Start(start + 12))?;
    w.write_all(&len.to_le_bytes())?;
    w.write_all(&crc.to_le_bytes())?;
    w.seek(SeekFrom::Start(start + HEADER as u64 + len))?;
    Ok(HEADER as u64 + len)
}

/// Encodes `skill` into the bytes of a skill file.
pub fn to_bytes(skill: &Skill) -> Vec<u8> {
    let mut cur = std::io::Cursor::new(Vec::new());
    write_to(skill, &mut cur).expect("writing into memory cannot fail");
    cur.into_inner()
}

/// Writes `skill` to `path` atomically; returns the file size in bytes.
pub fn save(skill: &Skill, path: &Path) -> Result<u64, FileError> {
    let mut size = 0;
    write_atomic(path, |w| {
        size = write_to(skill, w)?;
        Ok(())
    })
    .map_err(|source| FileError::Write {
        file: path.display().to_string(),
        source,
    })?;
    Ok(size)
}

/// Reads a skill file.
pub fn load(path: &Path) -> Result<Skill, FileError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| FileError::Read {
        file: file.clone(),
        source,
    })?;
    from_bytes(&bytes, &file)
}

/// Decodes the bytes of a skill file; `file` names it in errors.
pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Skill, FileError> {
    let file = file.to_string();
    if bytes.len() < 8 || bytes[..8] != MAGIC {
        return Err(FileError::NotASkillFile { file });
    }
    if bytes.len() < HEADER {
        return Err(FileError::Truncated {
            file,
            expected: HEADER as u64,
            got: bytes.len() as u64,
        });
    }
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().expect("4 bytes"));
    let version = u32_at(8);
    if version > FORMAT_VERSION {
        return Err(FileError::NewerVersion {
            file,
            version,
            supported: FORMAT_VERSION,
        });
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let stored = u32_at(20);
    let body = &bytes[HEADER..];
    if body.len() as u64 != len {
        return Err(FileError::Truncated {
            file,
            expected: len,
            got: body.len() as u64,
        });
    }
    let found = crc32fast::hash(body);
    if found != stored {
        return Err(FileError::Checksum {
            file,
            stored,
            found,
        });
    }
    let invalid = |message: String| FileError::Invalid {
        file: file.clone(),
        message,
    };
    let (p, used): (Payload, usize) =
        bincode::serde::decode_from_slice(body, config()).map_err(|e| invalid(e.to_string()))?;
    if used != body.len() {
        return Err(invalid(format!(
            "{} trailing bytes after the payload",
            body.len() - used
        )));
    }
    if p.field_hashes.len() != p.fields.len() {
        return Err(invalid("one field hash per field expected".into()));
    }
    for (f, &h) in p.fields.iter().zip(&p.field_hashes) {
        if f.stable_hash() != h {
            return Err(invalid(format!(
                "field `{}` hashes to {:016x}, the file says {h:016x}",
                f.name(),
                f.stable_hash()
            )));
        }
    }
    let indptr: Vec<usize> = p.indptr.iter().map(|&x| x as usize).collect();
    let weights = Weights::try_new(
        (p.rows as usize, p.cols as usize),
        indptr,
        p.indices,
        p.data,
    )
    .map_err(|(_, _, _, e)| invalid(format!("weight matrix: {e}")))?;
    let options = NetworkOptions {
        row_field: p.row_field as usize,
        layout: Layout::RowsOnly,
        threads: 0,
    };
    let net =
        SigmaPi::from_weights(p.fields, options, weights).map_err(|e| invalid(e.to_string()))?;
    if net.field_index(&p.meta.motor).is_none() {
        return Err(invalid(format!(
            "motor field `{}` is not a field",
            p.meta.motor
        )));
    }
    Ok(Skill { meta: p.meta, net })
}
