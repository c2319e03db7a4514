//! Step-response metrics, computed the same way for the design tool's
//! discrete closed-loop prediction and for measured simulator runs.

use serde::Serialize;

/// Classic step metrics of a response that goes from `initial` to `target`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepMetrics {
    /// 10–90 % rise time (s); `None` if the response never reached 90 %.
    pub rise_time_s: Option<f64>,
    /// Peak overshoot beyond the final value, in % of the step size (≥ 0).
    pub overshoot_pct: f64,
    /// Time after the step until the response stays within 2 % of the step
    /// size around the target (s); `None` if it never settles in the record.
    pub settling_time_s: Option<f64>,
    /// `target − final value` at the end of the record (same unit as the signal).
    pub steady_state_error: f64,
}

/// The band `StepMetrics::settling_time_s` is measured in (fraction of
/// the step size).
pub const SETTLING_BAND: f64 = 0.02;

/// Time after the step until `y` (sampled every `dt_s` from the step
/// instant) stays within `band` of the step size around `target`; `None`
/// if it never does within the record.
pub fn settling_time_within(
    y: &[f64],
    dt_s: f64,
    initial: f64,
    target: f64,
    band: f64,
) -> Option<f64> {
    let size = target - initial;
    if size == 0.0 || !size.is_finite() {
        return None;
    }
    match y
        .iter()
        .rposition(|v| ((v - initial) / size - 1.0).abs() > band)
    {
        None => Some(0.0),
        Some(k) if k + 1 < y.len() => Some((k + 1) as f64 * dt_s),
        Some(_) => None,
    }
}

/// Metrics of samples `y` taken every `dt_s` starting at the step instant.
/// The final value is taken as the mean of the last 5 % of the record.
pub fn step_metrics(y: &[f64], dt_s: f64, initial: f64, target: f64) -> StepMetrics {
    let size = target - initial;
    if y.is_empty() || size == 0.0 || !size.is_finite() {
        return StepMetrics {
            rise_time_s: None,
            overshoot_pct: 0.0,
            settling_time_s: None,
            steady_state_error: y.last().map(|v| target - v).unwrap_or(0.0),
        };
    }
    // Normalised response: 0 at the initial value, 1 at the target.
    let norm = |v: f64| (v - initial) / size;
    let tail = (y.len() / 20).max(1);
    let final_value = y[y.len() - tail..].iter().sum::<f64>() / tail as f64;
    let crossing = |level: f64| -> Option<f64> {
        let mut prev: Option<(usize, f64)> = None;
        for (k, v) in y.iter().enumerate() {
            let n = norm(*v);
            if n >= level {
                return Some(match prev {
                    // Linear interpolation between samples for sub-sample accuracy.
                    Some((kp, np)) if n > np => (kp as f64 + (level - np) / (n - np)) * dt_s,
                    _ => k as f64 * dt_s,
                });
            }
            prev = Some((k, n));
        }
        None
    };
    let rise_time_s = match (crossing(0.1), crossing(0.9)) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    let peak = y.iter().map(|v| norm(*v)).fold(f64::NEG_INFINITY, f64::max);
    let overshoot_pct = ((peak - 1.0) * 100.0).max(0.0);
    let settling_time_s = settling_time_within(y, dt_s, initial, target, SETTLING_BAND);
    StepMetrics {
        rise_time_s,
        overshoot_pct,
        settling_time_s,
        steady_state_error: target - final_value,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_lag() {
        // y = 1 − e^{−t/τ}: rise 10–90 % = τ ln 9, 2 % settling = τ ln 50.
        let tau = 0.5;
        let dt = 0.001;
        let y: Vec<f64> = (0..10_000)
            .map(|k| 1.0 - (-(k as f64) * dt / tau).exp())
            .collect();
        let m = step_metrics(&y, dt, 0.0, 1.0);
        assert!((m.rise_time_s.unwrap() - tau * 9f64.ln()).abs() < 1e-3);
        assert!((m.settling_time_s.unwrap() - tau * 50f64.ln()).abs() < 2e-3);
        assert_eq!(m.overshoot_pct, 0.0);
        assert!(m.steady_state_error.abs() < 1e-6);
    }

    #[test]
    fn overshoot_of_underdamped_second_order() {
        // ζ = 0.5: overshoot = exp(−πζ/√(1−ζ²)) = 16.3 %.
        let (wn, zeta) = (4.0f64, 0.5f64);
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let dt = 0.001;
        let y: Vec<f64> = (0..20_000)
            .map(|k| {
                let t = k as f64 * dt;
                1.0 - (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin())
            })
            .collect();
        let m = step_metrics(&y, dt, 0.0, 1.0);
        assert!(
            (m.overshoot_pct - 16.303).abs() < 0.05,
            "{}",
            m.overshoot_pct
        );
    }

    #[test]
    fn step_between_levels_and_unsettled() {
        let y = vec![1.0, 1.5, 2.0, 2.0, 2.0];
        let m = step_metrics(&y, 0.1, 1.0, 2.0);
        assert!(m.rise_time_s.is_some());
        let never = vec![0.0; 10];
        let m = step_metrics(&never, 0.1, 0.0, 1.0);
        assert_eq!(m.rise_time_s, None);
        assert_eq!(m.settling_time_s, None);
        assert!((m.steady_state_error - 1.0).abs() < 1e-12);
    }

    /// A response 3 % above, then 1.5 % above, then on target: out of a
    /// 2 % band until the second sample, of a 1 % band until the third.
    #[test]
    fn settling_within_a_band() {
        let y = [1.03, 1.015, 1.0, 1.0];
        assert_eq!(settling_time_within(&y, 0.1, 0.0, 1.0, 0.02), Some(0.1));
        assert_eq!(settling_time_within(&y, 0.1, 0.0, 1.0, 0.01), Some(0.2));
        assert_eq!(
            settling_time_within(&[1.0, 1.05], 0.1, 0.0, 1.0, 0.02),
            None
        );
        assert_eq!(settling_time_within(&y, 0.1, 1.0, 1.0, 0.02), None);
    }
}
