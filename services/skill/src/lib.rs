//! The skill process: one trained skill on the bus.
//!
//! It loads a skill file, subscribes to the task table (its task fields' targets), the
//! simulator's state and its control service, and at its rate publishes its response on the
//! motor field (the Eq. 11 solution manifold of its targets) together with its gradient
//! contribution (its local model at the observed posture: a Jacobian read from its network
//! by forward queries and the observed task error, see `skillfield_skill::refine`, from which
//! the arbiter composes the refinement step by priority), stamped with its name, priority, motor
//! field hash and sequence numbers. It then wakes the arbiter. It never evaluates the robot's
//! kinematics: observations come from the state.

use anyhow::{Context, Result, bail};
use skillfield_bus::{
    Bus, MAX_DOF, MAX_FIELDS, MAX_SKILLS, MAX_TASK_DIMS, ResponseFlags, ResponseHeader,
    SelectionHeader, SkillInfo, State, TaskTable, Unit, Wake, check_skill_name, drain, name,
    now_ns, stop_requested, topics, wait_once,
};
use skillfield_population::SparseActivation;
use skillfield_skill::refine::{self, RefineOptions};
use skillfield_skill::{Relation, Skill, Target};
pub use skillfield_system::ClimbSlope;
use std::path::PathBuf;
use std::time::Duration;

mod higher;

/// Options of the skill process.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Namespace of the run.
    #[arg(long, default_value = skillfield_bus::DEFAULT_NAMESPACE)]
    pub namespace: String,
    /// Skill file.
    pub file: PathBuf,
    /// Process name (default: the skill's name).
    #[arg(long)]
    pub name: Option<String>,
    /// Priority a_k of Eq. 19.
    #[arg(long, default_value_t = 1.0)]
    pub priority: f32,
    /// Responses per second.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// A default task target FIELD=v1,v2,... (or FIELD>=v1,v2,...: at least these values)
    /// used while the task table has none for FIELD.
    #[arg(long = "task", value_parser = Target::parse, allow_hyphen_values = true)]
    pub tasks: Vec<Target>,
    /// Publish no local model (the response only: the arbiter then does not refine for it).
    #[arg(long)]
    pub no_refine: bool,
    /// The launcher of the system (PID:START): the skill stops when it is gone.
    #[arg(long, hide = true)]
    pub launcher: Option<skillfield_bus::process::ProcessId>,
    /// An at-least target, once met, keeps steering the local model toward the top of its
    /// field (the refinement climbs as far as the higher tasks let it; the response, Eq. 11,
    /// is that of the at-least target).
    #[arg(long)]
    pub climb: bool,
    /// Where the climb's slope comes from: `learned` (the network's Jacobian, toward the top
    /// of the field) or `observed`: where the arm is near the command, the network's slope
    /// along the arm's latest motion is replaced by the observed change of the task value over
    /// that motion (a secant on what the state reports) and the row asks for the gain that
    /// slope promises over a short step; elsewhere the row holds the bound; the climb ends
    /// once the observed value stops rising, until the next selection.
    #[arg(long, default_value = "learned")]
    pub climb_slope: ClimbSlope,
    /// Answer only on the units that the highest-priority skill above this one answers on,
    /// and nothing while none does. Under strict priorities (Eq. 19) the selection lies on
    /// the highest skill's answer, so a lower skill's units elsewhere cannot change it: a
    /// skill whose answer is most of the field (joint limits, a preferred posture on a
    /// 7-joint arm: millions of units) then computes and sends only the part that matters.
    /// The skill reads the other skills' responses (one observer place on each).
    #[arg(long)]
    pub within_higher: bool,
}

/// What a skill process runs with: the typed form of [`Args`] (without the namespace and the
/// launcher), turned into the process's command line by [`Config::to_args`]. The launcher and
/// `skill start` build it from a system file's `[[skill]]` table.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Skill file.
    pub file: PathBuf,
    /// Process name (`None`: the skill's own).
    pub name: Option<String>,
    /// Priority a_k of Eq. 19.
    pub priority: f32,
    /// Responses per second.
    pub rate: f64,
    /// Default task targets.
    pub tasks: Vec<Target>,
    /// Publish no local model.
    pub no_refine: bool,
    /// See [`Args::climb`].
    pub climb: bool,
    /// See [`Args::climb_slope`].
    pub climb_slope: ClimbSlope,
    /// See [`Args::within_higher`].
    pub within_higher: bool,
}

impl Config {
    /// A skill of `file` with the process's defaults.
    pub fn new(file: PathBuf) -> Self {
        Self {
            file,
            name: None,
            priority: 1.0,
            rate: 100.0,
            tasks: Vec::new(),
            no_refine: false,
            climb: false,
            climb_slope: ClimbSlope::Learned,
            within_higher: false,
        }
    }

    /// The skill of a system file's `[[skill]]` table whose skill file is `file`.
    pub fn from_entry(entry: &skillfield_system::SkillEntry, file: PathBuf) -> Self {
        Self {
            name: Some(entry.name.clone()),
            priority: entry.priority,
            tasks: entry.targets(),
            climb: entry.climb,
            climb_slope: entry.climb_slope,
            within_higher: entry.within_higher,
            ..Self::new(file)
        }
    }

    /// The arguments of the skill process (after `--namespace NS`) that run this
    /// configuration.
    pub fn to_args(&self) -> Vec<std::ffi::OsString> {
        let mut a: Vec<std::ffi::OsString> = vec![self.file.clone().into()];
        if let Some(n) = &self.name {
            a.push("--name".into());
            a.push(n.into());
        }
        a.push(format!("--priority={}", self.priority).into());
        a.push(format!("--rate={}", self.rate).into());
        for t in &self.tasks {
            a.push(format!("--task={t}").into());
        }
        if self.no_refine {
            a.push("--no-refine".into());
        }
        if self.climb {
            a.push("--climb".into());
        }
        if !self.climb_slope.is_learned() {
            a.push(format!("--climb-slope={}", self.climb_slope.as_str()).into());
        }
        if self.within_higher {
            a.push("--within-higher".into());
        }
        a
    }
}

impl Args {
    /// The configuration these arguments give.
    pub fn config(&self) -> Config {
        Config {
            file: self.file.clone(),
            name: self.name.clone(),
            priority: self.priority,
            rate: self.rate,
            tasks: self.tasks.clone(),
            no_refine: self.no_refine,
            climb: self.climb,
            climb_slope: self.climb_slope,
            within_higher: self.within_higher,
        }
    }
}

/// An observed climb asks per step for the gain in task value that the observed slope
/// promises over this many motor grid steps along the arm's motion.
const CLIMB_STEP: f64 = 0.1;
/// The arm has moved when its posture changed by at least this (motor grid steps, Euclidean)
/// since the start of the chord: shorter motions extend the chord.
const MIN_CHORD: f64 = 1e-3;
/// An observed slope is used for a model computed at most this far (motor grid steps, in
/// every joint) from the observed posture and the chord's end; farther, the row holds the
/// bound (the network's slope alone).
const OBSERVED_NEAR: f64 = 0.15;

/// A command farther than this from the arm (motor grid steps, in some joint) starts a new
/// observed climb.
const CLIMB_AGAIN: f64 = 1.0;
/// An observed climb ends when the observed task value (task grid steps) has not risen by
/// more than [`CLIMB_GAIN`] above its best for [`CLIMB_PATIENCE`] responses in a row.
const CLIMB_GAIN: f64 = 0.01;
/// See [`CLIMB_GAIN`] (20 responses: 0.2 s at the default rate).
const CLIMB_PATIENCE: u32 = 20;

/// The progress of one observed climb.
#[derive(Debug, Clone, Copy)]
struct Episode {
    /// The best task value observed in it (task grid steps).
    best: f64,
    /// Climbing responses in a row without a new best.
    stale: u32,
    /// It has ended: the row holds the bound until the next selection.
    done: bool,
}

impl Default for Episode {
    fn default() -> Self {
        Self {
            best: f64::NEG_INFINITY,
            stale: 0,
            done: false,
        }
    }
}

impl Episode {
    /// A climbing response observed `value`.
    fn climbed(&mut self, value: f64) {
        if value > self.best + CLIMB_GAIN {
            self.best = value;
            self.stale = 0;
        } else {
            self.stale += 1;
            self.done = self.stale >= CLIMB_PATIENCE;
        }
    }
}

/// The task values observed along the arm's motion: the chord from `anchor` to the newest
/// state and the slope over it.
#[derive(Debug, Clone, Default)]
struct Secant {
    /// Where the current chord starts: the state's sequence number, its posture (motor grid
    /// coordinates) and the observed value of every task field (task grid coordinates).
    anchor: Option<(u64, Vec<f64>, Vec<Vec<f64>>)>,
    /// The last chord.
    slope: Option<Chord>,
}

/// A chord of the arm's motion.
#[derive(Debug, Clone)]
struct Chord {
    /// The posture it ends at (motor grid coordinates).
    end: Vec<f64>,
    /// Its unit direction.
    u: Vec<f64>,
    /// Per task field, the observed slope along it (task grid steps per motor grid step).
    slopes: Vec<Vec<f64>>,
}

/// Where a task field's observed value comes from in the simulator's state.
#[derive(Debug, Clone, Copy)]
enum Source {
    Joint(usize),
    Hand(usize),
    Quality,
}

struct TaskField {
    index: usize,
    name: String,
    sources: Vec<Source>,
    default: Option<(Vec<f64>, Relation)>,
}

fn observe(sources: &[Source], s: &State) -> Vec<f64> {
    sources
        .iter()
        .map(|src| match *src {
            Source::Joint(k) => s.joints[k],
            Source::Hand(d) => s.hand[d],
            Source::Quality => s.quality,
        })
        .collect()
}

/// Takes each task field's target from `table` (else its default); when they differ from
/// `targets` (and fit their fields), takes them and counts a new target set in `header`.
/// Whether they changed.
fn update_targets(
    task_fields: &[TaskField],
    table: &TaskTable,
    targets: &mut [Option<(Vec<f64>, Relation)>],
    header: &mut ResponseHeader,
) -> bool {
    let new: Vec<Option<(Vec<f64>, Relation)>> = task_fields
        .iter()
        .map(|t| match table.task(&t.name) {
            Some(task) => task
                .relation
                .get()
                .map(|r| (task.values[..task.len as usize].to_vec(), r)),
            None => t.default.clone(),
        })
        .collect();
    let usable = new
        .iter()
        .zip(task_fields)
        .all(|(v, t)| v.as_ref().is_none_or(|(v, _)| v.len() == t.sources.len()));
    if new != *targets && usable {
        targets.clone_from_slice(&new);
        header.targets_seq += 1;
        return true;
    }
    false
}

/// Where a response is computed.
#[derive(Debug, Clone, Copy)]
enum Within<'a> {
    /// On the whole motor field.
    Field,
    /// On these units only (ascending): the higher-priority skills' ([`Args::within_higher`]).
    Units(&'a [u32]),
    /// Nowhere: no higher-priority skill answers.
    Nothing,
}

/// The response (Eq. 11) to `targets` on `within` into `response`; a target the skill refuses
/// is logged and dropped (the response is then empty).
fn compute_response(
    skill: &skillfield_skill::Skill,
    task_fields: &[TaskField],
    targets: &mut [Option<(Vec<f64>, Relation)>],
    within: Within<'_>,
    response: &mut SparseActivation,
) {
    let given: Vec<(&str, &[f64], Relation)> = task_fields
        .iter()
        .zip(targets.iter())
        .filter_map(|(t, v)| v.as_ref().map(|(v, r)| (t.name.as_str(), v.as_slice(), *r)))
        .collect();
    let motor = skill.meta.motor.as_str();
    let answer = match within {
        Within::Field if !given.is_empty() => skill.respond(&given, motor),
        Within::Units(units) if !given.is_empty() => skill.respond_within(&given, motor, units),
        _ => Ok(SparseActivation::default()),
    };
    match answer {
        Ok(r) => *response = r,
        Err(e) => {
            tracing::warn!(error = %format!("{:#}", anyhow::Error::from(e)), "task refused");
            response.clear();
            targets.iter_mut().for_each(|t| *t = None);
        }
    }
}

/// A skill on the bus, without the bus: its network, its task fields, its targets and its
/// response. The process loop ([`run`]) hands it the task table and the states as they
/// arrive and publishes what [`SkillNode::on_tick`] returns; the tests script them.
pub struct SkillNode {
    skill: std::sync::Arc<Skill>,
    name: String,
    task_fields: Vec<TaskField>,
    no_refine: bool,
    /// Local models wait for this (the transposed copy of the weights, built after start so
    /// that the first responses go out at once): until then the skill publishes its response
    /// only, as with `no_refine`.
    models_ready: bool,
    climb: bool,
    climb_slope: ClimbSlope,
    secant: Secant,
    episode: Episode,
    opts: RefineOptions,
    table: TaskTable,
    table_new: bool,
    state: Option<State>,
    /// The arbiter's command, its `seq` and the arbiter's origin (from the selection): the
    /// local models are computed there.
    command: Option<(Vec<f64>, u64, u64)>,
    targets: Vec<Option<(Vec<f64>, Relation)>>,
    /// The response's non-zero units (Eq. 11; [`Skill::respond`]).
    response: SparseActivation,
    header: ResponseHeader,
    /// Answers only on the units of the skills above its priority ([`Args::within_higher`]).
    within_higher: bool,
    /// Those units (ascending; `None`: no such skill answers).
    within: Option<Vec<u32>>,
    /// They changed since the last response.
    within_new: bool,
}

impl SkillNode {
    /// Skill `skill` under `name` at `priority`, with default targets `defaults` (used while
    /// the task table has none for their field); `no_refine`: publish no local model.
    /// `origin` names the skill file in errors.
    pub fn new(
        skill: Skill,
        name_s: &str,
        priority: f32,
        defaults: &[Target],
        no_refine: bool,
        origin: &str,
    ) -> Result<Self> {
        check_skill_name(name_s)?;
        if !(priority.is_finite() && priority >= 0.0) {
            bail!("--priority {priority} must be finite and >= 0");
        }
        let motor = skill.motor().clone();
        let (motor_index, _) = skill.field(&skill.meta.motor)?;
        if motor.ndim() > MAX_DOF {
            bail!(
                "motor field `{}` has {} dimensions; at most {MAX_DOF}",
                motor.name(),
                motor.ndim()
            );
        }
        let motor_cols: Vec<String> = motor.dims().iter().map(|d| d.name.clone()).collect();
        let mut task_fields = Vec::new();
        for (k, f) in skill.net.fields().iter().enumerate() {
            if k == motor_index {
                continue;
            }
            let mut sources = Vec::new();
            for d in f.dims() {
                let src = if let Some(j) = motor_cols.iter().position(|c| *c == d.name) {
                    Source::Joint(j)
                } else {
                    match d.name.as_str() {
                        "x" => Source::Hand(0),
                        "y" => Source::Hand(1),
                        "z" => Source::Hand(2),
                        "quality" => Source::Quality,
                        other => bail!(
                            "{origin}: field `{}` reads column `{other}`, which the simulator's state does not report (joints, x, y, z, quality)",
                            f.name()
                        ),
                    }
                };
                sources.push(src);
            }
            let default = defaults
                .iter()
                .find(|t| t.field == f.name())
                .map(|t| (t.values.clone(), t.relation));
            if let Some((v, _)) = &default
                && v.len() != f.ndim()
            {
                bail!(
                    "--task {}: {} values for a {}-D field",
                    f.name(),
                    v.len(),
                    f.ndim()
                );
            }
            task_fields.push(TaskField {
                index: k,
                name: f.name().to_string(),
                sources,
                default,
            });
        }
        for t in defaults {
            if !task_fields.iter().any(|f| f.name == t.field) {
                bail!("--task {t}: the skill has no task field `{}`", t.field);
            }
        }
        let header = response_header(name_s, &motor, priority)?;
        Ok(Self {
            name: name_s.to_string(),
            targets: vec![None; task_fields.len()],
            response: SparseActivation::default(),
            task_fields,
            no_refine,
            models_ready: true,
            climb: false,
            climb_slope: ClimbSlope::Learned,
            secant: Secant::default(),
            episode: Episode::default(),
            opts: RefineOptions::default(),
            table: TaskTable::default(),
            table_new: true,
            state: None,
            command: None,
            header,
            within_higher: false,
            within: None,
            within_new: false,
            skill: std::sync::Arc::new(skill),
        })
    }

    /// The same node without local models until [`SkillNode::models_ready`] gives it the skill
    /// they are computed with (its weights' transposed copy, built meanwhile).
    pub fn waiting_for_models(mut self) -> Self {
        self.models_ready = false;
        self
    }

    /// The skill with its transposed weights (the same network and fields): local models from
    /// now on.
    pub fn models_ready(&mut self, skill: Skill) {
        self.skill = std::sync::Arc::new(skill);
        self.models_ready = true;
    }

    /// Its skill, shared (a thread builds the transposed copy from it).
    pub fn skill(&self) -> std::sync::Arc<Skill> {
        self.skill.clone()
    }

    /// The same node whose at-least targets, once met, keep steering its local model toward
    /// the top of their field (see [`Args::climb`]).
    pub fn with_climb(mut self, climb: bool) -> Self {
        self.climb = climb;
        self
    }

    /// The same node whose climb takes its slope from `slope` (see [`Args::climb_slope`]).
    pub fn with_climb_slope(mut self, slope: ClimbSlope) -> Self {
        self.climb_slope = slope;
        self
    }

    /// The same node answering only on the units of the skills above its priority (see
    /// [`Args::within_higher`]), which [`SkillNode::on_higher`] hands it.
    pub fn with_within_higher(mut self, within_higher: bool) -> Self {
        self.within_higher = within_higher;
        self
    }

    /// Whether it answers only on the higher-priority skills' units.
    pub fn within_higher(&self) -> bool {
        self.within_higher
    }

    /// The units the skills above its priority answer on now (ascending; `None`: none of them
    /// answers): with [`SkillNode::with_within_higher`] its response is computed on them.
    pub fn on_higher(&mut self, units: Option<Vec<u32>>) {
        if self.within != units {
            self.within = units;
            self.within_new = true;
        }
    }

    /// The skill's name on the bus.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Units of its motor field.
    pub fn units(&self) -> usize {
        self.skill.motor().units()
    }

    /// Its description: task fields and their domains, motor field hash, pid.
    pub fn info(&self) -> Result<SkillInfo> {
        let mut info = SkillInfo {
            name: name(&self.name).context("name fits")?,
            field_hash: self.header.field_hash,
            pid: std::process::id(),
            ..SkillInfo::default()
        };
        for (k, t) in self.task_fields.iter().take(MAX_FIELDS).enumerate() {
            let f = &self.skill.net.fields()[t.index];
            let fi = &mut info.fields[k];
            fi.name = name(f.name()).unwrap_or_default();
            fi.ndim = f.ndim().min(MAX_TASK_DIMS) as u32;
            for (d, dim) in f.dims().iter().take(MAX_TASK_DIMS).enumerate() {
                fi.lo[d] = dim.lo;
                fi.hi[d] = dim.hi;
            }
            info.field_count = (k + 1) as u32;
        }
        Ok(info)
    }

    /// A new task table.
    pub fn on_tasks(&mut self, table: TaskTable) {
        self.table = table;
        self.table_new = true;
    }

    /// A new simulator state.
    pub fn on_state(&mut self, s: State) {
        if self.climb && self.climb_slope == ClimbSlope::Observed {
            self.observe_chord(&s);
        }
        self.state = Some(s);
    }

    /// Extends the chord of the arm's motion to state `s` and, once the arm has moved
    /// [`MIN_CHORD`], takes the observed slope of every task field over it.
    fn observe_chord(&mut self, s: &State) {
        let motor = self.skill.motor();
        let n = motor.ndim();
        let posture = motor.value_to_grid(&s.joints[..n]);
        let values: Vec<Vec<f64>> = self
            .task_fields
            .iter()
            .map(|t| self.skill.net.fields()[t.index].value_to_grid(&observe(&t.sources, s)))
            .collect();
        let restart = self.state.is_none_or(|was| was.origin != s.origin)
            || self
                .secant
                .anchor
                .as_ref()
                .is_none_or(|(seq, _, _)| *seq >= s.seq);
        if restart {
            self.secant = Secant {
                anchor: Some((s.seq, posture, values)),
                slope: None,
            };
            return;
        }
        let Some((_, from, was)) = &self.secant.anchor else {
            return;
        };
        let d: Vec<f64> = posture.iter().zip(from).map(|(a, b)| a - b).collect();
        let len = d.iter().map(|x| x * x).sum::<f64>().sqrt();
        if len < MIN_CHORD {
            return;
        }
        let u: Vec<f64> = d.iter().map(|x| x / len).collect();
        let slopes: Vec<Vec<f64>> = values
            .iter()
            .zip(was)
            .map(|(now, then)| now.iter().zip(then).map(|(a, b)| (a - b) / len).collect())
            .collect();
        self.secant.slope = Some(Chord {
            end: posture.clone(),
            u,
            slopes,
        });
        self.secant.anchor = Some((s.seq, posture, values));
    }

    /// The arbiter's command (rad), its `seq` and the arbiter's origin, or `None` (no
    /// command): the local models are computed at it, with the observed task value carried
    /// there by the network's own prediction ([`refine::carry`]), so that the arbiter can
    /// refine the command while the arm still moves toward it.
    pub fn on_command(&mut self, command: Option<(&[f64], u64, u64)>) {
        let n = self.skill.motor().ndim();
        self.command = command
            .filter(|(c, seq, _)| c.len() == n && *seq > 0 && c.iter().all(|v| v.is_finite()))
            .map(|(c, seq, origin)| (c.to_vec(), seq, origin));
    }

    /// The current targets by task field (`None`: no target).
    pub fn targets(&self) -> impl Iterator<Item = (&str, Option<&(Vec<f64>, Relation)>)> {
        self.task_fields
            .iter()
            .zip(&self.targets)
            .map(|(f, t)| (f.name.as_str(), t.as_ref()))
    }

    /// One response: the targets from the newest table (else the defaults; the solution
    /// manifold, Eq. 11, is recomputed only when they change), and with a state the task
    /// error and the local model at the observed posture (the gradient contribution).
    pub fn on_tick(&mut self) -> Result<(&ResponseHeader, &SparseActivation)> {
        // Targets are looked at only when a new table came: a refused target is not retried
        // every tick.
        let mut recompute = false;
        if std::mem::take(&mut self.table_new) {
            self.header.tasks_seq = self.table.seq;
            self.header.tasks_origin = self.table.origin;
            recompute = update_targets(
                &self.task_fields,
                &self.table,
                &mut self.targets,
                &mut self.header,
            );
        }
        // A skill that answers within the higher-priority skills' units answers again when
        // those change; its targets have not (the arbiter does not re-select for it).
        recompute |= std::mem::take(&mut self.within_new);
        if recompute {
            let within = match (&self.within, self.within_higher) {
                (_, false) => Within::Field,
                (Some(units), true) => Within::Units(units),
                (None, true) => Within::Nothing,
            };
            let t0 = std::time::Instant::now();
            compute_response(
                &self.skill,
                &self.task_fields,
                &mut self.targets,
                within,
                &mut self.response,
            );
            if let Within::Units(units) = within {
                tracing::info!(
                    within = units.len(),
                    answered = self.response.len(),
                    ms = t0.elapsed().as_secs_f64() * 1e3,
                    "answered on the higher skill's units"
                );
            }
        }
        let has_task = self.targets.iter().any(Option::is_some);
        let header = &mut self.header;
        header.flags = ResponseFlags::new(has_task, false);
        header.task_error = 0.0;
        header.task_dims = 0;
        header.state_seq = self.state.map_or(0, |s| s.seq);
        header.state_origin = self.state.map_or(0, |s| s.origin);
        header.command_seq = 0;
        header.command_origin = 0;
        let refining = !self.no_refine && self.models_ready;
        if has_task && !self.no_refine && !self.models_ready {
            header.flags = header.flags.with_model_pending();
        }
        if let (true, Some(s)) = (has_task, self.state) {
            self.models(&s, refining)?;
        }
        let header = &mut self.header;
        header.seq += 1;
        header.sent_ns = now_ns();
        Ok((&self.header, &self.response))
    }

    /// The task error at the observed state `s` and, when `refining`, every task field's local
    /// model (the gradient contribution) into the header.
    fn models(&mut self, s: &State, refining: bool) -> Result<()> {
        let n = self.skill.motor().ndim();
        let posture = &s.joints[..n];
        // Where the local model is computed: at the command (inside the motor field's
        // domain) if there is one, else at the observed posture.
        let at = self
            .command
            .clone()
            .filter(|(c, _, _)| self.skill.motor().check_value(c).is_ok());
        let mut err2 = 0.0;
        let mut rows = 0usize;
        for field in 0..self.task_fields.len() {
            let Some((goal, relation)) = self.targets[field].clone() else {
                continue;
            };
            let observed = observe(&self.task_fields[field].sources, s);
            // What the refinement steers to: an at-least target already met counts as no
            // error (its row then holds the value where it is).
            let target = relation.steer_to(&goal, &observed);
            err2 += target
                .iter()
                .zip(&observed)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>();
            if !refining {
                continue;
            }
            let model =
                self.field_model(field, (&goal, relation), &observed, posture, at.as_ref())?;
            let header = &mut self.header;
            if rows + model.task_dims <= MAX_TASK_DIMS {
                for k in 0..model.task_dims {
                    header.error[rows + k] = model.error[k] as f32;
                    for i in 0..n {
                        header.jacobian[rows + k][i] = model.jacobian[k * n + i] as f32;
                    }
                }
                rows += model.task_dims;
            }
        }
        let header = &mut self.header;
        header.task_error = err2.sqrt() as f32;
        if refining {
            (header.command_seq, header.command_origin) =
                at.map_or((0, 0), |(_, seq, origin)| (seq, origin));
            // The gradient contribution: the local model (Jacobian and error) from which the
            // arbiter composes the skills' refinement steps by priority.
            header.flags = ResponseFlags::new(true, true);
            if self.climb {
                header.flags = header.flags.with_climb();
            }
            header.task_dims = rows as u32;
        }
        Ok(())
    }

    /// The local model of task field `field` toward `goal` (observed value `observed` at
    /// `posture`): at the command `at` (the observed value carried there by the network) or
    /// at the posture; a climbing at-least target steers to the top of its field, with the
    /// observed slope where `climb_slope` says so ([`observed_slope`]).
    fn field_model(
        &mut self,
        field: usize,
        (goal, relation): (&[f64], Relation),
        observed: &[f64],
        posture: &[f64],
        at: Option<&(Vec<f64>, u64, u64)>,
    ) -> Result<refine::LocalModel> {
        let index = self.task_fields[field].index;
        let (model_at, observed_there, target_there) = match at {
            Some((cmd, _, _)) => {
                let there = refine::carry(&self.skill, index, observed, posture, cmd, &self.opts)?;
                let steer = relation.steer_to(goal, &there);
                (cmd.as_slice(), there, steer)
            }
            None => (
                posture,
                observed.to_vec(),
                relation.steer_to(goal, observed),
            ),
        };
        // Climbing: an at-least target steers toward the top of its field (below the bound
        // too: the same direction, the same climb).
        let climbing = self.climb && relation == Relation::AtLeast;
        let observed_climb = climbing && self.climb_slope == ClimbSlope::Observed;
        let target_there = if climbing && !observed_climb {
            self.skill.net.fields()[index]
                .dims()
                .iter()
                .map(|d| d.hi)
                .collect()
        } else {
            target_there
        };
        let mut model = refine::local_model(
            &self.skill,
            index,
            &target_there,
            &observed_there,
            model_at,
            &self.opts,
        )?;
        if observed_climb {
            let motor = self.skill.motor();
            let (g_at, g_q) = (motor.value_to_grid(model_at), motor.value_to_grid(posture));
            // A command far from the arm is a new selection: a new climb.
            if g_at
                .iter()
                .zip(&g_q)
                .any(|(a, b)| (a - b).abs() > CLIMB_AGAIN)
            {
                self.episode = Episode::default();
            }
            if !self.episode.done && observed_slope(&mut model, &self.secant, field, &g_at, &g_q) {
                let value: f64 = self.skill.net.fields()[index]
                    .value_to_grid(observed)
                    .iter()
                    .sum();
                self.episode.climbed(value);
            }
        }
        Ok(model)
    }
}

/// The observed climb (a line search on the observed task value along the null space of the
/// higher tasks): where the arm is within [`OBSERVED_NEAR`] of the point `at` the model is
/// computed at (the command; `posture` is the observed one, both motor grid coordinates) and
/// its latest motion ended there, the network's slope along that motion is replaced by the
/// observed one, a rank-one (Broyden) secant correction `J + (s - J u) u^T` with `u` the
/// motion's unit direction and `s` the observed change of the task value per motor grid step
/// along it, and the row asks for the gain that slope promises over [`CLIMB_STEP`]
/// (`|s| CLIMB_STEP`, at least its error toward the bound). Where the arm moves along the null
/// space of the higher tasks, the composed step (Eq. 18 through the skills' local models) then
/// goes on in the direction the observed value rose, turns back where it fell, and shrinks with
/// the observed slope at a maximum. Elsewhere (the arm still far from the command) the row is
/// left as it is, that of the at-least target: it holds a met bound. Returns whether it
/// climbed.
fn observed_slope(
    model: &mut refine::LocalModel,
    secant: &Secant,
    field: usize,
    at: &[f64],
    posture: &[f64],
) -> bool {
    let Some(Chord { end, u, slopes }) = &secant.slope else {
        return false;
    };
    let Some(s) = slopes.get(field) else {
        return false;
    };
    let n = model.motor_dims;
    if end.len() != n || at.len() != n || posture.len() != n || s.len() != model.task_dims {
        return false;
    }
    let near = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= OBSERVED_NEAR);
    if !near(end, at) || !near(posture, at) {
        return false;
    }
    for (k, sk) in s.iter().enumerate() {
        let row = &mut model.jacobian[k * n..(k + 1) * n];
        let ju: f64 = row.iter().zip(u).map(|(j, ui)| j * ui).sum();
        for (j, ui) in row.iter_mut().zip(u) {
            *j += (sk - ju) * ui;
        }
        model.error[k] = model.error[k].max(sk.abs() * CLIMB_STEP);
    }
    true
}

/// The transposed copy of a skill's weights, built on a thread (with how long it took).
type Transposing = std::thread::JoinHandle<(Result<Skill, skillfield_skill::SkillError>, Duration)>;

/// The skill's node from its file and `args`, its name, and the thread building its
/// transposed weights (for the local models) if it needs them.
fn start_node(args: &Args) -> Result<(SkillNode, String, Option<Transposing>)> {
    let t0 = std::time::Instant::now();
    let skill = skillfield_skill::file::load(&args.file)?;
    tracing::info!(
        load_ms = t0.elapsed().as_secs_f64() * 1e3,
        "loaded the skill file"
    );
    // A two-field network computes its local models by forward queries, fast with the
    // transposed copy of its weights. The copy is built on a thread while the skill already
    // publishes its responses (Eq. 11 reads the rows it has), so a restarted skill
    // contributes again sooner; the models follow once the copy is there. A network kept as
    // its samples fits its models to them: nothing to transpose, and the copy the thread
    // starts from would double the process's memory (the Panda's store is 520 MB).
    let transpose = skill.net.fields().len() == 2
        && !args.no_refine
        && skill.net.storage() == skillfield_skill::Storage::Weights;
    if !(args.rate.is_finite() && args.rate > 0.0) {
        bail!("--rate must be > 0");
    }
    let name_s = args.name.clone().unwrap_or_else(|| skill.meta.name.clone());
    let origin = args.file.display().to_string();
    let mut node = SkillNode::new(
        skill,
        &name_s,
        args.priority,
        &args.tasks,
        args.no_refine,
        &origin,
    )?
    .with_climb(args.climb)
    .with_climb_slope(args.climb_slope)
    .with_within_higher(args.within_higher);
    let mut transposing = None;
    if transpose {
        node = node.waiting_for_models();
        let shared = node.skill();
        transposing = Some(std::thread::spawn(move || {
            let t = std::time::Instant::now();
            let r = (*shared).clone().with_transpose();
            (r, t.elapsed())
        }));
    }
    Ok((node, name_s, transposing))
}

/// Gives the node its local models once the transposed weights are built.
fn models_when_ready(node: &mut SkillNode, transposing: &mut Option<Transposing>) -> Result<()> {
    if transposing
        .as_ref()
        .is_some_and(std::thread::JoinHandle::is_finished)
        && let Some(t) = transposing.take()
    {
        let (r, took) = t
            .join()
            .map_err(|_| anyhow::anyhow!("building the transposed weights panicked"))?;
        node.models_ready(r?);
        tracing::info!(
            transpose_ms = took.as_secs_f64() * 1e3,
            "local models from now on"
        );
    }
    Ok(())
}

/// Publishes a response: the field's content only when it changed or a reader needs it.
fn publish_field(
    outbox: &mut skillfield_bus::SliceOutbox<ResponseHeader>,
    header: &mut ResponseHeader,
    field: Field<'_>,
) -> Result<()> {
    match field {
        Field::Dense(values) => outbox.publish(header, values)?,
        Field::Units(units) => outbox.publish_units(
            header,
            units.iter().map(|(index, value)| Unit { index, value }),
        )?,
    };
    Ok(())
}

/// A response's field as a responder hands it to the loop: one value per unit of the motor
/// field, or its non-zero units (ascending).
#[derive(Debug, Clone, Copy)]
pub enum Field<'a> {
    /// One value per unit (a Python skill's array).
    Dense(&'a [f32]),
    /// The non-zero units (a skill file's response, [`Skill::respond`]).
    Units(&'a SparseActivation),
}

/// One skill as the process loop ([`serve`]) drives it: a trained skill file
/// ([`SkillNode`], through [`run`]), or a skill written elsewhere (the Python package's
/// `skillfield.Skill`). The loop reads the bus and hands each input over as it arrives; the
/// responder says what to publish. Whatever drives it, the arbiter sees the same messages:
/// the announce, the skill's info, its responses with their header (name, motor field hash,
/// priority, sequence numbers) and the stop request on its control service.
pub trait Responder {
    /// Its name on the bus.
    fn name(&self) -> &str;
    /// Units of its motor field.
    fn units(&self) -> usize;
    /// Its description (task fields and their domains, motor field hash, pid).
    fn info(&self) -> Result<SkillInfo>;
    /// A new task table.
    fn on_tasks(&mut self, table: TaskTable);
    /// A new simulator state.
    fn on_state(&mut self, s: State);
    /// The arbiter's command (rad), its `seq` and the arbiter's origin, or `None`.
    fn on_command(&mut self, command: Option<(&[f64], u64, u64)>);
    /// Whether it answers only on the units of the skills above its priority
    /// ([`Args::within_higher`]); the loop then reads their responses and hands the units
    /// over through [`Responder::on_higher`].
    fn within_higher(&self) -> bool {
        false
    }
    /// The units the skills above its priority answer on now (ascending; `None`: none does).
    fn on_higher(&mut self, _units: Option<Vec<u32>>) {}
    /// One tick: computes the response and hands its header and dense values to `publish`
    /// (once; not at all publishes nothing this tick). An error stops the process.
    fn respond(
        &mut self,
        publish: &mut dyn FnMut(&mut ResponseHeader, Field<'_>) -> Result<()>,
    ) -> Result<()>;
}

/// A trained skill file on the bus: its [`SkillNode`] and the thread building the transposed
/// weights its local models need.
struct FileSkill {
    node: SkillNode,
    transposing: Option<Transposing>,
}

impl Responder for FileSkill {
    fn name(&self) -> &str {
        self.node.name()
    }
    fn units(&self) -> usize {
        self.node.units()
    }
    fn info(&self) -> Result<SkillInfo> {
        self.node.info()
    }
    fn on_tasks(&mut self, table: TaskTable) {
        self.node.on_tasks(table);
    }
    fn on_state(&mut self, s: State) {
        self.node.on_state(s);
    }
    fn on_command(&mut self, command: Option<(&[f64], u64, u64)>) {
        self.node.on_command(command);
    }
    fn within_higher(&self) -> bool {
        self.node.within_higher()
    }
    fn on_higher(&mut self, units: Option<Vec<u32>>) {
        self.node.on_higher(units);
    }
    fn respond(
        &mut self,
        publish: &mut dyn FnMut(&mut ResponseHeader, Field<'_>) -> Result<()>,
    ) -> Result<()> {
        models_when_ready(&mut self.node, &mut self.transposing)?;
        let (header, response) = self.node.on_tick()?;
        let mut header = *header;
        publish(&mut header, Field::Units(response))
    }
}

/// Where and how fast [`serve`] runs a skill.
#[derive(Debug, Clone)]
pub struct Serve {
    /// Namespace of the run.
    pub namespace: String,
    /// Responses per second.
    pub rate: f64,
    /// The launcher of the system: the skill stops when it is gone.
    pub launcher: Option<skillfield_bus::process::ProcessId>,
    /// What the skill was made from (a file name), for the log.
    pub origin: String,
}

/// The header of a skill's responses: its name, host, id, motor field hash, priority and
/// this process's incarnation; the sequence numbers start at 0.
pub fn response_header(
    skill: &str,
    motor: &skillfield_population::FieldSpec,
    priority: f32,
) -> Result<ResponseHeader> {
    check_skill_name(skill)?;
    if !(priority.is_finite() && priority >= 0.0) {
        bail!("--priority {priority} must be finite and >= 0");
    }
    Ok(ResponseHeader {
        name: name(skill).context("name fits")?,
        host: skillfield_bus::host_name(),
        skill_id: motor.stable_hash()
            ^ skillfield_skill::fnv1a(skill.as_bytes(), skillfield_skill::FNV_OFFSET),
        field_hash: motor.stable_hash(),
        priority,
        origin: skillfield_bus::incarnation(),
        ..ResponseHeader::default()
    })
}

/// Runs the skill of a file until SIGINT, SIGTERM or a stop request.
pub fn run(args: &Args) -> Result<()> {
    let (node, _, transposing) = start_node(args)?;
    let mut skill = FileSkill { node, transposing };
    serve(
        &Serve {
            namespace: args.namespace.clone(),
            rate: args.rate,
            launcher: args.launcher,
            origin: args.file.display().to_string(),
        },
        &mut skill,
    )?;
    Ok(())
}

/// Hands the newest task table, state and command that arrived to `skill`.
fn take_inputs(
    skill: &mut dyn Responder,
    tasks_in: &skillfield_bus::Inbox<TaskTable>,
    state_in: &skillfield_bus::Inbox<State>,
    selection_in: &skillfield_bus::SliceInbox<SelectionHeader>,
) -> Result<()> {
    if let Some(t) = tasks_in.latest()? {
        skill.on_tasks(t);
    }
    if let Some(s) = state_in.latest()? {
        skill.on_state(s);
    }
    if let Some(h) = selection_in.each_with(|h, _| *h)? {
        let dof = (h.dof as usize).min(MAX_DOF);
        skill.on_command(
            (h.has_peak.get() && h.command_seq > 0)
                .then(|| (&h.command[..dof], h.command_seq, h.origin)),
        );
    }
    Ok(())
}

/// Runs `skill` on the bus of `opts.namespace` at `opts.rate` until SIGINT, SIGTERM, a stop
/// request over the bus or the launcher's end; returns the responses it published. The loop
/// reads the bus, hands the inputs to the responder and publishes what it answers: a response
/// travels when it changed or a reader needs it, else its header alone (crate
/// `skillfield_bus::field`).
pub fn serve(opts: &Serve, skill: &mut dyn Responder) -> Result<u64> {
    if !(opts.rate.is_finite() && opts.rate > 0.0) {
        bail!("--rate must be > 0");
    }
    let name_s = skill.name().to_string();
    let bus = Bus::open(&opts.namespace, &format!("skill-{name_s}"))?;
    // The wait set first: from here on SIGINT and SIGTERM are only recorded (the first wait
    // returns `Wake::Stop`), so a signal while the ports open, after the skill is already
    // listed, still stops it cleanly.
    let ws = bus.wait_set()?;
    let running = bus.list_skills()?;
    if running.len() >= MAX_SKILLS && !running.contains(&name_s) {
        bail!(
            "namespace `{}` already runs {} skills, the most it can hold (MAX_SKILLS = {MAX_SKILLS}); stop one first",
            opts.namespace,
            running.len()
        );
    }
    let mut outbox = bus
        .slice_publisher_of::<ResponseHeader>(&name_s, skill.units())
        .with_context(|| {
            format!("starting skill `{name_s}` (is a skill of that name already running?)")
        })?;
    let info_out = bus.publisher_of::<SkillInfo>(&name_s)?;
    info_out.send(skill.info()?)?;
    let tasks_in = bus.subscriber::<TaskTable>()?;
    let state_in = bus.subscriber::<State>().map_err(|e| {
        if e.is_full() {
            anyhow::anyhow!(
                "namespace `{}` has no room for another reader of `state` (it is sized for MAX_SKILLS = {MAX_SKILLS} skills, the arbiter and {} observers)",
                opts.namespace,
                topics::OBSERVERS
            )
        } else {
            e.into()
        }
    })?;
    // The arbiter's command, from its selection: the local models are computed there.
    let selection_in = bus.slice_subscriber::<SelectionHeader>()?;
    let control = bus.listener_of(&topics::CONTROL, &name_s)?;
    let task_wake = bus.waker::<TaskTable>()?;
    let period = Duration::from_secs_f64(1.0 / opts.rate);
    // The guard keeps the tick attached for the life of the loop.
    let _tick = ws.attach_interval(period).context("attaching the tick")?;
    let on_control = ws
        .attach_notification(&control)
        .context("attaching control")?;
    let on_task = ws
        .attach_notification(&task_wake)
        .context("attaching tasks")?;
    tracing::info!(
        skill = %name_s,
        file = %opts.origin,
        units = skill.units(),
        "running"
    );
    let mut responses = 0u64;
    let mut watch = skillfield_bus::process::LauncherWatch::new(opts.launcher);
    // A skill that answers within the higher skills' units reads their responses; what it
    // is (id, priority, motor field) comes from its own first response.
    let mut higher = skill.within_higher().then(|| higher::Higher::new(&name_s));
    let mut own: Option<higher::Own> = None;
    loop {
        let mut stop = false;
        let wake = wait_once(&ws, period * 4, |id| {
            if id.has_event_from(&on_control) && stop_requested(&control) {
                stop = true;
            }
            if id.has_event_from(&on_task) {
                drain(&task_wake);
            }
        })?;
        if stop || wake == Wake::Stop {
            tracing::info!(
                skill = %name_s,
                "{}",
                if stop {
                    "asked to stop over the bus"
                } else {
                    "SIGINT or SIGTERM: stopping"
                }
            );
            break;
        }
        if watch.gone(std::time::Instant::now()) {
            tracing::info!(skill = %name_s, "the launcher is gone: stopping");
            break;
        }
        info_out.update_connections()?;
        take_inputs(skill, &tasks_in, &state_in, &selection_in)?;
        if let (Some(h), Some(o)) = (higher.as_mut(), own)
            && let Some(units) = h.poll(&bus, o, std::time::Instant::now())
        {
            skill.on_higher(units);
        }
        // The response travels when it changed (a new target, a new model of it) or a
        // reader needs it; else the header alone (crate skillfield_bus::field).
        skill.respond(&mut |header, response| {
            own = Some(higher::Own {
                skill_id: header.skill_id,
                priority: header.priority,
                field_hash: header.field_hash,
            });
            publish_field(&mut outbox, header, response)?;
            responses += 1;
            Ok(())
        })?;
    }
    tracing::info!(skill = %name_s, responses, "stopped");
    Ok(responses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn a_config_survives_its_command_line() {
        let full = Config {
            file: PathBuf::from("/a b/-odd.skill"),
            name: Some("limits".into()),
            priority: 0.1 + 0.2,
            rate: 250.0,
            tasks: vec![
                Target::parse("quality>=0.4").unwrap(),
                Target::parse("hand=-0.2884,0.2777,1e-3").unwrap(),
            ],
            no_refine: true,
            climb: true,
            climb_slope: ClimbSlope::Observed,
            within_higher: true,
        };
        for cfg in [Config::new(PathBuf::from("k.skill")), full] {
            let mut line: Vec<std::ffi::OsString> =
                vec!["skill".into(), "--namespace".into(), "x".into()];
            line.extend(cfg.to_args());
            let back = Cli::try_parse_from(line).unwrap();
            assert_eq!(back.args.namespace, "x");
            assert_eq!(back.args.config(), cfg);
        }
    }
}
