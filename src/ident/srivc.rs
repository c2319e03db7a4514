//! Continuous-time identification with delay: the simplified refined
//! instrumental-variable method (SRIVC, Young) for the rational part and a
//! search over the dead time.
//!
//! Model (deviations from the operating point):
//! `y(t) = B(s)/A(s) · u(t − τ) + e(t)`, with `A(s) = sⁿ + a₁sⁿ⁻¹ + … + aₙ`
//! (n = `na` poles) and `B(s) = b₀sᵐ + … + bₘ` (m = `nb` zeros, m < n).
//! The default n = 2, m = 1 is the paper's `K (s+z)/((s+p₁)(s+p₂)) e^(−τs)`.
//!
//! For a given τ, SRIVC iterates:
//! 1. prefilter with `1/Â(s)` (from the previous iterate; the first pass uses
//!    `1/(s+λ)ⁿ` and plain least squares): `y_f⁽ⁱ⁾ = sⁱ/Â · y`,
//!    `u_f⁽ⁱ⁾ = sⁱ/Â · u(t−τ)`;
//! 2. instruments from the auxiliary model `x̂ = B̂/Â · u(t−τ)`, filtered
//!    the same way: `x̂_f⁽ⁱ⁾ = sⁱ B̂/Â² · u(t−τ)`;
//! 3. solve `y_f⁽ⁿ⁾ = φᵀθ` by instrumental variables,
//!    `φ = [−y_f⁽ⁿ⁻¹⁾ … −y_f⁽⁰⁾, u_f⁽ᵐ⁾ … u_f⁽⁰⁾]`, `ζ` the same with `x̂_f`
//!    in place of `y_f`: `θ = (Σ ζφᵀ)⁻¹ Σ ζ y_f⁽ⁿ⁾` (nalgebra LU);
//!
//! until θ stops changing. The input is known to be piecewise constant
//! (zero-order hold), so every filter driven by `u(t−τ)` is computed
//! exactly (matrix exponential, fractional delays included); only the
//! measured output's inter-sample behaviour is assumed (first-order hold,
//! linear between samples).
//!
//! The delay is chosen on a grid (step T/2 up to `delay_max_s`) and refined
//! by golden-section search, minimising the simulation error
//! `Σ (y − B̂/Â u(t−τ))²` on the estimation data. The estimation data are the
//! first `1 − holdout` of the log; the fit percentage
//! `100·(1 − ‖y−ŷ‖/‖y−ȳ‖)` is reported on the held-out rest (the model is
//! simulated over the whole record from the initial steady state).
//!
//! The operating point is the log's initial steady state: the first input
//! value and the mean output before the input first changes.

use super::log::ExperimentLog;
use super::model::{factor, ComplexPair, ModelFile};
use super::IdentError;
use crate::control::lti::{poly_mul, TransferFunction};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// Options of the identification.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentOptions {
    /// Number of poles n.
    pub na: usize,
    /// Number of zeros m (m < n).
    pub nb: usize,
    /// Largest dead time searched (s).
    pub delay_max_s: f64,
    /// Delay grid step (s); `None`: half the sample period.
    pub delay_step_s: Option<f64>,
    /// Use this delay instead of searching.
    pub fixed_delay_s: Option<f64>,
    /// Share of the log (at its end) held out for validation.
    pub holdout: f64,
    /// Corner λ of the first prefilter `1/(s+λ)ⁿ` (rad/s).
    pub initial_lambda: f64,
    pub max_iterations: usize,
    /// Samples after the excitation starts on which the coarse delay grid
    /// is fitted. On a long log the grid's ranking is settled well before
    /// its end, and a wrong delay's fit runs to the iteration cap, so the
    /// grid on all of it cost minutes; the neighbours of the grid's best
    /// and the refinement are fitted on all the estimation samples.
    pub grid_window_samples: usize,
    /// Threads fitting independent candidates at once; `None`: every core.
    /// The result does not depend on it.
    pub threads: Option<usize>,
}

/// The default coarse-grid window: 1,000 s at the paper's 20 Hz.
pub const GRID_WINDOW_SAMPLES: usize = 20_000;

impl IdentOptions {
    /// The threads to fit candidates on: `threads`, or every core.
    pub fn thread_count(&self) -> usize {
        self.threads
            .unwrap_or_else(super::parallel::available_threads)
            .max(1)
    }
}

impl Default for IdentOptions {
    fn default() -> Self {
        IdentOptions {
            na: 2,
            nb: 1,
            delay_max_s: 1.0,
            delay_step_s: None,
            fixed_delay_s: None,
            holdout: 0.3,
            initial_lambda: 2.0,
            max_iterations: 40,
            grid_window_samples: GRID_WINDOW_SAMPLES,
            threads: None,
        }
    }
}

/// What the identification found.
#[derive(Debug, Clone, Serialize)]
pub struct IdentReport {
    /// Static gain B(0)/A(0) ((m/s)/V).
    pub dc_gain: f64,
    /// Real zeros z of the factors (s+z).
    pub zeros: Vec<f64>,
    /// Real poles p of the factors (s+p).
    pub poles: Vec<f64>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub complex_zeros: Vec<ComplexPair>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub complex_poles: Vec<ComplexPair>,
    pub delay_s: f64,
    /// NRMSE fit on the held-out data (%); `None` when nothing is held out.
    pub fit_pct: Option<f64>,
    /// NRMSE fit on the estimation data (%).
    pub fit_estimation_pct: f64,
    /// Leading numerator coefficient K.
    pub gain_k: f64,
    pub num: Vec<f64>,
    pub den: Vec<f64>,
    pub na: usize,
    pub nb: usize,
    pub iterations: usize,
    pub operating_point_v: f64,
    pub operating_speed_mps: f64,
    pub sample_s: f64,
    pub estimation_samples: usize,
    pub validation_samples: usize,
    /// RMS of the simulation error on the estimation data (m/s).
    pub rms_error_mps: f64,
    pub warnings: Vec<String>,
}

impl IdentReport {
    pub fn transfer_function(&self) -> TransferFunction {
        TransferFunction {
            num: self.num.clone(),
            den: self.den.clone(),
            delay_s: self.delay_s,
        }
    }

    pub fn model_file(&self) -> ModelFile {
        let mut m = ModelFile::from_transfer_function(&self.transfer_function());
        m.fit_pct = self.fit_pct;
        m.operating_point_v = Some(self.operating_point_v);
        m.operating_speed_mps = Some(self.operating_speed_mps);
        m.sample_s = Some(self.sample_s);
        m
    }

    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "model        {} pole(s), {} zero(s), delay {:.4} s (SRIVC, {} iterations at the chosen delay)\n",
            self.na, self.nb, self.delay_s, self.iterations
        ));
        s.push_str(&format!(
            "  num        {:?}\n  den        {:?}\n",
            self.num, self.den
        ));
        s.push_str(&format!(
            "  DC gain    {:.5} (m/s)/V   K = {:.5}\n",
            self.dc_gain, self.gain_k
        ));
        s.push_str(&format!(
            "  zeros      {:?}\n  poles      {:?}\n",
            round4(&self.zeros),
            round4(&self.poles)
        ));
        for c in &self.complex_zeros {
            s.push_str(&format!("  zero pair  (s+{:.4})² + {:.4}²\n", c.re, c.im));
        }
        for c in &self.complex_poles {
            s.push_str(&format!("  pole pair  (s+{:.4})² + {:.4}²\n", c.re, c.im));
        }
        s.push_str(&format!(
            "operating pt {:.3} V, {:.4} m/s; T = {} s\n",
            self.operating_point_v, self.operating_speed_mps, self.sample_s
        ));
        s.push_str(&format!(
            "fit          {} on {} held-out samples; {:.2} % on {} estimation samples (RMS error {:.4} m/s)\n",
            self.fit_pct.map(|f| format!("{f:.2} %")).unwrap_or_else(|| "n/a".into()),
            self.validation_samples,
            self.fit_estimation_pct,
            self.estimation_samples,
            self.rms_error_mps
        ));
        if self.warnings.is_empty() {
            s.push_str("warnings     none\n");
        } else {
            for w in &self.warnings {
                s.push_str(&format!("  ! {w}\n"));
            }
        }
        s
    }
}

fn round4(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| (x * 1e4).round() / 1e4).collect()
}

/// Deviation data of a log: `(u − u₀, y − y₀, u₀, y₀, T)`.
pub struct Deviations {
    pub du: Vec<f64>,
    pub dy: Vec<f64>,
    pub u0: f64,
    pub y0: f64,
    pub sample_s: f64,
    /// Index of the first input change.
    pub first_change: usize,
}

/// The operating point is the initial steady state: `u₀ = u[0]`, `y₀` the
/// mean output up to the first input change.
pub fn deviations(log: &ExperimentLog) -> Result<Deviations, IdentError> {
    let t = log.sample_s()?;
    let u = log.voltages();
    let y = log.speeds();
    let u0 = u[0];
    let first_change = u
        .iter()
        .position(|v| (v - u0).abs() > 1e-9)
        .ok_or_else(|| IdentError::Log("the input never changes: nothing to identify".into()))?;
    let base = &y[..=first_change.min(y.len() - 1)];
    let y0 = base.iter().sum::<f64>() / base.len() as f64;
    Ok(Deviations {
        du: u.iter().map(|v| v - u0).collect(),
        dy: y.iter().map(|v| v - y0).collect(),
        u0,
        y0,
        sample_s: t,
        first_change,
    })
}

/// Response samples `y[0..N)` of a strictly proper `tf` (delay included)
/// from rest to the zero-order-held input `u` (u before the record is 0).
pub fn simulate_zoh(
    tf: &TransferFunction,
    u: &[f64],
    sample_s: f64,
) -> Result<Vec<f64>, IdentError> {
    let ss = tf.to_state_space()?;
    if ss.d != 0.0 {
        return Err(IdentError::Failed(
            "internal: filter must be strictly proper".into(),
        ));
    }
    let dm = tf.discretize_zoh(sample_s)?;
    let n = dm.phi.nrows();
    let nd = dm.delay_samples;
    let phi: Vec<f64> = (0..n * n).map(|i| dm.phi[(i / n, i % n)]).collect();
    let ga: Vec<f64> = dm.gamma_a.iter().copied().collect();
    let gb: Vec<f64> = dm.gamma_b.iter().copied().collect();
    let c: Vec<f64> = (0..n).map(|j| dm.c[(0, j)]).collect();
    let mut x = vec![0.0; n];
    let mut nx = vec![0.0; n];
    let mut out = Vec::with_capacity(u.len());
    let at = |k: isize| -> f64 {
        if k < 0 {
            0.0
        } else {
            u.get(k as usize).copied().unwrap_or(0.0)
        }
    };
    for k in 0..u.len() {
        out.push(c.iter().zip(&x).map(|(a, b)| a * b).sum());
        let uo = at(k as isize - nd as isize - 1);
        let un = at(k as isize - nd as isize);
        for i in 0..n {
            let mut acc = ga[i] * uo + gb[i] * un;
            for j in 0..n {
                acc += phi[i * n + j] * x[j];
            }
            nx[i] = acc;
        }
        std::mem::swap(&mut x, &mut nx);
    }
    Ok(out)
}

/// `sⁱ/A(s) · y` for i = 0..=n, A monic with coefficients `a = [a₁ … aₙ]`,
/// the output assumed linear between samples (first-order hold).
fn foh_filter(a: &[f64], y: &[f64], sample_s: f64) -> Vec<Vec<f64>> {
    let n = a.len();
    // Augmented [[A T, B T, 0], [0, 0, 1], [0, 0, 0]]: its exponential gives
    // Φ, Γ₀ (held part) and Γ₁ (the ramp part, per unit change over T).
    let mut m = DMatrix::<f64>::zeros(n + 2, n + 2);
    for i in 0..n.saturating_sub(1) {
        m[(i, i + 1)] = sample_s;
    }
    for j in 0..n {
        m[(n - 1, j)] = -a[n - 1 - j] * sample_s;
    }
    m[(n - 1, n)] = sample_s;
    m[(n, n + 1)] = 1.0;
    let e = m.exp();
    let phi: Vec<f64> = (0..n * n).map(|i| e[(i / n, i % n)]).collect();
    let g0: Vec<f64> = (0..n).map(|i| e[(i, n)]).collect();
    let g1: Vec<f64> = (0..n).map(|i| e[(i, n + 1)]).collect();
    let mut out = vec![Vec::with_capacity(y.len()); n + 1];
    let mut x = vec![0.0; n];
    let mut nx = vec![0.0; n];
    for k in 0..y.len() {
        for i in 0..n {
            out[i].push(x[i]);
        }
        let top = y[k] - (0..n).map(|j| a[n - 1 - j] * x[j]).sum::<f64>();
        out[n].push(top);
        let dy = if k + 1 < y.len() {
            y[k + 1] - y[k]
        } else {
            0.0
        };
        for i in 0..n {
            let mut acc = g0[i] * y[k] + g1[i] * dy;
            for j in 0..n {
                acc += phi[i * n + j] * x[j];
            }
            nx[i] = acc;
        }
        std::mem::swap(&mut x, &mut nx);
    }
    out
}

fn monic(a: &[f64]) -> Vec<f64> {
    let mut p = vec![1.0];
    p.extend_from_slice(a);
    p
}

fn s_power(i: usize) -> Vec<f64> {
    let mut p = vec![0.0; i + 1];
    p[0] = 1.0;
    p
}

/// Reflect right-half-plane roots so that the prefilter is stable.
fn stabilise(a: &[f64]) -> Vec<f64> {
    let roots = super::model::poly_roots(&monic(a));
    if roots.len() != a.len() || roots.iter().all(|r| r.re < 0.0) {
        return a.to_vec();
    }
    let mut p = vec![1.0];
    let mut k = 0;
    while k < roots.len() {
        let r = roots[k];
        let re = if r.re >= 0.0 { -r.re.max(1e-3) } else { r.re };
        if r.im.abs() > 1e-12 {
            // a conjugate pair: (s − re)² + im²
            p = poly_mul(&p, &[1.0, -2.0 * re, re * re + r.im * r.im]);
            k += 2;
        } else {
            p = poly_mul(&p, &[1.0, -re]);
            k += 1;
        }
    }
    p[1..].to_vec()
}

struct Fit {
    a: Vec<f64>,
    b: Vec<f64>,
    sse: f64,
    iterations: usize,
}

/// SRIVC for one delay, on samples `[0, n_est)`.
fn srivc_at(
    du: &[f64],
    dy: &[f64],
    n_est: usize,
    sample_s: f64,
    tau: f64,
    opts: &IdentOptions,
) -> Result<Fit, IdentError> {
    let (n, m) = (opts.na, opts.nb);
    let p = n + m + 1;
    let u = &du[..n_est];
    let y = &dy[..n_est];
    // Initial filter (s+λ)ⁿ.
    let mut a_f: Vec<f64> = {
        let mut q = vec![1.0];
        for _ in 0..n {
            q = poly_mul(&q, &[1.0, opts.initial_lambda]);
        }
        q[1..].to_vec()
    };
    let mut b_hat: Option<Vec<f64>> = None;
    let mut theta_prev: Option<DVector<f64>> = None;
    let mut iterations = 0;
    let mut best: Option<(Vec<f64>, Vec<f64>)> = None;
    for it in 0..opts.max_iterations.max(1) {
        iterations = it + 1;
        let den = monic(&a_f);
        let yf = foh_filter(&a_f, y, sample_s);
        let mut uf = Vec::with_capacity(m + 1);
        for i in (0..=m).rev() {
            uf.push(simulate_zoh(
                &TransferFunction {
                    num: s_power(i),
                    den: den.clone(),
                    delay_s: tau,
                },
                u,
                sample_s,
            )?);
        }
        // Instruments: x̂_f⁽ⁱ⁾ = sⁱ B̂/Â² u(t−τ), i = n−1 … 0.
        let xf: Option<Vec<Vec<f64>>> = match &b_hat {
            None => None,
            Some(b) => {
                let den2 = poly_mul(&den, &den);
                let mut v = Vec::with_capacity(n);
                for i in (0..n).rev() {
                    v.push(simulate_zoh(
                        &TransferFunction {
                            num: poly_mul(&s_power(i), b),
                            den: den2.clone(),
                            delay_s: tau,
                        },
                        u,
                        sample_s,
                    )?);
                }
                Some(v)
            }
        };
        let mut mm = DMatrix::<f64>::zeros(p, p);
        let mut vv = DVector::<f64>::zeros(p);
        let mut phi = vec![0.0; p];
        let mut zeta = vec![0.0; p];
        for k in 0..n_est {
            for i in 0..n {
                // −y_f⁽ⁿ⁻¹⁻ⁱ⁾
                phi[i] = -yf[n - 1 - i][k];
                zeta[i] = match &xf {
                    Some(x) => -x[i][k],
                    None => phi[i],
                };
            }
            for j in 0..=m {
                phi[n + j] = uf[j][k];
                zeta[n + j] = uf[j][k];
            }
            let target = yf[n][k];
            for r in 0..p {
                if zeta[r] == 0.0 {
                    continue;
                }
                for c in 0..p {
                    mm[(r, c)] += zeta[r] * phi[c];
                }
                vv[r] += zeta[r] * target;
            }
        }
        let theta = match mm.clone().lu().solve(&vv) {
            Some(t) if t.iter().all(|v| v.is_finite()) => t,
            _ => return Err(IdentError::Failed(
                "the instrumental-variable equations are singular (is the input exciting enough?)"
                    .into(),
            )),
        };
        let a_new: Vec<f64> = theta.iter().take(n).copied().collect();
        let b_new: Vec<f64> = theta.iter().skip(n).copied().collect();
        best = Some((a_new.clone(), b_new.clone()));
        let converged = match &theta_prev {
            Some(prev) => (&theta - prev).norm() <= 1e-9 * theta.norm().max(1e-12),
            None => false,
        };
        theta_prev = Some(theta);
        a_f = stabilise(&a_new);
        b_hat = Some(b_new);
        if converged {
            break;
        }
    }
    let Some((a, b)) = best else {
        return Err(IdentError::Failed("no iterate".into()));
    };
    let stable = super::model::poly_roots(&monic(&a))
        .iter()
        .all(|r| r.re < 0.0);
    let sse = if stable {
        let yhat = simulate_zoh(
            &TransferFunction {
                num: b.clone(),
                den: monic(&a),
                delay_s: tau,
            },
            u,
            sample_s,
        )?;
        y.iter().zip(&yhat).map(|(a, b)| (a - b) * (a - b)).sum()
    } else {
        f64::INFINITY
    };
    Ok(Fit {
        a,
        b,
        sse,
        iterations,
    })
}

/// The delay whose fit has the lowest error, taken in the delays' order
/// with the first of equal errors kept (the same choice however the fits
/// were computed); the last error if no delay gave a fit.
fn lowest_error(
    taus: &[f64],
    fits: Vec<Result<Fit, IdentError>>,
) -> Result<(f64, Fit), IdentError> {
    let mut best: Option<(f64, Fit)> = None;
    let mut last_err = None;
    for (&tau, fit) in taus.iter().zip(fits) {
        match fit {
            Ok(f) => {
                if best.as_ref().is_none_or(|(_, b)| f.sse < b.sse) {
                    best = Some((tau, f));
                }
            }
            Err(e) => last_err = Some(e),
        }
    }
    best.ok_or_else(|| last_err.unwrap_or_else(|| IdentError::Failed("no delay candidate".into())))
}

/// Whether `v[from..window)` moves at least half as much (variance) as
/// `v[from..whole)`: a window that does not is no sample of the log (an
/// idle stretch, say), and the grid is not ranked on it.
fn excites_like_the_whole(v: &[f64], from: usize, window: usize, whole: usize) -> bool {
    let var = |s: &[f64]| {
        let n = s.len().max(1) as f64;
        let mean = s.iter().sum::<f64>() / n;
        s.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n
    };
    let (Some(w), Some(all)) = (v.get(from..window), v.get(from..whole)) else {
        return false;
    };
    var(w) >= 0.5 * var(all)
}

/// NRMSE fit `100·(1 − ‖y−ŷ‖/‖y−ȳ‖)` (%).
pub fn fit_percent(y: &[f64], yhat: &[f64]) -> f64 {
    if y.is_empty() {
        return f64::NAN;
    }
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    let num: f64 = y
        .iter()
        .zip(yhat)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let den: f64 = y
        .iter()
        .map(|a| (a - mean) * (a - mean))
        .sum::<f64>()
        .sqrt();
    if den == 0.0 {
        return f64::NAN;
    }
    100.0 * (1.0 - num / den)
}

/// The model's response to a log's input, in absolute units (the log's own
/// initial steady state + the model's deviation).
pub fn simulate_on_log(tf: &TransferFunction, log: &ExperimentLog) -> Result<Vec<f64>, IdentError> {
    let d = deviations(log)?;
    let dyh = simulate_zoh(tf, &d.du, d.sample_s)?;
    Ok(dyh.iter().map(|v| v + d.y0).collect())
}

/// Fit (%) of a model on a whole log (e.g. a validation log), measured
/// from the first input change on.
pub fn validate(tf: &TransferFunction, log: &ExperimentLog) -> Result<f64, IdentError> {
    let d = deviations(log)?;
    let yhat = simulate_on_log(tf, log)?;
    let y = log.speeds();
    let k0 = d.first_change;
    Ok(fit_percent(&y[k0..], &yhat[k0..]))
}

/// Identify a model from a log. `progress(done, total)` is called after each
/// delay candidate.
pub fn identify(
    log: &ExperimentLog,
    opts: &IdentOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<IdentReport, IdentError> {
    if opts.na == 0 || opts.na > 6 {
        return Err(IdentError::Invalid(format!(
            "na must be 1..=6, got {}",
            opts.na
        )));
    }
    if opts.nb >= opts.na {
        return Err(IdentError::Invalid(format!(
            "nb ({}) must be smaller than na ({}): the model must be strictly proper",
            opts.nb, opts.na
        )));
    }
    if !(opts.holdout.is_finite() && (0.0..0.9).contains(&opts.holdout)) {
        return Err(IdentError::Invalid(format!(
            "holdout must be in [0, 0.9), got {}",
            opts.holdout
        )));
    }
    if !(opts.delay_max_s.is_finite() && opts.delay_max_s >= 0.0 && opts.delay_max_s <= 10.0) {
        return Err(IdentError::Invalid("delay_max must be in [0, 10] s".into()));
    }
    if !(opts.initial_lambda.is_finite() && opts.initial_lambda > 0.0) {
        return Err(IdentError::Invalid("initial λ must be positive".into()));
    }
    let d = deviations(log)?;
    let t = d.sample_s;
    let n_all = d.du.len();
    let n_est = ((n_all as f64) * (1.0 - opts.holdout)).round() as usize;
    let params = opts.na + opts.nb + 1;
    if n_est < 10 * params || n_est <= d.first_change + 2 * params {
        return Err(IdentError::Log(format!(
            "too few estimation samples ({n_est}) after the excitation starts"
        )));
    }
    let mut warnings = Vec::new();
    let fit_for = |tau: f64| srivc_at(&d.du, &d.dy, n_est, t, tau, opts);
    // The coarse grid's stretch: all of it on a short log.
    let n_grid = n_est.min(
        d.first_change
            .saturating_add(opts.grid_window_samples.max(10 * params)),
    );
    let (tau, fit) = if let Some(tau) = opts.fixed_delay_s {
        if !(tau.is_finite() && tau >= 0.0) {
            return Err(IdentError::Invalid("fixed delay must be ≥ 0".into()));
        }
        progress(1, 1);
        (tau, fit_for(tau)?)
    } else {
        let step = opts.delay_step_s.unwrap_or(t / 2.0);
        if !(step.is_finite() && step > 0.0) {
            return Err(IdentError::Invalid("delay step must be positive".into()));
        }
        let count = (opts.delay_max_s / step).floor() as usize + 1;
        if count > 2000 {
            return Err(IdentError::Invalid(
                "delay grid too fine (> 2000 points)".into(),
            ));
        }
        let threads = opts.thread_count();
        let grid_taus: Vec<f64> = (0..count).map(|k| k as f64 * step).collect();
        // The grid on the first `n` estimation samples: the best delay
        // and its fit, or the last error if no delay gave a fit.
        let mut grid = |n: usize| -> Result<(f64, Fit), IdentError> {
            let fits = super::parallel::map_in_order(
                &grid_taus,
                threads,
                |&tau| srivc_at(&d.du, &d.dy, n, t, tau, opts),
                progress,
            );
            lowest_error(&grid_taus, fits)
        };
        let windowed = if n_grid < n_est
            && excites_like_the_whole(&d.du, d.first_change, n_grid, n_est)
            && excites_like_the_whole(&d.dy, d.first_change, n_grid, n_est)
        {
            match grid(n_grid) {
                Ok((tau, f)) if f.sse.is_finite() => Some(tau),
                // The window was not informative enough: search all of it.
                _ => None,
            }
        } else {
            None
        };
        let (tau0, f0) = match windowed {
            Some(tau_grid) => {
                // The grid's best and its neighbours, fitted on every
                // estimation sample: the window ranks the grid, not the cell.
                let k0 = (tau_grid / step).round() as usize;
                let near: Vec<f64> = (k0.saturating_sub(1)..=(k0 + 1).min(count - 1))
                    .map(|k| k as f64 * step)
                    .collect();
                let fits = super::parallel::map_in_order(
                    &near,
                    threads,
                    |&tau| fit_for(tau),
                    &mut |_, _| {},
                );
                match lowest_error(&near, fits) {
                    Ok(b) if b.1.sse.is_finite() => b,
                    // No neighbour is stable on all of the log: the
                    // window misled, search all of it.
                    _ => grid(n_est)?,
                }
            }
            None => grid(n_est)?,
        };
        if !f0.sse.is_finite() {
            return Err(IdentError::Failed("no delay gives a stable model".into()));
        }
        if tau0 + step > opts.delay_max_s + 1e-12 && opts.delay_max_s > 0.0 {
            warnings.push(format!(
                "the best delay is at the edge of the search range ({} s): raise --delay-max",
                opts.delay_max_s
            ));
        }
        // Golden-section refinement in [τ−step, τ+step].
        let (mut lo, mut hi) = ((tau0 - step).max(0.0), (tau0 + step).min(opts.delay_max_s));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let sse = |tau: f64| fit_for(tau).map(|f| f.sse).unwrap_or(f64::INFINITY);
        let mut x1 = hi - g * (hi - lo);
        let mut x2 = lo + g * (hi - lo);
        let (mut f1, mut f2) = (sse(x1), sse(x2));
        while hi - lo > 1e-4 {
            if f1 < f2 {
                hi = x2;
                x2 = x1;
                f2 = f1;
                x1 = hi - g * (hi - lo);
                f1 = sse(x1);
            } else {
                lo = x1;
                x1 = x2;
                f1 = f2;
                x2 = lo + g * (hi - lo);
                f2 = sse(x2);
            }
        }
        let tau_r = 0.5 * (lo + hi);
        match fit_for(tau_r) {
            Ok(f) if f.sse < f0.sse => (tau_r, f),
            _ => (tau0, f0),
        }
    };
    let tf = TransferFunction {
        num: fit.b.clone(),
        den: monic(&fit.a),
        delay_s: tau,
    };
    let yhat = simulate_zoh(&tf, &d.du, t)?;
    let y = &d.dy;
    let fit_est = fit_percent(&y[..n_est], &yhat[..n_est]);
    let rms = (fit.sse / n_est as f64).sqrt();
    let n_val = n_all - n_est;
    let fit_val = if n_val >= 2 {
        let f = fit_percent(&y[n_est..], &yhat[n_est..]);
        let mean = y[n_est..].iter().sum::<f64>() / n_val as f64;
        let spread =
            (y[n_est..].iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n_val as f64).sqrt();
        if spread < 3.0 * rms {
            warnings.push(format!(
                "the held-out data barely move (std {spread:.4} m/s vs model error {rms:.4} m/s): its fit % says little; validate on another log"
            ));
        }
        f.is_finite().then_some(f)
    } else {
        None
    };
    let (zeros, complex_zeros) = factor(&tf.num);
    let (poles, complex_poles) = factor(&tf.den);
    if poles.iter().any(|p| *p <= 0.0) || complex_poles.iter().any(|c| c.re <= 0.0) {
        warnings.push("the model has a pole at or right of the imaginary axis".into());
    }
    if zeros.iter().any(|z| *z < 0.0) || complex_zeros.iter().any(|c| c.re < 0.0) {
        warnings.push("the model has a right-half-plane zero".into());
    }
    if fit_est < 80.0 {
        warnings.push(format!("poor fit on the estimation data ({fit_est:.1} %)"));
    }
    let gain_k = tf.num.iter().copied().find(|c| *c != 0.0).unwrap_or(0.0);
    Ok(IdentReport {
        dc_gain: tf.dc_gain(),
        zeros,
        poles,
        complex_zeros,
        complex_poles,
        delay_s: tau,
        fit_pct: fit_val,
        fit_estimation_pct: fit_est,
        gain_k,
        num: tf.num.clone(),
        den: tf.den.clone(),
        na: opts.na,
        nb: opts.nb,
        iterations: fit.iterations,
        operating_point_v: d.u0,
        operating_speed_mps: d.y0,
        sample_s: t,
        estimation_samples: n_est,
        validation_samples: n_val,
        rms_error_mps: rms,
        warnings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::experiment::{run_experiment, Excitation, ExperimentOptions};

    #[test]
    fn foh_filter_of_a_ramp_is_exact() {
        // 1/(s+1) of y = t: t − 1 + e^{−t}, exact for a linear input under FOH.
        let y: Vec<f64> = (0..100).map(|k| k as f64 * 0.05).collect();
        let f = foh_filter(&[1.0], &y, 0.05);
        for (k, v) in f[0].iter().enumerate() {
            let t = k as f64 * 0.05;
            assert!((v - (t - 1.0 + (-t).exp())).abs() < 1e-9);
            // s/(s+1) y = y − f
            assert!((f[1][k] - (t - v)).abs() < 1e-12);
        }
    }

    #[test]
    fn noiseless_prbs_recovers_the_plant_exactly() {
        let log = run_experiment(&ExperimentOptions {
            excitation: Excitation::Prbs,
            amplitude_v: 3.0,
            duration_s: 60.0,
            ..Default::default()
        })
        .unwrap();
        let r = identify(&log, &IdentOptions::default(), &mut |_, _| {}).unwrap();
        assert!((r.delay_s - 0.3).abs() < 2e-3, "{r:?}");
        assert!((r.dc_gain - 0.3).abs() < 3e-3, "{r:?}");
        assert!((r.poles[0] - 0.44).abs() < 0.01, "{r:?}");
        assert!((r.poles[1] - 5.0).abs() < 0.1, "{r:?}");
        assert!((r.zeros[0] - 2.8).abs() < 0.06, "{r:?}");
        assert!(r.fit_pct.unwrap() > 99.0, "{r:?}");
    }

    /// The validation experiment of the identification: a PRBS of ±4 V
    /// centred 4 V above the 11 V operating point (11…19 V, inside the
    /// simulated motor's linear range), 0.2 s clock, 120 s, with white
    /// measurement noise of 0.01 m/s (about four times the quantisation
    /// noise of the rear-wheel encoders at 20 Hz).
    pub(crate) fn noisy_prbs(seed: u64, noise_mps: f64) -> ExperimentLog {
        run_experiment(&ExperimentOptions {
            excitation: Excitation::Prbs,
            amplitude_v: 4.0,
            offset_v: 4.0,
            prbs_clock_s: 0.2,
            duration_s: 120.0,
            noise_mps,
            seed,
            ..Default::default()
        })
        .unwrap()
    }

    fn within(name: &str, got: f64, truth: f64, rel: f64) {
        let e = (got - truth).abs() / truth;
        assert!(
            e <= rel,
            "{name}: {got:.4} vs {truth} ({:.2} % off)",
            100.0 * e
        );
    }

    #[test]
    fn noisy_sitl_logs_recover_the_paper_plant_within_5_percent() {
        for seed in 1..=3 {
            let log = noisy_prbs(seed, 0.01);
            let r = identify(&log, &IdentOptions::default(), &mut |_, _| {}).unwrap();
            assert_eq!((r.poles.len(), r.zeros.len()), (2, 1), "{r:?}");
            within("pole 1", r.poles[0], 0.44, 0.05);
            within("pole 2", r.poles[1], 5.0, 0.05);
            within("zero", r.zeros[0], 2.8, 0.05);
            within("delay", r.delay_s, 0.3, 0.05);
            within("DC gain", r.dc_gain, 0.3, 0.05);
            assert!(r.fit_pct.unwrap() > 90.0, "{r:?}");
            assert!((r.operating_point_v - 11.0).abs() < 1e-9);
            assert!((r.operating_speed_mps - 1.0).abs() < 0.01);
        }
    }

    #[test]
    fn a_model_from_one_log_predicts_the_paper_validation_steps() {
        // Identify on the PRBS, validate on the paper's +5 V step and ramp.
        let r = identify(
            &noisy_prbs(4, 0.01),
            &IdentOptions::default(),
            &mut |_, _| {},
        )
        .unwrap();
        let tf = r.transfer_function();
        for (exc, amp) in [(Excitation::Step, 5.0), (Excitation::Ramp, 8.0)] {
            let log = run_experiment(&ExperimentOptions {
                excitation: exc,
                amplitude_v: amp,
                noise_mps: 0.01,
                seed: 9,
                ..Default::default()
            })
            .unwrap();
            let fit = validate(&tf, &log).unwrap();
            assert!(fit > 95.0, "{exc:?}: fit {fit:.2} %");
        }
    }

    /// The search with the grid on every sample, and with it ranked on a
    /// 300-sample window (15 s).
    fn whole_and_windowed(log: &ExperimentLog) -> (IdentReport, IdentReport) {
        let with_window = |grid_window_samples| IdentOptions {
            grid_window_samples,
            ..Default::default()
        };
        let run = |o: IdentOptions| identify(log, &o, &mut |_, _| {}).unwrap();
        (run(with_window(usize::MAX)), run(with_window(300)))
    }

    /// On a log longer than the grid's window the search finds what the
    /// search over every sample finds: the same delay and, since the
    /// neighbours and the refinement are fitted on all of it, the same
    /// model to the last digit.
    #[test]
    fn a_windowed_grid_finds_what_the_whole_log_finds() {
        for seed in [5, 6] {
            let (a, b) = whole_and_windowed(&noisy_prbs(seed, 0.01));
            assert_eq!(a.delay_s, b.delay_s, "seed {seed}");
            assert_eq!(a.den, b.den, "seed {seed}");
            assert_eq!(a.num, b.num, "seed {seed}");
            assert_eq!(a.estimation_samples, b.estimation_samples);
            within("delay", b.delay_s, 0.3, 0.05);
        }
    }

    /// A window that does not move like the rest of the log (here 30 s of
    /// a PRBS a thousand times weaker, the speed only noise, before the
    /// real one) is not used: the grid runs on every sample, as before the
    /// window.
    #[test]
    fn an_idle_window_is_not_used_to_rank_the_grid() {
        let prbs = noisy_prbs(7, 0.01);
        let t = prbs.sample_s().unwrap();
        let first = prbs.rows[0];
        let mut log = prbs.clone();
        log.rows.clear();
        let weak = noisy_prbs(8, 0.01);
        for (k, r) in weak.rows.iter().take(600).enumerate() {
            let noise = r.speed_mps - r.true_speed_mps.unwrap_or(r.speed_mps);
            log.rows.push(crate::ident::log::LogRow {
                time_s: k as f64 * t,
                voltage_v: first.voltage_v + 1e-3 * (r.voltage_v - first.voltage_v),
                speed_mps: first.speed_mps + noise,
                ..first
            });
        }
        for (k, r) in prbs.rows.iter().enumerate() {
            log.rows.push(crate::ident::log::LogRow {
                time_s: (600 + k) as f64 * t,
                ..*r
            });
        }
        let (a, b) = whole_and_windowed(&log);
        assert_eq!((a.delay_s, &a.den, &a.num), (b.delay_s, &b.den, &b.num));
        within("delay", b.delay_s, 0.3, 0.05);
    }

    #[test]
    fn a_window_must_move_like_the_whole() {
        // 0, 1, 0, 1 … has variance 0.25; 100 still samples then 100 of it.
        let mut v = vec![0.0; 100];
        v.extend((0..100).map(|k| (k % 2) as f64));
        // From 100, half of the moving part (0.25) against all of it (0.25).
        assert!(excites_like_the_whole(&v, 100, 150, 200));
        // The window is the whole (0.1875 both).
        assert!(excites_like_the_whole(&v, 0, 200, 200));
        // The still part against all of it: 0 < 0.5 × 0.1875.
        assert!(!excites_like_the_whole(&v, 0, 100, 200));
        // 100 still and 20 moving: 0.0764 < 0.0938.
        assert!(!excites_like_the_whole(&v, 0, 120, 200));
        // A range outside the data is never representative.
        assert!(!excites_like_the_whole(&v, 0, 300, 400));
    }

    /// The grid's candidates are fitted on several threads; the choice is
    /// made in the grid's order, so one thread and four give the same
    /// model, windowed or not.
    #[test]
    fn the_result_does_not_depend_on_the_threads() {
        let log = noisy_prbs(9, 0.01);
        for window in [usize::MAX, 300] {
            let run = |threads| {
                let o = IdentOptions {
                    threads: Some(threads),
                    grid_window_samples: window,
                    ..Default::default()
                };
                identify(&log, &o, &mut |_, _| {}).unwrap()
            };
            let (a, b) = (run(1), run(4));
            assert_eq!((a.delay_s, &a.den, &a.num), (b.delay_s, &b.den, &b.num));
            assert_eq!(a.iterations, b.iterations);
        }
    }

    #[test]
    fn rejects_bad_requests() {
        let log = run_experiment(&ExperimentOptions::default()).unwrap();
        let bad = IdentOptions {
            nb: 2,
            ..Default::default()
        };
        assert!(identify(&log, &bad, &mut |_, _| {}).is_err());
        let flat = ExperimentLog::parse("time_s,voltage_v,speed_mps\n0,1,1\n0.05,1,1\n").unwrap();
        assert!(identify(&flat, &IdentOptions::default(), &mut |_, _| {}).is_err());
    }
}
