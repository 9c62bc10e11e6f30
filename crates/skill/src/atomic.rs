//! Atomic file writes: write a temporary file beside the target, sync it, then rename it over
//! the target. A failed or interrupted write leaves the target as it was and no partial file.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes `path` atomically with `write`, which gets a buffered writer.
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    // `File::create`'s mode: read-write for all, less the umask.
    write_atomic_mode(path, 0o666, write)
}

/// [`write_atomic`] of a file created with permission bits `mode` (less the umask): `0o600`
/// for a secret such as a private key, which is never readable by others, not even while
/// it is written.
pub fn write_atomic_mode(
    path: &Path,
    mode: u32,
    write: impl FnOnce(&mut BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let tmp = temp_path(path);
    let result = (|| {
        // A left-over temporary file (of a crashed run with this pid) would keep its own
        // mode: it goes first, and the new one is created, never reused.
        let _ = std::fs::remove_file(&tmp);
        let f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(mode)
            .open(&tmp)?;
        let mut w = BufWriter::new(f);
        write(&mut w)?;
        w.flush()?;
        w.get_ref().sync_all()?;
        drop(w);
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
