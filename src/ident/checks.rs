//! What `identify` checks about its own answer: whether the excitation
//! stayed in the motor's linear range (outside it the fitted "plant" is the
//! dead zone or the saturation, not the dynamics), and whether a lower
//! order explains the data as well (a spurious fast pole and a right-half-
//! plane zero are then artefacts of too many parameters, not the plant).

use serde::Serialize;

use super::log::ExperimentLog;
use super::srivc::{identify, IdentOptions, IdentReport};
use crate::params::{ParamStore, P};

/// The voltages in which the motor is linear: from the dead zone (where the
/// static map's line reaches zero speed) to the top of the validated range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LinearRange {
    pub low_v: f64,
    pub high_v: f64,
}

impl LinearRange {
    /// From the motor map's parameters: `VEL_OP_V − VEL_OP_SPEED / VEL_GAIN`
    /// (the dead-zone voltage) to `VEL_LIN_MAX_V`.
    pub fn from_params(p: &ParamStore) -> Self {
        let gain = p.get(P::VEL_GAIN).max(1e-6);
        LinearRange {
            low_v: p.get(P::VEL_OP_V) - p.get(P::VEL_OP_SPEED) / gain,
            high_v: p.get(P::VEL_LIN_MAX_V),
        }
    }
}

/// Samples of a log outside the linear range.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RangeCheck {
    pub range: LinearRange,
    pub outside: usize,
    pub total: usize,
    /// First and last time outside (s).
    pub first_s: f64,
    pub last_s: f64,
    pub min_v: f64,
    pub max_v: f64,
    /// The shift of the whole excitation that keeps it inside (V); `None`
    /// when its span is wider than the range.
    pub suggested_offset_v: Option<f64>,
}

impl RangeCheck {
    pub fn warning(&self) -> String {
        let pct = 100.0 * self.outside as f64 / self.total.max(1) as f64;
        let mut s = format!(
            "{} of {} samples ({pct:.0} %) outside the motor's linear range {:.1}–{:.1} V, from {:.1} s to {:.1} s (the voltage spans {:.1}–{:.1} V): the fit there describes the dead zone or the saturation, not the plant",
            self.outside,
            self.total,
            self.range.low_v,
            self.range.high_v,
            self.first_s,
            self.last_s,
            self.min_v,
            self.max_v
        );
        match self.suggested_offset_v {
            Some(d) => s += &format!("; an offset of {d:+.1} V keeps this excitation linear"),
            None => {
                s += &format!(
                    "; the excitation's span is wider than the range: keep it within {:.1} V",
                    self.range.high_v - self.range.low_v
                )
            }
        }
        s
    }
}

/// `None` when every sample is inside `range`.
pub fn check_range(log: &ExperimentLog, range: LinearRange) -> Option<RangeCheck> {
    let mut c = RangeCheck {
        range,
        outside: 0,
        total: log.rows.len(),
        first_s: f64::NAN,
        last_s: f64::NAN,
        min_v: f64::INFINITY,
        max_v: f64::NEG_INFINITY,
        suggested_offset_v: None,
    };
    for r in &log.rows {
        c.min_v = c.min_v.min(r.voltage_v);
        c.max_v = c.max_v.max(r.voltage_v);
        if r.voltage_v < range.low_v || r.voltage_v > range.high_v {
            c.outside += 1;
            if c.first_s.is_nan() {
                c.first_s = r.time_s;
            }
            c.last_s = r.time_s;
        }
    }
    if c.outside == 0 {
        return None;
    }
    // Any shift in [low − min, high − max] keeps it inside; the smallest.
    let (lo, hi) = (range.low_v - c.min_v, range.high_v - c.max_v);
    if lo <= hi {
        // A tenth of a volt of margin, rounded outwards, when there is room.
        let d = if lo > 0.0 {
            (lo + 0.1).min(hi)
        } else {
            (hi - 0.1).max(lo)
        };
        c.suggested_offset_v = Some((d * 10.0).round() / 10.0);
    }
    Some(c)
}

/// The model one pole (and one zero) smaller, fitted at the same delay.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderCheck {
    pub na: usize,
    pub nb: usize,
    pub fit_pct: f64,
    pub full_fit_pct: f64,
    /// The lower order fits within [`FITS_AS_WELL_PCT`] of the full one.
    pub fits_as_well: bool,
}

/// How far from the full model's delay the lower order's is searched (s).
const DELAY_WINDOW_S: f64 = 0.15;

/// Fit percentage points within which the lower order counts as as good.
pub const FITS_AS_WELL_PCT: f64 = 0.5;

impl OrderCheck {
    pub fn warning(&self, report: &IdentReport) -> Option<String> {
        if !self.fits_as_well {
            return None;
        }
        let extra = match (
            report.poles.iter().cloned().fold(f64::NAN, f64::max),
            report.zeros.first(),
        ) {
            (p, Some(z)) if p.is_finite() => format!(
                " (the pole at {p:.3} rad/s and the zero at {z:.3} are not supported by the data)"
            ),
            (p, None) if p.is_finite() => {
                format!(" (the pole at {p:.3} rad/s is not supported by the data)")
            }
            _ => String::new(),
        };
        Some(format!(
            "a model with {} pole(s) and {} zero(s) fits as well: {:.2} % against {:.2} %{extra}; prefer --order {}/{}",
            self.na, self.nb, self.fit_pct, self.full_fit_pct, self.na, self.nb
        ))
    }
}

/// Fit one order lower, its delay searched within [`DELAY_WINDOW_S`] of
/// the one `report` found; `None` for a first-order model or when every
/// lower fit fails.
pub fn compare_lower_order(
    log: &ExperimentLog,
    report: &IdentReport,
    opts: &IdentOptions,
) -> Option<OrderCheck> {
    if report.na < 2 {
        return None;
    }
    let na = report.na - 1;
    let nb = report.nb.min(na - 1);
    // The extra pole and zero can stand in for part of the delay, so the
    // lower order gets its own delay, searched near the one found.
    let step = opts.delay_step_s.unwrap_or(0.5 * report.sample_s).max(1e-3);
    let mut delays = Vec::new();
    let mut d = (report.delay_s - DELAY_WINDOW_S).max(0.0);
    while d <= report.delay_s + DELAY_WINDOW_S + 1e-9 {
        delays.push(d);
        d += step;
    }
    let fits = super::parallel::map_in_order(
        &delays,
        opts.thread_count(),
        |&d| {
            let lower = IdentOptions {
                na,
                nb,
                fixed_delay_s: Some(d),
                ..opts.clone()
            };
            identify(log, &lower, &mut |_, _| {}).ok()
        },
        &mut |_, _| {},
    );
    // In the delays' order, the first of equal fits kept.
    let mut best: Option<IdentReport> = None;
    for r in fits.into_iter().flatten() {
        if best
            .as_ref()
            .is_none_or(|b| r.fit_estimation_pct > b.fit_estimation_pct)
        {
            best = Some(r);
        }
    }
    let r = best?;
    let (fit, full) = match (r.fit_pct, report.fit_pct) {
        (Some(a), Some(b)) => (a, b),
        _ => (r.fit_estimation_pct, report.fit_estimation_pct),
    };
    Some(OrderCheck {
        na,
        nb,
        fit_pct: fit,
        full_fit_pct: full,
        fits_as_well: fit >= full - FITS_AS_WELL_PCT,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::experiment::{run_experiment, Excitation, ExperimentOptions};
    use crate::params::World;

    /// Issue 15 item 7: a PRBS of ±4 V around 11 V dips below the dead zone
    /// (7.67 V with the default motor map) without a word.
    #[test]
    fn an_excitation_into_the_dead_zone_is_found_and_an_offset_suggested() {
        let log = run_experiment(&ExperimentOptions {
            excitation: Excitation::Prbs,
            amplitude_v: 4.0,
            duration_s: 60.0,
            ..Default::default()
        })
        .unwrap();
        let range = LinearRange::from_params(&ParamStore::new());
        assert!((range.low_v - (11.0 - 1.0 / 0.3)).abs() < 1e-9);
        assert_eq!(range.high_v, 21.0);
        let c = check_range(&log, range).expect("outside the range");
        assert!(
            (c.min_v - 7.0).abs() < 1e-9 && (c.max_v - 15.0).abs() < 1e-9,
            "{c:?}"
        );
        assert!(c.outside > 100 && c.outside < c.total, "{c:?}");
        // 7.0 V → 7.67 V needs +0.67 V; with the margin, +0.8 V.
        assert_eq!(c.suggested_offset_v, Some(0.8));
        let w = c.warning();
        assert!(
            w.contains("outside the motor's linear range 7.7–21.0 V") && w.contains("+0.8 V"),
            "{w}"
        );
        // The same excitation shifted by the suggestion stays inside.
        let shifted = run_experiment(&ExperimentOptions {
            excitation: Excitation::Prbs,
            amplitude_v: 4.0,
            offset_v: 0.8,
            duration_s: 60.0,
            ..Default::default()
        })
        .unwrap();
        assert!(check_range(&shifted, range).is_none());
        // Too wide to fit at all: no offset, the span is named.
        let mut wide = log.clone();
        wide.rows[10].voltage_v = 30.0;
        let c = check_range(&wide, range).unwrap();
        assert_eq!(c.suggested_offset_v, None);
        assert!(c.warning().contains("wider than the range"));
    }

    /// A first-order plant (the zero cancels the fast pole) identified with
    /// the default two poles and one zero: the lower order fits as well and
    /// the extra pole is said to be unsupported.
    #[test]
    fn a_first_order_plant_is_said_to_need_one_pole() {
        let mut p = World::Ideal.params();
        p.set(P::SIM_ZERO, 5.0).unwrap();
        let log = run_experiment(&ExperimentOptions {
            excitation: Excitation::Prbs,
            amplitude_v: 3.0,
            offset_v: 3.0,
            duration_s: 60.0,
            noise_mps: 0.005,
            params: p,
            ..Default::default()
        })
        .unwrap();
        let opts = IdentOptions::default();
        let full = identify(&log, &opts, &mut |_, _| {}).unwrap();
        let c = compare_lower_order(&log, &full, &opts).unwrap();
        assert_eq!((c.na, c.nb), (1, 0));
        assert!(c.fits_as_well, "{c:?}");
        // Its delays are fitted on several threads: one thread finds the same.
        let one = IdentOptions {
            threads: Some(1),
            ..IdentOptions::default()
        };
        let c1 = compare_lower_order(&log, &full, &one).unwrap();
        assert_eq!((c1.fit_pct, c1.full_fit_pct), (c.fit_pct, c.full_fit_pct));
        let w = c.warning(&full).unwrap();
        assert!(w.contains("1 pole(s) and 0 zero(s) fits as well"), "{w}");
        // The paper's plant needs its second pole: the lower order is worse.
        let log = run_experiment(&ExperimentOptions {
            excitation: Excitation::Prbs,
            amplitude_v: 3.0,
            offset_v: 3.0,
            duration_s: 60.0,
            noise_mps: 0.005,
            ..Default::default()
        })
        .unwrap();
        let full = identify(&log, &opts, &mut |_, _| {}).unwrap();
        let c = compare_lower_order(&log, &full, &opts).unwrap();
        assert!(!c.fits_as_well, "{c:?}");
        assert!(c.warning(&full).is_none());
    }
}
