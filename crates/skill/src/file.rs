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
//! | n | payload: the bincode (standard config) encoding of [`Payload`] |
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
use std::io::Write;
use std::path::Path;

/// The magic number at the start of every skill file.
pub const MAGIC: [u8; 8] = *b"SKILLFLD";
/// The format version this build writes and the newest it reads.
pub const FORMAT_VERSION: u32 = 1;
const HEADER: usize = 8 + 4 + 8 + 4;

/// What a skill file holds.
#[derive(Serialize, Deserialize)]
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

fn config() -> bincode::config::Configuration {
    bincode::config::standard()
}

/// Encodes `skill` into the bytes of a skill file.
pub fn to_bytes(skill: &Skill) -> Vec<u8> {
    let w = skill.net.weights();
    let (rows, cols) = w.shape();
    let payload = Payload {
        meta: skill.meta.clone(),
        fields: skill.net.fields().to_vec(),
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
        indices: w.indices().to_vec(),
        data: w.data().to_vec(),
    };
    let body = bincode::serde::encode_to_vec(&payload, config())
        .expect("encoding plain data into a Vec cannot fail");
    let mut out = Vec::with_capacity(HEADER + body.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&body).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

/// Writes `skill` to `path` atomically; returns the file size in bytes.
pub fn save(skill: &Skill, path: &Path) -> Result<u64, FileError> {
    let bytes = to_bytes(skill);
    write_atomic(path, |w| w.write_all(&bytes)).map_err(|source| FileError::Write {
        file: path.display().to_string(),
        source,
    })?;
    Ok(bytes.len() as u64)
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
