//! The BLDC drive as a Hammerstein model: a static voltage → speed map
//! (linear around the paper's 11 V / 1 m/s operating point, zero below the
//! voltage where the line reaches zero speed, saturating above the linear
//! range, as in the paper's Fig. "Nonlinear voltage duty cycle and speed
//! characteristics"), followed by the identified linear dynamics
//! `G(s) = K (s+2.8)/((s+0.44)(s+5)) e^(−0.3 s)` normalised to unit DC gain.

use crate::control::lti::{DiscreteModel, LtiError, TransferFunction};

/// Static voltage → steady-state speed map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorMap {
    pub op_v: f64,
    pub op_speed_mps: f64,
    /// Slope in the linear range ((m/s)/V): the plant's DC gain.
    pub gain_mps_per_v: f64,
    /// Width of the linear range above the operating point (V).
    pub linear_span_v: f64,
    /// Speed the saturating motor approaches (m/s).
    pub speed_max_mps: f64,
}

impl Default for MotorMap {
    fn default() -> Self {
        MotorMap {
            op_v: 11.0,
            op_speed_mps: 1.0,
            gain_mps_per_v: 0.3,
            linear_span_v: 10.0,
            speed_max_mps: 5.0,
        }
    }
}

impl MotorMap {
    /// Steady-state speed for a constant voltage (odd-symmetric for reverse).
    pub fn speed(&self, voltage_v: f64) -> f64 {
        if !voltage_v.is_finite() {
            return 0.0;
        }
        let u = voltage_v.abs();
        let top_v = self.op_v + self.linear_span_v;
        let top_speed = self.op_speed_mps + self.gain_mps_per_v * self.linear_span_v;
        let s = if u >= top_v {
            let head = (self.speed_max_mps - top_speed).max(1e-6);
            top_speed + head * (self.gain_mps_per_v * (u - top_v) / head).tanh()
        } else {
            (self.op_speed_mps + self.gain_mps_per_v * (u - self.op_v)).max(0.0)
        };
        s * voltage_v.signum()
    }
}

/// Voltage in, front-wheel speed out.
#[derive(Debug, Clone)]
pub struct VelocityPlant {
    map: MotorMap,
    dynamics: DiscreteModel,
    speed_mps: f64,
}

impl VelocityPlant {
    /// `zero`, `pole1`, `pole2` are the positive numbers of the factors (s+z), (s+p).
    pub fn new(
        map: MotorMap,
        zero: f64,
        pole1: f64,
        pole2: f64,
        delay_s: f64,
        step_s: f64,
    ) -> Result<Self, LtiError> {
        // Unit DC gain: the map carries the gain.
        let k = pole1 * pole2 / zero;
        let tf = TransferFunction::from_factors(k, &[zero], &[pole1, pole2], delay_s);
        Ok(VelocityPlant {
            map,
            dynamics: tf.discretize_zoh(step_s)?,
            speed_mps: 0.0,
        })
    }

    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    pub fn map(&self) -> &MotorMap {
        &self.map
    }

    /// Start in steady state at `voltage_v`.
    pub fn settle_at(&mut self, voltage_v: f64) {
        let s = self.map.speed(voltage_v);
        self.dynamics.reset(s);
        self.speed_mps = s;
    }

    /// Hold `voltage_v` for one simulator step.
    pub fn step(&mut self, voltage_v: f64) -> f64 {
        self.speed_mps = self.dynamics.step(self.map.speed(voltage_v));
        self.speed_mps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_is_linear_around_operating_point() {
        let m = MotorMap::default();
        assert!((m.speed(11.0) - 1.0).abs() < 1e-12);
        assert!((m.speed(16.0) - 2.5).abs() < 1e-12);
        assert!((m.speed(21.0) - 4.0).abs() < 1e-12, "+10 V → 4 m/s");
        // Zero speed at 11 − 1/0.3 = 7.667 V and below.
        assert_eq!(m.speed(7.0), 0.0);
        assert!(m.speed(8.0) > 0.0);
        // Saturates towards 5 m/s, continuous slope at the knee.
        assert!(m.speed(48.0) < 5.0 && m.speed(48.0) > 4.9);
        let slope = (m.speed(21.001) - m.speed(21.0)) / 0.001;
        assert!((slope - 0.3).abs() < 1e-3);
        assert!((m.speed(-11.0) + 1.0).abs() < 1e-12);
        assert_eq!(m.speed(f64::NAN), 0.0);
    }

    #[test]
    fn plant_settles_to_map_speed_after_delay() {
        let mut p = VelocityPlant::new(MotorMap::default(), 2.8, 0.44, 5.0, 0.3, 0.01).unwrap();
        p.settle_at(11.0);
        assert!((p.speed_mps() - 1.0).abs() < 1e-9);
        // A +5 V step (the paper's first validation step) shows nothing for 0.3 s…
        for _ in 0..30 {
            assert!((p.step(16.0) - 1.0).abs() < 1e-9);
        }
        // …then rises to 2.5 m/s.
        for _ in 0..6000 {
            p.step(16.0);
        }
        assert!((p.speed_mps() - 2.5).abs() < 1e-6);
    }
}
