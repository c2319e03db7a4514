//! The paper's discrete PID:
//! `D(z) = Kp + (Ki T/2)(z+1)/(z−1) + Kd (z−1)/(T z)`
//! — a trapezoidal (bilinear) integrator and a backward-difference
//! derivative, with an optional first-order derivative filter.
//!
//! Around that difference equation sit the things a real loop needs: output
//! limits, anti-windup (the integrator is frozen while the output is
//! saturated in the direction the error pushes), reset, and bumpless gain
//! changes (the integrator absorbs the jump a new Kp or Kd would cause).

/// Gains and limits of one PID.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PidGains {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Derivative filter time constant (s); 0 gives the paper's pure backward difference.
    pub d_filter_s: f64,
    pub out_min: f64,
    pub out_max: f64,
}

impl PidGains {
    pub fn new(kp: f64, ki: f64, kd: f64) -> Self {
        PidGains {
            kp,
            ki,
            kd,
            d_filter_s: 0.0,
            out_min: f64::NEG_INFINITY,
            out_max: f64::INFINITY,
        }
    }

    pub fn with_limits(mut self, out_min: f64, out_max: f64) -> Self {
        self.out_min = out_min;
        self.out_max = out_max;
        self
    }

    pub fn with_d_filter(mut self, d_filter_s: f64) -> Self {
        self.d_filter_s = d_filter_s;
        self
    }
}

/// What one PID step produced, for telemetry (PID_TUNING) and logs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PidTerms {
    pub error: f64,
    pub p: f64,
    pub i: f64,
    pub d: f64,
    /// Feed-forward added by the owning loop (0 for a bare PID).
    pub ff: f64,
    pub output: f64,
    pub saturated: bool,
}

/// Discrete PID state.
#[derive(Debug, Clone)]
pub struct Pid {
    gains: PidGains,
    /// Integrator contribution (already multiplied by Ki), so Ki changes are bumpless.
    integral: f64,
    /// Derivative contribution after the filter.
    derivative: f64,
    prev_error: Option<f64>,
    last: PidTerms,
}

impl Pid {
    pub fn new(gains: PidGains) -> Self {
        Pid {
            gains,
            integral: 0.0,
            derivative: 0.0,
            prev_error: None,
            last: PidTerms::default(),
        }
    }

    pub fn gains(&self) -> &PidGains {
        &self.gains
    }

    pub fn last(&self) -> &PidTerms {
        &self.last
    }

    pub fn integral(&self) -> f64 {
        self.integral
    }

    /// Forget all history: the next step behaves like the first.
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.derivative = 0.0;
        self.prev_error = None;
        self.last = PidTerms::default();
    }

    /// Preload the integrator (e.g. to start from a known output).
    pub fn set_integral(&mut self, value: f64) {
        self.integral = if value.is_finite() { value } else { 0.0 };
    }

    /// Change gains while running without a kick: the proportional and
    /// derivative terms the new gains would give for the last error are
    /// balanced by the integrator, so the next output continues smoothly.
    pub fn set_gains(&mut self, new: PidGains) {
        if let Some(e) = self.prev_error {
            let old_p = self.gains.kp * e;
            let new_p = new.kp * e;
            let old_d = self.derivative;
            let new_d = if self.gains.kd != 0.0 {
                self.derivative * new.kd / self.gains.kd
            } else {
                0.0
            };
            self.integral += (old_p - new_p) + (old_d - new_d);
            self.derivative = new_d;
        }
        self.gains = new;
    }

    /// Move the integrator by `delta` (back-calculation anti-windup: the
    /// owning loop knows a limit downstream of the output that this PID
    /// cannot see). Non-finite deltas are ignored.
    pub fn adjust_integral(&mut self, delta: f64) {
        if delta.is_finite() {
            self.integral += delta;
        }
    }

    /// Change only the output limits (e.g. as the feed-forward moves), keeping state.
    pub fn set_limits(&mut self, out_min: f64, out_max: f64) {
        self.gains.out_min = out_min;
        self.gains.out_max = out_max.max(out_min);
    }

    /// Output without a new measurement: the integrator's contribution alone,
    /// held where it was (used when the measurement cannot be trusted).
    pub fn hold(&mut self) -> f64 {
        let out = self.integral.clamp(self.gains.out_min, self.gains.out_max);
        self.derivative = 0.0;
        self.prev_error = None;
        self.last = PidTerms {
            error: 0.0,
            p: 0.0,
            i: self.integral,
            d: 0.0,
            ff: 0.0,
            output: out,
            saturated: false,
        };
        out
    }

    /// One controller step with error `e[k]` over period `dt_s`; returns `u[k]`.
    pub fn step(&mut self, error: f64, dt_s: f64) -> f64 {
        let e = if error.is_finite() { error } else { 0.0 };
        let g = self.gains;
        // e[-1] = 0 at start: the paper's D(z) from rest.
        let e_prev = self.prev_error.unwrap_or(0.0);
        let p = g.kp * e;
        // Backward difference with optional first-order filter Kd s/(Tf s + 1),
        // discretised by backward Euler: d[k] = (Tf d[k−1] + Kd (e[k]−e[k−1])) / (Tf + T).
        let d = if dt_s > 0.0 {
            (g.d_filter_s.max(0.0) * self.derivative + g.kd * (e - e_prev))
                / (g.d_filter_s.max(0.0) + dt_s)
        } else {
            self.derivative
        };
        let i_candidate = self.integral + g.ki * dt_s * 0.5 * (e + e_prev);
        let unsat = p + i_candidate + d;
        let out = unsat.clamp(g.out_min, g.out_max);
        let saturated = out != unsat;
        // Anti-windup: accept the integrator update only if it does not push
        // further into the saturated side.
        let winds = (unsat > g.out_max && i_candidate > self.integral)
            || (unsat < g.out_min && i_candidate < self.integral);
        if !winds {
            self.integral = i_candidate;
        }
        // Keep the integrator itself inside the output range.
        if g.out_min.is_finite() || g.out_max.is_finite() {
            self.integral = self.integral.clamp(g.out_min.min(0.0), g.out_max.max(0.0));
        }
        self.derivative = d;
        self.prev_error = Some(e);
        self.last = PidTerms {
            error: e,
            p,
            i: self.integral,
            d,
            ff: 0.0,
            output: out,
            saturated,
        };
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: f64 = 0.05;

    #[test]
    fn step_response_matches_dz() {
        // Hand-computed from D(z) with a unit step e[k] = 1, k ≥ 0, e[-1] = 0:
        // P = Kp; I[k] = Ki T/2 (1 + 2k); D[0] = Kd/T, D[k>0] = 0.
        let (kp, ki, kd) = (2.0, 3.0, 0.1);
        let mut pid = Pid::new(PidGains::new(kp, ki, kd));
        let expected: [f64; 4] = [
            2.0 + 3.0 * 0.05 * 0.5 + 0.1 / 0.05, // 4.075
            2.0 + 3.0 * 0.05 * 1.5,              // 2.225
            2.0 + 3.0 * 0.05 * 2.5,              // 2.375
            2.0 + 3.0 * 0.05 * 3.5,              // 2.525
        ];
        assert!((expected[0] - 4.075).abs() < 1e-12);
        for (k, want) in expected.iter().enumerate() {
            let u = pid.step(1.0, T);
            assert!((u - want).abs() < 1e-12, "k={k}: {u} vs {want}");
        }
    }

    #[test]
    fn ramp_response_matches_dz() {
        // e[k] = k·T (unit ramp). I[k] = Ki T/2 Σ (e[j]+e[j−1]) = Ki T² k²/2,
        // D[k] = Kd (e[k]−e[k−1])/T = Kd for k ≥ 1 (0 at k = 0).
        let (kp, ki, kd) = (1.5, 2.0, 0.4);
        let mut pid = Pid::new(PidGains::new(kp, ki, kd));
        for k in 0..10 {
            let e = k as f64 * T;
            let u = pid.step(e, T);
            let kf = k as f64;
            let want = kp * e + ki * T * T * kf * kf / 2.0 + if k > 0 { kd } else { 0.0 };
            assert!((u - want).abs() < 1e-12, "k={k}: {u} vs {want}");
        }
        // k = 3 by hand: 1.5·0.15 + 2·0.0025·9/2 + 0.4 = 0.225 + 0.0225 + 0.4
        let mut pid = Pid::new(PidGains::new(kp, ki, kd));
        let mut u = 0.0;
        for k in 0..4 {
            u = pid.step(k as f64 * T, T);
        }
        assert!((u - 0.6475).abs() < 1e-12);
    }

    #[test]
    fn filtered_derivative_is_first_order() {
        // Kd s/(Tf s+1), backward Euler: first sample Kd/(Tf+T), then decays by Tf/(Tf+T).
        let mut pid = Pid::new(PidGains::new(0.0, 0.0, 1.0).with_d_filter(0.05));
        let d0 = pid.step(1.0, T);
        assert!((d0 - 10.0).abs() < 1e-12);
        let d1 = pid.step(1.0, T);
        assert!((d1 - 5.0).abs() < 1e-12);
    }

    #[test]
    fn output_limits_and_anti_windup() {
        let mut pid = Pid::new(PidGains::new(1.0, 10.0, 0.0).with_limits(-1.0, 1.0));
        for _ in 0..200 {
            let u = pid.step(5.0, T);
            assert!(u <= 1.0);
        }
        assert!(pid.last().saturated);
        // The integrator did not wind up: it stops once the output saturates.
        assert!(pid.integral() <= 1.0 + 1e-12, "integral {}", pid.integral());
        // Reversing the error brings the output off the limit at once.
        let u = pid.step(-0.5, T);
        assert!(u < 1.0, "output stuck at limit: {u}");
    }

    #[test]
    fn bumpless_gain_change() {
        let mut pid = Pid::new(PidGains::new(1.0, 2.0, 0.05));
        for _ in 0..20 {
            pid.step(0.5, T);
        }
        let before = pid.step(0.5, T);
        pid.set_gains(PidGains::new(4.0, 5.0, 0.2));
        let after = pid.step(0.5, T);
        // Only the (new) integrator increment separates the two outputs.
        let increment = 5.0 * T * 0.5;
        assert!(
            (after - before - increment).abs() < 1e-9,
            "kick: {before} → {after}"
        );
    }

    #[test]
    fn reset_and_non_finite_error() {
        let mut pid = Pid::new(PidGains::new(1.0, 1.0, 0.0));
        pid.step(1.0, T);
        pid.reset();
        assert_eq!(pid.integral(), 0.0);
        let u = pid.step(f64::NAN, T);
        assert_eq!(u, 0.0);
    }
}
