//! ROS 2 over zenoh: the running system as a ROS 2 (Jazzy) node on rmw_zenoh's wire format,
//! with no ROS installed.
//!
//! - [`cdr`] and [`msgs`]: a small CDR writer and reader for exactly the messages used
//!   (`JointState`, `String`, `PointStamped`, `Float64MultiArray`).
//! - [`rmw`]: rmw_zenoh's key expressions, RIHS01 type hashes, attachment and liveliness
//!   tokens (Jazzy).
//! - [`run`] (`skillfield ros2`): the adapter; [`body`]: a ROS 2 robot as the body.

mod adapter;
pub mod body;
pub mod cdr;
pub mod msgs;
pub mod rmw;

pub use adapter::{
    Args, Counters, Origin, TaskMsg, domain_id, parse_task, run, topics, zenoh_config,
};
