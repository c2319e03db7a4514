//! The odometry scale the driven wheel's Hall speed tells.
//!
//! The front wheel is driven and the rear wheels are free: on ground of
//! lower grip the rear wheels under-read the ground by their slip `s` and
//! the front wheel spins on it, so the ratio of the two speeds moves with
//! the slip the rear wheels' distance is wrong by. How the loss of grip is
//! shared between the two (the front wheel's spin against the rear wheels'
//! under-reading) is a property of the rover and its tyres that nobody
//! tells the filter, and the wheels' radii are known only roughly, so the
//! scale is taken as linear in the Hall speed's excess over the rear
//! wheels', `k = c₀ + β e` with `e = v_hall / v_rear − 1`, and `c₀`, `β`
//! are learned by recursive least squares from the receiver's velocity
//! (over windows of `WINDOW_S`, so the Hall speed's tick-to-tick noise does
//! not bias `β` towards zero). The filter's own scale is not used to learn
//! them: it is itself pulled by this measurement.
//!
//! Each tick then gives a measurement of the scale, `c₀ + β e`, with the
//! variance of the Hall speed's white noise (measured from successive
//! differences) and of the regression: on a patch of lower grip the scale
//! follows within a tick or two, where the fixes alone take seconds.

/// Slower than this (m/s) the Hall speed's few edges tell no slip.
pub const MIN_SPEED_MPS: f64 = 0.3;
/// A Hall speed this far from the rear wheels' (fraction) is not slip but
/// a fault (a stalled or spinning wheel, which the traction checks see).
const MAX_EXCESS: f64 = 0.6;
/// The smoothing of the excess's white-noise variance (per tick).
const VAR_GAIN: f64 = 0.02;
/// The regression's windows (s), and the share of each window's distance
/// the Hall speed must cover for it to count.
const WINDOW_S: f64 = 1.0;
const WINDOW_COVER: f64 = 0.95;
/// A window is counted only over this much distance (m) and when its
/// speed changed by less than this (m/s): the latency's error turns an
/// acceleration into a velocity error.
const WINDOW_MIN_M: f64 = 0.5;
const WINDOW_MAX_DV_MPS: f64 = 0.3;
/// Consecutive velocity fixes further apart than this (s) start a new window.
const MAX_FIX_GAP_S: f64 = 0.5;
/// What the regression knows before any window: the scale within 5 % at no
/// excess, the share within ±0.25 around an even split.
const PRIOR_C0_SD: f64 = 0.05;
const PRIOR_BETA: f64 = 0.5;
const PRIOR_BETA_SD: f64 = 0.25;
/// How far the model may be from linear (1σ of the scale), per window and
/// per tick's measurement.
const MODEL_SD: f64 = 0.003;
/// The regression's parameters wander this much per window (tyres warm,
/// pressure changes).
const PARAM_RW_SD: f64 = 2e-4;
/// A window or tick this many standard deviations off is not counted.
pub const GATE_SD: f64 = 5.0;

/// One velocity fix, as the window needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocitySample {
    /// The fix's epoch (s).
    pub epoch_s: f64,
    /// The receiver's velocity along the rover's heading (m/s), and its 1σ.
    pub along_mps: f64,
    pub sd_mps: f64,
    /// The odometry's running sums at the epoch (see [`Sums`]).
    pub sums: Sums,
}

/// The running sums of the rear wheels' distance, of the distance the Hall
/// speed covered, and of its excess times that distance (m).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    pub rear_m: f64,
    pub covered_m: f64,
    pub excess_m: f64,
}

impl Sums {
    /// These sums moved on by one tick.
    pub fn add(&self, ds_m: f64, excess: Option<f64>) -> Sums {
        let d = ds_m.abs();
        match excess {
            Some(e) => Sums {
                rear_m: self.rear_m + d,
                covered_m: self.covered_m + d,
                excess_m: self.excess_m + e * d,
            },
            None => Sums {
                rear_m: self.rear_m + d,
                ..*self
            },
        }
    }

    /// The sums a share `f` of the way from `self` to `next`.
    pub fn lerp(&self, next: &Sums, f: f64) -> Sums {
        Sums {
            rear_m: self.rear_m + f * (next.rear_m - self.rear_m),
            covered_m: self.covered_m + f * (next.covered_m - self.covered_m),
            excess_m: self.excess_m + f * (next.excess_m - self.excess_m),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Window {
    start_epoch_s: f64,
    start: Sums,
    start_along_mps: f64,
    /// The receiver's distance along the heading since the start (m), its
    /// variance (m²), and the last fix in it.
    gnss_m: f64,
    gnss_var_m2: f64,
    last: VelocitySample,
}

/// The Hall speed's pairing with the rear wheels, its noise, and the
/// regression of the scale on its excess.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveScale {
    /// The Hall speed along the track at the previous tick's end, with that
    /// tick's rear distance and interval.
    prev: Option<(Option<f64>, f64, f64)>,
    last_excess: Option<f64>,
    excess_var: Option<f64>,
    /// `[c₀, β]` and their covariance.
    theta: [f64; 2],
    cov: [[f64; 2]; 2],
    /// Windows counted so far.
    windows: u32,
    window: Option<Window>,
}

impl Default for DriveScale {
    fn default() -> Self {
        DriveScale {
            prev: None,
            last_excess: None,
            excess_var: None,
            theta: [1.0, PRIOR_BETA],
            cov: [
                [PRIOR_C0_SD * PRIOR_C0_SD, 0.0],
                [0.0, PRIOR_BETA_SD * PRIOR_BETA_SD],
            ],
            windows: 0,
            window: None,
        }
    }
}

impl DriveScale {
    /// One tick: the rear wheels' distance `ds_m` over `dt_s` and the Hall
    /// speed along the track at the tick's end (m/s). Returns the excess
    /// of the Hall speed over the rear wheels' at the previous tick's end:
    /// a reading at an instant is paired with the rear wheels' speed over
    /// the ticks either side of it (a tick's mean speed is its middle's,
    /// 2–4 % off a reading at its end when speeding up at 1.5 m/s²).
    pub fn tick(&mut self, ds_m: f64, dt_s: f64, drive_along_mps: Option<f64>) -> Option<f64> {
        if !(dt_s > 0.0) {
            return None;
        }
        let along = drive_along_mps.filter(|v| v.is_finite());
        let excess = self
            .prev
            .replace((along, ds_m, dt_s))
            .and_then(|(h, prev_ds, prev_dt)| {
                let rear = (prev_ds + ds_m) / (prev_dt + dt_s);
                let h = h?;
                if !(rear.abs() > MIN_SPEED_MPS && h.abs() > MIN_SPEED_MPS) {
                    return None;
                }
                Some(h / rear - 1.0).filter(|e| e.is_finite() && e.abs() < MAX_EXCESS)
            });
        if let (Some(e), Some(last)) = (excess, self.last_excess) {
            let d2 = 0.5 * (e - last).powi(2);
            let v = self.excess_var.get_or_insert(d2);
            *v += VAR_GAIN * (d2 - *v);
        }
        self.last_excess = excess;
        excess
    }

    /// The scale a tick's excess tells and its variance, once the Hall
    /// speed's noise is known.
    pub fn measurement(&self, excess: f64) -> Option<(f64, f64)> {
        let var_e = self.excess_var?;
        let [c0, beta] = self.theta;
        let phi = [1.0, excess];
        let var = beta * beta * var_e + self.regression_var(&phi) + MODEL_SD * MODEL_SD;
        Some((c0 + beta * excess, var))
    }

    /// The learned share of the slip the rear wheels under-read per unit of
    /// the Hall speed's excess (`β`), and how many windows taught it.
    pub fn share(&self) -> (f64, u32) {
        (self.theta[1], self.windows)
    }

    /// The regression's covariance times `phi`.
    fn cov_times(&self, phi: &[f64; 2]) -> [f64; 2] {
        let c = &self.cov;
        [
            c[0][0] * phi[0] + c[0][1] * phi[1],
            c[1][0] * phi[0] + c[1][1] * phi[1],
        ]
    }

    /// The variance of the regression's `c₀ + β e` at `phi = [1, e]`.
    fn regression_var(&self, phi: &[f64; 2]) -> f64 {
        let cp = self.cov_times(phi);
        phi[0] * cp[0] + phi[1] * cp[1]
    }

    /// A velocity fix fused: extend the window, and count it once it is
    /// `WINDOW_S` long.
    pub fn on_velocity(&mut self, v: VelocitySample) {
        if !(v.along_mps.is_finite() && v.sd_mps.is_finite() && v.epoch_s.is_finite()) {
            return;
        }
        let Some(mut w) = self
            .window
            .filter(|w| v.epoch_s > w.last.epoch_s && v.epoch_s - w.last.epoch_s <= MAX_FIX_GAP_S)
        else {
            self.window = Some(Window::start(v));
            return;
        };
        let h = v.epoch_s - w.last.epoch_s;
        w.gnss_m += 0.5 * (w.last.along_mps + v.along_mps) * h;
        w.gnss_var_m2 += 0.25 * h * h * (w.last.sd_mps.powi(2) + v.sd_mps.powi(2));
        w.last = v;
        if v.epoch_s - w.start_epoch_s < WINDOW_S {
            self.window = Some(w);
            return;
        }
        self.window = Some(Window::start(v));
        let rear = v.sums.rear_m - w.start.rear_m;
        let covered = v.sums.covered_m - w.start.covered_m;
        if !(rear >= WINDOW_MIN_M
            && covered >= WINDOW_COVER * rear
            && (v.along_mps - w.start_along_mps).abs() < WINDOW_MAX_DV_MPS
            && w.gnss_m > 0.0)
        {
            return;
        }
        let k = w.gnss_m / rear;
        let e = (v.sums.excess_m - w.start.excess_m) / covered;
        let r = w.gnss_var_m2 / (rear * rear) + MODEL_SD * MODEL_SD;
        self.update(k, e, r);
    }

    /// One recursive least-squares step of `k = c₀ + β e`.
    fn update(&mut self, k: f64, e: f64, r: f64) {
        for i in 0..2 {
            self.cov[i][i] += PARAM_RW_SD * PARAM_RW_SD;
        }
        let phi = [1.0, e];
        let s = self.regression_var(&phi) + r;
        let y = k - (self.theta[0] + self.theta[1] * e);
        if !(s > 0.0 && y * y < GATE_SD * GATE_SD * s) {
            return;
        }
        let c = self.cov;
        let pphi = self.cov_times(&phi);
        let gain = [pphi[0] / s, pphi[1] / s];
        for i in 0..2 {
            self.theta[i] += gain[i] * y;
            for j in 0..2 {
                self.cov[i][j] = c[i][j] - gain[i] * pphi[j];
            }
        }
        let m = 0.5 * (self.cov[0][1] + self.cov[1][0]);
        self.cov[0][1] = m;
        self.cov[1][0] = m;
        self.windows = self.windows.saturating_add(1);
    }
}

impl Window {
    fn start(v: VelocitySample) -> Window {
        Window {
            start_epoch_s: v.epoch_s,
            start: v.sums,
            start_along_mps: v.along_mps,
            gnss_m: 0.0,
            gnss_var_m2: 0.0,
            last: v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{rngs::SmallRng, Rng, SeedableRng};
    use rand_distr::{Distribution, StandardNormal};

    const DT: f64 = 0.05;

    #[test]
    fn a_reading_at_the_ticks_end_is_paired_with_the_speed_there() {
        // Speeding up at 1.5 m/s² from 0.5 m/s without slip: each tick's
        // mean speed is its middle's, 3.75 cm/s under the reading at its
        // end; the pairing across two ticks finds no excess.
        let mut d = DriveScale::default();
        let (a, mut v) = (1.5, 0.5);
        let mut worst: f64 = 0.0;
        for _ in 0..20 {
            let ds = (v + 0.5 * a * DT) * DT;
            v += a * DT;
            if let Some(e) = d.tick(ds, DT, Some(v)) {
                worst = worst.max(e.abs());
            }
        }
        assert!(worst < 1e-12, "excess {worst}");
        // The naive pairing (this tick's mean with its end) is 2–4 % off.
        assert!(0.5 * a * DT / v > 0.015);
    }

    /// Ground of patches, the front wheel spinning `gamma` times the rear
    /// wheels' slip on a driven wheel 1.5 % larger than assumed, 3 % Hall
    /// noise and a receiver velocity to 5 cm/s: the regression learns the
    /// share `1 / (1 + γ)` (to first order) and the scale follows the
    /// patches.
    fn drive_on_patches(gamma: f64) -> (DriveScale, f64) {
        let mut rng = SmallRng::seed_from_u64(7);
        let mut d = DriveScale::default();
        let mut sums = Sums::default();
        let (v, mut path, mut slip) = (1.5, 0.0, 0.0);
        let mut patch = -1i64;
        let (mut sq, mut n) = (0.0, 0usize);
        for i in 0..12_000 {
            let t = i as f64 * DT;
            let idx = (path / 4.0) as i64;
            if idx != patch {
                patch = idx;
                slip = 0.02
                    + if rng.gen_bool(0.4) {
                        rng.gen_range(0.0..0.08)
                    } else {
                        0.0
                    };
            }
            let ds = v * (1.0 - slip) * DT;
            path += v * DT;
            let noise: f64 = StandardNormal.sample(&mut rng);
            let hall = v * (1.0 + gamma * slip) / 1.015 * (1.0 + 0.03 * noise);
            let e = d.tick(ds, DT, Some(hall));
            sums = sums.add(ds, e);
            if i % 2 == 0 {
                let vn: f64 = StandardNormal.sample(&mut rng);
                d.on_velocity(VelocitySample {
                    epoch_s: t,
                    along_mps: v + 0.05 * vn,
                    sd_mps: 0.05,
                    sums,
                });
            }
            // The scale the measurement tells against the truth, averaged
            // over a second (the Hall noise is white tick to tick).
            if let (Some(e), true) = (e, i > 6_000) {
                if let Some((k, _)) = d.measurement(e) {
                    sq += k - 1.0 / (1.0 - slip);
                    n += 1;
                }
            }
        }
        (d, sq / n.max(1) as f64)
    }

    #[test]
    fn the_share_is_learned_from_the_receivers_velocity() {
        for gamma in [0.5, 1.0, 2.0] {
            let (d, bias) = drive_on_patches(gamma);
            let (beta, windows) = d.share();
            // k = 1/(1 − s), e = (1 + γ s)/((1 − s)·1.015) − 1: dk/de at
            // s ≈ 0.04 is 1.015/(1 + γ) to first order.
            let expect = 1.015 / (1.0 + gamma);
            assert!(windows > 200, "{windows}");
            assert!(
                (beta - expect).abs() < 0.06,
                "γ {gamma}: β {beta} vs {expect}"
            );
            assert!(bias.abs() < 0.004, "γ {gamma}: the scale off by {bias}");
        }
    }
}
