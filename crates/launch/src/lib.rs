//! Starting and supervising a system's processes.
//!
//! - [`ProcessSpec`]: what one process runs (simulator, arbiter, a skill, the bridge) and its
//!   command line, built in one place for the launcher and for `skill start`: every process
//!   is the `skillfield` binary ([`skillfield_exe`]) running `service NAME` (or `bridge`).
//! - [`Backoff`] and [`RestartPolicy`]: when a process that ended is started again, a pure
//!   state machine.
//! - [`Launcher`]: one system per namespace, its processes supervised (restarts, logs, the
//!   simulator resuming from the last state, the arbiter's tasks restored), and skills added
//!   and stopped at run time on request ([`request_start`], [`request_stop`]), supervised like
//!   the system's own.
//! - [`terminate`]: SIGTERM, a grace period, SIGKILL, reaped.
//! - [`resolve_skills`]: every skill of a system with its trained file, trained (babbling the
//!   robot) where it is missing and cached.

mod cache;
mod exe;
pub mod init;
mod policy;
mod request;
mod spec;
mod supervisor;
mod terminate;

pub use cache::{
    Progress, babble_dataset, ensure_skill, ensure_skill_in, grid_posture, no_progress,
    resolve_skills, train_to_file,
};
pub use exe::skillfield_exe;
pub use policy::{Backoff, Decision, RestartPolicy};
pub use request::{Started, launcher_info, request_start, request_stop};
pub use spec::ProcessSpec;
pub use supervisor::{Launcher, MAX_RESTARTS, RESTART_WINDOW, cache_dir, log_path};
pub use terminate::{sigterm, terminate};
