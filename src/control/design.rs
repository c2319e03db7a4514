//! Frequency-domain PID design (the paper's w-plane method, after Ogata) and
//! an honest evaluation of the resulting discrete loop.
//!
//! # Design
//! The plant is discretised exactly (ZOH, dead time included) at the sample
//! time `T`. In the w-plane, `w = (2/T)(z−1)/(z+1)`, a real frequency `ω`
//! maps to `w = jν` with `ν = (2/T) tan(ωT/2)`, and `G(jν) = G(e^{jωT})`.
//! At the design crossover `ν₁` the paper asks for `|D(jν₁)|·|G(jν₁)| = 1`
//! with the *controller* phase `arg D(jν₁) = θ`, where
//! `D(w) = Kp + Ki/w + Kd w`:
//!
//! * `Kp = cos θ / |G|`
//! * `Kd ν₁ − Ki/ν₁ = sin θ / |G|`
//!
//! One of `Ki`, `Kd` is free; here it is `Ki`, either given or searched.
//!
//! # Evaluation
//! Everything is evaluated on the loop that actually runs: the paper's
//! discrete PID `D(z) = Kp + (Ki T/2)(z+1)/(z−1) + Kd (z−1)/(T z)` (whose
//! derivative is a backward difference, *not* exactly `Kd w`) in series with
//! the ZOH plant and its delay, unity feedback. Closed-loop stability comes
//! from the poles of the closed-loop state-space model (spectral radius);
//! step metrics from simulating that model; margins from scanning
//! `L(e^{jωT}) = D(e^{jωT}) G(e^{jωT})` up to the Nyquist frequency. Output
//! limits of the PID are ignored: this is a small-signal (linear) analysis.

use super::lti::{DiscreteModel, LtiError, TransferFunction};
use super::metrics::{step_metrics, StepMetrics};
use super::pid::PidGains;
use nalgebra::{Complex, DMatrix, DVector};
use serde::{Serialize, Serializer};
use std::f64::consts::PI;
use thiserror::Error;

/// The shipped velocity-loop gains `(kp, ki, kd)`, produced by
/// `design(&DesignOptions::default())` (rounded to 3 significant digits).
pub const DEFAULT_VEL_GAINS: (f64, f64, f64) = (13.0, 5.72, 0.350);

/// Default controller phase θ at the crossover (degrees).
pub const DEFAULT_PHASE_DEG: f64 = -10.0;

/// The paper's literal controller phase: "a phase lag of 5°".
pub const PAPER_PHASE_DEG: f64 = -5.0;

/// The textbook rule `ν₁ ≈ 1.8/t_r` (second-order loop, 10–90 % rise). The
/// tool does not use it by default (it searches the crossover instead, see
/// [`SEARCH_CRITERION`]); it defines the paper-literal case
/// [`DesignOptions::paper_literal`].
pub const TEXTBOOK_CROSSOVER_PER_RISE: f64 = 1.8;

/// Crossover search range when no crossover is given, as multiples of `1/t_r`.
pub const CROSSOVER_SEARCH_PER_RISE: (f64, f64) = (0.2, 4.0);

/// Length of the simulated closed-loop step (s).
pub const STEP_DURATION_S: f64 = 30.0;

/// Plant-gain factors of the robustness grid.
pub const ROBUST_GAIN_FACTORS: [f64; 5] = [0.7, 0.85, 1.0, 1.15, 1.3];

/// Plant dead times of the robustness grid (s); they replace the plant's delay.
pub const ROBUST_DELAYS_S: [f64; 5] = [0.2, 0.25, 0.3, 0.35, 0.4];

/// Largest closed-loop state dimension accepted (delay samples + plant + PID).
const MAX_STATES: usize = 600;

/// Largest number of simulated samples accepted.
const MAX_SAMPLES: usize = 10_000_000;

/// Points of the logarithmic frequency grid used for the margins.
const MARGIN_GRID_POINTS: usize = 6000;

/// Errors of the design tool. Every bad input ends here; nothing panics.
#[derive(Debug, Error)]
pub enum DesignError {
    #[error("rise time must be positive and finite, got {0} s")]
    BadRiseTime(f64),
    #[error("sample time must be positive and finite, got {0} s")]
    BadSampleTime(f64),
    #[error("crossover frequency must be positive and finite, got {0} rad/s")]
    BadCrossover(f64),
    #[error("controller phase must be finite and strictly between −90° and 90° (Kp = cos θ/|G| > 0), got {0}°")]
    BadPhase(f64),
    #[error("Ki must be non-negative and finite, got {0}")]
    BadKi(f64),
    #[error("PID gains must be finite (kp {kp}, ki {ki}, kd {kd}, derivative filter {d_filter_s} s ≥ 0)")]
    BadGains {
        kp: f64,
        ki: f64,
        kd: f64,
        d_filter_s: f64,
    },
    #[error("simulation duration must be positive and finite, got {0} s")]
    BadDuration(f64),
    #[error("the plant is invalid: {0}")]
    Plant(#[from] LtiError),
    #[error("the plant has no finite, non-zero gain at the design frequency {omega_rad_s} rad/s (|G| = {magnitude})")]
    PlantGain { omega_rad_s: f64, magnitude: f64 },
    #[error(
        "the loop is too large to analyse ({states} states; is the delay tiny sample times long?)"
    )]
    TooLarge { states: usize },
    #[error("the loop is algebraically ill-posed (1 + D·G feedthrough = 0)")]
    AlgebraicLoop,
    #[error("numerical failure: {0}")]
    Numerical(String),
    #[error("the designed loop is unstable (kp {kp:.4}, ki {ki:.4}, kd {kd:.4}; closed-loop spectral radius {spectral_radius:.4})")]
    Unstable {
        kp: f64,
        ki: f64,
        kd: f64,
        spectral_radius: f64,
    },
    #[error("no Ki gives a stable closed loop for these inputs: {0}")]
    Infeasible(String),
}

/// Inputs of the design.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignOptions {
    /// Continuous plant with dead time.
    pub plant: TransferFunction,
    /// Desired 10–90 % rise time of the closed-loop step (s).
    pub rise_time_s: f64,
    /// Gain-crossover frequency ν₁ in the w-plane (rad/s); `None`: searched (see [`SEARCH_CRITERION`]).
    pub crossover_rad_s: Option<f64>,
    /// Controller phase θ at the crossover (degrees); the paper's "phase lag of 5°" is −5.
    pub phase_deg: f64,
    /// Sample time of the discrete controller (s).
    pub sample_s: f64,
    /// Integral gain; `None`: searched (see [`SEARCH_CRITERION`]).
    pub ki: Option<f64>,
}

impl Default for DesignOptions {
    fn default() -> Self {
        DesignOptions {
            plant: TransferFunction::paper_velocity_plant(0.3),
            rise_time_s: 0.5,
            crossover_rad_s: None,
            phase_deg: DEFAULT_PHASE_DEG,
            sample_s: 0.05,
            ki: None,
        }
    }
}

impl DesignOptions {
    /// The paper's literal choice: 0.5 s rise time, controller phase −5°
    /// ("a phase lag of 5°"), crossover from the textbook rule `1.8/t_r`.
    /// Ki is left to the search (the paper does not give it).
    pub fn paper_literal() -> Self {
        let d = DesignOptions::default();
        DesignOptions {
            phase_deg: PAPER_PHASE_DEG,
            crossover_rad_s: Some(TEXTBOOK_CROSSOVER_PER_RISE / d.rise_time_s),
            ..d
        }
    }
}

/// The inputs, echoed in the report.
#[derive(Debug, Clone, Serialize)]
pub struct DesignInputs {
    pub plant_num: Vec<f64>,
    pub plant_den: Vec<f64>,
    pub plant_delay_s: f64,
    pub plant_dc_gain: Option<f64>,
    pub rise_time_target_s: f64,
    pub crossover_given_rad_s: Option<f64>,
    pub phase_deg: f64,
    pub sample_s: f64,
    pub ki_given: Option<f64>,
}

/// One point of the robustness grid.
#[derive(Debug, Clone, Serialize)]
pub struct RobustPoint {
    pub gain_factor: f64,
    pub delay_s: f64,
    pub stable: bool,
    pub spectral_radius: f64,
    /// Step metrics; `None` for an unstable point.
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: Option<f64>,
    pub settling_time_s: Option<f64>,
}

/// Result of a design, with the loop's predicted behaviour.
#[derive(Debug, Clone, Serialize)]
pub struct DesignReport {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Design crossover ν₁ in the w-plane (rad/s).
    pub crossover_rad_s: f64,
    /// The real frequency ω₁ = (2/T) atan(ν₁T/2) that ν₁ corresponds to (rad/s).
    pub crossover_real_rad_s: f64,
    /// How the crossover was obtained: "given" or the rule used.
    pub crossover_source: String,
    /// |G| and arg G (degrees) of the discretised plant at the crossover.
    pub plant_magnitude: f64,
    pub plant_phase_deg: f64,
    /// Loop phase margin the w-plane design predicts: 180° + arg G + θ.
    pub predicted_phase_margin_deg: f64,
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: f64,
    pub settling_time_s: Option<f64>,
    pub steady_state_error: f64,
    /// Gain margin (dB); `null` in JSON when infinite (no phase crossover).
    #[serde(serialize_with = "finite_or_null")]
    pub gain_margin_db: f64,
    /// Phase margin (degrees); `null` in JSON when infinite (no gain crossover).
    #[serde(serialize_with = "finite_or_null")]
    pub phase_margin_deg: f64,
    /// Delay margin = phase margin / gain-crossover frequency (s); `null` when infinite.
    #[serde(serialize_with = "finite_or_null")]
    pub delay_margin_s: f64,
    /// Gain crossover of the implemented discrete loop (rad/s).
    pub loop_gain_crossover_rad_s: Option<f64>,
    /// Phase crossover that sets the gain margin (rad/s).
    pub loop_phase_crossover_rad_s: Option<f64>,
    /// Largest |pole| of the nominal discrete closed loop.
    pub closed_loop_spectral_radius: f64,
    /// Worst overshoot over the stable points of the robustness grid (%).
    pub robust_worst_overshoot_pct: f64,
    /// Worst 2 % settling time over the grid; `None` if any point is unstable or never settles.
    pub robust_worst_settling_time_s: Option<f64>,
    /// Worst 10–90 % rise time over the grid; `None` if any point is unstable or never reaches 90 %.
    pub robust_worst_rise_time_s: Option<f64>,
    /// Every grid point's closed loop is stable (all poles strictly inside the unit circle).
    pub robust_stable: bool,
    pub robust_grid: Vec<RobustPoint>,
    pub search: Option<SearchSummary>,
    pub inputs: DesignInputs,
    pub warnings: Vec<String>,
    /// The figures above are small-signal; these are the same gains in the
    /// nonlinear simulator with its real limits (duty range, dead zone,
    /// saturation), filled in by the caller that owns the simulator. Empty
    /// when not measured.
    pub large_signal: Vec<LargeSignalStep>,
}

/// One large-signal velocity step, on the simulator's true speed.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LargeSignalStep {
    pub from_mps: f64,
    pub to_mps: f64,
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: f64,
    /// 2 % settling time (s).
    pub settling_time_s: Option<f64>,
    /// Highest and lowest motor voltage asked for (V).
    pub max_voltage_v: f64,
    pub min_voltage_v: f64,
    /// The limit that binds during the step, or "none" (stays linear).
    pub binding_limit: String,
}

fn finite_or_null<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    if v.is_finite() {
        s.serialize_f64(*v)
    } else {
        s.serialize_none()
    }
}

fn fmt_opt(v: Option<f64>, unit: &str) -> String {
    match v {
        Some(x) => format!("{x:.3} {unit}"),
        None => "none".to_string(),
    }
}

fn fmt_inf(v: f64, unit: &str) -> String {
    if v.is_finite() {
        format!("{v:.3} {unit}")
    } else {
        "infinite".to_string()
    }
}

impl DesignReport {
    /// Human-readable report, warnings included.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let i = &self.inputs;
        s.push_str("PID design (w-plane, after Ogata)\n");
        s.push_str(&format!(
            "  plant          num {:?} / den {:?}, delay {} s, DC gain {}\n",
            i.plant_num,
            i.plant_den,
            i.plant_delay_s,
            i.plant_dc_gain
                .map(|g| format!("{g:.4}"))
                .unwrap_or_else(|| "infinite".into())
        ));
        s.push_str(&format!(
            "  inputs         rise time {} s, controller phase θ {}°, T {} s, Ki {}\n",
            i.rise_time_target_s,
            i.phase_deg,
            i.sample_s,
            i.ki_given
                .map(|k| k.to_string())
                .unwrap_or_else(|| "searched".into())
        ));
        s.push_str(&format!(
            "  crossover      ν₁ = {:.4} rad/s (w-plane; {}), ω₁ = {:.4} rad/s\n",
            self.crossover_rad_s, self.crossover_source, self.crossover_real_rad_s
        ));
        s.push_str(&format!(
            "  plant there    |G| = {:.5}, arg G = {:.2}°, predicted phase margin {:.2}°\n",
            self.plant_magnitude, self.plant_phase_deg, self.predicted_phase_margin_deg
        ));
        s.push_str(&format!(
            "gains            Kp = {:.5}, Ki = {:.5}, Kd = {:.5}\n",
            self.kp, self.ki, self.kd
        ));
        s.push_str("closed loop (discrete PID + ZOH plant with delay, unity feedback)\n");
        s.push_str(&format!(
            "  rise 10–90 %   {}\n  overshoot      {:.2} %\n  settling 2 %   {}\n  steady-state error {:.3e}\n",
            fmt_opt(self.rise_time_s, "s"),
            self.overshoot_pct,
            fmt_opt(self.settling_time_s, "s"),
            self.steady_state_error
        ));
        s.push_str(&format!(
            "  gain margin    {} (at {})\n  phase margin   {} (at {})\n  delay margin   {}\n  spectral radius {:.4}\n",
            fmt_inf(self.gain_margin_db, "dB"),
            fmt_opt(self.loop_phase_crossover_rad_s, "rad/s"),
            fmt_inf(self.phase_margin_deg, "°"),
            fmt_opt(self.loop_gain_crossover_rad_s, "rad/s"),
            fmt_inf(self.delay_margin_s, "s"),
            self.closed_loop_spectral_radius
        ));
        s.push_str(&format!(
            "robustness (K ×{}…×{}, delay {}…{} s, {} points)\n",
            ROBUST_GAIN_FACTORS[0],
            ROBUST_GAIN_FACTORS[ROBUST_GAIN_FACTORS.len() - 1],
            ROBUST_DELAYS_S[0],
            ROBUST_DELAYS_S[ROBUST_DELAYS_S.len() - 1],
            self.robust_grid.len()
        ));
        s.push_str(&format!(
            "  all stable     {}\n  worst overshoot {:.2} %\n  worst settling {}\n  worst rise     {}\n",
            if self.robust_stable { "yes" } else { "NO" },
            self.robust_worst_overshoot_pct,
            fmt_opt(self.robust_worst_settling_time_s, "s"),
            fmt_opt(self.robust_worst_rise_time_s, "s")
        ));
        if let Some(k) = &self.search {
            let what = match (k.searched_crossover, k.searched_ki) {
                (true, true) => "crossover and Ki",
                (true, false) => "crossover",
                _ => "Ki",
            };
            s.push_str(&format!(
                "search           {what}: {} candidates, ν₁ in [{:.3}, {:.3}] rad/s, Ki in [{:.4}, {:.4}], {}\n",
                k.candidates,
                k.crossover_min_rad_s,
                k.crossover_max_rad_s,
                k.ki_min,
                k.ki_max,
                if k.feasible {
                    "a feasible design found"
                } else {
                    "NONE feasible"
                }
            ));
            s.push_str(&format!("  criterion: {}\n", k.criterion));
        }
        if !self.large_signal.is_empty() {
            s.push_str("large signal (nonlinear simulator, true speed, reference limits off)\n");
            for l in &self.large_signal {
                s.push_str(&format!(
                    "  {:.0} → {:.0} m/s     rise {}, overshoot {:.2} %, settling 2 % {}, voltage {:.1}…{:.1} V, binds: {}\n",
                    l.from_mps,
                    l.to_mps,
                    fmt_opt(l.rise_time_s, "s"),
                    l.overshoot_pct,
                    fmt_opt(l.settling_time_s, "s"),
                    l.min_voltage_v,
                    l.max_voltage_v,
                    l.binding_limit
                ));
            }
        }
        if self.warnings.is_empty() {
            s.push_str("warnings         none\n");
        } else {
            s.push_str("warnings\n");
            for w in &self.warnings {
                s.push_str(&format!("  ! {w}\n"));
            }
        }
        s
    }
}

// ---------------------------------------------------------------------------
// The discrete loop
// ---------------------------------------------------------------------------

/// Closed-loop state-space model `X' = A X + B r`, `y = C X + D r`.
#[derive(Debug, Clone)]
struct LoopModel {
    a: DMatrix<f64>,
    b: DVector<f64>,
    c: DVector<f64>,
    d: f64,
}

fn check_sample(sample_s: f64) -> Result<(), DesignError> {
    if sample_s.is_finite() && sample_s > 0.0 {
        Ok(())
    } else {
        Err(DesignError::BadSampleTime(sample_s))
    }
}

fn check_gains(g: &PidGains) -> Result<(), DesignError> {
    if g.kp.is_finite() && g.ki.is_finite() && g.kd.is_finite() && g.d_filter_s.is_finite() {
        Ok(())
    } else {
        Err(DesignError::BadGains {
            kp: g.kp,
            ki: g.ki,
            kd: g.kd,
            d_filter_s: g.d_filter_s,
        })
    }
}

fn discretize(plant: &TransferFunction, sample_s: f64) -> Result<DiscreteModel, DesignError> {
    check_sample(sample_s)?;
    if plant
        .num
        .iter()
        .chain(plant.den.iter())
        .any(|c| !c.is_finite())
    {
        return Err(DesignError::Plant(LtiError::BadDenominator));
    }
    if plant.delay_s.is_finite() && plant.delay_s / sample_s > MAX_STATES as f64 {
        return Err(DesignError::TooLarge {
            states: (plant.delay_s / sample_s) as usize,
        });
    }
    let dm = plant.discretize_zoh(sample_s)?;
    if !(dm.phi.iter().all(|v| v.is_finite())
        && dm.gamma_a.iter().all(|v| v.is_finite())
        && dm.gamma_b.iter().all(|v| v.is_finite()))
    {
        return Err(DesignError::Numerical(
            "the discretised plant is not finite".into(),
        ));
    }
    Ok(dm)
}

/// Samples of delay between `u[k]` and the feedthrough term of `y[k]`: the
/// continuous `d·u(t−τ)` at `t = kT` is `u[k−N]` for a whole-sample delay and
/// `u[k−N−1]` for a fractional one.
fn feedthrough_delay(dm: &DiscreteModel) -> usize {
    if dm.delay_frac > 0.0 {
        dm.delay_samples + 1
    } else {
        dm.delay_samples
    }
}

/// Plant frequency response `G(e^{jωT})` consistent with the closed-loop
/// model (differs from `DiscreteModel::freq_response` only for a biproper
/// plant with a fractional delay).
fn plant_freq(dm: &DiscreteModel, omega_rad_s: f64) -> Complex<f64> {
    let g = if dm.phi.nrows() == 0 {
        // A static gain (with delay): G(z) = d·z^{−N}.
        Complex::from_polar(dm.d, -omega_rad_s * dm.sample_s * dm.delay_samples as f64)
    } else {
        dm.freq_response(omega_rad_s)
    };
    if dm.d != 0.0 && dm.delay_frac > 0.0 {
        let zinv = Complex::from_polar(1.0, -omega_rad_s * dm.sample_s);
        let n = dm.delay_samples as u32;
        g - zinv.powu(n) * dm.d + zinv.powu(n + 1) * dm.d
    } else {
        g
    }
}

/// Frequency response of the implemented discrete PID at `z = e^{jωT}`:
/// `Kp + (Ki T/2)(z+1)/(z−1) + Kd (z−1)/((Tf+T) z − Tf)`.
pub fn pid_freq_response(gains: &PidGains, sample_s: f64, omega_rad_s: f64) -> Complex<f64> {
    let t = sample_s;
    let tf = gains.d_filter_s.max(0.0);
    let z = Complex::from_polar(1.0, omega_rad_s * t);
    let one = Complex::new(1.0, 0.0);
    Complex::new(gains.kp, 0.0)
        + (z + one) / (z - one) * (gains.ki * t / 2.0)
        + (z - one) / (z * (tf + t) - tf) * gains.kd
}

/// Builds the closed loop PID (paper's D(z), optional derivative filter) +
/// ZOH plant with delay line, unity negative feedback, reference input `r`.
///
/// State layout: plant `x` (n), past inputs `u[k−1] … u[k−M]` (M), then the
/// PID's `I[k−1]`, `e[k−1]`, `d[k−1]`.
fn closed_loop_model(dm: &DiscreteModel, gains: &PidGains) -> Result<LoopModel, DesignError> {
    check_gains(gains)?;
    let t = dm.sample_s;
    let n = dm.phi.nrows();
    let big_n = dm.delay_samples;
    let uses_a = dm.delay_frac > 0.0;
    let m = if uses_a { big_n + 1 } else { big_n };
    let ny = feedthrough_delay(dm);
    let ns = n + m + 3;
    if ns > MAX_STATES {
        return Err(DesignError::TooLarge { states: ns });
    }
    let w_idx = |j: usize| n + j - 1; // u[k−j], j = 1..=m
    let i_idx = n + m;
    let e_idx = n + m + 1;
    let d_idx = n + m + 2;
    let unit = |k: usize| {
        let mut v = DVector::zeros(ns);
        v[k] = 1.0;
        v
    };

    let tf = gains.d_filter_s.max(0.0);
    let a_i = gains.ki * t / 2.0;
    let kdf = gains.kd / (tf + t);
    let rho = tf / (tf + t);
    let dc = gains.kp + a_i + kdf;
    // u = cc·xc + dc·e
    let mut cc = DVector::zeros(ns);
    cc[i_idx] = 1.0;
    cc[e_idx] = a_i - kdf;
    cc[d_idx] = rho;

    // y without any dependence on the current input.
    let mut y_row = DVector::zeros(ns);
    for i in 0..n {
        y_row[i] = dm.c[(0, i)];
    }
    let (u_row, u_r, y_r) = if ny == 0 {
        let denom = 1.0 + dc * dm.d;
        if denom.abs() < 1e-12 {
            return Err(DesignError::AlgebraicLoop);
        }
        let u_row = (&cc - &y_row * dc) / denom;
        let u_r = dc / denom;
        y_row += &u_row * dm.d;
        (u_row, u_r, dm.d * u_r)
    } else {
        y_row[w_idx(ny)] += dm.d;
        (&cc - &y_row * dc, dc, 0.0)
    };
    let e_row = -&y_row;
    let e_r = 1.0 - y_r;
    let sig = |j: usize| -> (DVector<f64>, f64) {
        if j == 0 {
            (u_row.clone(), u_r)
        } else {
            (unit(w_idx(j)), 0.0)
        }
    };

    let mut a = DMatrix::zeros(ns, ns);
    let mut b = DVector::zeros(ns);
    // Plant.
    let (sb, sb_r) = sig(big_n);
    let sa = if uses_a { Some(sig(big_n + 1)) } else { None };
    for i in 0..n {
        let mut row = DVector::zeros(ns);
        for j in 0..n {
            row[j] = dm.phi[(i, j)];
        }
        row += &sb * dm.gamma_b[i];
        let mut r = sb_r * dm.gamma_b[i];
        if let Some((ref sa, sa_r)) = sa {
            row += sa * dm.gamma_a[i];
            r += sa_r * dm.gamma_a[i];
        }
        a.set_row(i, &row.transpose());
        b[i] = r;
    }
    // Delay line.
    for j in 1..=m {
        let (row, r) = sig(j - 1);
        a.set_row(w_idx(j), &row.transpose());
        b[w_idx(j)] = r;
    }
    // PID: I' = I + a_i (e + e_prev); e_prev' = e; d' = rho d + kdf (e − e_prev).
    let row_i = unit(i_idx) + &e_row * a_i + unit(e_idx) * a_i;
    a.set_row(i_idx, &row_i.transpose());
    b[i_idx] = a_i * e_r;
    a.set_row(e_idx, &e_row.transpose());
    b[e_idx] = e_r;
    let row_d = unit(d_idx) * rho + &e_row * kdf - unit(e_idx) * kdf;
    a.set_row(d_idx, &row_d.transpose());
    b[d_idx] = kdf * e_r;

    if gains.ki == 0.0 {
        // Without integral action the integrator state stays at zero; drop it,
        // or its unexcited pole at z = 1 would mask the loop's real poles.
        a = a.remove_row(i_idx).remove_column(i_idx);
        b = b.remove_row(i_idx);
        y_row = y_row.remove_row(i_idx);
    }
    Ok(LoopModel {
        a,
        b,
        c: y_row,
        d: y_r,
    })
}

fn simulate(lm: &LoopModel, samples: usize) -> Vec<f64> {
    let ns = lm.b.len();
    let mut x = vec![0.0; ns];
    let mut next = vec![0.0; ns];
    let mut out = Vec::with_capacity(samples);
    for _ in 0..samples {
        let y: f64 = lm.c.iter().zip(&x).map(|(c, v)| c * v).sum::<f64>() + lm.d;
        out.push(y);
        for (i, nx) in next.iter_mut().enumerate() {
            let mut acc = lm.b[i];
            for (j, xj) in x.iter().enumerate() {
                let aij = lm.a[(i, j)];
                if aij != 0.0 {
                    acc += aij * xj;
                }
            }
            *nx = acc;
        }
        std::mem::swap(&mut x, &mut next);
    }
    out
}

fn spectral_radius(lm: &LoopModel) -> Result<f64, DesignError> {
    if lm.a.iter().any(|v| !v.is_finite()) {
        return Err(DesignError::Numerical(
            "closed-loop matrix is not finite".into(),
        ));
    }
    if lm.a.nrows() == 0 {
        return Ok(0.0);
    }
    // The QR iteration can stall on matrices whose eigenvalues all share one
    // modulus (e.g. a pure delay in feedback); a real shift A + σI breaks
    // that symmetry without changing the eigenvectors.
    let n = lm.a.nrows();
    for sigma in [0.0, 0.1, -0.137, 0.31] {
        let shifted = &lm.a + DMatrix::<f64>::identity(n, n) * sigma;
        if let Some(schur) = nalgebra::linalg::Schur::try_new(shifted, f64::EPSILON, 100_000) {
            return Ok(schur
                .complex_eigenvalues()
                .iter()
                .map(|l| (l - sigma).norm())
                .fold(0.0, f64::max));
        }
    }
    Err(DesignError::Numerical(
        "closed-loop eigenvalues did not converge".into(),
    ))
}

/// Stability threshold on the spectral radius.
const STABLE_RADIUS: f64 = 1.0 - 1e-9;

/// Unit-step response samples `y[0], y[1], …` (every `sample_s`, `y[0]` at the
/// step instant) of the discrete loop: the paper's PID (derivative filter
/// honoured, output limits ignored) in series with the ZOH plant and its
/// delay, unity feedback.
pub fn closed_loop_step(
    plant: &TransferFunction,
    gains: &PidGains,
    sample_s: f64,
    duration_s: f64,
) -> Result<Vec<f64>, DesignError> {
    check_sample(sample_s)?;
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(DesignError::BadDuration(duration_s));
    }
    let steps = (duration_s / sample_s).round();
    if steps > MAX_SAMPLES as f64 {
        return Err(DesignError::BadDuration(duration_s));
    }
    let dm = discretize(plant, sample_s)?;
    let lm = closed_loop_model(&dm, gains)?;
    Ok(simulate(&lm, steps as usize + 1))
}

/// Largest |pole| of the discrete closed loop (< 1 means stable).
pub fn closed_loop_spectral_radius(
    plant: &TransferFunction,
    gains: &PidGains,
    sample_s: f64,
) -> Result<f64, DesignError> {
    let dm = discretize(plant, sample_s)?;
    spectral_radius(&closed_loop_model(&dm, gains)?)
}

// ---------------------------------------------------------------------------
// Margins
// ---------------------------------------------------------------------------

/// Stability margins of the discrete loop `L(e^{jωT}) = D G`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Margins {
    /// `−20 log10 |L|` at the phase crossover closest to 0 dB (∞ if none; `null` in JSON).
    #[serde(serialize_with = "finite_or_null")]
    pub gain_margin_db: f64,
    /// Smallest `180° + arg L` over the gain crossovers, in (−180°, 180°] (∞ if none).
    #[serde(serialize_with = "finite_or_null")]
    pub phase_margin_deg: f64,
    /// Smallest `PM_i / ω_i` over the gain crossovers, PM_i taken in [0, 360°) (∞ if none).
    #[serde(serialize_with = "finite_or_null")]
    pub delay_margin_s: f64,
    pub gain_crossover_rad_s: Option<f64>,
    pub phase_crossover_rad_s: Option<f64>,
}

fn bisect<F: Fn(f64) -> f64>(f: F, mut lo: f64, mut hi: f64) -> f64 {
    let mut flo = f(lo);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        let fm = f(mid);
        if fm == 0.0 {
            return mid;
        }
        if (fm < 0.0) == (flo < 0.0) {
            lo = mid;
            flo = fm;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

fn loop_margins_dm(dm: &DiscreteModel, gains: &PidGains) -> Result<Margins, DesignError> {
    check_gains(gains)?;
    let t = dm.sample_s;
    let lf = |w: f64| pid_freq_response(gains, t, w) * plant_freq(dm, w);
    let w_hi = PI / t;
    let w_lo = w_hi * 1e-5;
    let npts = MARGIN_GRID_POINTS;
    let grid: Vec<f64> = (0..npts)
        .map(|k| {
            if k + 1 == npts {
                w_hi
            } else {
                w_lo * (w_hi / w_lo).powf(k as f64 / (npts - 1) as f64)
            }
        })
        .collect();
    let vals: Vec<Complex<f64>> = grid.iter().map(|&w| lf(w)).collect();
    if vals.iter().any(|l| !(l.re.is_finite() && l.im.is_finite())) {
        return Err(DesignError::Numerical(
            "loop frequency response is not finite on the unit circle".into(),
        ));
    }
    let logmag = |l: Complex<f64>| l.norm().ln();
    let mut gain_x = Vec::new();
    let mut phase_x = Vec::new();
    for k in 0..npts - 1 {
        let (w0, w1) = (grid[k], grid[k + 1]);
        let (f0, f1) = (logmag(vals[k]), logmag(vals[k + 1]));
        if f1 == 0.0 || (f0 < 0.0 && f1 > 0.0) || (f0 > 0.0 && f1 < 0.0) {
            let wc = if f1 == 0.0 {
                w1
            } else {
                bisect(|w| lf(w).norm().ln(), w0, w1)
            };
            gain_x.push(wc);
        }
        // At the Nyquist frequency L is real: force its imaginary part to 0.
        let g0 = vals[k].im;
        let g1 = if k + 2 == npts { 0.0 } else { vals[k + 1].im };
        if g1 == 0.0 || (g0 < 0.0 && g1 > 0.0) || (g0 > 0.0 && g1 < 0.0) {
            let wp = if g1 == 0.0 {
                w1
            } else {
                bisect(|w| lf(w).im, w0, w1)
            };
            if lf(wp).re < 0.0 {
                phase_x.push(wp);
            }
        }
    }
    let mut pm = f64::INFINITY;
    let mut dmargin = f64::INFINITY;
    let mut wgc = None;
    for &w in &gain_x {
        let arg = lf(w).arg().to_degrees();
        let mut p = 180.0 + arg; // in (0, 360]
        if p > 180.0 {
            p -= 360.0;
        }
        if p < pm {
            pm = p;
            wgc = Some(w);
        }
        let p360 = if p < 0.0 { p + 360.0 } else { p };
        dmargin = dmargin.min(p360.to_radians() / w);
    }
    let mut gm = f64::INFINITY;
    let mut wpc = None;
    for &w in &phase_x {
        let g = -20.0 * lf(w).norm().log10();
        if g.abs() < gm.abs() {
            gm = g;
            wpc = Some(w);
        }
    }
    Ok(Margins {
        gain_margin_db: gm,
        phase_margin_deg: pm,
        delay_margin_s: dmargin,
        gain_crossover_rad_s: wgc,
        phase_crossover_rad_s: wpc,
    })
}

/// Gain, phase and delay margins of the discrete loop (PID + ZOH plant with delay).
pub fn loop_margins(
    plant: &TransferFunction,
    gains: &PidGains,
    sample_s: f64,
) -> Result<Margins, DesignError> {
    let dm = discretize(plant, sample_s)?;
    loop_margins_dm(&dm, gains)
}

// ---------------------------------------------------------------------------
// Evaluation and design
// ---------------------------------------------------------------------------

#[derive(Debug, Clone, Copy)]
struct Eval {
    radius: f64,
    stable: bool,
    metrics: StepMetrics,
}

fn evaluate(dm: &DiscreteModel, gains: &PidGains) -> Result<Eval, DesignError> {
    let lm = closed_loop_model(dm, gains)?;
    let radius = spectral_radius(&lm)?;
    let stable = radius < STABLE_RADIUS;
    let steps = (STEP_DURATION_S / dm.sample_s)
        .round()
        .min(MAX_SAMPLES as f64) as usize;
    let y = simulate(&lm, steps + 1);
    let metrics = step_metrics(&y, dm.sample_s, 0.0, 1.0);
    Ok(Eval {
        radius,
        stable,
        metrics,
    })
}

fn robust_variant(plant: &TransferFunction, gain_factor: f64, delay_s: f64) -> TransferFunction {
    TransferFunction {
        num: plant.num.iter().map(|c| c * gain_factor).collect(),
        den: plant.den.clone(),
        delay_s,
    }
}

/// Robust stability only (poles), stopping at the first unstable point.
fn robust_stable_only(
    plant: &TransferFunction,
    gains: &PidGains,
    sample_s: f64,
) -> Result<bool, DesignError> {
    for &kf in &ROBUST_GAIN_FACTORS {
        for &tau in &ROBUST_DELAYS_S {
            let dm = discretize(&robust_variant(plant, kf, tau), sample_s)?;
            if spectral_radius(&closed_loop_model(&dm, gains)?)? >= STABLE_RADIUS {
                return Ok(false);
            }
        }
    }
    Ok(true)
}

/// Result of the robustness sweep over plant gain ×0.7…×1.3 and delay 0.2…0.4 s.
#[derive(Debug, Clone, Serialize)]
pub struct RobustSummary {
    pub stable: bool,
    pub worst_overshoot_pct: f64,
    pub worst_settling_time_s: Option<f64>,
    /// Worst 10–90 % rise time; `None` if any point is unstable or never reaches 90 %.
    pub worst_rise_time_s: Option<f64>,
    pub grid: Vec<RobustPoint>,
}

/// Sweeps the plant gain (×[`ROBUST_GAIN_FACTORS`]) and dead time
/// ([`ROBUST_DELAYS_S`], replacing the plant's own) for fixed gains.
pub fn robust_sweep(
    plant: &TransferFunction,
    gains: &PidGains,
    sample_s: f64,
) -> Result<RobustSummary, DesignError> {
    let mut grid = Vec::new();
    let mut stable = true;
    let mut worst_os: f64 = 0.0;
    let mut worst_ts: Option<f64> = Some(0.0);
    let mut worst_tr: Option<f64> = Some(0.0);
    for &kf in &ROBUST_GAIN_FACTORS {
        for &tau in &ROBUST_DELAYS_S {
            let dm = discretize(&robust_variant(plant, kf, tau), sample_s)?;
            let ev = evaluate(&dm, gains)?;
            stable &= ev.stable;
            let (rise, os, ts) = if ev.stable {
                worst_os = worst_os.max(ev.metrics.overshoot_pct);
                worst_ts = match (worst_ts, ev.metrics.settling_time_s) {
                    (Some(a), Some(b)) => Some(a.max(b)),
                    _ => None,
                };
                worst_tr = match (worst_tr, ev.metrics.rise_time_s) {
                    (Some(a), Some(b)) => Some(a.max(b)),
                    _ => None,
                };
                (
                    ev.metrics.rise_time_s,
                    Some(ev.metrics.overshoot_pct),
                    ev.metrics.settling_time_s,
                )
            } else {
                worst_ts = None;
                worst_tr = None;
                (None, None, None)
            };
            grid.push(RobustPoint {
                gain_factor: kf,
                delay_s: tau,
                stable: ev.stable,
                spectral_radius: ev.radius,
                rise_time_s: rise,
                overshoot_pct: os,
                settling_time_s: ts,
            });
        }
    }
    Ok(RobustSummary {
        stable,
        worst_overshoot_pct: worst_os,
        worst_settling_time_s: worst_ts,
        worst_rise_time_s: worst_tr,
        grid,
    })
}

/// The paper's equations: given the plant response `G` at the w-plane
/// crossover `ν₁`, the controller phase θ and Ki, returns `(Kp, Kd)` with
/// `Kp = cos θ/|G|` and `Kd = (sin θ/|G| + Ki/ν₁)/ν₁`.
pub fn wplane_gains(
    plant_response: Complex<f64>,
    crossover_rad_s: f64,
    phase_deg: f64,
    ki: f64,
) -> Result<(f64, f64), DesignError> {
    if !(crossover_rad_s.is_finite() && crossover_rad_s > 0.0) {
        return Err(DesignError::BadCrossover(crossover_rad_s));
    }
    if !(phase_deg.is_finite() && phase_deg.abs() < 90.0) {
        return Err(DesignError::BadPhase(phase_deg));
    }
    if !(ki.is_finite() && ki >= 0.0) {
        return Err(DesignError::BadKi(ki));
    }
    let mag = plant_response.norm();
    if !(mag.is_finite() && mag > 1e-300) {
        return Err(DesignError::PlantGain {
            omega_rad_s: crossover_rad_s,
            magnitude: mag,
        });
    }
    let th = phase_deg.to_radians();
    let kp = th.cos() / mag;
    let kd = (th.sin() / mag + ki / crossover_rad_s) / crossover_rad_s;
    Ok((kp, kd))
}

/// Real frequency ω that the w-plane frequency ν corresponds to.
pub fn w_to_real_freq(nu_rad_s: f64, sample_s: f64) -> f64 {
    2.0 / sample_s * (nu_rad_s * sample_s / 2.0).atan()
}

#[derive(Debug, Clone, Copy)]
struct Candidate {
    nu: f64,
    gains: PidGains,
    eval: Eval,
}

/// Range of the Ki grid at crossover ν: `Kd ≥ 0` and an integral corner
/// `Ki/Kp` between `1e-3·ν` and `2·ν`. Returns `(ki_min, ki_max)`.
fn ki_range(g: Complex<f64>, nu: f64, phase_deg: f64) -> Result<(f64, f64), DesignError> {
    let (kp, kd0) = wplane_gains(g, nu, phase_deg, 0.0)?;
    // Kd = kd0 + Ki/ν² ≥ 0  ⇔  Ki ≥ −kd0 ν².
    let ki_kd0 = (-kd0 * nu * nu).max(0.0);
    let ki_min = ki_kd0.max(1e-3 * kp * nu);
    let ki_max = (2.0 * kp * nu).max(4.0 * ki_min);
    Ok((ki_min, ki_max))
}

fn log_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n <= 1 || hi <= lo {
        return vec![lo];
    }
    (0..n)
        .map(|k| lo * (hi / lo).powf(k as f64 / (n - 1) as f64))
        .collect()
}

fn lin_grid(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    if n <= 1 || hi <= lo {
        return vec![lo];
    }
    (0..n)
        .map(|k| lo + (hi - lo) * k as f64 / (n - 1) as f64)
        .collect()
}

fn feasible_nominal(c: &Candidate, rise_target_s: f64) -> bool {
    c.eval.stable
        && c.gains.kd >= -1e-12 * c.gains.kp.abs()
        && c.eval.metrics.settling_time_s.is_some()
        && c.eval
            .metrics
            .rise_time_s
            .is_some_and(|r| r <= rise_target_s + 1e-9)
}

/// Ranking key of the search: overshoot in 0.1 % steps, then settling time.
fn rank_key(c: &Candidate) -> (i64, f64) {
    let os = (c.eval.metrics.overshoot_pct * 10.0).round() as i64;
    (os, c.eval.metrics.settling_time_s.unwrap_or(f64::INFINITY))
}

/// Summary of the search for the free design inputs.
#[derive(Debug, Clone, Serialize)]
pub struct SearchSummary {
    pub criterion: String,
    pub searched_crossover: bool,
    pub searched_ki: bool,
    /// Range of ν₁ searched (rad/s, w-plane).
    pub crossover_min_rad_s: f64,
    pub crossover_max_rad_s: f64,
    /// Range of Ki searched at the chosen crossover.
    pub ki_min: f64,
    pub ki_max: f64,
    pub candidates: usize,
    /// A candidate met every requirement.
    pub feasible: bool,
}

/// How the free inputs (crossover and/or Ki) are chosen when not given.
pub const SEARCH_CRITERION: &str = "Free inputs are searched on grids: the w-plane crossover ν₁ \
(log grid over [0.2, 4]/t_r) and/or Ki (log grid from the value that makes Kd = 0, or an integral \
corner Ki/Kp = 1e-3·ν₁ if higher, up to Ki/Kp = 2·ν₁), then refined around the best; Kp and Kd \
always come from the paper's equations. A candidate is feasible if Kd ≥ 0, its nominal loop is \
stable, meets the 10–90 % rise time and settles to 2 % within the simulated record, and it is \
stable at every point of the robustness grid. Among feasible candidates the least nominal \
overshoot wins (compared in 0.1 % steps), ties going to the shortest 2 % settling time, then to \
the lower crossover. If none is feasible, the best compromise (stable, rise time closest to the \
target) is reported with a warning.";

struct Searcher<'a> {
    opts: &'a DesignOptions,
    dm: &'a DiscreteModel,
    evaluated: usize,
}

impl Searcher<'_> {
    fn plant_at(&self, nu: f64) -> Complex<f64> {
        plant_freq(self.dm, w_to_real_freq(nu, self.opts.sample_s))
    }

    /// Candidate at crossover `nu` with `Ki` given, or at fraction `s` of the
    /// log Ki range.
    fn candidate(&mut self, nu: f64, s: f64) -> Result<Option<Candidate>, DesignError> {
        let g = self.plant_at(nu);
        let mag = g.norm();
        if !(mag.is_finite() && mag > 1e-300) {
            return Ok(None);
        }
        let ki = match self.opts.ki {
            Some(ki) => ki,
            None => {
                let (lo, hi) = ki_range(g, nu, self.opts.phase_deg)?;
                lo * (hi / lo).powf(s)
            }
        };
        let (kp, kd) = wplane_gains(g, nu, self.opts.phase_deg, ki)?;
        let gains = PidGains::new(kp, ki, kd);
        self.evaluated += 1;
        Ok(Some(Candidate {
            nu,
            gains,
            eval: evaluate(self.dm, &gains)?,
        }))
    }

    /// Index into `cands` (each tagged with its grid position) of the best
    /// feasible candidate, robust stability checked in rank order.
    fn pick(&self, cands: &[(usize, usize, Candidate)]) -> Result<Option<usize>, DesignError> {
        let mut order: Vec<usize> = (0..cands.len())
            .filter(|&i| feasible_nominal(&cands[i].2, self.opts.rise_time_s))
            .collect();
        order.sort_by(|&a, &b| {
            let ka = (rank_key(&cands[a].2), cands[a].2.nu);
            let kb = (rank_key(&cands[b].2), cands[b].2.nu);
            ka.partial_cmp(&kb).unwrap_or(std::cmp::Ordering::Equal)
        });
        for i in order {
            if robust_stable_only(&self.opts.plant, &cands[i].2.gains, self.opts.sample_s)? {
                return Ok(Some(i));
            }
        }
        Ok(None)
    }

    fn grid(
        &mut self,
        nus: &[f64],
        ss: &[f64],
    ) -> Result<Vec<(usize, usize, Candidate)>, DesignError> {
        let mut out = Vec::with_capacity(nus.len() * ss.len());
        for (i, &nu) in nus.iter().enumerate() {
            for (j, &s) in ss.iter().enumerate() {
                if let Some(c) = self.candidate(nu, s)? {
                    out.push((i, j, c));
                }
            }
        }
        Ok(out)
    }

    fn run(&mut self) -> Result<(Candidate, SearchSummary, Vec<String>), DesignError> {
        let tr = self.opts.rise_time_s;
        let search_nu = self.opts.crossover_rad_s.is_none();
        let search_ki = self.opts.ki.is_none();
        let (nu_lo, nu_hi) = match self.opts.crossover_rad_s {
            Some(c) => (c, c),
            None => (
                CROSSOVER_SEARCH_PER_RISE.0 / tr,
                CROSSOVER_SEARCH_PER_RISE.1 / tr,
            ),
        };
        let (n_nu, n_s, r_nu, r_s) = match (search_nu, search_ki) {
            (true, true) => (21, 41, 9, 9),
            (true, false) => (61, 1, 21, 1),
            (false, true) => (1, 121, 1, 21),
            (false, false) => (1, 1, 1, 1),
        };
        let nus = log_grid(nu_lo, nu_hi, n_nu);
        let ss = lin_grid(0.0, 1.0, n_s);
        let coarse = self.grid(&nus, &ss)?;
        let mut warnings = Vec::new();
        let (best, feasible) = match self.pick(&coarse)? {
            Some(k) => {
                let (i, j, winner) = coarse[k];
                let around = |axis: &[f64], i: usize, n: usize, log: bool| -> Vec<f64> {
                    if axis.len() == 1 {
                        return vec![axis[0]];
                    }
                    let lo = axis[i.saturating_sub(1)];
                    let hi = axis[(i + 1).min(axis.len() - 1)];
                    if log {
                        log_grid(lo, hi, n)
                    } else {
                        lin_grid(lo, hi, n)
                    }
                };
                let fnus = around(&nus, i, r_nu, true);
                let fss = around(&ss, j, r_s, false);
                let mut fine = self.grid(&fnus, &fss)?;
                fine.push((0, 0, winner));
                // The coarse winner is feasible, so a refined pick exists.
                let best = match self.pick(&fine)? {
                    Some(m) => fine[m].2,
                    None => winner,
                };
                (best, true)
            }
            None => {
                let stable: Vec<&Candidate> = coarse
                    .iter()
                    .map(|(_, _, c)| c)
                    .filter(|c| c.eval.stable)
                    .collect();
                if stable.is_empty() {
                    return Err(DesignError::Infeasible(format!(
                        "every candidate (ν₁ in [{nu_lo:.4}, {nu_hi:.4}] rad/s) destabilises the nominal loop"
                    )));
                }
                let key = |c: &Candidate| {
                    let excess = c
                        .eval
                        .metrics
                        .rise_time_s
                        .map(|r| (r - tr).max(0.0))
                        .unwrap_or(f64::INFINITY);
                    (c.gains.kd < 0.0, excess, c.eval.metrics.overshoot_pct)
                };
                let mut best = stable[0];
                for c in &stable[1..] {
                    if key(c) < key(best) {
                        best = c;
                    }
                }
                warnings.push(format!(
                    "no candidate met every requirement (Kd ≥ 0, rise ≤ {tr} s, settles, robustly stable); \
                     showing the best compromise"
                ));
                (*best, false)
            }
        };
        let (ki_min, ki_max) = match self.opts.ki {
            Some(k) => (k, k),
            None => ki_range(self.plant_at(best.nu), best.nu, self.opts.phase_deg)?,
        };
        Ok((
            best,
            SearchSummary {
                criterion: SEARCH_CRITERION.to_string(),
                searched_crossover: search_nu,
                searched_ki: search_ki,
                crossover_min_rad_s: nu_lo,
                crossover_max_rad_s: nu_hi,
                ki_min,
                ki_max,
                candidates: self.evaluated,
                feasible,
            },
            warnings,
        ))
    }
}

/// Designs the PID with the paper's w-plane equations and evaluates it.
pub fn design(opts: &DesignOptions) -> Result<DesignReport, DesignError> {
    if !(opts.rise_time_s.is_finite() && opts.rise_time_s > 0.0) {
        return Err(DesignError::BadRiseTime(opts.rise_time_s));
    }
    check_sample(opts.sample_s)?;
    if !(opts.phase_deg.is_finite() && opts.phase_deg.abs() < 90.0) {
        return Err(DesignError::BadPhase(opts.phase_deg));
    }
    if let Some(ki) = opts.ki {
        if !(ki.is_finite() && ki >= 0.0) {
            return Err(DesignError::BadKi(ki));
        }
    }
    if let Some(c) = opts.crossover_rad_s {
        if !(c.is_finite() && c > 0.0) {
            return Err(DesignError::BadCrossover(c));
        }
    }
    let dm = discretize(&opts.plant, opts.sample_s)?;
    let mut warnings = Vec::new();
    let (nu, ki, search) = match (opts.crossover_rad_s, opts.ki) {
        (Some(c), Some(ki)) => (c, ki, None),
        _ => {
            let mut searcher = Searcher {
                opts,
                dm: &dm,
                evaluated: 0,
            };
            let (best, summary, w) = searcher.run()?;
            warnings.extend(w);
            (best.nu, best.gains.ki, Some(summary))
        }
    };
    let crossover_source = if opts.crossover_rad_s.is_some() {
        "given".to_string()
    } else {
        "searched".to_string()
    };
    let omega = w_to_real_freq(nu, opts.sample_s);
    let g = plant_freq(&dm, omega);
    let gmag = g.norm();
    if !(gmag.is_finite() && gmag > 1e-300) {
        return Err(DesignError::PlantGain {
            omega_rad_s: omega,
            magnitude: gmag,
        });
    }
    let (kp, kd) = wplane_gains(g, nu, opts.phase_deg, ki)?;
    let gains = PidGains::new(kp, ki, kd);
    let ev = evaluate(&dm, &gains)?;
    if !ev.stable {
        return Err(DesignError::Unstable {
            kp,
            ki,
            kd,
            spectral_radius: ev.radius,
        });
    }
    let margins = loop_margins_dm(&dm, &gains)?;
    let robust = robust_sweep(&opts.plant, &gains, opts.sample_s)?;
    let plant_phase_deg = g.arg().to_degrees();
    let mut predicted_pm = 180.0 + plant_phase_deg + opts.phase_deg;
    while predicted_pm > 180.0 {
        predicted_pm -= 360.0;
    }
    while predicted_pm <= -180.0 {
        predicted_pm += 360.0;
    }
    let m = ev.metrics;

    // Honest warnings.
    if m.overshoot_pct >= 10.0 {
        let mut w = format!("overshoot {:.1} % (≥ 10 %)", m.overshoot_pct);
        if opts.phase_deg == PAPER_PHASE_DEG {
            w.push_str(" — the paper's literal choice (controller phase lag of 5°) overshoots");
        }
        warnings.push(w);
    }
    match m.rise_time_s {
        Some(r) if r > opts.rise_time_s + 1e-9 => warnings.push(format!(
            "rise time {r:.3} s misses the {} s target",
            opts.rise_time_s
        )),
        None => warnings.push("the response never reaches 90 % of the step".into()),
        _ => {}
    }
    if m.settling_time_s.is_none() {
        warnings.push(format!(
            "the response does not settle to 2 % within {STEP_DURATION_S} s"
        ));
    }
    if !robust.stable {
        let bad: Vec<String> = robust
            .grid
            .iter()
            .filter(|p| !p.stable)
            .map(|p| format!("K×{} τ={} s", p.gain_factor, p.delay_s))
            .collect();
        warnings.push(format!(
            "NOT robustly stable: unstable at {}",
            bad.join(", ")
        ));
    }
    if margins.phase_margin_deg < 30.0 {
        warnings.push(format!(
            "phase margin {:.1}° is below 30°",
            margins.phase_margin_deg
        ));
    }
    if margins.gain_margin_db < 6.0 {
        warnings.push(format!(
            "gain margin {:.1} dB is below 6 dB",
            margins.gain_margin_db
        ));
    }
    if kd < 0.0 {
        warnings.push(format!(
            "Kd = {kd:.4} is negative (Ki too small for this θ)"
        ));
    }
    if let Some(wc) = margins.gain_crossover_rad_s {
        if (wc - omega).abs() > 0.05 * omega {
            warnings.push(format!(
                "the implemented loop crosses over at {wc:.3} rad/s, not the designed {omega:.3} rad/s \
                 (the backward-difference derivative is not the w-plane Kd·w)"
            ));
        }
    }

    Ok(DesignReport {
        kp,
        ki,
        kd,
        crossover_rad_s: nu,
        crossover_real_rad_s: omega,
        crossover_source,
        plant_magnitude: gmag,
        plant_phase_deg,
        predicted_phase_margin_deg: predicted_pm,
        rise_time_s: m.rise_time_s,
        overshoot_pct: m.overshoot_pct,
        settling_time_s: m.settling_time_s,
        steady_state_error: m.steady_state_error,
        gain_margin_db: margins.gain_margin_db,
        phase_margin_deg: margins.phase_margin_deg,
        delay_margin_s: margins.delay_margin_s,
        loop_gain_crossover_rad_s: margins.gain_crossover_rad_s,
        loop_phase_crossover_rad_s: margins.phase_crossover_rad_s,
        closed_loop_spectral_radius: ev.radius,
        robust_worst_overshoot_pct: robust.worst_overshoot_pct,
        robust_worst_settling_time_s: robust.worst_settling_time_s,
        robust_worst_rise_time_s: robust.worst_rise_time_s,
        robust_stable: robust.stable,
        robust_grid: robust.grid,
        search,
        inputs: DesignInputs {
            plant_num: opts.plant.num.clone(),
            plant_den: opts.plant.den.clone(),
            plant_delay_s: opts.plant.delay_s,
            plant_dc_gain: Some(opts.plant.dc_gain()).filter(|g| g.is_finite()),
            rise_time_target_s: opts.rise_time_s,
            crossover_given_rad_s: opts.crossover_rad_s,
            phase_deg: opts.phase_deg,
            sample_s: opts.sample_s,
            ki_given: opts.ki,
        },
        warnings,
        large_signal: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::pid::Pid;

    fn paper() -> TransferFunction {
        TransferFunction::paper_velocity_plant(0.3)
    }

    fn tf(num: &[f64], den: &[f64], delay_s: f64) -> TransferFunction {
        TransferFunction {
            num: num.to_vec(),
            den: den.to_vec(),
            delay_s,
        }
    }

    #[test]
    fn wplane_equations_hold_at_crossover() {
        // For a chosen Ki: |D(jν₁)|·|G(jν₁)| = 1 and arg D(jν₁) = θ, with
        // D(w) = Kp + Ki/w + Kd w and G taken at the real frequency ν₁ maps to.
        let (nu, theta_deg, ki) = (2.0, -10.0, 3.0);
        let opts = DesignOptions {
            crossover_rad_s: Some(nu),
            phase_deg: theta_deg,
            ki: Some(ki),
            ..DesignOptions::default()
        };
        let r = design(&opts).unwrap();
        let dm = paper().discretize_zoh(0.05).unwrap();
        let omega = 2.0 / 0.05 * (nu * 0.05 / 2.0_f64).atan();
        assert!((r.crossover_real_rad_s - omega).abs() < 1e-12);
        let g = dm.freq_response(omega);
        let w = Complex::new(0.0, nu);
        let d = Complex::new(r.kp, 0.0) + Complex::new(r.ki, 0.0) / w + w * r.kd;
        assert!(
            (d.norm() * g.norm() - 1.0).abs() < 1e-9,
            "{}",
            d.norm() * g.norm()
        );
        assert!((d.arg().to_degrees() - theta_deg).abs() < 1e-9);
        assert_eq!(r.ki, ki);
        // The w-plane variable at ω: (2/T)(z−1)/(z+1) = jν.
        let z = Complex::from_polar(1.0, omega * 0.05);
        let wz = (z - 1.0) / (z + 1.0) * (2.0 / 0.05);
        assert!((wz - w).norm() < 1e-9);
        // The trapezoidal integrator is exactly Ki/w there.
        let integ = (z + 1.0) / (z - 1.0) * (ki * 0.05 / 2.0);
        assert!((integ - Complex::new(ki, 0.0) / w).norm() < 1e-9);
    }

    #[test]
    fn kp_is_cos_theta_over_gain_for_a_pure_gain_plant() {
        // G = 2, no delay: |G| = 2 at every frequency, so Kp = cos θ / 2 and
        // Kd = (sin θ/2 + Ki/ν)/ν.
        let (nu, theta_deg, ki) = (1.0, -5.0, 0.5);
        let opts = DesignOptions {
            plant: tf(&[2.0], &[1.0], 0.0),
            crossover_rad_s: Some(nu),
            phase_deg: theta_deg,
            ki: Some(ki),
            ..DesignOptions::default()
        };
        let th = theta_deg.to_radians();
        let (kp, kd) = wplane_gains(Complex::new(2.0, 0.0), nu, theta_deg, ki).unwrap();
        assert!((kp - th.cos() / 2.0).abs() < 1e-15);
        assert!((kd - (th.sin() / 2.0 + ki / nu) / nu).abs() < 1e-15);
        let r = design(&opts).unwrap();
        assert!((r.kp - th.cos() / 2.0).abs() < 1e-12, "{}", r.kp);
        assert!((r.plant_magnitude - 2.0).abs() < 1e-12);
        assert!((r.kd - (th.sin() / 2.0 + ki / nu) / nu).abs() < 1e-12);
    }

    #[test]
    fn p_only_on_first_order_plant_matches_hand_calculation() {
        // G(s) = 1/(s+1), T = 0.1: G(z) = (1−p)/(z−p), p = e^{−0.1}. With
        // Kp = k the closed-loop pole is p − k(1−p) and
        // y[n] = k/(1+k) (1 − pc^n); steady-state error 1/(1+k).
        let (k, t): (f64, f64) = (2.0, 0.1);
        let plant = tf(&[1.0], &[1.0, 1.0], 0.0);
        let gains = PidGains::new(k, 0.0, 0.0);
        let p = (-t).exp();
        let pc = p - k * (1.0 - p);
        let y = closed_loop_step(&plant, &gains, t, 20.0).unwrap();
        assert_eq!(y.len(), 201);
        for (n, yn) in y.iter().enumerate() {
            let want = k / (1.0 + k) * (1.0 - pc.powi(n as i32));
            assert!((yn - want).abs() < 1e-12, "n={n}: {yn} vs {want}");
        }
        let rho = closed_loop_spectral_radius(&plant, &gains, t).unwrap();
        assert!((rho - pc.abs()).abs() < 1e-9, "{rho} vs {}", pc.abs());
        let m = step_metrics(&y, t, 0.0, 1.0);
        assert!((m.steady_state_error - 1.0 / (1.0 + k)).abs() < 1e-9);
        assert_eq!(m.overshoot_pct, 0.0);
    }

    #[test]
    fn integrator_plant_margins_and_step() {
        // G(s) = 1/s, T = 0.1 → G(z) = T/(z−1). P gain k = 5:
        // closed-loop pole 1 − kT = 0.5, y[n] = 1 − 0.5^n.
        // |L| = kT/(2 sin(ωT/2)), arg L = −90° − ωT/2:
        //   crossover sin(ωcT/2) = kT/2 = 0.25, PM = 90° − asin(0.25),
        //   phase crossover at Nyquist, GM = −20 log10(kT/2) = 12.04 dB.
        let (k, t) = (5.0, 0.1);
        let plant = tf(&[1.0], &[1.0, 0.0], 0.0);
        let gains = PidGains::new(k, 0.0, 0.0);
        let y = closed_loop_step(&plant, &gains, t, 2.0).unwrap();
        for (n, yn) in y.iter().enumerate() {
            assert!((yn - (1.0 - 0.5f64.powi(n as i32))).abs() < 1e-12);
        }
        let m = loop_margins(&plant, &gains, t).unwrap();
        let wc = 2.0 / t * 0.25f64.asin();
        let pm = 90.0 - 0.25f64.asin().to_degrees();
        assert!((m.gain_crossover_rad_s.unwrap() - wc).abs() < 1e-9);
        assert!(
            (m.phase_margin_deg - pm).abs() < 1e-8,
            "{}",
            m.phase_margin_deg
        );
        assert!((m.gain_margin_db - (-20.0 * 0.25f64.log10())).abs() < 1e-9);
        assert!((m.phase_crossover_rad_s.unwrap() - PI / t).abs() < 1e-9);
        assert!((m.delay_margin_s - pm.to_radians() / wc).abs() < 1e-9);
    }

    #[test]
    fn pure_delay_margins() {
        // G = e^{−0.2 s} at T = 0.05 is z^{−4}; with P gain k < 1 |L| = k
        // everywhere (no gain crossover: infinite PM and delay margin) and the
        // phase reaches −180° at ω·0.2 = π, so GM = −20 log10 k.
        let k = 0.5;
        let plant = tf(&[1.0], &[1.0], 0.2);
        let gains = PidGains::new(k, 0.0, 0.0);
        let m = loop_margins(&plant, &gains, 0.05).unwrap();
        assert!((m.gain_margin_db - (-20.0 * k.log10())).abs() < 1e-9);
        assert!((m.phase_crossover_rad_s.unwrap() - PI / 0.2).abs() < 1e-9);
        assert!(m.phase_margin_deg.is_infinite());
        assert!(m.delay_margin_s.is_infinite());
        assert_eq!(m.gain_crossover_rad_s, None);
        // Infinite margins serialise as null.
        let v = serde_json::to_value(m).unwrap();
        assert!(v["phase_margin_deg"].is_null());
        assert!(v["delay_margin_s"].is_null());
        assert!((v["gain_margin_db"].as_f64().unwrap() - 6.0206).abs() < 1e-4);
        // y[n] = k (1 − y[n−4]) from rest: stable, poles |z| = k^{1/4}.
        let rho = closed_loop_spectral_radius(&plant, &gains, 0.05).unwrap();
        assert!((rho - k.powf(0.25)).abs() < 1e-6, "{rho}");
        let y = closed_loop_step(&plant, &gains, 0.05, 0.5).unwrap();
        assert_eq!(&y[..6], &[0.0, 0.0, 0.0, 0.0, 0.5, 0.5]);
    }

    #[test]
    fn loop_model_matches_pid_and_discrete_model() {
        // The closed-loop state-space must reproduce the crate's own Pid and
        // DiscreteModel in feedback (strictly proper plant, fractional delay,
        // filtered derivative).
        let mut plant = paper();
        plant.delay_s = 0.325;
        let gains = PidGains::new(9.0, 4.0, 0.4).with_d_filter(0.02);
        let y = closed_loop_step(&plant, &gains, 0.05, 10.0).unwrap();
        let mut dm = plant.discretize_zoh(0.05).unwrap();
        let mut pid = Pid::new(gains);
        let mut yk = dm.output();
        for (k, want) in y.iter().enumerate() {
            assert!((yk - want).abs() < 1e-9, "k={k}: {yk} vs {want}");
            let u = pid.step(1.0 - yk, 0.05);
            yk = dm.step(u);
        }
    }

    #[test]
    fn discrete_pid_frequency_response_is_the_papers_dz() {
        let g = PidGains::new(2.0, 3.0, 0.1);
        let t = 0.05;
        let w = 4.0;
        let z = Complex::from_polar(1.0, w * t);
        let want = Complex::new(2.0, 0.0)
            + (z + 1.0) / (z - 1.0) * (3.0 * t / 2.0)
            + (z - 1.0) / (z * t) * 0.1;
        assert!((pid_freq_response(&g, t, w) - want).norm() < 1e-12);
    }

    #[test]
    fn robust_sweep_flags_high_gain() {
        // Kp = 25 with the paper plant: stable nominally, but the gain margin
        // (≈ 2.9 dB at Kp ≈ 20.6) is gone at K×1.3.
        let gains = PidGains::new(25.0, 5.0, 0.0);
        assert!(closed_loop_spectral_radius(&paper(), &gains, 0.05).unwrap() < 1.0);
        let r = robust_sweep(&paper(), &gains, 0.05).unwrap();
        assert!(!r.stable);
        assert_eq!(r.grid.len(), 25);
        assert_eq!(r.worst_settling_time_s, None);
        let worst = r
            .grid
            .iter()
            .find(|p| p.gain_factor == 1.3 && p.delay_s == 0.4)
            .unwrap();
        assert!(!worst.stable && worst.spectral_radius > 1.0);
        // A modest gain is robustly stable.
        let ok = robust_sweep(&paper(), &PidGains::new(5.0, 2.0, 0.0), 0.05).unwrap();
        assert!(ok.stable);
        assert!(ok.worst_settling_time_s.is_some());
    }

    #[test]
    fn unstable_design_is_an_error_not_a_panic() {
        let opts = DesignOptions {
            crossover_rad_s: Some(6.0),
            phase_deg: -5.0,
            ki: Some(10.0),
            ..DesignOptions::default()
        };
        assert!(matches!(design(&opts), Err(DesignError::Unstable { .. })));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let base = DesignOptions {
            crossover_rad_s: Some(2.0),
            ki: Some(5.0),
            ..DesignOptions::default()
        };
        let with = |f: &dyn Fn(&mut DesignOptions)| {
            let mut o = base.clone();
            f(&mut o);
            design(&o)
        };
        assert!(matches!(
            with(&|o| o.rise_time_s = 0.0),
            Err(DesignError::BadRiseTime(_))
        ));
        assert!(matches!(
            with(&|o| o.rise_time_s = -1.0),
            Err(DesignError::BadRiseTime(_))
        ));
        assert!(matches!(
            with(&|o| o.rise_time_s = f64::NAN),
            Err(DesignError::BadRiseTime(_))
        ));
        assert!(matches!(
            with(&|o| o.sample_s = 0.0),
            Err(DesignError::BadSampleTime(_))
        ));
        assert!(matches!(
            with(&|o| o.sample_s = f64::INFINITY),
            Err(DesignError::BadSampleTime(_))
        ));
        assert!(matches!(
            with(&|o| o.crossover_rad_s = Some(-1.0)),
            Err(DesignError::BadCrossover(_))
        ));
        assert!(matches!(
            with(&|o| o.crossover_rad_s = Some(f64::NAN)),
            Err(DesignError::BadCrossover(_))
        ));
        assert!(matches!(
            with(&|o| o.phase_deg = 90.0),
            Err(DesignError::BadPhase(_))
        ));
        assert!(matches!(
            with(&|o| o.phase_deg = f64::NAN),
            Err(DesignError::BadPhase(_))
        ));
        assert!(matches!(
            with(&|o| o.ki = Some(-1.0)),
            Err(DesignError::BadKi(_))
        ));
        assert!(matches!(
            with(&|o| o.ki = Some(f64::INFINITY)),
            Err(DesignError::BadKi(_))
        ));
        // |G| = 0.
        assert!(matches!(
            with(&|o| o.plant = tf(&[0.0], &[1.0, 1.0], 0.0)),
            Err(DesignError::PlantGain { .. })
        ));
        // Broken plants.
        assert!(matches!(
            with(&|o| o.plant = tf(&[1.0], &[0.0], 0.0)),
            Err(DesignError::Plant(_))
        ));
        assert!(matches!(
            with(&|o| o.plant = tf(&[1.0, 0.0, 0.0], &[1.0, 1.0], 0.0)),
            Err(DesignError::Plant(_))
        ));
        assert!(matches!(
            with(&|o| o.plant = tf(&[1.0], &[1.0, 1.0], -0.1)),
            Err(DesignError::Plant(_))
        ));
        assert!(matches!(
            with(&|o| o.plant = tf(&[f64::NAN], &[1.0, 1.0], 0.0)),
            Err(DesignError::Plant(_))
        ));
        assert!(matches!(
            with(&|o| o.sample_s = 1e-5),
            Err(DesignError::TooLarge { .. })
        ));
        // Searching with an impossible plant does not panic either.
        let o = DesignOptions {
            plant: tf(&[0.0], &[1.0, 1.0], 0.0),
            ..DesignOptions::default()
        };
        assert!(design(&o).is_err());
        // closed_loop_step.
        let g = PidGains::new(1.0, 1.0, 0.0);
        assert!(matches!(
            closed_loop_step(&paper(), &g, 0.0, 1.0),
            Err(DesignError::BadSampleTime(_))
        ));
        assert!(matches!(
            closed_loop_step(&paper(), &g, 0.05, 0.0),
            Err(DesignError::BadDuration(_))
        ));
        assert!(matches!(
            closed_loop_step(&paper(), &g, 0.05, f64::NAN),
            Err(DesignError::BadDuration(_))
        ));
        assert!(matches!(
            closed_loop_step(&paper(), &g, 1e-9, 1e6),
            Err(DesignError::BadDuration(_))
        ));
        let bad = PidGains::new(f64::NAN, 1.0, 0.0);
        assert!(matches!(
            closed_loop_step(&paper(), &bad, 0.05, 1.0),
            Err(DesignError::BadGains { .. })
        ));
        // Algebraic loop: G = −1 without delay and Kp = 1 gives 1 + D·G = 0.
        let alg = closed_loop_step(
            &tf(&[-1.0], &[1.0], 0.0),
            &PidGains::new(1.0, 0.0, 0.0),
            0.05,
            1.0,
        );
        assert!(matches!(alg, Err(DesignError::AlgebraicLoop)));
    }

    fn meets_shipped_criteria(rise: Option<f64>, os: f64, robust: bool) -> bool {
        rise.is_some_and(|r| r <= 0.5) && os < 10.0 && robust
    }

    #[test]
    fn defaults_reproduce_shipped_gains_and_meet_the_criteria() {
        let r = design(&DesignOptions::default()).unwrap();
        let (kp, ki, kd) = DEFAULT_VEL_GAINS;
        // Rounded to 3 significant digits.
        assert!((r.kp - kp).abs() <= 0.005 * kp, "kp {}", r.kp);
        assert!((r.ki - ki).abs() <= 0.005 * ki, "ki {}", r.ki);
        assert!((r.kd - kd).abs() <= 0.005 * kd, "kd {}", r.kd);
        assert!(
            meets_shipped_criteria(r.rise_time_s, r.overshoot_pct, r.robust_stable),
            "{}",
            r.to_text()
        );
        assert!(r.warnings.is_empty(), "{:?}", r.warnings);
        // The rounded constants themselves meet the criteria too.
        let g = PidGains::new(kp, ki, kd);
        let y = closed_loop_step(&paper(), &g, 0.05, STEP_DURATION_S).unwrap();
        let m = step_metrics(&y, 0.05, 0.0, 1.0);
        let rob = robust_sweep(&paper(), &g, 0.05).unwrap();
        assert!(meets_shipped_criteria(
            m.rise_time_s,
            m.overshoot_pct,
            rob.stable
        ));
        assert!(m.steady_state_error.abs() < 1e-3);
        // JSON carries the agreed keys, with finite numbers or null.
        let v = serde_json::to_value(&r).unwrap();
        for key in [
            "kp",
            "ki",
            "kd",
            "crossover_rad_s",
            "rise_time_s",
            "overshoot_pct",
            "settling_time_s",
            "steady_state_error",
            "gain_margin_db",
            "phase_margin_deg",
            "delay_margin_s",
            "robust_worst_overshoot_pct",
            "robust_worst_settling_time_s",
            "robust_stable",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        assert!(v["gain_margin_db"].as_f64().unwrap() > 6.0);
        assert!(v["phase_margin_deg"].as_f64().unwrap() > 45.0);
        assert!(v["robust_stable"].as_bool().unwrap());
    }

    #[test]
    fn paper_literal_choice_is_reported_honestly() {
        let r = design(&DesignOptions::paper_literal()).unwrap();
        assert!((r.crossover_rad_s - 3.6).abs() < 1e-12);
        assert!(r.overshoot_pct > 10.0, "{}", r.overshoot_pct);
        assert!(!r.robust_stable);
        assert!(r.warnings.iter().any(|w| w.contains("paper's literal")));
        assert!(r.warnings.iter().any(|w| w.contains("NOT robustly stable")));
        let text = r.to_text();
        assert!(text.contains("overshoot"));
        assert!(text.contains("NO"));
    }
}
