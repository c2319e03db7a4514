//! How much periodic telemetry a link may carry per second of wall time.
//!
//! Streams and heartbeats are scheduled on simulated (vehicle) time, so at
//! a speed-up of 100 a 4 Hz stream is 400 messages per wall second. Below a
//! link's budget every one of them goes out exactly on simulated time;
//! above it, every stream of the link is thinned by the same factor (their
//! ratios stay as asked) and the heartbeat last, so that a client at
//! `--speedup MAX` is not buried. Answers (PARAM_VALUE, COMMAND_ACK, the
//! mission protocol, STATUSTEXT) never pass through here.
//!
//! The demand is measured, not predicted: every message that falls due is
//! counted, sent or not, over a short window of wall time, and the next
//! window's keep fractions follow from it. Without a wall clock (lockstep
//! tests, headless runs) nothing is thinned.

/// Messages per wall second a link carries by default: all the default
/// streams at a speed-up of 100 (about 4,200) or ten streams at 50 Hz at
/// a speed-up of 10 (5,000, plus the heartbeat), with room to spare; a
/// pymavlink client parses about 25,000 a second on one core.
pub const DEFAULT_BUDGET_MSGS_PER_S: f64 = 6000.0;

/// The smallest budget a link may be given: a heartbeat and a few streams
/// at speed-up 1 over a slow radio.
pub const MIN_BUDGET_MSGS_PER_S: f64 = 5.0;

/// Wall time over which the demand is measured before the keep fractions
/// are set anew (s), at least: short enough to follow a change of rates…
const WINDOW_S: f64 = 0.25;
/// …while counting enough messages for a steady figure (a slow radio at
/// speed-up 1 takes seconds to count them)…
const WINDOW_MIN_COUNT: f64 = 100.0;
/// …but never longer than this (s).
const WINDOW_MAX_S: f64 = 5.0;

/// The share of the budget the heartbeat may take before it is thinned
/// too: it is thinned last, but not at the price of every stream.
const HEARTBEAT_SHARE: f64 = 0.5;

/// What a link's budget decided at the end of a window, for the log and
/// the ground station.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thinning {
    /// Fraction of each stream's messages sent (1 = all).
    pub stream_keep: f64,
    /// Fraction of the heartbeats sent.
    pub heartbeat_keep: f64,
    /// Periodic messages that fell due per wall second.
    pub demand_msgs_per_s: f64,
    /// The link's budget.
    pub budget_msgs_per_s: f64,
}

/// One link's telemetry budget.
#[derive(Debug, Clone)]
pub struct LinkBudget {
    budget_msgs_per_s: f64,
    window_start_s: Option<f64>,
    due_streams: u32,
    due_heartbeats: u32,
    stream_keep: f64,
    heartbeat_keep: f64,
    /// Per message id, the credit that spreads a fraction over the
    /// messages due: a message goes out when its credit reaches one.
    credit: Vec<(u32, f64)>,
    heartbeat_credit: f64,
    /// Whether thinning was already announced on this link.
    announced: bool,
}

impl Default for LinkBudget {
    fn default() -> Self {
        Self::new(DEFAULT_BUDGET_MSGS_PER_S)
    }
}

impl LinkBudget {
    /// A budget of `msgs_per_s` (clamped to at least
    /// [`MIN_BUDGET_MSGS_PER_S`]; a NaN is the default).
    pub fn new(msgs_per_s: f64) -> Self {
        let budget = if msgs_per_s.is_nan() {
            DEFAULT_BUDGET_MSGS_PER_S
        } else {
            msgs_per_s.max(MIN_BUDGET_MSGS_PER_S)
        };
        LinkBudget {
            budget_msgs_per_s: budget,
            window_start_s: None,
            due_streams: 0,
            due_heartbeats: 0,
            stream_keep: 1.0,
            heartbeat_keep: 1.0,
            credit: Vec::with_capacity(24),
            heartbeat_credit: 0.0,
            announced: false,
        }
    }

    pub fn budget_msgs_per_s(&self) -> f64 {
        self.budget_msgs_per_s
    }

    /// The fraction of each stream sent now (1 = all, exactly as asked).
    pub fn stream_keep(&self) -> f64 {
        self.stream_keep
    }

    pub fn heartbeat_keep(&self) -> f64 {
        self.heartbeat_keep
    }

    /// Stream `msgid` fell due: whether it goes out on this link.
    pub fn admit_stream(&mut self, msgid: u32) -> bool {
        self.due_streams = self.due_streams.saturating_add(1);
        if self.stream_keep >= 1.0 {
            return true;
        }
        let keep = self.stream_keep;
        let c = match self.credit.iter_mut().find(|(id, _)| *id == msgid) {
            Some((_, c)) => c,
            None => {
                // Start full, so that a stream's first message goes out.
                self.credit.push((msgid, 1.0 - keep));
                &mut self.credit.last_mut().expect("just pushed").1
            }
        };
        *c += keep;
        if *c >= 1.0 {
            *c -= 1.0;
            true
        } else {
            false
        }
    }

    /// A periodic heartbeat fell due: whether it goes out on this link.
    pub fn admit_heartbeat(&mut self) -> bool {
        self.due_heartbeats = self.due_heartbeats.saturating_add(1);
        if self.heartbeat_keep >= 1.0 {
            return true;
        }
        self.heartbeat_credit += self.heartbeat_keep;
        if self.heartbeat_credit >= 1.0 {
            self.heartbeat_credit -= 1.0;
            true
        } else {
            false
        }
    }

    /// At wall time `wall_s`: close the window if it is over and set the
    /// keep fractions from its demand. Returns the new thinning the first
    /// time this link is thinned (to be announced once).
    pub fn roll(&mut self, wall_s: f64) -> Option<Thinning> {
        if !wall_s.is_finite() {
            return None;
        }
        let Some(start) = self.window_start_s else {
            self.window_start_s = Some(wall_s);
            return None;
        };
        let span = wall_s - start;
        if span < 0.0 {
            // The clock went back (a new origin): start again.
            self.window_start_s = Some(wall_s);
            return None;
        }
        // A window ends after WINDOW_S, or as soon as it has spent the
        // whole allowance of one (a client at MAX is not buried while the
        // window runs); ordinary jitter of the pacing never does that.
        let due = f64::from(self.due_streams) + f64::from(self.due_heartbeats);
        let allowance = (self.budget_msgs_per_s * WINDOW_S).max(WINDOW_MIN_COUNT);
        let spent = due >= allowance && span > 0.0;
        let counted = span >= WINDOW_S && due >= WINDOW_MIN_COUNT;
        if !(spent || counted || span >= WINDOW_MAX_S) {
            return None;
        }
        let streams = f64::from(self.due_streams) / span;
        let heartbeats = f64::from(self.due_heartbeats) / span;
        let t = thinning(streams, heartbeats, self.budget_msgs_per_s);
        self.stream_keep = t.stream_keep;
        self.heartbeat_keep = t.heartbeat_keep;
        self.due_streams = 0;
        self.due_heartbeats = 0;
        self.window_start_s = Some(wall_s);
        if t.stream_keep < 1.0 && !self.announced {
            self.announced = true;
            return Some(t);
        }
        None
    }

    /// The interval at which stream messages asked at `interval_us`
    /// really go out (µs of simulated time), for MESSAGE_INTERVAL: the
    /// special values (−1 off, 0 unavailable) unchanged.
    pub fn effective_interval_us(&self, interval_us: i32) -> i32 {
        if interval_us <= 0 || self.stream_keep >= 1.0 {
            return interval_us;
        }
        (f64::from(interval_us) / self.stream_keep.max(1e-9))
            .round()
            .min(f64::from(i32::MAX)) as i32
    }
}

/// The keep fractions for a demand of `streams` and `heartbeats` messages
/// per wall second within `budget` messages per wall second: everything
/// when it fits; otherwise the heartbeat whole while it needs at most
/// [`HEARTBEAT_SHARE`] of the budget (else thinned to that share), and
/// every stream by the same factor into what is left.
pub fn thinning(streams: f64, heartbeats: f64, budget: f64) -> Thinning {
    let demand = streams + heartbeats;
    if demand <= budget {
        return Thinning {
            stream_keep: 1.0,
            heartbeat_keep: 1.0,
            demand_msgs_per_s: demand,
            budget_msgs_per_s: budget,
        };
    }
    let heartbeat_keep = if heartbeats <= HEARTBEAT_SHARE * budget {
        1.0
    } else {
        HEARTBEAT_SHARE * budget / heartbeats
    };
    let left = (budget - heartbeats * heartbeat_keep).max(0.0);
    let stream_keep = if streams > 0.0 {
        (left / streams).min(1.0)
    } else {
        1.0
    };
    Thinning {
        stream_keep,
        heartbeat_keep,
        demand_msgs_per_s: demand,
        budget_msgs_per_s: budget,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn within_the_budget_everything_goes() {
        let t = thinning(4000.0, 100.0, 6000.0);
        assert_eq!((t.stream_keep, t.heartbeat_keep), (1.0, 1.0));
    }

    #[test]
    fn above_it_streams_go_first_and_the_heartbeat_last() {
        // 100 heartbeats and 9,900 stream messages a second into 6,000:
        // the heartbeat whole, the streams at 5,900 / 9,900.
        let t = thinning(9900.0, 100.0, 6000.0);
        assert_eq!(t.heartbeat_keep, 1.0);
        assert!((t.stream_keep - 5900.0 / 9900.0).abs() < 1e-12);
        // At a speed-up of 10,000 the heartbeat alone is 10,000 a second:
        // it takes half the budget, the streams the other half.
        let t = thinning(420_000.0, 10_000.0, 6000.0);
        assert!((t.heartbeat_keep - 0.3).abs() < 1e-12, "{t:?}");
        assert!((t.stream_keep - 3000.0 / 420_000.0).abs() < 1e-12, "{t:?}");
    }

    #[test]
    fn a_fraction_is_spread_evenly_over_each_stream() {
        let mut b = LinkBudget::new(6000.0);
        b.stream_keep = 0.25;
        let sent: Vec<bool> = (0..8).map(|_| b.admit_stream(30)).collect();
        // The first goes out, then every fourth.
        assert_eq!(sent, [true, false, false, false, true, false, false, false]);
        // Another stream keeps its own count: the same ratio.
        let other = (0..400).filter(|_| b.admit_stream(33)).count();
        assert_eq!(other, 100);
    }

    #[test]
    fn the_demand_of_a_window_sets_the_next_and_is_announced_once() {
        let mut b = LinkBudget::new(1000.0);
        assert_eq!(b.roll(10.0), None);
        // 0.25 s with 500 stream messages and 10 heartbeats: 2,040 a second
        // (and the window's allowance, 250, spent).
        for _ in 0..500 {
            assert!(b.admit_stream(30));
        }
        for _ in 0..10 {
            assert!(b.admit_heartbeat());
        }
        let t = b.roll(10.25).expect("announced");
        assert_eq!(t.heartbeat_keep, 1.0);
        assert!((t.stream_keep - 960.0 / 2000.0).abs() < 1e-9, "{t:?}");
        assert!((b.stream_keep() - 0.48).abs() < 1e-9);
        // The same demand again: thinned, not announced again.
        for _ in 0..500 {
            b.admit_stream(30);
        }
        for _ in 0..10 {
            b.admit_heartbeat();
        }
        assert_eq!(b.roll(10.5), None);
        assert!((b.stream_keep() - 0.48).abs() < 1e-9);
        // The demand falls: everything goes again, once enough wall time
        // has passed to count it (100 messages or 5 s).
        for _ in 0..10 {
            b.admit_stream(30);
        }
        assert_eq!(b.roll(10.75), None);
        assert!(b.stream_keep() < 1.0, "10 messages are not enough to tell");
        assert_eq!(b.roll(15.5), None);
        assert_eq!(b.stream_keep(), 1.0);
    }

    #[test]
    fn a_window_that_spent_its_allowance_ends_early() {
        let mut b = LinkBudget::new(1000.0);
        b.roll(0.0);
        // 250 messages (the allowance of a 0.25 s window) in 1 ms of wall
        // time: 250,000 a second asked.
        for _ in 0..249 {
            b.admit_stream(30);
        }
        assert_eq!(b.roll(0.001), None, "one short of the allowance");
        b.admit_stream(30);
        let t = b.roll(0.001).expect("thinned at once");
        assert!((t.stream_keep - 1000.0 / 250_000.0).abs() < 1e-9, "{t:?}");
        // A small budget still counts 100 messages before it judges.
        let mut b = LinkBudget::new(20.0);
        b.roll(0.0);
        for _ in 0..99 {
            b.admit_stream(30);
        }
        assert_eq!(b.roll(0.3), None);
        assert_eq!(b.stream_keep(), 1.0);
    }

    #[test]
    fn message_interval_says_what_is_really_sent() {
        let mut b = LinkBudget::new(6000.0);
        assert_eq!(b.effective_interval_us(250_000), 250_000);
        b.stream_keep = 0.5;
        assert_eq!(b.effective_interval_us(250_000), 500_000);
        assert_eq!(b.effective_interval_us(-1), -1);
        assert_eq!(b.effective_interval_us(0), 0);
    }

    #[test]
    fn absurd_budgets_are_bounded() {
        assert_eq!(
            LinkBudget::new(0.0).budget_msgs_per_s(),
            MIN_BUDGET_MSGS_PER_S
        );
        assert_eq!(
            LinkBudget::new(-5.0).budget_msgs_per_s(),
            MIN_BUDGET_MSGS_PER_S
        );
        assert_eq!(
            LinkBudget::new(f64::NAN).budget_msgs_per_s(),
            DEFAULT_BUDGET_MSGS_PER_S
        );
        let mut b = LinkBudget::new(100.0);
        assert_eq!(b.roll(f64::NAN), None);
        assert_eq!(b.roll(5.0), None);
        assert_eq!(b.roll(4.0), None, "a clock that goes back restarts");
    }
}
