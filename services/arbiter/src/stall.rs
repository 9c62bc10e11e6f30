//! Re-selection when the refinement stalls.
//!
//! The field holds every solution of the tasks (the manifold of Eq. 11), and the refinement
//! (Eq. 18) walks from the selected one downhill on the highest task's error. Where that walk
//! ends short of the target (a joint pinned at the end of its learned range, a local minimum
//! of one branch of the manifold), the target is not out of reach: another branch may reach
//! it. So when the command and the arm have stood still for a while with the highest task's
//! error above a threshold, the field is reset and its input (the superposition, Eq. 19)
//! cleared around the selections tried and where their refinements ended, and the DNF selects
//! again among what is left. After the last try the best command seen is taken back. A new
//! superposition (a new target, a skill joining or leaving) forgets what was tried.

use std::time::{Duration, Instant};

/// How the arbiter re-selects on a stall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StallSettings {
    /// Re-selections per superposition (0: off).
    pub tries: u32,
    /// The highest task's error (its task grid steps, Euclidean) above which a still
    /// refinement counts as stalled.
    pub error: f64,
    /// How long the command and the arm must stand still.
    pub window: Duration,
    /// Or how long the error may go without a new best (by the factor `progress`): a
    /// refinement that oscillates about a point short of the target, the arm following it.
    /// Only time with the arm near the command counts (see `near`).
    pub progress_window: Duration,
    /// After a calm verdict, the refinement steps only with the arm at the command, a
    /// step every few hundred milliseconds: its progress is then judged over this many
    /// steps (changes of the command) without a new best instead of over the window.
    pub calm_steps: u32,
    /// A new best error is at most this fraction of the previous best.
    pub progress: f64,
    /// The progress window runs only while the arm is within this (motor grid steps, every
    /// joint) of the command, and stands still while it is farther: an arm on its way to a
    /// new selection far off is no oscillation, and a refinement whose command leaps ahead
    /// of the arm now and then is not thereby given a new window.
    pub near: f64,
    /// The command counts as still while it stays within this (motor grid steps, every joint)
    /// of where the window started.
    pub still: f64,
    /// The input is cleared within this (motor grid steps, every joint) of each selection
    /// tried and of the command its refinement ended at.
    pub radius: f64,
    /// A re-selection whose field forms no peak within this gives up: the input is restored.
    pub forming: Duration,
    /// Or how many times the error may swing from at most `error` to above `swing_error`,
    /// with the arm near the command and moving, before the refinement calms: a refinement
    /// that reaches the target and is walked off it again and again (a lower task's steps
    /// under the lookahead, the arm behind them), whose dips below `error` would start the
    /// progress window over (0: off).
    pub swings: u32,
    /// The error (task grid steps) a swing rises above: well above `error`, so that the
    /// error's jitter about the threshold while it converges is no swing.
    pub swing_error: f64,
}

impl Default for StallSettings {
    fn default() -> Self {
        Self {
            tries: 3,
            error: 0.02,
            window: Duration::from_millis(200),
            progress_window: Duration::from_millis(600),
            calm_steps: 6,
            progress: 0.9,
            near: 1.0,
            still: 0.05,
            radius: 1.5,
            forming: Duration::from_millis(500),
            swings: 3,
            swing_error: 0.1,
        }
    }
}

/// What the stall watch asks the arbiter to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Go on refining.
    Refine,
    /// The refinement oscillates, or swings off the target and back, while the arm follows
    /// it: from now on (for this superposition) refine only with the arm at the command, then
    /// watch again.
    Calm,
    /// Reset the field and select again, with the input cleared around what was tried.
    Reselect,
    /// No try is left: command this (rad), the best command seen.
    TakeBest(Vec<f64>),
}

/// What has been tried for the current superposition.
#[derive(Debug)]
pub struct Stall {
    settings: StallSettings,
    /// Grid coordinates (motor field) around which the input is cleared.
    avoid: Vec<Vec<f64>>,
    /// Re-selections so far.
    tries: u32,
    /// The highest task's error at each stall and the command then (rad).
    stalls: Vec<(f64, Vec<f64>)>,
    /// Start of the current still window: when, and the command then (grid coordinates).
    window: Option<(Instant, Vec<f64>)>,
    /// The best error of this selection's refinement so far, and the progress clock and
    /// the steps then.
    best: Option<(f64, Duration, u32)>,
    /// Changes of the command over the refining ticks.
    steps: u32,
    /// The command (grid coordinates) at the last refining tick.
    last: Option<Vec<f64>>,
    /// The progress clock: refining time with the arm near the command.
    clock: Duration,
    /// The last tick the clock ran to (`None`: it stands).
    clock_at: Option<Instant>,
    /// A [`Verdict::Calm`] was given.
    calmed: bool,
    /// The tries are used up (or off): the refinement goes on where it is.
    done: bool,
    /// A re-selection waits for its peak, since then.
    forming_since: Option<Instant>,
    /// The highest task's error at the last refining tick.
    error: Option<f64>,
    /// The error has been at or below the threshold since the last swing counted.
    below: bool,
    /// Times the error rose from the threshold to above `swing_error`, the arm near the
    /// command.
    swings: u32,
}

impl Stall {
    /// Nothing tried yet.
    pub fn new(settings: StallSettings) -> Self {
        Self {
            settings,
            avoid: Vec::new(),
            tries: 0,
            stalls: Vec::new(),
            window: None,
            best: None,
            clock: Duration::ZERO,
            clock_at: None,
            steps: 0,
            last: None,
            calmed: false,
            done: settings.tries == 0,
            forming_since: None,
            error: None,
            below: false,
            swings: 0,
        }
    }

    /// Forgets what was tried (a new superposition).
    pub fn clear(&mut self) {
        *self = Self::new(self.settings);
    }

    /// Re-selections since the last [`Stall::clear`].
    pub fn tries(&self) -> u32 {
        self.tries
    }

    /// Whether the highest task's target is still pursued: a re-selection is forming, or the
    /// error is above the threshold with tries left (a stall would re-select).
    pub fn searching(&self) -> bool {
        self.forming_since.is_some()
            || (!self.done && self.error.is_some_and(|e| e > self.settings.error))
    }

    /// Whether the refinement is to step only with the arm at the command (a
    /// [`Verdict::Calm`] was given for this superposition).
    pub fn calmed(&self) -> bool {
        self.calmed
    }

    /// Whether a re-selection waits for its peak.
    pub fn forming(&self) -> bool {
        self.forming_since.is_some()
    }

    /// Whether the input is to be cleared somewhere.
    #[cfg(test)]
    pub fn masks(&self) -> bool {
        !self.avoid.is_empty()
    }

    /// One refining tick: the command (grid coordinates and rad), whether the arm moves and
    /// how far it is from the command (motor grid steps, the largest over the joints), and
    /// the highest task's error (`None`: no task with a local model to judge by).
    pub fn watch(
        &mut self,
        now: Instant,
        (grid, command): (&[f64], &[f64]),
        (moving, lead): (bool, f64),
        error: Option<f64>,
    ) -> Verdict {
        self.error = error;
        if self.last.as_deref().is_some_and(|l| l != grid) {
            self.steps += 1;
        }
        self.last = Some(grid.to_vec());
        let Some(e) = error.filter(|e| *e > self.settings.error && !self.done) else {
            self.below |= error.is_some();
            self.restart_progress();
            return Verdict::Refine;
        };
        if lead > self.settings.near {
            // On its way to a command far off: neither still nor oscillating; the progress
            // clock stands.
            self.window = None;
            self.clock_at = None;
            return Verdict::Refine;
        }
        if let Some(t) = self.clock_at {
            self.clock += now.saturating_duration_since(t);
        }
        self.clock_at = Some(now);
        // Far above the threshold after a dip below it: one more swing.
        if self.below && e > self.settings.swing_error {
            self.below = false;
            self.swings += 1;
        }
        let swung = self.settings.swings > 0 && self.swings >= self.settings.swings;
        // A new best restarts the progress window.
        if !self
            .best
            .is_some_and(|(b, _, _)| e > b * self.settings.progress)
        {
            self.best = Some((e, self.clock, self.steps));
        }
        let stuck = self.best.is_some_and(|(_, c, k)| {
            if self.calmed {
                self.steps - k >= self.settings.calm_steps
            } else {
                self.clock - c >= self.settings.progress_window
            }
        });
        if (swung || stuck) && moving && !self.calmed {
            self.calmed = true;
            self.restart_progress();
            return Verdict::Calm;
        }
        if stuck {
            return self.stalled(e, command);
        }
        // Still since the window's start, if the command has stayed within reach of it.
        let still_since = self.window.as_ref().and_then(|(t, g)| {
            let near = g
                .iter()
                .zip(grid)
                .all(|(a, b)| (a - b).abs() <= self.settings.still);
            (!moving && near).then_some(*t)
        });
        match still_since {
            None => {
                self.window = Some((now, grid.to_vec()));
                Verdict::Refine
            }
            Some(t) if now.duration_since(t) < self.settings.window => Verdict::Refine,
            Some(_) => self.stalled(e, command),
        }
    }

    /// The refinement stalled with error `e` at `command` (rad).
    fn stalled(&mut self, e: f64, command: &[f64]) -> Verdict {
        self.restart_progress();
        self.stalls.push((e, command.to_vec()));
        if self.tries >= self.settings.tries {
            self.done = true;
            let best = self
                .stalls
                .iter()
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map_or_else(|| command.to_vec(), |(_, c)| c.clone());
            return Verdict::TakeBest(best);
        }
        Verdict::Reselect
    }

    /// A re-selection starts at `now`: the input is cleared around the selection `selected`
    /// and the command `grid` its refinement ended at (grid coordinates).
    pub fn begin(&mut self, now: Instant, selected: Option<Vec<f64>>, grid: Vec<f64>) {
        self.tries += 1;
        self.avoid.extend(selected);
        self.avoid.push(grid);
        self.forming_since = Some(now);
        self.restart_progress();
        self.below = false;
        self.swings = 0;
    }

    /// A selection formed and is commanded: its refinement starts a new progress window.
    pub fn formed(&mut self) {
        self.forming_since = None;
        self.restart_progress();
    }

    /// The still window and the progress window start over (at the next refining tick).
    fn restart_progress(&mut self) {
        self.window = None;
        self.best = None;
        self.clock_at = None;
    }

    /// Whether a re-selection has waited longer than allowed for its peak at `now`; if so it
    /// gives up: the input is no longer cleared and no try is left.
    pub fn give_up_forming(&mut self, now: Instant) -> bool {
        let late = self
            .forming_since
            .is_some_and(|t| now.duration_since(t) > self.settings.forming);
        if late {
            self.forming_since = None;
            self.avoid.clear();
            self.done = true;
        }
        late
    }

    /// Clears from `input` (flat unit index, value) the units within the radius of what was
    /// tried; `strides` are the motor field's row-major strides.
    pub fn mask(&self, input: &mut Vec<(u32, f32)>, strides: &[usize]) {
        if self.avoid.is_empty() {
            return;
        }
        let r = self.settings.radius;
        input.retain(|&(index, _)| {
            !self.avoid.iter().any(|a| {
                let mut rest = index as usize;
                strides.iter().zip(a).all(|(&st, &x)| {
                    let c = rest / st;
                    rest %= st;
                    (x - c as f64).abs() <= r
                })
            })
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(t0: Instant, k: u64) -> Instant {
        t0 + Duration::from_millis(k)
    }

    #[test]
    fn a_still_command_above_the_threshold_reselects_then_takes_the_best() {
        let t0 = Instant::now();
        let mut s = Stall::new(StallSettings {
            tries: 2,
            ..StallSettings::default()
        });
        let g = [1.0, 2.0];
        // Moving arm: no stall however long.
        for k in 0..50 {
            assert_eq!(
                s.watch(ms(t0, 10 * k), (&g, &g), (true, 0.0), Some(0.5)),
                Verdict::Refine
            );
        }
        assert!(s.searching());
        // Still for the window: a re-selection.
        let mut k = 600;
        let mut verdict = Verdict::Refine;
        while verdict == Verdict::Refine {
            verdict = s.watch(ms(t0, k), (&g, &[0.1, 0.2]), (false, 0.0), Some(0.5));
            k += 10;
            assert!(k < 1000, "no stall after the window");
        }
        assert_eq!(verdict, Verdict::Reselect);
        s.begin(ms(t0, k), Some(vec![1.0, 2.0]), g.to_vec());
        assert!(s.searching() && s.masks());
        s.formed();
        // The second branch stalls closer, the third farther: the second is taken back.
        for (err, cmd) in [(0.1, [0.3, 0.4]), (0.3, [0.5, 0.6])] {
            let mut v = Verdict::Refine;
            let start = k;
            while v == Verdict::Refine {
                v = s.watch(ms(t0, k), (&[5.0, 5.0], &cmd), (false, 0.0), Some(err));
                k += 10;
                assert!(k < start + 400);
            }
            if s.tries() < 2 {
                assert_eq!(v, Verdict::Reselect);
                s.begin(ms(t0, k), None, vec![5.0, 5.0]);
                s.formed();
            } else {
                assert_eq!(v, Verdict::TakeBest(vec![0.3, 0.4]));
            }
        }
        assert_eq!(s.tries(), 2);
        assert!(!s.searching(), "no try left: no longer searching");
        // Done: no more verdicts until cleared.
        for j in 0..100 {
            assert_eq!(
                s.watch(ms(t0, k + 10 * j), (&g, &g), (false, 0.0), Some(0.5)),
                Verdict::Refine
            );
        }
        s.clear();
        assert_eq!(s.tries(), 0);
        assert!(!s.masks());
    }

    #[test]
    fn an_oscillation_without_progress_is_a_stall_and_steady_progress_is_not() {
        let t0 = Instant::now();
        let mut s = Stall::new(StallSettings::default());
        // The command and the arm move all the time, the error oscillates between 0.3 and
        // 0.8 grid steps: no new best after the first second.
        let mut verdict = Verdict::Refine;
        let mut k = 0u64;
        while verdict == Verdict::Refine {
            let g = [(k % 7) as f64 * 0.3, 0.0];
            let e = 0.55 + 0.25 * ((k as f64) * 0.7).sin();
            verdict = s.watch(ms(t0, 10 * k), (&g, &g), (true, 0.0), Some(e));
            k += 1;
            assert!(k < 300, "no verdict in 3 s");
        }
        // First calm, then, as it goes on, a re-selection.
        assert_eq!(verdict, Verdict::Calm);
        assert!(
            k * 10 >= StallSettings::default().progress_window.as_millis() as u64,
            "not before the progress window: {} ms",
            k * 10
        );
        // Calmed, the command steps only with the arm at it, here every 300 ms: progress is
        // judged over steps, so the stall comes after `calm_steps` steps without a new best,
        // not after the progress window.
        let calm_at = k;
        let step_of = |k: u64| (k - calm_at) / 30;
        verdict = Verdict::Refine;
        while verdict == Verdict::Refine {
            let g = [(step_of(k) % 7) as f64 * 0.3, 1.0];
            let e = 0.55 + 0.25 * ((step_of(k) as f64) * 0.7).sin();
            verdict = s.watch(ms(t0, 10 * k), (&g, &g), (true, 0.0), Some(e));
            k += 1;
            assert!(k < calm_at + 600, "no stall in 6 s");
        }
        assert_eq!(verdict, Verdict::Reselect);
        let steps = step_of(k - 1);
        assert!(
            steps >= u64::from(StallSettings::default().calm_steps),
            "a stall after {steps} steps"
        );
        // Calmed, a step every 800 ms (longer than the progress window) that brings the
        // error down by a fifth each time is progress however long it takes.
        let mut s = Stall::new(StallSettings::default());
        for k in 0..300u64 {
            let e = 0.55 + 0.25 * ((k as f64) * 0.7).sin();
            let g = [(k % 7) as f64 * 0.3, 0.0];
            if s.watch(ms(t0, 10 * k), (&g, &g), (true, 0.0), Some(e)) == Verdict::Calm {
                break;
            }
        }
        assert!(s.calmed());
        for k in 0..600u64 {
            let step = k / 80;
            let g = [step as f64 * 0.1, 2.0];
            let e = 0.5 * 0.8f64.powi(step as i32);
            assert_eq!(
                s.watch(ms(t0, 3000 + 10 * k), (&g, &g), (true, 0.0), Some(e)),
                Verdict::Refine,
                "tick {k}, error {e}"
            );
        }
        // The same oscillation with the command leaping 1.5 grid steps ahead of the arm on
        // every fifth tick: those ticks stop the progress clock but do not start it over.
        let mut s = Stall::new(StallSettings::default());
        let mut near_ms = 0;
        let calm = (0..600u64).find(|&k| {
            let g = [(k % 7) as f64 * 0.3, 0.0];
            let e = 0.55 + 0.25 * ((k as f64) * 0.7).sin();
            let lead = if k % 5 == 0 { 1.5 } else { 0.2 };
            near_ms += u64::from(k % 5 != 0 && k % 5 != 1) * 10;
            s.watch(ms(t0, 10 * k), (&g, &g), (true, lead), Some(e)) == Verdict::Calm
        });
        let calm = calm.expect("calm within 6 s");
        assert!(
            near_ms >= StallSettings::default().progress_window.as_millis() as u64,
            "calm at tick {calm} after {near_ms} ms near the command"
        );
        assert!(calm * 10 < 2000, "calm only at {} ms", calm * 10);
        // An arm on its way to a command far off (2 grid steps) is neither still nor
        // oscillating, however long its error stays.
        let mut s = Stall::new(StallSettings::default());
        for k in 0..300u64 {
            let g = [1.0, 0.0];
            assert_eq!(
                s.watch(ms(t0, 10 * k), (&g, &g), (false, 2.0), Some(0.5)),
                Verdict::Refine
            );
            assert!(s.searching());
        }
        // An error that halves every 100 ms while the arm moves is progress: no stall.
        let mut s = Stall::new(StallSettings::default());
        for k in 0..60u64 {
            let g = [k as f64 * 0.3, 0.0];
            let e = 4.0 * 0.5f64.powf(k as f64 / 10.0);
            assert_eq!(
                s.watch(ms(t0, 10 * k), (&g, &g), (true, 0.0), Some(e)),
                Verdict::Refine
            );
        }
    }

    #[test]
    fn an_error_that_swings_off_the_target_and_back_calms_after_a_few_swings() {
        let t0 = Instant::now();
        // After a 300 ms approach the error dips below the threshold and swings out to 0.24
        // grid steps again every 300 ms (shorter than the progress window, which each dip
        // starts over), the arm moving 0.3 grid steps behind the command.
        let swing = |k: u64| if k >= 30 && k % 30 < 5 { 0.01 } else { 0.24 };
        let run = |settings: StallSettings| {
            let mut s = Stall::new(settings);
            (0..500u64).find(|&k| {
                let g = [k as f64 * 0.01, 0.0];
                s.watch(ms(t0, 10 * k), (&g, &g), (true, 0.3), Some(swing(k))) == Verdict::Calm
            })
        };
        // The first approach (no dip yet) and the first two swings go on refining; the third
        // swing calms.
        assert_eq!(run(StallSettings::default()), Some(3 * 30 + 5));
        // Without the swing count, the dips keep the progress window from ever running out.
        let off = StallSettings {
            swings: 0,
            ..StallSettings::default()
        };
        assert_eq!(run(off), None);
        // An error that jitters about the threshold (0.01 and 0.05 in turn, every 50 ms)
        // swings nowhere far: no calm.
        let mut s = Stall::new(StallSettings::default());
        for k in 0..300u64 {
            let e = if k % 10 < 5 { 0.01 } else { 0.05 };
            let g = [k as f64 * 0.01, 0.0];
            let v = s.watch(ms(t0, 10 * k), (&g, &g), (true, 0.3), Some(e));
            assert_ne!(v, Verdict::Calm, "tick {k}");
        }
        // One dip and one rise (an arm passing through the target on its way) is no swing
        // to calm on.
        let mut s = Stall::new(StallSettings::default());
        for k in 0..100u64 {
            let e = if k == 10 {
                0.01
            } else {
                0.24 * (1.0 - k as f64 / 200.0)
            };
            let g = [k as f64 * 0.1, 0.0];
            assert_eq!(
                s.watch(ms(t0, 10 * k), (&g, &g), (true, 0.3), Some(e)),
                Verdict::Refine,
                "tick {k}"
            );
        }
    }

    #[test]
    fn an_error_below_the_threshold_or_a_command_on_the_move_is_no_stall() {
        let t0 = Instant::now();
        let mut s = Stall::new(StallSettings::default());
        for k in 0..200 {
            let g = [0.0, 0.0];
            assert_eq!(
                s.watch(ms(t0, 10 * k), (&g, &g), (false, 0.0), Some(0.01)),
                Verdict::Refine
            );
            assert_eq!(
                s.watch(ms(t0, 10 * k), (&g, &g), (false, 0.0), None),
                Verdict::Refine
            );
        }
        assert!(!s.searching());
        // A command on the move with the error steady: a stall only after the progress
        // window (the oscillation test above).
        for k in 0..50 {
            let g = [0.1 * k as f64, 0.0];
            assert_eq!(
                s.watch(ms(t0, 10 * k), (&g, &g), (false, 0.0), Some(1.0)),
                Verdict::Refine
            );
        }
        let mut off = Stall::new(StallSettings {
            tries: 0,
            ..StallSettings::default()
        });
        for k in 0..200 {
            let g = [0.0, 0.0];
            assert_eq!(
                off.watch(ms(t0, 10 * k), (&g, &g), (false, 0.0), Some(1.0)),
                Verdict::Refine
            );
        }
        assert!(!off.searching());
    }

    #[test]
    fn the_mask_clears_units_within_the_radius_of_what_was_tried() {
        let t0 = Instant::now();
        let mut s = Stall::new(StallSettings::default());
        // A 10 x 10 field, every unit with input.
        let strides = [10, 1];
        let mut input: Vec<(u32, f32)> = (0..100).map(|i| (i, 1.0)).collect();
        s.begin(t0, Some(vec![2.0, 2.0]), vec![9.0, 0.4]);
        s.mask(&mut input, &strides);
        let gone = |r: usize, c: usize| !input.iter().any(|&(i, _)| i as usize == r * 10 + c);
        // Within 1.5 of (2, 2): rows and columns 1..=3; of (9, 0.4): rows 8..=9, columns 0..=1.
        assert_eq!(input.len(), 100 - 9 - 4);
        assert!(gone(1, 1) && gone(3, 3) && gone(9, 0) && gone(8, 1));
        assert!(!gone(0, 0) && !gone(4, 2) && !gone(9, 2) && !gone(7, 0));
        // A re-selection that forms no peak gives up and restores the input.
        assert!(!s.give_up_forming(t0 + Duration::from_millis(100)));
        assert!(s.give_up_forming(t0 + Duration::from_secs(1)));
        assert!(!s.masks() && !s.searching());
    }
}
