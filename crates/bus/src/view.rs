//! The arbiter's status and the launcher's report as typed documents (serde): what
//! `status --json` and `skill list --json` print, what the text views are printed from, and
//! the JSON a recorder or a viewer shows.

use crate::{ProcessKind, ProcessState, ProcessStatus, SkillState, Status, SystemInfo, name_str};
use serde::Serialize;

/// The running system as the arbiter reports it.
#[derive(Debug, Clone, Serialize)]
pub struct StatusView {
    /// The namespace.
    pub namespace: String,
    /// The arbiter.
    pub arbiter: ArbiterView,
    /// The newest simulator state the arbiter has seen; `None` if none.
    pub simulator: Option<SimulatorView>,
    /// The command being issued (rad), while there is a solution.
    pub command: Option<Vec<f64>>,
    /// The skills.
    pub skills: Vec<SkillView>,
    /// The launcher and its processes, if the system was launched.
    pub launcher: Option<LauncherView>,
    /// The robot's base frame's name (the frame of the hand and of ROS 2 targets), where the
    /// system file is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base_frame: Option<String>,
}

/// The launcher's report.
#[derive(Debug, Clone, Serialize)]
pub struct LauncherView {
    /// The system's name.
    pub system: String,
    /// The launcher's pid.
    pub pid: u32,
    /// Its processes.
    pub processes: Vec<ProcessView>,
}

/// One process of a launched system.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessView {
    /// `simulator`, `arbiter`, or the skill's name.
    pub name: String,
    /// `simulator`, `arbiter` or `skill`.
    pub kind: &'static str,
    /// `running`, `restarting`, `ended`.
    pub state: &'static str,
    /// Its pid (none while it does not run).
    pub pid: Option<u32>,
    /// Times the launcher started it again.
    pub restarts: u32,
    /// What is unsafe about it (a bridge with `insecure` and no TLS), if anything.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub warning: Option<String>,
}

/// [`ProcessView::warning`] for a bridge with [`ProcessStatus::INSECURE`].
pub const INSECURE_WARNING: &str =
    "insecure: no TLS; anyone who reaches its port can read every topic and move the arm";

impl LauncherView {
    /// The view of a launcher's report.
    pub fn new(i: &SystemInfo) -> Self {
        let count = (i.count as usize).min(i.processes.len());
        Self {
            system: name_str(&i.name),
            pid: i.launcher_pid,
            processes: i.processes[..count]
                .iter()
                .map(|p| {
                    let kind = p.kind.get();
                    ProcessView {
                        name: match kind {
                            Some(ProcessKind::Simulator) => "simulator".into(),
                            Some(ProcessKind::Arbiter) => "arbiter".into(),
                            Some(ProcessKind::Bridge) => "bridge".into(),
                            Some(ProcessKind::Ros2) => "ros2".into(),
                            _ => name_str(&p.name),
                        },
                        kind: match kind {
                            Some(ProcessKind::Simulator) => "simulator",
                            Some(ProcessKind::Arbiter) => "arbiter",
                            Some(ProcessKind::Skill) => "skill",
                            Some(ProcessKind::Bridge) => "bridge",
                            Some(ProcessKind::Ros2) => "ros2",
                            None => "unknown",
                        },
                        state: match p.state.get() {
                            Some(ProcessState::Running) => "running",
                            Some(ProcessState::Restarting) => "restarting",
                            Some(ProcessState::Ended) => "ended",
                            None => "unknown",
                        },
                        pid: (p.pid != 0).then_some(p.pid),
                        restarts: p.restarts,
                        warning: (p.flags & ProcessStatus::INSECURE != 0)
                            .then(|| INSECURE_WARNING.to_string()),
                    }
                })
                .collect(),
        }
    }
}

/// The arbiter's own state.
#[derive(Debug, Clone, Serialize)]
pub struct ArbiterView {
    /// Ticks per second.
    pub rate_hz: f32,
    /// Its motor field's stable hash (hex).
    pub field_hash: String,
    /// Whether the DNF holds a peak and commands are issued.
    pub solution: bool,
    /// Commands issued so far.
    pub commands: u64,
    /// `strict` or `weighted` (Eq. 19).
    pub regime: &'static str,
    /// Re-selections since the superposition last changed (the refinement stalled short of
    /// the highest task's target).
    pub reselections: u32,
    /// Whether it still pursues the highest task's target (see [`Status::searching`]).
    pub searching: bool,
}

/// The simulator's state.
#[derive(Debug, Clone, Serialize)]
pub struct SimulatorView {
    /// Its sequence number.
    pub seq: u64,
    /// How old it was when the status was sent (ms).
    pub age_ms: f32,
    /// The joints (rad).
    pub joints: Vec<f64>,
    /// The hand (m).
    pub hand: [f64; 3],
    /// The posture-quality sensor.
    pub quality: f64,
    /// Whether the joints move.
    pub moving: bool,
}

/// One skill as the arbiter sees it.
#[derive(Debug, Clone, Serialize)]
pub struct SkillView {
    /// Its name.
    pub name: String,
    /// The host it runs on.
    pub host: String,
    /// `active`, `idle`, `stale`, `refused` (or `unknown` from another build).
    pub state: &'static str,
    /// The same for the text views (`idle (no task)`, ...).
    #[serde(skip)]
    pub description: &'static str,
    /// Priority `a_k` (Eq. 19).
    pub priority: f32,
    /// Responses per second.
    pub rate_hz: f32,
    /// Age of its newest response (ms); `None` before the first.
    pub age_ms: Option<f32>,
    /// The task error it reports (task-field units).
    pub task_error: f32,
    /// Its motor field's stable hash (hex).
    pub field_hash: String,
    /// Its local model is not ready yet (it has just started): the refinement waits for it.
    pub model_pending: bool,
}

fn state_key(s: Option<SkillState>) -> &'static str {
    match s {
        Some(SkillState::Active) => "active",
        Some(SkillState::Idle) => "idle",
        Some(SkillState::Stale) => "stale",
        Some(SkillState::Refused) => "refused",
        None => "unknown",
    }
}

impl StatusView {
    /// The view of one status message (and the launcher's report, if there is one).
    pub fn new(namespace: &str, st: &Status, launcher: Option<&SystemInfo>) -> Self {
        let dof = (st.dof as usize).min(st.command.len());
        let count = (st.skill_count as usize).min(st.skills.len());
        Self {
            namespace: namespace.to_string(),
            arbiter: ArbiterView {
                rate_hz: st.rate_hz,
                field_hash: format!("{:016x}", st.field_hash),
                solution: st.has_solution.get(),
                commands: st.commands,
                regime: if st.weighted.get() {
                    "weighted"
                } else {
                    "strict"
                },
                reselections: st.reselections,
                searching: st.searching.get(),
            },
            simulator: (st.state_age_ms >= 0.0).then(|| SimulatorView {
                seq: st.state.seq,
                age_ms: st.state_age_ms,
                joints: st.state.joints[..dof].to_vec(),
                hand: st.state.hand,
                quality: st.state.quality,
                moving: st.state.moving.get(),
            }),
            command: st.has_solution.get().then(|| st.command[..dof].to_vec()),
            skills: st.skills[..count]
                .iter()
                .map(|k| SkillView {
                    name: name_str(&k.name),
                    host: name_str(&k.host),
                    state: state_key(k.state.get()),
                    description: describe(k.state.get()),
                    priority: k.priority,
                    rate_hz: k.rate_hz,
                    age_ms: k.age_ms.is_finite().then_some(k.age_ms),
                    task_error: k.task_error,
                    field_hash: format!("{:016x}", k.field_hash),
                    model_pending: k.model_pending.get(),
                })
                .collect(),
            launcher: launcher.map(LauncherView::new),
            base_frame: None,
        }
    }

    /// The skill named `name`, if listed.
    pub fn skill(&self, name: &str) -> Option<&SkillView> {
        self.skills.iter().find(|s| s.name == name)
    }
}

/// How the text views name a skill's state.
pub fn describe(state: Option<SkillState>) -> &'static str {
    state.map_or("? (unknown state code)", SkillState::describe)
}
