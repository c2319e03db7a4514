//! Smith predictor for the velocity loop: an internal model of the plant
//! runs beside it twice, once without and once with the plant's dead time.
//! The controller sees `measured + (ŷ_undelayed − ŷ_delayed)`, i.e. (with a
//! good model) the speed the plant *will* have once the dead time has
//! passed, so the PI can be tuned as if there were no delay.
//!
//! Both model copies are driven by the voltage actually applied (after the
//! duty limits), so saturation does not make the prediction drift. Only the
//! difference of the two outputs is used, which has no static part: the
//! operating point of the model does not matter, and the predictor is
//! primed in steady state at the first applied voltage.

use super::lti::{DiscreteModel, LtiError, TransferFunction};

/// The internal model's parameters: `K (s+z)/((s+p₁)(s+p₂)) e^(−τs)` given by
/// its DC gain, as the `VEL_SM_*` parameters hold it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmithModel {
    pub dc_gain_mps_per_v: f64,
    pub zero: f64,
    pub pole1: f64,
    pub pole2: f64,
    pub delay_s: f64,
    /// Top of the motor's linear range (V): the model is not driven above
    /// it, because the motor saturates there and a linear model that saw
    /// the whole kick of a large step would predict far more speed than
    /// comes, and the loop would wind up against that error.
    pub linear_max_v: f64,
}

impl SmithModel {
    /// The paper's identified plant (DC gain 0.3 (m/s)/V at 11 V, linear
    /// for 10 V above it): the `VEL_SM_*` and `VEL_LIN_MAX_V` defaults.
    pub fn paper() -> Self {
        SmithModel {
            dc_gain_mps_per_v: 0.3,
            zero: 2.8,
            pole1: 0.44,
            pole2: 5.0,
            delay_s: 0.3,
            linear_max_v: 21.0,
        }
    }

    /// The model as a transfer function (`K = dc·p₁p₂/z`).
    pub fn transfer_function(&self) -> TransferFunction {
        let k = self.dc_gain_mps_per_v * self.pole1 * self.pole2 / self.zero;
        TransferFunction::from_factors(k, &[self.zero], &[self.pole1, self.pole2], self.delay_s)
    }
}

/// The runtime predictor.
#[derive(Debug, Clone)]
pub struct SmithPredictor {
    undelayed: DiscreteModel,
    delayed: DiscreteModel,
    primed: bool,
}

impl SmithPredictor {
    /// From any strictly proper model with delay, at the loop's sample time.
    pub fn new(model: &TransferFunction, sample_s: f64) -> Result<Self, LtiError> {
        let undelayed = TransferFunction {
            delay_s: 0.0,
            ..model.clone()
        }
        .discretize_zoh(sample_s)?;
        let delayed = model.discretize_zoh(sample_s)?;
        Ok(SmithPredictor {
            undelayed,
            delayed,
            primed: false,
        })
    }

    /// `ŷ_undelayed − ŷ_delayed` at the current sample (m/s).
    pub fn correction(&self) -> f64 {
        if self.primed {
            self.undelayed.output() - self.delayed.output()
        } else {
            0.0
        }
    }

    /// Record the voltage applied over the coming period and advance.
    pub fn advance(&mut self, applied_v: f64) {
        let u = if applied_v.is_finite() {
            applied_v
        } else {
            0.0
        };
        if !self.primed {
            self.reset(u);
        }
        self.undelayed.step(u);
        self.delayed.step(u);
    }

    /// Steady state at a constant voltage (zero correction).
    pub fn reset(&mut self, applied_v: f64) {
        self.undelayed.reset(applied_v);
        self.delayed.reset(applied_v);
        self.primed = true;
    }

    /// Forget everything; primed again at the next applied voltage.
    pub fn clear(&mut self) {
        self.primed = false;
    }
}

/// The set-point weight b of a PI, `u = Kp (b r − y) + I(r − y)`, realised
/// as the equivalent prefilter on the reference in front of the plain PI:
/// `F(z) = (Kp b + I(z)) / (Kp + I(z))` with the paper's trapezoidal
/// `I(z) = (Ki T/2)(z+1)/(z−1)`. Both give the same response, but the
/// weighted form applied to absolute speeds would park `Kp (b − 1) r`
/// volts in the integrator, which its limits would clip; the prefilter has
/// unit DC gain and leaves the integrator where it would be anyway.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SetpointFilter {
    /// Last (reference, filtered reference); `None` until primed.
    prev: Option<(f64, f64)>,
}

impl SetpointFilter {
    /// Filter the reference `r` for PI gains `kp`, `ki` and weight `b` at
    /// step `dt_s`. Passes `r` through (and re-primes) when the weight is
    /// 1 or the gains leave no integrator to balance it.
    pub fn step(&mut self, r: f64, kp: f64, ki: f64, b: f64, dt_s: f64) -> f64 {
        let a = ki * dt_s / 2.0;
        let usable = r.is_finite()
            && b.is_finite()
            && b != 1.0
            && kp.is_finite()
            && kp >= 0.0
            && a.is_finite()
            && a > 0.0;
        let out = match self.prev {
            Some((rp, fp)) if usable => {
                ((kp - a) * fp + (kp * b + a) * r - (kp * b - a) * rp) / (kp + a)
            }
            _ => r,
        };
        self.prev = out.is_finite().then_some((r, out));
        out
    }

    /// Steady state at the reference `r` (the next step starts from it).
    pub fn prime(&mut self, r: f64) {
        self.prev = r.is_finite().then_some((r, r));
    }

    /// Forget everything; primed again at the next reference.
    pub fn clear(&mut self) {
        self.prev = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn correction_is_the_undelayed_minus_the_delayed_response() {
        let m = SmithModel::paper();
        let tf = m.transfer_function();
        assert!((tf.dc_gain() - 0.3).abs() < 1e-12);
        let mut p = SmithPredictor::new(&tf, 0.05).unwrap();
        assert_eq!(p.correction(), 0.0);
        p.advance(11.0);
        assert!(p.correction().abs() < 1e-12, "primed in steady state");
        // A +1 V step: during the dead time the correction is the whole
        // undelayed response; long after, it vanishes.
        let mut free = tf.clone();
        free.delay_s = 0.0;
        let mut reference = free.discretize_zoh(0.05).unwrap();
        reference.reset(0.0);
        for k in 0..6 {
            let c = p.correction();
            let want = reference.output();
            assert!((c - want).abs() < 1e-12, "k {k}: {c} vs {want}");
            p.advance(12.0);
            reference.step(1.0);
        }
        for _ in 0..2000 {
            p.advance(12.0);
        }
        assert!(p.correction().abs() < 1e-9);
        p.advance(f64::NAN);
        assert!(p.correction().is_finite());
    }

    #[test]
    fn setpoint_filter_equals_the_weighted_pi() {
        // Pure integrator plant y' = u (Euler at T) closed by the weighted PI
        // and by the plain PI behind the prefilter: the same trajectories.
        let (kp, ki, b, t) = (20.0, 40.0, 0.4, 0.05);
        let a = ki * t / 2.0;
        let (mut y1, mut i1, mut e1p) = (1.0, 0.0, 0.0);
        let (mut y2, mut i2, mut e2p) = (1.0, 0.0, 0.0);
        let mut f = SetpointFilter::default();
        f.prime(1.0);
        // Both integrators start holding the steady state at r = y = 1.
        for k in 0..200 {
            let r = if k < 50 { 3.0 } else { 0.5 };
            // weighted, in deviations from the start (r0 = y0 = 1)
            let e1 = r - y1;
            i1 += a * (e1 + e1p);
            e1p = e1;
            let u1 = kp * (b * (r - 1.0) - (y1 - 1.0)) + i1;
            // prefilter + plain PI
            let rf = f.step(r, kp, ki, b, t);
            let e2 = rf - y2;
            i2 += a * (e2 + e2p);
            e2p = e2;
            let u2 = kp * e2 + i2;
            assert!((u1 - u2).abs() < 1e-9, "k {k}: {u1} vs {u2}");
            y1 += t * u1 * 0.1;
            y2 += t * u2 * 0.1;
        }
        // Unit DC gain: a constant reference comes through unchanged.
        for _ in 0..2000 {
            f.step(2.0, kp, ki, b, t);
        }
        assert!((f.step(2.0, kp, ki, b, t) - 2.0).abs() < 1e-9);
        // Weight 1, no integrator, or garbage: passed through, never NaN.
        assert_eq!(f.step(1.5, kp, ki, 1.0, t), 1.5);
        assert_eq!(f.step(1.7, kp, 0.0, b, t), 1.7);
        assert!(f.step(f64::NAN, kp, ki, b, t).is_nan());
        assert_eq!(f.step(1.0, kp, ki, b, t), 1.0, "re-primed after NaN");
    }

    #[test]
    fn paper_model_is_the_parameter_defaults() {
        use crate::params::{ParamStore, P};
        let mut p = ParamStore::new();
        p.set(P::VEL_SMITH, 1.0).unwrap();
        let cfg = crate::vehicle::cascade::CascadeConfig::from_params(&p);
        assert_eq!(cfg.velocity.smith, Some(SmithModel::paper()));
    }
}
