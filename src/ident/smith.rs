//! Design and honest evaluation of the Smith-predictor velocity loop
//! (`design --structure smith-pi`): a PI controller around the internal
//! model of the identified plant (see [`crate::control::smith`]).
//!
//! # The loop analysed
//! Everything discrete at the loop period T, exactly as it runs: the
//! paper's trapezoidal PI `u = Kp e + I`, `I ← I + (Ki T/2)(e + e₋₁)`; the
//! internal model's two ZOH copies (without and with the model's delay);
//! the *true* plant, ZOH with its own delay; the controller error
//! `e = r − y − (ŷ₀ − ŷ_τ)`. The state (plant, both model copies, a line of
//! past inputs, I, e₋₁) is linear, so the closed loop is a state-space
//! model `X' = A X + B r`; its matrices are read off the one-step map.
//! Stability is the spectral radius of A; step metrics come from the
//! simulated step; robustness varies the true plant's gain (×0.7…×1.3)
//! and delay (0.2…0.4 s) while the internal model stays the nominal one —
//! the mismatch a Smith predictor is sensitive to.
//!
//! The PI is the two-degree-of-freedom one, `u = Kp (b r − ŷ) + I` with a
//! set-point weight b on the proportional term (the runtime realises it as
//! the equivalent unit-gain prefilter on the reference, see
//! [`crate::control::smith::SetpointFilter`]).
//!
//! # Search
//! Kp on a log grid over [0.02, 20]/|G(0)|, the integral corner Ki/Kp on a
//! log grid over [0.05, 10] rad/s and b over [`SETPOINT_WEIGHTS`], then a
//! finer grid around the winner. A
//! candidate is feasible when its nominal loop is stable, overshoots at
//! most `max_overshoot_pct`, settles (2 %) within the record, and every
//! robustness point is stable with at most `robust_max_overshoot_pct`
//! overshoot. The fastest nominal 2 % settling time wins, ties going to
//! the smaller worst-case overshoot.

use super::IdentError;
use crate::control::design::{ROBUST_DELAYS_S, ROBUST_GAIN_FACTORS};
use crate::control::lti::{DiscreteModel, TransferFunction};
use crate::control::metrics::{settling_time_within, step_metrics, StepMetrics};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// Length of the simulated step (s).
pub const STEP_DURATION_S: f64 = 30.0;

/// PI gains of the Smith loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PiGains {
    pub kp: f64,
    pub ki: f64,
    /// Set-point weight b of the proportional term, `u = Kp (b r − ŷ) + I`
    /// (1: the plain PI). It shapes the reference response without
    /// changing the feedback loop, so robustness to the model mismatch is
    /// the PI's alone.
    pub setpoint_weight: f64,
    /// Time constant of a robustness filter on the model mismatch `y − ŷ_τ`
    /// (s; 0: the classic Smith predictor). Analysis only: on the paper's
    /// plant it lowered the worst-case overshoot by well under 1 %, so the
    /// design keeps 0 and the runtime predictor has no filter.
    pub filter_s: f64,
}

struct Copy2 {
    phi: DMatrix<f64>,
    ga: DVector<f64>,
    gb: DVector<f64>,
    c: DVector<f64>,
    /// Index j of the input u[k−j] that `ga` multiplies (gb takes j−1), or
    /// `None` when the delay is whole (gb takes `whole`).
    whole: usize,
    frac: bool,
}

impl Copy2 {
    fn new(dm: &DiscreteModel) -> Result<Self, IdentError> {
        if dm.d != 0.0 {
            return Err(IdentError::Invalid(
                "the Smith design needs a strictly proper model".into(),
            ));
        }
        Ok(Copy2 {
            phi: dm.phi.clone(),
            ga: dm.gamma_a.clone(),
            gb: dm.gamma_b.clone(),
            c: dm.c.row(0).transpose(),
            whole: dm.delay_samples,
            frac: dm.delay_frac > 0.0,
        })
    }
    fn n(&self) -> usize {
        self.phi.nrows()
    }
    /// Oldest past input this copy needs.
    fn depth(&self) -> usize {
        self.whole + usize::from(self.frac)
    }
}

/// The closed loop as a state-space model, with both the plant output and
/// the controller output as outputs.
pub struct SmithLoop {
    a: DMatrix<f64>,
    b: DVector<f64>,
    c_y: DVector<f64>,
    c_u: DVector<f64>,
    d_u: f64,
}

struct Layout {
    np: usize,
    nm: usize,
    m: usize,
}

impl Layout {
    fn len(&self) -> usize {
        self.np + 2 * self.nm + self.m + 3
    }
}

/// Pole `e^(−T/T_f)` of the discrete mismatch filter (0 without a filter).
pub fn filter_alpha(filter_s: f64, sample_s: f64) -> f64 {
    if filter_s > 0.0 {
        (-sample_s / filter_s).exp()
    } else {
        0.0
    }
}

/// One step of the loop on an explicit state vector: returns (next, y, u).
fn one_step(
    lay: &Layout,
    plant: &Copy2,
    m0: &Copy2,
    md: &Copy2,
    g: PiGains,
    sample_s: f64,
    x: &DVector<f64>,
    r: f64,
) -> (DVector<f64>, f64, f64) {
    let (np, nm, m) = (lay.np, lay.nm, lay.m);
    let xp = x.rows(0, np);
    let x0 = x.rows(np, nm);
    let xd = x.rows(np + nm, nm);
    let w = x.rows(np + 2 * nm, m);
    let i_state = x[np + 2 * nm + m];
    let e_prev = x[np + 2 * nm + m + 1];
    let f_prev = x[np + 2 * nm + m + 2];
    let y = plant.c.dot(&xp);
    let y0 = m0.c.dot(&x0);
    let yd = md.c.dot(&xd);
    let alpha = filter_alpha(g.filter_s, sample_s);
    let f = alpha * f_prev + (1.0 - alpha) * (y - yd);
    let e = r - y0 - f;
    let a_i = g.ki * sample_s / 2.0;
    let i_new = i_state + a_i * (e + e_prev);
    let u = g.kp * (e + (g.setpoint_weight - 1.0) * r) + i_new;
    let hist = |j: usize| if j == 0 { u } else { w[j - 1] };
    let advance = |cp: &Copy2, xs: nalgebra::DVectorView<f64>| -> DVector<f64> {
        let mut nx = &cp.phi * xs + &cp.gb * hist(cp.whole);
        if cp.frac {
            nx += &cp.ga * hist(cp.whole + 1);
        }
        nx
    };
    let mut next = DVector::zeros(lay.len());
    next.rows_mut(0, np).copy_from(&advance(plant, xp));
    next.rows_mut(np, nm).copy_from(&advance(m0, x0));
    next.rows_mut(np + nm, nm).copy_from(&advance(md, xd));
    if m > 0 {
        next[np + 2 * nm] = u;
        for j in 1..m {
            next[np + 2 * nm + j] = w[j - 1];
        }
    }
    next[np + 2 * nm + m] = i_new;
    next[np + 2 * nm + m + 1] = e;
    next[np + 2 * nm + m + 2] = f;
    (next, y, u)
}

impl SmithLoop {
    /// The loop of PI `g` with internal `model` around the true `plant`.
    pub fn new(
        plant: &TransferFunction,
        model: &TransferFunction,
        g: PiGains,
        sample_s: f64,
    ) -> Result<Self, IdentError> {
        if !(g.kp.is_finite() && g.ki.is_finite() && g.setpoint_weight.is_finite()) {
            return Err(IdentError::Invalid("PI gains must be finite".into()));
        }
        let p = Copy2::new(&plant.discretize_zoh(sample_s)?)?;
        let free = TransferFunction {
            delay_s: 0.0,
            ..model.clone()
        };
        let m0 = Copy2::new(&free.discretize_zoh(sample_s)?)?;
        let md = Copy2::new(&model.discretize_zoh(sample_s)?)?;
        let lay = Layout {
            np: p.n(),
            nm: m0.n(),
            m: p.depth().max(md.depth()),
        };
        let ns = lay.len();
        if ns > 400 {
            return Err(IdentError::Invalid(format!(
                "the loop is too large to analyse ({ns} states)"
            )));
        }
        let mut a = DMatrix::zeros(ns, ns);
        let mut c_y = DVector::zeros(ns);
        let mut c_u = DVector::zeros(ns);
        let zero = DVector::zeros(ns);
        let (b, _, d_u) = one_step(&lay, &p, &m0, &md, g, sample_s, &zero, 1.0);
        for j in 0..ns {
            let mut ej = DVector::zeros(ns);
            ej[j] = 1.0;
            let (col, y, u) = one_step(&lay, &p, &m0, &md, g, sample_s, &ej, 0.0);
            a.set_column(j, &col);
            c_y[j] = y;
            c_u[j] = u;
        }
        Ok(SmithLoop {
            a,
            b,
            c_y,
            c_u,
            d_u,
        })
    }

    /// Largest |pole| (< 1: stable).
    pub fn spectral_radius(&self) -> Result<f64, IdentError> {
        let n = self.a.nrows();
        if self.a.iter().any(|v| !v.is_finite()) {
            return Err(IdentError::Failed(
                "closed-loop matrix is not finite".into(),
            ));
        }
        for sigma in [0.0, 0.1, -0.137, 0.31] {
            let shifted = &self.a + DMatrix::<f64>::identity(n, n) * sigma;
            if let Some(s) = nalgebra::linalg::Schur::try_new(shifted, f64::EPSILON, 100_000) {
                return Ok(s
                    .complex_eigenvalues()
                    .iter()
                    .map(|l| (l - sigma).norm())
                    .fold(0.0, f64::max));
            }
        }
        Err(IdentError::Failed(
            "closed-loop eigenvalues did not converge".into(),
        ))
    }

    /// Unit-step responses `(y, u)`, `samples` long, from rest.
    pub fn step(&self, samples: usize) -> (Vec<f64>, Vec<f64>) {
        let n = self.b.len();
        let mut x = DVector::<f64>::zeros(n);
        let mut ys = Vec::with_capacity(samples);
        let mut us = Vec::with_capacity(samples);
        for _ in 0..samples {
            ys.push(self.c_y.dot(&x));
            us.push(self.c_u.dot(&x) + self.d_u);
            x = &self.a * &x + &self.b;
        }
        (ys, us)
    }
}

/// Nominal and robust figures of one PI.
#[derive(Debug, Clone, Serialize)]
pub struct SmithEvaluation {
    pub gains: PiGains,
    pub stable: bool,
    pub spectral_radius: f64,
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: f64,
    pub settling_time_s: Option<f64>,
    /// Peak controller output for a 1 m/s step (V).
    pub peak_output_v: f64,
    pub robust_stable: bool,
    pub robust_worst_overshoot_pct: f64,
    pub robust_worst_settling_time_s: Option<f64>,
    pub robust_grid: Vec<RobustPoint>,
}

#[derive(Debug, Clone, Serialize)]
pub struct RobustPoint {
    pub gain_factor: f64,
    pub delay_s: f64,
    pub stable: bool,
    pub overshoot_pct: Option<f64>,
    pub settling_time_s: Option<f64>,
}

fn metrics_of(lp: &SmithLoop, sample_s: f64) -> Result<(bool, f64, StepMetrics, f64), IdentError> {
    let (stable, radius, m, peak_u, _) = metrics_and_ranking_of(lp, sample_s)?;
    Ok((stable, radius, m, peak_u))
}

/// The band the search ranks candidates by: tighter than the 2 % it
/// reports, so that the fastest design does not ride the edge of the 2 %
/// band, where a model error worth a fraction of a percent of overshoot
/// costs a whole oscillation of settling on the real plant (seen in the
/// simulator: 1.89 % overshoot settled in 1.4 s, 2.05 % in 2.1 s). 1.5 %
/// cost 0.25 s of settling on the paper's plant; 1.8 % keeps the target.
const RANKING_BAND: f64 = 0.018;

/// `metrics_of`, and the settling time within `RANKING_BAND` (s).
fn metrics_and_ranking_of(
    lp: &SmithLoop,
    sample_s: f64,
) -> Result<(bool, f64, StepMetrics, f64, Option<f64>), IdentError> {
    let radius = lp.spectral_radius()?;
    let n = (STEP_DURATION_S / sample_s).round() as usize + 1;
    let (y, u) = lp.step(n);
    let m = step_metrics(&y, sample_s, 0.0, 1.0);
    let peak_u = u.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    let ranked = settling_time_within(&y, sample_s, 0.0, 1.0, RANKING_BAND);
    Ok((radius < 1.0 - 1e-9, radius, m, peak_u, ranked))
}

fn variant(plant: &TransferFunction, k: f64, delay_s: f64) -> TransferFunction {
    TransferFunction {
        num: plant.num.iter().map(|c| c * k).collect(),
        den: plant.den.clone(),
        delay_s,
    }
}

/// Evaluate a PI with the nominal model as internal model, nominally and over
/// the robustness grid (the true plant varied, the model not).
pub fn evaluate(
    model: &TransferFunction,
    gains: PiGains,
    sample_s: f64,
) -> Result<SmithEvaluation, IdentError> {
    let lp = SmithLoop::new(model, model, gains, sample_s)?;
    let (stable, radius, m, peak_u) = metrics_of(&lp, sample_s)?;
    let mut grid = Vec::new();
    let mut rs = true;
    let mut worst_os: f64 = 0.0;
    let mut worst_ts = Some(0.0f64);
    for &kf in &ROBUST_GAIN_FACTORS {
        for &tau in &ROBUST_DELAYS_S {
            let lp = SmithLoop::new(&variant(model, kf, tau), model, gains, sample_s)?;
            let (st, _, mm, _) = metrics_of(&lp, sample_s)?;
            rs &= st;
            if st {
                worst_os = worst_os.max(mm.overshoot_pct);
                worst_ts = match (worst_ts, mm.settling_time_s) {
                    (Some(a), Some(b)) => Some(a.max(b)),
                    _ => None,
                };
            } else {
                worst_ts = None;
            }
            grid.push(RobustPoint {
                gain_factor: kf,
                delay_s: tau,
                stable: st,
                overshoot_pct: st.then_some(mm.overshoot_pct),
                settling_time_s: if st { mm.settling_time_s } else { None },
            });
        }
    }
    Ok(SmithEvaluation {
        gains,
        stable,
        spectral_radius: radius,
        rise_time_s: m.rise_time_s,
        overshoot_pct: m.overshoot_pct,
        settling_time_s: m.settling_time_s,
        peak_output_v: peak_u,
        robust_stable: rs,
        robust_worst_overshoot_pct: worst_os,
        robust_worst_settling_time_s: worst_ts,
        robust_grid: grid,
    })
}

/// Requirements of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmithSpec {
    pub max_overshoot_pct: f64,
    pub robust_max_overshoot_pct: f64,
    /// Largest controller output for the nominal 1 m/s step (V): the
    /// motor is linear only so far above the operating point (the paper:
    /// 10 V), and the predictor's model is right only where the motor is
    /// linear, so a design that kicks beyond it loses in practice what it
    /// wins on paper.
    pub max_peak_output_v: f64,
}

impl Default for SmithSpec {
    fn default() -> Self {
        SmithSpec {
            max_overshoot_pct: 5.0,
            robust_max_overshoot_pct: 20.0,
            max_peak_output_v: 10.0,
        }
    }
}

/// The designed Smith-PI loop.
#[derive(Debug, Clone, Serialize)]
pub struct SmithDesign {
    pub kp: f64,
    pub ki: f64,
    /// Set-point weight b of the proportional term (`VEL_SM_B`).
    pub setpoint_weight: f64,
    pub model_num: Vec<f64>,
    pub model_den: Vec<f64>,
    pub model_delay_s: f64,
    pub sample_s: f64,
    pub feasible: bool,
    pub candidates: usize,
    pub evaluation: SmithEvaluation,
    pub criterion: String,
}

pub const SMITH_CRITERION: &str = "Kp on a log grid over [0.02, 20]/|G(0)|, Ki/Kp on a log grid \
over [0.05, 10] rad/s, set-point weight b in {0, 0.25, 0.5, 0.75, 1}, then refined; feasible: nominal loop stable, overshoot ≤ 5 %, settles to 2 %, \
peak output ≤ 10 V (the motor's linear range), and stable with overshoot ≤ 20 % at every point of the robustness grid (true plant K ×0.7…×1.3, \
delay 0.2…0.4 s; internal model nominal); fastest nominal 2 % settling wins.";

/// Set-point weights b the search tries (then refines around the best).
/// b < 1 takes part of the reference out of the proportional term: the
/// step's kick shrinks, so a PI with more integral action and a higher
/// loop gain (which is what rejects the model mismatch) stays within the
/// overshoot limits; with b = 1 the kick of a fast loop overshoots.
pub const SETPOINT_WEIGHTS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1).max(1) as f64))
        .collect()
}

/// Search the PI of the Smith loop for `model` (see the module docs).
pub fn design(
    model: &TransferFunction,
    sample_s: f64,
    spec: SmithSpec,
) -> Result<SmithDesign, IdentError> {
    let g0 = model.dc_gain().abs();
    if !(g0.is_finite() && g0 > 0.0) {
        return Err(IdentError::Invalid(
            "the model needs a finite, non-zero DC gain".into(),
        ));
    }
    let mut candidates = 0usize;
    let mut nominal =
        |kp: f64, corner: f64, b: f64| -> Result<Option<(PiGains, f64, f64)>, IdentError> {
            candidates += 1;
            let g = PiGains {
                kp,
                ki: kp * corner,
                setpoint_weight: b,
                filter_s: 0.0,
            };
            let lp = SmithLoop::new(model, model, g, sample_s)?;
            let (st, _, m, peak_u, ranked) = metrics_and_ranking_of(&lp, sample_s)?;
            Ok(match (st, m.settling_time_s, ranked) {
                (true, Some(_), Some(ts))
                    if m.overshoot_pct <= spec.max_overshoot_pct
                        && peak_u <= spec.max_peak_output_v =>
                {
                    Some((g, ts, m.overshoot_pct))
                }
                _ => None,
            })
        };
    let pick =
        |cands: &mut Vec<(PiGains, f64, f64)>| -> Result<Option<SmithEvaluation>, IdentError> {
            cands.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.2.total_cmp(&b.2)));
            for (g, _, _) in cands.iter() {
                let ev = evaluate(model, *g, sample_s)?;
                if ev.robust_stable
                    && ev.robust_worst_overshoot_pct <= spec.robust_max_overshoot_pct
                {
                    return Ok(Some(ev));
                }
            }
            Ok(None)
        };
    let kps = log_grid(0.02 / g0, 20.0 / g0, 36);
    let corners = log_grid(0.05, 10.0, 25);
    let mut coarse = Vec::new();
    for &kp in &kps {
        for &c in &corners {
            for &b in &SETPOINT_WEIGHTS {
                if let Some(x) = nominal(kp, c, b)? {
                    coarse.push(x);
                }
            }
        }
    }
    let best = pick(&mut coarse)?;
    let (ev, feasible) = match best {
        Some(ev) => {
            let (kp0, c0, b0) = (
                ev.gains.kp,
                ev.gains.ki / ev.gains.kp,
                ev.gains.setpoint_weight,
            );
            let rk = (kps[1] / kps[0]).sqrt();
            let rc = (corners[1] / corners[0]).sqrt();
            let db = (SETPOINT_WEIGHTS[1] - SETPOINT_WEIGHTS[0]) / 2.0;
            let mut fine = Vec::new();
            for kp in log_grid(kp0 / rk, kp0 * rk, 11) {
                for c in log_grid(c0 / rc, c0 * rc, 11) {
                    for k in -2..=2 {
                        let b = (b0 + db * k as f64 / 2.0).clamp(0.0, 1.0);
                        if k != 0 && b == b0 {
                            continue;
                        }
                        if let Some(x) = nominal(kp, c, b)? {
                            fine.push(x);
                        }
                    }
                }
            }
            let refined = pick(&mut fine)?;
            match refined {
                Some(r) if r.settling_time_s <= ev.settling_time_s => (r, true),
                _ => (ev, true),
            }
        }
        None => {
            // No feasible design: report the most robust-looking nominal one.
            let g = coarse
                .iter()
                .min_by(|a, b| a.2.total_cmp(&b.2))
                .map(|c| c.0)
                .unwrap_or(PiGains {
                    kp: 0.1 / g0,
                    ki: 0.1 * 0.44 / g0,
                    setpoint_weight: 1.0,
                    filter_s: 0.0,
                });
            (evaluate(model, g, sample_s)?, false)
        }
    };
    Ok(SmithDesign {
        kp: ev.gains.kp,
        ki: ev.gains.ki,
        setpoint_weight: ev.gains.setpoint_weight,
        model_num: model.num.clone(),
        model_den: model.den.clone(),
        model_delay_s: model.delay_s,
        sample_s,
        feasible,
        candidates,
        evaluation: ev,
        criterion: SMITH_CRITERION.into(),
    })
}

fn opt_s(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3} s"))
        .unwrap_or_else(|| "none".into())
}

impl SmithDesign {
    pub fn to_text(&self) -> String {
        let e = &self.evaluation;
        let mut s = String::new();
        s.push_str("Smith predictor + PI (internal model = the plant model)\n");
        s.push_str(&format!(
            "  model          num {:?} / den {:?}, delay {} s, T {} s\n",
            self.model_num, self.model_den, self.model_delay_s, self.sample_s
        ));
        s.push_str(&format!(
            "gains            Kp = {:.5}, Ki = {:.5}, set-point weight b = {:.3}\n",
            self.kp, self.ki, self.setpoint_weight
        ));
        s.push_str("closed loop, 1 m/s step (discrete PI + Smith predictor + ZOH plant)\n");
        s.push_str(&format!(
            "  rise 10–90 %   {}\n  overshoot      {:.2} %\n  settling 2 %   {}\n  peak output    {:.2} V\n  spectral radius {:.4}\n",
            opt_s(e.rise_time_s),
            e.overshoot_pct,
            opt_s(e.settling_time_s),
            e.peak_output_v,
            e.spectral_radius
        ));
        s.push_str(&format!(
            "robustness (true plant K ×0.7…×1.3, delay 0.2…0.4 s, model nominal, {} points)\n",
            e.robust_grid.len()
        ));
        s.push_str(&format!(
            "  all stable     {}\n  worst overshoot {:.2} %\n  worst settling {}\n",
            if e.robust_stable { "yes" } else { "NO" },
            e.robust_worst_overshoot_pct,
            opt_s(e.robust_worst_settling_time_s)
        ));
        s.push_str(&format!(
            "search           {} candidates, {}\n  criterion: {}\n",
            self.candidates,
            if self.feasible {
                "a feasible design found"
            } else {
                "NONE feasible (best compromise shown)"
            },
            self.criterion
        ));
        s
    }

    /// Parameter-file lines that switch the loop to this design.
    pub fn param_lines(&self) -> Result<String, IdentError> {
        let tf = TransferFunction {
            num: self.model_num.clone(),
            den: self.model_den.clone(),
            delay_s: self.model_delay_s,
        };
        let (zeros, _) = super::model::factor(&tf.num);
        let (poles, _) = super::model::factor(&tf.den);
        if zeros.len() != 1 || poles.len() != 2 {
            return Err(IdentError::Model(
                "the Smith parameters (VEL_SM_*) hold one real zero and two real poles".into(),
            ));
        }
        Ok(format!(
            "VEL_SMITH 1\nVEL_KP {:.6}\nVEL_KI {:.6}\nVEL_KD 0\nVEL_SM_B {:.6}\nVEL_SM_GAIN {:.6}\nVEL_SM_ZERO {:.6}\nVEL_SM_POLE1 {:.6}\nVEL_SM_POLE2 {:.6}\nVEL_SM_DELAY {:.6}\n",
            self.kp,
            self.ki,
            self.setpoint_weight,
            tf.dc_gain(),
            zeros[0],
            poles[0],
            poles[1],
            tf.delay_s
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> TransferFunction {
        TransferFunction::paper_velocity_plant(0.3)
    }

    #[test]
    fn perfect_model_removes_the_delay_from_the_loop() {
        // With a perfect model the response is the delay-free loop's, shifted
        // by the delay (6 samples).
        let g = PiGains {
            kp: 10.0,
            ki: 4.4,
            setpoint_weight: 1.0,
            filter_s: 0.0,
        };
        let with = SmithLoop::new(&paper(), &paper(), g, 0.05).unwrap();
        let (y, _) = with.step(400);
        let mut free_tf = paper();
        free_tf.delay_s = 0.0;
        let free = SmithLoop::new(&free_tf, &free_tf, g, 0.05).unwrap();
        let (y0, _) = free.step(400);
        for k in 0..394 {
            assert!((y[k + 6] - y0[k]).abs() < 1e-9, "k {k}");
        }
        assert!(y[..6].iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn smith_pi_meets_the_targets_on_the_paper_plant() {
        let d = design(&paper(), 0.05, SmithSpec::default()).unwrap();
        let e = &d.evaluation;
        assert!(d.feasible, "{}", d.to_text());
        // The target: 2 % settling within 1.6 s. With b = 1 the best
        // PI that keeps ≤ 20 % at K ×1.3, τ 0.4 s settles in 1.65 s; the
        // set-point weight is what makes 1.6 s reachable.
        assert!(e.settling_time_s.unwrap() <= 1.6 + 1e-9, "{}", d.to_text());
        assert!(d.setpoint_weight < 1.0, "{}", d.to_text());
        assert!(e.overshoot_pct <= 5.0, "{}", d.to_text());
        assert!(
            e.robust_stable && e.robust_worst_overshoot_pct <= 20.0,
            "{}",
            d.to_text()
        );
        assert!(d.param_lines().unwrap().contains("VEL_SMITH 1"));
    }

    #[test]
    fn runtime_loop_matches_the_analysis() {
        // The velocity loop as it runs (PID struct, set-point prefilter,
        // predictor driven through the linear-range clip) against the
        // analysed loop, on the linear plant: the same voltages, step by step.
        use crate::control::smith::SmithModel;
        use crate::control::velocity::{FeedForward, VelocityConfig, VelocityLoop};
        let g = PiGains {
            kp: 30.0,
            ki: 60.0,
            setpoint_weight: 0.3,
            filter_s: 0.0,
        };
        let cfg = VelocityConfig {
            kp: g.kp,
            ki: g.ki,
            kd: 0.0,
            d_filter_s: 0.0,
            pid_max_v: 1e3,
            ff: FeedForward::Off,
            op_v: 0.0,
            op_speed_mps: 0.0,
            gain_mps_per_v: 0.3,
            duty_min: -1.0,
            duty_max: 1.0,
            accel_max_mps2: 0.0,
            decel_max_mps2: 0.0,
            brake_ff_s: 0.0,
            speed_max_mps: 10.0,
            sat_speed_mps: 0.0,
            aw_tracking_s: 0.0,
            dead_zone_inverse: false,
            smith: Some(SmithModel {
                linear_max_v: 1e3,
                ..SmithModel::paper()
            }),
            setpoint_weight: g.setpoint_weight,
            sample_s: 0.05,
            schedule: None,
        };
        let bus_v = 1e3;
        let mut lp = VelocityLoop::new(cfg);
        let mut plant = paper().discretize_zoh(0.05).unwrap();
        // At rest first: the loop primes its predictor and prefilter at 0.
        lp.step(0.0, 0.0, bus_v, 0.05);
        let analysed = SmithLoop::new(&paper(), &paper(), g, 0.05).unwrap();
        let (y_an, u_an) = analysed.step(300);
        for k in 0..300 {
            let y = plant.output();
            assert!((y - y_an[k]).abs() < 1e-9, "k {k}: y {y} vs {}", y_an[k]);
            let u = lp.step(1.0, y, bus_v, 0.05).duty * bus_v;
            assert!((u - u_an[k]).abs() < 1e-7, "k {k}: u {u} vs {}", u_an[k]);
            plant.step(u);
        }
    }

    #[test]
    fn design_keeps_the_kick_inside_the_linear_range() {
        let d = design(&paper(), 0.05, SmithSpec::default()).unwrap();
        assert!(d.evaluation.peak_output_v <= 10.0, "{}", d.to_text());
        // Without the limit the fastest design kicks harder.
        let loose = SmithSpec {
            max_peak_output_v: f64::INFINITY,
            ..SmithSpec::default()
        };
        let f = design(&paper(), 0.05, loose).unwrap();
        assert!(f.feasible);
        assert!(f.evaluation.settling_time_s <= d.evaluation.settling_time_s);
    }
}
