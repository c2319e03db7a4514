//! Open-loop identification experiments on the vehicle itself
//! (`MAV_CMD_USER_1`): the motor voltage follows an excitation around an
//! operating point while the steering holds straight, and the loop log
//! records it for `trikepilot identify`. Pure: stepped with the time the
//! autopilot passes in.
//!
//! Timeline from the start time `t₀`: `settle_s` at the operating-point
//! voltage `V₀` (the baseline the identification takes its operating point
//! from), then `duration_s` of excitation, then done. Excitations, with
//! `τ` the time since the excitation began:
//!
//! * step: `V₀ + A`;
//! * ramp: `V₀ + A·min(1, τ/(duration/2))` (up over the first half, then held);
//! * sine: `V₀ + offset + A sin(2π f τ)`;
//! * PRBS: `V₀ + offset ± A` from a 9-bit maximal-length sequence, clocked
//!   at `f` (Hz; 5 Hz, a 0.2 s clock, when `f` is 0).

/// The excitation kinds, numbered as in `MAV_CMD_USER_1` param1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExperimentKind {
    Step = 1,
    Ramp = 2,
    Sine = 3,
    Prbs = 4,
}

impl ExperimentKind {
    pub fn from_number(n: f64) -> Option<Self> {
        [
            ExperimentKind::Step,
            ExperimentKind::Ramp,
            ExperimentKind::Sine,
            ExperimentKind::Prbs,
        ]
        .into_iter()
        .find(|k| *k as u8 as f64 == n)
    }

    pub fn name(self) -> &'static str {
        match self {
            ExperimentKind::Step => "step",
            ExperimentKind::Ramp => "ramp",
            ExperimentKind::Sine => "sine",
            ExperimentKind::Prbs => "PRBS",
        }
    }
}

/// What to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExperimentSpec {
    pub kind: ExperimentKind,
    pub amplitude_v: f64,
    /// Sine frequency or PRBS clock rate (Hz).
    pub frequency_hz: f64,
    /// Excitation time after the settling stretch (s).
    pub duration_s: f64,
    /// Operating-point voltage V₀ (V).
    pub operating_v: f64,
    /// Centre of a sine or PRBS above V₀ (V).
    pub offset_v: f64,
    /// Time at V₀ before the excitation (s).
    pub settle_s: f64,
}

impl ExperimentSpec {
    /// Why the spec cannot run with at most `max_v` on the motor.
    pub fn check(&self, max_v: f64) -> Result<(), SpecProblem> {
        let finite = [
            self.amplitude_v,
            self.frequency_hz,
            self.duration_s,
            self.operating_v,
            self.offset_v,
            self.settle_s,
        ]
        .iter()
        .all(|v| v.is_finite());
        if !finite {
            return Err(SpecProblem::NotANumber);
        }
        if !(self.duration_s > 0.0 && self.duration_s <= 600.0) {
            return Err(SpecProblem::Duration {
                duration_s: self.duration_s,
            });
        }
        if self.settle_s < 0.0 {
            return Err(SpecProblem::NegativeSettling);
        }
        if self.kind == ExperimentKind::Sine && self.frequency_hz <= 0.0 {
            return Err(SpecProblem::SineWithoutFrequency);
        }
        if self.frequency_hz < 0.0 {
            return Err(SpecProblem::NegativeFrequency);
        }
        let centre = match self.kind {
            ExperimentKind::Sine | ExperimentKind::Prbs => self.operating_v + self.offset_v,
            _ => self.operating_v,
        };
        let (lo, hi) = match self.kind {
            ExperimentKind::Step | ExperimentKind::Ramp => (
                self.operating_v.min(self.operating_v + self.amplitude_v),
                self.operating_v.max(self.operating_v + self.amplitude_v),
            ),
            _ => (
                centre - self.amplitude_v.abs(),
                centre + self.amplitude_v.abs(),
            ),
        };
        if lo.min(self.operating_v) < 0.0 || hi.max(self.operating_v) > max_v {
            return Err(SpecProblem::VoltageRange { lo, hi, max_v });
        }
        Ok(())
    }
}

/// Why an experiment's specification cannot run; its `Display` is what
/// the operator reads.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SpecProblem {
    #[error("a parameter is not a number")]
    NotANumber,
    #[error("duration {duration_s} s not in (0, 600]")]
    Duration { duration_s: f64 },
    #[error("negative settling time")]
    NegativeSettling,
    #[error("a sine needs a positive frequency")]
    SineWithoutFrequency,
    #[error("negative frequency")]
    NegativeFrequency,
    #[error("voltage range {lo:.1}…{hi:.1} V outside 0…{max_v:.1} V")]
    VoltageRange { lo: f64, hi: f64, max_v: f64 },
}

/// Where an experiment is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// At the operating point, before the excitation.
    Settle = 1,
    Excite = 2,
}

/// A running experiment.
#[derive(Debug, Clone)]
pub struct Experiment {
    spec: ExperimentSpec,
    start_s: f64,
    lfsr: u16,
    level: f64,
    next_clock_s: f64,
}

impl Experiment {
    pub fn new(spec: ExperimentSpec, now_s: f64) -> Self {
        Experiment {
            spec,
            start_s: now_s,
            lfsr: 0x1ab,
            level: 1.0,
            next_clock_s: 0.0,
        }
    }

    pub fn spec(&self) -> &ExperimentSpec {
        &self.spec
    }

    /// The phase at `now_s` (`None`: finished).
    pub fn phase(&self, now_s: f64) -> Option<Phase> {
        let t = now_s - self.start_s;
        if t < self.spec.settle_s {
            Some(Phase::Settle)
        } else if t < self.spec.settle_s + self.spec.duration_s {
            Some(Phase::Excite)
        } else {
            None
        }
    }

    fn next_bit(&mut self) -> bool {
        // x⁹ + x⁵ + 1, period 511.
        let bit = ((self.lfsr >> 8) ^ (self.lfsr >> 4)) & 1;
        self.lfsr = ((self.lfsr << 1) | bit) & 0x1ff;
        bit == 1
    }

    /// The voltage to apply from `now_s` on (`None`: finished). Call with
    /// non-decreasing times.
    pub fn voltage(&mut self, now_s: f64) -> Option<f64> {
        let s = self.spec;
        let v0 = s.operating_v;
        let tau = now_s - self.start_s - s.settle_s;
        match self.phase(now_s)? {
            Phase::Settle => Some(v0),
            Phase::Excite => Some(match s.kind {
                ExperimentKind::Step => v0 + s.amplitude_v,
                ExperimentKind::Ramp => {
                    v0 + s.amplitude_v * (tau / (0.5 * s.duration_s)).clamp(0.0, 1.0)
                }
                ExperimentKind::Sine => {
                    v0 + s.offset_v
                        + s.amplitude_v * (2.0 * std::f64::consts::PI * s.frequency_hz * tau).sin()
                }
                ExperimentKind::Prbs => {
                    let clock = if s.frequency_hz > 0.0 {
                        1.0 / s.frequency_hz
                    } else {
                        0.2
                    };
                    while tau >= self.next_clock_s {
                        self.level = if self.next_bit() { 1.0 } else { -1.0 };
                        self.next_clock_s += clock;
                    }
                    v0 + s.offset_v + s.amplitude_v * self.level
                }
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(kind: ExperimentKind) -> ExperimentSpec {
        ExperimentSpec {
            kind,
            amplitude_v: 2.0,
            frequency_hz: 0.5,
            duration_s: 4.0,
            operating_v: 11.0,
            offset_v: 1.0,
            settle_s: 1.0,
        }
    }

    #[test]
    fn timeline_and_shapes() {
        let mut e = Experiment::new(spec(ExperimentKind::Step), 10.0);
        assert_eq!(e.voltage(10.5), Some(11.0));
        assert_eq!(e.phase(10.5), Some(Phase::Settle));
        assert_eq!(e.voltage(11.0), Some(13.0));
        assert_eq!(e.phase(14.9), Some(Phase::Excite));
        assert_eq!(e.voltage(15.0), None);
        let mut r = Experiment::new(spec(ExperimentKind::Ramp), 0.0);
        assert!((r.voltage(2.0).unwrap() - 12.0).abs() < 1e-12);
        assert!((r.voltage(4.0).unwrap() - 13.0).abs() < 1e-12);
        let mut s = Experiment::new(spec(ExperimentKind::Sine), 0.0);
        assert!(
            (s.voltage(1.5).unwrap() - 14.0).abs() < 1e-9,
            "quarter period: peak"
        );
        let mut ps = spec(ExperimentKind::Prbs);
        ps.frequency_hz = 5.0;
        let mut p = Experiment::new(ps, 0.0);
        let mut levels = std::collections::BTreeSet::new();
        let mut switches = 0;
        let mut last = 0.0;
        for k in 20..100 {
            let v = p.voltage(k as f64 * 0.05).unwrap();
            levels.insert((v * 1000.0) as i64);
            if k > 20 && v != last {
                switches += 1;
            }
            last = v;
        }
        assert_eq!(levels.into_iter().collect::<Vec<_>>(), vec![10000, 14000]);
        assert!(
            (4..=20).contains(&switches),
            "{switches} switches at 5 Hz in 4 s"
        );
    }

    #[test]
    fn checks_the_spec() {
        assert!(spec(ExperimentKind::Step).check(48.0).is_ok());
        let mut s = spec(ExperimentKind::Step);
        s.amplitude_v = 40.0;
        let e = s.check(48.0).unwrap_err();
        assert!(matches!(e, SpecProblem::VoltageRange { max_v, .. } if max_v == 48.0));
        assert!(e.to_string().ends_with("V outside 0…48.0 V"), "{e}");
        s = spec(ExperimentKind::Sine);
        s.frequency_hz = 0.0;
        assert_eq!(s.check(48.0), Err(SpecProblem::SineWithoutFrequency));
        s = spec(ExperimentKind::Prbs);
        s.duration_s = f64::NAN;
        assert_eq!(s.check(48.0), Err(SpecProblem::NotANumber));
        s.duration_s = 0.0;
        assert_eq!(
            s.check(48.0).map_err(|e| e.to_string()),
            Err("duration 0 s not in (0, 600]".to_string())
        );
        assert_eq!(ExperimentKind::from_number(4.0), Some(ExperimentKind::Prbs));
        assert_eq!(ExperimentKind::from_number(2.5), None);
    }
}
