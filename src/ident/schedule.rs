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
use super::plot::{panels_svg, Panel, Series};
use super::srivc::IdentReport;
use super::IdentError;
use crate::control::design::{design as pid_design, DesignOptions};
use crate::control::velocity::SCHEDULE_POINTS;
use crate::params::{ParamStore, P};
use crate::sim::scenario::{velocity_step, StepReport};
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

/// Load a schedule into a parameter store (`VEL_SCH_ENABLE` on).
pub fn apply(params: &mut ParamStore, points: &[ScheduledDesign]) -> Result<(), IdentError> {
    let set = |p: &mut ParamStore, name: String, v: f64| {
        let i = crate::params::table::find(&name)
            .ok_or_else(|| IdentError::Invalid(format!("no parameter {name}")))?;
        p.set_index(i, v)
            .map(|_| ())
            .map_err(|e| IdentError::Invalid(format!("{name}: {e}")))
    };
    set(params, "VEL_SCH_ENABLE".into(), 1.0)?;
    for n in 0..SCHEDULE_POINTS {
        let (v, kp, ki, kd) = points
            .get(n)
            .map(|p| (p.speed_mps, p.kp, p.ki, p.kd))
            .unwrap_or((0.0, 0.0, 0.0, 0.0));
        let i = n + 1;
        set(params, format!("VEL_SCH{i}_SPD"), v)?;
        set(params, format!("VEL_SCH{i}_KP"), kp)?;
        set(params, format!("VEL_SCH{i}_KI"), ki)?;
        set(params, format!("VEL_SCH{i}_KD"), kd)?;
    }
    Ok(())
}

/// A step to one target speed in the full simulator, with the fixed gains
/// and with the schedule.
#[derive(Debug, Clone)]
pub struct StepComparison {
    pub from_mps: f64,
    pub to_mps: f64,
    pub fixed: StepReport,
    pub scheduled: StepReport,
}

/// Steps of `step_mps` up to each target speed in the full simulator
/// (`params`: plant and fixed gains; `VEL_SCH_ENABLE` forced off for the
/// fixed run), with and without the schedule.
pub fn compare_steps(
    params: &ParamStore,
    points: &[ScheduledDesign],
    targets_mps: &[f64],
    step_mps: f64,
    duration_s: f64,
) -> Result<Vec<StepComparison>, IdentError> {
    let mut fixed_p = params.clone();
    fixed_p
        .set(P::VEL_SCH_ENABLE, 0.0)
        .map_err(|e| IdentError::Invalid(e.to_string()))?;
    let mut sched_p = params.clone();
    apply(&mut sched_p, points)?;
    let sim = |p: &ParamStore, from: f64, to: f64| {
        velocity_step(p, from, to, duration_s, None).map_err(|e| IdentError::Invalid(e.to_string()))
    };
    targets_mps
        .iter()
        .map(|&to| {
            let from = (to - step_mps).max(0.0);
            Ok(StepComparison {
                from_mps: from,
                to_mps: to,
                fixed: sim(&fixed_p, from, to)?,
                scheduled: sim(&sched_p, from, to)?,
            })
        })
        .collect()
}

fn metrics_text(r: &StepReport) -> String {
    let o = |v: Option<f64>| {
        v.map(|x| format!("{x:.2} s"))
            .unwrap_or_else(|| "n/a".into())
    };
    format!(
        "rise {}, overshoot {:.1} %, settling {}",
        o(r.rise_time_s),
        r.overshoot_pct,
        o(r.settling_time_s)
    )
}

/// The comparison as text, one line per step and loop.
pub fn comparison_text(c: &[StepComparison]) -> String {
    let mut s = String::new();
    for x in c {
        s.push_str(&format!(
            "  {:.2} → {:.2} m/s  fixed:     {}
                  scheduled: {}
",
            x.from_mps,
            x.to_mps,
            metrics_text(&x.fixed),
            metrics_text(&x.scheduled)
        ));
    }
    s
}

/// One panel per step: reference, fixed-gain and scheduled responses.
pub fn comparison_svg(path: &std::path::Path, c: &[StepComparison]) -> Result<(), IdentError> {
    let pts = |r: &StepReport, f: fn(&crate::sim::scenario::Sample) -> f64| {
        r.samples
            .iter()
            .map(|s| (s.time_s, f(s)))
            .collect::<Vec<_>>()
    };
    let panels: Vec<Panel> = c
        .iter()
        .map(|x| Panel {
            title: format!(
                "{:.1} → {:.1} m/s — fixed: {}; scheduled: {}",
                x.from_mps,
                x.to_mps,
                metrics_text(&x.fixed),
                metrics_text(&x.scheduled)
            ),
            y_label: "speed (m/s)".into(),
            series: vec![
                Series::line("reference", pts(&x.scheduled, |s| s.speed_ref_mps), 2),
                Series::line(
                    "fixed gains (VEL_KP/KI/KD)",
                    pts(&x.fixed, |s| s.speed_mps),
                    0,
                ),
                Series::line("gain schedule", pts(&x.scheduled, |s| s.speed_mps), 1),
            ],
            hlines: vec![x.to_mps * 1.02, x.to_mps * 0.98],
            ..Default::default()
        })
        .collect();
    panels_svg(
        path,
        "Velocity steps with fixed gains and with the gain schedule",
        "time after the step (s)",
        &panels,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::experiment::{run_experiment, Excitation, ExperimentOptions};
    use crate::ident::srivc::{identify, IdentOptions};

    /// The demonstration plant: the paper's dynamics behind a motor map that
    /// bends from the 11 V / 1 m/s operating point on (SIM_LIN_V = 0) and
    /// saturates towards 3.5 m/s, so that the local gain falls from 0.3 at
    /// 1 m/s to 0.25 at 2 m/s and 0.11 at 3 m/s.
    pub(crate) fn narrow_plant() -> ParamStore {
        let mut p = crate::params::World::Ideal.params();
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
        // In the full simulator (odometry, encoder quantisation), steps of
        // 0.5 m/s up to 2 and 3 m/s settle much faster with the schedule.
        // The gains alone: the back-calculation anti-windup (`VEL_AW_TT`)
        // is modelled on the shipped motor map's 5 m/s, not on this plant's
        // 3.5 m/s, and with it the scheduled loop's 0.5 → 1 m/s step settles
        // in 1.85 s instead of 3.3 s while the fixed one's stays at 3.35 s.
        let mut params = params;
        params.set(P::VEL_AW_TT, 0.0).unwrap();
        let c = compare_steps(&params, &d, &[1.0, 2.0, 3.0], 0.5, 15.0).unwrap();
        let ts = |r: &StepReport| r.settling_time_s.unwrap_or(f64::INFINITY);
        let rise = |r: &StepReport| r.rise_time_s.unwrap_or(f64::INFINITY);
        // At 1 m/s the two loops are the same design.
        assert!((ts(&c[0].fixed) - ts(&c[0].scheduled)).abs() < 0.5);
        for x in &c[1..] {
            assert!(x.scheduled.overshoot_pct < 5.0, "{x:?}");
            assert!(
                ts(&x.scheduled) < 3.0,
                "settling {} at {}",
                ts(&x.scheduled),
                x.to_mps
            );
            assert!(
                ts(&x.fixed) > 1.8 * ts(&x.scheduled),
                "{} vs {}",
                ts(&x.fixed),
                ts(&x.scheduled)
            );
        }
        assert!(rise(&c[2].fixed) > 1.4 * rise(&c[2].scheduled));
        // One log is not a schedule.
        assert!(design_schedule(&pts[..1], 0.5).is_err());
    }
}
