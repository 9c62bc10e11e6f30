//! The joint-limit margins of reached and selected postures against the limit, the best margin
//! of any posture that reaches each target exactly (Exp. 2's measure), and the reach's timing
//! against the minimum-time move.
//!
//! The limit comes from [`skillfield_kinematics::best_margin`], a constrained optimisation on
//! the robot's true kinematics: an oracle of the evaluation, like `reach`'s error column. No
//! skill and no arbiter uses it.

use anyhow::{Result, bail};
use skillfield_client::{ReachRow, ReachStatus};
use skillfield_kinematics::{OracleOptions, Robot, best_margin};
use std::collections::HashMap;

/// A results file's reach and timing, per row where the columns exist.
#[derive(Debug, Default)]
pub struct Timing {
    /// Rows.
    pub rows: usize,
    /// Rows with status `converged`.
    pub converged: usize,
    /// Hand errors (m).
    pub errors: Vec<f64>,
    /// `seconds` (s, including the settle test's window).
    pub seconds: Vec<f64>,
    /// The minimum-time move (s) of each row with `start_<joint>` columns.
    pub min_time: Vec<f64>,
    /// `seconds` / minimum time.
    pub seconds_ratio: Vec<f64>,
    /// `arrived_s` / minimum time.
    pub arrived_ratio: Vec<f64>,
    /// Largest joint distance (rad) between the selection and the final posture.
    pub walk: Vec<f64>,
}

/// Moves shorter than this (s) give no time ratio (the arm hardly had to move).
const SHORTEST_MOVE_S: f64 = 0.02;

/// The reach and timing of `reach`'s rows.
pub fn timing(robot: &Robot, results: &[ReachRow], max_velocity: f64) -> Result<Timing> {
    let largest = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let mut t = Timing {
        rows: results.len(),
        ..Timing::default()
    };
    for r in results {
        let fin = posture_of(robot, r)?;
        if r.status == ReachStatus::Converged {
            t.converged += 1;
        }
        t.errors.push(r.error_m);
        t.seconds.push(r.seconds);
        if r.selected.iter().all(|v| v.is_finite()) {
            t.walk.push(largest(&r.selected, &fin));
        }
        let min = largest(&r.start, &fin) / max_velocity;
        if min.is_finite() {
            t.min_time.push(min);
            if min >= SHORTEST_MOVE_S {
                t.seconds_ratio.push(r.seconds / min);
                t.arrived_ratio.push(r.arrived_s / min);
            }
        }
    }
    Ok(t)
}

/// A row's final posture, checked against the robot's joints (names and order).
fn posture_of(robot: &Robot, r: &ReachRow) -> Result<Vec<f64>> {
    let names = robot.joint_names();
    let have: Vec<&str> = r.joints.iter().map(|(j, _)| j.as_str()).collect();
    if have != names {
        bail!(
            "the results' joints {have:?} are not {}'s learned joints {names:?}",
            robot.name()
        );
    }
    Ok(r.posture())
}

/// The limits of Exp. 2's targets, computed once per distinct target.
pub struct Limits<'a> {
    robot: &'a Robot,
    opts: OracleOptions,
    cache: HashMap<[u64; 3], Option<f64>>,
}

impl<'a> Limits<'a> {
    /// Limits on `robot`.
    pub fn new(robot: &'a Robot) -> Self {
        Self {
            robot,
            opts: OracleOptions::default(),
            cache: HashMap::new(),
        }
    }

    /// The best joint-limit margin of a posture that puts the hand on `target` (within 0.1
    /// mm); `None` if no posture inside the limits reaches it.
    pub fn of(&mut self, target: [f64; 3]) -> Result<Option<f64>> {
        let key = target.map(f64::to_bits);
        if let Some(v) = self.cache.get(&key) {
            return Ok(*v);
        }
        let v = best_margin(self.robot, target, &self.opts)?.map(|b| b.margin);
        self.cache.insert(key, v);
        Ok(v)
    }
}

/// Margins of one results file, per row: (target, limit, reached margin, selected margin);
/// a posture with a NaN (no selection) gives `None`.
pub type Row = ([f64; 3], Option<f64>, Option<f64>, Option<f64>);

/// The margins and limits of `reach`'s rows.
pub fn rows(robot: &Robot, limits: &mut Limits<'_>, results: &[ReachRow]) -> Result<Vec<Row>> {
    let margin = |q: &[f64]| -> Result<Option<f64>> {
        Ok(if q.iter().all(|x| x.is_finite()) {
            Some(robot.limit_margin(q)?)
        } else {
            None
        })
    };
    let mut out = Vec::with_capacity(results.len());
    for r in results {
        let fin = posture_of(robot, r)?;
        out.push((
            r.target,
            limits.of(r.target)?,
            margin(&fin)?,
            margin(&r.selected)?,
        ));
    }
    Ok(out)
}

/// Mean of `a` over the rows where both `a` and `b` exist, and its ratio to the mean of `b`
/// there.
pub fn fraction(pairs: impl Iterator<Item = (Option<f64>, Option<f64>)>) -> (usize, f64, f64) {
    let (mut n, mut sa, mut sb) = (0usize, 0.0, 0.0);
    for (a, b) in pairs {
        if let (Some(a), Some(b)) = (a, b) {
            n += 1;
            sa += a;
            sb += b;
        }
    }
    let mean = if n > 0 { sa / n as f64 } else { f64::NAN };
    (n, mean, if sb > 0.0 { sa / sb } else { f64::NAN })
}
