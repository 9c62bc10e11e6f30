//! The arbiter's refinement loop (Eq. 18): once the arm has reached the command, the skills'
//! local models, all computed at the reached posture, are composed into one step
//! ([`crate::compose()`]) that moves the command.

use crate::compose::{ComposeOptions, TaskModel, compose};
use skillfield_bus::{MAX_TASK_DIMS, ResponseHeader, State};
use skillfield_population::FieldSpec;
use std::collections::{HashMap, VecDeque};

/// States remembered by sequence number: a local model is used with the posture it was
/// computed at (a skill's model lags the newest state by up to its period, 10 ms at 100 Hz).
const HISTORY: usize = 256;

/// A lower task's increment shorter than this (motor grid steps) leaves the command still.
const LOWER_STILL: f64 = 1e-3;

/// What the refinement remembers between ticks.
pub struct Refiner {
    motor: FieldSpec,
    spacing: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// The upper end of each motor dimension in grid coordinates (the lower end is 0).
    grid_hi: Vec<f64>,
    opts: ComposeOptions,
    /// The arm counts as having reached the command when every joint is within this (rad).
    settle: f64,
    /// The state sequence number at which the arm reached the command: a step waits for
    /// local models computed after it.
    settled_since: Option<u64>,
    /// Per skill: the scale of its increments and its last increment.
    scales: HashMap<u64, (f64, Vec<f64>)>,
    /// Recent postures by state sequence number (oldest first).
    postures: VecDeque<(u64, Vec<f64>)>,
    /// Recent commands by the sequence number from which each was issued (oldest first).
    commands: VecDeque<(u64, Vec<f64>)>,
    /// The newest state a step used: the next step waits for models computed after it.
    used: u64,
    /// [`State::origin`] of the states remembered: a restarted simulator counts from 1 again,
    /// and what was remembered of the one before (postures, `used`, `settled_since`) is
    /// forgotten when its first state arrives.
    state_origin: u64,
    /// The arbiter's own incarnation: a model computed at a command names it, and a model at
    /// another arbiter's command (one before a restart) is not used.
    origin: u64,
    /// How the command is refined while the arm moves (see [`RefineSettings`]).
    settings: RefineSettings,
}

/// How the refinement moves the command: the system file's `[arbiter]` options.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RefineSettings {
    /// With `Some(d)`, the command is refined while the arm still moves toward it, with local
    /// models computed at most `d` grid steps from the command in every joint: each task's
    /// observed error is carried from the posture (or command) its model was computed at to
    /// the command along its Jacobian (`e - J (cmd - q)`), and the step moves the command.
    /// `None`: refine only once the arm has reached the command.
    pub lookahead: Option<f64>,
    /// With the lookahead: the tasks below the highest step only while the highest task's
    /// error at the command is at most this (task grid steps), so that a climb in its null
    /// space waits while it lags; `None`: always.
    pub lower_gate: Option<f64>,
    /// With the lookahead: the highest task halves only in steps no lower task moved.
    pub top_halves_alone: bool,
    /// With the lookahead: damping (task grid steps) added to the least squares for every
    /// motor grid step the command leads the arm (the largest joint distance from the arm's
    /// posture to the command). A model at a command far from the arm carries the arm's
    /// observation there through the skill's network, and that carried error is off by the
    /// network's error between the two postures; where the arm controls the task weakly (a
    /// small singular value of the task's Jacobian), an undamped step turns a few millimetres
    /// of it into a long walk of the command, which the arm follows and then walks back.
    /// Damping shortens every step while the arm is far, most of all those where the arm
    /// controls a task weakly, and falls back to the composition's own `lambda` once the arm
    /// is at the command, so the tasks are still met there (with a lower task climbing in a
    /// higher one's null space, the posture they end at may differ). 0 is off; a negative or
    /// non-finite value counts as 0 (system files refuse them).
    pub lead_damping: f64,
}

impl Refiner {
    /// A refinement on `motor` with these options, settle tolerance (rad) and settings.
    pub fn new(
        motor: &FieldSpec,
        opts: ComposeOptions,
        settle: f64,
        settings: RefineSettings,
    ) -> Self {
        let dims = motor.dims();
        Self {
            motor: motor.clone(),
            spacing: dims.iter().map(|d| d.spacing()).collect(),
            lo: dims.iter().map(|d| d.lo).collect(),
            hi: dims.iter().map(|d| d.hi).collect(),
            grid_hi: dims.iter().map(|d| (d.units - 1) as f64).collect(),
            opts,
            settle,
            settled_since: None,
            scales: HashMap::new(),
            postures: VecDeque::with_capacity(HISTORY),
            commands: VecDeque::with_capacity(HISTORY),
            used: 0,
            state_origin: 0,
            origin: skillfield_bus::incarnation(),
            settings,
        }
    }

    /// Sets the arbiter's incarnation (see [`crate::Arbiter::with_origin`]).
    pub fn set_origin(&mut self, origin: u64) {
        self.origin = origin;
    }

    /// Whether a local model was computed from the simulator that runs now and, if at a
    /// command, at one of this arbiter's: models from before a restart of either wait out.
    fn current(&self, h: &ResponseHeader) -> bool {
        h.state_origin == self.state_origin
            && (h.command_seq == 0 || h.command_origin == self.origin)
    }

    /// Remembers the posture of a new state.
    pub fn observe(&mut self, s: &State, dof: usize) {
        if s.origin != self.state_origin {
            // Another simulator (a restart): its counters start again.
            self.state_origin = s.origin;
            self.postures.clear();
            self.used = 0;
            self.settled_since = None;
        }
        if self.postures.back().is_some_and(|(q, _)| *q >= s.seq) {
            self.postures.clear();
        }
        if self.postures.len() == HISTORY {
            self.postures.pop_front();
        }
        self.postures.push_back((s.seq, s.joints[..dof].to_vec()));
    }

    /// Remembers the command issued as number `seq` (only changes are kept).
    pub fn commanded(&mut self, seq: u64, cmd: &[f64]) {
        if self.commands.back().is_some_and(|(q, _)| *q >= seq) {
            self.commands.clear();
        }
        if self
            .commands
            .back()
            .is_some_and(|(_, c)| c.as_slice() == cmd)
        {
            return;
        }
        if self.commands.len() == HISTORY {
            self.commands.pop_front();
        }
        self.commands.push_back((seq, cmd.to_vec()));
    }

    /// The command issued as number `seq`, if still remembered.
    fn command_at(&self, seq: u64) -> Option<&[f64]> {
        let k = self.commands.iter().rposition(|(q, _)| *q <= seq)?;
        Some(self.commands[k].1.as_slice())
    }

    fn posture_at(&self, seq: u64) -> Option<&[f64]> {
        self.postures
            .iter()
            .rev()
            .find(|(q, _)| *q == seq)
            .map(|(_, p)| p.as_slice())
    }

    /// Forgets the increments' scales (a new superposition: the tasks are others).
    pub fn reset(&mut self) {
        self.scales.clear();
    }

    /// One tick: if the arm (state `s`) has reached `cmd` and every skill with a local model
    /// (among `headers`) has reported one computed since, moves `cmd` by the composed step
    /// (`strict`: task-priority null-space composition, else weighted). `calm`: only with the
    /// arm at the command, whatever the lookahead (a refinement that oscillated while the arm
    /// followed it: [`crate::stall`]).
    pub fn tick<'a>(
        &mut self,
        cmd: &mut [f64],
        s: &State,
        headers: impl Iterator<Item = &'a ResponseHeader>,
        strict: bool,
        calm: bool,
    ) {
        // A skill whose local model is still coming (it has just started): no step without
        // it, or the other tasks would move the command with nothing holding its task.
        let headers: Vec<&ResponseHeader> = headers.collect();
        if headers.iter().any(|h| h.flags.model_pending()) {
            return;
        }
        let headers = headers.into_iter();
        if let Some(ahead) = self.settings.lookahead.filter(|_| !calm) {
            self.tick_ahead(cmd, s, headers, strict, ahead);
            return;
        }
        let dof = cmd.len();
        let settled = cmd
            .iter()
            .zip(&s.joints[..dof])
            .all(|(c, q)| (c - q).abs() <= self.settle);
        if !settled {
            self.settled_since = None;
            return;
        }
        let since = *self.settled_since.get_or_insert(s.seq);
        let with_model: Vec<&ResponseHeader> = headers
            .filter(|h| h.flags.has_model() && h.task_dims > 0)
            .collect();
        let fresh = with_model
            .iter()
            .all(|h| self.current(h) && h.state_seq > since);
        if !fresh || with_model.is_empty() {
            return;
        }
        let tasks: Vec<TaskModel> = with_model.iter().map(|h| self.task_model(h, dof)).collect();
        let grid = self.motor.value_to_grid(&s.joints[..dof]);
        let (step, increments) = compose(&tasks, &grid, &self.grid_hi, strict, &self.opts);
        tracing::debug!(
            posture = ?&s.joints[..dof],
            ?step,
            errors = ?tasks.iter().map(|t| t.error.as_slice().to_vec()).collect::<Vec<_>>(),
            "refinement step"
        );
        self.rescale(increments);
        for (k, c) in cmd.iter_mut().enumerate() {
            *c = (s.joints[k] + step[k] * self.spacing[k]).clamp(self.lo[k], self.hi[k]);
        }
        self.settled_since = None;
    }

    /// A task whose increment reverses direction is oscillating about an optimum: halve its
    /// steps; otherwise let them grow back.
    fn rescale(&mut self, increments: Vec<(u64, Vec<f64>)>) {
        for (id, inc) in increments {
            let e = self.scales.entry(id).or_insert((1.0, Vec::new()));
            let dot: f64 = e.1.iter().zip(&inc).map(|(a, b)| a * b).sum();
            e.0 = if dot < 0.0 {
                e.0 * 0.5
            } else {
                (e.0 * 1.1).min(1.0)
            };
            e.1 = inc;
        }
    }

    /// [`Refiner::tick`] with a lookahead of `ahead` grid steps: once every skill with a
    /// local model has reported one computed since the last step, each model's error is
    /// carried from where the model was computed (the command it names, else the observed
    /// posture of its state) to the current command along its Jacobian (`e - J (cmd - at)`),
    /// and the composed step moves the command, whether or not the arm has reached it. A
    /// model computed more than `ahead` grid steps from the command (in some joint) is too
    /// far for the linear carry: the step waits.
    fn tick_ahead<'a>(
        &mut self,
        cmd: &mut [f64],
        s: &State,
        headers: impl Iterator<Item = &'a ResponseHeader>,
        strict: bool,
        ahead: f64,
    ) {
        let dof = cmd.len();
        let g_cmd = self.motor.value_to_grid(cmd);
        let with_model: Vec<&ResponseHeader> = headers
            .filter(|h| h.flags.has_model() && h.task_dims > 0)
            .collect();
        if with_model.is_empty()
            || with_model
                .iter()
                .any(|h| !self.current(h) || h.state_seq <= self.used)
        {
            return;
        }
        let top = with_model
            .iter()
            .map(|h| h.priority)
            .fold(f32::NEG_INFINITY, f32::max);
        let mut tasks = Vec::with_capacity(with_model.len());
        for h in &with_model {
            let at = if h.command_seq > 0 {
                self.command_at(h.command_seq)
            } else {
                self.posture_at(h.state_seq)
            };
            let Some(at) = at else {
                return;
            };
            let g_at = self.motor.value_to_grid(at);
            if g_cmd.iter().zip(&g_at).any(|(c, a)| (c - a).abs() > ahead) {
                return;
            }
            let mut t = self.task_model(h, dof);
            let d = nalgebra::DVector::from_fn(dof, |i, _| g_cmd[i] - g_at[i]);
            t.error -= &t.jacobian * d;
            tasks.push(t);
        }
        self.used = with_model.iter().map(|h| h.state_seq).min().unwrap_or(0);
        // While the highest task lags by more than the gate, the lower ones wait: a climb in
        // its null space walks only as fast as it follows.
        if let Some(gate) = self.settings.lower_gate {
            let top_error = tasks
                .iter()
                .filter(|t| t.priority >= top)
                .map(|t| t.error.norm())
                .fold(0.0, f64::max);
            if top_error > gate {
                tasks.retain(|t| t.priority >= top);
            }
        }
        let mut opts = self.opts;
        let per_step = self.settings.lead_damping;
        if per_step.is_finite() && per_step > 0.0 {
            let g_q = self.motor.value_to_grid(&s.joints[..dof]);
            let lead = g_cmd
                .iter()
                .zip(&g_q)
                .map(|(c, q)| (c - q).abs())
                .fold(0.0, f64::max);
            opts.lambda += per_step * lead;
        }
        let (step, increments) = compose(&tasks, &g_cmd, &self.grid_hi, strict, &opts);
        tracing::debug!(
            posture = ?&s.joints[..dof],
            command = ?cmd,
            lambda = opts.lambda,
            ?step,
            errors = ?tasks.iter().map(|t| t.error.as_slice().to_vec()).collect::<Vec<_>>(),
            "refinement step (ahead)"
        );
        // The highest task is met exactly where it can be: while the arm moves its increments
        // reverse with the small corrections of a moving prediction, and halving on those
        // would stall it, so it halves only on steps taken with the arm at the command. The
        // lower ones halve as before when they oscillate about an optimum.
        let settled = cmd
            .iter()
            .zip(&s.joints[..dof])
            .all(|(c, q)| (c - q).abs() <= self.settle);
        let is_lower = |id: u64| {
            with_model
                .iter()
                .any(|h| h.skill_id == id && h.priority < top)
        };
        let lower_moved = || {
            increments.iter().any(|(id, inc)| {
                is_lower(*id) && inc.iter().map(|x| x * x).sum::<f64>().sqrt() > LOWER_STILL
            })
        };
        let top_halves = settled && !(self.settings.top_halves_alone && lower_moved());
        let counted: Vec<(u64, Vec<f64>)> = increments
            .into_iter()
            .filter(|(id, _)| top_halves || is_lower(*id))
            .collect();
        self.rescale(counted);
        for (k, c) in cmd.iter_mut().enumerate() {
            *c = (*c + step[k] * self.spacing[k]).clamp(self.lo[k], self.hi[k]);
        }
    }

    /// A skill's local model from its response header.
    fn task_model(&self, h: &ResponseHeader, dof: usize) -> TaskModel {
        let m = (h.task_dims as usize).min(MAX_TASK_DIMS);
        TaskModel {
            id: h.skill_id,
            scale: self.scales.get(&h.skill_id).map_or(1.0, |s| s.0),
            priority: h.priority,
            jacobian: nalgebra::DMatrix::from_fn(m, dof, |r, c| h.jacobian[r][c] as f64),
            error: nalgebra::DVector::from_fn(m, |r, _| h.error[r] as f64),
        }
    }
}
