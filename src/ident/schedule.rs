//! Gain scheduling over the motor's nonlinear range: one identification
//! per operating point (an experiment around that point's voltage), one PID
//! design per identified local model, and the `VEL_SCH*` parameter lines
//! that the velocity loop interpolates by speed
//! ([`crate::control::velocity::GainSchedule`]).
//!
//! The speed a point is designed for is the centre of its experiment: the
//! operating-point speed plus the identified gain times the mean voltage
//! above the operating point.
//!
//! Where the motor map is curved, excite with a PRBS that starts on its
//! lower level (`--operating-point V−A --offset A --amplitude A`): a
//! two-level input through a static nonlinearity is exactly affine, and
//! with the baseline on one of the two levels the identified deviation
//! model is the chord's slope with no bias. A PRBS centred on the baseline
//! (`V ± A`) biases the estimate, because the map's two chords differ.

use super::log::ExperimentLog;
use super::srivc::IdentReport;
use super::IdentError;
use crate::control::design::{design as pid_design, DesignOptions};
use crate::control::velocity::SCHEDULE_POINTS;
use serde::Serialize;

/// One designed operating point.
#[derive(Debug, Clone, Serialize)]
pub struct ScheduledDesign {
    /// The log it was identified from.
    pub log: String,
    pub speed_mps: f64,
    pub dc_gain: f64,
    pub zeros: Vec<f64>,
    pub poles: Vec<f64>,
    pub delay_s: f64,
    pub fit_pct: Option<f64>,
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    /// Predicted 1 m/s step on the local model.
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: f64,
    pub settling_time_s: Option<f64>,
    pub warnings: Vec<String>,
}

/// The speed at the centre of an experiment, by the identified local model.
pub fn centre_speed(log: &ExperimentLog, r: &IdentReport) -> f64 {
    let v = log.voltages();
    let mean_v = if v.is_empty() {
        r.operating_point_v
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    };
    r.operating_speed_mps + r.dc_gain * (mean_v - r.operating_point_v)
}

/// Design one PID per identified operating point (sorted by speed).
pub fn design_schedule(
    points: &[(String, &ExperimentLog, &IdentReport)],
    rise_time_s: f64,
) -> Result<Vec<ScheduledDesign>, IdentError> {
    if points.len() < 2 || points.len() > SCHEDULE_POINTS {
        return Err(IdentError::Invalid(format!(
            "a gain schedule needs 2 to {SCHEDULE_POINTS} logs (operating points), got {}",
            points.len()
        )));
    }
    let mut out = Vec::with_capacity(points.len());
    for (name, log, r) in points {
        let speed = centre_speed(log, r);
        if !(speed.is_finite() && speed > 0.0) {
            return Err(IdentError::Failed(format!(
                "{name}: operating speed {speed:.3} m/s is not positive"
            )));
        }
        let d = pid_design(&DesignOptions {
            plant: r.transfer_function(),
            rise_time_s,
            sample_s: r.sample_s,
            ..Default::default()
        })?;
        let mut warnings = r.warnings.clone();
        warnings.extend(d.warnings.iter().cloned());
        out.push(ScheduledDesign {
            log: name.clone(),
            speed_mps: speed,
            dc_gain: r.dc_gain,
            zeros: r.zeros.clone(),
            poles: r.poles.clone(),
            delay_s: r.delay_s,
            fit_pct: r.fit_pct,
            kp: d.kp,
            ki: d.ki,
            kd: d.kd,
            rise_time_s: d.rise_time_s,
            overshoot_pct: d.overshoot_pct,
            settling_time_s: d.settling_time_s,
            warnings,
        });
    }
    out.sort_by(|a, b| a.speed_mps.total_cmp(&b.speed_mps));
    for w in out.windows(2) {
        if w[1].speed_mps - w[0].speed_mps < 0.05 {
            return Err(IdentError::Invalid(format!(
                "{} and {} are at the same operating speed ({:.3} m/s): excite at different voltages",
                w[0].log, w[1].log, w[0].speed_mps
            )));
        }
    }
    Ok(out)
}

/// The parameter lines that load a schedule (unused points cleared).
pub fn param_lines(points: &[ScheduledDesign]) -> String {
    let mut s = String::from("VEL_SCH_ENABLE 1\n");
    for n in 0..SCHEDULE_POINTS {
        let (v, kp, ki, kd) = points
            .get(n)
            .map(|p| (p.speed_mps, p.kp, p.ki, p.kd))
            .unwrap_or((0.0, 0.0, 0.0, 0.0));
        let i = n + 1;
        s.push_str(&format!(
            "VEL_SCH{i}_SPD {v:.4}\nVEL_SCH{i}_KP {kp:.6}\nVEL_SCH{i}_KI {ki:.6}\nVEL_SCH{i}_KD {kd:.6}\n"
        ));
    }
    s
}

/// A table of the designs, for the terminal.
pub fn to_text(points: &[ScheduledDesign]) -> String {
    let mut s = String::from(
        "  speed m/s  DC gain   poles            zero     delay s  fit %    Kp        Ki        Kd      rise s  overshoot %\n",
    );
    for p in points {
        let f = |v: &[f64]| {
            v.iter()
                .map(|x| format!("{x:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        s.push_str(&format!(
            "  {:9.3}  {:7.4}   {:15}  {:7}  {:7.3}  {:6}  {:8.3}  {:8.3}  {:6.3}  {:6}  {:.2}\n",
            p.speed_mps,
            p.dc_gain,
            f(&p.poles),
            f(&p.zeros),
            p.delay_s,
            p.fit_pct
                .map(|x| format!("{x:.1}"))
                .unwrap_or_else(|| "n/a".into()),
            p.kp,
            p.ki,
            p.kd,
            p.rise_time_s
                .map(|x| format!("{x:.3}"))
                .unwrap_or_else(|| "n/a".into()),
            p.overshoot_pct
        ));
        for w in &p.warnings {
            s.push_str(&format!("    ! {}: {w}\n", p.log));
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::experiment::{run_experiment, Excitation, ExperimentOptions};
    use crate::ident::srivc::{identify, IdentOptions};
    use crate::params::{ParamStore, P};

    /// The demonstration plant: the paper's dynamics behind a motor map that
    /// bends from the 11 V / 1 m/s operating point on (SIM_LIN_V = 0) and
    /// saturates towards 3.5 m/s, so that the local gain falls from 0.3 at
    /// 1 m/s to 0.25 at 2 m/s and 0.11 at 3 m/s.
    pub(crate) fn narrow_plant() -> ParamStore {
        let mut p = ParamStore::new();
        p.set(P::SIM_LIN_V, 0.0).unwrap();
        p.set(P::SIM_SPEED_MAX, 3.5).unwrap();
        p
    }

    /// The voltage that holds `speed` on [`narrow_plant`].
    pub(crate) fn narrow_voltage(speed: f64) -> f64 {
        if speed <= 1.0 {
            11.0 + (speed - 1.0) / 0.3
        } else {
            11.0 + ((speed - 1.0) / 2.5).atanh() * 2.5 / 0.3
        }
    }

    #[test]
    fn schedule_from_three_operating_points_follows_the_local_gain() {
        let params = narrow_plant();
        let mut logs = Vec::new();
        for (i, speed) in [1.0, 2.0, 3.0].into_iter().enumerate() {
            let opts = ExperimentOptions {
                excitation: Excitation::Prbs,
                // The log starts on the PRBS's lower level, so that the
                // baseline lies on the line through the two levels the
                // (curved) motor map gives.
                amplitude_v: 1.0,
                offset_v: 1.0,
                prbs_clock_s: 0.3,
                duration_s: 60.0,
                start_s: 2.0,
                operating_point_v: narrow_voltage(speed) - 1.0,
                noise_mps: 0.002,
                seed: i as u64 + 1,
                params: params.clone(),
                ..Default::default()
            };
            let log = run_experiment(&opts).unwrap();
            let r = identify(&log, &IdentOptions::default(), &mut |_, _| {}).unwrap();
            logs.push((format!("op{speed}"), log, r));
        }
        let pts: Vec<_> = logs.iter().map(|(n, l, r)| (n.clone(), l, r)).collect();
        let d = design_schedule(&pts, 0.5).unwrap();
        // Local gains 0.3·(1 − ((v − 1)/2.5)²): 0.3, 0.252, 0.108.
        let want = [(1.0, 0.3), (2.0, 0.252), (3.0, 0.108)];
        for (p, (v, g)) in d.iter().zip(want) {
            assert!((p.speed_mps - v).abs() < 0.05, "{} at {v}", p.speed_mps);
            assert!(
                (p.dc_gain - g).abs() / g < 0.05,
                "gain {} at {v}, want {g}",
                p.dc_gain
            );
            assert!((p.delay_s - 0.3).abs() < 0.03, "delay {} at {v}", p.delay_s);
        }
        // The gains grow as the plant's gain falls: Kp·K roughly constant.
        assert!(d[2].kp > 2.0 * d[0].kp, "{} vs {}", d[2].kp, d[0].kp);
        for p in &d {
            let loop_gain = p.kp * p.dc_gain;
            let base = d[0].kp * d[0].dc_gain;
            assert!(
                (loop_gain - base).abs() / base < 0.15,
                "{loop_gain} vs {base}"
            );
        }
        let lines = param_lines(&d);
        assert!(
            lines.starts_with("VEL_SCH_ENABLE 1\nVEL_SCH1_SPD "),
            "{lines}"
        );
        assert!(lines.contains("VEL_SCH4_SPD 0.0000\n"));
        // The lines load into a parameter store.
        let mut store = ParamStore::new();
        for l in lines.lines() {
            let (k, v) = l.split_once(' ').unwrap();
            store
                .set_index(crate::params::table::find(k).unwrap(), v.parse().unwrap())
                .unwrap();
        }
        let cfg = crate::vehicle::CascadeConfig::from_params(&store);
        let s = cfg.velocity.schedule.expect("schedule on");
        assert_eq!(s.points().len(), 3);
        // One log is not a schedule.
        assert!(design_schedule(&pts[..1], 0.5).is_err());
    }
}
