//! The curvature (trajectory) loop (the paper's Fig. "Trajectory Control
//! System"): measured curvature `κ = ω/Vx` from the rear wheels vs the
//! curvature reference → PID, plus the geometric feed-forward
//! `δ = atan(L κ_ref)` of a front-steered tricycle → steering-angle
//! reference for the steering loop.

use super::pid::{Pid, PidGains, PidTerms};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvatureConfig {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub d_filter_s: f64,
    pub ff_enable: bool,
    /// Wheelbase L (m).
    pub wheelbase_m: f64,
    /// Steering limit (rad).
    pub max_steer_rad: f64,
    /// Lateral acceleration limit (m/s²): |κ| ≤ a / v².
    pub max_lat_accel_mps2: f64,
    /// Below this |speed| the measured curvature is ignored (m/s).
    pub min_speed_mps: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CurvatureOutput {
    /// Curvature reference after the geometric and lateral-acceleration limits (1/m).
    pub curvature_ref_1pm: f64,
    pub steer_ref_rad: f64,
    pub terms: PidTerms,
    /// True when the reference was cut by a limit.
    pub limited: bool,
}

#[derive(Debug, Clone)]
pub struct CurvatureLoop {
    cfg: CurvatureConfig,
    pid: Pid,
    last: CurvatureOutput,
}

impl CurvatureConfig {
    /// Largest curvature the rover can drive at `speed_mps` (1/m).
    pub fn max_curvature(&self, speed_mps: f64) -> f64 {
        let geometric = self.max_steer_rad.tan() / self.wheelbase_m;
        let v2 = speed_mps * speed_mps;
        if v2 > 1e-9 && self.max_lat_accel_mps2 > 0.0 {
            geometric.min(self.max_lat_accel_mps2 / v2)
        } else {
            geometric
        }
    }
}

impl CurvatureLoop {
    pub fn new(cfg: CurvatureConfig) -> Self {
        let gains = PidGains::new(cfg.kp, cfg.ki, cfg.kd)
            .with_d_filter(cfg.d_filter_s)
            .with_limits(-cfg.max_steer_rad, cfg.max_steer_rad);
        CurvatureLoop {
            cfg,
            pid: Pid::new(gains),
            last: CurvatureOutput::default(),
        }
    }

    pub fn set_config(&mut self, cfg: CurvatureConfig) {
        let g = *self.pid.gains();
        self.pid.set_gains(PidGains {
            kp: cfg.kp,
            ki: cfg.ki,
            kd: cfg.kd,
            d_filter_s: cfg.d_filter_s,
            ..g
        });
        self.cfg = cfg;
    }

    pub fn config(&self) -> &CurvatureConfig {
        &self.cfg
    }

    pub fn last(&self) -> &CurvatureOutput {
        &self.last
    }

    pub fn reset(&mut self) {
        self.pid.reset();
        self.last = CurvatureOutput::default();
    }

    pub fn step(
        &mut self,
        curvature_ref_1pm: f64,
        measured_1pm: Option<f64>,
        speed_mps: f64,
        dt_s: f64,
    ) -> CurvatureOutput {
        let c = self.cfg;
        let want = if curvature_ref_1pm.is_finite() {
            curvature_ref_1pm
        } else {
            0.0
        };
        let k_max = c.max_curvature(speed_mps);
        let k_ref = want.clamp(-k_max, k_max);
        let limited = k_ref != want;
        let ff = if c.ff_enable {
            (c.wheelbase_m * k_ref).atan()
        } else {
            0.0
        };
        let lo = -c.max_steer_rad - ff;
        let hi = c.max_steer_rad - ff;
        self.pid.set_limits(lo, hi);
        let trusted = speed_mps.abs() >= c.min_speed_mps;
        let correction = match measured_1pm {
            Some(k) if trusted && k.is_finite() => self.pid.step(k_ref - k, dt_s),
            _ => self.pid.hold(),
        };
        let steer = (ff + correction).clamp(-c.max_steer_rad, c.max_steer_rad);
        let mut terms = *self.pid.last();
        terms.ff = ff;
        terms.output = steer;
        self.last = CurvatureOutput {
            curvature_ref_1pm: k_ref,
            steer_ref_rad: steer,
            terms,
            limited,
        };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> CurvatureConfig {
        CurvatureConfig {
            kp: 0.3,
            ki: 0.0,
            kd: 0.0,
            d_filter_s: 0.0,
            ff_enable: true,
            wheelbase_m: 1.0,
            max_steer_rad: 30f64.to_radians(),
            max_lat_accel_mps2: 0.3 * 9.80665,
            min_speed_mps: 0.3,
        }
    }

    #[test]
    fn geometric_feed_forward() {
        let mut l = CurvatureLoop::new(cfg());
        // κ = 0.2 1/m, L = 1 m: δ = atan(0.2) = 0.197396 rad; measured equal → no correction.
        let out = l.step(0.2, Some(0.2), 1.0, 0.05);
        assert!((out.steer_ref_rad - 0.2f64.atan()).abs() < 1e-12);
        assert!(!out.limited);
    }

    #[test]
    fn limits_by_steering_and_lateral_acceleration() {
        let mut l = CurvatureLoop::new(cfg());
        // Geometric limit: tan(30°)/1 = 0.57735 1/m.
        let out = l.step(2.0, None, 0.5, 0.05);
        assert!((out.curvature_ref_1pm - 30f64.to_radians().tan()).abs() < 1e-12);
        assert!(out.limited);
        // At 3 m/s: 0.3 g / 9 = 0.326888 1/m.
        let out = l.step(2.0, None, 3.0, 0.05);
        assert!((out.curvature_ref_1pm - 0.3 * 9.80665 / 9.0).abs() < 1e-12);
        assert!(out.steer_ref_rad <= 30f64.to_radians());
    }

    #[test]
    fn corrects_error_and_ignores_low_speed_measurement() {
        let mut l = CurvatureLoop::new(cfg());
        let out = l.step(0.2, Some(0.1), 1.0, 0.05);
        assert!((out.steer_ref_rad - (0.2f64.atan() + 0.03)).abs() < 1e-12);
        let out = l.step(0.2, Some(-5.0), 0.1, 0.05);
        assert!((out.steer_ref_rad - 0.2f64.atan()).abs() < 1e-12);
    }
}
