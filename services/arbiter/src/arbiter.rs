//! The arbiter's state and its handlers, one per event: a state, a response, a task request,
//! a skill joining or leaving, a tick. No ports and no clock of its own: the process loop
//! (`crate::run`) reads the bus and calls these, and the in-process tests script them.

use crate::compose::ComposeOptions;
use crate::rate::RateMeter;
use crate::refiner::{RefineSettings, Refiner};
use crate::skills::{JoinRefusal, Skills};
use crate::stall::{Stall, StallSettings, Verdict};
use crate::tasks::{TaskBook, TaskRefusal};
use anyhow::Result;
use skillfield_bus::{
    Command, DnfInputHeader, MAX_DOF, MAX_TASK_DIMS, ResponseHeader, SelectionHeader, State,
    Status, Task, TaskTable, Unit, name_str, now_ns,
};
use skillfield_dnf::{DnfParams, Plateau, Regime, SparseDnf, superpose_units, tilt_toward};
use skillfield_population::FieldSpec;
use std::time::{Duration, Instant};

/// A selection counts as formed when the DNF readout has moved by at most this (grid steps,
/// in every joint) per tick ...
const SETTLED_READOUT_STEP: f64 = 0.01;
/// ... for this many ticks in a row (20 ms at 1 kHz).
const SETTLED_TICKS: u32 = 20;
/// A selection is commanded after this many ticks with a peak even if it still moves.
const MAX_FORMING_TICKS: u32 = 500;
/// The selection is published every this many ticks.
const SELECTION_EVERY: u64 = 10;
/// Ticks between two publications of the DNF input (20 Hz at 1 kHz: a viewer's rate).
const INPUT_EVERY: u64 = 50;

/// Whether the DNF's peak has formed: a selection is commanded only then (the first readouts
/// after the field leaves rest are the centroid of everything on the highest plateaus, not
/// one solution).
#[derive(Debug, Default)]
struct Forming {
    /// The previous tick's readout (grid coordinates).
    last: Option<Vec<f64>>,
    /// Ticks in a row the readout has stayed put.
    still: u32,
    /// Ticks with a peak.
    ticks: u32,
}

impl Forming {
    /// Takes this tick's readout (grid coordinates); true once the readout has stayed put
    /// for [`SETTLED_TICKS`], or after [`MAX_FORMING_TICKS`] with a peak (a peak that keeps
    /// wandering on a flat plateau is taken as it is).
    fn formed(&mut self, readout: Vec<f64>) -> bool {
        let still = self.last.as_ref().is_some_and(|l| {
            l.iter()
                .zip(&readout)
                .all(|(a, b)| (a - b).abs() <= SETTLED_READOUT_STEP)
        });
        self.still = if still { self.still + 1 } else { 0 };
        self.ticks += 1;
        self.last = Some(readout);
        self.still >= SETTLED_TICKS || self.ticks >= MAX_FORMING_TICKS
    }
}

/// What the arbiter is configured with.
#[derive(Debug, Clone)]
pub struct Config {
    /// The motor field every skill must share.
    pub motor: FieldSpec,
    /// DNF parameters.
    pub dnf: DnfParams,
    /// The field tracks the units whose input exceeds this ([`SparseDnf`]; `None`: the
    /// input threshold `-h / input_gain`, below which a unit cannot rise on its input alone).
    pub support_floor: Option<f32>,
    /// The plateau nonlinearity of Eq. 19.
    pub plateau: Plateau,
    /// A skill whose newest response is older than this drops out; a state older than this
    /// counts as no simulator.
    pub stale: Duration,
    /// The refinement's composition (gain, damping, step cap).
    pub compose: ComposeOptions,
    /// A selection that moves by more than this many grid steps in some joint counts as a
    /// new solution.
    pub reselect: f64,
    /// The arm counts as having reached the command when every joint is within this (rad).
    pub settle: f64,
    /// How the refinement moves the command (`[arbiter]` of the system file).
    pub refine: RefineSettings,
    /// How a stalled refinement re-selects (`[arbiter]` of the system file).
    pub stall: StallSettings,
    /// The input's tilt toward the posture observed at each new selection, a share of its
    /// top (`[arbiter] prefer_near`; 0: off).
    pub prefer_near: f32,
    /// The field's edge floor (`[dnf] edge_floor`, [`SparseDnf::with_edge_floor`]).
    pub edge_floor: f32,
}

impl Config {
    /// The configuration of a system, with the arbiter's defaults for the rest.
    pub fn from_system(sys: &skillfield_system::System) -> Self {
        Self {
            motor: sys.motor.clone(),
            dnf: sys.dnf,
            support_floor: sys.support_floor,
            plateau: sys.plateau,
            stale: Duration::from_secs_f64(sys.stale_ms / 1e3),
            compose: ComposeOptions {
                lower_max_step: sys
                    .arbiter
                    .lower_step
                    .unwrap_or(ComposeOptions::default().lower_max_step),
                ..ComposeOptions::default()
            },
            reselect: 1.5,
            settle: 0.002,
            refine: RefineSettings {
                lookahead: (sys.arbiter.lookahead > 0.0).then_some(sys.arbiter.lookahead),
                lower_gate: sys.arbiter.lower_gate,
                top_halves_alone: sys.arbiter.top_halves_alone,
                lead_damping: sys.arbiter.lead_damping,
            },
            stall: StallSettings {
                tries: sys
                    .arbiter
                    .reselect_tries
                    .unwrap_or(StallSettings::default().tries),
                error: sys
                    .arbiter
                    .stall_error
                    .unwrap_or(StallSettings::default().error),
                ..StallSettings::default()
            },
            #[allow(clippy::cast_possible_truncation)] // checked < 1 by the system file
            prefer_near: sys.arbiter.prefer_near as f32,
            edge_floor: sys.edge_floor,
        }
    }
}

/// What one tick produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// The command to send, if the field holds a peak and the simulator is live.
    pub command: Option<Command>,
    /// Whether the selection ([`Arbiter::selection`]) is due to be published.
    pub selection_due: bool,
    /// Whether the DNF input ([`Arbiter::dnf_input`]) is due to be published (for viewers,
    /// about 20 Hz at the default rate).
    pub input_due: bool,
}

/// Where the last tick's field work went (wall time): what the control loop reports for a
/// tick longer than its period.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct TickWork {
    /// The superposition (Eq. 19), with the stall's mask and the tilt: zero when the input
    /// was unchanged.
    pub superpose: Duration,
    /// Setting the field's input ([`SparseDnf::set_input`]): zero when unchanged.
    pub set_input: Duration,
    /// The field's step (Eq. 12-14, the rows of newly active units built in it) and readout
    /// (Eq. 17); zero on a settled tick.
    pub step: Duration,
    /// The field's tracked units after the tick.
    pub tracked: usize,
    /// The field's active units (`f(u) > 0`) after the tick.
    pub active: usize,
    /// Neighbour rows built in the tick (a unit's first step active after a change of the
    /// tracked set that dropped the rows: [`SparseDnf::rows_built`]).
    pub rows: u64,
}

/// The arbiter: skills, tasks, the DNF and the command.
pub struct Arbiter {
    cfg: Config,
    motor_hash: u64,
    units: usize,
    dof: usize,
    spacing: Vec<f64>,
    /// The field (Eq. 12-14) on the units of the superposition above the support floor.
    dnf: SparseDnf,
    input: Vec<(u32, f32)>,
    skills: Skills,
    tasks: TaskBook,
    refiner: Refiner,
    /// What a stalled refinement has tried for the current superposition.
    stall: Stall,
    /// This arbiter's incarnation: its commands, selections, task tables and status name it.
    origin: u64,
    /// When the current selection was first commanded (wall clock, ns) and the oldest task
    /// table its superposition answered (see [`Status::selection_tasks_seq`]).
    selection_at: (u64, u64),
    forming: Forming,
    /// The newest state and when it arrived.
    state: Option<(State, Instant)>,
    /// The command being issued (rad).
    command: Option<Vec<f64>>,
    /// The selection it started from (rad).
    selected: Option<Vec<f64>>,
    /// The active skills' (id, targets) at the last tick: a change re-selects.
    signature: Vec<(u64, u64)>,
    /// The active skills' (id, [`Slot::version`](crate::skills::Slot)) of the last
    /// superposition: while it and the field are unchanged, the tick skips both.
    /// `None`: superpose at the next tick whatever the responses (the input's mask changed).
    input_key: Option<Vec<(u64, u64)>>,
    /// The posture observed at the last new selection, in grid coordinates: the centre of
    /// the input's tilt ([`Config::prefer_near`]); `None` before the first state.
    near: Option<Vec<f64>>,
    /// The field's readout (Eq. 17) after its last step, `None` at rest.
    readout: Option<Vec<f64>>,
    /// Ticks that skipped the superposition and the field's step (the field settled on an
    /// unchanged input).
    settled_ticks: u64,
    work: TickWork,
    regime: Regime,
    has_solution: bool,
    ticks: u64,
    tick_rate: RateMeter,
    command_seq: u64,
    selection_seq: u64,
    input_seq: u64,
    status_seq: u64,
}

/// A field whose last step changed no unit by more than this is settled: while the active
/// skills' responses and priorities stay as they were, [`Arbiter::on_tick`] neither
/// superposes them again nor steps the field (its fixed point for that input, to within
/// `SETTLED / (1 - 1 / tau)`), and keeps its readout.
pub const SETTLED: f32 = 1e-6;

impl Arbiter {
    /// An arbiter with no skills, no tasks and the field at rest.
    pub fn new(cfg: Config, now: Instant) -> Result<Self> {
        let motor = &cfg.motor;
        let dof = motor.ndim();
        anyhow::ensure!(
            dof <= MAX_DOF,
            "the motor field `{}` has {dof} dimensions; at most {MAX_DOF}",
            motor.name()
        );
        let units = motor.units();
        let motor_hash = motor.stable_hash();
        Ok(Self {
            motor_hash,
            units,
            dof,
            spacing: motor.dims().iter().map(|d| d.spacing()).collect(),
            dnf: SparseDnf::new(
                &motor.shape(),
                cfg.dnf,
                cfg.support_floor.unwrap_or(cfg.dnf.input_threshold()),
            )?
            .with_edge_floor(cfg.edge_floor)?,
            near: None,
            input: Vec::new(),
            skills: Skills::new(units, motor_hash, motor.name()),
            tasks: TaskBook::new(),
            refiner: Refiner::new(motor, cfg.compose, cfg.settle, cfg.refine),
            stall: Stall::new(cfg.stall),
            origin: skillfield_bus::incarnation(),
            selection_at: (0, 0),
            forming: Forming::default(),
            state: None,
            command: None,
            selected: None,
            signature: Vec::new(),
            input_key: None,
            readout: None,
            settled_ticks: 0,
            work: TickWork::default(),
            regime: Regime::Strict,
            has_solution: false,
            ticks: 0,
            tick_rate: RateMeter::new(now),
            command_seq: 0,
            selection_seq: 0,
            input_seq: 0,
            status_seq: 0,
            cfg,
        })
    }

    /// The same arbiter under another incarnation (in-process tests of a restart; a process
    /// has one, [`skillfield_bus::incarnation`]).
    pub fn with_origin(mut self, origin: u64) -> Self {
        self.origin = origin;
        self.tasks = TaskBook::with_origin(origin);
        self.refiner.set_origin(origin);
        self
    }

    /// Its incarnation.
    pub fn origin(&self) -> u64 {
        self.origin
    }

    /// The motor field's stable hash (skills must match it).
    pub fn motor_hash(&self) -> u64 {
        self.motor_hash
    }

    /// Units of the motor field.
    pub fn units(&self) -> usize {
        self.units
    }

    /// A new simulator state.
    pub fn on_state(&mut self, s: State, now: Instant) {
        self.refiner.observe(&s, self.dof);
        self.state = Some((s, now));
    }

    /// A skill appeared (its response service has a publisher).
    pub fn on_skill_joined(&mut self, skill: &str, now: Instant) -> Result<(), JoinRefusal> {
        let r = self.skills.join(skill, now);
        match r {
            Ok(()) => tracing::info!(skill = %skill, "skill joined"),
            Err(JoinRefusal::Full) => tracing::warn!(
                skill = %skill,
                "skill `{skill}` not taken in: {} skills already run (MAX_SKILLS)",
                skillfield_bus::MAX_SKILLS
            ),
        }
        r
    }

    /// A skill stopped or died.
    pub fn on_skill_left(&mut self, skill: &str) {
        if self.skills.leave(skill) {
            tracing::info!(skill = %skill, "skill left");
        }
    }

    /// Whether skill `skill` is known.
    pub fn has_skill(&self, skill: &str) -> bool {
        self.skills.contains(skill)
    }

    /// The known skills' names.
    pub fn skill_names(&self) -> impl Iterator<Item = &str> {
        self.skills.names()
    }

    /// A skill's response: its header and what it carried (the response's non-zero units,
    /// or nothing when unchanged: [`skillfield_bus::field`]).
    pub fn on_response(&mut self, skill: &str, h: &ResponseHeader, payload: &[Unit], now: Instant) {
        self.skills.respond(skill, h, payload, now);
    }

    /// A task request (set or clear one task).
    pub fn on_task_request(&mut self, req: &Task) -> Result<(), TaskRefusal> {
        let field = name_str(&req.field);
        let values = &req.values[..(req.len as usize).min(req.values.len())];
        match self.tasks.apply(req) {
            Ok(()) => {
                tracing::info!(field = %field, clear = req.clear.get(), relation = ?req.relation.get(), ?values, "task");
                Ok(())
            }
            Err(why) => {
                tracing::warn!(field = %field, %why, "task request refused");
                Err(why)
            }
        }
    }

    /// The task table, if it changed since it was last taken (to publish).
    pub fn take_table_update(&mut self) -> Option<TaskTable> {
        self.tasks.take_update()
    }

    /// Re-selects from scratch when the superposition changes discretely (a skill joins or
    /// leaves it, or a skill's targets change): an established peak would otherwise hold on
    /// against a stronger new plateau (the tuned field is strongly hysteretic). Inputs that
    /// move gradually (the same targets) keep the peak, which then follows them.
    fn reselect_if_changed(&mut self, now: Instant) {
        let signature = self.active_key(now, |_, h| h.targets_seq);
        if signature != self.signature {
            if !self.signature.is_empty() || !signature.is_empty() {
                tracing::info!(
                    skills = signature.len(),
                    "superposition changed: re-selecting"
                );
            }
            // What was tried is forgotten, and the input no longer cleared around it.
            self.stall.clear();
            self.restart_selection();
            self.signature = signature;
        }
    }

    /// A re-selection whose field forms no peak in time gives up: the input is restored and
    /// the field forms again on all of it.
    fn give_up_reselecting(&mut self, now: Instant) {
        if self.stall.give_up_forming(now) {
            tracing::info!("the re-selection formed no peak: selecting on the whole input again");
            self.restart_selection();
        }
    }

    /// The field back at rest and nothing commanded: the next peak is a new selection.
    fn restart_selection(&mut self) {
        self.dnf.reset();
        self.readout = self.dnf.readout_grid();
        self.refiner.reset();
        self.command = None;
        self.selected = None;
        self.forming = Forming::default();
        // Superpose again (the input's mask may have changed), tilted toward the posture
        // observed now.
        self.input_key = None;
        self.near = self.observed_grid();
    }

    /// The observed posture in motor grid coordinates, if a state came.
    fn observed_grid(&self) -> Option<Vec<f64>> {
        self.state
            .as_ref()
            .map(|(s, _)| self.cfg.motor.value_to_grid(&s.joints[..self.dof]))
    }

    /// Superposes the active skills' responses (Eq. 19) and steps the DNF (Eq. 12-14), unless
    /// neither can change anything: the same responses as at the last superposition and a
    /// field whose last step changed no unit by more than [`SETTLED`] (its fixed point for that
    /// input, to within `SETTLED / (1 - 1 / tau)`, the sum of the steps it skips).
    fn superpose_and_step(&mut self, now: Instant) -> Result<()> {
        self.work = TickWork::default();
        let key = self.active_key(now, |s, _| s.version);
        let same_input = self.input_key.as_ref() == Some(&key);
        if same_input && self.dnf.last_change() <= SETTLED {
            self.settled_ticks += 1;
            self.work.tracked = self.dnf.tracked();
            self.work.active = self.dnf.active_len();
            return Ok(());
        }
        if !same_input {
            let began = Instant::now();
            let responses: Vec<(f32, &[Unit])> = self
                .skills
                .active(now, self.cfg.stale)
                .map(|s| (s.header.map_or(0.0, |h| h.priority), s.response()))
                .collect();
            if responses.is_empty() {
                self.input.clear();
            } else {
                self.regime = superpose_units(&responses, &self.cfg.plateau, &mut self.input)?;
                self.stall.mask(&mut self.input, self.cfg.motor.strides());
                if self.cfg.prefer_near > 0.0 {
                    if self.near.is_none() {
                        self.near = self.observed_grid();
                    }
                    if let Some(c) = &self.near {
                        let shape = self.dnf.shape();
                        tilt_toward(&mut self.input, shape, c, self.cfg.prefer_near);
                    }
                }
            }
            self.input_key = Some(key);
            let superposed = Instant::now();
            self.dnf.set_input(self.input.iter().copied())?;
            self.work.superpose = superposed - began;
            self.work.set_input = superposed.elapsed();
        }
        let began = Instant::now();
        let rows = self.dnf.rows_built();
        self.dnf.step();
        self.readout = self.dnf.readout_grid();
        self.work.step = began.elapsed();
        self.work.rows = self.dnf.rows_built() - rows;
        self.work.tracked = self.dnf.tracked();
        self.work.active = self.dnf.active_len();
        Ok(())
    }

    /// Where the last tick's field work went ([`TickWork`]).
    #[must_use]
    pub fn tick_work(&self) -> TickWork {
        self.work
    }

    /// The active skills' `(skill_id, of(slot, header))`, sorted by id: what a tick compares
    /// with the last one to see that the superposition changed.
    fn active_key(
        &self,
        now: Instant,
        of: impl Fn(&crate::skills::Slot, &ResponseHeader) -> u64,
    ) -> Vec<(u64, u64)> {
        let mut key: Vec<(u64, u64)> = self
            .skills
            .active(now, self.cfg.stale)
            .filter_map(|s| s.header.as_ref().map(|h| (h.skill_id, of(s, h))))
            .collect();
        key.sort_unstable();
        key
    }

    /// One refinement step of the command (Eq. 18, through the skills' local models), and the
    /// stall watch on it: a refinement that stands still short of the highest task's target
    /// re-selects ([`crate::stall`]).
    fn refine(&mut self, now: Instant) {
        let stale = self.cfg.stale;
        let (Some(cmd), Some((s, _))) = (self.command.as_mut(), self.state) else {
            return;
        };
        let strict = self.regime == Regime::Strict;
        let headers = self
            .skills
            .active(now, stale)
            .filter_map(|a| a.header.as_ref());
        self.refiner
            .tick(cmd, &s, headers, strict, self.stall.calmed());
        let cmd = cmd.clone();
        let grid = self.cfg.motor.value_to_grid(&cmd);
        let error = self.top_error(now);
        let at = self.cfg.motor.value_to_grid(&s.joints[..self.dof]);
        let lead = at
            .iter()
            .zip(&grid)
            .map(|(q, c)| (q - c).abs())
            .fold(0.0, f64::max);
        match self
            .stall
            .watch(now, (&grid, &cmd), (s.moving.get(), lead), error)
        {
            Verdict::Refine => {}
            Verdict::Calm => {
                tracing::info!(
                    error = error.unwrap_or(f64::NAN),
                    "the refinement oscillates short of the target: refining with the arm at the command"
                );
            }
            Verdict::Reselect => {
                tracing::info!(
                    error = error.unwrap_or(f64::NAN),
                    attempt = self.stall.tries() + 1,
                    "the refinement stalled short of the target: selecting another solution"
                );
                let selected = self
                    .selected
                    .as_ref()
                    .map(|v| self.cfg.motor.value_to_grid(v));
                self.stall.begin(now, selected, grid);
                self.restart_selection();
                // The stalled posture is where the refinement could not go on (mostly a
                // joint at an end of its learned range): another solution is sought nearest
                // the middle of the ranges, not nearest the arm.
                #[allow(clippy::cast_precision_loss)]
                let middle = self
                    .dnf
                    .shape()
                    .iter()
                    .map(|&n| (n as f64 - 1.0) / 2.0)
                    .collect();
                self.near = Some(middle);
            }
            Verdict::TakeBest(best) => {
                tracing::info!(
                    ?best,
                    "no re-selection left: commanding the best command tried"
                );
                self.command = Some(best);
            }
        }
    }

    /// The error (its task grid steps, Euclidean; the largest of several) of the highest
    /// priority among the active skills with a local model whose error is a target to meet
    /// (not a climb); `None` without one.
    fn top_error(&self, now: Instant) -> Option<f64> {
        let mut top: Option<(f32, f64)> = None;
        for h in self
            .skills
            .active(now, self.cfg.stale)
            .filter_map(|a| a.header.as_ref())
        {
            if !h.flags.has_model() || h.flags.climbs() || h.task_dims == 0 {
                continue;
            }
            let m = (h.task_dims as usize).min(MAX_TASK_DIMS);
            let e = h.error[..m]
                .iter()
                .map(|x| f64::from(*x).powi(2))
                .sum::<f64>()
                .sqrt();
            top = match top {
                Some((p, x)) if p > h.priority => Some((p, x)),
                Some((p, x)) if p == h.priority => Some((p, x.max(e))),
                _ => Some((h.priority, e)),
            };
        }
        top.map(|(_, e)| e)
    }

    /// Ticks that skipped the superposition and the field's step (a field settled on an
    /// unchanged input: its last step moved no unit by more than 1e-6).
    pub fn settled_ticks(&self) -> u64 {
        self.settled_ticks
    }

    /// One control tick at `now`: superposes the active skills' responses (Eq. 19), steps
    /// the DNF (Eq. 12-14), and with a peak and a live simulator reads out the selection
    /// (Eq. 17) once it has formed and refines it (Eq. 18, through the skills' local models).
    pub fn on_tick(&mut self, now: Instant) -> Result<Tick> {
        self.ticks += 1;
        self.tick_rate.count(now);
        let stale = self.cfg.stale;

        self.reselect_if_changed(now);
        self.give_up_reselecting(now);
        self.superpose_and_step(now)?;

        // A command needs a peak (a solution) and a live simulator (a fresh state).
        let state_fresh = self
            .state
            .is_some_and(|(_, t)| now.duration_since(t) <= stale);
        let readout = self.readout.clone();
        let solution = readout.is_some() && state_fresh;
        let mut command = None;
        if let (true, Some(grid)) = (solution, readout) {
            let selected = self.cfg.motor.grid_to_value(&grid);
            let formed = self.forming.formed(grid);
            let jumped = match &self.selected {
                Some(r) => selected
                    .iter()
                    .zip(r)
                    .zip(&self.spacing)
                    .any(|((a, b), s)| (a - b).abs() > self.cfg.reselect * s),
                None => true,
            };
            if (jumped || self.command.is_none()) && formed {
                tracing::debug!(?selected, "new selection: commanding its readout");
                self.command = Some(selected.clone());
                self.selected = Some(selected);
                self.selection_at = (now_ns(), self.answered_tasks(now));
                self.stall.formed();
            } else {
                self.refine(now);
            }
            if self.command.is_some() {
                // The tables every skill has applied while this selection stands (a skill
                // whose targets did not change applies a table without a re-selection).
                self.selection_at.1 = self.selection_at.1.max(self.answered_tasks(now));
            }
            if let Some(cmd) = &self.command {
                self.command_seq += 1;
                let mut c = Command {
                    seq: self.command_seq,
                    origin: self.origin,
                    sent_ns: now_ns(),
                    state_sent_ns: self.state.map_or(0, |(s, _)| s.sent_ns),
                    dof: self.dof as u32,
                    ..Default::default()
                };
                c.joints[..self.dof].copy_from_slice(cmd);
                self.refiner.commanded(self.command_seq, cmd);
                command = Some(c);
            }
        } else {
            self.command = None;
            self.selected = None;
            self.forming = Forming::default();
        }
        if self.command.is_none() {
            self.selection_at = (0, 0);
        }
        if solution != self.has_solution {
            if solution {
                tracing::info!("a solution formed: commanding");
            } else if !state_fresh {
                tracing::info!("no fresh simulator state: no command");
            } else if self.stall.forming() {
                tracing::info!("re-selecting: no command until the new peak forms");
            } else {
                tracing::info!("no solution: no command");
            }
            self.has_solution = solution;
        }
        Ok(Tick {
            command,
            selection_due: self.ticks.is_multiple_of(SELECTION_EVERY),
            input_due: self.ticks.is_multiple_of(INPUT_EVERY),
        })
    }

    /// The DNF input to publish for viewers (the superposition of the last tick, Eq. 19): its
    /// header (counted) and its units above zero.
    pub fn dnf_input(&mut self) -> (DnfInputHeader, impl Iterator<Item = Unit> + '_) {
        self.input_seq += 1;
        let mut h = DnfInputHeader {
            seq: self.input_seq,
            sent_ns: now_ns(),
            field_hash: self.motor_hash,
            ndim: self.dof as u32,
            weighted: (self.regime == Regime::Weighted).into(),
            ..Default::default()
        };
        for (k, d) in self.cfg.motor.dims().iter().enumerate().take(MAX_DOF) {
            h.shape[k] = d.units as u32;
            h.lo[k] = d.lo;
            h.hi[k] = d.hi;
        }
        (
            h,
            self.input
                .iter()
                .map(|&(index, value)| Unit { index, value }),
        )
    }

    /// The selection to publish: its header (counted) and the DNF output's units above zero.
    pub fn selection(&mut self) -> (SelectionHeader, impl Iterator<Item = Unit> + '_) {
        self.selection_seq += 1;
        let mut h = SelectionHeader {
            seq: self.selection_seq,
            origin: self.origin,
            sent_ns: now_ns(),
            field_hash: self.motor_hash,
            has_peak: self.has_solution.into(),
            dof: self.dof as u32,
            ..Default::default()
        };
        if let Some(r) = &self.selected {
            h.posture[..self.dof].copy_from_slice(r);
        }
        if let Some(c) = &self.command {
            h.command_seq = self.command_seq;
            h.command[..self.dof].copy_from_slice(c);
        }
        (
            h,
            self.dnf
                .output_units()
                .map(|(index, value)| Unit { index, value }),
        )
    }

    /// The status at `now` (counted).
    pub fn status(&mut self, now: Instant) -> Status {
        self.status_seq += 1;
        let mut st = Status {
            seq: self.status_seq,
            origin: self.origin,
            selection_ns: self.selection_at.0,
            selection_tasks_seq: self.selection_at.1,
            sent_ns: now_ns(),
            field_hash: self.motor_hash,
            has_solution: self.has_solution.into(),
            rate_hz: self.tick_rate.rate(),
            state_age_ms: self
                .state
                .map_or(-1.0, |(_, t)| now.duration_since(t).as_secs_f32() * 1e3),
            dof: self.dof as u32,
            weighted: (self.regime == Regime::Weighted).into(),
            reselections: self.stall.tries(),
            searching: self.stall.searching().into(),
            state: self.state.map(|(s, _)| s).unwrap_or_default(),
            commands: self.command_seq,
            ..Default::default()
        };
        if let Some(c) = &self.command {
            st.command[..self.dof].copy_from_slice(c);
        }
        let skills = self.skills.statuses(now, self.cfg.stale);
        st.skill_count = skills.len() as u32;
        st.skills[..skills.len()].copy_from_slice(&skills);
        st
    }

    /// Ticks so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The oldest of this arbiter's task tables that every skill in the superposition has
    /// applied (0 if one has applied none of them, e.g. a table of the arbiter before a
    /// restart).
    fn answered_tasks(&self, now: Instant) -> u64 {
        self.skills
            .active(now, self.cfg.stale)
            .filter_map(|s| s.header)
            .map(|h| {
                if h.tasks_origin == self.origin {
                    h.tasks_seq
                } else {
                    0
                }
            })
            .min()
            .unwrap_or(0)
    }
}
