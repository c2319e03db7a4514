//! Closed-loop scenarios without MAVLink: the full cascade against the
//! simulator in lockstep, much faster than real time. Deterministic and
//! without a clock; `app::scenario` times the mission runs.

use crate::control::metrics::{step_metrics, StepMetrics};
use crate::params::{ParamStore, P};
use crate::sim::{Actuation, RoverSim, SimConfig};
use crate::vehicle::{Cascade, CascadeConfig, Demand};
use serde::Serialize;
use std::fmt::Write as _;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ScenarioError {
    #[error("simulator: {0}")]
    Sim(#[from] crate::control::lti::LtiError),
    #[error("{0}")]
    Invalid(String),
}

/// One row of a scenario's time series.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Sample {
    pub time_s: f64,
    pub speed_ref_mps: f64,
    pub speed_mps: f64,
    pub true_speed_mps: f64,
    pub curvature_ref_1pm: f64,
    /// Measured curvature (NaN when too slow to tell).
    pub curvature_1pm: f64,
    pub true_curvature_1pm: f64,
    pub steer_ref_rad: f64,
    pub steer_rad: f64,
    pub duty: f64,
    pub steer_cmd: f64,
}

pub const CSV_HEADER: &str = "time_s,speed_ref_mps,speed_mps,true_speed_mps,curvature_ref_1pm,curvature_1pm,true_curvature_1pm,steer_ref_rad,steer_rad,duty,steer_cmd";

/// Render samples as CSV.
pub fn to_csv(samples: &[Sample]) -> String {
    let mut out = String::with_capacity(samples.len() * 96 + 128);
    out.push_str(CSV_HEADER);
    out.push('\n');
    for s in samples {
        let _ = writeln!(
            out,
            "{:.4},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5}",
            s.time_s,
            s.speed_ref_mps,
            s.speed_mps,
            s.true_speed_mps,
            s.curvature_ref_1pm,
            s.curvature_1pm,
            s.true_curvature_1pm,
            s.steer_ref_rad,
            s.steer_rad,
            s.duty,
            s.steer_cmd
        );
    }
    out
}

/// Whether the simulated motor board reports `CAN_REVERSE` (`SIM_BRD_REVERSE`).
pub fn sim_board_reverses(params: &ParamStore) -> bool {
    crate::board::SimBoardConfig::from_params(params)
        .capabilities
        .contains(crate::board::Capabilities::CAN_REVERSE)
}

/// A lockstep rig: simulator + cascade at the loop period.
pub struct Rig {
    pub sim: RoverSim,
    pub cascade: Cascade,
    pub period_s: f64,
    act: Actuation,
}

impl Rig {
    pub fn new(params: &ParamStore) -> Result<Self, ScenarioError> {
        let period_s = params.get(P::LOOP_PERIOD);
        let sim = RoverSim::new(SimConfig::from_params(params))?;
        // The simulated board's capabilities, as it reports them in SITL.
        let cascade =
            Cascade::new(CascadeConfig::from_params(params).for_board(sim_board_reverses(params)));
        Ok(Rig {
            sim,
            cascade,
            period_s,
            act: Actuation::default(),
        })
    }

    /// One loop period: the plant runs with the last command, then the
    /// autopilot reads the sensors and computes the next command (so the
    /// command computed at tick k acts during period k+1, as on the rover).
    pub fn tick(&mut self, demand: Demand) -> Sample {
        let sensors = self.sim.step(&self.act, self.period_s);
        let out = self.cascade.tick(&sensors, demand);
        self.act = out.actuation;
        let odo = self.cascade.state();
        let t = self.sim.truth();
        Sample {
            time_s: sensors.time_s,
            speed_ref_mps: out.velocity.speed_ref_mps,
            speed_mps: odo.speed_mps,
            true_speed_mps: t.speed_mps,
            curvature_ref_1pm: out.curvature.curvature_ref_1pm,
            curvature_1pm: odo.curvature_1pm.unwrap_or(f64::NAN),
            true_curvature_1pm: if t.speed_mps.abs() > 1e-3 {
                t.yaw_rate_ccw_rps / t.speed_mps
            } else {
                0.0
            },
            steer_ref_rad: out.steering.steer_ref_rad,
            steer_rad: sensors.steer_angle_rad,
            duty: out.actuation.duty,
            steer_cmd: out.actuation.steer_cmd,
        }
    }
}

/// Result of a velocity step.
#[derive(Debug, Clone, Serialize)]
pub struct StepReport {
    pub from_mps: f64,
    pub to_mps: f64,
    pub rise_time_s: Option<f64>,
    pub overshoot_pct: f64,
    pub settling_time_s: Option<f64>,
    pub steady_state_error: f64,
    /// The same figures of the rover's true speed (the simulator's), which
    /// the odometry's quantisation does not blur: with the default encoders
    /// the measured speed moves in steps of 0.0092 m/s, almost half the
    /// 2 % band of a 1 m/s step, so the measured settling time can hang on
    /// a single count.
    pub true_rise_time_s: Option<f64>,
    pub true_overshoot_pct: f64,
    pub true_settling_time_s: Option<f64>,
    pub sim_time_s: f64,
    #[serde(skip)]
    pub samples: Vec<Sample>,
}

/// Warm-up before the step, so the loop starts from its own steady state.
const WARMUP_S: f64 = 15.0;

/// Time stamps relative to the step: the step instant is the first tick
/// whose controller sees the new reference (`samples[0]`, t = 0). Its
/// measurement was taken before any new command acted, so it is the
/// response's initial value; the command computed there acts from t = 0 to T.
fn restamp_from_step(samples: &mut [Sample]) {
    if let Some(t0) = samples.first().map(|s| s.time_s) {
        for s in samples.iter_mut() {
            s.time_s -= t0;
        }
    }
}

/// Step metrics of one signal of samples stamped by [`restamp_from_step`]
/// (one sample every `period_s` from t = 0).
fn series_metrics(
    samples: &[Sample],
    value: impl Fn(&Sample) -> f64,
    period_s: f64,
    initial: f64,
    target: f64,
) -> StepMetrics {
    let y: Vec<f64> = samples.iter().map(value).collect();
    step_metrics(&y, period_s, initial, target)
}

/// Velocity step `from → to` through the full velocity loop. The reference
/// acceleration limit is off unless `accel_limit_mps2` is given, so the
/// figures are the loop's own.
pub fn velocity_step(
    params: &ParamStore,
    from_mps: f64,
    to_mps: f64,
    duration_s: f64,
    accel_limit_mps2: Option<f64>,
) -> Result<StepReport, ScenarioError> {
    if !(from_mps.is_finite() && to_mps.is_finite() && duration_s > 0.0 && duration_s.is_finite()) {
        return Err(ScenarioError::Invalid(
            "speeds and duration must be finite, duration positive".into(),
        ));
    }
    let max = params.get(P::VEL_SPEED_MAX);
    if from_mps.abs() > max || to_mps.abs() > max {
        return Err(ScenarioError::Invalid(format!(
            "speeds must be within ±VEL_SPEED_MAX = {max} m/s"
        )));
    }
    let mut p = params.clone();
    let a = accel_limit_mps2.unwrap_or(0.0);
    p.set(P::VEL_ACCEL_MAX, a)
        .map_err(|e| ScenarioError::Invalid(format!("accel limit: {e}")))?;
    p.set(P::VEL_DECEL_MAX, a)
        .map_err(|e| ScenarioError::Invalid(format!("accel limit: {e}")))?;
    let mut rig = Rig::new(&p)?;
    let demand = |v| Demand::Track {
        speed_mps: v,
        curvature_1pm: 0.0,
    };
    let warm = (WARMUP_S / rig.period_s).round() as usize;
    for _ in 0..warm {
        rig.tick(demand(from_mps));
    }
    let n = (duration_s / rig.period_s).round() as usize;
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        samples.push(rig.tick(demand(to_mps)));
    }
    restamp_from_step(&mut samples);
    let m = series_metrics(&samples, |s| s.speed_mps, rig.period_s, from_mps, to_mps);
    let mt = series_metrics(
        &samples,
        |s| s.true_speed_mps,
        rig.period_s,
        from_mps,
        to_mps,
    );
    Ok(StepReport {
        from_mps,
        to_mps,
        rise_time_s: m.rise_time_s,
        overshoot_pct: m.overshoot_pct,
        settling_time_s: m.settling_time_s,
        steady_state_error: m.steady_state_error,
        true_rise_time_s: mt.rise_time_s,
        true_overshoot_pct: mt.overshoot_pct,
        true_settling_time_s: mt.settling_time_s,
        sim_time_s: rig.sim.time_s(),
        samples,
    })
}

/// The large-signal steps `design` reports (m/s): from rest, up through
/// the motor's range, and a large step down.
pub const LARGE_SIGNAL_STEPS: [(f64, f64); 4] = [(0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 1.0)];

/// The velocity loop of `params` on the large-signal steps, on the
/// simulator's true speed, reference limits off (as `sim step`), with the
/// limit that binds: the duty range (the bus voltage at the top; at the
/// bottom, for a board that cannot reverse, coasting), else the motor's
/// saturation beyond ±`VEL_LIN_MAX_V`, else none.
pub fn large_signal_steps(
    params: &ParamStore,
) -> Result<Vec<crate::control::design::LargeSignalStep>, ScenarioError> {
    let bus_v = params.get(P::SIM_BATT_V);
    let duty_max = params.get(P::VEL_DUTY_MAX);
    let duty_min = CascadeConfig::from_params(params)
        .for_board(sim_board_reverses(params))
        .velocity
        .duty_min;
    let lin_max_v = params.get(P::VEL_LIN_MAX_V);
    LARGE_SIGNAL_STEPS
        .iter()
        .map(|&(from, to)| {
            let r = velocity_step(params, from, to, 10.0, None)?;
            let duties = r.samples.iter().map(|s| s.duty);
            let hi = duties.clone().fold(f64::NEG_INFINITY, f64::max);
            let lo = duties.fold(f64::INFINITY, f64::min);
            let binding = if hi >= duty_max - 1e-9 {
                format!("duty at VEL_DUTY_MAX {duty_max} (the {bus_v} V bus)")
            } else if lo <= duty_min + 1e-9 && to < from {
                if duty_min >= 0.0 {
                    "duty at 0: the board cannot reverse (or VEL_DUTY_MIN 0), the rover coasts down"
                        .to_string()
                } else {
                    format!("duty at VEL_DUTY_MIN {duty_min}")
                }
            } else if hi.max(-lo) * bus_v > lin_max_v {
                // Either way: braking hard saturates the motor in reverse.
                format!("motor saturation beyond VEL_LIN_MAX_V {lin_max_v} V")
            } else {
                "none".to_string()
            };
            Ok(crate::control::design::LargeSignalStep {
                from_mps: from,
                to_mps: to,
                rise_time_s: r.true_rise_time_s,
                overshoot_pct: r.true_overshoot_pct,
                settling_time_s: r.true_settling_time_s,
                max_voltage_v: hi * bus_v,
                min_voltage_v: lo * bus_v,
                binding_limit: binding,
            })
        })
        .collect()
}

/// Result of a curvature step.
#[derive(Debug, Clone, Serialize)]
pub struct CurvatureReport {
    pub speed_mps: f64,
    pub curvature_1pm: f64,
    /// Curvature reference after the rover's limits (1/m).
    pub curvature_ref_1pm: f64,
    /// Mean |κ_ref − κ| over the last 20 % of the run (1/m), true curvature.
    pub tracking_error_1pm: f64,
    /// RMS of the same (1/m).
    pub rms_error_1pm: f64,
    /// Peak of the true curvature beyond the reference, in % of the step.
    pub overshoot_pct: f64,
    /// 10–90 % rise time of the true curvature (s).
    pub rise_time_s: Option<f64>,
    /// Time until the true curvature stays within 2 % of the step around the
    /// reference (s), as for the velocity step.
    pub settling_time_s: Option<f64>,
    /// The same within 5 % (s), the figure this report gave before the 2 % one.
    pub settling_time_5pct_s: Option<f64>,
    pub sim_time_s: f64,
    #[serde(skip)]
    pub samples: Vec<Sample>,
}

/// Drive straight at `speed_mps`, then step the curvature reference.
pub fn curvature_step(
    params: &ParamStore,
    speed_mps: f64,
    curvature_1pm: f64,
    duration_s: f64,
) -> Result<CurvatureReport, ScenarioError> {
    if !(speed_mps.is_finite()
        && curvature_1pm.is_finite()
        && duration_s > 0.0
        && duration_s.is_finite())
    {
        return Err(ScenarioError::Invalid(
            "speed, curvature and duration must be finite".into(),
        ));
    }
    if speed_mps <= 0.0 || speed_mps > params.get(P::VEL_SPEED_MAX) {
        return Err(ScenarioError::Invalid(
            "speed must be in (0, VEL_SPEED_MAX]".into(),
        ));
    }
    let mut rig = Rig::new(params)?;
    for _ in 0..(WARMUP_S / rig.period_s).round() as usize {
        rig.tick(Demand::Track {
            speed_mps,
            curvature_1pm: 0.0,
        });
    }
    let initial_1pm = rig.sim.truth().yaw_rate_ccw_rps / rig.sim.truth().speed_mps.max(1e-3);
    let n = (duration_s / rig.period_s).round() as usize;
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        samples.push(rig.tick(Demand::Track {
            speed_mps,
            curvature_1pm,
        }));
    }
    restamp_from_step(&mut samples);
    let k_ref = samples.last().map(|s| s.curvature_ref_1pm).unwrap_or(0.0);
    let tail = &samples[samples.len() - (samples.len() / 5).max(1)..];
    let errs: Vec<f64> = tail.iter().map(|s| k_ref - s.true_curvature_1pm).collect();
    let mean_abs = errs.iter().map(|e| e.abs()).sum::<f64>() / errs.len() as f64;
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    let k0 = initial_1pm;
    let m = series_metrics(&samples, |s| s.true_curvature_1pm, rig.period_s, k0, k_ref);
    let band = 0.05 * (k_ref - k0).abs().max(1e-6);
    let settling_time_5pct_s = match samples
        .iter()
        .rposition(|s| (s.true_curvature_1pm - k_ref).abs() > band)
    {
        None => Some(0.0),
        Some(i) if i + 1 < samples.len() => Some(samples[i + 1].time_s),
        Some(_) => None,
    };
    Ok(CurvatureReport {
        speed_mps,
        curvature_1pm,
        curvature_ref_1pm: k_ref,
        tracking_error_1pm: mean_abs,
        rms_error_1pm: rms,
        overshoot_pct: m.overshoot_pct,
        rise_time_s: m.rise_time_s,
        settling_time_s: m.settling_time_s,
        settling_time_5pct_s,
        sim_time_s: rig.sim.time_s(),
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::World;

    #[test]
    fn velocity_step_tracks() {
        let r = velocity_step(&World::Ideal.params(), 1.0, 2.0, 10.0, None).unwrap();
        assert!(r.steady_state_error.abs() < 0.02, "{r:?}");
        assert!(r.rise_time_s.is_some());
    }

    #[test]
    fn curvature_step_tracks() {
        let r = curvature_step(&World::Ideal.params(), 2.0, 0.2, 10.0).unwrap();
        assert!((r.curvature_ref_1pm - 0.2).abs() < 1e-12);
        assert!(r.tracking_error_1pm < 0.01, "{r:?}");
        assert!(r.settling_time_s.is_some());
    }

    /// Issue 15 item 4: the proportional kick on top of an exact feed-forward
    /// made the step overshoot 27 % and settle (2 %) only after 2.35 s.
    #[test]
    fn curvature_step_without_overshoot_at_every_speed() {
        for v in [0.5, 1.0, 2.0, 3.0] {
            let r = curvature_step(&World::Ideal.params(), v, 0.2, 10.0).unwrap();
            assert!(r.overshoot_pct <= 5.0, "{v} m/s: {r:?}");
            let t = r.settling_time_s.unwrap();
            assert!(t <= 1.0, "{v} m/s: 2 % settling {t} s");
            assert!(
                r.settling_time_5pct_s.unwrap() <= t + 1e-9,
                "{v} m/s: 5 % settling after 2 %"
            );
        }
    }

    /// Issue 15 item 6: the figures were one tick late. A hand-made series
    /// stamped from the step: 10 % (1.1) is crossed halfway between 0.05 s
    /// (1.0) and 0.10 s (1.2) = 0.075 s; 90 % (1.9) two thirds of the way from
    /// 0.20 s (1.8) to 0.25 s (1.95) = 0.23333 s; the last sample outside
    /// ±0.02 is 1.95 at 0.25 s, so it settles at 0.30 s.
    #[test]
    fn step_series_is_stamped_from_the_step_instant() {
        let speeds = [1.0, 1.0, 1.2, 1.5, 1.8, 1.95, 2.0, 2.01, 2.0, 2.0];
        let mut samples: Vec<Sample> = speeds
            .iter()
            .enumerate()
            .map(|(k, v)| Sample {
                time_s: 15.05 + k as f64 * 0.05,
                speed_mps: *v,
                ..Sample::default()
            })
            .collect();
        restamp_from_step(&mut samples);
        assert_eq!(samples[0].time_s, 0.0);
        assert!((samples[5].time_s - 0.25).abs() < 1e-9);
        let m = series_metrics(&samples, |s| s.speed_mps, 0.05, 1.0, 2.0);
        assert!(
            (m.rise_time_s.unwrap() - (0.233_333 - 0.075)).abs() < 1e-5,
            "{m:?}"
        );
        assert!((m.settling_time_s.unwrap() - 0.30).abs() < 1e-9, "{m:?}");
        assert!((m.overshoot_pct - 1.0).abs() < 1e-9, "{m:?}");
    }

    /// In the rig the controller reacts to the step at t = 0 (its first
    /// sample), and the measured speed cannot have moved there yet.
    #[test]
    fn velocity_step_reacts_at_time_zero() {
        let r = velocity_step(&World::Ideal.params(), 1.0, 2.0, 1.0, None).unwrap();
        let s0 = &r.samples[0];
        assert_eq!(s0.time_s, 0.0);
        assert_eq!(s0.speed_ref_mps, 2.0);
        assert!((s0.true_speed_mps - 1.0).abs() < 0.01, "{s0:?}");
        // The 0.3 s dead time: the true speed has not left 1 m/s at 0.30 s
        // (the command from t = 0 reaches the wheel only then).
        let at = |t: f64| {
            r.samples
                .iter()
                .find(|s| (s.time_s - t).abs() < 1e-6)
                .unwrap()
        };
        assert!(
            (at(0.30).true_speed_mps - 1.0).abs() < 0.005,
            "{:?}",
            at(0.30)
        );
    }

    /// Distance (m) and time (s) until the true speed first falls below 0.1 m/s.
    fn stopping(r: &StepReport) -> (f64, f64) {
        let mut d = 0.0;
        for s in &r.samples {
            if s.true_speed_mps < 0.1 {
                return (d, s.time_s);
            }
            d += s.true_speed_mps * 0.05;
        }
        (d, f64::INFINITY)
    }

    /// Issue 15 item 3: with a board that can reverse, the stop from 2 m/s
    /// (HOLD's demand, at the default VEL_DECEL_MAX of 3 m/s²) took 4.5 s
    /// and 2.9 m: the PID lagged the ramp inside the motor's dead zone.
    #[test]
    fn braking_stops_from_2_mps_within_3_s_and_2_5_m() {
        let mut p = World::Ideal.params();
        p.set(P::VEL_DUTY_MIN, -1.0).unwrap();
        let decel = p.get(P::VEL_DECEL_MAX);
        let r = velocity_step(&p, 2.0, 0.0, 8.0, Some(decel)).unwrap();
        let (d, t) = stopping(&r);
        assert!(t <= 3.0 && d <= 2.5, "{t} s, {d} m");
        // It stops, it does not reverse away.
        let min = r
            .samples
            .iter()
            .map(|s| s.true_speed_mps)
            .fold(f64::INFINITY, f64::min);
        assert!(min > -0.05, "{min}");
        assert!(r.samples.last().unwrap().true_speed_mps.abs() < 0.02);
        // A board that cannot reverse still coasts (the figures in
        // docs/safety.md), whatever VEL_DUTY_MIN allows.
        let mut p = World::Ideal.params();
        p.set(P::SIM_BRD_REVERSE, 0.0).unwrap();
        let r = velocity_step(&p, 2.0, 0.0, 10.0, Some(decel)).unwrap();
        let (_, t) = stopping(&r);
        assert!(t > 5.0, "{t} s");
    }

    /// Issue 15 item 5: the design's step figures are small-signal. On the
    /// 1 → 2 m/s step the shipped PID's first output jumps by
    /// Kp + Kd/T + Ki·T/2 = 13 + 0.35/0.05 + 5.72·0.025 = 20.14 V on top of
    /// the 11 V of 1 m/s, past the linear range's 21 V; the 3 → 1 m/s step
    /// on a board that cannot reverse only coasts.
    #[test]
    fn large_signal_steps_name_the_binding_limit() {
        // The perfect world, whatever the simulator's defaults become.
        let ideal = || {
            let mut p = ParamStore::new();
            assert!(p
                .apply_text(include_str!("../../params/sim-ideal.parm"))
                .is_empty());
            p
        };
        let mut p = ideal();
        p.set(P::SIM_BRD_REVERSE, 0.0).unwrap();
        let steps = large_signal_steps(&p).unwrap();
        let got: Vec<(f64, f64)> = steps.iter().map(|s| (s.from_mps, s.to_mps)).collect();
        assert_eq!(got, LARGE_SIGNAL_STEPS.to_vec());
        let up = &steps[1];
        assert!((up.max_voltage_v - (11.0 + 20.143)).abs() < 0.3, "{up:?}");
        for s in &steps[..3] {
            assert!(s.binding_limit.contains("saturation"), "{s:?}");
        }
        assert!(steps[3].binding_limit.contains("coasts"), "{:?}", steps[3]);
        // The figures are the true-speed ones of the same step.
        let r = velocity_step(&p, 2.0, 3.0, 10.0, None).unwrap();
        assert_eq!(steps[2].settling_time_s, r.true_settling_time_s);
        assert_eq!(steps[2].overshoot_pct, r.true_overshoot_pct);
        // A board that can reverse (the simulated board's default) brakes
        // instead of coasting.
        let p = ideal();
        let down = &large_signal_steps(&p).unwrap()[3];
        assert!(!down.binding_limit.contains("coasts"), "{down:?}");
        assert!(down.min_voltage_v < 0.0, "{down:?}");
    }

    /// Issue 15 item 5's goal: overshoot ≤ 5 % and 2 % settling ≤ 2.0 s on
    /// every large-signal step, on a board that can reverse, as the
    /// simulated board (on one that cannot, 3 → 1 m/s only coasts: 2.7 s).
    /// Without the back-calculation and the dead-zone inverse 2 → 3 m/s settled in 4.05 s and, braking,
    /// 3 → 1 m/s undershot 15 %.
    #[test]
    fn large_signal_steps_meet_the_goal() {
        let ideal = |aw: bool| {
            let mut p = ParamStore::new();
            assert!(p
                .apply_text(include_str!("../../params/sim-ideal.parm"))
                .is_empty());
            if !aw {
                p.set(P::VEL_AW_TT, 0.0).unwrap();
                p.set(P::VEL_DZ_INV, 0.0).unwrap();
            }
            p
        };
        let meets = |s: &crate::control::design::LargeSignalStep| {
            s.overshoot_pct <= 5.0 && s.settling_time_s.is_some_and(|t| t <= 2.0)
        };
        let steps = large_signal_steps(&ideal(true)).unwrap();
        for s in &steps {
            assert!(meets(s), "{s:?}");
        }
        let old = large_signal_steps(&ideal(false)).unwrap();
        assert!(!meets(&old[2]) && !meets(&old[3]), "{old:?}");
    }

    #[test]
    fn deterministic() {
        let a = velocity_step(&World::Ideal.params(), 1.0, 2.0, 3.0, None).unwrap();
        let b = velocity_step(&World::Ideal.params(), 1.0, 2.0, 3.0, None).unwrap();
        assert_eq!(a.samples, b.samples);
    }

    #[test]
    fn rejects_bad_requests() {
        assert!(velocity_step(&World::Ideal.params(), 1.0, 50.0, 10.0, None).is_err());
        assert!(curvature_step(&World::Ideal.params(), 0.0, 0.2, 10.0).is_err());
        assert!(velocity_step(&World::Ideal.params(), f64::NAN, 1.0, 10.0, None).is_err());
    }
}

/// Result of a headless mission run.
#[derive(Debug, Clone, Serialize)]
pub struct MissionReport {
    pub completed: bool,
    pub sim_time_s: f64,
    /// Wall time of the run and simulated time over it: filled where the
    /// clock is, by `app::scenario::run_mission` (0 from this module).
    pub wall_time_s: f64,
    pub speedup: f64,
    /// RMS cross-track error of the true position on the straight parts
    /// (the middle half of each leg between consecutive waypoints) (m).
    pub rms_xtrack_m: f64,
    pub max_xtrack_m: f64,
    /// Largest closest-approach distance to any waypoint (m).
    pub max_wp_miss_m: f64,
    /// Closest approach to each waypoint, in mission order (m).
    pub wp_miss_m: Vec<f64>,
    /// Waypoints reached, in the order the vehicle reported them.
    pub reached: Vec<usize>,
    /// Waypoints counted as reached on passing them outside their acceptance
    /// radius: (mission index, distance when passed in m), as reported.
    pub passed: Vec<(usize, f64)>,
    pub waypoints: usize,
    /// The same figures, named for what they are: the path the rover
    /// really drove (the simulator's truth) against the mission, whatever
    /// the vehicle believed.
    pub true_rms_xtrack_m: f64,
    pub true_max_xtrack_m: f64,
    pub true_max_wp_miss_m: f64,
    /// The straight parts as the sharp-corner goal counts them: from 20 %
    /// into each leg to 20 % before its end, so the rover must be back on
    /// the line 20 % into the leg after a corner. RMS of the true
    /// cross-track per leg, the worst leg's (m), and the largest (m).
    pub true_leg_rms_xtrack_m: f64,
    pub true_leg_max_xtrack_m: f64,
    /// That RMS for each leg, in the order driven (m).
    pub true_legs_rms_xtrack_m: Vec<f64>,
    /// Where the vehicle believed it was (the pose navigation used)
    /// against the truth, over the whole run (m).
    pub est_err_rms_m: f64,
    pub est_err_max_m: f64,
    /// Largest change of the estimate's error from one tick to the next
    /// (m): how far a correction ever moved the pose at once.
    pub est_max_step_m: f64,
    /// GNSS fixes the simulated receiver delivered, and how many of them
    /// the estimator refused (glitches, gated).
    pub gnss_fixes: u32,
    pub gnss_rejected: u32,
    /// Truth, estimate and fixes over the run (not in the JSON).
    #[serde(skip)]
    pub track: Vec<TrackPoint>,
    /// The largest distance, at any time of the run, between the true
    /// position and the mission's path as navigation planned it (the leg
    /// being driven and the one before, with the turns chosen; home before
    /// the first): an excursion cannot hide in it (m).
    pub true_max_path_dev_m: f64,
    /// Why the mission was stopped before its end (the corridor check or a
    /// failsafe), as the operator was told; `None` when it was not.
    pub stopped: Option<String>,
    /// Simulated time with a failsafe active (s).
    pub failsafe_time_s: f64,
    /// Stops AUTO came back from (FS_EKF_ACTION 3: held while the estimate
    /// was lost, then on), and the time spent held in them (s).
    pub pauses: u32,
    pub paused_time_s: f64,
    /// The receiver latency the estimator measured by the end (ms; the
    /// one it assumed when it could not tell, `null` without GNSS fusion).
    pub gnss_delay_est_ms: Option<f64>,
    /// Consistency of the filter: the normalised estimation error squared
    /// `eᵀ P⁻¹ e` of its position (2 degrees of freedom: 2 on average when
    /// its covariance is right, far above when it is overconfident), over
    /// every tick after the first fix; mean and 95th percentile (`null`
    /// without GNSS fusion).
    pub nees_mean: Option<f64>,
    pub nees_p95: Option<f64>,
    /// The latency estimate's 1σ (ms; `null` when it is not estimated).
    pub gnss_delay_sd_ms: Option<f64>,
    /// Resets of the estimate onto GNSS after `EK_RESET_TIME` of refusals.
    pub ekf_resets: u32,
    /// Fixes refused by the estimator among those outside the world's
    /// glitch (fixes the receiver got right), as a fraction of them.
    pub good_fixes_refused_fraction: Option<f64>,
    /// The world's GNSS outage, when the run drove through its end: the
    /// distance driven in it (m), the estimate's error at its end (m), and
    /// that error as a fraction of the distance.
    pub outage_driven_m: Option<f64>,
    pub outage_end_err_m: Option<f64>,
    pub outage_end_err_frac: Option<f64>,
    /// In a world with neither an outage nor a glitch (`null` otherwise):
    /// the refused share of the fixes and the estimate's largest error
    /// (m), the figures the estimator's promise for clear skies is on.
    pub clean_fixes_refused_fraction: Option<f64>,
    pub clean_est_err_max_m: Option<f64>,
    /// [`Self::true_max_path_dev_m`] in such a world: how well the rover
    /// follows its path when the estimate is as good as it gets.
    pub clean_true_max_path_dev_m: Option<f64>,
    /// The world's glitch, when the run drove through it: the largest
    /// estimate error from its start to 5 s after its end, or to the run's
    /// end if sooner (m); a glitch taken shows as metres.
    pub glitch_err_max_m: Option<f64>,
    /// The same window: how far the glitch pulled the estimate, the
    /// largest growth of its error towards the glitch (North, as the
    /// simulator jumps it) past where it was at the glitch's start, or past
    /// the truth when it was on the other side then (m). An estimate still
    /// settling after an outage shows in the figure above, not in this one
    /// (its correction by the good fixes after a glitch that started in the
    /// outage moved it towards the glitch's side, and was counted as the
    /// glitch's pull of up to 0.75 m): this is "was the glitch taken".
    pub glitch_pull_m: Option<f64>,
    /// With a fence loaded (`null` without): the least room the true
    /// position ever had to the allowed side of every zone (m; negative:
    /// it crossed a boundary), and how many times it crossed one.
    pub true_fence_room_min_m: Option<f64>,
    pub true_fence_crossings: Option<u32>,
    /// Breaches the vehicle declared (FENCE_STATUS's count).
    pub fence_breaches: Option<u32>,
    /// What the vehicle told the operator (STATUSTEXT), with the time (not
    /// in the JSON).
    #[serde(skip)]
    pub texts: Vec<(f64, String)>,
}

/// One tick of a mission run, for plots and tests.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrackPoint {
    pub time_s: f64,
    pub true_ne_m: (f64, f64),
    pub est_ne_m: (f64, f64),
    /// A fix that arrived this tick (its position, N/E of home).
    pub fix_ne_m: Option<(f64, f64)>,
    /// Distance rolled so far (truth) (m).
    pub path_m: f64,
    /// The filter's own horizontal position error, 1σ (m; NaN without it).
    pub pos_sd_m: f64,
    /// The receiver latency the filter fuses fixes at (s; NaN without it).
    pub gnss_delay_s: f64,
    /// The filter's own position, before the output's smoothing (N, E).
    pub filter_ne_m: (f64, f64),
    /// The true position's distance from the path navigation plans (m;
    /// see [`MissionReport::true_max_path_dev_m`]).
    pub true_path_dev_m: f64,
    /// The speed loop's reference after its limits (m/s) and the voltage
    /// it asked of the motor (V).
    pub speed_ref_mps: f64,
    pub voltage_v: f64,
}

/// How long the rover must stay at rest after the mission for a run to end (s).
const REST_AT_END_S: f64 = 1.0;

/// How long a mission run waits for a usable estimate before arming anyway
/// (and being refused with the reason) (s).
const ESTIMATE_WAIT_S: f64 = 30.0;

/// Drive a mission headless in lockstep: the full autopilot (odometry,
/// loops, navigation, mission logic) against the simulator.
pub fn run_mission(
    params: &ParamStore,
    items: Vec<crate::mission::MissionItem>,
    max_sim_s: f64,
) -> Result<MissionReport, ScenarioError> {
    run_mission_fenced(params, items, Vec::new(), max_sim_s)
}

/// [`run_mission`] with the fence list `fence` loaded (empty: none;
/// enforced as `FENCE_ENABLE` and `FENCE_TYPE` say, routed round as
/// `OA_TYPE` says), and the true path measured against its zones.
pub fn run_mission_fenced(
    params: &ParamStore,
    items: Vec<crate::mission::MissionItem>,
    fence: Vec<crate::mission::MissionItem>,
    max_sim_s: f64,
) -> Result<MissionReport, ScenarioError> {
    use crate::mission::Command;
    use crate::navigation::geo::GeoPoint;
    use crate::vehicle::{Autopilot, Mode};
    if items.len() < 2 {
        return Err(ScenarioError::Invalid(
            "the mission has no items after home".into(),
        ));
    }
    let home = GeoPoint::new(items[0].lat_deg(), items[0].lon_deg(), items[0].z as f64);
    let period = params.get(P::LOOP_PERIOD);
    let home_frame = crate::navigation::geo::LocalFrame::new(home);
    let mut sim = RoverSim::new(SimConfig::from_params(params))?;
    // Start facing the first waypoint, as a user would place the rover.
    let first = items
        .iter()
        .skip(1)
        .find(|i| i.kind() == Some(Command::Waypoint) && (i.x != 0 || i.y != 0));
    let yaw = first
        .map(|w| {
            let (n, e) = home.ne_to(&GeoPoint::new(w.lat_deg(), w.lon_deg(), 0.0));
            e.atan2(n)
        })
        .unwrap_or(0.0);
    sim.set_pose(0.0, 0.0, yaw);
    let mut ap = Autopilot::new(params.clone(), home, yaw);
    // The truth's own copy of the zones, to measure the true path against.
    let zones = if fence.is_empty() {
        None
    } else {
        Some(
            crate::mission::fence::Fence::from_items(fence.clone(), &home_frame)
                .map_err(|e| ScenarioError::Invalid(format!("fence {e}")))?,
        )
    };
    if zones.is_some() {
        ap.set_fence(fence)
            .map_err(|r| ScenarioError::Invalid(r.to_string()))?;
    }
    ap.load_mission(items.clone());
    // The board as the simulated one introduces itself under SITL: whether
    // it can reverse decides how stops are planned (braking or coasting),
    // so the lockstep and SITL drive the same rover.
    let board = crate::vehicle::BoardStatus {
        healthy: true,
        can_reverse: Some(params.get(P::SIM_BRD_REVERSE) != 0.0),
        ..Default::default()
    };
    // The world's receiver on an in-memory wire to the same driver the
    // rover and SITL use (detection, UBX decoding, delay compensation).
    let mut gnss = crate::sim::gnss_receiver::WiredGnss::new(
        crate::sim::GnssConfig::from_params(params),
        home,
    );
    let mut driver = crate::gnss::GnssDriver::new(ap.config().gnss);
    if gnss.present() {
        driver.on_port_opened(0.0);
    }
    let mut track = Vec::with_capacity((max_sim_s / period).clamp(0.0, 200_000.0) as usize);
    let (mut err_sq, mut err_n, mut err_max, mut step_max) = (0.0, 0usize, 0.0f64, 0.0f64);
    let mut last_err: Option<(f64, f64)> = None;
    let mut fixes = 0u32;
    // The world's glitch window, in receiver epochs (s): fixes inside it
    // are the receiver's fault, not the estimator's.
    let glitch =
        (params.get(P::SIM_GPS_GLT_T) > 0.0 && params.get(P::SIM_GPS_GLT_LEN) > 0.0).then(|| {
            let t0 = params.get(P::SIM_GPS_GLT_T);
            (t0, t0 + params.get(P::SIM_GPS_GLT_LEN))
        });
    let (mut good_fixes, mut good_refused) = (0u32, 0u32);
    // The tick before the first of the glitch's fixes reached the
    // estimator (an outage may hide some or all of them).
    let mut first_glitched_s: Option<f64> = None;
    let mut nees: Vec<f64> = Vec::new();
    let mut texts = Vec::new();
    let mut act = Actuation::default();
    // Waypoint positions (local N, E) in mission order.
    let wps: Vec<(usize, (f64, f64))> = items
        .iter()
        .enumerate()
        .skip(1)
        .filter(|(_, i)| {
            i.kind()
                .is_some_and(|c| c.has_position() && c != Command::DoSetHome)
                && (i.x != 0 || i.y != 0)
        })
        .map(|(k, i)| {
            (
                k,
                home_frame.ne_to(&GeoPoint::new(i.lat_deg(), i.lon_deg(), 0.0)),
            )
        })
        .collect();
    let mut miss = vec![f64::INFINITY; wps.len()];
    let mut sq = 0.0;
    let mut n_sq = 0usize;
    let mut max_x: f64 = 0.0;
    // Per leg, 20–80 %: (sum of squares, samples), and the largest.
    let (mut leg_sq, mut leg_n) = (0.0, 0usize);
    let mut leg_max = 0.0f64;
    let mut legs_rms = Vec::new();
    let mut reached = Vec::new();
    let mut passed = Vec::new();
    let mut t = 0.0;
    let mut armed = false;
    let mut completed = false;
    // How long the rover has been at rest with the mission over (s).
    let mut rested_s = 0.0;
    // Where the leg being driven starts: home, then each waypoint as it is
    // reached (so that legs after a DO_JUMP are measured as driven).
    let mut leg_start = (0.0, 0.0);
    let mut stopped: Option<String> = None;
    let mut stop_reason: Option<String> = None;
    let mut failsafe_s = 0.0;
    let mut path_now: Vec<crate::navigation::path::Segment> = Vec::new();
    let mut path_before: Vec<crate::navigation::path::Segment> = Vec::new();
    let mut path_dev_max = 0.0f64;
    let (mut fence_room_min, mut fence_crossings, mut outside) = (f64::INFINITY, 0u32, false);
    let (mut pauses, mut paused_s) = (0u32, 0.0f64);
    while t < max_sim_s {
        let sample = sim.step(&act, period);
        t += period;
        let mut fix = None;
        if gnss.present() {
            while let Some(b) = driver.poll_transmit(t) {
                gnss.on_bytes(&b);
            }
            for (at_s, bytes) in gnss.step(t, sim.truth()) {
                driver.on_bytes(at_s, &bytes);
            }
            driver.update(t);
            while let Some(f) = driver.poll_fix() {
                ap.set_gnss_stamp_delay_s(driver.delay_s());
                let refused_before = ap.ekf().status().rejected;
                ap.gnss_fix(&f);
                fixes += 1;
                // The fix's epoch, within a second: the glitch's window
                // widened by the largest latency.
                let in_glitch = glitch.is_some_and(|(a, b)| f.time_s >= a && f.time_s <= b + 1.0);
                if in_glitch && first_glitched_s.is_none() {
                    // One of the glitch's, not a good fix of its last second:
                    // further from the truth than half the jump.
                    let off = home_frame.ne_to(&f.position);
                    let tr = sim.truth();
                    let miss = (off.0 - tr.north_m).hypot(off.1 - tr.east_m);
                    if miss > 0.5 * params.get(P::SIM_GPS_GLT_M).abs() {
                        // The tick before it: the estimate it found.
                        first_glitched_s = Some(t - period);
                    }
                }
                if !in_glitch && ap.estimator_on() {
                    good_fixes += 1;
                    if ap.ekf().status().rejected > refused_before {
                        good_refused += 1;
                    }
                }
                fix = Some(f);
            }
        }
        ap.board_status(board.clone());
        act = ap.step(t, Some(&sample));
        // With GNSS fusion on, the rover waits (as an operator would) until
        // the estimate is usable; a world without fixes never gets there.
        let ready = !ap.estimator_on() || ap.ekf().usable();
        if !armed && (ready || t > ESTIMATE_WAIT_S) {
            ap.arm(false)
                .map_err(|r| ScenarioError::Invalid(r.to_string()))?;
            ap.set_mode(Mode::Auto)
                .map_err(|r| ScenarioError::Invalid(r.to_string()))?;
            armed = true;
        }
        {
            let tr = sim.truth();
            let snap = ap.snapshot();
            let e = (snap.north_m - tr.north_m, snap.east_m - tr.east_m);
            let d_sq = e.0 * e.0 + e.1 * e.1;
            let d = d_sq.sqrt();
            err_sq += d_sq;
            err_n += 1;
            err_max = err_max.max(d);
            if let Some(l) = last_err {
                let (sn, se) = (e.0 - l.0, e.1 - l.1);
                step_max = step_max.max((sn * sn + se * se).sqrt());
            }
            last_err = Some(e);
            if ap.estimator_on() && ap.ekf().status().aligned {
                let (fn_, fe, _) = ap.ekf().filter_pose();
                let c = ap.ekf().position_covariance();
                let (a, b) = (fn_ - tr.north_m, fe - tr.east_m);
                let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
                if det > 0.0 {
                    let q = (c[1][1] * a * a - 2.0 * c[0][1] * a * b + c[0][0] * b * b) / det;
                    nees.push(q);
                }
            }
            track.push(TrackPoint {
                time_s: t,
                true_ne_m: (tr.north_m, tr.east_m),
                est_ne_m: (snap.north_m, snap.east_m),
                fix_ne_m: fix.map(|f| home_frame.ne_to(&f.position)),
                path_m: sim.path_m(),
                pos_sd_m: if ap.estimator_on() {
                    ap.ekf().status().pos_sd_m
                } else {
                    f64::NAN
                },
                gnss_delay_s: if ap.estimator_on() {
                    ap.ekf().status().gnss_delay_s
                } else {
                    f64::NAN
                },
                filter_ne_m: {
                    let (n, e, _) = ap.ekf().filter_pose();
                    (n, e)
                },
                true_path_dev_m: f64::NAN,
                speed_ref_mps: snap.output.velocity.speed_ref_mps,
                voltage_v: snap.output.velocity.voltage_v,
            });
        }
        for e in ap.drain_nav_events() {
            match e {
                crate::vehicle::nav::NavEvent::Reached(n) => {
                    reached.push(n);
                    if leg_n > 0 {
                        legs_rms.push((leg_sq / leg_n as f64).sqrt());
                    }
                    (leg_sq, leg_n) = (0.0, 0);
                    if let Some((_, w)) = wps.iter().find(|(k, _)| *k == n) {
                        leg_start = *w;
                    }
                }
                crate::vehicle::nav::NavEvent::Passed { seq, miss_m } => passed.push((seq, miss_m)),
                crate::vehicle::nav::NavEvent::Complete => completed = true,
                _ => {}
            }
        }
        for a in ap.drain_announcements() {
            texts.push((t, a.to_string()));
            use crate::vehicle::Announcement as A;
            match &a {
                A::LeftCorridor { .. } | A::Failsafe { .. } if armed => {
                    stop_reason = Some(a.to_string());
                }
                _ => {}
            }
        }
        // Stopped: AUTO left by the corridor or a failsafe (one that lets
        // AUTO go on, reporting only, stops nothing). A stop that AUTO
        // comes back from (FS_EKF_ACTION 3) is a pause: counted, not kept.
        if armed && !completed && stopped.is_none() && ap.mode() != Mode::Auto {
            stopped = stop_reason.take();
        }
        if stopped.is_some() && ap.mode() == Mode::Auto {
            stopped = None;
            pauses += 1;
        }
        if ap.resume_pending() {
            paused_s += period;
        }
        if !ap.failsafes_active().is_empty() {
            failsafe_s += period;
        }
        let tr = *sim.truth();
        // The path navigation plans now, and the one before it: the true
        // position's distance to the nearest of them.
        if ap.nav_path() != path_now.as_slice() && !ap.nav_path().is_empty() {
            path_before = std::mem::take(&mut path_now);
            path_now.extend_from_slice(ap.nav_path());
        }
        {
            let p = (tr.east_m, tr.north_m);
            let d = crate::navigation::path::Segment::nearest_distance_m(
                path_now.iter().chain(path_before.iter()),
                p,
            );
            let d = if d.is_finite() {
                d
            } else {
                tr.north_m.hypot(tr.east_m)
            };
            path_dev_max = path_dev_max.max(d);
            if let Some(last) = track.last_mut() {
                last.true_path_dev_m = d;
            }
            if let Some(z) = &zones {
                let room = z.room(p).room_m;
                fence_room_min = fence_room_min.min(room);
                if room < 0.0 && !outside {
                    fence_crossings += 1;
                }
                outside = room < 0.0;
            }
        }
        for (k, (_, w)) in wps.iter().enumerate() {
            // Squared here, the root taken once at the end.
            let (dn, de) = (tr.north_m - w.0, tr.east_m - w.1);
            miss[k] = miss[k].min(dn * dn + de * de);
        }
        // Cross-track against the leg being driven (last waypoint reached → current target).
        let cur = ap.mission_current();
        if let Some(pos) = wps.iter().position(|(k, _)| *k == cur) {
            {
                let a = leg_start;
                let b = wps[pos].1;
                let (dn, de) = (b.0 - a.0, b.1 - a.1);
                let len = (dn * dn + de * de).sqrt();
                if len > 1e-6 {
                    let (rn, re) = (tr.north_m - a.0, tr.east_m - a.1);
                    let along = (rn * dn + re * de) / len;
                    let x = (rn * de - re * dn) / len;
                    if along > 0.25 * len && along < 0.75 * len {
                        sq += x * x;
                        n_sq += 1;
                        max_x = max_x.max(x.abs());
                    }
                    if along > 0.2 * len && along < 0.8 * len {
                        leg_sq += x * x;
                        leg_n += 1;
                        leg_max = leg_max.max(x.abs());
                    }
                }
            }
        }
        // The run ends once the rover has stayed at rest for a while with the
        // mission over: at the first still tick it may only be pausing
        // before it creeps the last centimetres onto the final waypoint.
        if (completed || (stopped.is_some() && !ap.resume_pending())) && tr.speed_mps.abs() < 0.02 {
            rested_s += period;
            if rested_s >= REST_AT_END_S {
                break;
            }
        } else {
            rested_s = 0.0;
        }
    }
    for m in miss.iter_mut() {
        *m = m.sqrt();
    }
    let rms_x = if n_sq > 0 {
        (sq / n_sq as f64).sqrt()
    } else {
        0.0
    };
    let max_miss = miss.iter().cloned().fold(0.0, f64::max);
    if leg_n > 0 {
        legs_rms.push((leg_sq / leg_n as f64).sqrt());
    }
    let nees_mean = (!nees.is_empty()).then(|| nees.iter().sum::<f64>() / nees.len() as f64);
    let nees_p95 = (!nees.is_empty()).then(|| {
        nees.sort_by(|a, b| a.total_cmp(b));
        let i = ((nees.len() as f64 * 0.95).ceil() as usize).clamp(1, nees.len()) - 1;
        nees[i]
    });
    let st = ap.ekf().status();
    let at = |time_s: f64| track.iter().find(|tp| tp.time_s >= time_s);
    let tp_err =
        |tp: &TrackPoint| (tp.est_ne_m.0 - tp.true_ne_m.0).hypot(tp.est_ne_m.1 - tp.true_ne_m.1);
    let outage = {
        let (t0, len) = (params.get(P::SIM_GPS_OUT_T), params.get(P::SIM_GPS_OUT_LEN));
        match (t0 > 0.0 && len > 0.0, at(t0), at(t0 + len)) {
            (true, Some(a), Some(b)) => Some((b.path_m - a.path_m, tp_err(b))),
            _ => None,
        }
    };
    // From the first of the glitch's fixes the estimator saw: before it
    // (in an outage) the estimate drifts on the odometry alone.
    let glitch_seen = glitch.and_then(|(_, b)| first_glitched_s.map(|a| (a, b)));
    let glitch_pull_m = glitch_seen.and_then(|(a, b)| {
        let last = track.last()?;
        let start = at(a)?;
        let north = |tp: &TrackPoint| tp.est_ne_m.0 - tp.true_ne_m.0;
        let sign = params.get(P::SIM_GPS_GLT_M).signum();
        let from = (sign * north(start)).max(0.0);
        (last.time_s > b).then(|| {
            track
                .iter()
                .filter(|tp| tp.time_s >= a && tp.time_s <= b + 5.0)
                .map(|tp| sign * north(tp) - from)
                .fold(0.0, f64::max)
        })
    });
    let glitch_err_max_m = glitch_seen.and_then(|(a, b)| {
        let last = track.last()?;
        (last.time_s > b).then(|| {
            track
                .iter()
                .filter(|tp| tp.time_s >= a && tp.time_s <= b + 5.0)
                .map(tp_err)
                .fold(0.0, f64::max)
        })
    });
    let clean = glitch.is_none()
        && !(params.get(P::SIM_GPS_OUT_T) > 0.0 && params.get(P::SIM_GPS_OUT_LEN) > 0.0);
    let good_refused_fraction =
        (good_fixes > 0).then(|| f64::from(good_refused) / f64::from(good_fixes));
    Ok(MissionReport {
        good_fixes_refused_fraction: good_refused_fraction,
        clean_fixes_refused_fraction: good_refused_fraction.filter(|_| clean),
        clean_est_err_max_m: (clean && ap.estimator_on()).then_some(err_max),
        clean_true_max_path_dev_m: clean.then_some(path_dev_max),
        outage_driven_m: outage.map(|o| o.0),
        outage_end_err_m: outage.map(|o| o.1),
        // Under 5 m driven the fraction says nothing.
        outage_end_err_frac: outage.filter(|o| o.0 >= 5.0).map(|o| o.1 / o.0),
        glitch_err_max_m,
        glitch_pull_m,
        true_fence_room_min_m: zones.as_ref().map(|_| fence_room_min),
        true_fence_crossings: zones.as_ref().map(|_| fence_crossings),
        fence_breaches: zones
            .as_ref()
            .map(|_| u32::from(ap.fence_status().breaches)),
        gnss_delay_est_ms: ap.estimator_on().then_some(st.gnss_delay_s * 1000.0),
        nees_mean,
        nees_p95,
        gnss_delay_sd_ms: (ap.estimator_on() && st.gnss_delay_sd_s.is_finite())
            .then_some(st.gnss_delay_sd_s * 1000.0),
        ekf_resets: st.resets,
        texts,
        true_leg_rms_xtrack_m: legs_rms.iter().cloned().fold(0.0, f64::max),
        true_leg_max_xtrack_m: leg_max,
        true_legs_rms_xtrack_m: legs_rms,
        true_rms_xtrack_m: rms_x,
        true_max_xtrack_m: max_x,
        true_max_wp_miss_m: max_miss,
        est_err_rms_m: if err_n > 0 {
            (err_sq / err_n as f64).sqrt()
        } else {
            0.0
        },
        est_err_max_m: err_max,
        est_max_step_m: step_max,
        gnss_fixes: fixes,
        gnss_rejected: ap.ekf().status().rejected,
        track,
        completed,
        sim_time_s: t,
        // The wall clock is the edge's (`app::scenario::run_mission`).
        wall_time_s: 0.0,
        speedup: 0.0,
        rms_xtrack_m: if n_sq > 0 {
            (sq / n_sq as f64).sqrt()
        } else {
            0.0
        },
        max_xtrack_m: max_x,
        max_wp_miss_m: miss.iter().cloned().fold(0.0, f64::max),
        wp_miss_m: miss,
        reached,
        passed,
        waypoints: wps.len(),
        true_max_path_dev_m: path_dev_max,
        stopped,
        failsafe_time_s: failsafe_s,
        pauses,
        paused_time_s: paused_s,
    })
}
