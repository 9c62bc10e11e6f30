//! Pursuing targets through the running system, one [`ReachRow`] per target.

use crate::client::{Client, status_skills};
use crate::error::{Error, Result};
use crate::{ReachRow, ReachStatus};
use skillfield_bus::{SelectionHeader, SkillState, SliceInbox, Status, TaskTable, now_ns};
use skillfield_skill::Relation;
use std::time::{Duration, Instant};

/// How a target is pursued and judged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReachOptions {
    /// Give up on a target after this long (status `timeout`).
    pub timeout: Duration,
    /// A settled hand within this distance of the target (m) is `converged`, farther
    /// `missed`.
    pub tolerance: f64,
    /// The hand has settled when it moved less than this (m) over `settle_window`.
    pub settle: f64,
    /// Window of the settle test.
    pub settle_window: Duration,
}

impl Default for ReachOptions {
    /// 10 s, 1 mm, 0.05 mm over 0.3 s: what `reach` uses.
    fn default() -> Self {
        ReachOptions {
            timeout: Duration::from_secs(10),
            tolerance: 1e-3,
            settle: 5e-5,
            settle_window: Duration::from_millis(300),
        }
    }
}

impl ReachOptions {
    /// Refuses values that cannot judge a target; the message starts with the option's name
    /// (`timeout`, `settle`, `settle-window`, `tolerance`: the CLI's flags without `--`).
    pub fn check(&self) -> Result<()> {
        if self.timeout.is_zero() {
            return Err(Error::Invalid("timeout must be > 0 s".into()));
        }
        if self.settle.is_nan() || self.settle <= 0.0 {
            return Err(Error::Invalid("settle must be a distance > 0 m".into()));
        }
        if self.settle_window.is_zero() {
            return Err(Error::Invalid("settle-window must be > 0 s".into()));
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(Error::Invalid(format!(
                "tolerance {}: a distance in metres, finite and >= 0 (default 0.001, 1 mm)",
                skillfield_population::shorten(&self.tolerance.to_string(), 60)
            )));
        }
        Ok(())
    }
}

/// The hand has arrived when it stays within this (m) of where it ends.
const ARRIVED_M: f64 = 1e-3;

/// The time (s) from which every hand position of `path` (seconds, hand) lies within `tol` of
/// `end`: when the arm arrived, without the settle test's window. 0 when it never left.
fn arrival(path: &[(f64, [f64; 3])], end: &[f64; 3], tol: f64) -> f64 {
    match path.iter().rposition(|(_, h)| distance(h, end) > tol) {
        Some(k) => path.get(k + 1).map_or(path[k].0, |p| p.0),
        None => 0.0,
    }
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// The commands an arbiter issued while a target was pursued, across its restarts: each
/// arbiter counts its commands from 0 under its own origin.
#[derive(Debug, Default)]
struct Cycles {
    last: Option<(u64, u64)>,
    total: u64,
}

impl Cycles {
    /// Takes a status's (origin, commands).
    fn see(&mut self, origin: u64, commands: u64) {
        self.total += match self.last {
            Some((o, c)) if o == origin => commands.saturating_sub(c),
            // A restarted arbiter: every command it issued was for this target (the first
            // status only sets the mark).
            Some(_) => commands,
            None => 0,
        };
        self.last = Some((origin, commands));
    }

    /// A status of another arbiter than the one before (it restarted).
    fn new_origin(&self, origin: u64) -> bool {
        self.last.is_some_and(|(o, _)| o != origin)
    }

    /// The arbiter of `s` has issued commands since the status before.
    fn commanding(&self, s: &Status) -> bool {
        s.has_solution.get()
            && self
                .last
                .is_some_and(|(o, c)| o == s.origin && s.commands > c)
    }
}

/// When the first command for a target came: the arbiter's first selection whose
/// superposition answered the task table that first held the target (or any selection of an
/// arbiter that started since).
fn first_command(s: &Status, set_ns: u64, table: &TaskTable) -> Option<f64> {
    let answered = s.origin != table.origin || s.selection_tasks_seq >= table.seq;
    (s.selection_ns > 0 && s.selection_ns >= set_ns && answered)
        .then(|| (s.selection_ns - set_ns) as f64 * 1e-9)
}

/// The settle test: the hand's positions over the window while commanded.
struct Settle {
    window: f64,
    trail: Vec<(Instant, [f64; 3])>,
}

impl Settle {
    /// Takes the hand at `now` (`followed`: commanded and no model pending; otherwise the
    /// window starts over); whether the hand has moved less than `settle` over a full window.
    fn see(&mut self, now: Instant, hand: [f64; 3], followed: bool, settle: f64) -> bool {
        if !followed {
            self.trail.clear();
        }
        self.trail.push((now, hand));
        let w = self.window;
        self.trail
            .retain(|(t, _)| now.duration_since(*t).as_secs_f64() <= w);
        let spread = self
            .trail
            .iter()
            .map(|(_, h)| distance(h, &hand))
            .fold(0.0, f64::max);
        let full = self
            .trail
            .first()
            .is_some_and(|(t, _)| now.duration_since(*t).as_secs_f64() >= w * 0.9);
        full && spread < settle
    }
}

/// Pursues targets one after another through the system a [`Client`] reaches.
pub struct Reacher<'a> {
    client: &'a Client,
    options: ReachOptions,
    joint_names: Vec<String>,
    selections: SliceInbox<SelectionHeader>,
    /// The newest status seen: where the arm is when the next target is set.
    newest: Option<Status>,
}

impl<'a> Reacher<'a> {
    /// A reacher whose rows name the motor field's joints `joint_names` (in its order).
    pub fn new(
        client: &'a Client,
        joint_names: Vec<String>,
        options: ReachOptions,
    ) -> Result<Self> {
        options.check()?;
        Ok(Reacher {
            client,
            options,
            joint_names,
            // The DNF's selection (Eq. 17 readout of its peak), recorded beside the reached
            // posture: what the field chose before the refinement moved the arm.
            selections: client.bus().slice_subscriber::<SelectionHeader>()?,
            newest: None,
        })
    }

    /// Takes a status seen before the first target (where the arm starts it from, should
    /// no newer one have come by then).
    pub fn seen(&mut self, status: Status) {
        self.newest = Some(status);
    }

    /// The options.
    pub fn options(&self) -> &ReachOptions {
        &self.options
    }

    /// Sets the target (`tasks`, each on a 1-D field, then the hand) and follows the system
    /// until the hand settles, the target times out or no solution forms. `between` is called
    /// every 10 ms while it waits (a launcher's supervision, say); its error ends the pursuit.
    pub fn pursue(
        &mut self,
        target: [f64; 3],
        tasks: &[(String, f64)],
        between: &mut dyn FnMut() -> Result<()>,
    ) -> Result<ReachRow> {
        let dof = self.joint_names.len();
        if let Some(s) = self.client.latest_status()? {
            self.newest = Some(s);
        }
        // The posture the arm starts this target from: with the final posture it gives the
        // minimum-time move.
        let start_joints: Vec<f64> = self
            .newest
            .map_or_else(|| vec![f64::NAN; dof], |s| s.state.joints[..dof].to_vec());
        for (c, v) in tasks {
            self.client.send_task(c, Some((&[*v], Relation::Equal)))?;
        }
        let set_ns = now_ns();
        let start = Instant::now();
        let table = self
            .client
            .send_task("hand", Some((&target, Relation::Equal)))?;
        let mut f = self.follow(start, set_ns, &table, target, between)?;
        let hand = f.last.state.hand;
        let selected = match self.selections.each_with(|h, _| *h)? {
            Some(h) if h.has_peak.get() && h.dof as usize == dof => h.posture[..dof].to_vec(),
            _ => vec![f64::NAN; dof],
        };
        Ok(ReachRow {
            target,
            tasks: tasks.to_vec(),
            joints: self
                .joint_names
                .iter()
                .cloned()
                .zip(f.last.state.joints[..dof].iter().copied())
                .collect(),
            hand,
            error_m: distance(&hand, &target),
            status: f.status,
            cycles: f.cycles.total,
            // The last status is of this target's superposition (the arbiter clears the count
            // when it changes).
            reselections: u64::from(f.last.reselections),
            set_unix_s: set_ns as f64 * 1e-9,
            seconds: start.elapsed().as_secs_f64(),
            arrived_s: arrival(&std::mem::take(&mut f.path), &hand, ARRIVED_M),
            first_command_s: f.first.unwrap_or(f64::NAN),
            selected,
            start: start_joints,
        })
    }

    /// Follows the statuses until the target ends.
    fn follow(
        &mut self,
        start: Instant,
        set_ns: u64,
        table: &TaskTable,
        target: [f64; 3],
        between: &mut dyn FnMut() -> Result<()>,
    ) -> Result<Followed> {
        let o = self.options;
        let (timeout, window) = (o.timeout.as_secs_f64(), o.settle_window.as_secs_f64());
        let mut cycles = Cycles::default();
        let mut first: Option<f64> = None;
        let mut settle = Settle {
            window,
            trail: Vec::new(),
        };
        // Every hand position of this target (seconds since it was set).
        let mut path: Vec<(f64, [f64; 3])> = Vec::new();
        let mut last_solution = start;
        let (status, last) = loop {
            std::thread::sleep(Duration::from_millis(10));
            between()?;
            let Some(s) = self.client.latest_status()? else {
                if start.elapsed().as_secs_f64() > timeout + 2.0 {
                    match self.newest {
                        Some(s) => break (ReachStatus::Timeout, s),
                        None => {
                            return Err(Error::NotRunning(
                                "the arbiter stopped reporting status".into(),
                            ));
                        }
                    }
                }
                continue;
            };
            self.newest = Some(s);
            let now = Instant::now();
            // A restarted arbiter starts without a peak: the second without a solution
            // counts from its first status.
            if cycles.new_origin(s.origin) {
                last_solution = now;
            }
            // A hand that is still while nothing is commanded (an arbiter that restarts, a
            // field that forms a new peak), or while a skill that has just started has its
            // local model pending, has not settled on anything.
            let commanding = cycles.commanding(&s);
            cycles.see(s.origin, s.commands);
            let pending = status_skills(&s)
                .iter()
                .any(|(_, k)| k.model_pending.get() && k.state.get() == Some(SkillState::Active));
            if first.is_none() {
                first = first_command(&s, set_ns, table);
            }
            if s.has_solution.get() {
                last_solution = now;
            }
            // Nor has it before a selection answered the target's task table: until then the
            // arbiter still commands the previous target's solution, and a still hand there
            // (a remote skill's answer on its way over the bridge) says nothing of this one.
            let answered = first.is_some();
            let still = settle.see(
                now,
                s.state.hand,
                commanding && !pending && answered,
                o.settle,
            );
            let elapsed = now.duration_since(start).as_secs_f64();
            path.push((elapsed, s.state.hand));
            if !s.has_solution.get() && now.duration_since(last_solution).as_secs_f64() > 1.0 {
                break (ReachStatus::NoSolution, s);
            }
            // While the arbiter still pursues the target (a stalled refinement selects
            // another solution), a still hand has not settled either.
            if still
                && elapsed > window * 1.5
                && s.has_solution.get()
                && !s.state.moving.get()
                && !s.searching.get()
            {
                let err = distance(&s.state.hand, &target);
                break (ReachStatus::settled(err, o.tolerance), s);
            }
            if elapsed > timeout {
                break (ReachStatus::Timeout, s);
            }
        };
        Ok(Followed {
            status,
            last,
            cycles,
            first,
            path,
        })
    }
}

/// How following one target ended.
struct Followed {
    status: ReachStatus,
    last: Status,
    cycles: Cycles,
    first: Option<f64>,
    path: Vec<(f64, [f64; 3])>,
}

/// `N targets: a converged, b missed, c timeout, d no-solution (converged: within T mm),
/// median error ..., max ...`.
pub fn summary(rows: &[ReachRow], tolerance: f64) -> String {
    let counts: Vec<String> = ReachStatus::ALL
        .iter()
        .map(|s| format!("{} {s}", rows.iter().filter(|r| r.status == *s).count()))
        .collect();
    let errs: Vec<f64> = rows.iter().map(|r| r.error_m).collect();
    format!(
        "{} targets: {} (converged: within {} mm), median error {:.2} mm, max {:.2} mm",
        rows.len(),
        counts.join(", "),
        tolerance * 1e3,
        crate::quantile(&errs, 0.5) * 1e3,
        crate::quantile(&errs, 1.0) * 1e3,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cycles_sum_across_an_arbiter_restart_and_never_wrap() {
        let mut c = Cycles::default();
        c.see(1, 100);
        c.see(1, 130);
        // A restarted arbiter counts from 0 again: its commands were all for this target.
        c.see(2, 5);
        c.see(2, 12);
        assert_eq!(c.total, 30 + 5 + 7);
        // A counter that went back within one origin adds nothing (no wrap).
        c.see(2, 3);
        assert_eq!(c.total, 42);
    }

    #[test]
    fn arrival_is_when_the_hand_stays_within_tolerance_of_the_end() {
        let end = [0.0, 0.0, 0.0];
        let path = [
            (0.0, [0.1, 0.0, 0.0]),
            (0.5, [0.0005, 0.0, 0.0]),
            (1.0, [0.002, 0.0, 0.0]),
            (1.5, [0.0002, 0.0, 0.0]),
            (2.0, [0.0, 0.0, 0.0]),
        ];
        assert_eq!(arrival(&path, &end, 1e-3), 1.5);
        assert_eq!(arrival(&path[3..], &end, 1e-3), 0.0);
    }

    #[test]
    fn bad_options_are_refused_naming_them() {
        let mut o = ReachOptions {
            tolerance: -1.0,
            ..ReachOptions::default()
        };
        assert!(o.check().unwrap_err().to_string().contains("tolerance -1"));
        o.tolerance = f64::NAN;
        assert!(o.check().unwrap_err().to_string().contains("tolerance NaN"));
        o.tolerance = 1e-3;
        assert!(o.check().is_ok());
        o.timeout = Duration::ZERO;
        assert!(o.check().unwrap_err().to_string().starts_with("timeout"));
        o.timeout = Duration::from_secs(1);
        o.settle = 0.0;
        assert!(o.check().unwrap_err().to_string().starts_with("settle "));
        o.settle = 5e-5;
        o.settle_window = Duration::ZERO;
        assert!(
            o.check()
                .unwrap_err()
                .to_string()
                .starts_with("settle-window")
        );
    }
}
