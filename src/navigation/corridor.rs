//! The mission corridor: a safety net under the path follower that
//! ArduPilot lacks. Whatever goes wrong in navigation (a geometry the
//! follower was not built for, a world it was not tuned in), AUTO must not
//! make it worse by driving on: if the rover stays farther than a distance
//! from the path of its active leg, or its distance to the waypoint it
//! drives to stops shrinking, for longer than a time, the mission is
//! stopped. Stepped with explicit time on the estimate, like the follower.

/// What the guard is allowed (parameters `NAV_CORR_*`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CorridorConfig {
    /// Half-width of the corridor around the active leg's path (m); 0
    /// turns the guard off.
    pub max_dev_m: f64,
    /// How long the rover may stay outside the corridor (s).
    pub dev_time_s: f64,
    /// How long the distance to the waypoint may stop shrinking (s); 0
    /// turns this check off.
    pub stall_time_s: f64,
}

impl CorridorConfig {
    pub fn off() -> Self {
        CorridorConfig {
            max_dev_m: 0.0,
            dev_time_s: 0.0,
            stall_time_s: 0.0,
        }
    }
}

/// Why the corridor stopped the mission.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CorridorBreach {
    /// Farther than the corridor's half-width from the leg's path for
    /// `for_s` seconds (the deviation when it tripped, m).
    OffPath { dev_m: f64, for_s: f64 },
    /// No progress towards the waypoint for `for_s` seconds.
    NoProgress { for_s: f64, dist_m: f64 },
}

impl std::fmt::Display for CorridorBreach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CorridorBreach::OffPath { dev_m, for_s } => {
                write!(f, "{dev_m:.1} m off the leg for {for_s:.1} s")
            }
            CorridorBreach::NoProgress { for_s, dist_m } => {
                write!(f, "no progress for {for_s:.1} s, {dist_m:.1} m to go")
            }
        }
    }
}

/// What identifies a leg: the item and its target (mm).
pub type LegKey = (usize, i64, i64);

/// Progress smaller than this does not count (m): the estimate's jitter.
const PROGRESS_STEP_M: f64 = 0.5;

/// The guard's state along one leg.
#[derive(Debug, Clone)]
pub struct CorridorGuard {
    cfg: CorridorConfig,
    leg: Option<LegKey>,
    outside_since_s: Option<f64>,
    best_dist_m: f64,
    progress_at_s: f64,
}

impl CorridorGuard {
    pub fn new(cfg: CorridorConfig) -> Self {
        CorridorGuard {
            cfg,
            leg: None,
            outside_since_s: None,
            best_dist_m: f64::INFINITY,
            progress_at_s: 0.0,
        }
    }

    pub fn set_config(&mut self, cfg: CorridorConfig) {
        self.cfg = cfg;
    }

    pub fn config(&self) -> &CorridorConfig {
        &self.cfg
    }

    /// Forget the leg (a mode change, a new mission).
    pub fn reset(&mut self) {
        self.leg = None;
        self.outside_since_s = None;
    }

    /// One step on leg `leg` (any key that changes when the leg does) at
    /// `now_s`, `dev_m` from its path and `dist_m` from its waypoint.
    /// Returns the breach once when the rover must be stopped.
    pub fn update(
        &mut self,
        now_s: f64,
        leg: LegKey,
        dev_m: f64,
        dist_m: f64,
    ) -> Option<CorridorBreach> {
        if self.leg != Some(leg) {
            self.leg = Some(leg);
            self.outside_since_s = None;
            self.best_dist_m = dist_m;
            self.progress_at_s = now_s;
            return None;
        }
        if dist_m.is_finite() && dist_m < self.best_dist_m - PROGRESS_STEP_M {
            self.best_dist_m = dist_m;
            self.progress_at_s = now_s;
        }
        if self.cfg.max_dev_m > 0.0 && dev_m.is_finite() && dev_m > self.cfg.max_dev_m {
            let since = *self.outside_since_s.get_or_insert(now_s);
            let for_s = now_s - since;
            if for_s >= self.cfg.dev_time_s {
                self.reset();
                return Some(CorridorBreach::OffPath { dev_m, for_s });
            }
        } else {
            self.outside_since_s = None;
        }
        if self.cfg.stall_time_s > 0.0 {
            let for_s = now_s - self.progress_at_s;
            if for_s >= self.cfg.stall_time_s {
                self.reset();
                return Some(CorridorBreach::NoProgress { for_s, dist_m });
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> CorridorConfig {
        CorridorConfig {
            max_dev_m: 10.0,
            dev_time_s: 5.0,
            stall_time_s: 60.0,
        }
    }

    #[test]
    fn outside_the_corridor_for_the_time_trips_once() {
        let mut g = CorridorGuard::new(cfg());
        assert_eq!(g.update(0.0, (1, 0, 0), 0.0, 50.0), None);
        // Out for 4.9 s, back in: nothing.
        for k in 1..=49 {
            assert_eq!(
                g.update(k as f64 * 0.1, (1, 0, 0), 12.0, 50.0 - k as f64 * 0.2),
                None
            );
        }
        assert_eq!(g.update(5.0, (1, 0, 0), 3.0, 40.0), None);
        // Out again from 6 s: trips at 11 s, with the deviation.
        let mut tripped = None;
        for k in 60..=120 {
            let t = k as f64 / 10.0;
            if let Some(b) = g.update(t, (1, 0, 0), 15.0, 40.0 - (t - 6.0)) {
                tripped = Some((t, b));
                break;
            }
        }
        let (t, b) = tripped.expect("tripped");
        assert!((t - 11.0).abs() < 1e-9, "{t}");
        assert_eq!(
            b,
            CorridorBreach::OffPath {
                dev_m: 15.0,
                for_s: 5.0
            }
        );
        assert_eq!(b.to_string(), "15.0 m off the leg for 5.0 s");
    }

    #[test]
    fn no_progress_trips_and_a_new_leg_restarts_the_clock() {
        let mut g = CorridorGuard::new(cfg());
        g.update(0.0, (7, 0, 0), 0.0, 20.0);
        // Circling 20 m away from the waypoint, inside the corridor.
        let mut t: f64 = 0.0;
        let mut tripped = None;
        while t < 100.0 {
            t += 0.05;
            let d = 20.0 + 2.0 * (t * 0.5).sin();
            if let Some(b) = g.update(t, (7, 0, 0), 1.0, d) {
                tripped = Some((t, b));
                break;
            }
        }
        let (t, b) = tripped.expect("tripped");
        // The last progress of 0.5 m: the distance first below 18.5 m, at
        // 0.5 t = π + asin(0.75), t = 7.98 s; 60 s later it trips.
        assert!(t > 67.9 && t < 68.2, "{t}");
        assert!(matches!(b, CorridorBreach::NoProgress { .. }), "{b:?}");
        // Steady progress on a new leg never trips.
        let mut g = CorridorGuard::new(cfg());
        for k in 0..4000 {
            let t = k as f64 * 0.05;
            assert_eq!(g.update(t, (8, 0, 0), 0.5, 200.0 - t), None, "{t}");
        }
    }

    #[test]
    fn off_is_off() {
        let mut g = CorridorGuard::new(CorridorConfig::off());
        for k in 0..10_000 {
            assert_eq!(g.update(k as f64, (1, 0, 0), 1e6, 1e6), None);
        }
    }
}
