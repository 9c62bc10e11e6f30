//! Rust errors as the exceptions of `skillfield.errors`.

use pyo3::prelude::*;

/// Which exception class of `skillfield.errors` an error raises.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Kind {
    /// `NotRunningError`: nothing answers in the namespace.
    NotRunning,
    /// `InvalidInputError` (also a `ValueError`): bad input, named.
    Invalid,
    /// `RefusedError`: the system refused.
    Refused,
    /// `TimeoutError` of the package (also the builtin `TimeoutError`).
    Timeout,
    /// `FailedError`: a process ended before it joined.
    Failed,
    /// `SkillfieldError`: anything else (the bus, a file system error).
    Other,
}

impl Kind {
    fn class(self) -> &'static str {
        match self {
            Kind::NotRunning => "NotRunningError",
            Kind::Invalid => "InvalidInputError",
            Kind::Refused => "RefusedError",
            Kind::Timeout => "TimeoutError",
            Kind::Failed => "FailedError",
            Kind::Other => "SkillfieldError",
        }
    }
}

/// The exception of `kind` with `message`.
pub(crate) fn raise(kind: Kind, message: String) -> PyErr {
    Python::attach(|py| {
        let class = py
            .import("skillfield.errors")
            .and_then(|m| m.getattr(kind.class()));
        match class.and_then(|c| c.call1((message,))) {
            Ok(e) => PyErr::from_value(e),
            Err(e) => e,
        }
    })
}

/// A client error as its exception, with the message the CLI prints (`{:#}`: with its
/// causes).
pub(crate) fn client(e: skillfield_client::Error) -> PyErr {
    use skillfield_bus::BusError;
    use skillfield_client::Error as E;
    let kind = match &e {
        E::NotRunning(_) => Kind::NotRunning,
        E::Invalid(_) | E::File(_) | E::Row(_) => Kind::Invalid,
        E::Refused(_) | E::Lock(_) => Kind::Refused,
        E::Timeout(_) => Kind::Timeout,
        E::Failed(_) => Kind::Failed,
        E::Bus(BusError::BadName(_) | BusError::BadNamespace(_)) => Kind::Invalid,
        E::Bus(_) | E::Launch(_) | E::Io { .. } => Kind::Other,
    };
    raise(kind, format!("{:#}", anyhow::Error::from(e)))
}

/// A bus error as its exception (a bad name or namespace is bad input).
pub(crate) fn bus(e: skillfield_bus::BusError) -> PyErr {
    use skillfield_bus::BusError;
    let kind = match &e {
        BusError::BadName(_) | BusError::BadNamespace(_) => Kind::Invalid,
        _ => Kind::Other,
    };
    raise(kind, e.to_string())
}

/// An error of the libraries (`anyhow`, with its causes) as an exception of `kind`.
pub(crate) fn any(kind: Kind, e: impl Into<anyhow::Error>) -> PyErr {
    raise(kind, format!("{:#}", e.into()))
}

/// Bad input named by `message`.
pub(crate) fn invalid(message: impl Into<String>) -> PyErr {
    raise(Kind::Invalid, message.into())
}
