//! The steering-angle loop (the paper's Fig. "Steering Control System"):
//! measured steering angle from the motor board vs the steering reference →
//! PID → steering actuator command in [−1, 1].

use super::pid::{Pid, PidGains, PidTerms};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeringConfig {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub d_filter_s: f64,
    /// Largest steering angle the loop will ask for (rad), inside the mechanical stop.
    pub max_steer_rad: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SteeringOutput {
    pub steer_ref_rad: f64,
    /// Actuator command in [−1, 1].
    pub command: f64,
    pub terms: PidTerms,
}

#[derive(Debug, Clone)]
pub struct SteeringLoop {
    cfg: SteeringConfig,
    pid: Pid,
    last: SteeringOutput,
}

impl SteeringLoop {
    pub fn new(cfg: SteeringConfig) -> Self {
        let gains = PidGains::new(cfg.kp, cfg.ki, cfg.kd)
            .with_d_filter(cfg.d_filter_s)
            .with_limits(-1.0, 1.0);
        SteeringLoop {
            cfg,
            pid: Pid::new(gains),
            last: SteeringOutput::default(),
        }
    }

    pub fn set_config(&mut self, cfg: SteeringConfig) {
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

    pub fn config(&self) -> &SteeringConfig {
        &self.cfg
    }

    pub fn last(&self) -> &SteeringOutput {
        &self.last
    }

    pub fn reset(&mut self) {
        self.pid.reset();
        self.last = SteeringOutput::default();
    }

    pub fn step(&mut self, steer_ref_rad: f64, measured_rad: f64, dt_s: f64) -> SteeringOutput {
        let r = if steer_ref_rad.is_finite() {
            steer_ref_rad
        } else {
            0.0
        };
        let r = r.clamp(-self.cfg.max_steer_rad, self.cfg.max_steer_rad);
        let m = if measured_rad.is_finite() {
            measured_rad
        } else {
            r
        };
        let command = self.pid.step(r - m, dt_s);
        self.last = SteeringOutput {
            steer_ref_rad: r,
            command,
            terms: *self.pid.last(),
        };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> SteeringConfig {
        SteeringConfig {
            kp: 4.0,
            ki: 0.0,
            kd: 0.0,
            d_filter_s: 0.0,
            max_steer_rad: 0.5,
        }
    }

    #[test]
    fn proportional_command_and_limits() {
        let mut l = SteeringLoop::new(cfg());
        assert!((l.step(0.1, 0.0, 0.05).command - 0.4).abs() < 1e-12);
        // Reference clamped to the steering limit, command to [−1, 1].
        let out = l.step(2.0, 0.0, 0.05);
        assert_eq!(out.steer_ref_rad, 0.5);
        assert_eq!(out.command, 1.0);
        assert_eq!(l.step(-2.0, 0.0, 0.05).command, -1.0);
    }
}
