//! The distributions a sweep draws a parameter from, and the event block
//! (a GNSS outage or glitch that happens in some worlds only).

use super::rng::SweepRng;

/// Rejection tries for a bounded normal before falling back to a uniform
/// draw within the bounds (only reached when the bounds sit far out in a
/// tail, which the spec check refuses anyway).
const NORMAL_TRIES: usize = 1000;

/// One parameter's distribution. Every variant has finite support, so the
/// spec check can prove each draw lies within the parameter's range.
#[derive(Debug, Clone, PartialEq)]
pub enum Distribution {
    /// Uniform in [min, max].
    Uniform { min: f64, max: f64 },
    /// Normal of mean and standard deviation, truncated to [min, max].
    Normal {
        mean: f64,
        sd: f64,
        min: f64,
        max: f64,
    },
    /// Uniform in log space over [min, max], both > 0 (rates, noise levels
    /// spanning decades).
    LogUniform { min: f64, max: f64 },
    /// One of the values, with probability proportional to its weight.
    Choice { values: Vec<f64>, weights: Vec<f64> },
}

impl Distribution {
    /// The smallest and largest value a draw can take.
    pub fn support(&self) -> (f64, f64) {
        match self {
            Distribution::Uniform { min, max }
            | Distribution::Normal { min, max, .. }
            | Distribution::LogUniform { min, max } => (*min, *max),
            Distribution::Choice { values, .. } => (
                values.iter().cloned().fold(f64::INFINITY, f64::min),
                values.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            ),
        }
    }

    /// Whether the parameters make sense; the reason when not.
    pub fn check(&self) -> Result<(), String> {
        let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
        match self {
            Distribution::Uniform { min, max } => {
                if !finite(&[*min, *max]) || min > max {
                    return Err(format!(
                        "uniform needs finite min <= max (got {min}, {max})"
                    ));
                }
            }
            Distribution::Normal { mean, sd, min, max } => {
                if !finite(&[*mean, *sd, *min, *max]) || !(*sd > 0.0) || min > max {
                    return Err("normal needs finite mean, sd > 0 and min <= max".into());
                }
                if *mean < *min || *mean > *max {
                    return Err(format!("normal: the mean {mean} is outside [{min}, {max}]"));
                }
            }
            Distribution::LogUniform { min, max } => {
                if !finite(&[*min, *max]) || !(*min > 0.0) || min > max {
                    return Err(format!(
                        "log-uniform needs 0 < min <= max (got {min}, {max})"
                    ));
                }
            }
            Distribution::Choice { values, weights } => {
                if values.is_empty() {
                    return Err("choice needs at least one value".into());
                }
                if !finite(values) {
                    return Err("choice: every value must be finite".into());
                }
                if weights.len() != values.len() {
                    return Err(format!(
                        "choice: {} weights for {} values",
                        weights.len(),
                        values.len()
                    ));
                }
                if !finite(weights) || weights.iter().any(|w| *w < 0.0) {
                    return Err("choice: weights must be finite and >= 0".into());
                }
                if !(weights.iter().sum::<f64>() > 0.0) {
                    return Err("choice: the weights add up to 0".into());
                }
            }
        }
        Ok(())
    }

    /// One draw. Each variant takes a fixed number of generator outputs
    /// except the bounded normal's rejections, so a world's later draws
    /// shift only when its own earlier ones do.
    pub fn sample(&self, rng: &mut SweepRng) -> f64 {
        match self {
            Distribution::Uniform { min, max } => min + (max - min) * rng.next_f64(),
            Distribution::Normal { mean, sd, min, max } => {
                for _ in 0..NORMAL_TRIES {
                    let x = mean + sd * rng.next_normal();
                    if x >= *min && x <= *max {
                        return x;
                    }
                }
                min + (max - min) * rng.next_f64()
            }
            Distribution::LogUniform { min, max } => {
                let (a, b) = (min.ln(), max.ln());
                (a + (b - a) * rng.next_f64()).exp().clamp(*min, *max)
            }
            Distribution::Choice { values, weights } => {
                let total: f64 = weights.iter().sum();
                let mut u = rng.next_f64() * total;
                for (v, w) in values.iter().zip(weights) {
                    if u < *w {
                        return *v;
                    }
                    u -= w;
                }
                // Rounding left u at the very top: the last value of weight > 0.
                values
                    .iter()
                    .zip(weights)
                    .rev()
                    .find(|(_, w)| **w > 0.0)
                    .map_or(values[0], |(v, _)| *v)
            }
        }
    }
}

/// Which simulated GNSS fault an event block sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    /// No fixes for a while: `SIM_GPS_OUT_T`, `SIM_GPS_OUT_LEN`.
    Outage,
    /// Fixes jump north by a size for a while: `SIM_GPS_GLT_T`, `_LEN`, `_M`.
    Glitch,
}

impl EventKind {
    pub fn name(self) -> &'static str {
        match self {
            EventKind::Outage => "outage",
            EventKind::Glitch => "glitch",
        }
    }

    /// The parameters it sets: start, length and (a glitch only) size.
    pub fn params(self) -> (&'static str, &'static str, Option<&'static str>) {
        match self {
            EventKind::Outage => ("SIM_GPS_OUT_T", "SIM_GPS_OUT_LEN", None),
            EventKind::Glitch => ("SIM_GPS_GLT_T", "SIM_GPS_GLT_LEN", Some("SIM_GPS_GLT_M")),
        }
    }
}

/// A fault that happens in a fraction of the worlds, at a drawn time, for a
/// drawn length (and, a glitch, of a drawn size).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub kind: EventKind,
    /// Fraction of worlds in which it happens, [0, 1].
    pub probability: f64,
    /// When it starts (s of simulated time); drawn > 0, since 0 means "none".
    pub start_s: Distribution,
    pub length_s: Distribution,
    /// A glitch's jump (m).
    pub size_m: Option<Distribution>,
}

impl Event {
    /// The values it sets in one world, by parameter name: zeros (no
    /// event) in the worlds where it does not happen. The generator is
    /// advanced the same amount either way, so whether an event happens
    /// never moves the draws after it.
    pub fn sample(&self, rng: &mut SweepRng) -> Vec<(&'static str, f64)> {
        let happens = rng.next_f64() < self.probability;
        let start = self.start_s.sample(rng);
        let length = self.length_s.sample(rng);
        let size = self.size_m.as_ref().map(|d| d.sample(rng));
        let (p_start, p_len, p_size) = self.kind.params();
        let mut out = vec![
            (p_start, if happens { start } else { 0.0 }),
            (p_len, if happens { length } else { 0.0 }),
        ];
        if let (Some(p), Some(s)) = (p_size, size) {
            out.push((p, if happens { s } else { 0.0 }));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draws(d: &Distribution, n: usize, seed: u64) -> Vec<f64> {
        let mut r = SweepRng::new(seed);
        (0..n).map(|_| d.sample(&mut r)).collect()
    }

    fn mean(xs: &[f64]) -> f64 {
        xs.iter().sum::<f64>() / xs.len() as f64
    }

    #[test]
    fn uniform_stays_within_bounds_and_fills_them() {
        let d = Distribution::Uniform {
            min: 0.21,
            max: 0.39,
        };
        let xs = draws(&d, 50_000, 1);
        assert!(xs.iter().all(|x| (0.21..=0.39).contains(x)));
        assert!((mean(&xs) - 0.30).abs() < 0.002, "{}", mean(&xs));
        let lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        assert!(lo < 0.2105 && hi > 0.3895, "{lo} {hi}");
    }

    #[test]
    fn bounded_normal_respects_its_bounds() {
        // Bounds at ±1σ: about 68 % of raw draws pass; the mean stays put
        // and the spread is that of a truncated normal (σ·0.5390 = 0.0539).
        let d = Distribution::Normal {
            mean: 1.0,
            sd: 0.1,
            min: 0.9,
            max: 1.1,
        };
        let xs = draws(&d, 50_000, 2);
        assert!(xs.iter().all(|x| (0.9..=1.1).contains(x)));
        assert!((mean(&xs) - 1.0).abs() < 0.002);
        let sd = (xs.iter().map(|x| (x - 1.0).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((sd - 0.0539).abs() < 0.001, "{sd}");
    }

    #[test]
    fn log_uniform_is_uniform_in_log_space() {
        let d = Distribution::LogUniform {
            min: 0.01,
            max: 1.0,
        };
        let xs = draws(&d, 50_000, 3);
        assert!(xs.iter().all(|x| (0.01..=1.0).contains(x)));
        // Half the draws below the geometric mean 0.1.
        let below = xs.iter().filter(|x| **x < 0.1).count() as f64 / xs.len() as f64;
        assert!((below - 0.5).abs() < 0.01, "{below}");
    }

    #[test]
    fn choice_follows_its_weights() {
        let d = Distribution::Choice {
            values: vec![1.0, 5.0, 10.0],
            weights: vec![1.0, 2.0, 0.0],
        };
        let xs = draws(&d, 60_000, 4);
        let share = |v: f64| xs.iter().filter(|x| **x == v).count() as f64 / xs.len() as f64;
        assert!((share(1.0) - 1.0 / 3.0).abs() < 0.01, "{}", share(1.0));
        assert!((share(5.0) - 2.0 / 3.0).abs() < 0.01);
        assert_eq!(share(10.0), 0.0);
    }

    #[test]
    fn checks_refuse_what_cannot_be_drawn() {
        assert!(Distribution::Uniform { min: 2.0, max: 1.0 }
            .check()
            .is_err());
        assert!(Distribution::LogUniform { min: 0.0, max: 1.0 }
            .check()
            .is_err());
        let n = Distribution::Normal {
            mean: 5.0,
            sd: 1.0,
            min: 0.0,
            max: 1.0,
        };
        assert!(n.check().is_err());
        let c = Distribution::Choice {
            values: vec![1.0],
            weights: vec![1.0, 2.0],
        };
        assert!(c.check().is_err());
        let z = Distribution::Choice {
            values: vec![1.0],
            weights: vec![0.0],
        };
        assert!(z.check().is_err());
        assert!(Distribution::Uniform { min: 1.0, max: 1.0 }.check().is_ok());
    }

    #[test]
    fn events_happen_in_their_share_of_worlds_with_drawn_values() {
        let e = Event {
            kind: EventKind::Glitch,
            probability: 0.3,
            start_s: Distribution::Uniform {
                min: 10.0,
                max: 40.0,
            },
            length_s: Distribution::Uniform { min: 1.0, max: 4.0 },
            size_m: Some(Distribution::Uniform {
                min: 5.0,
                max: 20.0,
            }),
        };
        let mut r = SweepRng::new(5);
        let mut n = 0;
        for _ in 0..20_000 {
            let v = e.sample(&mut r);
            assert_eq!(v.len(), 3);
            assert_eq!(v[0].0, "SIM_GPS_GLT_T");
            if v[0].1 > 0.0 {
                n += 1;
                assert!((10.0..=40.0).contains(&v[0].1));
                assert!((1.0..=4.0).contains(&v[1].1));
                assert!((5.0..=20.0).contains(&v[2].1));
            } else {
                assert_eq!((v[1].1, v[2].1), (0.0, 0.0));
            }
        }
        let share = n as f64 / 20_000.0;
        assert!((share - 0.3).abs() < 0.01, "{share}");
    }
}
