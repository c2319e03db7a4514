//! Open-loop experiments on the SITL plant: the rover drives straight with a
//! voltage (duty) excitation around an operating point, and every loop
//! period the applied voltage and the measured speed are logged.
//!
//! The rover first sits in steady state at the operating-point voltage; the
//! excitation starts at `start_s` (so the log begins with a stretch of the
//! operating point, from which the identification takes its baseline):
//!
//! * step: `V₀ + A` from `start_s` on (the paper's +5 V and +10 V steps above 11 V);
//! * ramp: from `V₀` up by `A` volts over `ramp_s`, then held;
//! * sine: `V₀ + A sin(2πf (t − start_s))` (the paper's 0.125 Hz);
//! * PRBS: `V₀ ± A`, a maximal-length 9-bit pseudo-random binary sequence
//!   with a clock period of `prbs_clock_s`, its phase set by the seed.
//!
//! The sine and the PRBS can be centred `offset_v` above the operating
//! point (`V₀ + offset + …`), so that a large excitation stays above the
//! motor's dead zone (at the 11 V operating point the simulated motor stops
//! below 7.67 V: a symmetric excitation there is linear only up to ±3.3 V).
//!
//! Speed measurement ([`SpeedSource`]):
//! * `Truth` (default): the simulator's true speed at the sample instant plus
//!   white Gaussian noise of `noise_mps` (seeded) — an ideal speed sensor.
//! * `Odometry`: the rear-wheel encoder counts through
//!   [`crate::estimation::odometry::Odometry`], as the autopilot measures it,
//!   plus the same noise. The encoder speed is the mean over the last
//!   period, which lags the sample instant by half a period: a model
//!   identified from it has about `T/2` (0.025 s) more delay.
//!
//! Row k of the log: time `kT`, voltage applied over `[kT, (k+1)T)`, speed
//! measured at `kT`.

use super::log::{ExperimentLog, LogRow};
use super::IdentError;
use crate::estimation::odometry::{Odometry, OdometryConfig};
use crate::params::{ParamStore, P};
use crate::sim::{Actuation, RoverSim, SimConfig};
use rand::rngs::SmallRng;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::collections::BTreeMap;

/// The excitation signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Excitation {
    Step,
    Ramp,
    Sine,
    Prbs,
}

impl Excitation {
    pub fn name(self) -> &'static str {
        match self {
            Excitation::Step => "step",
            Excitation::Ramp => "ramp",
            Excitation::Sine => "sine",
            Excitation::Prbs => "prbs",
        }
    }
}

impl std::str::FromStr for Excitation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "step" => Ok(Excitation::Step),
            "ramp" => Ok(Excitation::Ramp),
            "sine" => Ok(Excitation::Sine),
            "prbs" => Ok(Excitation::Prbs),
            other => Err(format!(
                "unknown excitation {other:?} (step, ramp, sine, prbs)"
            )),
        }
    }
}

/// Where the logged speed comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedSource {
    /// True speed at the sample instant + noise.
    Truth,
    /// Rear-wheel encoder odometry (mean over the last period) + noise.
    Odometry,
}

impl SpeedSource {
    pub fn name(self) -> &'static str {
        match self {
            SpeedSource::Truth => "truth",
            SpeedSource::Odometry => "odometry",
        }
    }
}

/// Everything that defines an experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentOptions {
    pub excitation: Excitation,
    /// Excitation amplitude (V).
    pub amplitude_v: f64,
    /// Centre of the sine and PRBS excitations above the operating point (V).
    pub offset_v: f64,
    /// Sine frequency (Hz).
    pub frequency_hz: f64,
    /// PRBS clock period (s).
    pub prbs_clock_s: f64,
    /// Ramp duration (s); `None`: half of the excitation time.
    pub ramp_s: Option<f64>,
    /// Total record length (s).
    pub duration_s: f64,
    /// Time at the operating point before the excitation starts (s).
    pub start_s: f64,
    /// Operating-point voltage V₀ (V).
    pub operating_point_v: f64,
    /// Standard deviation of the measurement noise (m/s).
    pub noise_mps: f64,
    pub seed: u64,
    pub speed_source: SpeedSource,
    /// Simulator and loop-period parameters.
    pub params: ParamStore,
}

impl Default for ExperimentOptions {
    fn default() -> Self {
        ExperimentOptions {
            excitation: Excitation::Step,
            amplitude_v: 5.0,
            offset_v: 0.0,
            frequency_hz: 0.125,
            prbs_clock_s: 0.3,
            ramp_s: None,
            duration_s: 30.0,
            start_s: 2.0,
            operating_point_v: 11.0,
            noise_mps: 0.0,
            seed: 1,
            speed_source: SpeedSource::Truth,
            // The rig: the identified plant alone (the paper's experiment).
            params: crate::params::World::Ideal.params(),
        }
    }
}

/// A maximal-length 9-bit LFSR (x⁹ + x⁵ + 1): period 511.
struct Lfsr(u16);

impl Lfsr {
    fn new(seed: u64) -> Self {
        let s = (seed % 511) as u16 + 1; // never the all-zero state
        Lfsr(s)
    }
    fn next_bit(&mut self) -> bool {
        let bit = ((self.0 >> 8) ^ (self.0 >> 4)) & 1;
        self.0 = ((self.0 << 1) | bit) & 0x1ff;
        bit == 1
    }
}

impl ExperimentOptions {
    fn validate(&self) -> Result<(), IdentError> {
        let pos = |v: f64, name: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(IdentError::Invalid(format!(
                    "{name} must be positive and finite, got {v}"
                )))
            }
        };
        pos(self.duration_s, "duration")?;
        if !(self.amplitude_v.is_finite() && self.offset_v.is_finite()) {
            return Err(IdentError::Invalid(
                "amplitude and offset must be finite".into(),
            ));
        }
        if !(self.start_s.is_finite() && self.start_s >= 0.0 && self.start_s < self.duration_s) {
            return Err(IdentError::Invalid(format!(
                "start time {} must be in [0, duration)",
                self.start_s
            )));
        }
        if !(self.operating_point_v.is_finite() && self.operating_point_v >= 0.0) {
            return Err(IdentError::Invalid("operating point must be ≥ 0 V".into()));
        }
        if !(self.noise_mps.is_finite() && self.noise_mps >= 0.0) {
            return Err(IdentError::Invalid("noise must be ≥ 0".into()));
        }
        match self.excitation {
            Excitation::Sine => pos(self.frequency_hz, "frequency")?,
            Excitation::Prbs => pos(self.prbs_clock_s, "PRBS clock period")?,
            Excitation::Ramp => {
                if let Some(r) = self.ramp_s {
                    pos(r, "ramp time")?;
                }
            }
            Excitation::Step => {}
        }
        if self.duration_s / self.params.get(P::LOOP_PERIOD) > super::log::MAX_ROWS as f64 {
            return Err(IdentError::Invalid("experiment too long".into()));
        }
        Ok(())
    }

    /// The voltage commanded at time `t` (before the duty limits).
    fn voltage_at(&self, t: f64, prbs_level: f64) -> f64 {
        let v0 = self.operating_point_v;
        let a = self.amplitude_v;
        if t < self.start_s - 1e-9 {
            return v0;
        }
        let te = t - self.start_s;
        match self.excitation {
            Excitation::Step => v0 + a,
            Excitation::Ramp => {
                let ramp = self
                    .ramp_s
                    .unwrap_or(0.5 * (self.duration_s - self.start_s));
                v0 + a * (te / ramp).clamp(0.0, 1.0)
            }
            Excitation::Sine => {
                v0 + self.offset_v + a * (std::f64::consts::TAU * self.frequency_hz * te).sin()
            }
            Excitation::Prbs => v0 + self.offset_v + a * prbs_level,
        }
    }
}

/// Run the experiment on the simulator and return its log.
pub fn run_experiment(opts: &ExperimentOptions) -> Result<ExperimentLog, IdentError> {
    opts.validate()?;
    let p = &opts.params;
    let period = p.get(P::LOOP_PERIOD);
    let cfg = SimConfig::from_params(p);
    let bus = cfg.bus_v;
    let mut sim = RoverSim::new(cfg)?;
    sim.settle_at_speed(opts.operating_point_v.min(bus));
    let mut odo = Odometry::new(OdometryConfig {
        counts_per_rev: p.get(P::ENC_CPR),
        wheel_radius_m: p.get(P::WHL_RADIUS),
        track_m: p.get(P::VEH_TRACK),
        min_speed_for_curvature_mps: p.get(P::CRV_MIN_SPEED),
    });
    let s0 = sim.sample();
    odo.update(s0.left_counts, s0.right_counts, period);
    let mut rng = SmallRng::seed_from_u64(opts.seed);
    let noise = if opts.noise_mps > 0.0 {
        Normal::new(0.0, opts.noise_mps).ok()
    } else {
        None
    };
    let mut lfsr = Lfsr::new(opts.seed);
    let mut prbs_level = 1.0;
    let mut next_clock = opts.start_s;
    let n = (opts.duration_s / period).round() as usize;
    let mut rows = Vec::with_capacity(n);
    // Odometry speed reported at t_k is the mean over [t_{k−1}, t_k]; at
    // t_0 the rover has been at the operating point for ever.
    let mut odo_speed = sim.truth().speed_mps;
    for k in 0..n {
        let t = k as f64 * period;
        if opts.excitation == Excitation::Prbs {
            while t >= next_clock - 1e-9 {
                prbs_level = if lfsr.next_bit() { 1.0 } else { -1.0 };
                next_clock += opts.prbs_clock_s;
            }
        }
        let truth = sim.truth().speed_mps;
        let clean = match opts.speed_source {
            SpeedSource::Truth => truth,
            SpeedSource::Odometry => odo_speed,
        };
        let measured = clean + noise.map(|d| d.sample(&mut rng)).unwrap_or(0.0);
        let duty = (opts.voltage_at(t, prbs_level) / bus).clamp(0.0, 1.0);
        let applied = duty * bus;
        rows.push(LogRow {
            time_s: t,
            voltage_v: applied,
            speed_mps: measured,
            true_speed_mps: Some(truth),
        });
        let s = sim.step(
            &Actuation {
                duty,
                steer_cmd: 0.0,
            },
            period,
        );
        odo_speed = odo.update(s.left_counts, s.right_counts, period).speed_mps;
    }
    let mut meta = BTreeMap::new();
    meta.insert("excitation".into(), opts.excitation.name().into());
    meta.insert("amplitude_v".into(), format!("{}", opts.amplitude_v));
    if opts.offset_v != 0.0 {
        meta.insert("offset_v".into(), format!("{}", opts.offset_v));
    }
    meta.insert(
        "operating_point_v".into(),
        format!("{}", opts.operating_point_v),
    );
    meta.insert("start_s".into(), format!("{}", opts.start_s));
    meta.insert("sample_s".into(), format!("{period}"));
    meta.insert("noise_mps".into(), format!("{}", opts.noise_mps));
    meta.insert("seed".into(), format!("{}", opts.seed));
    meta.insert("speed_source".into(), opts.speed_source.name().into());
    match opts.excitation {
        Excitation::Sine => {
            meta.insert("frequency_hz".into(), format!("{}", opts.frequency_hz));
        }
        Excitation::Prbs => {
            meta.insert("prbs_clock_s".into(), format!("{}", opts.prbs_clock_s));
        }
        Excitation::Ramp => {
            let r = opts
                .ramp_s
                .unwrap_or(0.5 * (opts.duration_s - opts.start_s));
            meta.insert("ramp_s".into(), format!("{r}"));
        }
        Excitation::Step => {}
    }
    Ok(ExperimentLog { meta, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_experiment_settles_to_map_speed() {
        let log = run_experiment(&ExperimentOptions::default()).unwrap();
        assert_eq!(log.rows.len(), 600);
        let first = log.rows[0];
        assert!((first.voltage_v - 11.0).abs() < 1e-9);
        assert!((first.speed_mps - 1.0).abs() < 1e-9);
        // The step at 2 s: the speed moves only after the 0.3 s delay.
        let k0 = 40;
        assert!((log.rows[k0].voltage_v - 16.0).abs() < 1e-9);
        assert!((log.rows[k0 + 6].speed_mps - 1.0).abs() < 1e-9);
        assert!(log.rows[k0 + 7].speed_mps > 1.0);
        let last = log.rows.last().unwrap();
        assert!((last.speed_mps - 2.5).abs() < 1e-3, "{}", last.speed_mps);
        assert_eq!(log.meta["excitation"], "step");
    }

    #[test]
    fn odometry_lags_half_a_period() {
        let opts = ExperimentOptions {
            speed_source: SpeedSource::Odometry,
            ..Default::default()
        };
        let log = run_experiment(&opts).unwrap();
        let last = log.rows.last().unwrap();
        assert!((last.speed_mps - 2.5).abs() < 0.02, "{}", last.speed_mps);
        // During the rise the period mean trails the instantaneous speed.
        let r = log.rows[60];
        assert!(r.speed_mps < r.true_speed_mps.unwrap());
    }

    #[test]
    fn prbs_switches_between_two_levels_and_is_seeded() {
        let opts = ExperimentOptions {
            excitation: Excitation::Prbs,
            amplitude_v: 3.0,
            noise_mps: 0.02,
            ..Default::default()
        };
        let a = run_experiment(&opts).unwrap();
        let b = run_experiment(&opts).unwrap();
        assert_eq!(a, b);
        let levels: Vec<f64> = a.rows[40..].iter().map(|r| r.voltage_v).collect();
        assert!(levels
            .iter()
            .all(|v| (v - 8.0).abs() < 1e-9 || (v - 14.0).abs() < 1e-9));
        assert!(levels.iter().any(|v| (v - 8.0).abs() < 1e-9));
        assert!(levels.iter().any(|v| (v - 14.0).abs() < 1e-9));
    }

    #[test]
    fn sine_and_ramp_shapes() {
        let sine = run_experiment(&ExperimentOptions {
            excitation: Excitation::Sine,
            amplitude_v: 2.0,
            ..Default::default()
        })
        .unwrap();
        // A quarter period (2 s) after the start: the crest.
        assert!((sine.rows[80].voltage_v - 13.0).abs() < 1e-9);
        let ramp = run_experiment(&ExperimentOptions {
            excitation: Excitation::Ramp,
            amplitude_v: 4.0,
            ramp_s: Some(4.0),
            ..Default::default()
        })
        .unwrap();
        assert!((ramp.rows[80].voltage_v - 13.0).abs() < 1e-9);
        assert!((ramp.rows[200].voltage_v - 15.0).abs() < 1e-9);
    }

    #[test]
    fn rejects_bad_options() {
        let bad = ExperimentOptions {
            duration_s: -1.0,
            ..Default::default()
        };
        assert!(run_experiment(&bad).is_err());
        let bad = ExperimentOptions {
            excitation: Excitation::Sine,
            frequency_hz: 0.0,
            ..Default::default()
        };
        assert!(run_experiment(&bad).is_err());
    }
}
