//! The arbiter's refinement loop (Eq. 18): once the arm has reached the command, the skills'
//! local models, all computed at the reached posture, are composed into one step
//! ([`crate::compose()`]) that moves the command.

use crate::compose::{ComposeOptions, TaskModel, compose};
use skillfield_bus::{MAX_TASK_DIMS, ResponseHeader, State};
use skillfield_population::FieldSpec;
use std::collections::HashMap;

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
}

impl Refiner {
    /// A refinement on `motor` with these options and settle tolerance (rad).
    pub fn new(motor: &FieldSpec, opts: ComposeOptions, settle: f64) -> Self {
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
        }
    }

    /// Forgets the increments' scales (a new superposition: the tasks are others).
    pub fn reset(&mut self) {
        self.scales.clear();
    }

    /// One tick: if the arm (state `s`) has reached `cmd` and every skill with a local model
    /// (among `headers`) has reported one computed since, moves `cmd` by the composed step
    /// (`strict`: task-priority null-space composition, else weighted).
    pub fn tick<'a>(
        &mut self,
        cmd: &mut [f64],
        s: &State,
        headers: impl Iterator<Item = &'a ResponseHeader>,
        strict: bool,
    ) {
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
        let fresh = with_model.iter().all(|h| h.state_seq > since);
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
        // A task whose increment reverses direction is oscillating about an optimum: halve
        // its steps; otherwise let them grow back.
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
        for (k, c) in cmd.iter_mut().enumerate() {
            *c = (s.joints[k] + step[k] * self.spacing[k]).clamp(self.lo[k], self.hi[k]);
        }
        self.settled_since = None;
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
