//! The control cascade in the order of the paper's block diagrams, run once
//! per loop tick: encoder counts → odometry → (speed reference → velocity
//! loop → duty) and (curvature reference → curvature loop → steering
//! reference → steering loop → steering command).

use crate::control::curvature::{CurvatureConfig, CurvatureLoop, CurvatureOutput};
use crate::control::steering::{SteeringConfig, SteeringLoop, SteeringOutput};
use crate::control::velocity::{
    FeedForward, GainSchedule, SchedulePoint, VelocityConfig, VelocityLoop, VelocityOutput,
};
use crate::estimation::odometry::{Odometry, OdometryConfig, OdometryState};
use crate::interfaces::{Actuation, SensorSample};
use crate::params::{ParamStore, P};

const G_MPS2: f64 = 9.80665;

/// All loop configurations, derived from the parameters in one place.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CascadeConfig {
    pub velocity: VelocityConfig,
    pub curvature: CurvatureConfig,
    pub steering: SteeringConfig,
    pub odometry: OdometryConfig,
    pub nominal_bus_v: f64,
}

impl CascadeConfig {
    pub fn from_params(p: &ParamStore) -> Self {
        let max_steer_rad = p
            .get(P::STR_MAX_DEG)
            .min(p.get(P::STR_STOP_DEG))
            .to_radians();
        CascadeConfig {
            velocity: VelocityConfig {
                kp: p.get(P::VEL_KP),
                ki: p.get(P::VEL_KI),
                kd: p.get(P::VEL_KD),
                d_filter_s: p.get(P::VEL_FILT),
                pid_max_v: p.get(P::VEL_PID_MAX),
                ff: FeedForward::from_param(p.get(P::VEL_FF_ENABLE)),
                op_v: p.get(P::VEL_OP_V),
                op_speed_mps: p.get(P::VEL_OP_SPEED),
                gain_mps_per_v: p.get(P::VEL_GAIN),
                duty_min: p.get(P::VEL_DUTY_MIN),
                duty_max: p.get(P::VEL_DUTY_MAX),
                accel_max_mps2: p.get(P::VEL_ACCEL_MAX),
                decel_max_mps2: p.get(P::VEL_DECEL_MAX),
                // The plant model's effective time constant for a ramp:
                // G⁻¹ of a ramp a·t needs (v + a (1/p1 + 1/p2 − 1/z)) / K.
                brake_ff_s: if p.get(P::VEL_BRAKE_FF) != 0.0 {
                    (1.0 / p.get(P::VEL_SM_POLE1) + 1.0 / p.get(P::VEL_SM_POLE2)
                        - 1.0 / p.get(P::VEL_SM_ZERO))
                    .max(0.0)
                } else {
                    0.0
                },
                speed_max_mps: p.get(P::VEL_SPEED_MAX),
                sat_speed_mps: p.get(P::VEL_SAT_SPEED),
                aw_tracking_s: p.get(P::VEL_AW_TT),
                dead_zone_inverse: p.get(P::VEL_DZ_INV) != 0.0,
                smith: (p.get(P::VEL_SMITH) != 0.0).then(|| crate::control::smith::SmithModel {
                    dc_gain_mps_per_v: p.get(P::VEL_SM_GAIN),
                    zero: p.get(P::VEL_SM_ZERO),
                    pole1: p.get(P::VEL_SM_POLE1),
                    pole2: p.get(P::VEL_SM_POLE2),
                    delay_s: p.get(P::VEL_SM_DELAY),
                    linear_max_v: p.get(P::VEL_LIN_MAX_V),
                }),
                setpoint_weight: p.get(P::VEL_SM_B),
                sample_s: p.get(P::LOOP_PERIOD),
                schedule: gain_schedule(p),
            },
            curvature: CurvatureConfig {
                kp: p.get(P::CRV_KP),
                ki: p.get(P::CRV_KI),
                kd: p.get(P::CRV_KD),
                d_filter_s: p.get(P::CRV_FILT),
                ff_enable: p.get(P::CRV_FF_ENABLE) != 0.0,
                wheelbase_m: p.get(P::VEH_WHEELBASE),
                max_steer_rad,
                max_lat_accel_mps2: p.get(P::TURN_MAX_G) * G_MPS2,
                min_speed_mps: p.get(P::CRV_MIN_SPEED),
                ref_tc_s: p.get(P::CRV_REF_TC),
                model_tc_s: p.get(P::CRV_MODEL_TC),
            },
            steering: SteeringConfig {
                kp: p.get(P::STR_KP),
                ki: p.get(P::STR_KI),
                kd: p.get(P::STR_KD),
                d_filter_s: p.get(P::STR_FILT),
                max_steer_rad,
            },
            odometry: OdometryConfig {
                counts_per_rev: p.get(P::ENC_CPR),
                wheel_radius_m: p.get(P::WHL_RADIUS),
                track_m: p.get(P::VEH_TRACK),
                min_speed_for_curvature_mps: p.get(P::CRV_MIN_SPEED),
            },
            nominal_bus_v: p.get(P::BATT_NOMINAL_V),
        }
    }
}

impl CascadeConfig {
    /// The configuration for the motor board connected: one that does not
    /// report `CAN_REVERSE` is never sent negative duty, whatever
    /// `VEL_DUTY_MIN` allows, so the loop coasts instead of braking.
    pub fn for_board(mut self, can_reverse: bool) -> Self {
        if !can_reverse {
            self.velocity.duty_min = self.velocity.duty_min.max(0.0);
        }
        self
    }
}

/// The velocity gain schedule of the `VEL_SCH*` parameters (`None` when off
/// or without a usable point).
fn gain_schedule(p: &ParamStore) -> Option<GainSchedule> {
    if p.get(P::VEL_SCH_ENABLE) == 0.0 {
        return None;
    }
    let pts = [
        (
            P::VEL_SCH1_SPD,
            P::VEL_SCH1_KP,
            P::VEL_SCH1_KI,
            P::VEL_SCH1_KD,
        ),
        (
            P::VEL_SCH2_SPD,
            P::VEL_SCH2_KP,
            P::VEL_SCH2_KI,
            P::VEL_SCH2_KD,
        ),
        (
            P::VEL_SCH3_SPD,
            P::VEL_SCH3_KP,
            P::VEL_SCH3_KI,
            P::VEL_SCH3_KD,
        ),
        (
            P::VEL_SCH4_SPD,
            P::VEL_SCH4_KP,
            P::VEL_SCH4_KI,
            P::VEL_SCH4_KD,
        ),
    ]
    .map(|(s, kp, ki, kd)| SchedulePoint {
        speed_mps: p.get(s),
        kp: p.get(kp),
        ki: p.get(ki),
        kd: p.get(kd),
    });
    GainSchedule::new(&pts)
}

/// References into the cascade for one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Demand {
    /// Closed loops: speed and curvature references.
    Track { speed_mps: f64, curvature_1pm: f64 },
    /// Operator straight to the actuators (MANUAL).
    Direct { duty: f64, steer_cmd: f64 },
    /// Motor voltage open loop (an identification experiment), curvature
    /// closed loop.
    OpenLoop { voltage_v: f64, curvature_1pm: f64 },
    /// Motors off, loops reset (disarmed, failsafe).
    Off,
}

/// Everything one tick produced, for telemetry and logs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CascadeOutput {
    pub actuation: Actuation,
    pub velocity: VelocityOutput,
    pub curvature: CurvatureOutput,
    pub steering: SteeringOutput,
}

#[derive(Debug, Clone)]
pub struct Cascade {
    cfg: CascadeConfig,
    pub odometry: Odometry,
    pub velocity: VelocityLoop,
    pub curvature: CurvatureLoop,
    pub steering: SteeringLoop,
    last_time_s: Option<f64>,
    last: CascadeOutput,
}

impl Cascade {
    pub fn new(cfg: CascadeConfig) -> Self {
        Cascade {
            cfg,
            odometry: Odometry::new(cfg.odometry),
            velocity: VelocityLoop::new(cfg.velocity),
            curvature: CurvatureLoop::new(cfg.curvature),
            steering: SteeringLoop::new(cfg.steering),
            last_time_s: None,
            last: CascadeOutput::default(),
        }
    }

    pub fn config(&self) -> &CascadeConfig {
        &self.cfg
    }

    /// Apply new parameters to the running loops without a kick.
    pub fn set_config(&mut self, cfg: CascadeConfig) {
        self.velocity.set_config(cfg.velocity);
        self.curvature.set_config(cfg.curvature);
        self.steering.set_config(cfg.steering);
        self.odometry.set_config(cfg.odometry);
        self.cfg = cfg;
    }

    pub fn state(&self) -> &OdometryState {
        self.odometry.state()
    }

    pub fn last(&self) -> &CascadeOutput {
        &self.last
    }

    /// Update odometry from a sensor sample taken `dt_s` after the previous one.
    pub fn sense(&mut self, sample: &SensorSample, dt_s: f64) -> &OdometryState {
        self.odometry
            .update(sample.left_counts, sample.right_counts, dt_s)
    }

    /// Run the loops for one tick of `dt_s` on the latest odometry.
    pub fn control(
        &mut self,
        demand: Demand,
        steer_angle_rad: f64,
        bus_v: Option<f64>,
        dt_s: f64,
    ) -> CascadeOutput {
        let odo = *self.odometry.state();
        let bus = bus_v
            .filter(|v| v.is_finite() && *v > 1.0)
            .unwrap_or(self.cfg.nominal_bus_v);
        let out = match demand {
            Demand::Track {
                speed_mps,
                curvature_1pm,
            } => {
                let velocity = self.velocity.step(speed_mps, odo.speed_mps, bus, dt_s);
                // Limit curvature by the speed we are going or about to go.
                let speed_for_limits = odo.speed_mps.abs().max(velocity.speed_ref_mps.abs());
                let curvature =
                    self.curvature
                        .step(curvature_1pm, odo.curvature_1pm, speed_for_limits, dt_s);
                let steering = self
                    .steering
                    .step(curvature.steer_ref_rad, steer_angle_rad, dt_s);
                CascadeOutput {
                    actuation: Actuation {
                        duty: velocity.duty,
                        steer_cmd: steering.command,
                    },
                    velocity,
                    curvature,
                    steering,
                }
            }
            Demand::OpenLoop {
                voltage_v,
                curvature_1pm,
            } => {
                self.velocity.reset();
                let c = self.cfg.velocity;
                let duty = if voltage_v.is_finite() {
                    (voltage_v / bus).clamp(c.duty_min, c.duty_max)
                } else {
                    0.0
                };
                let curvature = self.curvature.step(
                    curvature_1pm,
                    odo.curvature_1pm,
                    odo.speed_mps.abs(),
                    dt_s,
                );
                let steering = self
                    .steering
                    .step(curvature.steer_ref_rad, steer_angle_rad, dt_s);
                CascadeOutput {
                    actuation: Actuation {
                        duty,
                        steer_cmd: steering.command,
                    },
                    velocity: VelocityOutput {
                        voltage_v: duty * bus,
                        duty,
                        ..Default::default()
                    },
                    curvature,
                    steering,
                }
            }
            Demand::Direct { duty, steer_cmd } => {
                self.reset_loops();
                let c = self.cfg.velocity;
                let duty = if duty.is_finite() {
                    duty.clamp(c.duty_min, c.duty_max)
                } else {
                    0.0
                };
                let steer_cmd = if steer_cmd.is_finite() {
                    steer_cmd.clamp(-1.0, 1.0)
                } else {
                    0.0
                };
                CascadeOutput {
                    actuation: Actuation { duty, steer_cmd },
                    ..Default::default()
                }
            }
            Demand::Off => {
                self.reset_loops();
                CascadeOutput::default()
            }
        };
        self.last = out;
        out
    }

    fn reset_loops(&mut self) {
        self.velocity.reset();
        self.curvature.reset();
        self.steering.reset();
    }

    /// Convenience for lockstep runs: sense and control in one call, with the
    /// time step taken from consecutive sample times.
    pub fn tick(&mut self, sample: &SensorSample, demand: Demand) -> CascadeOutput {
        let dt = match self.last_time_s {
            Some(t) => (sample.time_s - t).max(0.0),
            None => 0.0,
        };
        self.last_time_s = Some(sample.time_s);
        self.sense(sample, dt);
        let dt_ctrl = if dt > 0.0 { dt } else { 1e-3 };
        self.control(
            demand,
            sample.steer_angle_rad,
            Some(sample.bus_voltage_v),
            dt_ctrl,
        )
    }
}
