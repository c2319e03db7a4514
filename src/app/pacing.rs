//! Pacing statistics of a real-time loop: how late each tick started
//! against its due time, and how far each period between two ticks was
//! from the nominal one. Fixed-size histograms (no allocation after
//! start), summarised on demand; used by `sitl --pacing-log` to report the
//! loop's timing from the vehicle side without touching the control core.

use std::time::{Duration, Instant};

/// Histogram resolution and range: 5 µs buckets up to 20 ms, then overflow.
const BUCKET_US: u64 = 5;
const BUCKETS: usize = 4000;

/// A histogram of non-negative durations in microseconds.
#[derive(Clone)]
struct Histogram {
    counts: Box<[u32; BUCKETS + 1]>,
    n: u64,
    max_us: u64,
}

impl Histogram {
    fn new() -> Self {
        Histogram {
            counts: Box::new([0; BUCKETS + 1]),
            n: 0,
            max_us: 0,
        }
    }

    fn add(&mut self, us: u64) {
        let b = ((us / BUCKET_US) as usize).min(BUCKETS);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.n += 1;
        self.max_us = self.max_us.max(us);
    }

    /// The q-quantile (upper edge of its bucket), in µs.
    fn quantile(&self, q: f64) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let want = ((self.n as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (b, c) in self.counts.iter().enumerate() {
            seen += u64::from(*c);
            if seen >= want {
                return if b == BUCKETS {
                    self.max_us
                } else {
                    ((b as u64 + 1) * BUCKET_US).min(self.max_us)
                };
            }
        }
        self.max_us
    }

    fn clear(&mut self) {
        self.counts.fill(0);
        self.n = 0;
        self.max_us = 0;
    }
}

/// Tick lateness and period error over a reporting window.
pub struct PacingStats {
    lateness: Histogram,
    period_err: Histogram,
    last_start: Option<Instant>,
    /// Ticks that started more than one nominal period late.
    behind: u64,
    window_start: Instant,
}

/// One window's figures (µs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacingSummary {
    pub ticks: u64,
    pub late_p50_us: u64,
    pub late_p99_us: u64,
    pub late_max_us: u64,
    pub period_err_p50_us: u64,
    pub period_err_p99_us: u64,
    pub period_err_max_us: u64,
    pub behind: u64,
}

impl std::fmt::Display for PacingSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ticks={} late_us p50={} p99={} max={} period_err_us p50={} p99={} max={} behind={}",
            self.ticks,
            self.late_p50_us,
            self.late_p99_us,
            self.late_max_us,
            self.period_err_p50_us,
            self.period_err_p99_us,
            self.period_err_max_us,
            self.behind
        )
    }
}

impl Default for PacingStats {
    fn default() -> Self {
        Self::new()
    }
}

impl PacingStats {
    pub fn new() -> Self {
        PacingStats {
            lateness: Histogram::new(),
            period_err: Histogram::new(),
            last_start: None,
            behind: 0,
            window_start: Instant::now(),
        }
    }

    /// A tick due at `due` started at `started`; ticks are `period` apart.
    pub fn record(&mut self, due: Instant, started: Instant, period: Duration) {
        let late = started.saturating_duration_since(due);
        self.lateness.add(late.as_micros() as u64);
        if late > period {
            self.behind += 1;
        }
        if let Some(prev) = self.last_start {
            let interval = started.saturating_duration_since(prev);
            let err = interval.abs_diff(period);
            self.period_err.add(err.as_micros() as u64);
        }
        self.last_start = Some(started);
    }

    /// Wall time since the window started.
    pub fn window(&self) -> Duration {
        self.window_start.elapsed()
    }

    /// The window's figures; starts a new window.
    pub fn take(&mut self) -> PacingSummary {
        let s = PacingSummary {
            ticks: self.lateness.n,
            late_p50_us: self.lateness.quantile(0.5),
            late_p99_us: self.lateness.quantile(0.99),
            late_max_us: self.lateness.max_us,
            period_err_p50_us: self.period_err.quantile(0.5),
            period_err_p99_us: self.period_err.quantile(0.99),
            period_err_max_us: self.period_err.max_us,
            behind: self.behind,
        };
        self.lateness.clear();
        self.period_err.clear();
        self.behind = 0;
        self.window_start = Instant::now();
        s
    }
}

pub use crate::io::sched::request_short_slice;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_known_lateness() {
        let mut p = PacingStats::new();
        let t0 = Instant::now();
        let period = Duration::from_millis(50);
        for k in 0..100u32 {
            let due = t0 + period * k;
            // 99 ticks 100 µs late, one 3 ms late.
            let late = if k == 50 { 3000 } else { 100 };
            p.record(due, due + Duration::from_micros(late), period);
        }
        let s = p.take();
        assert_eq!(s.ticks, 100);
        // Quantiles are bucket upper edges (5 µs buckets).
        assert!((100..=105).contains(&s.late_p50_us), "{s}");
        assert!((100..=105).contains(&s.late_p99_us), "{s}");
        assert_eq!(s.late_max_us, 3000);
        assert_eq!(s.period_err_max_us, 2900);
        assert_eq!(s.behind, 0);
        assert_eq!(p.take().ticks, 0);
    }
}
