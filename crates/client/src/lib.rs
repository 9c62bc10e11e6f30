//! The running system from a program: what the CLI's `reach` and, later, the Python package
//! and the ROS 2 adapter share.
//!
//! [`ReachRow`] is the result of pursuing one target, defined once: `reach` writes it (one CSV
//! row per target), `margins` and the demo read it back, and a program gets it as a value
//! (serde: a map from the CSV's column names to numbers and the status).

mod row;

pub use row::{ReachRow, ReachStatus, RowError, read_csv, write_csv};
