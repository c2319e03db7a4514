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
}

impl SmithModel {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn correction_is_the_undelayed_minus_the_delayed_response() {
        let m = SmithModel {
            dc_gain_mps_per_v: 0.3,
            zero: 2.8,
            pole1: 0.44,
            pole2: 5.0,
            delay_s: 0.3,
        };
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
}
