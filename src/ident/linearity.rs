//! The paper's linearity check (Fig. "Linearity validation using Fourier
//! analysis"): drive the motor with sines of rising amplitude, take the
//! spectrum of each speed response and see how much of the response's power
//! stays at the excitation frequency. A linear plant answers a sine with a
//! sine of the same frequency; a static nonlinearity (the motor's dead zone
//! below, its saturation above) moves power into the harmonics 2f, 3f, ….
//!
//! # Method
//! For each log:
//! 1. the excitation frequency `f` is the log's `frequency_hz` metadata, or
//!    else the largest peak of the input voltage's spectrum;
//! 2. the start-up transient is skipped (`settle_s`, default 2 periods after
//!    the input first changes) and the analysis window is the last whole
//!    number `M` of periods, so that the fundamental and its harmonics fall
//!    on DFT bins `M, 2M, 3M, …` (no leakage for a whole number of samples
//!    per period);
//! 3. the mean is removed and the speed is transformed (`rustfft`); the
//!    one-sided power spectrum is `P_k = 2|X_k|²/N²` (a sine of amplitude a
//!    shows as a²/2);
//! 4. `P₁` is the power at `f` (bin `M`, plus its neighbours `M ± 1` to
//!    absorb a slightly fractional period), `P_h` the power at the harmonics
//!    2f … `harmonics`·f the same way, `P_ac` all non-DC power;
//! 5. measurement noise puts power in every bin: the noise floor (median
//!    power of the bins off the harmonic lines) times the number of bins the
//!    harmonic lines sum is subtracted from `P_h`.
//!
//! # Criterion
//! The response counts as **linear** when the harmonic distortion
//! `P_h / (P₁ + P_h)` stays below `threshold_pct` (default 0.01 %, i.e. the
//! harmonics are 40 dB below the fundamental) — stricter than the paper's
//! reading ("the excitation frequency has the maximum power"), which is also
//! reported (`fundamental_is_max`). The largest linear amplitude is the
//! largest tested one that passes with all smaller ones; where the next
//! amplitude fails, the crossing of the threshold is interpolated
//! (log-distortion, linear in the amplitude) for an estimate of the limit.
//!
//! Amplitudes are expressed as the **peak increment above the operating
//! point** (`max u − u₀`, with `u₀` the log's first voltage), as in the
//! paper's "a 10 V increment about the nominal operating voltage"; the
//! lowest excursion below it is reported as well.

use super::log::ExperimentLog;
use super::IdentError;
use rustfft::{num_complex::Complex, FftPlanner};
use serde::Serialize;

/// Options of the analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearityOptions {
    /// Harmonic-distortion threshold (% of the periodic power).
    pub threshold_pct: f64,
    /// Highest harmonic counted (limited by the Nyquist frequency).
    pub harmonics: usize,
    /// Transient skipped after the input first changes (s); `None`: 2 periods.
    pub settle_s: Option<f64>,
}

impl Default for LinearityOptions {
    fn default() -> Self {
        LinearityOptions {
            threshold_pct: 0.01,
            harmonics: 10,
            settle_s: None,
        }
    }
}

/// The analysis of one sine log.
#[derive(Debug, Clone, Serialize)]
pub struct SineAnalysis {
    pub source: String,
    pub frequency_hz: f64,
    /// Operating-point voltage (the log's first voltage).
    pub operating_point_v: f64,
    /// Highest voltage above the operating point (V).
    pub peak_increment_v: f64,
    /// Lowest voltage relative to the operating point (V, ≤ 0 when it dips below).
    pub trough_increment_v: f64,
    /// Sine amplitude of the input (half its peak-to-peak, V).
    pub input_amplitude_v: f64,
    /// Amplitude of the speed's fundamental (m/s).
    pub fundamental_amplitude_mps: f64,
    /// `P₁ / P_ac` (%): the share of all AC power at the excitation frequency.
    pub fundamental_share_pct: f64,
    /// `P_h / (P₁ + P_h)` (%): harmonic distortion, the noise floor's share
    /// of the harmonic lines removed.
    pub harmonic_pct: f64,
    /// The same before removing the noise floor.
    pub harmonic_raw_pct: f64,
    /// What the noise floor contributes to the harmonic lines, relative to `P₁` (%).
    pub noise_floor_pct: f64,
    /// Power of each harmonic relative to the fundamental, h = 2…
    pub harmonic_rel: Vec<f64>,
    /// The excitation frequency holds the largest spectral line (the paper's reading).
    pub fundamental_is_max: bool,
    pub linear: bool,
    pub periods: usize,
    pub window_samples: usize,
    /// One-sided power spectrum (Hz, (m/s)²).
    #[serde(skip)]
    pub spectrum: Vec<(f64, f64)>,
}

/// The result over all logs.
#[derive(Debug, Clone, Serialize)]
pub struct LinearityReport {
    pub criterion: String,
    pub threshold_pct: f64,
    /// Sorted by peak increment.
    pub results: Vec<SineAnalysis>,
    /// Largest tested peak increment that is linear, with all smaller ones (V).
    pub largest_linear_increment_v: Option<f64>,
    /// Threshold crossing interpolated between the last linear and the first
    /// non-linear amplitude (V); `None` if every amplitude passes or the first fails.
    pub estimated_limit_v: Option<f64>,
    pub warnings: Vec<String>,
}

impl LinearityReport {
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!("criterion: {}\n", self.criterion));
        s.push_str(
            "  peak +V   trough   f (Hz)  fund. amp   P1/Pac %   harmonics %  max at f  linear  log\n",
        );
        for r in &self.results {
            s.push_str(&format!(
                "  {:7.2}  {:7.2}  {:7.4}  {:8.4}  {:9.3}   {:11.5}  {:8}  {:6}  {}\n",
                r.peak_increment_v,
                r.trough_increment_v,
                r.frequency_hz,
                r.fundamental_amplitude_mps,
                r.fundamental_share_pct,
                r.harmonic_pct,
                if r.fundamental_is_max { "yes" } else { "NO" },
                if r.linear { "yes" } else { "NO" },
                r.source
            ));
        }
        match self.largest_linear_increment_v {
            Some(v) => s.push_str(&format!(
                "largest linear amplitude: +{v:.2} V above the operating point (tested)\n"
            )),
            None => {
                s.push_str("largest linear amplitude: none of the tested amplitudes is linear\n")
            }
        }
        if let Some(v) = self.estimated_limit_v {
            s.push_str(&format!(
                "estimated linear limit:   +{v:.2} V (threshold crossing, interpolated)\n"
            ));
        }
        for w in &self.warnings {
            s.push_str(&format!("  ! {w}\n"));
        }
        s
    }
}

/// Criterion text, with the threshold filled in.
pub fn criterion(threshold_pct: f64) -> String {
    format!(
        "linear when the harmonics (2f…, noise floor removed) carry at most {threshold_pct} % of \
         the periodic speed power P_h/(P1+P_h), over a whole number of periods after the transient"
    )
}

/// One-sided power spectrum `(Hz, power)` of `x` (mean removed).
pub fn power_spectrum(x: &[f64], sample_s: f64) -> Vec<(f64, f64)> {
    let n = x.len();
    if n < 2 {
        return Vec::new();
    }
    let mean = x.iter().sum::<f64>() / n as f64;
    let mut buf: Vec<Complex<f64>> = x.iter().map(|v| Complex::new(v - mean, 0.0)).collect();
    let mut planner = FftPlanner::<f64>::new();
    planner.plan_fft_forward(n).process(&mut buf);
    let nn = (n * n) as f64;
    (0..=n / 2)
        .map(|k| {
            let mut p = buf[k].norm_sqr() / nn;
            // Fold the negative frequencies in, except at DC and Nyquist.
            if k != 0 && !(n % 2 == 0 && k == n / 2) {
                p *= 2.0;
            }
            (k as f64 / (n as f64 * sample_s), p)
        })
        .collect()
}

/// Analyse one sine-response log.
pub fn analyse_sine(
    log: &ExperimentLog,
    source: &str,
    opts: &LinearityOptions,
) -> Result<SineAnalysis, IdentError> {
    let t = log.sample_s()?;
    let u = log.voltages();
    let y = log.speeds();
    let u0 = u[0];
    let first = u
        .iter()
        .position(|v| (v - u0).abs() > 1e-9)
        .ok_or_else(|| IdentError::Log(format!("{source}: the input never changes")))?;
    let f = match log.meta_f64("frequency_hz") {
        Some(f) if f > 0.0 => f,
        _ => {
            let spec = power_spectrum(&u[first..], t);
            spec.iter()
                .skip(1)
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map(|p| p.0)
                .filter(|f| *f > 0.0)
                .ok_or_else(|| {
                    IdentError::Log(format!("{source}: cannot find the excitation frequency"))
                })?
        }
    };
    if f >= 0.5 / t {
        return Err(IdentError::Log(format!(
            "{source}: excitation frequency {f} Hz is above the Nyquist frequency {} Hz",
            0.5 / t
        )));
    }
    let period_samples = 1.0 / (f * t);
    let settle = opts.settle_s.unwrap_or(2.0 / f);
    if !(settle.is_finite() && settle >= 0.0) {
        return Err(IdentError::Invalid("settle time must be ≥ 0".into()));
    }
    let start = first + (settle / t).round() as usize;
    let avail = y.len().saturating_sub(start);
    let periods = (avail as f64 / period_samples).floor() as usize;
    if periods < 2 {
        return Err(IdentError::Log(format!(
            "{source}: only {avail} samples after the {settle:.1} s transient: at least 2 periods of {:.2} s are needed",
            1.0 / f
        )));
    }
    let n = (periods as f64 * period_samples).round() as usize;
    let win_y = &y[y.len() - n..];
    let win_u = &u[u.len() - n..];
    let spectrum = power_spectrum(win_y, t);
    let bin = periods; // fundamental's bin
    let line = |k: usize| -> f64 {
        let lo = k.saturating_sub(1).max(1);
        let hi = (k + 1).min(spectrum.len() - 1);
        (lo..=hi).map(|i| spectrum[i].1).sum()
    };
    let p1 = line(bin);
    let hmax = opts.harmonics.max(2);
    let mut harmonic_rel = Vec::new();
    let mut ph = 0.0;
    for h in 2..=hmax {
        let k = h * bin;
        if k + 1 >= spectrum.len() {
            break;
        }
        let p = line(k);
        ph += p;
        harmonic_rel.push(if p1 > 0.0 { p / p1 } else { f64::NAN });
    }
    // Noise floor: the median power of the bins that are neither DC nor a
    // harmonic line, expected in each of the bins the harmonic lines add up.
    let mut counted = 0usize;
    for h in 2..=hmax {
        let k = h * bin;
        if k + 1 >= spectrum.len() {
            break;
        }
        let lo = k.saturating_sub(1).max(1);
        counted += (k + 1).min(spectrum.len() - 1) + 1 - lo;
    }
    let mut floor_bins: Vec<f64> = spectrum
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(k, _)| {
            let r = k % bin;
            !(r <= 1 || r + 1 == bin)
        })
        .map(|(_, p)| p.1)
        .collect();
    floor_bins.sort_by(f64::total_cmp);
    let floor = floor_bins.get(floor_bins.len() / 2).copied().unwrap_or(0.0);
    let noise_h = floor * counted as f64;
    let ph_raw = ph;
    let ph = (ph_raw - noise_h).max(0.0);
    let pac: f64 = spectrum.iter().skip(1).map(|p| p.1).sum();
    let peak_bin = spectrum
        .iter()
        .enumerate()
        .skip(1)
        .max_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
        .map(|(k, _)| k)
        .unwrap_or(0);
    let umax = win_u.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let umin = win_u.iter().copied().fold(f64::INFINITY, f64::min);
    let harmonic_pct = if p1 + ph > 0.0 {
        100.0 * ph / (p1 + ph)
    } else {
        f64::NAN
    };
    let noise_floor_pct = if p1 > 0.0 {
        100.0 * noise_h / p1
    } else {
        f64::NAN
    };
    Ok(SineAnalysis {
        source: source.to_string(),
        frequency_hz: f,
        operating_point_v: u0,
        peak_increment_v: umax - u0,
        trough_increment_v: umin - u0,
        input_amplitude_v: 0.5 * (umax - umin),
        fundamental_amplitude_mps: (2.0 * p1).sqrt(),
        fundamental_share_pct: if pac > 0.0 {
            100.0 * p1 / pac
        } else {
            f64::NAN
        },
        harmonic_pct,
        harmonic_raw_pct: if p1 + ph_raw > 0.0 {
            100.0 * ph_raw / (p1 + ph_raw)
        } else {
            f64::NAN
        },
        noise_floor_pct,
        harmonic_rel,
        fundamental_is_max: peak_bin.abs_diff(bin) <= 1,
        linear: harmonic_pct.is_finite() && harmonic_pct <= opts.threshold_pct,
        periods,
        window_samples: n,
        spectrum,
    })
}

/// Analyse several sine logs (e.g. one per amplitude) and find the linear limit.
pub fn analyse(
    logs: &[(String, ExperimentLog)],
    opts: &LinearityOptions,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<LinearityReport, IdentError> {
    if !(opts.threshold_pct.is_finite() && opts.threshold_pct > 0.0 && opts.threshold_pct < 100.0) {
        return Err(IdentError::Invalid(format!(
            "threshold must be in (0, 100) %, got {}",
            opts.threshold_pct
        )));
    }
    if logs.is_empty() {
        return Err(IdentError::Invalid("no logs given".into()));
    }
    let mut results = Vec::with_capacity(logs.len());
    for (i, (name, log)) in logs.iter().enumerate() {
        results.push(analyse_sine(log, name, opts)?);
        progress(i + 1, logs.len());
    }
    results.sort_by(|a, b| a.peak_increment_v.total_cmp(&b.peak_increment_v));
    let mut warnings = Vec::new();
    let f0 = results[0].frequency_hz;
    if results
        .iter()
        .any(|r| (r.frequency_hz - f0).abs() > 1e-6 * f0)
    {
        warnings.push("the logs use different excitation frequencies".into());
    }
    let first_fail = results.iter().position(|r| !r.linear);
    let (largest, estimate) = match first_fail {
        None => {
            warnings.push(
                "every amplitude is linear: the limit lies above the largest one tested".into(),
            );
            (results.last().map(|r| r.peak_increment_v), None)
        }
        Some(0) => (None, None),
        Some(k) => {
            let (a, b) = (&results[k - 1], &results[k]);
            let lt = opts.threshold_pct.ln();
            let (la, lb) = (
                a.harmonic_pct.max(1e-12).ln(),
                b.harmonic_pct.max(1e-12).ln(),
            );
            let est = if lb > la {
                a.peak_increment_v
                    + (b.peak_increment_v - a.peak_increment_v)
                        * ((lt - la) / (lb - la)).clamp(0.0, 1.0)
            } else {
                b.peak_increment_v
            };
            (Some(a.peak_increment_v), Some(est))
        }
    };
    if let Some(k) = first_fail {
        if results[k..].iter().any(|r| r.linear) {
            warnings.push(
                "a larger amplitude passes again after a failing one: the limit is taken below the first failure".into(),
            );
        }
    }
    Ok(LinearityReport {
        criterion: criterion(opts.threshold_pct),
        threshold_pct: opts.threshold_pct,
        results,
        largest_linear_increment_v: largest,
        estimated_limit_v: estimate,
        warnings,
    })
}

/// The spectrum figure: one stem series per amplitude (log power), up to
/// `harmonics + 1` times the excitation frequency.
pub fn spectrum_panels(report: &LinearityReport, harmonics: usize) -> Vec<super::plot::Panel> {
    use super::plot::{Panel, Series};
    let mut panels = Vec::new();
    for (i, r) in report.results.iter().enumerate() {
        let fmax = r.frequency_hz * (harmonics as f64 + 1.0);
        let pts: Vec<(f64, f64)> = r
            .spectrum
            .iter()
            .skip(1)
            .filter(|p| p.0 <= fmax)
            .copied()
            .collect();
        panels.push(Panel {
            title: format!(
                "+{:.1} V peak above the operating point: {:.2} % of the power at {} Hz, harmonics {:.4} % ({})",
                r.peak_increment_v,
                r.fundamental_share_pct,
                r.frequency_hz,
                r.harmonic_pct,
                if r.linear { "linear" } else { "NOT linear" }
            ),
            y_label: "power (m/s)²".into(),
            series: vec![Series {
                label: format!("+{:.1} V", r.peak_increment_v),
                points: pts,
                color: if r.linear { 1 } else { 0 },
                stems: true,
            }],
            log_y: true,
            ..Default::default()
        });
        let _ = i;
    }
    panels
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::experiment::{run_experiment, Excitation, ExperimentOptions};

    #[test]
    fn spectrum_of_a_sine_and_its_harmonic() {
        // 0.125 Hz, amplitude 2, plus 0.375 Hz, amplitude 0.2, 8 periods at 20 Hz.
        let t = 0.05;
        let x: Vec<f64> = (0..1280)
            .map(|k| {
                let tt = k as f64 * t;
                1.0 + 2.0 * (std::f64::consts::TAU * 0.125 * tt).sin()
                    + 0.2 * (std::f64::consts::TAU * 0.375 * tt).cos()
            })
            .collect();
        let s = power_spectrum(&x, t);
        assert!((s[8].0 - 0.125).abs() < 1e-12);
        assert!((s[8].1 - 2.0).abs() < 1e-9, "a²/2 = 2, got {}", s[8].1);
        assert!((s[24].1 - 0.02).abs() < 1e-9);
        assert!(s[0].1 < 1e-20, "mean removed");
        let others: f64 = s
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != 8 && *k != 24)
            .map(|(_, p)| p.1)
            .sum();
        assert!(others < 1e-20);
    }

    fn sine_log(peak_v: f64, seed: u64) -> ExperimentLog {
        // Sweeps V₀ … V₀ + peak: amplitude peak/2 centred peak/2 above.
        run_experiment(&ExperimentOptions {
            excitation: Excitation::Sine,
            amplitude_v: peak_v / 2.0,
            offset_v: peak_v / 2.0,
            frequency_hz: 0.125,
            duration_s: 2.0 + 16.0 + 64.0,
            noise_mps: 0.01,
            seed,
            ..Default::default()
        })
        .unwrap()
    }

    #[test]
    fn finds_the_simulated_motor_linear_limit() {
        // The simulated map is linear from 11 V to 21 V (+10 V), then saturates.
        let logs: Vec<(String, ExperimentLog)> = [4.0, 8.0, 9.0, 10.0, 11.0, 12.0, 14.0, 18.0]
            .iter()
            .enumerate()
            .map(|(i, p)| (format!("+{p} V"), sine_log(*p, i as u64 + 1)))
            .collect();
        let r = analyse(&logs, &LinearityOptions::default(), &mut |_, _| {}).unwrap();
        let text = r.to_text();
        // Its knee has a continuous slope (tanh), so the distortion becomes
        // measurable only past it: the criterion puts the limit 0–3 V above.
        let largest = r.largest_linear_increment_v.unwrap();
        assert!((10.0..=12.5).contains(&largest), "{text}");
        let est = r.estimated_limit_v.unwrap();
        assert!((10.0..=13.0).contains(&est), "{text}");
        assert!(r
            .results
            .iter()
            .filter(|a| a.peak_increment_v <= 10.0)
            .all(|a| a.linear));
        // Inside the linear range the response is a clean sine…
        assert!(r.results[0].harmonic_pct < 0.01, "{text}");
        assert!(r.results[0].fundamental_share_pct > 99.0, "{text}");
        // …and the fundamental always holds the largest line (the paper's reading).
        assert!(r.results.iter().all(|a| a.fundamental_is_max), "{text}");
        assert!(!r.results.last().unwrap().linear);
    }

    #[test]
    fn a_dip_into_the_dead_zone_is_non_linear() {
        // ±5 V around 11 V: the motor stops below 7.67 V.
        let log = run_experiment(&ExperimentOptions {
            excitation: Excitation::Sine,
            amplitude_v: 5.0,
            duration_s: 50.0,
            ..Default::default()
        })
        .unwrap();
        let a = analyse_sine(&log, "dip", &LinearityOptions::default()).unwrap();
        assert!(
            !a.linear && a.harmonic_pct > 0.1,
            "{:?}",
            (a.harmonic_pct, a.trough_increment_v)
        );
        assert!((a.trough_increment_v + 5.0).abs() < 0.01);
    }

    #[test]
    fn bad_inputs() {
        let flat = ExperimentLog::parse("time_s,voltage_v,speed_mps\n0,1,1\n0.05,1,1\n").unwrap();
        assert!(analyse_sine(&flat, "flat", &LinearityOptions::default()).is_err());
        let short = run_experiment(&ExperimentOptions {
            excitation: Excitation::Sine,
            duration_s: 10.0,
            ..Default::default()
        })
        .unwrap();
        assert!(analyse_sine(&short, "short", &LinearityOptions::default()).is_err());
        let bad = LinearityOptions {
            threshold_pct: 0.0,
            ..Default::default()
        };
        assert!(analyse(&[("x".into(), short)], &bad, &mut |_, _| {}).is_err());
        assert!(analyse(&[], &LinearityOptions::default(), &mut |_, _| {}).is_err());
    }
}
