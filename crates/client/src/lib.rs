//! The running system from a program: what the CLI, the tests and, later, the Python package
//! and the ROS 2 adapter share.
//!
//! - [`Client`]: one connection to the system of a namespace: its status, its tasks, starting
//!   and stopping skills (through the launcher where one runs).
//! - [`Reacher`]: pursuing targets through the system with [`ReachOptions`], one [`ReachRow`]
//!   per target.
//! - [`ReachRow`]: the result of pursuing one target, defined once: `reach` writes it (one CSV
//!   row per target), `margins` and the demo read it back, and a program gets it as a value
//!   (serde: a map from the CSV's column names to numbers and the status).

mod client;
mod error;
mod reach;
mod row;
mod skills;
mod stats;

pub use client::{Client, check_task, status_skills};
pub use error::{Error, Result};
pub use reach::{ReachOptions, Reacher, summary};
pub use row::{ReachRow, ReachStatus, RowError, read_csv, write_csv};
pub use skills::{SkillStart, StartedSkill, Supervisor};
pub use stats::{mean, quantile};
