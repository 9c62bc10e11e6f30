//! An evaluation oracle: the best joint-limit margin of any posture that reaches a hand target.
//!
//! For a target point `p` (metres, in the root frame) [`best_margin`] solves, on the robot's
//! true kinematics,
//!
//! ```text
//! maximise t  subject to  hand(q) = p,
//!                         (q_i - lo_i) / (hi_i - lo_i) >= t,  (hi_i - q_i) / (hi_i - lo_i) >= t
//! ```
//!
//! over the learned joints `q`: the largest [`Robot::limit_margin`] of a reaching posture.
//! Only evaluations use it (to say how good a selected posture is against the best possible
//! one); the control system never calls it.
//!
//! The method is multi-start local search, so the answer is a lower bound on the true optimum
//! that is exact in practice when the starts cover every branch of the solution set (the tests
//! compare it with closed forms and brute force):
//!
//! 1. Starts: a grid of postures (`grid_levels` values per joint, at `(k + 1/2) / levels` of
//!    every range), the mid posture, and `extra_starts` points of a Halton sequence; all
//!    deterministic.
//! 2. From every start, reach the target inside the limits with a box-constrained damped
//!    least-squares (Levenberg-Marquardt) solve: analytic Jacobian from [`Robot::frames`], joints
//!    at a bound whose step points outward are frozen (an active set), steps clipped into the
//!    box, the damping adapted from the residual.
//! 3. From every distinct reaching posture, bisection on `t`: for a trial `t` the same solve,
//!    warm-started from the last feasible posture, looks for a reaching posture inside the
//!    shrunken box `[lo + t r, hi - t r]`; success raises the lower end, failure lowers the
//!    upper end. The best posture over all starts wins. The reaching postures are taken best
//!    first, and (unless `prune` is off) a later one first asks for a little more than the
//!    best margin so far: when that fails it is dropped after one solve.

use crate::{JointModel, PostureError, Robot};
use nalgebra::{Matrix3, Vector3};

/// Settings of [`best_margin`]. [`OracleOptions::default`] suits arms of a few joints.
#[derive(Debug, Clone, PartialEq)]
pub struct OracleOptions {
    /// A target counts as reachable when some posture inside the limits puts the hand within
    /// this distance of it (m). Default 1e-4 (0.1 mm).
    pub reach_tolerance: f64,
    /// The hand error (m) that the solves of the margin search must reach for a posture to
    /// count as reaching the target. Default 1e-10.
    pub solve_tolerance: f64,
    /// Resolution of the bisection on the margin (a fraction of the range). Default 1e-6.
    pub margin_tolerance: f64,
    /// Grid starts: this many values per learned joint (`levels^dof` starts). Default 3.
    pub grid_levels: usize,
    /// Further starts from a Halton sequence in the joint box. Default 16.
    pub extra_starts: usize,
    /// Iteration cap of one damped-least-squares solve. Default 100.
    pub max_iterations: usize,
    /// Skip a start whose first solve cannot beat the best margin so far by
    /// `margin_tolerance` (module docs). Default true; false runs the full bisection from
    /// every start, about eight times slower, and gave the same margins within 1e-6 on the
    /// iCub arm.
    pub prune: bool,
}

impl Default for OracleOptions {
    fn default() -> Self {
        Self {
            reach_tolerance: 1e-4,
            solve_tolerance: 1e-10,
            margin_tolerance: 1e-6,
            grid_levels: 3,
            extra_starts: 16,
            max_iterations: 100,
            prune: true,
        }
    }
}

/// The oracle's answer for one target.
#[derive(Debug, Clone, PartialEq)]
pub struct BestPosture {
    /// The posture (learned joints, rad), inside the limits.
    pub q: Vec<f64>,
    /// Its [`Robot::limit_margin`]: the best margin found.
    pub margin: f64,
    /// Distance from its hand position to the target (m).
    pub hand_error: f64,
    /// How many starts reached the target (of all starts tried).
    pub starts_reached: usize,
    /// How many starts were tried.
    pub starts: usize,
}

/// The best joint-limit margin of any posture of the learned joints whose hand reaches
/// `target` (m, root frame); `Ok(None)` when no posture inside the limits puts the hand within
/// [`OracleOptions::reach_tolerance`] of it (or the target is not finite). Module docs: the
/// method.
///
/// # Errors
///
/// Only what [`Robot::frames`] reports; the postures tried always fit the robot, so a robot
/// built by [`Robot::new`] gives none.
pub fn best_margin(
    robot: &Robot,
    target: [f64; 3],
    opts: &OracleOptions,
) -> Result<Option<BestPosture>, PostureError> {
    if !target.iter().all(|v| v.is_finite()) {
        return Ok(None);
    }
    let kin = Kinematics::new(robot);
    let target = Vector3::from(target);
    let full = Bounds::shrunk(&kin.limits, 0.0);
    let starts = starts(&kin.limits, opts);

    // Reach the target from every start, in the full box.
    let mut reached: Vec<(Vec<f64>, f64, f64)> = Vec::new(); // posture, error, margin
    for s in &starts {
        let mut q = s.clone();
        let err = kin.solve(
            &target,
            &mut q,
            &full,
            opts.solve_tolerance,
            2 * opts.max_iterations,
        )?;
        if err <= opts.reach_tolerance {
            let m = robot.limit_margin(&q)?;
            reached.push((q, err, m));
        }
    }
    let starts_reached = reached.len();
    if reached.is_empty() {
        return Ok(None);
    }
    // Best first; drop postures that another start already reached.
    reached.sort_by(|a, b| b.2.total_cmp(&a.2));
    let mut distinct: Vec<(Vec<f64>, f64, f64)> = Vec::new();
    for r in reached {
        let dup = distinct.iter().any(|d| {
            d.0.iter()
                .zip(&r.0)
                .zip(&kin.limits)
                .all(|((a, b), (lo, hi))| (a - b).abs() <= 1e-6 * (hi - lo))
        });
        if !dup {
            distinct.push(r);
        }
    }

    // Bisection on the margin from every distinct reaching posture.
    let mut best: Option<(Vec<f64>, f64, f64)> = None;
    for (q0, err0, m0) in distinct {
        let floor = best.as_ref().map_or(0.0, |b| b.2);
        let (q, err, m) = if err0 <= opts.solve_tolerance {
            kin.ascend(&target, q0, m0, floor, opts)?
        } else {
            (q0, err0, m0)
        };
        let better = match &best {
            None => true,
            Some((_, e, bm)) => {
                // A posture that reaches to the solve tolerance beats one that only reaches
                // to the reach tolerance; then the larger margin wins.
                let tight = |e: f64| e <= opts.solve_tolerance;
                (tight(err), m) > (tight(*e), *bm)
            }
        };
        if better {
            best = Some((q, err, m));
        }
    }
    Ok(best.map(|(q, hand_error, margin)| BestPosture {
        q,
        margin,
        hand_error,
        starts_reached,
        starts: starts.len(),
    }))
}

/// One damped-least-squares solve (the oracle's step 2) from `start`, inside the box
/// `within` (one `(lo, hi)` per learned joint, e.g. [`Robot::ranges`]): the reaching posture
/// when the hand ends within `opts.reach_tolerance` of `target`, else `None`. Multi-start
/// damped least squares (one solution per start) is the usual numerical inverse kinematics
/// that the evaluations set beside the learned skills' manifold.
///
/// # Errors
/// Only what [`Robot::frames`] reports; [`PostureError`] for a `start` or `within` of the
/// wrong length.
pub fn reach_from(
    robot: &Robot,
    target: [f64; 3],
    start: &[f64],
    within: &[(f64, f64)],
    opts: &OracleOptions,
) -> Result<Option<Vec<f64>>, PostureError> {
    let kin = Kinematics::new(robot);
    if start.len() != kin.learned.len() || within.len() != kin.learned.len() {
        return Err(PostureError::WrongLength {
            expected: kin.learned.len(),
            got: if start.len() == kin.learned.len() {
                within.len()
            } else {
                start.len()
            },
        });
    }
    if !target.iter().all(|v| v.is_finite()) {
        return Ok(None);
    }
    let (lo, hi) = within.iter().copied().unzip();
    let bounds = Bounds { lo, hi };
    let mut q = start.to_vec();
    let err = kin.solve(
        &Vector3::from(target),
        &mut q,
        &bounds,
        opts.solve_tolerance,
        2 * opts.max_iterations,
    )?;
    Ok((err <= opts.reach_tolerance).then_some(q))
}

/// A box of joint values.
struct Bounds {
    lo: Vec<f64>,
    hi: Vec<f64>,
}

impl Bounds {
    /// The limits shrunk by the fraction `t` of every range at both ends.
    fn shrunk(limits: &[(f64, f64)], t: f64) -> Self {
        let (lo, hi) = limits
            .iter()
            .map(|&(lo, hi)| {
                let r = hi - lo;
                let (a, b) = (lo + t * r, hi - t * r);
                if a <= b {
                    (a, b)
                } else {
                    let m = 0.5 * (lo + hi);
                    (m, m)
                }
            })
            .unzip();
        Self { lo, hi }
    }

    fn clip(&self, q: &mut [f64]) {
        for ((v, lo), hi) in q.iter_mut().zip(&self.lo).zip(&self.hi) {
            *v = v.clamp(*lo, *hi);
        }
    }
}

/// The robot with what the solves need: limits and where each learned joint sits in the chain.
struct Kinematics<'a> {
    robot: &'a Robot,
    limits: Vec<(f64, f64)>,
    /// Chain index of every learned joint.
    learned: Vec<usize>,
}

impl<'a> Kinematics<'a> {
    fn new(robot: &'a Robot) -> Self {
        let learned = robot
            .joints()
            .iter()
            .enumerate()
            .filter(|(_, j)| j.is_learned())
            .map(|(k, _)| k)
            .collect();
        Self {
            robot,
            limits: robot.limits(),
            learned,
        }
    }

    /// Hand position and the columns of the hand Jacobian (d hand / d q_i), analytic: a
    /// revolute joint moves the hand by `axis x (hand - joint origin)` per radian.
    fn hand_and_jacobian(
        &self,
        q: &[f64],
        cols: &mut Vec<Vector3<f64>>,
    ) -> Result<Vector3<f64>, PostureError> {
        let frames = self.robot.frames(q)?;
        let origin = |m: &nalgebra::Matrix4<f64>| Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        let hand = frames.last().map_or_else(Vector3::zeros, origin);
        cols.clear();
        for &k in &self.learned {
            // frames[k] is the frame before joint k (frames[0] is the base).
            let before = &frames[k];
            let (axis, at) = match &self.robot.joints()[k].model {
                JointModel::Dh { .. } => (
                    Vector3::new(before[(0, 2)], before[(1, 2)], before[(2, 2)]),
                    origin(before),
                ),
                JointModel::Revolute { origin: o, axis } => {
                    let m = before * o;
                    (m.fixed_view::<3, 3>(0, 0) * axis.into_inner(), origin(&m))
                }
                JointModel::Fixed { .. } => (Vector3::zeros(), Vector3::zeros()),
            };
            cols.push(axis.cross(&(hand - at)));
        }
        Ok(hand)
    }

    /// Box-constrained Levenberg-Marquardt towards `target` from `q` (clipped into `b`
    /// first); stops at hand error `tol`, after `max_iter` iterations, or when no damping
    /// gives a smaller error. Leaves in `q` the best posture seen (inside `b`) and returns its
    /// hand error.
    fn solve(
        &self,
        target: &Vector3<f64>,
        q: &mut [f64],
        b: &Bounds,
        tol: f64,
        max_iter: usize,
    ) -> Result<f64, PostureError> {
        let n = q.len();
        b.clip(q);
        let mut cols = Vec::with_capacity(n);
        let mut trial_cols = Vec::with_capacity(n);
        let mut e = target - self.hand_and_jacobian(q, &mut cols)?;
        let mut err = e.norm();
        // Damping relative to the Jacobian's scale, so metres and radians need no tuning.
        let scale = cols.iter().map(|c| c.norm_squared()).sum::<f64>() / n as f64;
        let scale = if scale > 0.0 { scale } else { 1.0 };
        let mut mu = 1e-3;
        let mut free = vec![true; n];
        let mut dq = vec![0.0; n];
        let mut trial = q.to_vec();
        for _ in 0..max_iter {
            if err <= tol {
                break;
            }
            // The step with the joints that are at a bound and pushed outward frozen.
            free.iter_mut().for_each(|f| *f = true);
            loop {
                let mut a = Matrix3::identity() * (mu * scale);
                for (c, _) in cols.iter().zip(&free).filter(|(_, f)| **f) {
                    a += c * c.transpose();
                }
                let y = match a.cholesky() {
                    Some(ch) => ch.solve(&e),
                    None => return Ok(err),
                };
                let mut changed = false;
                for i in 0..n {
                    dq[i] = if free[i] { cols[i].dot(&y) } else { 0.0 };
                    let blocked =
                        (q[i] <= b.lo[i] && dq[i] < 0.0) || (q[i] >= b.hi[i] && dq[i] > 0.0);
                    if free[i] && blocked {
                        free[i] = false;
                        changed = true;
                    }
                }
                if !changed {
                    break;
                }
            }
            for i in 0..n {
                trial[i] = q[i] + dq[i];
            }
            b.clip(&mut trial);
            let et = target - self.hand_and_jacobian(&trial, &mut trial_cols)?;
            let errt = et.norm();
            if errt < err {
                q.copy_from_slice(&trial);
                std::mem::swap(&mut cols, &mut trial_cols);
                e = et;
                err = errt;
                mu = (mu * 0.25).max(1e-12);
            } else {
                mu *= 8.0;
                if mu > 1e8 {
                    break;
                }
            }
        }
        Ok(err)
    }

    /// Bisection on the margin from the reaching posture `q` (margin `m`): the best margin
    /// the warm-started solves reach from it, or (pruning) `q` itself when a first solve
    /// cannot beat `floor`, the best margin of the earlier starts. Returns posture, hand
    /// error and margin.
    fn ascend(
        &self,
        target: &Vector3<f64>,
        mut q: Vec<f64>,
        mut m: f64,
        floor: f64,
        opts: &OracleOptions,
    ) -> Result<(Vec<f64>, f64, f64), PostureError> {
        let mut err = (target - Vector3::from(self.robot.hand_position(&q)?)).norm();
        let (mut lo, mut hi) = (m, 0.5);
        let mut trial = q.clone();
        // Pruning: first ask for a little more than the best so far; if this start cannot
        // give that, it cannot improve on it.
        let mut first = opts.prune && floor > m;
        while hi - lo > opts.margin_tolerance {
            let t = if first {
                (floor + opts.margin_tolerance).min(0.5)
            } else {
                0.5 * (lo + hi)
            };
            trial.copy_from_slice(&q);
            let b = Bounds::shrunk(&self.limits, t);
            let e = self.solve(
                target,
                &mut trial,
                &b,
                opts.solve_tolerance,
                opts.max_iterations,
            )?;
            if e <= opts.solve_tolerance {
                q.copy_from_slice(&trial);
                err = e;
                m = self.robot.limit_margin(&q)?;
                lo = t.max(m.min(hi));
            } else {
                hi = t;
                if first {
                    break;
                }
            }
            first = false;
        }
        Ok((q, err, m))
    }
}

/// The deterministic starts: a grid, the mid posture, and Halton points.
fn starts(limits: &[(f64, f64)], opts: &OracleOptions) -> Vec<Vec<f64>> {
    let n = limits.len();
    let at = |fractions: &[f64]| -> Vec<f64> {
        fractions
            .iter()
            .zip(limits)
            .map(|(f, (lo, hi))| lo + f * (hi - lo))
            .collect()
    };
    let mut out = vec![at(&vec![0.5; n])];
    let levels = opts.grid_levels;
    if levels > 0 {
        let total = levels.checked_pow(n as u32).unwrap_or(usize::MAX);
        let mut idx = vec![0usize; n];
        for _ in 0..total {
            let f: Vec<f64> = idx
                .iter()
                .map(|&k| (k as f64 + 0.5) / levels as f64)
                .collect();
            if f.iter().any(|&v| v != 0.5) {
                out.push(at(&f));
            }
            for d in idx.iter_mut() {
                *d += 1;
                if *d < levels {
                    break;
                }
                *d = 0;
            }
        }
    }
    const PRIMES: [u64; 16] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53];
    for k in 1..=opts.extra_starts as u64 {
        let f: Vec<f64> = (0..n)
            .map(|d| halton(k, PRIMES[d % PRIMES.len()]))
            .collect();
        out.push(at(&f));
    }
    out
}

/// The `k`-th element of the van der Corput sequence in base `b`, in (0, 1).
fn halton(mut k: u64, b: u64) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while k > 0 {
        f /= b as f64;
        r += f * (k % b) as f64;
        k /= b;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Joint;
    use nalgebra::{Matrix4, Unit};

    fn check_jacobian(robot: &Robot, q: &[f64]) {
        let kin = Kinematics::new(robot);
        let mut cols = Vec::new();
        let p = kin
            .hand_and_jacobian(q, &mut cols)
            .unwrap_or_else(|e| panic!("{e}"));
        let h = 1e-6;
        for i in 0..q.len() {
            let (mut a, mut b) = (q.to_vec(), q.to_vec());
            a[i] += h;
            b[i] -= h;
            let pa = Vector3::from(robot.hand_position(&a).unwrap_or_else(|e| panic!("{e}")));
            let pb = Vector3::from(robot.hand_position(&b).unwrap_or_else(|e| panic!("{e}")));
            let fd = (pa - pb) / (2.0 * h);
            assert!(
                (fd - cols[i]).norm() < 1e-8,
                "joint {i}: {fd} vs {}",
                cols[i]
            );
        }
        let hp = Vector3::from(robot.hand_position(q).unwrap_or_else(|e| panic!("{e}")));
        assert!((hp - p).norm() < 1e-15);
    }

    #[test]
    fn the_analytic_jacobian_matches_finite_differences() {
        // A DH chain with a held joint between learned ones.
        let dh = |a: f64, d: f64, alpha: f64, offset: f64| JointModel::Dh {
            a,
            d,
            alpha,
            offset,
        };
        let joint = |name: &str, model, hold| Joint {
            name: name.into(),
            model,
            min: -2.0,
            max: 2.0,
            hold,
            range: None,
        };
        let base = Matrix4::new_rotation(Vector3::new(0.3, -0.2, 0.5));
        let robot = Robot::new(
            "dh",
            base,
            vec![
                joint("a", dh(0.1, 0.2, 1.2, 0.3), None),
                joint("b", dh(-0.05, 0.1, -0.7, 0.0), Some(0.4)),
                joint("c", dh(0.3, -0.1, 0.5, -1.0), None),
                joint("d", dh(0.2, 0.05, 0.0, 0.2), None),
            ],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        check_jacobian(&robot, &[0.3, -1.1, 0.7]);
        // A URDF-style chain: revolute joints with origins and tilted axes, a fixed joint.
        let origin = |x: f64, y: f64, z: f64, r: Vector3<f64>| {
            Matrix4::new_translation(&Vector3::new(x, y, z)) * Matrix4::new_rotation(r)
        };
        let rev = |o, axis: Vector3<f64>| JointModel::Revolute {
            origin: o,
            axis: Unit::new_normalize(axis),
        };
        let robot = Robot::new(
            "urdf",
            Matrix4::identity(),
            vec![
                joint(
                    "r1",
                    rev(
                        origin(0.1, 0.0, 0.2, Vector3::new(0.1, 0.2, 0.0)),
                        Vector3::z(),
                    ),
                    None,
                ),
                joint(
                    "r2",
                    rev(
                        origin(0.0, 0.3, 0.0, Vector3::new(0.0, 0.4, -0.3)),
                        Vector3::new(1.0, 1.0, 0.0),
                    ),
                    None,
                ),
                joint(
                    "f",
                    JointModel::Fixed {
                        origin: origin(0.2, 0.0, 0.1, Vector3::zeros()),
                    },
                    None,
                ),
                joint(
                    "r3",
                    rev(
                        origin(0.0, 0.0, 0.25, Vector3::new(0.5, 0.0, 0.0)),
                        Vector3::new(0.0, 1.0, 2.0),
                    ),
                    None,
                ),
                joint(
                    "f2",
                    JointModel::Fixed {
                        origin: origin(0.1, 0.1, 0.1, Vector3::zeros()),
                    },
                    None,
                ),
            ],
        )
        .unwrap_or_else(|e| panic!("{e}"));
        check_jacobian(&robot, &[0.4, -0.9, 1.3]);
    }

    #[test]
    fn the_starts_are_the_grid_the_mid_posture_and_halton_points() {
        let limits = [(0.0, 1.0), (-2.0, 2.0)];
        let opts = OracleOptions {
            grid_levels: 3,
            extra_starts: 5,
            ..OracleOptions::default()
        };
        let s = starts(&limits, &opts);
        // The mid posture once (it is also a grid point), 8 other grid points, 5 Halton.
        assert_eq!(s.len(), 1 + 8 + 5);
        assert_eq!(s[0], vec![0.5, 0.0]);
        assert!(
            s.iter()
                .all(|q| q[0] > 0.0 && q[0] < 1.0 && q[1] > -2.0 && q[1] < 2.0)
        );
        assert_eq!(halton(1, 2), 0.5);
        assert_eq!(halton(2, 3), 2.0 / 3.0);
        assert_eq!(halton(3, 2), 0.75);
    }
}
