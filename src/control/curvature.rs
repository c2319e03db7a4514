//! The curvature (trajectory) loop (the paper's Fig. "Trajectory Control
//! System"): measured curvature `κ = ω/Vx` from the rear wheels vs the
//! curvature reference → PID, plus the geometric feed-forward
//! `δ = atan(L κ_ref)` of a front-steered tricycle → steering-angle
//! reference for the steering loop.
//!
//! Two degrees of freedom around the paper's PID: the reference first goes
//! through a first-order prefilter (`CRV_REF_TC`), so the steering loop is
//! not asked for a step it can only meet with an overshoot; the feed-forward
//! is taken from that filtered reference, and the PID sees only the
//! difference between the measured curvature and the curvature the
//! feed-forward is expected to produce by now (the filtered reference lagged
//! by `CRV_MODEL_TC`, the steering loop and measurement lag). With an exact
//! feed-forward the PID then has nothing to add during a step, instead of a
//! proportional kick on top of an already correct steering angle (which
//! made a 0.2 1/m step overshoot 27 %).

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
    /// Time constant of the reference prefilter (s); 0 passes the reference through.
    pub ref_tc_s: f64,
    /// Expected lag of the measured curvature behind the feed-forward (s):
    /// the PID's error is taken against the filtered reference lagged by this.
    pub model_tc_s: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CurvatureOutput {
    /// Curvature reference after the geometric and lateral-acceleration limits (1/m).
    pub curvature_ref_1pm: f64,
    pub steer_ref_rad: f64,
    /// The curvature the feed-forward is expected to produce by now, which the
    /// PID compares with the measurement (1/m): `terms.error = model − measured`.
    pub curvature_model_1pm: f64,
    pub terms: PidTerms,
    /// True when the reference was cut by a limit.
    pub limited: bool,
}

#[derive(Debug, Clone)]
pub struct CurvatureLoop {
    cfg: CurvatureConfig,
    pid: Pid,
    last: CurvatureOutput,
    /// Prefilter and model states (1/m); `None` until the first step after a reset.
    filtered_1pm: Option<f64>,
    model_1pm: Option<f64>,
}

/// One backward-Euler step of a first-order lag `tc x' = u − x` (stable for any dt).
fn lag(x: f64, u: f64, tc_s: f64, dt_s: f64) -> f64 {
    if tc_s <= 0.0 || dt_s <= 0.0 || !tc_s.is_finite() {
        return u;
    }
    x + (u - x) * dt_s / (tc_s + dt_s)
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
            filtered_1pm: None,
            model_1pm: None,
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
        self.filtered_1pm = None;
        self.model_1pm = None;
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
        let trusted = speed_mps.abs() >= c.min_speed_mps;
        let measured = measured_1pm.filter(|k| trusted && k.is_finite());
        // After a reset the filters start where the rover is (its measured
        // curvature, else the reference), so a mode change does not jump.
        let start = measured.map(|k| k.clamp(-k_max, k_max)).unwrap_or(k_ref);
        let filtered =
            lag(self.filtered_1pm.unwrap_or(start), k_ref, c.ref_tc_s, dt_s).clamp(-k_max, k_max);
        let model = lag(
            self.model_1pm.unwrap_or(start),
            filtered,
            c.model_tc_s,
            dt_s,
        );
        self.filtered_1pm = Some(filtered);
        self.model_1pm = Some(model);
        let ff = if c.ff_enable {
            (c.wheelbase_m * filtered).atan()
        } else {
            0.0
        };
        let lo = -c.max_steer_rad - ff;
        let hi = c.max_steer_rad - ff;
        self.pid.set_limits(lo, hi);
        // Without a feed-forward the PID is the whole controller and must see
        // the filtered reference itself.
        let target = if c.ff_enable { model } else { filtered };
        let correction = match measured {
            Some(k) => self.pid.step(target - k, dt_s),
            None => self.pid.hold(),
        };
        let steer = (ff + correction).clamp(-c.max_steer_rad, c.max_steer_rad);
        let mut terms = *self.pid.last();
        terms.ff = ff;
        terms.output = steer;
        self.last = CurvatureOutput {
            curvature_ref_1pm: k_ref,
            steer_ref_rad: steer,
            curvature_model_1pm: target,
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
            ref_tc_s: 0.0,
            model_tc_s: 0.0,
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

    #[test]
    fn step_goes_through_prefilter_and_model() {
        let mut l = CurvatureLoop::new(CurvatureConfig {
            ref_tc_s: 0.1,
            model_tc_s: 0.12,
            ..cfg()
        });
        // Backward Euler: filtered = 0.2·0.05/0.15 = 0.0666667, model =
        // 0.0666667·0.05/0.17 = 0.0196078; the PID sees model − measured
        // (0.0196), not the full 0.2 step: steer = atan(0.0666667) + 0.3·0.0196078.
        let out = l.step(0.2, Some(0.0), 1.0, 0.05);
        let filtered = 0.2 * 0.05 / 0.15;
        let model = filtered * 0.05 / 0.17;
        assert!((out.curvature_model_1pm - model).abs() < 1e-12);
        assert!((out.terms.error - model).abs() < 1e-12);
        assert!((out.steer_ref_rad - (filtered.atan() + 0.3 * model)).abs() < 1e-12);
        assert!(
            (out.steer_ref_rad - 0.072450).abs() < 1e-5,
            "{}",
            out.steer_ref_rad
        );
        // The reported reference is the limited target, not the filtered one.
        assert_eq!(out.curvature_ref_1pm, 0.2);
        // After a reset the filters restart from the measured curvature.
        l.reset();
        let out = l.step(0.2, Some(0.2), 1.0, 0.05);
        assert!((out.steer_ref_rad - 0.2f64.atan()).abs() < 1e-12);
    }
}
