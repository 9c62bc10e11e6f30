//! Composing the skills' refinement steps (their gradient contributions, Eq. 18) by priority.
//!
//! Each skill reports a local linear model of its task at the current posture (a Jacobian `J_k`
//! read from its network, and the observed task error `e_k`, both in grid coordinates). The
//! arbiter turns them into one joint-space step:
//!
//! - **strict** priorities (every priority exceeds the sum of the lower ones): task-priority
//!   damped least squares. The highest task takes its step; each lower task acts only in the
//!   null space of the higher ones: `dq += (J_k N)^+ (e_k - J_k dq)`, `N -= (J_k N)^+ (J_k N)`.
//!   A constraint of higher priority therefore holds exactly while a lower task gets as close
//!   as it can (the paper's "other tasks are only pursued in the null-space of that main task").
//! - **weighted** priorities: the priority-weighted sum of each task's own damped least-squares
//!   step: a compromise, as the superposition of Eq. 19 is in that regime.
//!
//! Joints at a limit of the motor field that a step would push outward are frozen and the step
//! is solved again (an active set); the step is scaled by a gain, its length capped, and
//! clipped to the field's domain.

use nalgebra::{DMatrix, DVector};
use skillfield_skill::refine::damped_pinv;

/// One skill's local model.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskModel {
    /// Who reported it (the skill id): [`compose`] reports each task's increment by it.
    pub id: u64,
    /// Priority `a_k` (normalised or not: only the order and ratios matter).
    pub priority: f32,
    /// Scale of this task's increment (1 normally). The arbiter halves it when a lower
    /// task's increment reverses direction from one update to the next: such a task is
    /// oscillating about an optimum it cannot reach exactly (a posture-quality ridge), and
    /// shrinking its steps lets it settle there.
    pub scale: f64,
    /// `m x n` Jacobian, grid coordinates.
    pub jacobian: DMatrix<f64>,
    /// Task error, task grid steps (length `m`).
    pub error: DVector<f64>,
}

/// Options of [`compose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComposeOptions {
    /// Damping `lambda` of the least squares (task grid steps).
    pub lambda: f64,
    /// Fraction of the step taken.
    pub gain: f64,
    /// Longest step (Euclidean, motor grid steps).
    pub max_step: f64,
    /// Strict priorities: the longest increment of each task below the highest (Euclidean,
    /// motor grid steps; the highest task's is `max_step`).
    pub lower_max_step: f64,
}

impl Default for ComposeOptions {
    /// The values measured best for the iCub skills (`crates/skill/src/refine.rs`).
    fn default() -> Self {
        Self {
            lambda: 0.05,
            gain: 0.7,
            max_step: 0.5,
            lower_max_step: 0.5,
        }
    }
}

/// Caps the length of `v` at `max`.
fn cap(mut v: DVector<f64>, max: f64) -> DVector<f64> {
    let n = v.norm();
    if n > max {
        v *= max / n;
    }
    v
}

fn solve(
    tasks: &[TaskModel],
    free: &[bool],
    strict: bool,
    opts: &ComposeOptions,
) -> (DVector<f64>, Vec<DVector<f64>>) {
    let lambda = opts.lambda;
    let mut increments = Vec::with_capacity(tasks.len());
    let n = free.len();
    let mask = DMatrix::from_diagonal(&DVector::from_iterator(
        n,
        free.iter().map(|&f| if f { 1.0 } else { 0.0 }),
    ));
    let mut dq = DVector::zeros(n);
    if strict {
        let mut null = mask.clone();
        for (k, t) in tasks.iter().enumerate() {
            let j = &t.jacobian * &mask;
            let a = &j * &null;
            let longest = if k == 0 {
                opts.max_step
            } else {
                opts.lower_max_step
            };
            // Each task's increment is capped on its own, so that a lower task that asks for a
            // lot does not shrink the higher task's step.
            let inc = cap(
                damped_pinv(&a, lambda) * (&t.error - &j * &dq) * (opts.gain * t.scale),
                longest,
            );
            dq += &inc;
            increments.push(inc);
            // The projector uses the exact pseudo-inverse: with the damped one a little of
            // each higher task's directions stays open, and a lower task that cannot be met
            // pushes hard through that gap.
            let exact = a
                .clone()
                .pseudo_inverse(1e-9)
                .unwrap_or_else(|_| DMatrix::zeros(n, a.nrows()));
            null -= &exact * &a;
        }
    } else {
        let total: f64 = tasks.iter().map(|t| t.priority.max(0.0) as f64).sum();
        for t in tasks {
            let w = if total > 0.0 {
                t.priority.max(0.0) as f64 / total
            } else {
                0.0
            };
            let j = &t.jacobian * &mask;
            let inc = damped_pinv(&j, lambda) * &t.error * (w * opts.gain * t.scale);
            dq += &inc;
            increments.push(inc);
        }
        dq = cap(dq, opts.max_step);
    }
    (dq, increments)
}

/// One composed step in motor grid coordinates, and each task's increment (by task id).
/// `posture` is the current posture in grid coordinates, `hi` the upper end of each dimension
/// (the lower end is 0). Tasks are ordered by priority here.
pub fn compose(
    tasks: &[TaskModel],
    posture: &[f64],
    hi: &[f64],
    strict: bool,
    opts: &ComposeOptions,
) -> (Vec<f64>, Vec<(u64, Vec<f64>)>) {
    let n = posture.len();
    if tasks.is_empty() || n == 0 {
        return (vec![0.0; n], Vec::new());
    }
    let mut ordered: Vec<&TaskModel> = tasks.iter().collect();
    ordered.sort_by(|a, b| b.priority.total_cmp(&a.priority));
    let ordered: Vec<TaskModel> = ordered.into_iter().cloned().collect();
    let mut free = vec![true; n];
    let tol = 1e-6;
    let mut dq = DVector::zeros(n);
    let mut increments = Vec::new();
    for _ in 0..=n {
        (dq, increments) = solve(&ordered, &free, strict, opts);
        let mut changed = false;
        for i in 0..n {
            let pushes_out =
                (posture[i] <= tol && dq[i] < 0.0) || (posture[i] >= hi[i] - tol && dq[i] > 0.0);
            if free[i] && pushes_out {
                free[i] = false;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    let step = (0..n)
        .map(|i| (posture[i] + dq[i]).clamp(0.0, hi[i]) - posture[i])
        .collect();
    let by_task = ordered
        .iter()
        .zip(increments)
        .map(|(t, inc)| (t.id, inc.iter().copied().collect()))
        .collect();
    (step, by_task)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn task(priority: f32, rows: &[&[f64]], err: &[f64]) -> TaskModel {
        let m = rows.len();
        let n = rows[0].len();
        TaskModel {
            id: priority.to_bits() as u64,
            priority,
            scale: 1.0,
            jacobian: DMatrix::from_fn(m, n, |r, c| rows[r][c]),
            error: DVector::from_column_slice(err),
        }
    }

    const OPTS: ComposeOptions = ComposeOptions {
        lambda: 1e-6,
        gain: 1.0,
        max_step: 100.0,
        lower_max_step: 100.0,
    };

    #[test]
    fn strict_priority_holds_the_higher_task_exactly() {
        // Task 1 (higher) wants q1 = +1; task 2 wants q0 + q1 = 0 (conflicts on q1).
        let hi = [10.0, 10.0, 10.0];
        let p = [5.0, 5.0, 5.0];
        let t1 = task(0.6, &[&[0.0, 1.0, 0.0]], &[1.0]);
        let t2 = task(0.4, &[&[1.0, 1.0, 0.0]], &[0.0]);
        let (dq, _) = compose(&[t2.clone(), t1.clone()], &p, &hi, true, &OPTS);
        assert!((dq[1] - 1.0).abs() < 1e-4, "constraint holds: {dq:?}");
        assert!(
            (dq[0] + dq[1]).abs() < 1e-4,
            "the lower task is met in the null space: {dq:?}"
        );
        // Weighted: a compromise, neither exact.
        let (w, _) = compose(&[t1, t2], &p, &hi, false, &OPTS);
        assert!((w[1] - 1.0).abs() > 0.05, "{w:?}");
    }

    #[test]
    fn an_unreachable_lower_task_does_not_leak_into_the_higher_one() {
        // Task 1 holds joint 1; task 2 wants far more than the other joints can give and
        // would like to use joint 1 (logged from the iCub: reach while a roll constraint holds).
        let hi = [9.0; 4];
        let p = [0.7, 3.9, 8.9, 6.5];
        let roll = task(2.0, &[&[0.0, 1.0, 0.0, 0.0]], &[0.5]);
        let reach = task(
            1.0,
            &[
                &[0.08, 0.88, 4.8, 0.25],
                &[-0.3, -0.3, -2.5, 0.7],
                &[-1.8, 0.14, -2.3, -0.3],
            ],
            &[0.8, 6.8, 1.0],
        );
        let (dq, _) = compose(
            &[reach, roll],
            &p,
            &hi,
            true,
            &ComposeOptions {
                max_step: 100.0,
                lower_max_step: 100.0,
                gain: 1.0,
                lambda: 0.05,
            },
        );
        assert!(
            (dq[1] - 0.5 / 1.0 * (1.0 / (1.0 + 0.0025))).abs() < 1e-3,
            "joint 1 takes the constraint's step only: {dq:?}"
        );
    }

    #[test]
    fn a_joint_at_its_limit_is_not_pushed_out() {
        let hi = [10.0, 10.0];
        let p = [0.0, 5.0];
        let t = task(1.0, &[&[1.0, 1.0]], &[-1.0]);
        let (dq, _) = compose(&[t], &p, &hi, true, &OPTS);
        assert_eq!(dq[0], 0.0, "{dq:?}");
        assert!(
            (dq[1] + 1.0).abs() < 1e-4,
            "the free joint does the work: {dq:?}"
        );
    }

    #[test]
    fn a_lower_task_walks_at_most_its_own_longest_step() {
        // The higher task moves q0 by 0.4; the lower one wants q1 3 grid steps away and gets
        // `lower_max_step` of it, while the higher task's increment is not capped by it.
        let hi = [10.0, 10.0];
        let p = [5.0, 5.0];
        let high = task(0.7, &[&[1.0, 0.0]], &[0.4]);
        let low = task(0.3, &[&[0.0, 1.0]], &[3.0]);
        let opts = ComposeOptions {
            lower_max_step: 0.1,
            ..OPTS
        };
        let (dq, _) = compose(&[low, high], &p, &hi, true, &opts);
        assert!((dq[0] - 0.4).abs() < 1e-4, "{dq:?}");
        assert!((dq[1] - 0.1).abs() < 1e-9, "{dq:?}");
    }

    #[test]
    fn the_step_is_capped_and_zero_at_the_target() {
        let hi = [10.0, 10.0];
        let p = [5.0, 5.0];
        let far = task(1.0, &[&[1.0, 0.0]], &[4.0]);
        let opts = ComposeOptions {
            max_step: 0.5,
            ..OPTS
        };
        let (dq, _) = compose(&[far], &p, &hi, true, &opts);
        assert!((dq[0] - 0.5).abs() < 1e-9 && dq[1] == 0.0, "{dq:?}");
        let there = task(1.0, &[&[1.0, 0.0]], &[0.0]);
        assert_eq!(compose(&[there], &p, &hi, true, &OPTS).0, vec![0.0, 0.0]);
    }
}
