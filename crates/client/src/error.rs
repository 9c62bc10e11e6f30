//! What can go wrong talking to a running system.

use skillfield_bus::BusError;

/// An error of the client: the message is the one the CLI prints.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Nothing answers in the namespace (no arbiter, or no simulator behind it).
    #[error("{0}")]
    NotRunning(String),
    /// Bad input: an unknown task field, a value outside its field, a bad name or option.
    #[error("{0}")]
    Invalid(String),
    /// The system refused: the arbiter refused a skill, the launcher a request.
    #[error("{0}")]
    Refused(String),
    /// Something did not happen in time (a skill that did not join, a stop not taken).
    #[error("{0}")]
    Timeout(String),
    /// A skill process ended before it joined.
    #[error("{0}")]
    Failed(String),
    /// The result rows (reading or writing a results file).
    #[error(transparent)]
    Row(#[from] crate::RowError),
    /// A skill file could not be read.
    #[error(transparent)]
    File(#[from] skillfield_skill::FileError),
    /// Another command holds a lock this one needs (e.g. a start of the same skill).
    #[error(transparent)]
    Lock(#[from] skillfield_bus::process::LockError),
    /// The bus (iceoryx2) failed.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// Starting or asking the launcher failed (its message, with context).
    #[error(transparent)]
    Launch(#[from] anyhow::Error),
    /// A file could not be read or written (or a process not started); the reason is the
    /// source.
    #[error("{path}")]
    Io {
        /// The file.
        path: String,
        /// What failed.
        source: std::io::Error,
    },
}

/// The client's results.
pub type Result<T, E = Error> = std::result::Result<T, E>;
