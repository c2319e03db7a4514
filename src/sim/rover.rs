//! The whole simulated rover: velocity plant → front-wheel speed; steering
//! actuator → front-wheel angle; tricycle kinematics → rear-axle speed, yaw
//! rate and pose; free rear wheels → quantised encoder counts.
//!
//! Kinematics of a tricycle whose single front wheel is steered and driven,
//! with the reference point at the rear-axle midpoint: the front wheel rolls
//! at `v_f` along its own heading, so `Vx = v_f cos δ` and
//! `ω = v_f sin δ / L` (positive counter-clockwise for a left steer δ > 0),
//! and the rear wheels roll at `Vx ∓ ω d/2`.

use super::motor::{MotorMap, VelocityPlant};
use super::steering::SteeringActuator;
use crate::control::lti::LtiError;
pub use crate::interfaces::{Actuation, SensorSample};
use crate::params::{ParamStore, P};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};

/// The second undulation wave's spatial frequency over the first's, so that
/// the two waves do not line up and the road does not repeat every lap (the
/// value only looks like Euler's number).
#[allow(clippy::approx_constant)]
const SECOND_WAVE_RATIO: f64 = 2.718;
/// Model constants (SI); built from the `SIM_*` parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    pub map: MotorMap,
    pub zero: f64,
    pub pole1: f64,
    pub pole2: f64,
    pub delay_s: f64,
    pub bus_v: f64,
    pub steer_rate_rps: f64,
    pub steer_tau_s: f64,
    pub steer_stop_rad: f64,
    pub wheelbase_m: f64,
    pub track_m: f64,
    pub wheel_radius_m: f64,
    pub counts_per_rev: f64,
    /// Standard deviation of a white speed disturbance on the front wheel (m/s).
    pub speed_noise_mps: f64,
    /// Rear-wheel slip fraction: the encoders under-read by this share.
    pub slip: f64,
    /// Extra slip in patches of lower grip (fraction, the most a patch adds).
    pub slip_patch: f64,
    /// Length of one stretch of ground with one grip (m).
    pub patch_len_m: f64,
    /// Outward drift in turns per lateral acceleration ((m/s)/(m/s²) = s).
    pub slip_lat_s: f64,
    /// Left/right wheel radius mismatch (fraction): left larger by half, right smaller.
    pub wheel_radius_err: f64,
    /// Road-slope disturbance amplitude, as an equivalent motor voltage (V).
    pub undulation_v: f64,
    /// Wavelength of the undulation along the path (m).
    pub undulation_len_m: f64,
    pub seed: u64,
    /// Integration step (s).
    pub step_s: f64,
    /// The board's yaw-rate gyro, if it carries one.
    pub gyro: Option<GyroModel>,
    /// The Hall speed's noise (fraction of the speed), if the board
    /// measures the drive motor's speed.
    pub hall_noise: Option<f64>,
    /// How many times the rear wheels' slip the driven wheel spins by.
    pub spin_ratio: f64,
    /// The driven wheel's radius error (fraction, larger than assumed).
    pub drive_radius_err: f64,
}

/// A MEMS yaw-rate gyro's errors: what the estimator has to live with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroModel {
    /// Bias at 20 °C (rad/s).
    pub bias_rps: f64,
    /// White rate noise density (rad/s/√Hz).
    pub noise_rps_per_sqrt_hz: f64,
    /// Scale-factor error (fraction).
    pub scale_err: f64,
    /// Bias change per °C (rad/s/°C).
    pub temp_drift_rps_per_c: f64,
}

/// The board's temperature: 20 °C at power-on, warming by `WARM_C` with
/// time constant `WARM_TC_S` (the drive's electronics heating up).
const START_C: f64 = 20.0;
const WARM_C: f64 = 20.0;
const WARM_TC_S: f64 = 900.0;

/// The board's temperature at `time_s` since power-on (°C).
pub fn board_temp_c(time_s: f64) -> f64 {
    START_C + WARM_C * (1.0 - (-time_s.max(0.0) / WARM_TC_S).exp())
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig::from_params(&ParamStore::new())
    }
}

/// The longest step the world is integrated in under a simulated motor
/// board (s). The board acts on its own clock (its command watchdog, its
/// telemetry) and does so only between steps, so a step this short keeps
/// those timers as fine as a real board's loop; the headless mission runs,
/// which have no board, take `SIM_STEP` as it is.
pub const BOARD_STEP_MAX_S: f64 = 0.005;

impl SimConfig {
    /// The world for a simulated motor board: `from_params` with the step
    /// at most `BOARD_STEP_MAX_S`.
    pub fn for_board(p: &ParamStore) -> Self {
        let mut cfg = SimConfig::from_params(p);
        cfg.step_s = integration_step_s(
            p.get(P::SIM_STEP).min(BOARD_STEP_MAX_S),
            p.get(P::LOOP_PERIOD),
        );
        cfg
    }

    pub fn from_params(p: &ParamStore) -> Self {
        SimConfig {
            map: MotorMap {
                op_v: p.get(P::SIM_OP_V),
                op_speed_mps: p.get(P::SIM_OP_SPEED),
                gain_mps_per_v: p.get(P::SIM_DC_GAIN),
                linear_span_v: p.get(P::SIM_LIN_V),
                speed_max_mps: p.get(P::SIM_SPEED_MAX),
            },
            zero: p.get(P::SIM_ZERO),
            pole1: p.get(P::SIM_POLE1),
            pole2: p.get(P::SIM_POLE2),
            delay_s: p.get(P::SIM_DELAY),
            bus_v: p.get(P::SIM_BATT_V),
            steer_rate_rps: p.get(P::SIM_STR_RATE).to_radians(),
            steer_tau_s: p.get(P::SIM_STR_TAU),
            steer_stop_rad: p.get(P::SIM_STR_STOP).to_radians(),
            wheelbase_m: p.get(P::SIM_WHEELBASE),
            track_m: p.get(P::SIM_TRACK),
            wheel_radius_m: p.get(P::SIM_WHL_RADIUS),
            counts_per_rev: p.get(P::SIM_ENC_CPR),
            speed_noise_mps: p.get(P::SIM_SPEED_NOISE),
            slip: p.get(P::SIM_SLIP),
            slip_patch: p.get(P::SIM_SLIP_PATCH),
            patch_len_m: p.get(P::SIM_PATCH_LEN),
            slip_lat_s: p.get(P::SIM_SLIP_LAT),
            wheel_radius_err: p.get(P::SIM_WHL_R_ERR),
            undulation_v: p.get(P::SIM_UNDUL_V),
            undulation_len_m: p.get(P::SIM_UNDUL_LEN),
            seed: p.get(P::SIM_SEED) as u64,
            step_s: integration_step_s(p.get(P::SIM_STEP), p.get(P::LOOP_PERIOD)),
            gyro: (p.get(P::SIM_GYRO) != 0.0).then(|| GyroModel {
                bias_rps: p.get(P::SIM_GYR_BIAS),
                noise_rps_per_sqrt_hz: p.get(P::SIM_GYR_NOISE),
                scale_err: p.get(P::SIM_GYR_SCALE),
                temp_drift_rps_per_c: p.get(P::SIM_GYR_TDRIFT),
            }),
            hall_noise: (p.get(P::SIM_HALL) != 0.0).then(|| p.get(P::SIM_HALL_NSE)),
            spin_ratio: p.get(P::SIM_SPIN_RATIO),
            drive_radius_err: p.get(P::SIM_DRV_R_ERR),
        }
    }
}

/// The integration step: the longest at most `max_step_s` that divides
/// the loop period evenly, so that every period is whole sub-steps of one
/// length (the plant is discretised at exactly that step).
pub fn integration_step_s(max_step_s: f64, period_s: f64) -> f64 {
    if !(period_s.is_finite() && period_s > 0.0 && max_step_s.is_finite() && max_step_s > 0.0) {
        return max_step_s;
    }
    period_s / (period_s / max_step_s - 1e-9).ceil().max(1.0)
}

/// Ground truth, for tests and metrics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Truth {
    pub north_m: f64,
    pub east_m: f64,
    /// Clockwise from North (rad).
    pub yaw_rad: f64,
    pub front_speed_mps: f64,
    pub speed_mps: f64,
    pub yaw_rate_ccw_rps: f64,
    pub steer_rad: f64,
}

/// Injected faults (SIM_FAULT bits), for testing the failsafes.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimFaults {
    /// Bit 0: the left encoder stops counting.
    pub left_encoder_stuck: bool,
    /// Bit 1: the right encoder stops counting.
    pub right_encoder_stuck: bool,
    /// Bit 2: the right encoder jumps by a large count every sample.
    pub encoder_glitch: bool,
    /// Bit 3: the rover is blocked (an obstacle): the wheels do not turn.
    pub blocked: bool,
}

impl SimFaults {
    pub fn from_bits(bits: u32) -> Self {
        SimFaults {
            left_encoder_stuck: bits & 1 != 0,
            right_encoder_stuck: bits & 2 != 0,
            encoder_glitch: bits & 4 != 0,
            blocked: bits & 8 != 0,
        }
    }
}

#[derive(Debug, Clone)]
pub struct RoverSim {
    cfg: SimConfig,
    plant: VelocityPlant,
    steering: SteeringActuator,
    truth: Truth,
    time_s: f64,
    /// Distance each rear encoder has seen (m), after slip and radius
    /// error, before quantisation.
    left_m: f64,
    right_m: f64,
    /// Distance driven along the path (m): where on the ground the rover is,
    /// for the grip patches and the undulation.
    path_m: f64,
    /// The stretch of ground the rover is on and its extra slip.
    patch: (i64, f64),
    rng: SmallRng,
    noise: Option<Normal<f64>>,
    faults: SimFaults,
    /// Counts frozen when an encoder got stuck.
    frozen: (Option<i32>, Option<i32>),
    glitch_counts: i32,
    /// Mean steering angle over the last sub-step (rad).
    steer_mid_rad: f64,
    /// Sines and cosines carried between calls; `None` after the pose was set.
    trig: Option<Trig>,
    /// The board's own sensors (gyro, Hall speed) draw from their own
    /// stream, so that adding them leaves the world's randomness alone.
    sensor_rng: SmallRng,
    /// Heading change over the last `step` call, counter-clockwise (rad),
    /// and the call's length (s): the gyro's mean rate.
    last_turn: (f64, f64),
    /// The last readings of the gyro and the Hall speed.
    gyro_rps: Option<f64>,
    hall_rad_s: Option<f64>,
    /// Extra slip of the ground under the rover in the last sub-step.
    last_slip: f64,
}

/// Calls between two fresh evaluations of the carried sines and cosines.
const RESYNC_CALLS: u32 = 64;

/// (sin, cos) of the heading, of the mean steering angle and of the two
/// undulation phases, as the last call left them.
#[derive(Debug, Clone, Copy)]
struct Trig {
    yaw: (f64, f64),
    steer_mid: (f64, f64),
    waves: ((f64, f64), (f64, f64)),
    age: u32,
}

impl Default for Trig {
    fn default() -> Self {
        Trig {
            yaw: (0.0, 1.0),
            steer_mid: (0.0, 1.0),
            waves: ((0.0, 1.0), (0.0, 1.0)),
            age: 0,
        }
    }
}

impl RoverSim {
    pub fn new(cfg: SimConfig) -> Result<Self, LtiError> {
        let plant = VelocityPlant::new(
            cfg.map,
            cfg.zero,
            cfg.pole1,
            cfg.pole2,
            cfg.delay_s,
            cfg.step_s,
        )?;
        let noise = if cfg.speed_noise_mps > 0.0 {
            Normal::new(0.0, cfg.speed_noise_mps).ok()
        } else {
            None
        };
        Ok(RoverSim {
            cfg,
            plant,
            steering: SteeringActuator::new(
                cfg.steer_rate_rps,
                cfg.steer_tau_s,
                cfg.steer_stop_rad,
            ),
            truth: Truth::default(),
            time_s: 0.0,
            left_m: 0.0,
            right_m: 0.0,
            path_m: 0.0,
            patch: (0, f64::NAN),
            rng: SmallRng::seed_from_u64(cfg.seed),
            noise,
            faults: SimFaults::default(),
            frozen: (None, None),
            glitch_counts: 0,
            steer_mid_rad: 0.0,
            trig: None,
            sensor_rng: SmallRng::seed_from_u64(cfg.seed ^ 0x6779_726f),
            last_turn: (0.0, 0.0),
            gyro_rps: None,
            hall_rad_s: None,
            last_slip: 0.0,
        })
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    pub fn truth(&self) -> &Truth {
        &self.truth
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Start at a steady speed, driving straight (for step experiments).
    pub fn settle_at_speed(&mut self, voltage_v: f64) {
        self.plant.settle_at(voltage_v);
        self.truth.front_speed_mps = self.plant.speed_mps();
        self.truth.speed_mps = self.plant.speed_mps();
    }

    /// Place the rover (for starting at home).
    pub fn set_pose(&mut self, north_m: f64, east_m: f64, yaw_rad: f64) {
        self.truth.north_m = north_m;
        self.truth.east_m = east_m;
        self.truth.yaw_rad = yaw_rad;
        self.trig = None;
    }

    fn counts(&self, distance_m: f64) -> i32 {
        let per_count = std::f64::consts::TAU * self.cfg.wheel_radius_m / self.cfg.counts_per_rev;
        let c = (distance_m / per_count).floor();
        // A 32-bit hardware counter wraps; so does ours.
        (c.rem_euclid(4_294_967_296.0) as u64 as u32) as i32
    }

    /// Inject (or clear) faults.
    pub fn set_faults(&mut self, f: SimFaults) {
        if f.left_encoder_stuck && self.frozen.0.is_none() {
            self.frozen.0 = Some(self.counts(self.left_m));
        }
        if !f.left_encoder_stuck {
            self.frozen.0 = None;
        }
        if f.right_encoder_stuck && self.frozen.1.is_none() {
            self.frozen.1 = Some(self.counts(self.right_m));
        }
        if !f.right_encoder_stuck {
            self.frozen.1 = None;
        }
        self.faults = f;
    }

    /// Change the bus voltage (a draining battery).
    pub fn set_bus_voltage(&mut self, v: f64) {
        if v.is_finite() && v > 0.0 {
            self.cfg.bus_v = v;
        }
    }

    /// Distance driven along the path so far (m).
    pub fn path_m(&self) -> f64 {
        self.path_m
    }

    /// Extra slip of the stretch of ground under the rover: each stretch of
    /// `patch_len_m` draws its grip from a generator seeded by the stretch's
    /// index, so the ground is the same on every run and the draw does not
    /// disturb the other random streams.
    fn patch_slip(&mut self) -> f64 {
        if self.cfg.slip_patch <= 0.0 {
            return 0.0;
        }
        let idx = (self.path_m / self.cfg.patch_len_m.max(0.1)).floor() as i64;
        if idx != self.patch.0 || self.patch.1.is_nan() {
            let mut r = SmallRng::seed_from_u64(
                self.cfg.seed ^ (idx as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            let low_grip = r.gen_bool(0.3);
            let depth: f64 = r.gen_range(0.0..=1.0);
            self.patch = (
                idx,
                if low_grip {
                    depth * self.cfg.slip_patch
                } else {
                    0.0
                },
            );
        }
        self.patch.1
    }

    /// The equivalent motor voltage of the road slope at the rover (V).
    /// Wavenumber of the undulation (rad/m).
    fn undulation_k(&self) -> f64 {
        std::f64::consts::TAU / self.cfg.undulation_len_m.max(0.1)
    }

    /// Phases of the two undulation waves at path length `path_m`.
    fn undulation_phases(&self, path_m: f64) -> (f64, f64) {
        let k = self.undulation_k();
        // Two incommensurate waves, so the road does not repeat every lap.
        (k * path_m, SECOND_WAVE_RATIO * k * path_m + 1.0)
    }

    /// The current sensor readings.
    pub fn sample(&self) -> SensorSample {
        SensorSample {
            time_s: self.time_s,
            left_counts: self.frozen.0.unwrap_or_else(|| self.counts(self.left_m)),
            right_counts: self
                .frozen
                .1
                .unwrap_or_else(|| self.counts(self.right_m))
                .wrapping_add(self.glitch_counts),
            steer_angle_rad: self.steering.angle_rad(),
            bus_voltage_v: self.cfg.bus_v,
            drive_wheel_rad_s: self.hall_rad_s,
            yaw_rate_rad_s: self.gyro_rps,
            imu_temp_c: self.cfg.gyro.map(|_| board_temp_c(self.time_s)),
        }
    }

    /// Hold `act` for `dt_s` (integrated in steps of at most `step_s`) and
    /// return the sensor readings at the end.
    pub fn step(&mut self, act: &Actuation, dt_s: f64) -> SensorSample {
        let duty = if act.duty.is_finite() {
            act.duty.clamp(-1.0, 1.0)
        } else {
            0.0
        };
        let drive_v = duty * self.cfg.bus_v;
        let mut remaining = dt_s.max(0.0);
        let mut turned_rad = 0.0;
        // Sines and cosines are turned by the small angle of each
        // integration step (`turn`): the same numbers to ~1e-15, at a tenth
        // of the cost of calling sin and cos. They are carried from call to
        // call and taken afresh from their angles every `RESYNC_CALLS`
        // calls, so that rounding cannot accumulate.
        if self.trig.is_none_or(|t| t.age >= RESYNC_CALLS) {
            let (ph1, ph2) = self.undulation_phases(self.path_m);
            self.trig = Some(Trig {
                yaw: self.truth.yaw_rad.sin_cos(),
                steer_mid: self.steer_mid_rad.sin_cos(),
                waves: (ph1.sin_cos(), ph2.sin_cos()),
                age: 0,
            });
        }
        let trig = self.trig.unwrap_or_default();
        let mut yaw_sc = trig.yaw;
        // Each sub-step is integrated with the front wheel's mean speed and
        // mean steering angle over it (the trapezoid rule): the speed at
        // both ends comes from the exactly discretised plant and the angle
        // from the exactly solved actuator, so the pose is second-order
        // accurate in the step. `steer_mid` is the mean angle of the last
        // sub-step, turned from one sub-step to the next.
        let mut steer_rad = self.steering.angle_rad();
        let mut steer_mid = self.steer_mid_rad;
        let mut steer_sc = trig.steer_mid;
        let undulating = self.cfg.undulation_v > 0.0;
        let (mut wave1, mut wave2) = if undulating {
            trig.waves
        } else {
            ((0.0, 1.0), (0.0, 1.0))
        };
        let k_undul = self.undulation_k();
        let half_track_m = 0.5 * self.cfg.track_m;
        let inv_wheelbase = 1.0 / self.cfg.wheelbase_m;
        let e = self.cfg.wheel_radius_err;
        // A larger wheel turns fewer times over the same ground.
        let (left_gain, right_gain) = (1.0 / (1.0 + 0.5 * e), 1.0 / (1.0 - 0.5 * e));
        while remaining > 1e-12 {
            // The plant is discretised at exactly step_s; a shorter final slice
            // still advances it a full step (the autopilot period is a multiple).
            let h = self.cfg.step_s.min(remaining);
            remaining -= h;
            // The road slope under the rover acts like a voltage taken off
            // (uphill) or added (downhill) at the motor. It is taken where
            // the rover will be half-way through the sub-step (the waves'
            // phases moved on to first order), so the plant's held input is
            // the slope's mean over it to second order.
            let slope_v = if undulating {
                let half = 0.5 * k_undul * (self.truth.front_speed_mps * steer_sc.1).abs() * h;
                self.cfg.undulation_v
                    * (0.7 * (wave1.0 + wave1.1 * half)
                        + 0.3 * (wave2.0 + wave2.1 * SECOND_WAVE_RATIO * half))
            } else {
                0.0
            };
            let voltage = drive_v - slope_v;
            let mut v_start = self.truth.front_speed_mps;
            let mut v_end = self.plant.step(voltage);
            if let Some(n) = self.noise {
                v_end += n.sample(&mut self.rng);
            }
            if self.faults.blocked {
                // Against an obstacle the motor stalls: hold the plant at rest.
                self.plant.settle_at(0.0);
                (v_start, v_end) = (0.0, 0.0);
            }
            let v_f = 0.5 * (v_start + v_end);
            let delta = self.steering.step(act.steer_cmd, h);
            let mid = 0.5 * (steer_rad + delta);
            steer_sc = turn(steer_sc, mid - steer_mid);
            steer_mid = mid;
            steer_rad = delta;
            let vx = v_f * steer_sc.1;
            let omega = v_f * steer_sc.0 * inv_wheelbase;
            // Lateral slip: outwards (to the right in a left turn), in
            // proportion to the lateral acceleration vx·ω.
            let v_out = self.cfg.slip_lat_s * vx * omega;
            let t = &mut self.truth;
            let (sin_mid, cos_mid) = turn(yaw_sc, -0.5 * omega * h);
            t.north_m += (vx * cos_mid - v_out * sin_mid) * h;
            t.east_m += (vx * sin_mid + v_out * cos_mid) * h;
            t.yaw_rad = crate::maths::wrap_pi(t.yaw_rad - omega * h);
            turned_rad += omega * h;
            yaw_sc = turn(yaw_sc, -omega * h);
            if undulating {
                let ds = k_undul * vx.abs() * h;
                wave1 = turn(wave1, ds);
                wave2 = turn(wave2, SECOND_WAVE_RATIO * ds);
            }
            t.front_speed_mps = v_end;
            self.last_slip = self.cfg.slip + self.patch_slip();
            let read = (1.0 - self.last_slip) * h;
            self.left_m += (vx - omega * half_track_m) * read * left_gain;
            self.right_m += (vx + omega * half_track_m) * read * right_gain;
            self.path_m += vx.abs() * h;
            self.time_s += h;
        }
        self.steer_mid_rad = steer_mid;
        self.trig = Some(Trig {
            yaw: yaw_sc,
            steer_mid: steer_sc,
            waves: if undulating {
                (wave1, wave2)
            } else {
                trig.waves
            },
            age: trig.age + 1,
        });
        // The truth at the end of the call, as a sample of the plant (the
        // sub-steps used the means over each).
        let end_sc = turn(steer_sc, steer_rad - steer_mid);
        let t = &mut self.truth;
        t.speed_mps = t.front_speed_mps * end_sc.1;
        t.yaw_rate_ccw_rps = t.front_speed_mps * end_sc.0 * inv_wheelbase;
        t.steer_rad = steer_rad;
        if self.faults.encoder_glitch {
            self.glitch_counts = self.glitch_counts.wrapping_add(100_000);
        }
        self.last_turn = (turned_rad, dt_s.max(0.0));
        self.read_board_sensors();
        self.sample()
    }
}

impl RoverSim {
    /// The gyro's mean rate over the last call, and the driven wheel's
    /// speed: the front wheel spins on the ground `spin_ratio` times the
    /// slip the rear wheels under-read it by (the same grip, shared as the
    /// tyres share it), seen through the Hall sensors' few edges per sample
    /// and a radius known only roughly.
    fn read_board_sensors(&mut self) {
        let (turned, dt) = self.last_turn;
        let unit = |rng: &mut SmallRng| -> f64 { rand_distr::StandardNormal.sample(rng) };
        self.gyro_rps = match self.cfg.gyro {
            Some(g) if dt > 0.0 => {
                let temp = board_temp_c(self.time_s);
                let bias = g.bias_rps + g.temp_drift_rps_per_c * (temp - START_C);
                let noise = g.noise_rps_per_sqrt_hz / dt.sqrt() * unit(&mut self.sensor_rng);
                Some((1.0 + g.scale_err) * turned / dt + bias + noise)
            }
            Some(_) => self.gyro_rps,
            None => None,
        };
        self.hall_rad_s = self.cfg.hall_noise.map(|sd| {
            let v = self.truth.front_speed_mps * (1.0 + self.cfg.spin_ratio * self.last_slip);
            let r = self.cfg.wheel_radius_m.max(1e-3) * (1.0 + self.cfg.drive_radius_err);
            v / r * (1.0 + sd * unit(&mut self.sensor_rng))
        });
    }
}

/// (sin, cos) of an angle turned by `dx` rad: the angle-addition formulas
/// with the sine and cosine of a small `dx` from their Taylor series (the
/// first omitted terms, x¹¹/11! and x¹⁰/10!, are below 1e-20 under 0.05 rad),
/// or from `sin_cos` for a larger one. The second undulation wave turns by
/// 0.02–0.03 rad per step at 2–3 m/s, so the bound must sit above that.
fn turn((s, c): (f64, f64), dx: f64) -> (f64, f64) {
    let (sd, cd) = if dx.abs() < 0.05 {
        let x2 = dx * dx;
        (
            dx * (1.0
                - x2 * (1.0 / 6.0)
                    * (1.0
                        - x2 * (1.0 / 20.0)
                            * (1.0 - x2 * (1.0 / 42.0) * (1.0 - x2 * (1.0 / 72.0))))),
            1.0 - x2
                * 0.5
                * (1.0 - x2 * (1.0 / 12.0) * (1.0 - x2 * (1.0 / 30.0) * (1.0 - x2 * (1.0 / 56.0)))),
        )
    } else {
        dx.sin_cos()
    };
    (s * cd + c * sd, c * cd - s * sd)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turning_by_small_angles_matches_sin_and_cos() {
        let mut sc = 0.3f64.sin_cos();
        let mut a = 0.3f64;
        for k in 0..10_000 {
            let dx = 0.049 * ((k as f64) * 0.37).sin();
            sc = turn(sc, dx);
            a += dx;
        }
        let (s, c) = a.sin_cos();
        assert!(
            (sc.0 - s).abs() < 1e-12 && (sc.1 - c).abs() < 1e-12,
            "{sc:?} vs {s}, {c}"
        );
        // One step just under the bound is exact to rounding.
        let near = turn((0.0, 1.0), 0.0499);
        assert!(
            (near.0 - 0.0499f64.sin()).abs() < 2e-17 && (near.1 - 0.0499f64.cos()).abs() < 2e-16
        );
        let big = turn((0.0, 1.0), 1.0);
        assert!((big.0 - 1f64.sin()).abs() < 1e-15 && (big.1 - 1f64.cos()).abs() < 1e-15);
    }

    /// The perfect world: the tests below measure the plant, not the ground.
    fn ideal() -> SimConfig {
        SimConfig::from_params(&crate::params::World::Ideal.params())
    }

    #[test]
    fn straight_run_counts_match_distance() {
        let mut sim = RoverSim::new(ideal()).unwrap();
        sim.settle_at_speed(11.0);
        let act = Actuation {
            duty: 11.0 / 48.0,
            steer_cmd: 0.0,
        };
        for _ in 0..200 {
            sim.step(&act, 0.05);
        }
        // 10 s at 1 m/s: 10 m; one count = 2π·0.15/2048 m.
        let s = sim.sample();
        let per_count = std::f64::consts::TAU * 0.15 / 2048.0;
        assert!((s.left_counts as f64 * per_count - 10.0).abs() < 1e-3);
        assert_eq!(s.left_counts, s.right_counts);
        assert!((sim.truth().north_m - 10.0).abs() < 1e-6);
        assert!((sim.time_s() - 10.0).abs() < 1e-9);
    }

    #[test]
    fn steady_turn_has_tricycle_curvature() {
        let mut sim = RoverSim::new(ideal()).unwrap();
        sim.settle_at_speed(11.0);
        // Steer left until ~0.2 rad, then hold.
        while sim.truth().steer_rad < 0.2 {
            sim.step(
                &Actuation {
                    duty: 11.0 / 48.0,
                    steer_cmd: 0.2,
                },
                0.005,
            );
        }
        sim.step(
            &Actuation {
                duty: 11.0 / 48.0,
                steer_cmd: 0.0,
            },
            1.0,
        );
        let t = *sim.truth();
        let kappa = t.yaw_rate_ccw_rps / t.speed_mps;
        assert!((kappa - t.steer_rad.tan() / 1.0).abs() < 1e-9);
        assert!(kappa > 0.0, "left steer gives a counter-clockwise turn");
    }

    #[test]
    fn same_seed_same_run() {
        let mut cfg = ideal();
        cfg.speed_noise_mps = 0.05;
        let run = |cfg: SimConfig| {
            let mut sim = RoverSim::new(cfg).unwrap();
            let mut out = Vec::new();
            for k in 0..100 {
                out.push(sim.step(
                    &Actuation {
                        duty: 0.3,
                        steer_cmd: if k < 50 { 0.3 } else { -0.3 },
                    },
                    0.05,
                ));
            }
            out
        };
        assert_eq!(run(cfg), run(cfg));
        let mut other = cfg;
        other.seed = 2;
        assert_ne!(run(cfg), run(other));
    }

    fn drive(cfg: SimConfig, steer: f64, secs: f64) -> RoverSim {
        let mut sim = RoverSim::new(cfg).unwrap();
        sim.settle_at_speed(11.0);
        let act = Actuation {
            duty: 11.0 / 48.0,
            steer_cmd: steer,
        };
        for _ in 0..(secs / 0.05) as usize {
            sim.step(&act, 0.05);
        }
        sim
    }

    #[test]
    fn radius_mismatch_reads_as_a_turn() {
        let mut cfg = ideal();
        cfg.wheel_radius_err = 0.01;
        let sim = drive(cfg, 0.0, 10.0);
        let s = sim.sample();
        // Truly straight, but the larger left wheel counts 1 % fewer turns.
        assert!(sim.truth().east_m.abs() < 1e-9);
        let ratio = s.left_counts as f64 / s.right_counts as f64;
        assert!((ratio - 0.995 / 1.005).abs() < 2e-4, "{ratio}");
    }

    #[test]
    fn slip_patches_are_seeded_and_bounded() {
        let mut cfg = ideal();
        cfg.slip = 0.02;
        cfg.slip_patch = 0.05;
        cfg.patch_len_m = 2.0;
        let a = drive(cfg, 0.0, 60.0);
        let b = drive(cfg, 0.0, 60.0);
        assert_eq!(a.sample(), b.sample());
        let per_count = std::f64::consts::TAU * 0.15 / 2048.0;
        let read = a.sample().left_counts as f64 * per_count / a.truth().north_m;
        // 2 % always, up to 5 % more on 30 % of the ground: 0.9725 expected
        // (0.98 without the patches).
        assert!(read < 0.978 && read > 0.955, "{read}");
        cfg.seed = 7;
        assert_ne!(drive(cfg, 0.0, 60.0).sample(), a.sample());
    }

    #[test]
    fn lateral_slip_drifts_outwards() {
        let gripping = drive(ideal(), 0.3, 6.0);
        let mut cfg = ideal();
        cfg.slip_lat_s = 0.05;
        let slipping = drive(cfg, 0.3, 6.0);
        // Same encoder counts, a wider circle: farther from its centre.
        assert_eq!(gripping.sample().left_counts, slipping.sample().left_counts);
        let r = |s: &RoverSim| {
            // Left turn from heading North at the origin: centre to the West.
            let radius = 1.0 / gripping.truth().steer_rad.tan();
            (s.truth().north_m).hypot(s.truth().east_m + radius)
        };
        assert!(
            r(&slipping) > r(&gripping) + 0.02,
            "{} {}",
            r(&slipping),
            r(&gripping)
        );
    }

    #[test]
    fn undulation_disturbs_the_speed() {
        let mut cfg = ideal();
        cfg.undulation_v = 2.0;
        let flat = drive(ideal(), 0.0, 20.0);
        let hilly = drive(cfg, 0.0, 20.0);
        // Open loop, the speed now depends on the slope under the rover.
        assert!((flat.truth().speed_mps - 1.0).abs() < 1e-3);
        assert!(
            (hilly.truth().speed_mps - 1.0).abs() > 0.02,
            "{}",
            hilly.truth().speed_mps
        );
    }

    /// Drive one fixed command sequence (speed and steering changing every
    /// period, as the loops do) with integration step `step_s`; the true
    /// position every period.
    fn drive_varied(step_s: f64, rtk: bool, secs: f64) -> Vec<(f64, f64)> {
        let mut cfg = if rtk { SimConfig::default() } else { ideal() };
        cfg.step_s = step_s;
        cfg.speed_noise_mps = 0.0;
        let mut sim = RoverSim::new(cfg).unwrap();
        let mut out = Vec::new();
        for k in 0..(secs / 0.05) as usize {
            let t = k as f64 * 0.05;
            let act = Actuation {
                duty: 0.3 + 0.15 * (0.31 * t).sin() + 0.05 * (2.3 * t).sin(),
                steer_cmd: 0.8 * (0.7 * t).sin() * (0.13 * t).cos(),
            };
            sim.step(&act, 0.05);
            let tr = sim.truth();
            out.push((tr.north_m, tr.east_m));
        }
        out
    }

    /// The pose error of an integration step against a 0.5 ms reference
    /// over ten minutes of varied driving, open loop (no controller to
    /// hide it): the largest distance between the two true positions.
    fn step_error_m(step_s: f64, rtk: bool) -> f64 {
        let reference = drive_varied(0.0005, rtk, 600.0);
        let run = drive_varied(step_s, rtk, 600.0);
        run.iter()
            .zip(&reference)
            .map(|(a, b)| ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt())
            .fold(0.0, f64::max)
    }

    /// Mean speed and angle over each sub-step, the plant and the actuator
    /// exact: second order. The Euler-like integration before (end-of-step
    /// speed and angle, an Euler step of the actuator's lag) was 1.46 m off
    /// after ten minutes at 5 ms in the ideal world.
    #[test]
    fn integration_is_second_order_and_the_default_step_is_accurate() {
        let (e5, e10) = (step_error_m(0.005, false), step_error_m(0.01, false));
        assert!(e5 < 0.002, "ideal world, 5 ms: {e5} m");
        assert!(
            e10 > 3.0 * e5,
            "second order: {e5} m at 5 ms, {e10} m at 10 ms"
        );
        let default_step = SimConfig::default().step_s;
        assert_eq!(default_step, 0.025);
        let ideal = step_error_m(default_step, false);
        assert!(ideal < 0.02, "ideal world, default step: {ideal} m");
        // The undulating, slipping world: 0.18 m over ~1 km driven.
        let rtk = step_error_m(default_step, true);
        assert!(rtk < 0.3, "RTK world, default step: {rtk} m");
    }

    #[test]
    fn the_step_divides_the_loop_period() {
        assert_eq!(integration_step_s(0.025, 0.05), 0.025);
        assert_eq!(integration_step_s(0.005, 0.05), 0.005);
        assert!((integration_step_s(0.025, 0.02) - 0.02).abs() < 1e-15);
        assert!((integration_step_s(0.025, 0.03) - 0.015).abs() < 1e-15);
        assert!((integration_step_s(0.04, 0.05) - 0.025).abs() < 1e-15);
        assert_eq!(integration_step_s(0.025, f64::NAN), 0.025);
    }

    /// Under a board the world steps at most 5 ms, so the board's watchdog
    /// trips within 5 ms of its deadline (a 25 ms step let it trip 25 ms
    /// late); a finer SIM_STEP stays as it is.
    #[test]
    fn a_board_steps_the_world_finely() {
        let p = ParamStore::new();
        assert_eq!(SimConfig::from_params(&p).step_s, 0.025);
        assert_eq!(SimConfig::for_board(&p).step_s, 0.005);
        let mut fine = ParamStore::new();
        fine.set(P::SIM_STEP, 0.001).unwrap();
        assert_eq!(SimConfig::for_board(&fine).step_s, 0.001);
    }
}
