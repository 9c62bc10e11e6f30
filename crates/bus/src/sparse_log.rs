//! A log line said at most once per period, counting the ones left out: the processes that
//! take messages from outside (the bridge, the ROS 2 adapter) say what they drop or refuse,
//! and a sender that repeats the same fault a thousand times a second must not flood the log.

use std::time::{Duration, Instant};

/// When a line was last said and how many were left out since.
#[derive(Debug, Clone, Default)]
pub struct SparseLog {
    last: Option<Instant>,
    left_out: u64,
}

impl SparseLog {
    /// `Some(lines left out since the last one said)` if a line may be said now (at most one
    /// per `every`), else `None` (and this one is counted as left out).
    pub fn say(&mut self, every: Duration) -> Option<u64> {
        if self.last.is_some_and(|t| t.elapsed() < every) {
            self.left_out += 1;
            return None;
        }
        self.last = Some(Instant::now());
        Some(std::mem::take(&mut self.left_out))
    }

    /// Lines left out since the last one said.
    pub fn left_out(&self) -> u64 {
        self.left_out
    }

    /// Takes the next line as if `ago` had passed since the last one said (for tests).
    pub fn backdate(&mut self, ago: Duration) {
        self.last = self.last.and_then(|t| t.checked_sub(ago));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_a_period_with_the_count_of_the_others() {
        let mut s = SparseLog::default();
        let every = Duration::from_secs(60);
        assert_eq!(s.say(every), Some(0));
        for _ in 0..5 {
            assert_eq!(s.say(every), None);
        }
        assert_eq!(s.left_out(), 5);
        s.backdate(every);
        assert_eq!(s.say(every), Some(5));
        assert_eq!(s.left_out(), 0);
    }
}
