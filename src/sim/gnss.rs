//! The simulated GNSS receiver: samples the simulator's true position at
//! the receiver's rate, adds white noise and a slowly wandering bias (a
//! first-order Gauss-Markov process, the way multipath and atmosphere
//! errors behave), and delivers each fix after the receiver's latency,
//! stamped with its measurement epoch as a real driver would. Outages and
//! glitches are injected at set times, so tests can reproduce them.
//! Seeded: the same seed and truth give the same fixes.

use super::rover::Truth;
use crate::interfaces::{FixType, GnssFix};
use crate::navigation::geo::{GeoPoint, LocalFrame};
use crate::params::{ParamStore, P};
use rand::rngs::SmallRng;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::VecDeque;

/// Receiver model constants; built from the `SIM_GPS_*` parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssConfig {
    /// `NoGps` switches the receiver off.
    pub fix_type: FixType,
    pub rate_hz: f64,
    pub latency_s: f64,
    /// White horizontal noise, 1σ per axis (m).
    pub noise_m: f64,
    /// Bias wander, 1σ per axis (m), and its correlation time (s).
    pub bias_m: f64,
    pub bias_tc_s: f64,
    /// Velocity noise, 1σ per axis (m/s).
    pub vel_noise_mps: f64,
    /// Outage: no fixes from `outage_start_s` for `outage_len_s` (start 0: none).
    pub outage_start_s: f64,
    pub outage_len_s: f64,
    /// Glitch: fixes offset `glitch_m` North from `glitch_start_s` for `glitch_len_s`.
    pub glitch_start_s: f64,
    pub glitch_len_s: f64,
    pub glitch_m: f64,
    pub seed: u64,
}

impl GnssConfig {
    pub fn from_params(p: &ParamStore) -> Self {
        let fix_type = match p.get(P::SIM_GPS_TYPE) as i64 {
            3 => FixType::Fix3d,
            4 => FixType::Dgps,
            5 => FixType::RtkFloat,
            6 => FixType::RtkFixed,
            _ => FixType::NoGps,
        };
        GnssConfig {
            fix_type,
            rate_hz: p.get(P::SIM_GPS_HZ),
            latency_s: p.get(P::SIM_GPS_LAG),
            noise_m: p.get(P::SIM_GPS_NOISE),
            bias_m: p.get(P::SIM_GPS_BIAS),
            bias_tc_s: p.get(P::SIM_GPS_BIAS_TC),
            vel_noise_mps: p.get(P::SIM_GPS_VNOISE),
            outage_start_s: p.get(P::SIM_GPS_OUT_T),
            outage_len_s: p.get(P::SIM_GPS_OUT_LEN),
            glitch_start_s: p.get(P::SIM_GPS_GLT_T),
            glitch_len_s: p.get(P::SIM_GPS_GLT_LEN),
            glitch_m: p.get(P::SIM_GPS_GLT_M),
            // A stream of its own, so adding a receiver does not change the
            // plant's noise.
            seed: (p.get(P::SIM_SEED) as u64) ^ 0x6E55_0000,
        }
    }

    fn in_outage(&self, t: f64) -> bool {
        self.outage_start_s > 0.0
            && t >= self.outage_start_s
            && t < self.outage_start_s + self.outage_len_s
    }

    fn in_glitch(&self, t: f64) -> bool {
        self.glitch_start_s > 0.0
            && t >= self.glitch_start_s
            && t < self.glitch_start_s + self.glitch_len_s
    }
}

/// Most fixes in flight at once: 20 Hz × 1 s latency, with room to spare.
const MAX_IN_FLIGHT: usize = 32;

#[derive(Debug, Clone)]
pub struct SimGnss {
    cfg: GnssConfig,
    frame: LocalFrame,
    rng: SmallRng,
    bias_ne_m: (f64, f64),
    next_epoch_s: f64,
    last_bias_s: f64,
    /// Fixes measured, waiting for their latency: (arrival time, fix).
    in_flight: VecDeque<(f64, GnssFix)>,
    /// Error of the last fix measured (reported minus true, N and E) (m).
    last_error_ne_m: Option<(f64, f64)>,
}

impl SimGnss {
    /// A receiver whose positions are `origin` plus the simulator's local
    /// North/East.
    pub fn new(cfg: GnssConfig, origin: GeoPoint) -> Self {
        SimGnss {
            cfg,
            frame: LocalFrame::new(origin),
            rng: SmallRng::seed_from_u64(cfg.seed),
            bias_ne_m: (0.0, 0.0),
            next_epoch_s: 0.0,
            last_bias_s: 0.0,
            in_flight: VecDeque::with_capacity(MAX_IN_FLIGHT),
            last_error_ne_m: None,
        }
    }

    pub fn config(&self) -> &GnssConfig {
        &self.cfg
    }

    /// The error of the most recently measured fix (N, E) (m).
    pub fn last_error_ne_m(&self) -> Option<(f64, f64)> {
        self.last_error_ne_m
    }

    fn gauss(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// Advance to `now_s` with the simulator's truth at that time; returns
    /// the fix that arrives now, if one does (at most one per call: with the
    /// receiver's rate below the loop's, none is ever held back long).
    pub fn update(&mut self, now_s: f64, truth: &Truth) -> Option<GnssFix> {
        self.update_timed(now_s, truth).map(|(_, f)| f)
    }

    /// [`SimGnss::update`] with the fix's arrival time (s): between `now_s`
    /// less one call's step and `now_s`, as a port's reader would stamp it.
    pub fn update_timed(&mut self, now_s: f64, truth: &Truth) -> Option<(f64, GnssFix)> {
        if self.cfg.fix_type == FixType::NoGps || !(self.cfg.rate_hz > 0.0) {
            return None;
        }
        if now_s + 1e-9 >= self.next_epoch_s {
            let period = 1.0 / self.cfg.rate_hz;
            self.next_epoch_s = if self.next_epoch_s + period > now_s {
                self.next_epoch_s + period
            } else {
                now_s + period
            };
            self.measure(now_s, truth);
        }
        match self.in_flight.front() {
            Some((arrive, _)) if *arrive <= now_s + 1e-9 => self.in_flight.pop_front(),
            _ => None,
        }
    }

    fn measure(&mut self, now_s: f64, truth: &Truth) {
        // Gauss-Markov bias: b ← a·b + σ·√(1−a²)·w keeps its variance σ².
        let dt = (now_s - self.last_bias_s).max(0.0);
        self.last_bias_s = now_s;
        if self.cfg.bias_m > 0.0 {
            let a = (-dt / self.cfg.bias_tc_s.max(1e-3)).exp();
            let q = self.cfg.bias_m * (1.0 - a * a).sqrt();
            let (wn, we) = (self.gauss(), self.gauss());
            self.bias_ne_m = (a * self.bias_ne_m.0 + q * wn, a * self.bias_ne_m.1 + q * we);
        }
        let (nn, ne) = (self.gauss(), self.gauss());
        let (vn, ve) = (self.gauss(), self.gauss());
        if self.cfg.in_outage(now_s) || self.in_flight.len() >= MAX_IN_FLIGHT {
            return;
        }
        let glitch = if self.cfg.in_glitch(now_s) {
            self.cfg.glitch_m
        } else {
            0.0
        };
        let err_n = self.bias_ne_m.0 + self.cfg.noise_m * nn + glitch;
        let err_e = self.bias_ne_m.1 + self.cfg.noise_m * ne;
        self.last_error_ne_m = Some((err_n, err_e));
        let pos = self
            .frame
            .offset(truth.north_m + err_n, truth.east_m + err_e);
        let h_acc = (self.cfg.noise_m.powi(2) + self.cfg.bias_m.powi(2))
            .sqrt()
            .max(0.01);
        let (v_n, v_e) = (
            truth.speed_mps * truth.yaw_rad.cos(),
            truth.speed_mps * truth.yaw_rad.sin(),
        );
        let fix = GnssFix {
            time_s: now_s,
            fix_type: self.cfg.fix_type,
            position: pos,
            vel_ne_mps: Some((
                v_n + self.cfg.vel_noise_mps * vn,
                v_e + self.cfg.vel_noise_mps * ve,
            )),
            h_acc_m: Some(h_acc),
            v_acc_m: Some(2.0 * h_acc),
            speed_acc_mps: Some(self.cfg.vel_noise_mps.max(0.01)),
            hdop: Some(0.8),
            satellites: 18,
            correction_age_s: match self.cfg.fix_type {
                FixType::RtkFixed | FixType::RtkFloat => Some(1.0),
                _ => None,
            },
            heading_rad: None,
        };
        self.in_flight
            .push_back((now_s + self.cfg.latency_s.max(0.0), fix));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> GnssConfig {
        let mut p = ParamStore::new();
        p.set(P::SIM_GPS_TYPE, 3.0).unwrap();
        p.set(P::SIM_GPS_NOISE, 1.5).unwrap();
        p.set(P::SIM_GPS_BIAS, 0.5).unwrap();
        GnssConfig::from_params(&p)
    }

    fn run(cfg: GnssConfig, secs: f64) -> Vec<(f64, GnssFix)> {
        let mut g = SimGnss::new(cfg, GeoPoint::new(45.0, 7.0, 0.0));
        let truth = Truth::default();
        let mut out = Vec::new();
        let mut t = 0.0;
        while t < secs {
            if let Some(f) = g.update(t, &truth) {
                out.push((t, f));
            }
            t += 0.05;
        }
        out
    }

    #[test]
    fn rate_latency_and_noise() {
        let fixes = run(cfg(), 200.0);
        // 10 Hz for 200 s, less the last 0.15 s still in flight.
        assert!((1995..=2001).contains(&fixes.len()), "{}", fixes.len());
        for (arrived, f) in &fixes {
            // 0.15 s latency, rounded up to the 0.05 s tick.
            let lag = arrived - f.time_s;
            assert!((0.15 - 1e-9..0.2 + 1e-9).contains(&lag), "{lag}");
            assert_eq!(f.fix_type, FixType::Fix3d);
        }
        let o = GeoPoint::new(45.0, 7.0, 0.0);
        let n: Vec<f64> = fixes.iter().map(|(_, f)| o.ne_to(&f.position).0).collect();
        let mean = n.iter().sum::<f64>() / n.len() as f64;
        let sd = (n.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n.len() as f64).sqrt();
        // White 1.5 m plus a wandering bias of 0.5 m: about 1.58 m in all.
        assert!(sd > 1.3 && sd < 1.8, "σ {sd}");
        assert_eq!(fixes, run(cfg(), 200.0), "seeded");
    }

    #[test]
    fn outage_and_glitch() {
        let mut c = cfg();
        c.noise_m = 0.0;
        c.bias_m = 0.0;
        c.outage_start_s = 10.0;
        c.outage_len_s = 5.0;
        c.glitch_start_s = 20.0;
        c.glitch_len_s = 2.0;
        c.glitch_m = 10.0;
        let fixes = run(c, 30.0);
        assert!(!fixes
            .iter()
            .any(|(_, f)| f.time_s >= 10.0 && f.time_s < 15.0));
        assert!(fixes
            .iter()
            .any(|(_, f)| f.time_s >= 15.0 && f.time_s < 15.2));
        let o = GeoPoint::new(45.0, 7.0, 0.0);
        for (_, f) in &fixes {
            let n = o.ne_to(&f.position).0;
            let expect = if f.time_s >= 20.0 - 1e-9 && f.time_s < 22.0 {
                10.0
            } else {
                0.0
            };
            assert!((n - expect).abs() < 1e-6, "{} {n}", f.time_s);
        }
    }

    #[test]
    fn off_gives_nothing() {
        let mut c = cfg();
        c.fix_type = FixType::NoGps;
        assert!(run(c, 5.0).is_empty());
    }
}
