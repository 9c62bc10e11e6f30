//! Skill files: the one place that encodes skills (bincode 2, serde, and the weights as raw
//! little-endian arrays).
//!
//! Layout (all integers little-endian):
//!
//! | bytes | what |
//! |---|---|
//! | 8 | magic `SKILLFLD` |
//! | 4 | format version ([`FORMAT_VERSION`]) |
//! | 8 | payload length in bytes |
//! | 4 | CRC-32 of the payload |
//! | n | payload |
//!
//! The payload of version 2: the lengths `head`, `rows`, `cols`, `nnz` (4 x u64), then `head`
//! bytes of the bincode (standard config) encoding of the description (`Head` in this module:
//! meta, fields, their hashes, the row field), then the weights' CSR arrays as they are in
//! memory: `indptr` (`rows + 1` x u64), `indices` (`nnz` x u32), `data` (`nnz` x f32). A
//! reader reads the arrays straight into the network's buffers (version 1, still read, encoded
//! them with bincode's variable-length integers one by one: 145 ms of a skill start's 210 ms
//! for the 46 MB iCub reach skill).
//!
//! Version 3 holds a skill kept as its samples (`storage = "samples"`): the lengths `head` and
//! `values` (2 x u64), `head` bytes of the same description, then the samples as `values` x
//! f32, row-major (a sample's values of field 0, then of field 1). A skill kept as weights is
//! still written as version 2.
//!
//! Files are written atomically (temporary file, then rename). Reading checks, in order: the
//! magic, the version (a newer one is refused, naming both), the length (truncation), the
//! checksum (corruption), the decoding, and the consistency of the decoded skill (field-spec
//! hashes, weight shape and range).

use crate::atomic::write_atomic;
use crate::error::FileError;
use crate::{Network, Skill, SkillMeta};
use serde::{Deserialize, Serialize};
use skillfield_population::FieldSpec;
use skillfield_sigmapi::{Layout, NetworkOptions, SampleNet, SigmaPi, Weights};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

/// The magic number at the start of every skill file.
pub const MAGIC: [u8; 8] = *b"SKILLFLD";
/// The newest format version this build reads (and writes, for a skill kept as its samples;
/// one kept as weights is written as version 2).
pub const FORMAT_VERSION: u32 = 3;
const HEADER: usize = 8 + 4 + 8 + 4;

/// What a version-1 skill file holds.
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

/// The description of a version-2 payload (decoding side; [`HeadRef`] is the same, borrowed).
#[derive(Deserialize)]
struct Head {
    meta: SkillMeta,
    fields: Vec<FieldSpec>,
    /// [`FieldSpec::stable_hash`] of each field at the time of writing.
    field_hashes: Vec<u64>,
    row_field: u64,
}

/// [`Head`] borrowed from a skill.
#[derive(Serialize)]
struct HeadRef<'a> {
    meta: &'a SkillMeta,
    fields: &'a [FieldSpec],
    field_hashes: Vec<u64>,
    row_field: u64,
}

impl<'a> HeadRef<'a> {
    fn of(skill: &'a Skill) -> Self {
        Self {
            meta: &skill.meta,
            fields: skill.net.fields(),
            field_hashes: skill
                .net
                .fields()
                .iter()
                .map(FieldSpec::stable_hash)
                .collect(),
            row_field: skill
                .net
                .weights()
                .map_or(0, |n| n.options().row_field as u64),
        }
    }
}

/// The little-endian bytes of `v`.
fn le_bytes<T: bytemuck::Pod>(v: &[T], swap: impl Fn(T) -> T) -> std::borrow::Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        std::borrow::Cow::Borrowed(bytemuck::cast_slice(v))
    } else {
        let swapped: Vec<T> = v.iter().map(|&x| swap(x)).collect();
        std::borrow::Cow::Owned(bytemuck::cast_slice(&swapped).to_vec())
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
    let version: u32 = match skill.net {
        Network::Weights(_) => 2,
        Network::Samples(_) => 3,
    };
    w.write_all(&MAGIC)?;
    w.write_all(&version.to_le_bytes())?;
    w.write_all(&[0u8; 12])?;
    let mut body = Checksummed {
        inner: &mut *w,
        crc: crc32fast::Hasher::new(),
        len: 0,
    };
    let head = bincode::serde::encode_to_vec(HeadRef::of(skill), config())
        .map_err(std::io::Error::other)?;
    match &skill.net {
        Network::Weights(net) => {
            let weights = net.weights();
            let (rows, cols) = weights.shape();
            let indptr: Vec<u64> = weights
                .indptr()
                .raw_storage()
                .iter()
                .map(|&p| p as u64)
                .collect();
            let (indices, data) = (weights.indices(), weights.data());
            for n in [head.len(), rows, cols, data.len()] {
                body.write_all(&(n as u64).to_le_bytes())?;
            }
            body.write_all(&head)?;
            body.write_all(&le_bytes(&indptr, u64::swap_bytes))?;
            body.write_all(&le_bytes(indices, u32::swap_bytes))?;
            body.write_all(&le_bytes(data, |x: f32| {
                f32::from_bits(x.to_bits().swap_bytes())
            }))?;
        }
        Network::Samples(net) => {
            let values = net.values();
            for n in [head.len(), values.len()] {
                body.write_all(&(n as u64).to_le_bytes())?;
            }
            body.write_all(&head)?;
            body.write_all(&le_bytes(values, |x: f32| {
                f32::from_bits(x.to_bits().swap_bytes())
            }))?;
        }
    }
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
    let read_err = |source| FileError::Read {
        file: file.clone(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(read_err)?;
    let size = f.metadata().map_err(read_err)?.len();
    decode(&mut f, size, &file)
}

/// Decodes the bytes of a skill file; `file` names it in errors.
pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Skill, FileError> {
    decode(&mut std::io::Cursor::new(bytes), bytes.len() as u64, file)
}

/// Reads exactly `buf.len()` bytes; a short read is a truncation.
fn fill<R: Read>(r: &mut R, buf: &mut [u8], file: &str, expected: u64) -> Result<(), FileError> {
    r.read_exact(buf).map_err(|source| match source.kind() {
        std::io::ErrorKind::UnexpectedEof => FileError::Truncated {
            file: file.to_string(),
            expected,
            got: 0,
        },
        _ => FileError::Read {
            file: file.to_string(),
            source,
        },
    })
}

/// Decodes a skill file of `size` bytes from `r`.
fn decode<R: Read>(r: &mut R, size: u64, file: &str) -> Result<Skill, FileError> {
    let mut magic = [0u8; 8];
    if size < 8 || r.read_exact(&mut magic).is_err() || magic != MAGIC {
        return Err(FileError::NotASkillFile {
            file: file.to_string(),
        });
    }
    if size < HEADER as u64 {
        return Err(FileError::Truncated {
            file: file.to_string(),
            expected: HEADER as u64,
            got: size,
        });
    }
    let mut rest = [0u8; HEADER - 8];
    fill(r, &mut rest, file, HEADER as u64)?;
    let version = u32::from_le_bytes(rest[..4].try_into().expect("4 bytes"));
    if version > FORMAT_VERSION {
        return Err(FileError::NewerVersion {
            file: file.to_string(),
            version,
            supported: FORMAT_VERSION,
        });
    }
    let len = u64::from_le_bytes(rest[4..12].try_into().expect("8 bytes"));
    let stored = u32::from_le_bytes(rest[12..16].try_into().expect("4 bytes"));
    let got = size - HEADER as u64;
    if got != len {
        return Err(FileError::Truncated {
            file: file.to_string(),
            expected: len,
            got,
        });
    }
    if version <= 1 {
        let mut body = vec![0u8; len as usize];
        fill(r, &mut body, file, len)?;
        return decode_v1(&body, stored, file);
    }
    if version == 3 {
        return decode_v3(r, len, stored, file);
    }
    decode_v2(r, len, stored, file)
}

/// The `N` sizes (`u64`) that begin a payload of `len` bytes, added to `crc`.
fn read_sizes<R: Read, const N: usize>(
    r: &mut R,
    len: u64,
    file: &str,
    crc: &mut crc32fast::Hasher,
) -> Result<[u64; N], FileError> {
    let mut bytes = vec![0u8; 8 * N];
    if len < bytes.len() as u64 {
        return Err(FileError::Invalid {
            file: file.to_string(),
            message: format!("a payload of {len} bytes has no sizes"),
        });
    }
    fill(r, &mut bytes, file, len)?;
    crc.update(&bytes);
    let mut n = [0u64; N];
    for (v, c) in n.iter_mut().zip(bytes.chunks_exact(8)) {
        *v = u64::from_le_bytes(c.try_into().expect("8 bytes"));
    }
    Ok(n)
}

/// Sizes (`what`) that do not add up to the payload's `len` bytes, refused before anything is
/// allocated from them. Such sizes are damage the checksum would name: the rest is read and
/// the checksum checked first.
fn sizes_do_not_add_up<R: Read>(
    r: &mut R,
    mut crc: crc32fast::Hasher,
    stored: u32,
    file: &str,
    len: u64,
    what: &str,
) -> FileError {
    let mut body = Vec::new();
    if let Err(source) = r.read_to_end(&mut body) {
        return FileError::Read {
            file: file.to_string(),
            source,
        };
    }
    crc.update(&body);
    if let Err(e) = check_crc(file, stored, crc.finalize()) {
        return e;
    }
    FileError::Invalid {
        file: file.to_string(),
        message: format!("the sizes ({what}) do not add up to the payload's {len} bytes"),
    }
}

/// Reads `bufs` in order into `crc`, then checks the checksum.
fn read_arrays<R: Read>(
    r: &mut R,
    bufs: &mut [&mut [u8]],
    len: u64,
    mut crc: crc32fast::Hasher,
    stored: u32,
    file: &str,
) -> Result<(), FileError> {
    for buf in bufs {
        fill(r, buf, file, len)?;
        crc.update(buf);
    }
    check_crc(file, stored, crc.finalize())
}

/// `f32`s read as little-endian bytes, in this machine's order.
fn f32_from_le(v: &mut [f32]) {
    if cfg!(target_endian = "big") {
        v.iter_mut()
            .for_each(|x| *x = f32::from_bits(u32::from_le(x.to_bits())));
    }
}

/// A version-3 payload of `len` bytes: a skill kept as its samples.
fn decode_v3<R: Read>(r: &mut R, len: u64, stored: u32, file: &str) -> Result<Skill, FileError> {
    let invalid = |message: String| FileError::Invalid {
        file: file.to_string(),
        message,
    };
    let mut crc = crc32fast::Hasher::new();
    let [head_len, count] = read_sizes(r, len, file, &mut crc)?;
    let total = count
        .checked_mul(4)
        .and_then(|v| v.checked_add(16))
        .and_then(|v| v.checked_add(head_len));
    if total != Some(len) {
        let what = format!("head {head_len}, {count} sample values");
        return Err(sizes_do_not_add_up(r, crc, stored, file, len, &what));
    }
    let mut head = vec![0u8; head_len as usize];
    let mut values = vec![0f32; count as usize];
    read_arrays(
        r,
        &mut [head.as_mut_slice(), bytemuck::cast_slice_mut(&mut values)],
        len,
        crc,
        stored,
        file,
    )?;
    f32_from_le(&mut values);
    let h: Head = decode_all(&head, "the description").map_err(invalid)?;
    check_fields(&h.fields, &h.field_hashes, file)?;
    let net = SampleNet::from_values(h.fields, values).map_err(|e| invalid(e.to_string()))?;
    checked_motor(h.meta, Network::Samples(net), file)
}

/// The skill, if its motor field is one of its network's fields.
fn checked_motor(meta: SkillMeta, net: Network, file: &str) -> Result<Skill, FileError> {
    if net.field_index(&meta.motor).is_none() {
        return Err(FileError::Invalid {
            file: file.to_string(),
            message: format!("motor field `{}` is not a field", meta.motor),
        });
    }
    Ok(Skill { meta, net })
}

/// The fields against the hashes the file gives them.
fn check_fields(fields: &[FieldSpec], field_hashes: &[u64], file: &str) -> Result<(), FileError> {
    let invalid = |message: String| FileError::Invalid {
        file: file.to_string(),
        message,
    };
    if field_hashes.len() != fields.len() {
        return Err(invalid("one field hash per field expected".into()));
    }
    for (f, &h) in fields.iter().zip(field_hashes) {
        if f.stable_hash() != h {
            return Err(invalid(format!(
                "field `{}` hashes to {:016x}, the file says {h:016x}",
                f.name(),
                f.stable_hash()
            )));
        }
    }
    Ok(())
}

/// A version-2 payload of `len` bytes.
fn decode_v2<R: Read>(r: &mut R, len: u64, stored: u32, file: &str) -> Result<Skill, FileError> {
    let mut crc = crc32fast::Hasher::new();
    let [head_len, rows, cols, nnz] = read_sizes(r, len, file, &mut crc)?;
    // The sizes must add up to the payload before anything is allocated from them.
    let total = [
        Some(32u64),
        Some(head_len),
        rows.checked_add(1).and_then(|r| r.checked_mul(8)),
        nnz.checked_mul(8),
    ]
    .into_iter()
    .try_fold(0u64, |a, b| b.and_then(|b| a.checked_add(b)));
    if total != Some(len) {
        let what = format!("head {head_len}, {rows} rows, {nnz} weights");
        return Err(sizes_do_not_add_up(r, crc, stored, file, len, &what));
    }
    let mut head = vec![0u8; head_len as usize];
    let mut indptr = vec![0u64; rows as usize + 1];
    let mut indices = vec![0u32; nnz as usize];
    let mut data = vec![0f32; nnz as usize];
    read_arrays(
        r,
        &mut [
            head.as_mut_slice(),
            bytemuck::cast_slice_mut(&mut indptr),
            bytemuck::cast_slice_mut(&mut indices),
            bytemuck::cast_slice_mut(&mut data),
        ],
        len,
        crc,
        stored,
        file,
    )?;
    if cfg!(target_endian = "big") {
        indptr.iter_mut().for_each(|x| *x = u64::from_le(*x));
        indices.iter_mut().for_each(|x| *x = u32::from_le(*x));
    }
    f32_from_le(&mut data);
    let h: Head = decode_all(&head, "the description").map_err(|message| FileError::Invalid {
        file: file.to_string(),
        message,
    })?;
    assemble(
        h.meta,
        h.fields,
        &h.field_hashes,
        h.row_field,
        (rows, cols),
        (indptr, indices, data),
        file,
    )
}

/// `T` from all of `bytes` (bincode); what is wrong, naming `what`.
fn decode_all<T: serde::de::DeserializeOwned>(bytes: &[u8], what: &str) -> Result<T, String> {
    let (v, used): (T, usize) =
        bincode::serde::decode_from_slice(bytes, config()).map_err(|e| e.to_string())?;
    if used != bytes.len() {
        return Err(format!(
            "{} trailing bytes after {what}",
            bytes.len() - used
        ));
    }
    Ok(v)
}

/// The payload's checksum `found` against the `stored` one.
fn check_crc(file: &str, stored: u32, found: u32) -> Result<(), FileError> {
    if found == stored {
        return Ok(());
    }
    Err(FileError::Checksum {
        file: file.to_string(),
        stored,
        found,
    })
}

/// A version-1 payload (bincode throughout).
fn decode_v1(body: &[u8], stored: u32, file: &str) -> Result<Skill, FileError> {
    check_crc(file, stored, crc32fast::hash(body))?;
    let file = file.to_string();
    let p: Payload = decode_all(body, "the payload").map_err(|message| FileError::Invalid {
        file: file.clone(),
        message,
    })?;
    assemble(
        p.meta,
        p.fields,
        &p.field_hashes,
        p.row_field,
        (p.rows, p.cols),
        (p.indptr, p.indices, p.data),
        &file,
    )
}

/// The skill of a decoded payload, checked: field hashes, the weights' shape and range, the
/// motor field.
fn assemble(
    meta: SkillMeta,
    fields: Vec<FieldSpec>,
    field_hashes: &[u64],
    row_field: u64,
    (rows, cols): (u64, u64),
    (indptr, indices, data): (Vec<u64>, Vec<u32>, Vec<f32>),
    file: &str,
) -> Result<Skill, FileError> {
    let invalid = |message: String| FileError::Invalid {
        file: file.to_string(),
        message,
    };
    check_fields(&fields, field_hashes, file)?;
    let indptr: Vec<usize> = indptr.iter().map(|&x| x as usize).collect();
    let weights = Weights::try_new((rows as usize, cols as usize), indptr, indices, data)
        .map_err(|(_, _, _, e)| invalid(format!("weight matrix: {e}")))?;
    let options = NetworkOptions {
        row_field: row_field as usize,
        layout: Layout::RowsOnly,
        threads: 0,
    };
    let net =
        SigmaPi::from_weights(fields, options, weights).map_err(|e| invalid(e.to_string()))?;
    checked_motor(meta, Network::Weights(net), file)
}
