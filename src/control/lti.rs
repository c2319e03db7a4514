//! Linear time-invariant models: continuous transfer functions with dead
//! time, and their exact zero-order-hold discretisation.
//!
//! The paper analyses its controller against "a zero-order hold equivalent of
//! the continuous-time plant", so both the simulator and the design tool use
//! the exact ZOH equivalent computed with the matrix exponential, and dead
//! time that is not a whole number of samples is handled exactly (the input
//! switches part-way through a sample period).

use nalgebra::{Complex, DMatrix, DVector};
use thiserror::Error;

/// Errors building or discretising a model.
#[derive(Debug, Error, PartialEq)]
pub enum LtiError {
    #[error("denominator must have a non-zero leading coefficient")]
    BadDenominator,
    #[error("transfer function is improper (numerator order {num} > denominator order {den})")]
    Improper { num: usize, den: usize },
    #[error("sample time must be positive and finite, got {0}")]
    BadSampleTime(f64),
    #[error("delay must be non-negative and finite, got {0}")]
    BadDelay(f64),
}

/// A continuous-time SISO transfer function `num(s)/den(s) · e^(−delay·s)`.
/// Polynomials are stored highest power first.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    pub num: Vec<f64>,
    pub den: Vec<f64>,
    pub delay_s: f64,
}

/// Multiply two polynomials (highest power first).
pub fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, ai) in a.iter().enumerate() {
        for (j, bj) in b.iter().enumerate() {
            out[i + j] += ai * bj;
        }
    }
    out
}

/// Evaluate a polynomial (highest power first) at a complex point.
pub fn poly_eval(p: &[f64], s: Complex<f64>) -> Complex<f64> {
    p.iter().fold(Complex::new(0.0, 0.0), |acc, &c| {
        acc * s + Complex::new(c, 0.0)
    })
}

impl TransferFunction {
    /// `gain · Π(s+z_i) / Π(s+p_j) · e^(−delay s)`, with zeros and poles given as
    /// the positive numbers z, p of the factors `(s+z)`, `(s+p)`.
    pub fn from_factors(gain: f64, zeros: &[f64], poles: &[f64], delay_s: f64) -> Self {
        let mut num = vec![gain];
        for z in zeros {
            num = poly_mul(&num, &[1.0, *z]);
        }
        let mut den = vec![1.0];
        for p in poles {
            den = poly_mul(&den, &[1.0, *p]);
        }
        TransferFunction { num, den, delay_s }
    }

    /// The paper's velocity plant `K (s+2.8)/((s+0.44)(s+5)) e^(−0.3 s)` scaled
    /// so that its DC gain is `dc_gain` (m/s per V). The paper does not give K;
    /// the default DC gain is 0.3 (m/s)/V, i.e. K = 0.3·0.44·5/2.8 ≈ 0.2357.
    pub fn paper_velocity_plant(dc_gain: f64) -> Self {
        let k = dc_gain * 0.44 * 5.0 / 2.8;
        Self::from_factors(k, &[2.8], &[0.44, 5.0], 0.3)
    }

    /// Static (DC) gain `num(0)/den(0)`; infinite for a pure integrator.
    pub fn dc_gain(&self) -> f64 {
        let n = self.num.last().copied().unwrap_or(0.0);
        let d = self.den.last().copied().unwrap_or(0.0);
        n / d
    }

    /// Frequency response `G(jω)` including the dead time.
    pub fn freq_response(&self, omega_rad_s: f64) -> Complex<f64> {
        let s = Complex::new(0.0, omega_rad_s);
        let g = poly_eval(&self.num, s) / poly_eval(&self.den, s);
        g * Complex::from_polar(1.0, -omega_rad_s * self.delay_s)
    }

    /// Controllable-canonical state-space realisation (without the delay).
    pub fn to_state_space(&self) -> Result<StateSpace, LtiError> {
        let lead = match self.den.iter().position(|c| *c != 0.0) {
            Some(i) => i,
            None => return Err(LtiError::BadDenominator),
        };
        let den: Vec<f64> = self.den[lead..]
            .iter()
            .map(|c| c / self.den[lead])
            .collect();
        let num_lead = self
            .num
            .iter()
            .position(|c| *c != 0.0)
            .unwrap_or(self.num.len());
        let num_raw: Vec<f64> = self.num[num_lead..]
            .iter()
            .map(|c| c / self.den[lead])
            .collect();
        let n = den.len() - 1;
        if num_raw.len() > den.len() {
            return Err(LtiError::Improper {
                num: num_raw.len().saturating_sub(1),
                den: n,
            });
        }
        // Pad the numerator to n+1 coefficients.
        let mut num = vec![0.0; den.len() - num_raw.len()];
        num.extend_from_slice(&num_raw);
        let d = num[0];
        let mut a = DMatrix::zeros(n, n);
        let mut b = DVector::zeros(n);
        let mut c = DMatrix::zeros(1, n);
        if n > 0 {
            for i in 0..n - 1 {
                a[(i, i + 1)] = 1.0;
            }
            for j in 0..n {
                a[(n - 1, j)] = -den[n - j];
            }
            b[n - 1] = 1.0;
            for j in 0..n {
                // strictly proper remainder: num - d·den
                c[(0, j)] = num[n - j] - d * den[n - j];
            }
        }
        Ok(StateSpace { a, b, c, d })
    }

    /// Exact ZOH discretisation at `sample_s`, dead time included.
    pub fn discretize_zoh(&self, sample_s: f64) -> Result<DiscreteModel, LtiError> {
        DiscreteModel::new(&self.to_state_space()?, sample_s, self.delay_s)
    }
}

/// Continuous state-space model `ẋ = A x + B u`, `y = C x + D u`.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub c: DMatrix<f64>,
    pub d: f64,
}

/// `(e^{A t}, ∫₀ᵗ e^{Aσ} dσ · B)` from one exponential of the augmented matrix.
fn zoh_pair(a: &DMatrix<f64>, b: &DVector<f64>, t: f64) -> (DMatrix<f64>, DVector<f64>) {
    let n = a.nrows();
    let mut m = DMatrix::zeros(n + 1, n + 1);
    m.view_mut((0, 0), (n, n)).copy_from(&(a * t));
    m.view_mut((0, n), (n, 1)).copy_from(&(b * t));
    let e = m.exp();
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gamma = e.view((0, n), (n, 1)).column(0).into_owned();
    (phi, gamma)
}

/// A ZOH-discretised plant with its dead time: a stateful simulator that is
/// fed one input sample per period and returns one output sample.
///
/// With dead time `τ = N·T + θ` (0 ≤ θ < T), during period k the plant sees
/// `u[k−N−1]` for the first θ seconds and `u[k−N]` for the rest, so
/// `x[k+1] = Φ x[k] + Γa u[k−N−1] + Γb u[k−N]` — exact for any delay.
#[derive(Debug, Clone)]
pub struct DiscreteModel {
    pub sample_s: f64,
    pub phi: DMatrix<f64>,
    /// Input matrix for the older input sample (non-zero only for fractional delays).
    pub gamma_a: DVector<f64>,
    /// Input matrix for the newer input sample.
    pub gamma_b: DVector<f64>,
    pub c: DMatrix<f64>,
    pub d: f64,
    /// Whole samples of dead time (N).
    pub delay_samples: usize,
    /// Fraction of a sample of dead time (θ/T).
    pub delay_frac: f64,
    x: DVector<f64>,
    /// Scratch for the next state, so that a step allocates nothing.
    next: DVector<f64>,
    /// The last N+1 inputs as a ring: `history[head]` is the oldest, the
    /// slot before it the newest. A ring rather than a deque because the
    /// simulator steps this model at every sub-step.
    history: Vec<f64>,
    head: usize,
}

impl DiscreteModel {
    pub fn new(ss: &StateSpace, sample_s: f64, delay_s: f64) -> Result<Self, LtiError> {
        if !(sample_s.is_finite() && sample_s > 0.0) {
            return Err(LtiError::BadSampleTime(sample_s));
        }
        if !(delay_s.is_finite() && delay_s >= 0.0) {
            return Err(LtiError::BadDelay(delay_s));
        }
        let ratio = delay_s / sample_s;
        // Snap delays within rounding noise of a whole number of samples.
        let mut whole = ratio.floor();
        let mut frac = ratio - whole;
        if frac > 1.0 - 1e-9 {
            whole += 1.0;
            frac = 0.0;
        } else if frac < 1e-9 {
            frac = 0.0;
        }
        let theta = frac * sample_s;
        let n = ss.a.nrows();
        let (phi, gamma_b, gamma_a) = if theta == 0.0 {
            let (phi, g) = zoh_pair(&ss.a, &ss.b, sample_s);
            (phi, g, DVector::zeros(n))
        } else {
            let (phi, _) = zoh_pair(&ss.a, &ss.b, sample_s);
            let (phi_rest, gb) = zoh_pair(&ss.a, &ss.b, sample_s - theta);
            let (_, g_theta) = zoh_pair(&ss.a, &ss.b, theta);
            (phi, gb, phi_rest * g_theta)
        };
        let delay_samples = whole as usize;
        let mut model = DiscreteModel {
            sample_s,
            phi,
            gamma_a,
            gamma_b,
            c: ss.c.clone(),
            d: ss.d,
            delay_samples,
            delay_frac: frac,
            x: DVector::zeros(n),
            next: DVector::zeros(n),
            history: vec![0.0; delay_samples + 1],
            head: 0,
        };
        model.reset(0.0);
        Ok(model)
    }

    /// Reset to the steady state for a constant input `u` (zero state if `u` = 0).
    pub fn reset(&mut self, u: f64) {
        self.history.clear();
        self.history.resize(self.delay_samples + 1, u);
        self.head = 0;
        let n = self.phi.nrows();
        if u == 0.0 || n == 0 {
            self.x = DVector::zeros(n);
        } else {
            // x = (I − Φ)^{-1} (Γa + Γb) u
            let i_minus = DMatrix::identity(n, n) - &self.phi;
            let g = (&self.gamma_a + &self.gamma_b) * u;
            self.x = i_minus.lu().solve(&g).unwrap_or_else(|| DVector::zeros(n));
        }
    }

    /// Output at the current sample, before the new input is applied.
    pub fn output(&self) -> f64 {
        let u_now = self.history.get(self.head).copied().unwrap_or(0.0);
        let d_term = if self.delay_frac == 0.0 {
            self.d * u_now
        } else {
            0.0
        };
        // C x, summed in the same order as nalgebra's product, without a temporary.
        if let (&[c0, c1], &[x0, x1]) = (self.c.as_slice(), self.x.as_slice()) {
            return c1 * x1 + c0 * x0 + d_term;
        }
        let n = self.x.nrows();
        let mut cx = 0.0;
        if n > 0 {
            cx = self.c[(0, 0)] * self.x[0];
            for j in 1..n {
                cx += self.c[(0, j)] * self.x[j];
            }
        }
        cx + d_term
    }

    /// Apply input `u[k]` and advance one sample; returns `y[k+1]`.
    pub fn step(&mut self, u: f64) -> f64 {
        // The ring holds u[k−N−1] … u[k−1], the oldest at `head`: take it
        // out, put u[k] in its slot, and u[k−N] is the oldest.
        let len = self.history.len();
        let (u_old, u_new) = match self.history.get_mut(self.head) {
            Some(slot) => {
                let old = std::mem::replace(slot, u); // u[k−N−1]
                self.head = if self.head + 1 == len {
                    0
                } else {
                    self.head + 1
                };
                (old, self.history.get(self.head).copied().unwrap_or(u)) // u[k−N]
            }
            None => (0.0, u),
        };
        // x ← Φ x + Γa u_old + Γb u_new, in place (same arithmetic as the
        // matrix expression, without its temporaries): this runs for every
        // simulator sub-step. The velocity plant's order is written out:
        // the same sums in the same order as the general loop below.
        let n = self.x.nrows();
        if let (&[p00, p10, p01, p11], &[ga0, ga1], &[gb0, gb1], [x0, x1]) = (
            self.phi.as_slice(),
            self.gamma_a.as_slice(),
            self.gamma_b.as_slice(),
            self.x.as_mut_slice(),
        ) {
            let n0 = p00 * *x0 + p01 * *x1 + ga0 * u_old + gb0 * u_new;
            let n1 = p10 * *x0 + p11 * *x1 + ga1 * u_old + gb1 * u_new;
            (*x0, *x1) = (n0, n1);
            return self.output();
        }
        // Φ x summed column by column, as nalgebra's product does, without
        // its generic dispatch.
        let (phi, x, ga, gb) = (
            self.phi.as_slice(),
            self.x.as_slice(),
            self.gamma_a.as_slice(),
            self.gamma_b.as_slice(),
        );
        for (i, next) in self.next.as_mut_slice().iter_mut().enumerate() {
            let mut v = phi[i] * x[0];
            for j in 1..n {
                v += phi[i + j * n] * x[j];
            }
            *next = v + ga[i] * u_old + gb[i] * u_new;
        }
        std::mem::swap(&mut self.x, &mut self.next);
        self.output()
    }

    /// Steady-state gain `C (I−Φ)^{-1} (Γa+Γb) + D`.
    pub fn dc_gain(&self) -> f64 {
        let n = self.phi.nrows();
        let i_minus = DMatrix::identity(n, n) - &self.phi;
        match i_minus.lu().solve(&(&self.gamma_a + &self.gamma_b)) {
            Some(v) => (&self.c * v)[(0, 0)] + self.d,
            None => f64::INFINITY,
        }
    }

    /// Frequency response `G(e^{jωT})` of the discrete model (delay included).
    pub fn freq_response(&self, omega_rad_s: f64) -> Complex<f64> {
        let n = self.phi.nrows();
        let z = Complex::from_polar(1.0, omega_rad_s * self.sample_s);
        let zinv = Complex::new(1.0, 0.0) / z;
        // (zI − Φ)^{-1} in complex arithmetic.
        let mut m = DMatrix::<Complex<f64>>::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                let id = if i == j { z } else { Complex::new(0.0, 0.0) };
                m[(i, j)] = id - Complex::new(self.phi[(i, j)], 0.0);
            }
        }
        let g: DVector<Complex<f64>> = DVector::from_iterator(
            n,
            (0..n).map(|i| {
                Complex::new(self.gamma_b[i], 0.0) + Complex::new(self.gamma_a[i], 0.0) * zinv
            }),
        );
        let sol = match m.lu().solve(&g) {
            Some(s) => s,
            None => return Complex::new(f64::INFINITY, 0.0),
        };
        let mut y = Complex::new(0.0, 0.0);
        for i in 0..n {
            y += Complex::new(self.c[(0, i)], 0.0) * sol[i];
        }
        y += Complex::new(self.d, 0.0);
        y * zinv.powu(self.delay_samples as u32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> TransferFunction {
        TransferFunction::paper_velocity_plant(0.3)
    }

    #[test]
    fn paper_gain_constant() {
        let tf = paper();
        // K = 0.3·0.44·5/2.8
        assert!((tf.num[0] - 0.235_714_285_7).abs() < 1e-9);
        assert!((tf.dc_gain() - 0.3).abs() < 1e-12);
        assert_eq!(tf.den, vec![1.0, 5.44, 2.2]);
    }

    #[test]
    fn zoh_dc_gain_equals_continuous() {
        for t in [0.01, 0.05, 0.1] {
            let dm = paper().discretize_zoh(t).unwrap();
            assert!((dm.dc_gain() - 0.3).abs() < 1e-9, "T={t}: {}", dm.dc_gain());
        }
    }

    #[test]
    fn first_nonzero_step_sample_after_delay() {
        let mut dm = paper().discretize_zoh(0.05).unwrap();
        assert_eq!(dm.delay_samples, 6);
        let mut first = None;
        for k in 1..40 {
            let y = dm.step(1.0);
            if y.abs() > 1e-12 && first.is_none() {
                first = Some(k);
            }
        }
        let t_first = first.unwrap() as f64 * 0.05;
        assert!((t_first - 0.35).abs() < 1e-9, "first non-zero at {t_first}");
    }

    #[test]
    fn step_response_matches_analytic() {
        // Without delay: y(t) = 0.3 + A e^{-0.44 t} + B e^{-5 t}, from partial fractions
        // of K(s+2.8)/(s(s+0.44)(s+5)).
        let k = 0.3 * 0.44 * 5.0 / 2.8;
        let a = k * (2.8 - 0.44) / (-0.44 * (5.0 - 0.44));
        let b = k * (2.8 - 5.0) / (-5.0 * (0.44 - 5.0));
        let mut tf = paper();
        tf.delay_s = 0.0;
        let mut dm = tf.discretize_zoh(0.05).unwrap();
        for k_s in 1..=100 {
            let y = dm.step(1.0);
            let t = k_s as f64 * 0.05;
            let exact = 0.3 + a * (-0.44 * t).exp() + b * (-5.0 * t).exp();
            assert!((y - exact).abs() < 1e-9, "t={t}: {y} vs {exact}");
        }
    }

    #[test]
    fn fractional_delay_is_exact() {
        // A delay of 0.325 s at T=0.05 must equal the response at T=0.025 with a
        // whole-sample delay of 13, sampled every other step.
        let mut tf = paper();
        tf.delay_s = 0.325;
        let mut coarse = tf.discretize_zoh(0.05).unwrap();
        let mut fine = tf.discretize_zoh(0.025).unwrap();
        assert_eq!(fine.delay_frac, 0.0);
        assert!((coarse.delay_frac - 0.5).abs() < 1e-9);
        for _ in 0..60 {
            let yc = coarse.step(1.0);
            fine.step(1.0);
            let yf = fine.step(1.0);
            assert!((yc - yf).abs() < 1e-9);
        }
    }

    #[test]
    fn discrete_freq_response_matches_continuous_at_low_frequency() {
        let tf = paper();
        let dm = tf.discretize_zoh(0.01).unwrap();
        let w = 0.5;
        let gc = tf.freq_response(w);
        // ZOH adds a half-sample lag; at low ωT the responses agree closely.
        let gd = dm.freq_response(w) * Complex::from_polar(1.0, w * 0.005);
        assert!((gc - gd).norm() < 1e-3 * gc.norm(), "{gc} vs {gd}");
    }

    #[test]
    fn steady_state_reset() {
        let mut dm = paper().discretize_zoh(0.05).unwrap();
        dm.reset(2.0);
        assert!((dm.output() - 0.6).abs() < 1e-9);
        let y = dm.step(2.0);
        assert!((y - 0.6).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_inputs() {
        assert_eq!(
            paper().discretize_zoh(0.0).unwrap_err(),
            LtiError::BadSampleTime(0.0)
        );
        let tf = TransferFunction {
            num: vec![1.0, 0.0, 0.0],
            den: vec![1.0, 1.0],
            delay_s: 0.0,
        };
        assert!(matches!(
            tf.to_state_space(),
            Err(LtiError::Improper { .. })
        ));
    }
}
