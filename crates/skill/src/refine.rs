//! Local refinement of a motor command (Sec. III-D, Eq. 15-18).
//!
//! The DNF readout (Eq. 17) of a selected solution is close to, not on, the solution: with the
//! iCub kinematics skill of the paper's Exp. 1 (a 10-per-joint grid) the hand ends about 2 cm
//! from the target. Each control tick a skill therefore computes a joint-space [`step`] toward
//! its task target from what it knows: its learned network and the observations (the current
//! posture and the observed value of its task field, e.g. the hand position reported by the
//! simulator). The arbiter adds the priority-weighted steps of all skills to its command.
//! Nothing here evaluates the robot's true kinematics.
//!
//! Two methods ([`Method`]):
//!
//! - [`Method::Jacobian`] (default): a local linear model read from the network. The task
//!   value is predicted at the posture and at probe postures `posture +- eps * e_i` by forward
//!   queries (encode the posture on the motor field, Eq. 1-2; query the task field, Eq. 11;
//!   population readout, Eq. 17). Central differences give the Jacobian `J`, and the step is
//!   damped least squares driven by the *observed* error,
//!   `dq = J^T (J J^T + lambda^2 I)^-1 (target - observed)`, so a bias of the network's
//!   prediction cancels: only the local slope has to be right. Probes are kept inside the
//!   motor field's domain (the joint limits), and joints that sit at a limit and would be
//!   pushed out of it are frozen (removed from `J`) before the step is solved again (an
//!   active-set step), so the remaining joints do the work.
//! - [`Method::Eq18`]: the paper's gradient query (Eq. 18, [`SigmaPi::gradient`]):
//!   `du = gate * (Q(u_x(x*)) - Q(u_x(x)))`, with `Q` the inverse query of the task field onto
//!   the motor field and `gate` the encoding of the current posture on the motor field (see
//!   [`Method::Eq18`]); the joint step is the shift of the readout it causes,
//!   `readout(gate + eq18_gain * du) - readout(gate)` (Eq. 17).
//!
//! Both work in the motor field's grid coordinates (each joint divided by its unit spacing),
//! so that joints with different ranges count alike, and in the task field's grid
//! coordinates; the returned step is in the motor field's own units (radians for joints).
//!
//! # Measured (paper's Exp. 1 network, closed loop, `crates/skill/tests/refine.rs`)
//!
//! 200 seeded reachable targets, start at the DNF-selected posture (hand 16.9 mm from the
//! target, median), 60 steps, the simulator clamps into the joint limits:
//!
//! | method | median | p95 | max | within 1 mm | steps to 1 mm (median / max) |
//! |---|---|---|---|---|---|
//! | [`Method::Jacobian`], defaults | 0.000 mm | 0.000 mm | 0.08 mm | 100 % | 3 / 24 |
//! | [`Method::Eq18`], defaults | 2.3 mm | 12 mm | 22 mm | 37 % | 23 / 60 |
//!
//! Why the defaults ([`RefineOptions::default`]): a probe `eps` below half a grid step sees
//! the kinks of the max-min response and gives locally wrong slopes: with 0.1 or 0.25 some
//! targets stall at 2 to 27 mm (what a prototype saw as stalls near the limits); 0.5 to 1 grid
//! steps is a secant that stays right. Taking the full least-squares step (gain 1) oscillates
//! where the slope is overestimated (near joint limits and the stretched elbow: max 12 mm);
//! 0.7 converges everywhere at hardly more steps. Without the joint-limit handling (probes
//! leaving the domain see a flat response; the step keeps pushing a joint into its limit) the
//! max is 13 mm. The remaining error is at targets on the workspace border (elbow at its
//! limit, a singular posture), where the step dithers at a few tenths of a millimetre.
//!
//! A forward query needs the weights by motor unit: give a two-field skill its transposed
//! copy with [`Skill::with_transpose`] (about 60 us per query at paper scale instead of a
//! 40 ms scan of all weights).

use crate::{Network, Skill, SkillError};
use nalgebra::{DMatrix, DVector};
use skillfield_population::{EncodeError, FieldSpec, SparseActivation};
use skillfield_sigmapi::{Given, Layout, NetworkOptions, SampleNet, SigmaPi};

/// How [`step`] turns the task error into a joint step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// Damped least squares on a finite-difference Jacobian of the network's forward
    /// prediction (module docs), driven by the observed error.
    #[default]
    Jacobian,
    /// The paper's gradient query, Eq. 18. The gate is the encoding (Eq. 1-2) of the current
    /// posture on the motor field, not the arbiter's DNF output: a skill process computes its
    /// step from observations, and once the arm follows the command the DNF peak sits where
    /// the posture is; the encoding is also defined when the field is at rest. The activation
    /// change `du` is turned into a joint step by the readout shift
    /// `readout(max(gate + eq18_gain * du, 0)) - readout(gate)` (Eq. 17).
    Eq18,
}

/// Options of [`step`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOptions {
    /// The method (default [`Method::Jacobian`]).
    pub method: Method,
    /// [`Method::Jacobian`]: the finite-difference probe, in grid steps of the motor field
    /// (default 0.75). Larger than the kinks of the max-min network's response (which is
    /// piecewise smooth, Eq. 11), small against the curvature of the kinematics.
    pub eps: f64,
    /// [`Method::Jacobian`]: damping `lambda` of the least-squares step, in grid steps of the
    /// task field (default 0.05). Only matters near singular postures.
    pub lambda: f64,
    /// [`Method::Jacobian`]: fraction of the least-squares step taken (default 0.7). Below 1 the
    /// loop tolerates a Jacobian that overestimates the true slope by more than a factor 2.
    pub jacobian_gain: f64,
    /// [`Method::Eq18`]: gain applied to the activation change `du` before the readout
    /// (default 10).
    pub eq18_gain: f64,
    /// Largest step, in grid steps of the motor field, as the Euclidean norm over the
    /// dimensions (default 0.5). A longer step is scaled down, keeping its direction.
    pub max_step: f64,
    /// Keep the posture inside the motor field's domain (the joint limits the skill was
    /// given): probes stay inside, joints at a limit that the step would push outward are
    /// frozen, and the step is clipped so that `posture + step` stays inside (default true).
    pub respect_limits: bool,
}

impl Default for RefineOptions {
    /// The values measured best on the paper's Exp. 1 network (`crates/skill/tests/refine.rs`).
    fn default() -> Self {
        Self {
            method: Method::Jacobian,
            eps: 0.75,
            lambda: 0.05,
            jacobian_gain: 0.7,
            eq18_gain: 10.0,
            max_step: 0.5,
            respect_limits: true,
        }
    }
}

impl RefineOptions {
    fn check(&self) -> Result<(), SkillError> {
        // (name, value, whether 0 is allowed)
        for (name, v, zero_ok) in [
            ("eps", self.eps, false),
            ("lambda", self.lambda, true),
            ("jacobian_gain", self.jacobian_gain, false),
            ("eq18_gain", self.eq18_gain, false),
            ("max_step", self.max_step, false),
        ] {
            if !(v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0))) {
                let bound = if zero_ok { ">= 0" } else { "> 0" };
                return Err(SkillError::RefineOptions {
                    what: format!("{name} must be finite and {bound}, not {v}"),
                });
            }
        }
        Ok(())
    }
}

impl Skill {
    /// The same skill with the transposed copy of its weights ([`Layout::Both`]), so that
    /// forward queries (motor field given) touch only the active motor units' weights: what
    /// [`step`] with [`Method::Jacobian`] needs to be fast. Twice the weight memory. Only for
    /// two-field skills; a skill that already has it is returned as is.
    pub fn with_transpose(self) -> Result<Skill, SkillError> {
        let Skill { meta, net } = self;
        let net = match net {
            Network::Weights(net) if net.options().layout != Layout::Both => net,
            // Kept as samples: the local models are fitted to them, nothing to transpose.
            other => return Ok(Skill { meta, net: other }),
        };
        let options = NetworkOptions {
            layout: Layout::Both,
            ..net.options().clone()
        };
        let fields = net.fields().to_vec();
        // Taken, not cloned: a 10^5-unit skill's weights are a gigabyte.
        let weights = net.into_weights();
        let net =
            SigmaPi::from_weights(fields, options, weights).map_err(|source| SkillError::Net {
                skill: meta.name.clone(),
                source,
            })?;
        Ok(Skill {
            meta,
            net: Network::Weights(net),
        })
    }
}

/// A joint-space step that reduces the task error `target - observed` (Sec. III-D).
///
/// - `task_field`: index of the task field in the skill's network (e.g. the hand field);
///   it must not be the motor field.
/// - `target`: the task target `x*` on that field (e.g. the hand target, metres).
/// - `observed`: the observed value `x` of that field (e.g. the hand position the simulator
///   reports).
/// - `posture`: the current posture on the motor field (the observed joint angles, radians).
///
/// Returns the change of the commanded posture, in the motor field's units, one value per
/// motor dimension. It uses only the network and these observations. Near the target the step
/// shrinks with the error and is zero at it.
///
/// # Errors
/// [`SkillError::TaskField`] for a bad `task_field`; [`SkillError::RefineInput`] when
/// `target`, `observed` or `posture` has the wrong length or a value that is not finite;
/// [`SkillError::RefineOptions`] for invalid options; [`SkillError::Net`] if a query fails.
pub fn step(
    skill: &Skill,
    task_field: usize,
    target: &[f64],
    observed: &[f64],
    posture: &[f64],
    opts: &RefineOptions,
) -> Result<Vec<f64>, SkillError> {
    let ctx = Ctx::checked(skill, task_field, target, observed, posture, opts)?;
    let grid_step = match opts.method {
        Method::Jacobian => ctx.jacobian_step(target, observed, posture, opts)?,
        Method::Eq18 => ctx.eq18_step(target, observed, posture, opts)?,
    };
    Ok(ctx.finish(grid_step, posture, opts))
}

/// A skill's local linear model at a posture and its task error, both in grid coordinates
/// (task-field grid steps per motor-field grid step; the error in task-field grid steps).
/// An arbiter composes the models of several skills by priority: each lower task acts only in
/// the null space of the higher ones.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalModel {
    /// Task dimensions `m`.
    pub task_dims: usize,
    /// Motor dimensions `n`.
    pub motor_dims: usize,
    /// Row-major `m x n`: `jacobian[k * n + i]` is d(task k) / d(motor i).
    pub jacobian: Vec<f64>,
    /// `target - observed` in task grid steps (length `m`).
    pub error: Vec<f64>,
}

/// The local model of [`Method::Jacobian`] at `posture` (arguments as for [`step`]): the
/// finite-difference Jacobian of the network's forward prediction and the observed task error.
///
/// # Errors
/// As [`step`].
pub fn local_model(
    skill: &Skill,
    task_field: usize,
    target: &[f64],
    observed: &[f64],
    posture: &[f64],
    opts: &RefineOptions,
) -> Result<LocalModel, SkillError> {
    let ctx = Ctx::checked(skill, task_field, target, observed, posture, opts)?;
    let jac = ctx.jacobian(&ctx.motor.value_to_grid(posture), opts)?;
    let (m, n) = (ctx.task.ndim(), ctx.motor.ndim());
    let mut jacobian = vec![0.0; m * n];
    for (i, col) in jac.iter().enumerate() {
        for (k, v) in col.iter().enumerate() {
            jacobian[k * n + i] = *v;
        }
    }
    Ok(LocalModel {
        task_dims: m,
        motor_dims: n,
        jacobian,
        error: ctx.grid_error(target, observed),
    })
}

/// The task value observed at `posture` carried to posture `to` by the network's own
/// prediction: `observed + predicted(to) - predicted(posture)` (forward queries, Eq. 11 and
/// 17), clipped into the task field's domain. A bias of the prediction cancels where it
/// changes slowly; near `posture` this is the observation itself. Where the network has no
/// association at either posture it is `observed` (arguments as for [`step`]; `to` on the
/// motor field).
///
/// # Errors
/// As [`step`].
pub fn carry(
    skill: &Skill,
    task_field: usize,
    observed: &[f64],
    posture: &[f64],
    to: &[f64],
    opts: &RefineOptions,
) -> Result<Vec<f64>, SkillError> {
    let ctx = Ctx::checked(skill, task_field, observed, observed, posture, opts)?;
    check_value(skill, ctx.motor, "to", to)?;
    let mut enc = SparseActivation::default();
    let mut out = vec![0f32; ctx.task.units()];
    let from = ctx.predict(&ctx.motor.value_to_grid(posture), &mut enc, &mut out)?;
    let there = ctx.predict(&ctx.motor.value_to_grid(to), &mut enc, &mut out)?;
    let (Some(from), Some(there)) = (from, there) else {
        return Ok(observed.to_vec());
    };
    Ok(observed
        .iter()
        .zip(from.iter().zip(&there))
        .zip(ctx.task.dims())
        .map(|((o, (f, t)), d)| (o + (t - f) * d.spacing()).clamp(d.lo, d.hi))
        .collect())
}

fn check_value(
    skill: &Skill,
    field: &FieldSpec,
    argument: &'static str,
    value: &[f64],
) -> Result<(), SkillError> {
    field
        .check_value(value)
        .map_err(|source| SkillError::RefineInput {
            skill: skill.meta.name.clone(),
            argument,
            source,
        })
}

/// The fields a step works on.
struct Ctx<'a> {
    skill: &'a Skill,
    motor_index: usize,
    motor: &'a FieldSpec,
    task_index: usize,
    task: &'a FieldSpec,
}

impl<'a> Ctx<'a> {
    /// Checks the options, the task field and the values, shared by [`step`] and
    /// [`local_model`].
    fn checked(
        skill: &'a Skill,
        task_field: usize,
        target: &[f64],
        observed: &[f64],
        posture: &[f64],
        opts: &RefineOptions,
    ) -> Result<Self, SkillError> {
        opts.check()?;
        let (motor_index, motor) = skill.field(&skill.meta.motor)?;
        let fields = skill.net.fields();
        let Some(task) = fields.get(task_field) else {
            return Err(SkillError::TaskField {
                skill: skill.meta.name.clone(),
                index: task_field,
                why: format!("the skill has {} fields", fields.len()),
            });
        };
        if task_field == motor_index {
            return Err(SkillError::TaskField {
                skill: skill.meta.name.clone(),
                index: task_field,
                why: format!("`{}` is the motor field", task.name()),
            });
        }
        check_value(skill, task, "target", target)?;
        check_value(skill, task, "observed", observed)?;
        check_value(skill, motor, "posture", posture)?;
        Ok(Self {
            skill,
            motor_index,
            motor,
            task_index: task_field,
            task,
        })
    }

    fn net_err(&self, source: skillfield_sigmapi::NetError) -> SkillError {
        SkillError::Net {
            skill: self.skill.meta.name.clone(),
            source,
        }
    }

    fn encode_err(&self, source: EncodeError) -> SkillError {
        SkillError::Encode {
            skill: self.skill.meta.name.clone(),
            source,
        }
    }

    /// The network's prediction of the task value at motor grid coordinates `g`, in task grid
    /// coordinates: encode (Eq. 1-2), forward query (Eq. 11), readout (Eq. 17). `None` when
    /// the network has no association there.
    fn predict(
        &self,
        g: &[f64],
        enc: &mut SparseActivation,
        out: &mut [f32],
    ) -> Result<Option<Vec<f64>>, SkillError> {
        let value = self.motor.grid_to_value(g);
        let net = match &self.skill.net {
            Network::Weights(net) => net,
            Network::Samples(net) => {
                // The local fit's value at the posture (module docs of `SampleNet`).
                let fit = net
                    .local_fit(self.motor_index, &value)
                    .map_err(|e| self.net_err(e))?;
                return Ok(fit.map(|f| self.task.value_to_grid(&f.value)));
            }
        };
        self.motor
            .encode_into(&value, enc)
            .map_err(|e| self.encode_err(e))?;
        if enc.is_empty() {
            return Ok(None);
        }
        net.query_into(
            &[(self.motor_index, Given::from(&*enc))],
            self.task_index,
            out,
        )
        .map_err(|e| self.net_err(e))?;
        let Some(v) = self.task.readout(out) else {
            return Ok(None);
        };
        Ok(Some(self.task.value_to_grid(&v)))
    }

    /// Upper end of each motor dimension in grid coordinates (the lower end is 0).
    fn grid_hi(&self) -> Vec<f64> {
        self.motor
            .dims()
            .iter()
            .map(|d| (d.units - 1) as f64)
            .collect()
    }

    /// The finite-difference Jacobian of the network's forward prediction at motor grid
    /// coordinates `g0`: `jac[i]` is the column of motor dimension i (task grid steps per
    /// motor grid step).
    fn jacobian(&self, g0: &[f64], opts: &RefineOptions) -> Result<Vec<Vec<f64>>, SkillError> {
        let n = self.motor.ndim();
        let m = self.task.ndim();
        if let Network::Samples(net) = &self.skill.net {
            return self.fitted_jacobian(net, g0);
        }
        let hi = self.grid_hi();
        let mut enc = SparseActivation::default();
        let mut out = vec![0f32; self.task.units()];
        // Jacobian columns by central differences (one-sided where a probe would leave the
        // domain). jac[i] is the column of motor dimension i (length m).
        let mut jac = vec![vec![0.0; m]; n];
        for i in 0..n {
            let (mut lo, mut up) = (g0[i] - opts.eps, g0[i] + opts.eps);
            if opts.respect_limits {
                lo = lo.max(0.0);
                up = up.min(hi[i]);
            }
            if up - lo < 1e-9 {
                continue;
            }
            let mut gl = g0.to_vec();
            gl[i] = lo;
            let mut gu = g0.to_vec();
            gu[i] = up;
            let (Some(pl), Some(pu)) = (
                self.predict(&gl, &mut enc, &mut out)?,
                self.predict(&gu, &mut enc, &mut out)?,
            ) else {
                continue;
            };
            for k in 0..m {
                jac[i][k] = (pu[k] - pl[k]) / (up - lo);
            }
        }
        Ok(jac)
    }

    /// The Jacobian of a skill kept as its samples: the slope of the local fit at `g0`
    /// ([`SampleNet::local_fit`], a secant over about a grid step as the probes of the
    /// weights' Jacobian are), in task grid steps per motor grid step; zero where no samples
    /// are near.
    fn fitted_jacobian(&self, net: &SampleNet, g0: &[f64]) -> Result<Vec<Vec<f64>>, SkillError> {
        let (n, m) = (self.motor.ndim(), self.task.ndim());
        let mut jac = vec![vec![0.0; m]; n];
        let fit = net
            .local_fit(self.motor_index, &self.motor.grid_to_value(g0))
            .map_err(|e| self.net_err(e))?;
        let Some(fit) = fit else {
            return Ok(jac);
        };
        for (i, (col, dm)) in jac.iter_mut().zip(self.motor.dims()).enumerate() {
            for (k, (v, dt)) in col.iter_mut().zip(self.task.dims()).enumerate() {
                // The fit is in the fields' units; its field order is the network's, and the
                // task field is the other one of two.
                *v = fit.slope[k * n + i] * dm.spacing() / dt.spacing();
            }
        }
        Ok(jac)
    }

    /// Task error `target - observed` in task grid coordinates (spacing-scaled).
    fn grid_error(&self, target: &[f64], observed: &[f64]) -> Vec<f64> {
        target
            .iter()
            .zip(observed)
            .zip(self.task.dims())
            .map(|((t, o), d)| (t - o) / d.spacing())
            .collect()
    }

    fn jacobian_step(
        &self,
        target: &[f64],
        observed: &[f64],
        posture: &[f64],
        opts: &RefineOptions,
    ) -> Result<Vec<f64>, SkillError> {
        let n = self.motor.ndim();
        let g0 = self.motor.value_to_grid(posture);
        let hi = self.grid_hi();
        let err = self.grid_error(target, observed);
        if err.iter().all(|e| *e == 0.0) {
            return Ok(vec![0.0; n]);
        }
        let jac = self.jacobian(&g0, opts)?;
        // Active set: freeze joints at a limit that the step pushes outward, solve again.
        let mut free = vec![true; n];
        let tol = 1e-6;
        let mut dq = vec![0.0; n];
        for _ in 0..=n {
            dq = dls(&jac, &free, &err, opts.lambda);
            if !opts.respect_limits {
                break;
            }
            let mut changed = false;
            for i in 0..n {
                let at_lo = g0[i] <= tol && dq[i] < 0.0;
                let at_hi = g0[i] >= hi[i] - tol && dq[i] > 0.0;
                if free[i] && (at_lo || at_hi) {
                    free[i] = false;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        dq.iter_mut().for_each(|v| *v *= opts.jacobian_gain);
        Ok(dq)
    }

    fn eq18_step(
        &self,
        target: &[f64],
        observed: &[f64],
        posture: &[f64],
        opts: &RefineOptions,
    ) -> Result<Vec<f64>, SkillError> {
        let n = self.motor.ndim();
        let gate = self
            .motor
            .encode(posture)
            .map_err(|e| self.encode_err(e))?
            .to_dense(self.motor.units());
        let t = self.task.encode(target).map_err(|e| self.encode_err(e))?;
        let o = self.task.encode(observed).map_err(|e| self.encode_err(e))?;
        let Network::Weights(net) = &self.skill.net else {
            return Err(SkillError::RefineOptions {
                what: "Eq. 18's gradient query needs the trained weights; this skill keeps its \
                       samples (use the Jacobian method)"
                    .into(),
            });
        };
        let du = net
            .gradient(
                self.task_index,
                Given::from(&t),
                Given::from(&o),
                self.motor_index,
                &gate,
            )
            .map_err(|e| self.net_err(e))?;
        let moved: Vec<f32> = gate
            .iter()
            .zip(&du)
            .map(|(g, d)| (f64::from(*g) + opts.eq18_gain * f64::from(*d)).max(0.0) as f32)
            .collect();
        let (Some(from), Some(to)) = (self.motor.readout(&gate), self.motor.readout(&moved)) else {
            return Ok(vec![0.0; n]);
        };
        Ok(to
            .iter()
            .zip(&from)
            .zip(self.motor.dims())
            .map(|((a, b), d)| (a - b) / d.spacing())
            .collect())
    }

    /// Limits the step (grid coordinates) in length and to the domain, and converts it to the
    /// motor field's units.
    fn finish(&self, mut dq: Vec<f64>, posture: &[f64], opts: &RefineOptions) -> Vec<f64> {
        if dq.iter().any(|v| !v.is_finite()) {
            dq.iter_mut().for_each(|v| *v = 0.0);
        }
        let norm = dq.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > opts.max_step {
            let s = opts.max_step / norm;
            dq.iter_mut().for_each(|v| *v *= s);
        }
        let g0 = self.motor.value_to_grid(posture);
        let hi = self.grid_hi();
        dq.iter()
            .zip(&g0)
            .zip(&hi)
            .zip(self.motor.dims())
            .map(|(((v, g), h), d)| {
                let v = if opts.respect_limits {
                    // Posture itself may be slightly outside: never push further out.
                    (g + v).clamp(g.min(0.0), g.max(*h)) - g
                } else {
                    *v
                };
                v * d.spacing()
            })
            .collect()
    }
}

/// The damped pseudo-inverse `A^T (A A^T + lambda^2 I)^-1` (zero if that is singular, which
/// takes `lambda` = 0): the one damped least squares of skillfield, used here and by the
/// arbiter's prioritised composition.
pub fn damped_pinv(a: &DMatrix<f64>, lambda: f64) -> DMatrix<f64> {
    let m = a.nrows();
    let aat = a * a.transpose() + DMatrix::identity(m, m) * (lambda * lambda);
    match aat.try_inverse() {
        Some(inv) => a.transpose() * inv,
        None => DMatrix::zeros(a.ncols(), m),
    }
}

/// Damped least squares over the free columns of `jac` (`jac[i]` = column of dimension `i`):
/// `dq = J^T (J J^T + lambda^2 I)^-1 err`, zero for frozen dimensions.
fn dls(jac: &[Vec<f64>], free: &[bool], err: &[f64], lambda: f64) -> Vec<f64> {
    let m = err.len();
    let j = DMatrix::from_fn(m, jac.len(), |r, c| if free[c] { jac[c][r] } else { 0.0 });
    let dq = damped_pinv(&j, lambda) * DVector::from_column_slice(err);
    dq.iter().copied().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dls_agrees_with_hand_computation() {
        // A singular system without damping gives no step.
        let singular = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 4.0]);
        assert_eq!(damped_pinv(&singular, 0.0), DMatrix::zeros(2, 2));
        // J = [[2, 1]] (1 x 2), lambda 0: the minimum-norm solution J^T / |J|^2.
        let p = damped_pinv(&DMatrix::from_row_slice(1, 2, &[2.0, 1.0]), 0.0);
        assert!((p[(0, 0)] - 0.4).abs() < 1e-12 && (p[(1, 0)] - 0.2).abs() < 1e-12);
        // J = I (2x2): DLS without damping is the error itself; a frozen column gets 0.
        let jac = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let dq = dls(&jac, &[true, true], &[0.5, -0.25], 0.0);
        assert!((dq[0] - 0.5).abs() < 1e-12 && (dq[1] + 0.25).abs() < 1e-12);
        let dq = dls(&jac, &[true, false], &[0.5, -0.25], 0.1);
        assert!(dq[1] == 0.0 && (dq[0] - 0.5 / 1.01).abs() < 1e-12);
    }
}
