//! Wheel odometry from the two free rear wheels.
//!
//! Because the rear wheels carry no torque they do not slip under drive, so
//! they measure the rover's motion directly (the paper's motivation for the
//! front-drive design). Conventions: the yaw rate `ω` is positive
//! counter-clockwise seen from above, i.e. `ω = (V_R − V_L)/d` (the paper
//! writes `V_L − V_R` with the opposite sign convention); curvature
//! `κ = ω/Vx` is therefore positive in a left turn. The pose is kept in a
//! local North-East frame with yaw measured clockwise from North (as MAVLink
//! reports it), so `yaw` decreases while turning left.

use crate::maths::wrap_pi;

/// Geometry and encoder constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryConfig {
    /// Encoder counts per wheel revolution.
    pub counts_per_rev: f64,
    /// Rear wheel radius `r` (m).
    pub wheel_radius_m: f64,
    /// Rear track `d`, distance between the rear wheels (m).
    pub track_m: f64,
    /// Below this |Vx| the curvature is not computed (m/s).
    pub min_speed_for_curvature_mps: f64,
}

/// One odometry update's result.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OdometryState {
    pub left_mps: f64,
    pub right_mps: f64,
    /// Rear-axle midpoint speed `(V_L+V_R)/2` (m/s).
    pub speed_mps: f64,
    /// Yaw rate, positive counter-clockwise (rad/s).
    pub yaw_rate_ccw_rps: f64,
    /// Path curvature `ω/Vx` (1/m), `None` when too slow to tell.
    pub curvature_1pm: Option<f64>,
    /// Position of the rear-axle midpoint, North of the origin (m).
    pub north_m: f64,
    /// Position East of the origin (m).
    pub east_m: f64,
    /// Heading, clockwise from North, wrapped to (−π, π] (rad).
    pub yaw_rad: f64,
    /// Cumulative distance rolled by each wheel (m), for WHEEL_DISTANCE.
    pub left_distance_m: f64,
    pub right_distance_m: f64,
}

/// Dead-reckoning estimator fed with cumulative encoder counts.
#[derive(Debug, Clone)]
pub struct Odometry {
    cfg: OdometryConfig,
    last_counts: Option<(i32, i32)>,
    state: OdometryState,
}

impl Odometry {
    pub fn new(cfg: OdometryConfig) -> Self {
        Odometry {
            cfg,
            last_counts: None,
            state: OdometryState::default(),
        }
    }

    pub fn config(&self) -> &OdometryConfig {
        &self.cfg
    }

    pub fn set_config(&mut self, cfg: OdometryConfig) {
        self.cfg = cfg;
    }

    pub fn state(&self) -> &OdometryState {
        &self.state
    }

    /// Place the rover at a pose (e.g. home) without touching the counters.
    pub fn set_pose(&mut self, north_m: f64, east_m: f64, yaw_rad: f64) {
        self.state.north_m = north_m;
        self.state.east_m = east_m;
        self.state.yaw_rad = wrap_pi(yaw_rad);
    }

    /// Forget the last counts (e.g. after the board reconnects and its
    /// counters restarted), so the next sample is a new reference, not a jump.
    pub fn resync(&mut self) {
        self.last_counts = None;
    }

    /// Metres per encoder count.
    pub fn metres_per_count(&self) -> f64 {
        std::f64::consts::TAU * self.cfg.wheel_radius_m / self.cfg.counts_per_rev
    }

    /// Update with the cumulative counts read now, `dt_s` after the previous
    /// sample. Counter wrap-around is handled by wrapping subtraction, so a
    /// 32-bit counter may overflow freely.
    pub fn update(&mut self, left_counts: i32, right_counts: i32, dt_s: f64) -> &OdometryState {
        let (dl_counts, dr_counts) = match self.last_counts {
            Some((l, r)) => (left_counts.wrapping_sub(l), right_counts.wrapping_sub(r)),
            None => (0, 0),
        };
        self.last_counts = Some((left_counts, right_counts));
        let mpc = self.metres_per_count();
        let dl = dl_counts as f64 * mpc;
        let dr = dr_counts as f64 * mpc;
        let s = &mut self.state;
        s.left_distance_m += dl;
        s.right_distance_m += dr;
        if dt_s > 0.0 && dt_s.is_finite() {
            s.left_mps = dl / dt_s;
            s.right_mps = dr / dt_s;
        }
        s.speed_mps = 0.5 * (s.left_mps + s.right_mps);
        s.yaw_rate_ccw_rps = (s.right_mps - s.left_mps) / self.cfg.track_m;
        s.curvature_1pm = if s.speed_mps.abs() >= self.cfg.min_speed_for_curvature_mps.max(1e-6) {
            Some(s.yaw_rate_ccw_rps / s.speed_mps)
        } else {
            None
        };
        // Midpoint integration of the arc: exact heading change, position
        // along the chord at the mean heading.
        let ds = 0.5 * (dl + dr);
        let dpsi_ccw = (dr - dl) / self.cfg.track_m;
        let yaw_mid = s.yaw_rad - 0.5 * dpsi_ccw;
        s.north_m += ds * yaw_mid.cos();
        s.east_m += ds * yaw_mid.sin();
        s.yaw_rad = wrap_pi(s.yaw_rad - dpsi_ccw);
        &self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn cfg() -> OdometryConfig {
        // r = 0.1 m, 1000 counts/rev: one count = 2π·0.1/1000 = 0.000628318 m.
        OdometryConfig {
            counts_per_rev: 1000.0,
            wheel_radius_m: 0.1,
            track_m: 0.5,
            min_speed_for_curvature_mps: 0.1,
        }
    }

    #[test]
    fn straight_line_speed() {
        let mut o = Odometry::new(cfg());
        o.update(0, 0, 0.05);
        // 100 counts in 0.05 s on both wheels: 0.0628318 m → 1.256637 m/s.
        let s = *o.update(100, 100, 0.05);
        assert!((s.speed_mps - 1.256_637_06).abs() < 1e-6);
        assert_eq!(s.yaw_rate_ccw_rps, 0.0);
        assert_eq!(s.curvature_1pm, Some(0.0));
        assert!((s.north_m - 0.062_831_85).abs() < 1e-8);
        assert!(s.east_m.abs() < 1e-12);
    }

    #[test]
    fn left_turn_is_positive() {
        let mut o = Odometry::new(cfg());
        o.update(0, 0, 0.05);
        // Left 80, right 120 counts in 0.05 s: V_L = 1.005310, V_R = 1.507964 m/s.
        let s = *o.update(80, 120, 0.05);
        assert!((s.left_mps - 1.005_309_65).abs() < 1e-6);
        assert!((s.right_mps - 1.507_964_47).abs() < 1e-6);
        // ω = (V_R − V_L)/d = 0.502655/0.5 = 1.005310 rad/s, Vx = 1.256637
        assert!((s.yaw_rate_ccw_rps - 1.005_309_65).abs() < 1e-6);
        // κ = ω/Vx = 0.8 1/m exactly (ratio of counts: 40/(100·0.5)).
        assert!((s.curvature_1pm.unwrap() - 0.8).abs() < 1e-12);
        // Turning left means yaw (clockwise from North) decreases.
        assert!(s.yaw_rad < 0.0);
    }

    #[test]
    fn curvature_guarded_at_low_speed() {
        let mut o = Odometry::new(cfg());
        o.update(0, 0, 0.05);
        let s = *o.update(1, 2, 0.05); // 0.019 m/s
        assert_eq!(s.curvature_1pm, None);
    }

    #[test]
    fn counter_wraparound() {
        let mut o = Odometry::new(cfg());
        o.update(i32::MAX - 49, i32::MAX - 49, 0.05);
        let s = *o.update(i32::MIN + 50, i32::MIN + 50, 0.05);
        // 100 counts across the wrap, same as the straight-line case.
        assert!((s.speed_mps - 1.256_637_06).abs() < 1e-6);
    }

    #[test]
    fn full_circle_returns_home() {
        // Drive a circle of radius R = 2 m: V_L/V_R = (R − d/2)/(R + d/2) = 1.75/2.25.
        let mut o = Odometry::new(cfg());
        o.update(0, 0, 0.01);
        let mpc = o.metres_per_count();
        let circumference = 2.0 * PI * 2.0;
        let steps = 2000;
        let (mut l, mut r) = (0.0f64, 0.0f64);
        for k in 1..=steps {
            let frac = k as f64 / steps as f64;
            l = frac * circumference * 1.75 / 2.0 / mpc;
            r = frac * circumference * 2.25 / 2.0 / mpc;
            o.update(l.round() as i32, r.round() as i32, 0.01);
        }
        let s = o.state();
        assert!(l > 0.0 && r > l);
        assert!(s.north_m.abs() < 0.01 && s.east_m.abs() < 0.01, "{s:?}");
        assert!(wrap_pi(s.yaw_rad).abs() < 0.01);
        // Quarter of the way round a left circle from heading North, the rover is West.
        let mut o = Odometry::new(cfg());
        o.update(0, 0, 0.01);
        for k in 1..=500 {
            let frac = k as f64 / steps as f64;
            o.update(
                (frac * circumference * 1.75 / 2.0 / mpc).round() as i32,
                (frac * circumference * 2.25 / 2.0 / mpc).round() as i32,
                0.01,
            );
        }
        let s = o.state();
        assert!(
            (s.north_m - 2.0).abs() < 0.01 && (s.east_m + 2.0).abs() < 0.01,
            "{s:?}"
        );
        assert!((s.yaw_rad + PI / 2.0).abs() < 0.01);
    }
}
