//! The messages the processes exchange. All are plain `#[repr(C)]` data (no pointers, no
//! `Drop`), shared-memory safe, with a pinned iceoryx2 type name so that every binary agrees on
//! them (`#[type_name]`; without it the name would include the crate path).

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;
pub use skillfield_population::Relation;

/// Most joints a motor field may have (the iCub skills use 4).
pub const MAX_DOF: usize = 8;
/// Most values of one task (a field's dimensions).
pub const MAX_TASK_DIMS: usize = 8;
/// Most tasks at once.
pub const MAX_TASKS: usize = 16;
/// Most skills a namespace runs at once: every service is sized for them, the status lists
/// them all, and a skill beyond them is refused with an error naming this limit.
pub const MAX_SKILLS: usize = 16;
/// Bytes of a name (UTF-8, zero-padded).
pub const NAME_LEN: usize = 32;

/// A fixed-size, zero-padded UTF-8 name.
pub type Name = [u8; NAME_LEN];

/// Encodes `s` into a [`Name`]; `None` if it is longer than [`NAME_LEN`] bytes.
pub fn name(s: &str) -> Option<Name> {
    let b = s.as_bytes();
    if b.len() > NAME_LEN {
        return None;
    }
    let mut out = [0u8; NAME_LEN];
    out[..b.len()].copy_from_slice(b);
    Some(out)
}

/// This host's name for the skills it runs: `$SKILLFIELD_HOST` if set (two "hosts" on one
/// machine, a host known by another name), else the hostname; cut to [`NAME_LEN`] bytes.
pub fn host_name() -> Name {
    let h = std::env::var("SKILLFIELD_HOST")
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| nix::unistd::gethostname().ok()?.into_string().ok())
        .unwrap_or_else(|| "unknown".into());
    let mut end = h.len().min(NAME_LEN);
    while !h.is_char_boundary(end) {
        end -= 1;
    }
    name(&h[..end]).unwrap_or_default()
}

/// Decodes a [`Name`] (up to the first zero byte).
pub fn name_str(n: &Name) -> String {
    let end = n.iter().position(|&b| b == 0).unwrap_or(NAME_LEN);
    String::from_utf8_lossy(&n[..end]).into_owned()
}

/// A yes/no on the wire (a `u32`: 0 or 1).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct Flag(u32);

impl Flag {
    /// The flag's value (any non-zero wire value counts as yes).
    pub fn get(self) -> bool {
        self.0 != 0
    }
}

impl From<bool> for Flag {
    fn from(b: bool) -> Self {
        Self(b as u32)
    }
}

/// What a [`ResponseHeader`] carries besides the response.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct ResponseFlags(u32);

impl ResponseFlags {
    const TASK: u32 = 1;
    const MODEL: u32 = 4;
    const PENDING: u32 = 8;
    const CLIMB: u32 = 16;

    /// `task`: the skill has a task target and the response is its solution manifold;
    /// `model`: `jacobian` and `error` hold the skill's local model (for the prioritised
    /// composition of the refinement).
    pub fn new(task: bool, model: bool) -> Self {
        Self(if task { Self::TASK } else { 0 } | if model { Self::MODEL } else { 0 })
    }
    /// The skill has a task target.
    pub fn has_task(self) -> bool {
        self.0 & Self::TASK != 0
    }
    /// The header holds the skill's local model.
    pub fn has_model(self) -> bool {
        self.0 & Self::MODEL != 0
    }
    /// The same flags, saying that a local model will come but is not ready yet (a skill
    /// that has just started builds what it computes it with).
    pub fn with_model_pending(self) -> Self {
        Self(self.0 | Self::PENDING)
    }
    /// A local model will come but is not ready yet.
    pub fn model_pending(self) -> bool {
        self.0 & Self::PENDING != 0
    }
    /// The same flags, saying that the model's error is a climb toward the top of the task
    /// field, not a target to meet: the arbiter's stall test does not wait for it to vanish.
    pub fn with_climb(self) -> Self {
        Self(self.0 | Self::CLIMB)
    }
    /// The model's error is a climb (see [`ResponseFlags::with_climb`]).
    pub fn climbs(self) -> bool {
        self.0 & Self::CLIMB != 0
    }
}

/// A skill as the arbiter sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkillState {
    /// Fresh response with a task: in the superposition.
    Active,
    /// Fresh, but no task target: not in the superposition.
    Idle,
    /// No response for longer than the staleness limit.
    Stale,
    /// Its motor field does not match the arbiter's (hash): refused.
    Refused,
}

impl SkillState {
    /// How the CLI names it.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Active => "active",
            Self::Idle => "idle (no task)",
            Self::Stale => "stale",
            Self::Refused => "REFUSED (motor field mismatch)",
        }
    }
}

/// A [`SkillState`] on the wire.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct SkillStateCode(pub(crate) u32);

impl SkillStateCode {
    /// The state; `None` for a code this build does not know.
    pub fn get(self) -> Option<SkillState> {
        Some(match self.0 {
            0 => SkillState::Active,
            1 => SkillState::Idle,
            2 => SkillState::Stale,
            3 => SkillState::Refused,
            _ => return None,
        })
    }
}

impl From<SkillState> for SkillStateCode {
    fn from(s: SkillState) -> Self {
        Self(match s {
            SkillState::Active => 0,
            SkillState::Idle => 1,
            SkillState::Stale => 2,
            SkillState::Refused => 3,
        })
    }
}

/// A [`Relation`] on the wire.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct RelationCode(pub(crate) u32);

impl RelationCode {
    /// The relation; `None` for a code this build does not know.
    pub fn get(self) -> Option<Relation> {
        match self.0 {
            0 => Some(Relation::Equal),
            1 => Some(Relation::AtLeast),
            _ => None,
        }
    }
}

impl From<Relation> for RelationCode {
    fn from(r: Relation) -> Self {
        Self(match r {
            Relation::Equal => 0,
            Relation::AtLeast => 1,
        })
    }
}

impl From<Unit> for (u32, f32) {
    fn from(u: Unit) -> Self {
        (u.index, u.value)
    }
}

/// One unit of a field on the wire: its index (row-major over the field's dimensions, as
/// `FieldSpec` flattens them) and its activation. The slice topics carry a field as the units
/// whose activation is not zero, in ascending index order: a reach response (a solution
/// manifold) or a DNF peak touches a small part of the field.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::Unit/1")]
#[repr(C)]
pub struct Unit {
    /// Row-major index of the unit in its field.
    pub index: u32,
    /// Its activation (never zero on the wire).
    pub value: f32,
}

/// What a slice message says about its field's content (part of every slice header). A
/// publisher sends the content (its non-zero [`Unit`]s) when it changes, to a reader that
/// connected since, and at least once a second; in between, its messages carry the header
/// alone and say which content is still current.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct Content {
    /// Counts the changes of the content, from 1 (0: the message holds no field).
    pub seq: u64,
    /// The incarnation ([`crate::incarnation`]) of the publisher that counted `seq`.
    pub origin: u64,
    /// Units of the field.
    pub units: u32,
    /// Whether the payload holds the content; if not, it is empty and the content is the one
    /// last carried under the same `seq` and `origin`.
    pub carried: Flag,
}

/// The simulator's state, published every tick.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::State/2")]
#[repr(C)]
pub struct State {
    /// Tick counter, from 1.
    pub seq: u64,
    /// The incarnation ([`crate::incarnation`]) of the process that published it: a
    /// restarted simulator counts `seq` from 1 again under another origin.
    pub origin: u64,
    /// Simulated time since start, nanoseconds.
    pub time_ns: u64,
    /// Wall clock (CLOCK_REALTIME, ns) when published: for latency measurements.
    pub sent_ns: u64,
    /// Learned joints in use (`<= MAX_DOF`).
    pub dof: u32,
    /// Whether the joints move toward a command (else they hold still).
    pub moving: Flag,
    /// Joint angles (rad), the first `dof` are valid.
    pub joints: [f64; MAX_DOF],
    /// Hand position (m) in the root frame.
    pub hand: [f64; 3],
    /// The posture-quality sensor (1 mid-range, 0 at a limit).
    pub quality: f64,
    /// Sequence number of the last command applied (0: none yet).
    pub command_seq: u64,
    /// [`Command::origin`] of that command (0: none yet).
    pub command_origin: u64,
    /// `sent_ns` of the state that command answered (for state -> command latency).
    pub command_state_sent_ns: u64,
}

/// A joint command from the arbiter to the simulator.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::Command/2")]
#[repr(C)]
pub struct Command {
    /// Counter, from 1.
    pub seq: u64,
    /// The incarnation ([`crate::incarnation`]) of the process that published it: a
    /// restarted arbiter counts `seq` from 1 again under another origin.
    pub origin: u64,
    /// Wall clock (ns) when sent.
    pub sent_ns: u64,
    /// `sent_ns` of the newest state the arbiter had seen.
    pub state_sent_ns: u64,
    /// Joints in the command.
    pub dof: u32,
    /// Reserved.
    pub _pad: u32,
    /// Target joint angles (rad).
    pub joints: [f64; MAX_DOF],
}

/// The user header of a skill's response. The payload is the response on the skill's motor
/// field as its non-zero [`Unit`]s, when [`Content::carried`] (else empty: unchanged).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::ResponseHeader/7")]
#[repr(C)]
pub struct ResponseHeader {
    /// The skill's name.
    pub name: Name,
    /// The host the skill runs on (`$SKILLFIELD_HOST`, else the hostname).
    pub host: Name,
    /// Stable id: a hash of the name.
    pub skill_id: u64,
    /// The stable hash (`FieldSpec::stable_hash`) of the motor field spec; the arbiter refuses a skill
    /// whose hash differs from its own motor field's.
    pub field_hash: u64,
    /// Counter of this skill's responses, from 1.
    pub seq: u64,
    /// The incarnation ([`crate::incarnation`]) of the process that published it: a
    /// restarted skill counts `seq` from 1 again under another origin.
    pub origin: u64,
    /// Wall clock (ns) when sent.
    pub sent_ns: u64,
    /// `seq` of the state the response was computed from (0: none).
    pub state_seq: u64,
    /// [`State::origin`] of that state: a model computed from another simulator's state
    /// than the newest one the arbiter has is not used.
    pub state_origin: u64,
    /// `seq` of the arbiter's command (from the selection, [`SelectionHeader::command_seq`])
    /// at which the local model was computed: its Jacobian there and the error carried there
    /// from the observed posture by the network's own prediction (0: the model is at the
    /// observed posture of `state_seq`).
    pub command_seq: u64,
    /// [`SelectionHeader::origin`] of that command: a model at another arbiter's command
    /// is not used.
    pub command_origin: u64,
    /// `seq` of the newest task table the skill has applied (0: none): the arbiter knows
    /// which tasks its superposition answers.
    pub tasks_seq: u64,
    /// [`TaskTable::origin`] of that table.
    pub tasks_origin: u64,
    /// Counts the changes of the skill's task targets (its response manifold): the arbiter
    /// re-selects from scratch when a skill's targets change.
    pub targets_seq: u64,
    /// The response's content on the motor field (its `units` are the field's).
    pub content: Content,
    /// Priority `a_k` of Eq. 19 (before normalisation).
    pub priority: f32,
    /// What the header carries.
    pub flags: ResponseFlags,
    /// The task error `|target - observed|` (task-field units, e.g. metres), for status.
    pub task_error: f32,
    /// Task dimensions `m` of the local model.
    pub task_dims: u32,
    /// The gradient contribution (Eq. 18 refinement), as a local model from which the arbiter
    /// composes the skills' steps by priority: the `m x dof` Jacobian in grid coordinates (task-field grid steps per
    /// motor-field grid step), `jacobian[row][joint]`; rows beyond `task_dims` unused.
    pub jacobian: [[f32; MAX_DOF]; MAX_TASK_DIMS],
    /// The task error in task-field grid steps (length `task_dims`).
    pub error: [f32; MAX_TASK_DIMS],
}

/// The user header of the arbiter's DNF input (the superposition of the skills' responses,
/// Eq. 19), published for viewers at about 20 Hz; the payload is the input's non-zero
/// [`Unit`]s when [`Content::carried`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::DnfInputHeader/2")]
#[repr(C)]
pub struct DnfInputHeader {
    /// Counter, from 1.
    pub seq: u64,
    /// Wall clock (ns) when sent.
    pub sent_ns: u64,
    /// Hash of the motor field.
    pub field_hash: u64,
    /// The input's content.
    pub content: Content,
    /// Dimensions of the motor field.
    pub ndim: u32,
    /// Whether the superposition is weighted (else strict priorities).
    pub weighted: Flag,
    /// Units per dimension (first `ndim`).
    pub shape: [u32; MAX_DOF],
    /// Lower edge of each dimension's range (radians).
    pub lo: [f64; MAX_DOF],
    /// Upper edge of each dimension's range (radians).
    pub hi: [f64; MAX_DOF],
}

/// The user header of the arbiter's selection; the payload is the DNF output's non-zero
/// [`Unit`]s when [`Content::carried`].
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::SelectionHeader/4")]
#[repr(C)]
pub struct SelectionHeader {
    /// Counter, from 1.
    pub seq: u64,
    /// The incarnation ([`crate::incarnation`]) of the process that published it: a
    /// restarted arbiter counts `seq` from 1 again under another origin.
    pub origin: u64,
    /// Wall clock (ns) when sent.
    pub sent_ns: u64,
    /// Hash of the arbiter's motor field.
    pub field_hash: u64,
    /// The DNF output's content.
    pub content: Content,
    /// Whether the field holds a peak (a solution); else it is at rest.
    pub has_peak: Flag,
    /// Joints.
    pub dof: u32,
    /// The selected posture (rad): the Eq. 17 readout of the DNF output once its peak had
    /// formed, as the arbiter commanded it (re-read when the peak moves by more than the
    /// arbiter's re-selection distance); zero before a selection.
    pub posture: [f64; MAX_DOF],
    /// `seq` of the command being issued (0: none): skills compute their local models at it.
    pub command_seq: u64,
    /// The command being issued (rad): the selection as the refinement has moved it.
    pub command: [f64; MAX_DOF],
}

/// One task target: a field name, its value and how the value constrains the field.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::Task/2")]
#[repr(C)]
pub struct Task {
    /// The field the target is for (e.g. `hand`, `shoulder_roll`, `quality`).
    pub field: Name,
    /// Valid entries of `values`.
    pub len: u32,
    /// Clear the task on this field instead of setting it.
    pub clear: Flag,
    /// How `values` constrain the field.
    pub relation: RelationCode,
    /// Reserved.
    pub _pad: u32,
    /// The target value.
    pub values: [f64; MAX_TASK_DIMS],
    /// Request id (set by the requester; echoed in [`TaskTable::last_request`]).
    pub request: u64,
}

/// All current tasks, owned and republished by the arbiter (history 1: a skill that joins late
/// gets the current table).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::TaskTable/3")]
#[repr(C)]
pub struct TaskTable {
    /// Counter, from 1; changes whenever a task changes.
    pub seq: u64,
    /// The incarnation ([`crate::incarnation`]) of the process that published it: a
    /// restarted arbiter counts `seq` from 1 again under another origin.
    pub origin: u64,
    /// The id of the request this table is the answer to (the arbiter publishes the table
    /// after each request it applies).
    pub last_request: u64,
    /// Valid entries of `tasks`.
    pub count: u32,
    /// Reserved.
    pub _pad: u32,
    /// The tasks.
    pub tasks: [Task; MAX_TASKS],
}

impl TaskTable {
    /// The task on `field`, if any.
    pub fn task(&self, field: &str) -> Option<&Task> {
        // Compared as bytes: no string per entry (skills look their fields up every update).
        let key = name(field)?;
        self.tasks[..self.count as usize]
            .iter()
            .find(|t| t.field == key)
    }
}

/// One skill in the arbiter's status.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::SkillStatus/3")]
#[repr(C)]
pub struct SkillStatus {
    /// Skill name.
    pub name: Name,
    /// The host it runs on, as its responses say.
    pub host: Name,
    /// Its motor field hash.
    pub field_hash: u64,
    /// The incarnation of the process that sent its newest response
    /// ([`ResponseHeader::origin`]): a restarted skill shows another.
    pub origin: u64,
    /// Priority as announced.
    pub priority: f32,
    /// Responses per second (recent).
    pub rate_hz: f32,
    /// Age of the newest response (ms).
    pub age_ms: f32,
    /// Its state.
    pub state: SkillStateCode,
    /// Task error the skill reports.
    pub task_error: f32,
    /// Its local model is not ready yet ([`ResponseFlags::model_pending`]): the refinement
    /// waits for it.
    pub model_pending: Flag,
}

/// The arbiter's status, published a few times a second (history 1).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::Status/4")]
#[repr(C)]
pub struct Status {
    /// Counter, from 1.
    pub seq: u64,
    /// The incarnation ([`crate::incarnation`]) of the process that published it: a
    /// restarted arbiter counts `seq` from 1 again under another origin.
    pub origin: u64,
    /// Wall clock (ns) when sent.
    pub sent_ns: u64,
    /// Hash of the arbiter's motor field.
    pub field_hash: u64,
    /// Whether the DNF holds a peak and commands are issued.
    pub has_solution: Flag,
    /// Valid entries of `skills`.
    pub skill_count: u32,
    /// Arbiter ticks per second (recent).
    pub rate_hz: f32,
    /// Age of the newest simulator state (ms); negative: none seen.
    pub state_age_ms: f32,
    /// Joints.
    pub dof: u32,
    /// Whether the current priorities are in the weighted regime (else strict, Eq. 19).
    pub weighted: Flag,
    /// Re-selections since the superposition last changed: how often the refinement stalled
    /// short of the highest task's target and the field was asked for another solution.
    pub reselections: u32,
    /// Whether the arbiter still pursues the highest task's target: its error is above the
    /// stall threshold and a re-selection would follow a stall (or one is forming). A client
    /// that waits for the arm to settle waits for this to end.
    pub searching: Flag,
    /// The newest simulator state.
    pub state: State,
    /// The last command issued.
    pub command: [f64; MAX_DOF],
    /// Commands issued so far (by this arbiter: counted from 0 again under a new `origin`).
    pub commands: u64,
    /// Wall clock (ns) when the current selection was first commanded (0: none).
    pub selection_ns: u64,
    /// The oldest task table (`seq` under this arbiter's `origin`) that every skill in the
    /// superposition had applied when the current selection formed (0: unknown): the
    /// selection answers every task set up to that table.
    pub selection_tasks_seq: u64,
    /// The skills.
    pub skills: [SkillStatus; MAX_SKILLS],
}

/// Most task fields a skill describes.
pub const MAX_FIELDS: usize = 4;

/// One task field of a skill: its name and domain (so the CLI can check targets).
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::FieldInfo/1")]
#[repr(C)]
pub struct FieldInfo {
    /// Field name.
    pub name: Name,
    /// Dimensions.
    pub ndim: u32,
    /// Reserved.
    pub _pad: u32,
    /// Lower end of each dimension.
    pub lo: [f64; MAX_TASK_DIMS],
    /// Upper end of each dimension.
    pub hi: [f64; MAX_TASK_DIMS],
}

/// What a running skill offers, published once with history 1 on `skills/<name>/info`.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::SkillInfo/1")]
#[repr(C)]
pub struct SkillInfo {
    /// Skill name.
    pub name: Name,
    /// Motor field hash.
    pub field_hash: u64,
    /// Process id.
    pub pid: u32,
    /// Valid entries of `fields`.
    pub field_count: u32,
    /// Its task fields.
    pub fields: [FieldInfo; MAX_FIELDS],
}

/// Most processes a launcher reports: the simulator, the arbiter, the bridge, the ROS 2
/// adapter and [`MAX_SKILLS`] skills.
pub const MAX_PROCESSES: usize = MAX_SKILLS + 4;

/// Which process of a system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessKind {
    /// The simulator.
    Simulator,
    /// The arbiter.
    Arbiter,
    /// A skill (named in [`ProcessStatus::name`]).
    Skill,
    /// The bridge to other hosts.
    Bridge,
    /// The ROS 2 adapter.
    Ros2,
}

/// How a process of a system stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProcessState {
    /// Running.
    Running,
    /// Ended by failing; it will be started again.
    Restarting,
    /// Ended, and will not be started again (it was asked to, or its policy is `never`).
    Ended,
}

/// Wire codes of [`ProcessKind`] and [`ProcessState`].
macro_rules! wire_code {
    ($code:ident, $ty:ident { $($variant:ident = $v:literal),* $(,)? }) => {
        #[doc = concat!("A [`", stringify!($ty), "`] on the wire.")]
        #[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, Pod, Zeroable)]
        #[repr(C)]
        pub struct $code(pub(crate) u32);

        impl $code {
            /// The value; `None` for a code this build does not know.
            pub fn get(self) -> Option<$ty> {
                match self.0 {
                    $($v => Some($ty::$variant),)*
                    _ => None,
                }
            }
        }

        impl From<$ty> for $code {
            fn from(x: $ty) -> Self {
                Self(match x {
                    $($ty::$variant => $v,)*
                })
            }
        }
    };
}

wire_code!(ProcessKindCode, ProcessKind { Simulator = 0, Arbiter = 1, Skill = 2, Bridge = 3, Ros2 = 4 });
wire_code!(ProcessStateCode, ProcessState { Running = 0, Restarting = 1, Ended = 2 });

/// One process in the launcher's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::ProcessStatus/2")]
#[repr(C)]
pub struct ProcessStatus {
    /// Which process.
    pub kind: ProcessKindCode,
    /// How it stands.
    pub state: ProcessStateCode,
    /// A skill's name (empty for the simulator and the arbiter).
    pub name: Name,
    /// Its pid (0 while it is not running).
    pub pid: u32,
    /// Times the launcher started it again.
    pub restarts: u32,
    /// What `status` warns of ([`ProcessStatus::INSECURE`]).
    pub flags: u32,
}

impl ProcessStatus {
    /// A bridge started with `insecure` and no TLS: anyone who reaches its port reads every
    /// topic and may publish into the system.
    pub const INSECURE: u32 = 1;
}

/// Bytes of a file path on the wire (UTF-8, zero-padded).
pub const PATH_LEN: usize = 256;

/// The launcher's report of its system, published a few times a second (history 1).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::SystemInfo/5")]
#[repr(C)]
pub struct SystemInfo {
    /// Counter, from 1.
    pub seq: u64,
    /// Wall clock (ns) when sent.
    pub sent_ns: u64,
    /// The system's name.
    pub name: Name,
    /// The launcher's pid.
    pub launcher_pid: u32,
    /// Valid entries of `processes`.
    pub count: u32,
    /// The launcher's start time (clock ticks since boot): with the pid, tells it from a later
    /// process of the same pid.
    pub launcher_start: u64,
    /// Its processes.
    pub processes: [ProcessStatus; MAX_PROCESSES],
    /// The system file's absolute path (UTF-8, zero-padded; empty if longer than
    /// [`PATH_LEN`]): a recorder or a viewer reads the robot from it.
    pub system_file: [u8; PATH_LEN],
}

impl Default for SystemInfo {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}

impl SystemInfo {
    /// The system file, if one is named.
    pub fn system_file(&self) -> Option<std::path::PathBuf> {
        let end = self
            .system_file
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(PATH_LEN);
        let s = std::str::from_utf8(&self.system_file[..end]).ok()?;
        (!s.is_empty()).then(|| std::path::PathBuf::from(s))
    }

    /// Names `path` as the system file (left empty if it does not fit).
    pub fn set_system_file(&mut self, path: &std::path::Path) {
        self.system_file = [0; PATH_LEN];
        if let Some(s) = path.to_str()
            && s.len() <= PATH_LEN
        {
            self.system_file[..s.len()].copy_from_slice(s.as_bytes());
        }
    }
}

/// What a request asks of the launcher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaunchAction {
    /// Start a skill and supervise it like the system's own (the request's text is one
    /// `[[skill]]` table of a system file, as TOML).
    Start,
    /// Stop a skill it supervises (and do not start it again).
    Stop,
}

wire_code!(LaunchActionCode, LaunchAction { Start = 0, Stop = 1 });

/// Bytes of a launch request's text.
pub const REQUEST_TEXT_LEN: usize = 4096;
/// Bytes of a launcher's reply text.
pub const REPLY_TEXT_LEN: usize = 1024;

/// UTF-8 text in a zero-padded byte array: the first `len` bytes, `None` if they are not UTF-8
/// or `len` exceeds the array.
fn text_of(bytes: &[u8], len: u32) -> Option<&str> {
    std::str::from_utf8(bytes.get(..len as usize)?).ok()
}

/// Copies `text` into `bytes` (zero-padded); false, leaving `bytes` empty, if it does not fit.
fn set_text(bytes: &mut [u8], len: &mut u32, text: &str) -> bool {
    bytes.fill(0);
    *len = 0;
    if text.len() > bytes.len() {
        return false;
    }
    bytes[..text.len()].copy_from_slice(text.as_bytes());
    *len = text.len() as u32;
    true
}

/// A request to the namespace's launcher (`skill start`, `skill stop`, the client library).
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::LaunchRequest/1")]
#[repr(C)]
pub struct LaunchRequest {
    /// Request id (set by the requester; echoed in [`LaunchReply::request`]).
    pub request: u64,
    /// What to do.
    pub action: LaunchActionCode,
    /// Valid bytes of `text`.
    pub len: u32,
    /// The skill's name.
    pub name: Name,
    /// For [`LaunchAction::Start`]: the skill as one `[[skill]]` table of a system file
    /// (TOML, UTF-8; its `file` an absolute path).
    pub text: [u8; REQUEST_TEXT_LEN],
}

impl Default for LaunchRequest {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}

impl LaunchRequest {
    /// The request's text, if it is valid UTF-8.
    pub fn text(&self) -> Option<&str> {
        text_of(&self.text, self.len)
    }

    /// Sets the text; false (and no text) if it is longer than [`REQUEST_TEXT_LEN`] bytes.
    pub fn set_text(&mut self, text: &str) -> bool {
        set_text(&mut self.text, &mut self.len, text)
    }
}

/// The launcher's answer to a [`LaunchRequest`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[type_name("skillfield::LaunchReply/1")]
#[repr(C)]
pub struct LaunchReply {
    /// The request answered.
    pub request: u64,
    /// The launcher's pid (so a requester knows who answered).
    pub launcher_pid: u32,
    /// Whether it was done.
    pub ok: Flag,
    /// The started process's pid (0: none).
    pub pid: u32,
    /// Valid bytes of `text`.
    pub len: u32,
    /// On success the started skill's log file, else why it was refused (UTF-8).
    pub text: [u8; REPLY_TEXT_LEN],
}

impl Default for LaunchReply {
    fn default() -> Self {
        Zeroable::zeroed()
    }
}

impl LaunchReply {
    /// The reply's text, if it is valid UTF-8.
    pub fn text(&self) -> Option<&str> {
        text_of(&self.text, self.len)
    }

    /// Sets the text, cut at a character boundary to fit [`REPLY_TEXT_LEN`] bytes.
    pub fn set_text(&mut self, text: &str) {
        let mut end = text.len().min(REPLY_TEXT_LEN);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        set_text(&mut self.text, &mut self.len, &text[..end]);
    }
}
