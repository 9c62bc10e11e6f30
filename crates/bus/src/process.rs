//! Process bookkeeping of a namespace, shared by the launcher and the services: which process holds which role
//! of a namespace (a lock file per role, so a second launcher, arbiter or simulator is refused),
//! and whether the launcher that started a process still lives (so nothing outlives it).

use std::io::{Read, Seek, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A process, told apart from a later one with the same pid by its start time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessId {
    /// Its pid.
    pub pid: u32,
    /// Its start time (clock ticks since boot, `/proc/<pid>/stat` field 22).
    pub start: u64,
}

/// A process's state letter and start time from one read of `/proc/<pid>/stat`; `None` if it
/// does not exist.
fn stat(pid: u32) -> Option<(char, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command (which may hold spaces) in parentheses.
    let mut rest = stat.rsplit_once(')')?.1.split_whitespace();
    let state = rest.next()?.chars().next()?;
    Some((state, rest.nth(18)?.parse().ok()?))
}

impl ProcessId {
    /// This process.
    pub fn this() -> Self {
        let pid = std::process::id();
        Self {
            pid,
            start: stat(pid).map_or(0, |s| s.1),
        }
    }

    /// Whether the process still runs (a zombie counts as gone).
    pub fn alive(&self) -> bool {
        stat(self.pid).is_some_and(|(state, start)| state != 'Z' && start == self.start)
    }
}

/// Whether a process with this pid runs (a zombie counts as gone), whichever process it is:
/// for a child just started, whose start time is not known.
pub fn pid_runs(pid: u32) -> bool {
    stat(pid).is_some_and(|(state, _)| state != 'Z')
}

impl std::fmt::Display for ProcessId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}", self.pid, self.start)
    }
}

impl std::str::FromStr for ProcessId {
    type Err = String;
    /// `PID:START` as [`ProcessId`]'s `Display` writes it.
    fn from_str(s: &str) -> Result<Self, String> {
        let (p, t) = s
            .split_once(':')
            .ok_or_else(|| format!("`{s}`: expected PID:START"))?;
        Ok(Self {
            pid: p.parse().map_err(|_| format!("`{s}`: bad pid"))?,
            start: t.parse().map_err(|_| format!("`{s}`: bad start time"))?,
        })
    }
}

/// Watches the launcher of this process: [`LauncherWatch::gone`] turns true within
/// [`LauncherWatch::PERIOD`] of its death, however it died (kill -9 included).
#[derive(Debug)]
pub struct LauncherWatch {
    launcher: Option<ProcessId>,
    next: Instant,
}

impl LauncherWatch {
    /// How often the launcher is looked at.
    pub const PERIOD: Duration = Duration::from_millis(100);

    /// Watches `launcher` (`None`: a process started by hand, which watches nobody).
    pub fn new(launcher: Option<ProcessId>) -> Self {
        Self {
            launcher,
            next: Instant::now(),
        }
    }

    /// True once the launcher is gone (looked at every [`Self::PERIOD`]).
    pub fn gone(&mut self, now: Instant) -> bool {
        let Some(l) = self.launcher else {
            return false;
        };
        if now < self.next {
            return false;
        }
        self.next = now + Self::PERIOD;
        !l.alive()
    }
}

/// Runs the calling thread (and the threads it starts afterwards) under `SCHED_FIFO` at
/// `priority` (1 to 99); fails where the process may not (it needs root or `CAP_SYS_NICE`).
#[allow(unsafe_code)] // one libc call that reads a valid, initialised argument
pub fn set_realtime(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `sched_setscheduler` only reads `param`, which lives for the call; pid 0 is the
    // calling thread.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Lowers the calling thread's (and the threads it starts afterwards) scheduling priority by
/// `increment` nice steps: observers (a recorder, a viewer) leave the CPU to the control loop
/// when both want it. Lowering needs no privilege; a failure only leaves the priority as it was.
#[allow(unsafe_code)] // one libc call with integer arguments
pub fn yield_to_control(increment: i32) {
    // SAFETY: `setpriority` takes integers only; `who` 0 is the calling thread on Linux.
    let current = unsafe { libc::getpriority(libc::PRIO_PROCESS, 0) };
    // SAFETY: as above.
    let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, (current + increment).min(19)) };
    if r != 0 {
        tracing::debug!(error = %std::io::Error::last_os_error(), "could not lower the priority");
    }
}

/// [`set_realtime`] if `priority` is given, with one warning line where it is not allowed
/// (the process then runs with normal scheduling). `who` names the process in the log.
pub fn realtime_or_warn(priority: Option<i32>, who: &str) {
    let Some(p) = priority else { return };
    match set_realtime(p) {
        Ok(()) => tracing::info!(priority = p, "{who}: real-time scheduling (SCHED_FIFO)"),
        Err(e) => tracing::warn!(
            "{who}: SCHED_FIFO priority {p} refused ({e}; it needs root or CAP_SYS_NICE): running with normal scheduling"
        ),
    }
}

/// The path of [`runtime_dir`], not created.
fn runtime_dir_path() -> PathBuf {
    match std::env::var_os("XDG_RUNTIME_DIR") {
        Some(d) if !d.is_empty() => PathBuf::from(d).join("skillfield"),
        _ => std::env::temp_dir().join(format!("skillfield-{}", nix::unistd::getuid().as_raw())),
    }
}

/// Where skillfield keeps its per-user run-time files (lock files): `$XDG_RUNTIME_DIR/skillfield`
/// or `<tmp>/skillfield-<uid>`, created readable and writable by the user only.
pub fn runtime_dir() -> std::io::Result<PathBuf> {
    let uid = nix::unistd::getuid().as_raw();
    let dir = runtime_dir_path();
    std::fs::create_dir_all(&dir)?;
    let meta = std::fs::metadata(&dir)?;
    if meta.uid() != uid {
        return Err(std::io::Error::new(
            std::io::ErrorKind::PermissionDenied,
            format!(
                "{} is owned by uid {}, not by this user ({uid})",
                dir.display(),
                meta.uid()
            ),
        ));
    }
    if meta.permissions().mode() & 0o077 != 0 {
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700))?;
    }
    Ok(dir)
}

/// Why a role of a namespace could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live process holds it.
    #[error("namespace `{namespace}` already has {} {role}: {holder}", if role.starts_with(['a', 'e', 'i', 'o', 'u']) { "an" } else { "a" })]
    Held {
        /// The namespace.
        namespace: String,
        /// The role (`launcher`, `arbiter`, `simulator`).
        role: String,
        /// What the holder wrote: its pid and what it runs.
        holder: String,
    },
    /// The lock file could not be used.
    #[error("{file}: cannot use the lock file")]
    Io {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
}

/// One role of one namespace, held for the life of this value: a locked file
/// `<runtime_dir>/<namespace>.<role>.lock` (mode 0600) that says who holds it. The kernel
/// releases the lock when the process dies, so a dead holder never blocks the next one; a
/// clean drop removes the file.
#[derive(Debug)]
pub struct RoleLock {
    path: PathBuf,
    file: std::fs::File,
}

impl RoleLock {
    /// Takes role `role` of `namespace`, writing `about` (what this process runs) into the
    /// lock; refused while another live process holds it.
    pub fn acquire(namespace: &str, role: &str, about: &str) -> Result<Self, LockError> {
        let io = |path: &Path| {
            let file = path.display().to_string();
            move |source| LockError::Io { file, source }
        };
        let dir = runtime_dir().map_err(io(&runtime_dir_path()))?;
        let path = dir.join(format!("{namespace}.{role}.lock"));
        loop {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .mode(0o600)
                .open(&path)
                .map_err(io(&path))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let mut holder = String::new();
                    let _ = file.read_to_string(&mut holder);
                    let holder = holder.trim();
                    return Err(LockError::Held {
                        namespace: namespace.to_string(),
                        role: role.to_string(),
                        holder: if holder.is_empty() {
                            "a process that is starting".to_string()
                        } else {
                            holder.to_string()
                        },
                    });
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io(&path)(e)),
            }
            // The previous holder may have removed the file between our open and our lock:
            // then we hold a lock on a file nobody else can find. Try again.
            let same = std::fs::metadata(&path)
                .ok()
                .zip(file.metadata().ok())
                .is_some_and(|(a, b)| a.ino() == b.ino() && a.dev() == b.dev());
            if !same {
                continue;
            }
            file.set_len(0).map_err(io(&path))?;
            file.rewind().map_err(io(&path))?;
            writeln!(file, "pid {} ({about})", std::process::id()).map_err(io(&path))?;
            file.flush().map_err(io(&path))?;
            return Ok(Self { path, file });
        }
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for RoleLock {
    fn drop(&mut self) {
        // Remove the file while still holding the lock, so a newcomer either finds no file
        // or a file it can lock (see `acquire`).
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_role_is_held_once_and_freed_on_drop() {
        let ns = format!("locktest{}", std::process::id());
        let a = RoleLock::acquire(&ns, "arbiter", "system `s`").unwrap();
        let mode = std::fs::metadata(a.path()).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        let e = RoleLock::acquire(&ns, "arbiter", "another").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains(&ns)
                && msg.contains("arbiter")
                && msg.contains(&format!("pid {}", std::process::id()))
                && msg.contains("system `s`"),
            "{msg}"
        );
        let _sim = RoleLock::acquire(&ns, "simulator", "s").unwrap();
        let path = a.path().to_path_buf();
        drop(a);
        assert!(!path.exists(), "a clean stop leaves no file");
        let _again = RoleLock::acquire(&ns, "arbiter", "again").unwrap();
    }

    #[test]
    fn real_time_priorities_out_of_range_are_refused() {
        // 0 and 100 are not SCHED_FIFO priorities whatever the privileges.
        assert!(set_realtime(0).is_err());
        assert!(set_realtime(100).is_err());
    }

    #[test]
    fn this_process_is_alive_and_a_made_up_one_is_not() {
        let me = ProcessId::this();
        assert!(me.alive());
        assert_eq!(me.to_string().parse::<ProcessId>().unwrap(), me);
        let other = ProcessId {
            start: me.start + 1,
            ..me
        };
        assert!(!other.alive(), "same pid, another start time");
        assert!(pid_runs(me.pid), "by its pid alone");
        assert!(!pid_runs(u32::MAX), "no such pid");
        let mut w = LauncherWatch::new(Some(other));
        assert!(w.gone(Instant::now()));
        let mut w = LauncherWatch::new(None);
        assert!(!w.gone(Instant::now()));
        assert!("12".parse::<ProcessId>().is_err());
    }
}
