//! What one process of a system runs, and its command line.

use crate::exe::skillfield_exe;
use anyhow::Result;
use skillfield_bus::ProcessKind;
use skillfield_bus::process::ProcessId;
use skillfield_system::{BridgeSection, Ros2Section};
use std::ffi::OsString;
use std::process::{Command, Stdio};

/// One process: its kind and its configuration.
#[derive(Debug, Clone, PartialEq)]
pub enum ProcessSpec {
    /// The simulator (`skillfield service simulator`).
    Simulator(skillfield_simulator::Config),
    /// The arbiter of a system file (`skillfield service arbiter`).
    Arbiter(skillfield_arbiter::Process),
    /// A skill (`skillfield service skill`).
    Skill(skillfield_skill_service::Config),
    /// The bridge to other hosts (`skillfield bridge`).
    Bridge(BridgeSection),
    /// The ROS 2 adapter (`skillfield ros2`) of a system file.
    Ros2 {
        /// Its section.
        section: Ros2Section,
        /// The system file (the adapter reads the robot from it).
        system: std::path::PathBuf,
    },
}

impl ProcessSpec {
    /// Which kind of process it is.
    pub fn kind(&self) -> ProcessKind {
        match self {
            ProcessSpec::Simulator(_) => ProcessKind::Simulator,
            ProcessSpec::Arbiter(_) => ProcessKind::Arbiter,
            ProcessSpec::Skill(_) => ProcessKind::Skill,
            ProcessSpec::Bridge(_) => ProcessKind::Bridge,
            ProcessSpec::Ros2 { .. } => ProcessKind::Ros2,
        }
    }

    /// The arguments of `skillfield` that run it in `namespace`.
    pub fn args(&self, namespace: &str) -> Vec<OsString> {
        let mut a: Vec<OsString> = match self {
            ProcessSpec::Bridge(_) => vec!["bridge".into()],
            ProcessSpec::Ros2 { .. } => vec!["ros2".into()],
            ProcessSpec::Simulator(_) => vec!["service".into(), "simulator".into()],
            ProcessSpec::Arbiter(_) => vec!["service".into(), "arbiter".into()],
            ProcessSpec::Skill(_) => vec!["service".into(), "skill".into()],
        };
        a.extend(["--namespace".into(), namespace.into()]);
        match self {
            ProcessSpec::Simulator(cfg) => a.extend(cfg.to_args()),
            ProcessSpec::Arbiter(p) => a.extend(p.to_args()),
            ProcessSpec::Skill(cfg) => a.extend(cfg.to_args()),
            ProcessSpec::Bridge(b) => a.extend(b.to_args()),
            ProcessSpec::Ros2 { section, system } => {
                a.extend(["--system".into(), system.clone().into()]);
                a.extend(section.to_args());
            }
        }
        a
    }

    /// Its command: the `skillfield` binary with [`ProcessSpec::args`], told its launcher
    /// (it stops when that process is gone), stdin closed.
    pub fn command(&self, namespace: &str, launcher: Option<ProcessId>) -> Result<Command> {
        let mut c = Command::new(skillfield_exe()?);
        c.args(self.args(namespace)).stdin(Stdio::null());
        if let Some(l) = launcher {
            c.arg("--launcher").arg(l.to_string());
        }
        Ok(c)
    }
}
