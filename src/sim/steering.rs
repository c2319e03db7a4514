//! The steering actuator: a motor whose rate follows the command through a
//! first-order lag, up to a top rate, with hard mechanical stops and an
//! angle sensor.

#[derive(Debug, Clone)]
pub struct SteeringActuator {
    /// Top steering rate at full command (rad/s).
    pub max_rate_rps: f64,
    /// Motor time constant (s).
    pub tau_s: f64,
    /// Mechanical stop (rad).
    pub stop_rad: f64,
    angle_rad: f64,
    rate_rps: f64,
    /// (step, e^(−step/τ)), kept from step to step.
    decay: (f64, f64),
}

impl SteeringActuator {
    pub fn new(max_rate_rps: f64, tau_s: f64, stop_rad: f64) -> Self {
        SteeringActuator {
            max_rate_rps,
            tau_s,
            stop_rad,
            angle_rad: 0.0,
            rate_rps: 0.0,
            decay: (f64::NAN, 0.0),
        }
    }

    pub fn angle_rad(&self) -> f64 {
        self.angle_rad
    }

    /// Advance by `dt_s` with command `cmd` in [−1, 1], held over the step.
    /// The rate's first-order lag is solved exactly for a held command, so
    /// the angle does not depend on the integration step (an Euler step of
    /// the lag overshot it by h/2τ: 5 % at 5 ms).
    pub fn step(&mut self, cmd: f64, dt_s: f64) -> f64 {
        let cmd = if cmd.is_finite() {
            cmd.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let target = cmd * self.max_rate_rps;
        if self.tau_s > 0.0 {
            if self.decay.0 != dt_s {
                self.decay = (dt_s, (-dt_s / self.tau_s).exp());
            }
            let a = self.decay.1;
            let excess = self.rate_rps - target;
            self.angle_rad += target * dt_s + excess * self.tau_s * (1.0 - a);
            self.rate_rps = target + excess * a;
        } else {
            self.rate_rps = target;
            self.angle_rad += self.rate_rps * dt_s;
        }
        if self.angle_rad.abs() >= self.stop_rad {
            self.angle_rad = self.angle_rad.clamp(-self.stop_rad, self.stop_rad);
            self.rate_rps = 0.0;
        }
        self.angle_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limited_with_stops() {
        let mut a = SteeringActuator::new(2.0, 0.0, 0.6);
        for _ in 0..10 {
            a.step(0.5, 0.01);
        }
        // 0.5 · 2 rad/s · 0.1 s
        assert!((a.angle_rad() - 0.1).abs() < 1e-12);
        for _ in 0..1000 {
            a.step(1.0, 0.01);
        }
        assert_eq!(a.angle_rad(), 0.6);
        a.step(-1.0, 0.01);
        assert!(a.angle_rad() < 0.6);
    }

    /// The held command's angle is the lag's exact solution, whatever the
    /// step: θ(t) = r t − r τ (1 − e^(−t/τ)) from rest.
    #[test]
    fn the_lag_is_solved_exactly() {
        let run = |dt: f64| {
            let mut a = SteeringActuator::new(1.0, 0.05, 1.0);
            for _ in 0..(0.2 / dt).round() as usize {
                a.step(0.5, dt);
            }
            a.angle_rad()
        };
        let exact = 0.5 * 0.2 - 0.5 * 0.05 * (1.0 - (-0.2f64 / 0.05).exp());
        for dt in [0.001, 0.005, 0.025, 0.05] {
            assert!(
                (run(dt) - exact).abs() < 1e-12,
                "{dt}: {} vs {exact}",
                run(dt)
            );
        }
    }
}
