//! The velocity loop (the paper's Fig. "Velocity Control System"): measured
//! rear-axle speed vs the speed reference → PID → BLDC voltage, plus a
//! feed-forward from the inverse of the static motor map so that the PID
//! only corrects the error. Voltage becomes duty by dividing by the bus
//! voltage (the paper's 11 V ≈ 21 % of 48 V).

use super::pid::{Pid, PidGains, PidTerms};
use super::smith::{SetpointFilter, SmithPredictor};

/// The predictor for a configuration (none if off or if its model is invalid).
fn predictor(cfg: &VelocityConfig) -> Option<SmithPredictor> {
    let m = cfg.smith?;
    SmithPredictor::new(&m.transfer_function(), cfg.sample_s).ok()
}

/// Velocity loop configuration (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityConfig {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
    pub d_filter_s: f64,
    /// Largest correction the PID may add or remove (V).
    pub pid_max_v: f64,
    pub ff: FeedForward,
    /// Static motor map: `speed = op_speed + gain·(V − op_v)` in the linear range.
    pub op_v: f64,
    pub op_speed_mps: f64,
    pub gain_mps_per_v: f64,
    /// Duty range: [0, 1] for a board that cannot reverse, [−1, 1] if it can.
    pub duty_min: f64,
    pub duty_max: f64,
    /// Reference acceleration / deceleration limits (m/s²; 0 = none).
    pub accel_max_mps2: f64,
    pub decel_max_mps2: f64,
    /// Braking feed-forward (s): while the shaped reference falls under the
    /// deceleration limit on a board that can reverse, the feed-forward adds
    /// the voltage whose steady speed is `v + this · dv/dt`, what the plant
    /// needs to follow the ramp (its effective time constant
    /// `1/p1 + 1/p2 − 1/z`). Without it the PID alone lagged the ramp inside
    /// the motor's dead zone and a stop from 2 m/s took 4.6 s. 0: off.
    pub brake_ff_s: f64,
    pub speed_max_mps: f64,
    /// Speed the saturating motor approaches (m/s): voltage beyond what the
    /// linear map needs for it (`op_v + (this − op_speed)/gain`) gives no
    /// more speed. 0: no saturation model.
    pub sat_speed_mps: f64,
    /// Back-calculation tracking time (s) against that saturation: each
    /// tick the integrator gives back `T/this` of the voltage asked beyond
    /// it. Without it the integrator kept what the saturated motor never
    /// delivered, and the 2 → 3 m/s step crept 3 % over for 4 s. 0: off.
    pub aw_tracking_s: f64,
    /// On a board that can reverse, drive a voltage asked below the dead
    /// zone (towards a slower speed than the map's zero) reversed past the
    /// dead zone, so that the map the PID sees stays linear through zero
    /// speed: without it the PID wound through a 15 V band that did
    /// nothing, and a 3 → 1 m/s step undershot 14 %.
    pub dead_zone_inverse: bool,
    /// Smith-predictor delay compensation around this model (`None`: the plain PID).
    pub smith: Option<super::smith::SmithModel>,
    /// Set-point weight b of the Smith loop's PI, `u = Kp (b r − ŷ) + I`
    /// (1: the plain PI; used only with `smith`).
    pub setpoint_weight: f64,
    /// Loop period the predictor's model is discretised at (s).
    pub sample_s: f64,
    /// Gains scheduled by speed (`None`: the fixed `kp`, `ki`, `kd`).
    pub schedule: Option<GainSchedule>,
}

/// Most operating points a [`GainSchedule`] holds.
pub const SCHEDULE_POINTS: usize = 4;

/// PID gains designed at one operating speed.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SchedulePoint {
    pub speed_mps: f64,
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
}

/// Gains designed at a few operating speeds, interpolated linearly in
/// between by the magnitude of the (shaped) speed reference and held
/// constant beyond the first and last point.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GainSchedule {
    points: [SchedulePoint; SCHEDULE_POINTS],
    len: usize,
}

impl GainSchedule {
    /// A schedule from points with a positive, finite speed and finite,
    /// non-negative gains (others are skipped), sorted by speed; points at
    /// the same speed keep the first. `None` if no point is usable.
    pub fn new(points: &[SchedulePoint]) -> Option<Self> {
        let mut ok: Vec<SchedulePoint> = points
            .iter()
            .copied()
            .filter(|p| {
                p.speed_mps.is_finite()
                    && p.speed_mps > 0.0
                    && [p.kp, p.ki, p.kd]
                        .iter()
                        .all(|g| g.is_finite() && *g >= 0.0)
            })
            .collect();
        ok.sort_by(|a, b| a.speed_mps.total_cmp(&b.speed_mps));
        ok.dedup_by(|b, a| a.speed_mps == b.speed_mps);
        ok.truncate(SCHEDULE_POINTS);
        if ok.is_empty() {
            return None;
        }
        let mut s = GainSchedule::default();
        s.points[..ok.len()].copy_from_slice(&ok);
        s.len = ok.len();
        Some(s)
    }

    pub fn points(&self) -> &[SchedulePoint] {
        &self.points[..self.len]
    }

    /// The gains (kp, ki, kd) at `speed_mps` (its magnitude).
    pub fn gains_at(&self, speed_mps: f64) -> (f64, f64, f64) {
        let pts = self.points();
        let v = if speed_mps.is_finite() {
            speed_mps.abs()
        } else {
            0.0
        };
        let g = |p: &SchedulePoint| (p.kp, p.ki, p.kd);
        if v <= pts[0].speed_mps {
            return g(&pts[0]);
        }
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            if v <= b.speed_mps {
                let f = (v - a.speed_mps) / (b.speed_mps - a.speed_mps);
                let lerp = |x: f64, y: f64| x + f * (y - x);
                return (lerp(a.kp, b.kp), lerp(a.ki, b.ki), lerp(a.kd, b.kd));
            }
        }
        g(&pts[pts.len() - 1])
    }
}

/// What the feed-forward from the inverse static motor map supplies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeedForward {
    /// Nothing: the PID does it all.
    Off,
    /// Only the voltage where the motor map leaves zero speed (its dead
    /// zone, `op_v − op_speed/gain`): the plant the PID sees is then the
    /// linear one it was designed for, at every speed, so the designed step
    /// response holds from standstill to the top of the linear range.
    DeadZone,
    /// The full inverse map `op_v + (v − op_speed)/gain`: the PID only
    /// corrects the error, but feed-forward and feedback both react to a
    /// reference step, so gains designed for pure feedback overshoot.
    Full,
}

impl FeedForward {
    pub fn from_param(v: f64) -> Self {
        match v as i64 {
            0 => FeedForward::Off,
            2 => FeedForward::Full,
            _ => FeedForward::DeadZone,
        }
    }
}

/// One step's result.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct VelocityOutput {
    /// Speed reference after the limits (m/s).
    pub speed_ref_mps: f64,
    /// Voltage asked of the motor (V).
    pub voltage_v: f64,
    /// BLDC duty in [duty_min, duty_max].
    pub duty: f64,
    pub terms: PidTerms,
}

/// Speed below which a zero reference counts as "stopped".
const STOPPED_MPS: f64 = 0.05;

#[derive(Debug, Clone)]
pub struct VelocityLoop {
    cfg: VelocityConfig,
    pid: Pid,
    smith: Option<SmithPredictor>,
    setpoint: SetpointFilter,
    shaped_ref_mps: Option<f64>,
    last: VelocityOutput,
}

impl VelocityLoop {
    pub fn new(cfg: VelocityConfig) -> Self {
        let gains = PidGains::new(cfg.kp, cfg.ki, cfg.kd)
            .with_d_filter(cfg.d_filter_s)
            .with_limits(-cfg.pid_max_v, cfg.pid_max_v);
        VelocityLoop {
            cfg,
            pid: Pid::new(gains),
            smith: predictor(&cfg),
            setpoint: SetpointFilter::default(),
            shaped_ref_mps: None,
            last: VelocityOutput::default(),
        }
    }

    pub fn config(&self) -> &VelocityConfig {
        &self.cfg
    }

    /// New configuration without a kick (bumpless gain change).
    pub fn set_config(&mut self, cfg: VelocityConfig) {
        let g = *self.pid.gains();
        // With a schedule, the next step sets the gains for its speed.
        let (kp, ki, kd) = match &cfg.schedule {
            Some(_) => (g.kp, g.ki, g.kd),
            None => (cfg.kp, cfg.ki, cfg.kd),
        };
        self.pid.set_gains(PidGains {
            kp,
            ki,
            kd,
            d_filter_s: cfg.d_filter_s,
            ..g
        });
        if cfg.smith != self.cfg.smith || cfg.sample_s != self.cfg.sample_s {
            self.smith = predictor(&cfg);
        }
        self.cfg = cfg;
    }

    pub fn last(&self) -> &VelocityOutput {
        &self.last
    }

    pub fn reset(&mut self) {
        self.pid.reset();
        if let Some(s) = &mut self.smith {
            s.clear();
        }
        self.setpoint.clear();
        self.shaped_ref_mps = None;
        self.last = VelocityOutput::default();
    }

    /// The voltage the Smith predictor's linear model is driven by: the
    /// applied voltage clipped to the static map's linear range, measured
    /// from the dead-zone voltage (below it the motor stands, above
    /// `linear_max_v` it saturates). Inside the range it differs from the
    /// applied voltage by a constant, which the predictor (differences only)
    /// does not see; it is continuous through zero for a reversing board.
    pub fn smith_input_v(&self, applied_v: f64) -> f64 {
        let c = &self.cfg;
        let Some(m) = c.smith else {
            return applied_v;
        };
        if !applied_v.is_finite() {
            return 0.0;
        }
        let dead_zone_v = self.dead_zone_v();
        let top_v = m.linear_max_v.max(dead_zone_v);
        (applied_v.abs().min(top_v) - dead_zone_v).max(0.0) * applied_v.signum()
    }

    /// Voltage where the static motor map leaves zero speed (V).
    fn dead_zone_v(&self) -> f64 {
        let c = &self.cfg;
        (c.op_v - c.op_speed_mps / c.gain_mps_per_v).max(0.0)
    }

    /// Inverse of the static motor map: the voltage that holds `speed_mps`.
    pub fn feed_forward_v(&self, speed_mps: f64) -> f64 {
        if speed_mps == 0.0 {
            return 0.0;
        }
        let c = &self.cfg;
        let dead_zone_v = self.dead_zone_v();
        let mag = speed_mps.abs();
        let v = match c.ff {
            FeedForward::Off => return 0.0,
            FeedForward::DeadZone => dead_zone_v,
            FeedForward::Full => (c.op_v + (mag - c.op_speed_mps) / c.gain_mps_per_v).max(0.0),
        };
        if speed_mps > 0.0 {
            v
        } else if self.cfg.duty_min < 0.0 {
            -v
        } else {
            0.0
        }
    }

    /// One loop step: returns the duty to send to the motor board.
    pub fn step(
        &mut self,
        speed_ref_mps: f64,
        measured_mps: f64,
        bus_v: f64,
        dt_s: f64,
    ) -> VelocityOutput {
        let c = self.cfg;
        let lowest = if c.duty_min < 0.0 {
            -c.speed_max_mps
        } else {
            0.0
        };
        let target = if speed_ref_mps.is_finite() {
            speed_ref_mps.clamp(lowest, c.speed_max_mps)
        } else {
            0.0
        };
        // Shape the reference with the acceleration limits.
        let prev = self
            .shaped_ref_mps
            .unwrap_or(measured_mps.clamp(lowest, c.speed_max_mps));
        let delta = target - prev;
        let speeding_up = target.abs() > prev.abs() && target.signum() * prev.signum() >= 0.0;
        let limit = if speeding_up {
            c.accel_max_mps2
        } else {
            c.decel_max_mps2
        };
        let shaped = if limit > 0.0 {
            prev + delta.clamp(-limit * dt_s, limit * dt_s)
        } else {
            target
        };
        self.shaped_ref_mps = Some(shaped);

        let bus = if bus_v.is_finite() && bus_v > 1.0 {
            bus_v
        } else {
            1.0
        };
        if shaped == 0.0 && measured_mps.abs() < STOPPED_MPS {
            // Stopped and asked to stay stopped: no creeping integrator.
            self.pid.reset();
            if let Some(s) = &mut self.smith {
                s.reset(0.0);
            }
            self.setpoint.prime(0.0);
            self.last = VelocityOutput {
                speed_ref_mps: 0.0,
                ..Default::default()
            };
            return self.last;
        }
        if let Some(sched) = &c.schedule {
            // Scheduled by the speed the motor is at (its operating point on
            // the map); bumpless: the PID balances a gain change with its
            // integrator.
            let at = if measured_mps.is_finite() {
                measured_mps
            } else {
                shaped
            };
            let (kp, ki, kd) = sched.gains_at(at);
            let g = *self.pid.gains();
            if (g.kp, g.ki, g.kd) != (kp, ki, kd) {
                self.pid.set_gains(PidGains { kp, ki, kd, ..g });
            }
        }
        let braking = c.duty_min < 0.0
            && !speeding_up
            && limit > 0.0
            && shaped.abs() < prev.abs()
            && dt_s > 0.0
            && c.gain_mps_per_v > 0.0;
        // Braking: drive the motor at the voltage whose steady speed is where
        // the plant must head to follow the ramp, `v + τ dv/dt` (through the
        // map, so its dead zone is crossed: a voltage inside it brakes nothing).
        let ff = if braking {
            self.feed_forward_v(shaped + c.brake_ff_s * (shaped - prev) / dt_s)
        } else {
            self.feed_forward_v(shaped)
        };
        // Anti-windup on the total: the PID may only use what the duty range leaves.
        let mut lo = (c.duty_min * bus - ff).max(-c.pid_max_v);
        if c.smith.is_some() && c.duty_min >= 0.0 && c.ff != FeedForward::Off {
            // A board that cannot reverse cannot brake either: every voltage
            // below the map's dead zone leaves the motor coasting alike, and
            // the predictor sees none of it. The strongly integrating Smith
            // PI, allowed to ask for less, winds its integrator down through
            // that band while nothing happens and undershoots when it has to
            // come back up (a 3 → 1 m/s step undershot 6 %; 0.5 % with this
            // limit). Not for the PID: its slow integrator uses the band to
            // come down to the new speed's level, and freezing it there made
            // the same step settle in 7 s instead of 2.8 s.
            lo = lo.max(self.dead_zone_v() - ff);
        }
        let mut hi = (c.duty_max * bus - ff).min(c.pid_max_v);
        if let Some(m) = &c.smith {
            // The predictor's model is linear: beyond the top of the motor's
            // linear range it would predict speed that never comes, and the
            // loop would wind up against it. With the predictor on, the
            // loop stays inside the range (which holds VEL_SPEED_MAX).
            hi = hi.min(m.linear_max_v - ff);
        }
        self.pid.set_limits(lo.min(hi), hi);
        let measured = if measured_mps.is_finite() {
            measured_mps
        } else {
            shaped
        };
        // Smith predictor: feed back the speed the plant will have once its
        // dead time has passed.
        let predicted = self.smith.as_ref().map(|s| s.correction()).unwrap_or(0.0);
        let reference = if self.smith.is_some() {
            let g = self.pid.gains();
            self.setpoint
                .step(shaped, g.kp, g.ki, c.setpoint_weight, dt_s)
        } else {
            shaped
        };
        let correction = self.pid.step(reference - measured - predicted, dt_s);
        let mut voltage = ff + correction;
        if c.duty_min < 0.0 && c.brake_ff_s > 0.0 && shaped == 0.0 && voltage * measured < 0.0 {
            // The ramp is over but the rover still rolls: the PID's braking
            // voltage starts at the dead zone, or it would only coast.
            voltage -= measured.signum() * self.dead_zone_v();
        }
        if c.dead_zone_inverse && c.duty_min < 0.0 && c.smith.is_none() && ff != 0.0 {
            // The PID works on the map's line through the dead zone: below
            // it (above it when reversing) the line asks for the other
            // direction, which the motor gives only past the dead zone's
            // other edge.
            let dz = self.dead_zone_v();
            if ff > 0.0 && voltage < dz {
                voltage -= 2.0 * dz;
            } else if ff < 0.0 && voltage > -dz {
                voltage += 2.0 * dz;
            }
        }
        let duty = (voltage / bus).clamp(c.duty_min, c.duty_max);
        if c.aw_tracking_s > 0.0 && c.sat_speed_mps > 0.0 && c.gain_mps_per_v > 0.0 && dt_s > 0.0 {
            // Back-calculation: what the saturated motor turns into no
            // speed is taken back from the integrator.
            let top_v = c.op_v + (c.sat_speed_mps - c.op_speed_mps) / c.gain_mps_per_v;
            let applied_v = duty * bus;
            let excess_v = applied_v - applied_v.clamp(-top_v, top_v);
            if excess_v != 0.0 {
                self.pid.adjust_integral(-excess_v * dt_s / c.aw_tracking_s);
            }
        }
        let model_input = self.smith_input_v(duty * bus);
        if let Some(s) = &mut self.smith {
            s.advance(model_input);
        }
        let mut terms = *self.pid.last();
        terms.ff = ff;
        terms.output = voltage;
        self.last = VelocityOutput {
            speed_ref_mps: shaped,
            voltage_v: voltage,
            duty,
            terms,
        };
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> VelocityConfig {
        VelocityConfig {
            kp: 10.0,
            ki: 5.0,
            kd: 0.0,
            d_filter_s: 0.0,
            pid_max_v: 30.0,
            ff: FeedForward::Full,
            op_v: 11.0,
            op_speed_mps: 1.0,
            gain_mps_per_v: 0.3,
            duty_min: 0.0,
            duty_max: 1.0,
            accel_max_mps2: 0.0,
            decel_max_mps2: 0.0,
            brake_ff_s: 0.0,
            speed_max_mps: 4.0,
            sat_speed_mps: 0.0,
            aw_tracking_s: 0.0,
            dead_zone_inverse: false,
            smith: None,
            setpoint_weight: 1.0,
            sample_s: 0.05,
            schedule: None,
        }
    }

    #[test]
    fn feed_forward_inverts_the_motor_map() {
        let l = VelocityLoop::new(cfg());
        assert!((l.feed_forward_v(1.0) - 11.0).abs() < 1e-12);
        // 2 m/s: 11 + 1/0.3 = 14.333 V
        assert!((l.feed_forward_v(2.0) - 14.333_333_333).abs() < 1e-6);
        assert_eq!(l.feed_forward_v(0.0), 0.0);
        assert_eq!(l.feed_forward_v(-1.0), 0.0, "no reverse when duty_min = 0");
        let mut c = cfg();
        c.duty_min = -1.0;
        assert!((VelocityLoop::new(c).feed_forward_v(-1.0) + 11.0).abs() < 1e-12);
    }

    /// Issue 15 item 3: braking along the deceleration ramp. At 2 m/s,
    /// decelerating at 2 m/s² for one 0.05 s period: the reference falls to
    /// 1.9 m/s; the plant must head for 1.9 − 2.116 · 2 = −2.332 m/s, which
    /// the map gives at −(11 + (2.332 − 1)/0.3) = −15.44 V; the PID adds
    /// 10 · (1.9 − 2.0) = −1 V (+ its integrator, 5 · 0.05 · (−0.05) = −0.0125 V).
    #[test]
    fn braking_feed_forward_follows_the_deceleration_ramp() {
        let c = VelocityConfig {
            duty_min: -1.0,
            decel_max_mps2: 2.0,
            brake_ff_s: 2.116,
            ..cfg()
        };
        let mut l = VelocityLoop::new(c);
        l.step(2.0, 2.0, 24.0, 0.05);
        let out = l.step(0.0, 2.0, 24.0, 0.05);
        assert!((out.speed_ref_mps - 1.9).abs() < 1e-12);
        let ff = -(11.0 + (2.116 * 2.0 - 1.9 - 1.0) / 0.3);
        let want = ff - 1.0 - 0.0125;
        assert!(
            (out.voltage_v - want).abs() < 1e-9,
            "{} vs {want}",
            out.voltage_v
        );
        assert!((want + 16.4525).abs() < 1e-3);
        // A board that cannot reverse coasts: no braking term.
        let mut l = VelocityLoop::new(VelocityConfig { duty_min: 0.0, ..c });
        l.step(2.0, 2.0, 24.0, 0.05);
        let out = l.step(0.0, 2.0, 24.0, 0.05);
        assert!(
            (out.voltage_v - (14.0 - 1.0 - 0.0125)).abs() < 1e-9,
            "{}",
            out.voltage_v
        );
        // The ramp over, still rolling at 0.5 m/s: the PID's −5 V braking
        // starts at the 7.667 V dead zone.
        let mut l = VelocityLoop::new(VelocityConfig {
            decel_max_mps2: 0.0,
            ..c
        });
        let out = l.step(0.0, 0.5, 24.0, 0.05);
        let dz = 11.0 - 1.0 / 0.3;
        assert!(
            (out.voltage_v - (-5.0 - 0.0625 - dz)).abs() < 1e-9,
            "{}",
            out.voltage_v
        );
    }

    /// Back-calculation: at 1 m/s asked for 4 m/s, the PID's 30.375 V on
    /// the 7.667 V dead-zone feed-forward is 38.04 V, 13.71 V past the
    /// 24.333 V (11 + (5 − 1)/0.3) where the motor reaches its 5 m/s; the
    /// integrator gives back 13.71 · 0.05/2 = 0.343 V of it.
    #[test]
    fn back_calculation_returns_what_the_saturated_motor_cannot_use() {
        let c = VelocityConfig {
            ff: FeedForward::DeadZone,
            sat_speed_mps: 5.0,
            aw_tracking_s: 2.0,
            pid_max_v: 40.0,
            ..cfg()
        };
        let mut l = VelocityLoop::new(c);
        let out = l.step(4.0, 1.0, 48.0, 0.05);
        let dz = 11.0 - 1.0 / 0.3;
        let i_step = 5.0 * 0.05 * 0.5 * 3.0;
        assert!(
            (out.voltage_v - (dz + 30.0 + i_step)).abs() < 1e-9,
            "{}",
            out.voltage_v
        );
        let excess = out.voltage_v - (11.0 + 4.0 / 0.3);
        assert!((l.pid.integral() - (i_step - excess * 0.05 / 2.0)).abs() < 1e-9);
        // Off: the integrator keeps it all.
        let mut l = VelocityLoop::new(VelocityConfig {
            aw_tracking_s: 0.0,
            ..c
        });
        l.step(4.0, 1.0, 48.0, 0.05);
        assert!((l.pid.integral() - i_step).abs() < 1e-12);
    }

    /// The dead-zone inverse on a board that can reverse: going forward
    /// (feed-forward +7.667 V) a PID asking −5 V more gives 2.667 V on the
    /// map's line, a negative speed, which the motor gives at
    /// 2.667 − 2 · 7.667 = −12.667 V; without the inverse the motor coasts.
    #[test]
    fn dead_zone_inverse_brakes_past_the_dead_zone() {
        let c = VelocityConfig {
            ff: FeedForward::DeadZone,
            ki: 0.0,
            duty_min: -1.0,
            dead_zone_inverse: true,
            ..cfg()
        };
        let dz = 11.0 - 1.0 / 0.3;
        let mut l = VelocityLoop::new(c);
        let out = l.step(1.0, 1.5, 48.0, 0.05);
        assert!(
            (out.voltage_v - (dz - 5.0 - 2.0 * dz)).abs() < 1e-9,
            "{}",
            out.voltage_v
        );
        // Above the dead zone nothing changes.
        let out = l.step(1.0, 0.9, 48.0, 0.05);
        assert!(
            (out.voltage_v - (dz + 1.0)).abs() < 1e-9,
            "{}",
            out.voltage_v
        );
        // A board that cannot reverse, or the inverse off: the asked voltage.
        for c in [
            VelocityConfig { duty_min: 0.0, ..c },
            VelocityConfig {
                dead_zone_inverse: false,
                ..c
            },
        ] {
            let mut l = VelocityLoop::new(c);
            let out = l.step(1.0, 1.5, 48.0, 0.05);
            assert!(
                (out.voltage_v - (dz - 5.0)).abs() < 1e-9,
                "{}",
                out.voltage_v
            );
        }
    }

    #[test]
    fn dead_zone_feed_forward() {
        let mut c = cfg();
        c.ff = FeedForward::DeadZone;
        let l = VelocityLoop::new(c);
        // 11 − 1/0.3 = 7.667 V, whatever the speed.
        assert!((l.feed_forward_v(1.0) - 7.666_666_667).abs() < 1e-6);
        assert!((l.feed_forward_v(3.0) - 7.666_666_667).abs() < 1e-6);
        c.ff = FeedForward::Off;
        assert_eq!(VelocityLoop::new(c).feed_forward_v(2.0), 0.0);
    }

    #[test]
    fn at_operating_point_duty_is_21_percent() {
        let mut l = VelocityLoop::new(cfg());
        let out = l.step(1.0, 1.0, 48.0, 0.05);
        // 11 V / 48 V = 0.229 (the paper rounds to 21 %).
        assert!((out.duty - 11.0 / 48.0).abs() < 1e-12);
        assert_eq!(out.terms.p, 0.0);
    }

    #[test]
    fn pid_adds_to_feed_forward() {
        let mut l = VelocityLoop::new(cfg());
        let out = l.step(1.0, 0.5, 48.0, 0.05);
        // P = 10·0.5, I = 5·0.05/2·0.5
        let want = 11.0 + 5.0 + 0.0625;
        assert!((out.voltage_v - want).abs() < 1e-12, "{}", out.voltage_v);
    }

    #[test]
    fn acceleration_limit_shapes_reference() {
        let mut c = cfg();
        c.accel_max_mps2 = 1.0;
        let mut l = VelocityLoop::new(c);
        let out = l.step(3.0, 1.0, 48.0, 0.1);
        assert!((out.speed_ref_mps - 1.1).abs() < 1e-12);
        let out = l.step(3.0, 1.0, 48.0, 0.1);
        assert!((out.speed_ref_mps - 1.2).abs() < 1e-12);
    }

    #[test]
    fn duty_saturation_does_not_wind_up() {
        let mut l = VelocityLoop::new(cfg());
        for _ in 0..500 {
            let out = l.step(4.0, 0.0, 48.0, 0.05);
            assert!(out.duty <= 1.0);
        }
        // The integrator stays within what the duty range leaves above the feed-forward.
        let ff = l.feed_forward_v(4.0);
        assert!(l.pid.integral() <= 48.0 - ff + 1e-9);
    }

    #[test]
    fn stopped_means_zero_duty() {
        let mut l = VelocityLoop::new(cfg());
        let out = l.step(0.0, 0.0, 48.0, 0.05);
        assert_eq!(out.duty, 0.0);
        let out = l.step(f64::NAN, 0.0, 48.0, 0.05);
        assert_eq!(out.duty, 0.0);
    }

    fn sched() -> GainSchedule {
        let pt = |speed_mps, kp, ki, kd| SchedulePoint {
            speed_mps,
            kp,
            ki,
            kd,
        };
        // Given out of order, with an unusable point: sorted, skipped.
        GainSchedule::new(&[
            pt(3.0, 30.0, 15.0, 1.0),
            pt(0.0, 99.0, 99.0, 99.0),
            pt(1.0, 10.0, 5.0, 0.2),
            pt(2.0, 14.0, 6.0, 0.4),
        ])
        .unwrap()
    }

    #[test]
    fn schedule_interpolates_by_speed_and_holds_at_the_ends() {
        let s = sched();
        assert_eq!(s.points().len(), 3);
        assert_eq!(s.gains_at(0.2), (10.0, 5.0, 0.2));
        assert_eq!(s.gains_at(1.0), (10.0, 5.0, 0.2));
        let (kp, ki, kd) = s.gains_at(1.5);
        assert!((kp - 12.0).abs() < 1e-12 && (ki - 5.5).abs() < 1e-12 && (kd - 0.3).abs() < 1e-12);
        let (kp, ki, _) = s.gains_at(-2.75);
        assert!((kp - 26.0).abs() < 1e-12 && (ki - 12.75).abs() < 1e-12);
        assert_eq!(s.gains_at(5.0), (30.0, 15.0, 1.0));
        assert_eq!(s.gains_at(f64::NAN), (10.0, 5.0, 0.2));
        assert!(GainSchedule::new(&[SchedulePoint::default()]).is_none());
    }

    #[test]
    fn scheduled_gains_follow_the_reference_without_a_kick() {
        let mut c = cfg();
        c.ff = FeedForward::DeadZone;
        c.accel_max_mps2 = 1.0;
        c.schedule = Some(sched());
        let mut l = VelocityLoop::new(c);
        // The speed follows a reference ramp from 1 to 3 m/s 0.1 m/s behind:
        // the gains (scheduled by the measured speed) change every tick, the
        // voltage must not jump.
        let mut prev: Option<f64> = None;
        let mut worst: f64 = 0.0;
        let mut speed = 0.9;
        for k in 0..80 {
            let r = if k < 20 { 1.0 } else { 3.0 };
            let out = l.step(r, speed, 48.0, 0.05);
            // During the ramp (the error constant, the gains moving) only.
            if let (Some(p), 22..=58) = (prev, k) {
                worst = worst.max((out.voltage_v - p).abs());
            }
            prev = Some(out.voltage_v);
            speed = out.speed_ref_mps - 0.1;
        }
        let g = l.pid.gains();
        // At 2.9 m/s: 14 + 0.9·16 = 28.4, 6 + 0.9·9 = 14.1, 0.4 + 0.9·0.6 = 0.94.
        assert!(
            (g.kp - 28.4).abs() < 1e-9 && (g.ki - 14.1).abs() < 1e-9 && (g.kd - 0.94).abs() < 1e-9,
            "{g:?}"
        );
        // Per tick the error stays 0.15 m/s, so the output only moves by the
        // integrator's Ki·T·e ≤ 0.11 V: the gain changes (Δkp·e up to 0.12 V
        // a tick, 2.9 V over the ramp) are balanced by the integrator.
        assert!(worst < 0.15, "largest voltage change per tick {worst:.3} V");
        // Without a schedule the fixed gains stay.
        let l = VelocityLoop::new(cfg());
        assert_eq!(l.pid.gains().kp, 10.0);
    }

    fn smith_cfg() -> VelocityConfig {
        VelocityConfig {
            ff: FeedForward::DeadZone,
            smith: Some(crate::control::smith::SmithModel::paper()),
            setpoint_weight: 0.5,
            duty_min: -1.0,
            ..cfg()
        }
    }

    #[test]
    fn smith_model_sees_only_the_linear_range() {
        // Dead zone 11 − 1/0.3 = 7.667 V; top of the linear range 21 V.
        let l = VelocityLoop::new(smith_cfg());
        let dz = 11.0 - 1.0 / 0.3;
        assert_eq!(
            l.smith_input_v(5.0),
            0.0,
            "the motor stands below the dead zone"
        );
        assert!((l.smith_input_v(14.0) - (14.0 - dz)).abs() < 1e-12);
        assert!(
            (l.smith_input_v(30.0) - (21.0 - dz)).abs() < 1e-12,
            "saturated"
        );
        assert!(
            (l.smith_input_v(-14.0) + (14.0 - dz)).abs() < 1e-12,
            "reverse"
        );
        assert_eq!(l.smith_input_v(0.0), 0.0);
        assert_eq!(l.smith_input_v(f64::NAN), 0.0);
        // Without the predictor the input is not touched.
        assert_eq!(VelocityLoop::new(cfg()).smith_input_v(30.0), 30.0);
    }

    #[test]
    fn smith_loop_keeps_the_voltage_inside_the_linear_range() {
        let mut l = VelocityLoop::new(smith_cfg());
        let mut peak: f64 = 0.0;
        l.step(1.0, 1.0, 48.0, 0.05);
        for _ in 0..40 {
            // A large step the plant never follows: the PI would ask for
            // the whole bus; the loop stops at the top of the linear range.
            let out = l.step(4.0, 1.0, 48.0, 0.05);
            peak = peak.max(out.duty * 48.0);
        }
        assert!(peak <= 21.0 + 1e-9 && peak > 20.0, "peak {peak}");
        // Slowing down on a board that cannot reverse: the loop stops at
        // the dead-zone voltage (below it the motor coasts just the same).
        let mut l = VelocityLoop::new(VelocityConfig {
            duty_min: 0.0,
            ..smith_cfg()
        });
        l.step(3.0, 3.0, 48.0, 0.05);
        let dz = 11.0 - 1.0 / 0.3;
        for _ in 0..40 {
            let out = l.step(1.0, 3.0, 48.0, 0.05);
            assert!(out.duty * 48.0 >= dz - 1e-9, "{}", out.duty * 48.0);
        }
        assert!((l.last().duty * 48.0 - dz).abs() < 1e-9);
        // The plain PID may use the whole bus.
        let mut p = VelocityLoop::new(cfg());
        p.step(1.0, 1.0, 48.0, 0.05);
        let out = p.step(4.0, 1.0, 48.0, 0.05);
        assert!(out.duty * 48.0 > 21.0);
    }
}
