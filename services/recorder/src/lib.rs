//! Recording, replay and a live view of a running system, in the robotics ecosystem's formats:
//! MCAP files (ROS 2's default bag format; Foxglove and Lichtblick open them) and the Foxglove
//! WebSocket protocol.
//!
//! - [`record`]: every topic of a namespace (or those named) into an MCAP file.
//! - [`view`]: the same channels live over WebSocket on localhost.
//! - [`replay`]: a recording's bus messages published back onto a namespace.
//!
//! Both [`record`] and [`view`] write two kinds of channel ([`channels`]):
//! - the raw bus messages, `/bus/<service>`, exactly as they travelled (message encoding
//!   [`RAW_ENCODING`], schema name = the message type with its version, schema data a JSON
//!   description of the byte layout), which [`replay`] publishes back;
//! - channels a viewer understands: the arm (`FrameTransforms`, a `SceneUpdate`), joints,
//!   command, hand error and rates as JSON with a JSON schema, the DNF input and output and
//!   each skill's response as `RawImage` max projections, the skill table and the status.
//!
//! Link poses come from the robot file, as ROS's robot_state_publisher computes them from
//! joint states: this process evaluates the robot's kinematics for drawing only; skills and
//! the arbiter never do. The recorder and the viewer only subscribe (iceoryx2's publishers
//! overwrite a slow reader's oldest sample rather than wait), so they never slow the control
//! loop, and their death changes nothing in the system.

pub mod channels;
mod image;
mod replay;
mod tap;

pub use replay::{ReplayArgs, ReplayReport, replay};
pub use tap::{RecordArgs, RecordReport, TapArgs, ViewArgs, record, view};

/// Message encoding of the raw bus channels.
pub const RAW_ENCODING: &str = "skillfield-bus";
/// Schema encoding of the raw bus channels: JSON describing the byte layout.
pub const RAW_SCHEMA_ENCODING: &str = "skillfield-bus-layout";
/// Topic prefix of the raw bus channels (`/bus/state`, `/bus/skills/reach/response`).
pub const RAW_PREFIX: &str = "/bus/";
