//! Events per second, counted over windows of about a second.

use std::time::{Duration, Instant};

/// Counts events and reports their rate over the last complete window of at least a second.
#[derive(Debug, Clone)]
pub struct RateMeter {
    count: u64,
    window_count: u64,
    window_start: Instant,
    rate: f32,
}

impl RateMeter {
    /// A meter whose first window starts at `now`.
    pub fn new(now: Instant) -> Self {
        Self {
            count: 0,
            window_count: 0,
            window_start: now,
            rate: 0.0,
        }
    }

    /// Counts one event at `now`.
    pub fn count(&mut self, now: Instant) {
        self.count += 1;
        let window = now.duration_since(self.window_start);
        if window >= Duration::from_secs(1) {
            self.rate = (self.count - self.window_count) as f32 / window.as_secs_f32();
            self.window_count = self.count;
            self.window_start = now;
        }
    }

    /// Events per second over the last complete window (0 before the first one closes).
    pub fn rate(&self) -> f32 {
        self.rate
    }

    /// Events counted so far.
    pub fn total(&self) -> u64 {
        self.count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_the_rate_of_the_last_window() {
        let t0 = Instant::now();
        let mut m = RateMeter::new(t0);
        for k in 1..=100 {
            m.count(t0 + Duration::from_millis(10 * k));
        }
        assert_eq!(m.total(), 100);
        assert!((m.rate() - 100.0).abs() < 1e-3, "{}", m.rate());
        // A slower second window.
        for k in 1..=50 {
            m.count(t0 + Duration::from_millis(1000 + 20 * k));
        }
        assert!((m.rate() - 50.0).abs() < 1e-3, "{}", m.rate());
    }
}
