//! When a process that ended is started again: a pure state machine, fed the exits and the
//! clock, that the launcher consults.

use skillfield_system::Restart;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// The restart rules of a launcher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RestartPolicy {
    /// The delay before the first restart (none: a crashed process's successor is what the
    /// system waits for).
    pub first_delay: Duration,
    /// The delay before the second, doubled on each further failure up to `max_delay`.
    pub second_delay: Duration,
    /// The longest delay.
    pub max_delay: Duration,
    /// A process that ran this long before failing starts again after the first delay.
    pub stable: Duration,
    /// More than `max_failures` failures within this window stop the system.
    pub window: Duration,
    /// See `window`.
    pub max_failures: usize,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self {
            first_delay: Duration::ZERO,
            second_delay: Duration::from_millis(100),
            max_delay: Duration::from_millis(3200),
            stable: Duration::from_secs(10),
            window: Duration::from_secs(60),
            max_failures: 5,
        }
    }
}

/// What to do about a process that ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Leave it ended: it exited cleanly, its policy is `never`, or it was asked to stop.
    Done,
    /// Start it again after this delay.
    RestartAfter(Duration),
    /// It failed this many times within the window: stop the system.
    GiveUp(usize),
}

/// One process's failures and its next delay.
#[derive(Debug, Clone)]
pub struct Backoff {
    policy: RestartPolicy,
    recent: VecDeque<Instant>,
    delay: Duration,
}

impl Backoff {
    /// No failures yet.
    pub fn new(policy: RestartPolicy) -> Self {
        Self {
            policy,
            recent: VecDeque::new(),
            delay: policy.first_delay,
        }
    }

    /// A process with restart policy `restart` ended at `now` after running `ran` (`failed`:
    /// a non-zero exit or a signal; `wanted`: it was asked to stop).
    pub fn on_exit(
        &mut self,
        restart: Restart,
        failed: bool,
        wanted: bool,
        ran: Duration,
        now: Instant,
    ) -> Decision {
        if !failed || wanted || restart == Restart::Never {
            return Decision::Done;
        }
        if ran >= self.policy.stable {
            self.delay = self.policy.first_delay;
        }
        self.recent.push_back(now);
        while self
            .recent
            .front()
            .is_some_and(|t| now.duration_since(*t) > self.policy.window)
        {
            self.recent.pop_front();
        }
        if self.recent.len() > self.policy.max_failures {
            return Decision::GiveUp(self.recent.len());
        }
        let d = self.delay;
        self.delay = if d < self.policy.second_delay {
            self.policy.second_delay
        } else {
            (d * 2).min(self.policy.max_delay)
        };
        Decision::RestartAfter(d)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn failures_back_off_doubling_and_too_many_give_up() {
        let mut b = Backoff::new(RestartPolicy::default());
        let t0 = Instant::now();
        let mut got = Vec::new();
        for k in 0..6u32 {
            got.push(b.on_exit(Restart::OnFailure, true, false, MS, t0 + k * 100 * MS));
        }
        let r = Decision::RestartAfter;
        assert_eq!(
            got,
            [
                r(Duration::ZERO),
                r(100 * MS),
                r(200 * MS),
                r(400 * MS),
                r(800 * MS),
                Decision::GiveUp(6)
            ]
        );
    }

    #[test]
    fn the_delay_stops_growing_and_old_failures_are_forgotten() {
        let p = RestartPolicy {
            max_failures: 100,
            ..RestartPolicy::default()
        };
        let mut b = Backoff::new(p);
        let t0 = Instant::now();
        let mut last = Decision::Done;
        for k in 0..9u32 {
            last = b.on_exit(Restart::OnFailure, true, false, MS, t0 + k * MS);
        }
        assert_eq!(last, Decision::RestartAfter(3200 * MS));
        // Five failures, then a quiet minute: the sixth is not too many.
        let mut b = Backoff::new(RestartPolicy::default());
        for k in 0..5u32 {
            b.on_exit(Restart::OnFailure, true, false, MS, t0 + k * MS);
        }
        let later = t0 + Duration::from_secs(61);
        assert!(matches!(
            b.on_exit(Restart::OnFailure, true, false, MS, later),
            Decision::RestartAfter(_)
        ));
    }

    #[test]
    fn a_process_that_ran_a_while_starts_again_at_once() {
        let mut b = Backoff::new(RestartPolicy::default());
        let t0 = Instant::now();
        for k in 0..3u32 {
            b.on_exit(Restart::OnFailure, true, false, MS, t0 + k * MS);
        }
        let d = b.on_exit(
            Restart::OnFailure,
            true,
            false,
            Duration::from_secs(10),
            t0 + 5 * MS,
        );
        assert_eq!(d, Decision::RestartAfter(Duration::ZERO));
    }

    #[test]
    fn clean_exits_stops_and_never_are_done() {
        let mut b = Backoff::new(RestartPolicy::default());
        let t0 = Instant::now();
        assert_eq!(
            b.on_exit(Restart::OnFailure, false, false, MS, t0),
            Decision::Done
        );
        assert_eq!(
            b.on_exit(Restart::OnFailure, true, true, MS, t0),
            Decision::Done
        );
        assert_eq!(
            b.on_exit(Restart::Never, true, false, MS, t0),
            Decision::Done
        );
        // None of them counted as a failure.
        assert_eq!(
            b.on_exit(Restart::OnFailure, true, false, MS, t0),
            Decision::RestartAfter(Duration::ZERO)
        );
    }
}
