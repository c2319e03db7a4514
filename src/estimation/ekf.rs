//! GNSS + wheel-odometry fusion: an eight-state extended Kalman filter.
//!
//! State `x = [N, E, ψ, k, c, b, g, τ]`: the rear-axle midpoint North and East of
//! the origin (m), the heading clockwise from North (rad), the odometry
//! scale `k` (true distance and turn per distance and turn the encoders
//! report: 1/(1 − slip))
//! and the odometry's curvature bias `c` (rad/m, counter-clockwise: the
//! heading drift a left/right wheel-radius mismatch gives, which grows with
//! distance, not time), and the yaw gyro's bias `b` (rad/s,
//! counter-clockwise) and scale-factor error `g` (the gyro reads
//! `(1 + g)` times the true rate: a loop driven one way round turns that
//! error into a steady heading drift), and the receiver's latency `τ` (s:
//! a fix is fused at the epoch it gives, and what is left of its error
//! moves the fix along the velocity). With a gyro on the motor board the heading turns
//! with the gyro (its bias estimated: from the fixes, and at every
//! standstill, where the true rate is zero), and the wheels give the
//! distance only; without one, the wheels give both. Slipping wheels err
//! in distance by a few per cent but in heading by the angle of every
//! turn, which over an outage is what moves the estimate most. With the
//! board's Hall speed each tick also measures the scale (the driven
//! wheel's spin over the rear wheels' is the slip, `drive_scale`). The
//! wheels drive the prediction every tick; GNSS
//! positions (and velocities) correct it at their measurement epoch through
//! a buffer of past states, so the receiver's latency costs no accuracy.
//! Innovations are gated (a glitch is rejected), the covariance grows while
//! fixes are missing, and a separate output state takes corrections in over
//! `EK_OUT_TC`, so the navigator never sees the estimate jump. The
//! equations and the reasons for this design are in `docs/estimation.md`.
//!
//! No allocation after construction: the buffer is a fixed ring.

use super::drive_scale::{self, DriveScale, Sums, VelocitySample};
use crate::interfaces::{FixType, GnssFix};
use crate::maths::wrap_pi;
use crate::navigation::geo::{GeoPoint, LocalFrame};
use crate::params::{ParamStore, P};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// The number of states.
const NX: usize = 8;
type VX = SVector<f64, NX>;
type MX = SMatrix<f64, NX, NX>;
type MatHx = SMatrix<f64, 2, NX>;
type MatXh = SMatrix<f64, NX, 2>;

const IN: usize = 0;
const IE: usize = 1;
const IPSI: usize = 2;
const IK: usize = 3;
const IC: usize = 4;
const IB: usize = 5;
const IS: usize = 6;
const ID: usize = 7;

/// Past ticks kept for fusing late fixes: 12.8 s at the default 0.05 s
/// loop, 1.28 s at the fastest 0.005 s one, either above any receiver's
/// latency.
pub const HISTORY: usize = 256;

/// A fix farther than this from the origin is absurd for a rover mission (m).
const MAX_RANGE_M: f64 = 100_000.0;
/// A fix stamped later than this after the latest tick is refused (s).
const MAX_FUTURE_S: f64 = 0.5;
/// Faster than any rover (m/s).
const MAX_SPEED_MPS: f64 = 50.0;

/// Filter tuning; built from the `EK*` parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfConfig {
    pub pos_noise_m: f64,
    pub vel_noise_mps: f64,
    /// Innovation gates in standard deviations.
    pub pos_gate_sd: f64,
    pub vel_gate_sd: f64,
    pub odo_rw_m_per_sqrt_m: f64,
    pub yaw_rw_rad_per_sqrt_m: f64,
    pub lat_rw_m_per_sqrt_m: f64,
    pub scale_rw_per_sqrt_m: f64,
    /// The same while the Hall speed corrects the scale
    /// (`EK_HALL_SCL_NSE`): the grip's changes are then measured tick by
    /// tick, so the scale may follow them as fast as the ground changes.
    pub hall_scale_rw_per_sqrt_m: f64,
    pub crv_rw_per_sqrt_m: f64,
    pub output_tc_s: f64,
    /// Decorrelation time of a code or float fix's error (s), see
    /// `Ekf::fused_variance`.
    pub fix_decorr_s: f64,
    pub reset_time_s: f64,
    pub usable_pos_sd_m: f64,
    pub gnss_timeout_s: f64,
    /// Estimate the receiver's latency online (`EK_DELAY_EST`).
    pub delay_est: bool,
    /// The latency the fixes' stamps assume (s): `GPS_DELAY_MS`, else the
    /// UBX protocol's typical one until the driver says otherwise.
    pub gnss_delay_assumed_s: f64,
    /// Largest factor the innovations may raise the odometry noises by
    /// (`EK_NSE_ADAPT`; 1: never).
    pub noise_adapt_max: f64,
    /// Turn the heading with the board's gyro when it has one (`EK_GYRO_USE`).
    pub gyro_use: bool,
    /// The gyro's angle random walk (rad/√s), its bias random walk
    /// (rad/s/√s) and its scale-factor uncertainty (fraction).
    pub gyro_arw_rad_per_sqrt_s: f64,
    pub gyro_bias_rw_rps_per_sqrt_s: f64,
    pub gyro_scale_sd: f64,
    /// Correct the scale with the board's Hall speed when it has one
    /// (`EK_HALL_USE`).
    pub hall_use: bool,
}

impl EkfConfig {
    /// The scale's random walk over a tick (1/√m). Without the Hall speed
    /// a quicker one lets the fixes' noise into the scale, and through it
    /// into the heading, and widens an outage's doubt (at 0.01 one field
    /// run in 6,000 lost its estimate in an outage and did not complete).
    fn scale_rw(&self, u: &Input) -> f64 {
        if u.hall_corrects {
            self.hall_scale_rw_per_sqrt_m
        } else {
            self.scale_rw_per_sqrt_m
        }
    }

    pub fn from_params(p: &ParamStore) -> Self {
        EkfConfig {
            pos_noise_m: p.get(P::EK3_POSNE_M_NSE),
            vel_noise_mps: p.get(P::EK3_VELNE_M_NSE),
            pos_gate_sd: p.get(P::EK3_POS_I_GATE) / 100.0,
            vel_gate_sd: p.get(P::EK3_VEL_I_GATE) / 100.0,
            odo_rw_m_per_sqrt_m: p.get(P::EK_ODO_NSE),
            yaw_rw_rad_per_sqrt_m: p.get(P::EK_YAW_NSE),
            lat_rw_m_per_sqrt_m: p.get(P::EK_LAT_NSE),
            scale_rw_per_sqrt_m: p.get(P::EK_SCALE_NSE),
            hall_scale_rw_per_sqrt_m: p.get(P::EK_HALL_SCL_NSE),
            crv_rw_per_sqrt_m: p.get(P::EK_CRV_NSE),
            output_tc_s: p.get(P::EK_OUT_TC),
            fix_decorr_s: p.get(P::EK_FIX_DECORR),
            reset_time_s: p.get(P::EK_RESET_TIME),
            usable_pos_sd_m: p.get(P::EK_POS_MAX),
            gnss_timeout_s: p.get(P::EK_GPS_TIMEOUT),
            delay_est: p.get(P::EK_DELAY_EST) != 0.0,
            gnss_delay_assumed_s: match p.get(P::GPS_DELAY_MS) {
                d if d > 0.0 => d / 1000.0,
                _ => crate::gnss::driver::UBX_DELAY_S,
            },
            noise_adapt_max: p.get(P::EK_NSE_ADAPT).max(1.0),
            gyro_use: p.get(P::EK_GYRO_USE) != 0.0,
            gyro_arw_rad_per_sqrt_s: p.get(P::EK_GYR_NSE),
            gyro_bias_rw_rps_per_sqrt_s: p.get(P::EK_GYR_BNSE),
            gyro_scale_sd: p.get(P::EK_GYR_SCL),
            hall_use: p.get(P::EK_HALL_USE) != 0.0,
        }
    }
}

impl Default for EkfConfig {
    fn default() -> Self {
        EkfConfig::from_params(&ParamStore::new())
    }
}

/// Why a fix was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FixRejection {
    /// No 3D position in it.
    NoPosition,
    /// Not a number, out of range, or an absurd accuracy or speed.
    Invalid,
    /// Farther than any rover mission from the origin.
    TooFar,
    /// Older than the buffer of past states, or stamped in the future.
    OutOfTime,
    /// Its innovation fell outside the gate (a glitch).
    Gated,
}

/// One odometry increment between ticks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Input {
    /// Distance the encoders report (m), mean of the two wheels.
    ds_m: f64,
    /// Heading change the encoders report, counter-clockwise (rad).
    dtheta_rad: f64,
    dt_s: f64,
    /// Heading change the gyro measured, counter-clockwise (rad), when the
    /// heading turns with it this tick.
    gyro_dtheta_rad: Option<f64>,
    /// How far the slip between the driven wheel and the rear wheels is
    /// from its usual value this tick (fraction; 0 without a Hall speed).
    slip_excess: f64,
    /// The scale the driven wheel's speed tells, and its variance: fused
    /// after the tick's motion (`DriveScale::measurement`).
    drive_scale: Option<(f64, f64)>,
    /// The board reports the Hall speed and the filter corrects the scale
    /// with it (this tick's measurement may still be missing: too slow,
    /// its noise not yet known).
    hall_corrects: bool,
}

/// What the motor board measures besides the encoders, one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickSensors {
    /// The gyro's mean yaw rate over the tick (rad/s, counter-clockwise).
    pub yaw_rate_rps: Option<f64>,
    /// The driven front wheel's rim speed from its Hall sensors (m/s).
    pub drive_speed_mps: Option<f64>,
    /// The steering angle (rad): the front wheel rolls along it.
    pub steer_rad: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    time_s: f64,
    input: Input,
    x: VX,
    p: MX,
    /// The odometry's own dead reckoning (N, E) at this tick (m): the sum
    /// of the predicted position increments, which no fix moves; the
    /// glitch check compares GNSS displacements with it.
    odo_ne: (f64, f64),
    /// The distance rolled so far by that chain (m).
    odo_path_m: f64,
    /// The running sums the Hall speed's regression learns from.
    sums: Sums,
}

/// What the filter tells the rest of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfStatus {
    /// At least one GNSS position fused.
    pub aligned: bool,
    /// Good enough to navigate on (see [`Ekf::usable`]).
    pub usable: bool,
    /// Horizontal position error, 1σ (m).
    pub pos_sd_m: f64,
    /// Heading error, 1σ (rad).
    pub yaw_sd_rad: f64,
    /// Odometry scale and curvature bias learned so far.
    pub scale: f64,
    pub curvature_bias_rad_per_m: f64,
    /// Last innovation test ratios (innovation over gate; > 1: rejected).
    pub pos_test_ratio: f64,
    pub vel_test_ratio: f64,
    /// Time of the last fused GNSS position (s).
    pub last_pos_fused_s: Option<f64>,
    pub fused: u32,
    pub rejected: u32,
    /// The receiver's latency as estimated (s): measurement epoch to the
    /// fix's arrival (the assumed one with `EK_DELAY_EST` 0).
    pub gnss_delay_s: f64,
    /// Its 1σ (s; its prior's before any motion, infinite when not
    /// estimated).
    pub gnss_delay_sd_s: f64,
    /// The factor the innovations raised the odometry noises by (≥ 1).
    pub noise_scale: f64,
    /// Resets onto GNSS after `EK_RESET_TIME` of rejections, and how far
    /// the last one moved the position (m).
    pub resets: u32,
    pub last_reset_m: f64,
}

/// The filter. Feed it [`Ekf::predict`] every tick and [`Ekf::fuse_gnss`]
/// on every fix; read the pose from [`Ekf::output`].
#[derive(Debug, Clone)]
pub struct Ekf {
    cfg: EkfConfig,
    frame: LocalFrame,
    track_m: f64,
    x: VX,
    p: MX,
    /// Correction not yet passed on to the output (N, E, ψ).
    out_offset: (f64, f64, f64),
    /// The output's decay factor for the last tick length: (dt, e^(−dt/τ)),
    /// so that a steady loop takes no exponential per tick.
    out_decay: (f64, f64),
    /// A reset onto GNSS is being taken in: at `EK_OUT_TC` alone, not held
    /// to `OUTPUT_SLEW_MPS` (the estimate was wrong by metres, and a 20 m
    /// reset would otherwise take 25 s to reach navigation).
    out_resetting: bool,
    speed_mps: f64,
    history: Vec<Entry>,
    /// Index of the oldest entry and the number held.
    head: usize,
    len: usize,
    last_distances: Option<(f64, f64)>,
    now_s: f64,
    first_reject_s: Option<f64>,
    /// The last fix fused: its epoch (s), position (N, E), variance (m²)
    /// and the odometry chain there, which no later fix moves.
    last_fix: Option<LastFix>,
    /// Stamp of the last fix that passed the checks, fused or not (s):
    /// the receiver's interval, for `fused_variance`.
    last_fix_seen_s: Option<f64>,
    /// The receiver's usual interval between fixes (s), averaged over the
    /// intervals without a gap, for `fused_variance`.
    usual_fix_interval_s: Option<f64>,
    status: EkfStatus,
    /// Cumulative odometry dead reckoning (N, E) (m), see `Entry::odo_ne`,
    /// and its heading (rad).
    odo_ne: (f64, f64),
    odo_path_m: f64,
    odo_yaw: f64,
    odo_k: f64,
    /// The scale averaged over the last `SCALE_MEAN_M` rolled with fixes.
    k_mean: f64,
    /// The latency the driver stamps fixes with, once it said (s).
    stamp_delay_s: Option<f64>,
    /// Smoothed position NIS per degree of freedom (1 when consistent).
    nis_avg: f64,
    /// The usual slip of the driven wheel against the rear wheels (its
    /// radius error included), averaged over `SCALE_MEAN_M` rolled.
    slip_mean: Option<f64>,
    /// The scale the Hall speed tells (`estimation/drive_scale.rs`), and
    /// the running sums its regression learns from.
    drive: DriveScale,
    sums: Sums,
}

/// Initial 1σ: the rover starts where it is told (home) within a metre,
/// with the heading it is placed at within ~6°, odometry scale within 5 %.
const P0_POS_M: f64 = 1.0;
const P0_YAW_RAD: f64 = 0.1;
const P0_SCALE: f64 = 0.05;
const P0_CRV: f64 = 0.005;
/// A MEMS gyro's turn-on bias is within about half a degree a second.
const P0_GYRO_BIAS: f64 = 0.01;
/// A gyro rate beyond this is a broken sensor (rad/s), and a standstill
/// reading this many standard deviations off its bias is a rover being
/// moved by hand, not a measurement of the bias.
const MAX_GYRO_RPS: f64 = 10.0;
const STANDSTILL_GATE_SD: f64 = 5.0;
/// The receiver's latency: its 1σ before any evidence, around the assumed
/// one (s; receivers are 50–250 ms), how fast it may wander (s/√s), and
/// the range it is kept in (s).
const DELAY_P0_S: f64 = 0.06;
/// The shortest interval `fused_variance` counts between two fixes (s),
/// and the weight of each interval in the usual one's average.
const MIN_FIX_INTERVAL_S: f64 = 0.01;
const USUAL_INTERVAL_GAIN: f64 = 0.1;
const DELAY_RW_S_PER_SQRT_S: f64 = 3e-4;
const DELAY_MIN_S: f64 = 0.0;
const DELAY_MAX_S: f64 = 0.5;

/// A fix is checked against the last one fused while that is this recent
/// (s): longer than any glitch the receiver makes and as long as the
/// default `EK_RESET_TIME`, so that a glitch is refused whatever the
/// filter's own doubt (after an outage it can be metres) and a real shift
/// still resets after `EK_RESET_TIME`.
const JUMP_WINDOW_S: f64 = 5.0;
/// The odometry's error over that window, relative to its length, and at
/// least (m): slip and heading drift over a few seconds.
const JUMP_ODO_REL: f64 = 0.05;
const JUMP_ODO_MIN_M: f64 = 0.1;
/// How many σ of the two fixes and the odometry a jump must be.
const JUMP_SIGMA: f64 = 5.0;

/// The fastest the output slides over to the filter (m/s): a correction of
/// metres (a 3D fix's, or the first fixes after an outage) moves the pose
/// navigation uses by at most 4 cm a 50 ms tick, however short `EK_OUT_TC`, and
/// centimetre RTK corrections are taken in at `EK_OUT_TC`'s pace.
const OUTPUT_SLEW_MPS: f64 = 0.8;
/// What is left of a reset's correction when the output is back under the
/// slew limit (m).
const RESET_TAKEN_IN_M: f64 = 0.05;

/// After a gap in the fixes longer than this (s), the position doubt is at
/// least `GAP_DRIFT_FRAC` of the way rolled since the last fix, in every
/// direction: the odometry's own covariance follows its modelled errors,
/// and the unmodelled ones (a gyro bias learned wrong, slip that turns the
/// heading) grow sideways where it is most sure, which refused the first
/// fixes after an outage as glitches until `EK_RESET_TIME`. 1 % of the
/// distance: with the latency in the state the covariance is consistent
/// (NEES about 2), and 3 % let a 9 m glitch at an outage's end through
/// (`tests/estimation.rs::a_glitch_at_an_outages_end_is_not_taken`).
const GAP_S: f64 = 2.0;
const GAP_DRIFT_FRAC: f64 = 0.01;
/// The widening is only for fixes more precise than this (m², 0.2 m 1σ):
/// an imprecise fix's own variance already widens its gate past what the
/// odometry drifted, and widening more let glitches that come at an
/// outage's end through.
const GAP_FIX_MAX_VAR: f64 = 0.04;

/// How the rover moved at a fix's epoch, by the odometry: what the fix's
/// velocity is compared with, and the latency's part in the fix.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct EpochMotion {
    /// Speed (m/s) and its rate of change (m/s²), before the scale.
    speed_mps: f64,
    accel_mps2: f64,
    /// The heading's rate (rad/s, clockwise as the heading).
    yaw_rate_rps: f64,
    /// How far the heading turned from the tick before the epoch to the
    /// epoch (rad, clockwise as the heading).
    heading_advance_rad: f64,
}

impl EpochMotion {
    /// From the increments of the ticks about the epoch: `before` ends at
    /// the tick before it, `after` spans it (the epoch `share`, 0–1, of
    /// the way through) and `later`, if there is one yet, follows (without
    /// it the speed goes on from `after`'s middle at the acceleration). A fix
    /// is fused on the state of the tick before its epoch, up to a tick
    /// earlier: its position is moved back by that share of the tick's
    /// increment, and its velocity is compared with the speed and heading
    /// at the epoch itself.
    ///
    /// - The heading is turned on by the same share. Along the tick's own
    ///   heading, a turn at 1 rad/s put the receiver's velocity up to
    ///   0.05 rad off the filter's, 0.1 m/s across the track at 2 m/s,
    ///   whenever the epoch fell just before a tick: the filter turned its
    ///   heading after it.
    /// - Each increment gives the mean speed over its tick, the speed at
    ///   its middle: the speed at the epoch is interpolated between the two
    ///   middles either side. The spanning tick's mean alone was the speed
    ///   half a tick away, 4 cm/s speeding up at 1.5 m/s²: with exact
    ///   velocities the scale swung 9 % in the first acceleration.
    ///   (Extrapolated from the acceleration instead, it biased the
    ///   latency by 3–4 ms.)
    fn between(before: &Input, after: &Input, later: Option<&Input>, share: f64) -> Self {
        let rate = |d: f64, dt: f64| if dt > 0.0 { d / dt } else { 0.0 };
        let share = share.clamp(0.0, 1.0);
        let (v_before, v_after) = (rate(before.ds_m, before.dt_s), rate(after.ds_m, after.dt_s));
        let span_s = 0.5 * (before.dt_s + after.dt_s);
        let accel_mps2 = rate(v_after - v_before, span_s);
        // From the middle of the tick before, or of the spanning tick, to
        // the epoch.
        let speed_mps = match later {
            _ if share <= 0.5 => v_before + accel_mps2 * (0.5 * before.dt_s + share * after.dt_s),
            Some(l) if l.dt_s > 0.0 => {
                let span_later_s = 0.5 * (after.dt_s + l.dt_s);
                let slope = rate(rate(l.ds_m, l.dt_s) - v_after, span_later_s);
                v_after + slope * (share - 0.5) * after.dt_s
            }
            // The newest tick: on from its middle at the last acceleration.
            _ => v_after + accel_mps2 * (share - 0.5) * after.dt_s,
        };
        let turn = after.gyro_dtheta_rad.unwrap_or(after.dtheta_rad);
        EpochMotion {
            speed_mps,
            accel_mps2,
            yaw_rate_rps: -rate(turn, after.dt_s),
            heading_advance_rad: -share * turn,
        }
    }
}

/// See `Ekf::last_fix`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LastFix {
    epoch_s: f64,
    ne: (f64, f64),
    var: f64,
    odo_ne: (f64, f64),
    odo_path_m: f64,
}

/// How far past the newest tick the odometry is extrapolated (s).
const MAX_EXTRAPOLATE_S: f64 = 0.1;
/// How slowly the odometry's own heading follows the filter's (s).
const ODO_YAW_TC_S: f64 = 30.0;
/// In an outage (no position fused for this long, s) the scale returns to
/// its long-run value over this distance (m).
const SCALE_RETURN_AFTER_S: f64 = 1.0;
const SCALE_RETURN_M: f64 = 10.0;
/// In an outage the adapted noises return to the configured ones over this
/// distance (m).
const NOISE_RETURN_M: f64 = 10.0;
/// The long-run scale it returns to: the learned one averaged over this
/// distance (m) while fixes are fused.
const SCALE_MEAN_M: f64 = 30.0;
/// Straight enough (rad per metre rolled) for the chain to take the
/// filter's heading, and how quickly it takes it there (s).
const ODO_STRAIGHT_RAD_PER_M: f64 = 0.02;
const ODO_YAW_STRAIGHT_TC_S: f64 = 3.0;
/// After a reset onto GNSS: at least this heading and scale uncertainty,
/// and the odometry noises raised this much (the adaptation lowers them
/// again as fixes agree).
const RESET_YAW_RAD: f64 = 0.05;
const RESET_SCALE: f64 = 0.02;
const RESET_NOISE_SCALE: f64 = 10.0;
/// Smoothing of the NIS average (per fix) and the adaptation's gain.
const NIS_SMOOTH: f64 = 0.1;
const ADAPT_RATE: f64 = 0.1;

impl Ekf {
    pub fn new(cfg: EkfConfig, origin: GeoPoint, track_m: f64) -> Self {
        let blank = Entry {
            time_s: 0.0,
            input: Input::default(),
            x: VX::zeros(),
            p: MX::zeros(),
            odo_ne: (0.0, 0.0),
            odo_path_m: 0.0,
            sums: Sums::default(),
        };
        let mut e = Ekf {
            cfg,
            frame: LocalFrame::new(origin),
            track_m: if track_m > 0.0 { track_m } else { 1.0 },
            x: VX::zeros(),
            p: MX::zeros(),
            out_offset: (0.0, 0.0, 0.0),
            out_decay: (f64::NAN, 1.0),
            out_resetting: false,
            speed_mps: 0.0,
            history: vec![blank; HISTORY],
            head: 0,
            len: 0,
            last_distances: None,
            now_s: 0.0,
            first_reject_s: None,
            last_fix: None,
            last_fix_seen_s: None,
            usual_fix_interval_s: None,
            status: EkfStatus {
                aligned: false,
                usable: false,
                pos_sd_m: P0_POS_M,
                yaw_sd_rad: P0_YAW_RAD,
                scale: 1.0,
                curvature_bias_rad_per_m: 0.0,
                pos_test_ratio: 0.0,
                vel_test_ratio: 0.0,
                last_pos_fused_s: None,
                fused: 0,
                rejected: 0,
                gnss_delay_s: cfg.gnss_delay_assumed_s,
                gnss_delay_sd_s: f64::INFINITY,
                noise_scale: 1.0,
                resets: 0,
                last_reset_m: 0.0,
            },
            odo_ne: (0.0, 0.0),
            odo_path_m: 0.0,
            odo_yaw: 0.0,
            odo_k: 1.0,
            k_mean: 1.0,
            stamp_delay_s: None,
            nis_avg: 1.0,
            slip_mean: None,
            drive: DriveScale::default(),
            sums: Sums::default(),
        };
        e.reset_pose(0.0, 0.0, 0.0);
        e
    }

    pub fn config(&self) -> &EkfConfig {
        &self.cfg
    }

    pub fn set_config(&mut self, mut cfg: EkfConfig, track_m: f64) {
        if let Some(d) = self.stamp_delay_s {
            cfg.gnss_delay_assumed_s = d;
        }
        self.status.noise_scale = self.status.noise_scale.min(cfg.noise_adapt_max).max(1.0);
        let was_estimating = self.cfg.delay_est;
        self.cfg = cfg;
        if !cfg.delay_est || !self.status.aligned {
            // Trusted as configured, or no evidence yet: the latency is the
            // assumed one (with its prior doubt when it is to be measured).
            self.set_delay_state(cfg.gnss_delay_assumed_s, self.delay_prior_var());
        } else if !was_estimating {
            self.set_delay_state(self.x[ID], self.delay_prior_var());
        }
        self.out_decay = (f64::NAN, 1.0);
        if track_m > 0.0 {
            self.track_m = track_m;
        }
    }

    /// The latency's variance before evidence (s²; none when not estimated).
    fn delay_prior_var(&self) -> f64 {
        if self.cfg.delay_est {
            DELAY_P0_S * DELAY_P0_S
        } else {
            0.0
        }
    }

    /// Set the latency state and its variance, uncorrelated with the rest.
    fn set_delay_state(&mut self, delay_s: f64, var: f64) {
        self.x[ID] = delay_s;
        for i in 0..NX {
            self.p[(ID, i)] = 0.0;
            self.p[(i, ID)] = 0.0;
        }
        self.p[(ID, ID)] = var;
    }

    /// Start over at a pose (North, East of the origin; heading clockwise
    /// from North), forgetting what was learned and the history.
    pub fn reset_pose(&mut self, north_m: f64, east_m: f64, yaw_rad: f64) {
        // The gyro's bias is the board's, not the pose's: kept, with its
        // uncertainty (the initial one the first time).
        let bias = self.x[IB];
        let bias_var = match self.p[(IB, IB)] {
            v if v > 0.0 && v.is_finite() => v,
            _ => P0_GYRO_BIAS * P0_GYRO_BIAS,
        };
        let gscale = self.x[IS];
        let gscale_var = match self.p[(IS, IS)] {
            v if v > 0.0 && v.is_finite() => v,
            _ => self.cfg.gyro_scale_sd.max(1e-4).powi(2),
        };
        // The receiver's latency is the receiver's: kept too.
        let (delay, delay_var) = match self.p[(ID, ID)] {
            v if v > 0.0 && v.is_finite() => (self.x[ID], v),
            _ => (self.cfg.gnss_delay_assumed_s, self.delay_prior_var()),
        };
        let mut x = [0.0; NX];
        x[..7].copy_from_slice(&[north_m, east_m, wrap_pi(yaw_rad), 1.0, 0.0, bias, gscale]);
        x[ID] = delay;
        self.x = VX::from(x);
        self.odo_yaw = wrap_pi(yaw_rad);
        self.p = MX::from_diagonal(&VX::from([
            P0_POS_M * P0_POS_M,
            P0_POS_M * P0_POS_M,
            P0_YAW_RAD * P0_YAW_RAD,
            P0_SCALE * P0_SCALE,
            P0_CRV * P0_CRV,
            bias_var,
            gscale_var,
            delay_var,
        ]));
        self.out_offset = (0.0, 0.0, 0.0);
        self.len = 0;
        self.first_reject_s = None;
        self.last_fix = None;
        self.last_fix_seen_s = None;
        self.status.aligned = false;
        self.status.last_pos_fused_s = None;
        self.refresh_status();
    }

    /// One tick: the cumulative distances each rear wheel has rolled (m)
    /// by `now_s`. The first call only takes the reference.
    pub fn predict(&mut self, now_s: f64, left_distance_m: f64, right_distance_m: f64) {
        self.predict_with_gyro(now_s, left_distance_m, right_distance_m, None);
    }

    /// One tick with the gyro's mean yaw rate over it, when the board has
    /// one (an absurd rate is ignored: the wheels turn the heading that
    /// tick).
    pub fn predict_with_gyro(
        &mut self,
        now_s: f64,
        left_distance_m: f64,
        right_distance_m: f64,
        gyro_rate_rps: Option<f64>,
    ) {
        let extra = TickSensors {
            yaw_rate_rps: gyro_rate_rps,
            ..TickSensors::default()
        };
        self.predict_with(now_s, left_distance_m, right_distance_m, extra);
    }

    /// One tick with what the board measures besides the encoders.
    pub fn predict_with(
        &mut self,
        now_s: f64,
        left_distance_m: f64,
        right_distance_m: f64,
        extra: TickSensors,
    ) {
        let gyro_rate_rps = extra.yaw_rate_rps;
        let (dl, dr) = match self.last_distances {
            Some((l, r)) => (left_distance_m - l, right_distance_m - r),
            None => (0.0, 0.0),
        };
        self.last_distances = Some((left_distance_m, right_distance_m));
        let dt_s = if now_s > self.now_s {
            now_s - self.now_s
        } else {
            0.0
        };
        self.now_s = now_s;
        let ok = |v: f64| if v.is_finite() { v } else { 0.0 };
        let gyro = gyro_rate_rps
            .filter(|w| self.cfg.gyro_use && w.is_finite() && w.abs() < MAX_GYRO_RPS)
            .filter(|_| dt_s > 0.0);
        let ds_m = ok(0.5 * (dl + dr));
        // Without fixes the scale learned on the last stretch of ground
        // says little about the next: it returns towards the long-run
        // scale over `SCALE_RETURN_M` rolled (the grip of patches does
        // not last), which dead-reckons an outage on the mean slip.
        let outage = self
            .status
            .last_pos_fused_s
            .is_some_and(|t| now_s - t > SCALE_RETURN_AFTER_S);
        let slip_excess = self.slip_excess(ds_m, dt_s, &extra);
        let drive_along = extra.drive_speed_mps.map(|v| v * extra.steer_rad.cos());
        let excess = self.drive.tick(ds_m, dt_s, drive_along);
        let drive_scale = excess
            .filter(|_| self.cfg.hall_use)
            .and_then(|e| self.drive.measurement(e));
        self.sums = self.sums.add(ds_m, excess);
        // Where the Hall speed corrects the scale, the slip's change is
        // measured, not doubt to add to the distance (doubting it as well
        // made the clear-sky figure worse: 0.1013 → 0.0994 m at p95).
        let input = Input {
            ds_m,
            dtheta_rad: ok((dr - dl) / self.track_m),
            dt_s,
            gyro_dtheta_rad: gyro.map(|w| w * dt_s),
            slip_excess: if drive_scale.is_some() {
                0.0
            } else {
                slip_excess
            },
            drive_scale,
            hall_corrects: self.cfg.hall_use && drive_along.is_some_and(f64::is_finite),
        };
        let a = (input.ds_m.abs() / SCALE_RETURN_M).min(1.0);
        if outage {
            // The scale is then a first-order Markov process about the
            // long-run one: its uncertainty returns to the spread of
            // the patches (the random walk's over one return length)
            // instead of growing without bound, which would turn every
            // turn of a long outage into a heading the filter doubts.
            self.x[IK] += a * (self.k_mean - self.x[IK]);
            // The noises the innovations raised were raised by fixes on
            // the ground behind: without fixes they return towards the
            // configured ones over `NOISE_RETURN_M` rolled, the covariance
            // growing with the odometry's usual errors, not the worst seen.
            let r = (input.ds_m.abs() / NOISE_RETURN_M).min(1.0);
            self.status.noise_scale -= r * (self.status.noise_scale - 1.0);
            let keep = 1.0 - a;
            for i in 0..NX {
                if i != IK {
                    self.p[(IK, i)] *= keep;
                    self.p[(i, IK)] *= keep;
                }
            }
            let spread =
                self.cfg.scale_rw(&input).powi(2) * self.status.noise_scale * SCALE_RETURN_M * 0.5;
            self.p[(IK, IK)] = keep * keep * self.p[(IK, IK)] + (1.0 - keep * keep) * spread;
        } else if self.status.aligned {
            let b = (input.ds_m.abs() / SCALE_MEAN_M).min(1.0);
            self.k_mean += b * (self.x[IK] - self.k_mean);
        } else {
            self.k_mean = self.x[IK];
        }
        let (x0, p0) = (self.x, self.p);
        let (mut x, mut p) = self.propagate(&x0, &p0, &input);
        let moved = x;
        Self::fuse_drive_scale(&mut x, &mut p, &input);
        // The position's share of that correction reaches the output as a
        // fix's does.
        keep_output_in_place(&mut self.out_offset, &x, &moved);
        // The odometry's own dead reckoning, on a heading of its own that
        // follows the filter's only over `ODO_YAW_TC_S`: the glitch check
        // compares the fixes' displacement with it, so no fix may move it
        // (a chain on the filter's heading would follow a glitch taken).
        // The same holds for the scale: the chain's follows the filter's
        // slowly.
        let pull = (dt_s / ODO_YAW_TC_S).min(1.0);
        self.odo_k += pull * (x0[IK] - self.odo_k);
        let moving = input.ds_m != 0.0 || input.dtheta_rad != 0.0;
        let dth = match input.gyro_dtheta_rad {
            Some(g) if moving => (g - x0[IB] * input.dt_s) * (1.0 - x0[IS]),
            _ => self.odo_k * input.dtheta_rad + x0[IC] * input.ds_m,
        };
        let (s, c) = (self.odo_yaw - 0.5 * dth).sin_cos();
        let step = self.odo_k * input.ds_m;
        self.odo_ne.0 += step * c;
        self.odo_ne.1 += step * s;
        self.odo_path_m += step.abs();
        let yaw = self.odo_yaw - dth;
        // The heading is taken from the filter on straight ground only,
        // where a wrong delay does not bend the filter's heading (in a turn
        // it lags by the delay error times the turn rate); through a turn
        // the chain turns with the wheels alone.
        let straight = dth.abs() <= ODO_STRAIGHT_RAD_PER_M * input.ds_m.abs();
        let yaw_pull = if straight && input.ds_m.abs() > 0.0 {
            (dt_s / ODO_YAW_STRAIGHT_TC_S).min(1.0)
        } else {
            0.0
        };
        self.odo_yaw = wrap_pi(yaw + yaw_pull * wrap_pi(x[IPSI] - yaw));
        self.x = x;
        self.p = p;
        self.speed_mps = if dt_s > 0.0 {
            x[IK] * input.ds_m / dt_s
        } else {
            0.0
        };
        // The output takes in what is left of the corrections.
        if self.cfg.output_tc_s > 0.0 && dt_s > 0.0 {
            if self.out_decay.0 != dt_s {
                self.out_decay = (dt_s, (-dt_s / self.cfg.output_tc_s).exp());
            }
            let a = self.out_decay.1;
            let o = &mut self.out_offset;
            // Exponentially, but never faster than OUTPUT_SLEW_MPS (unless
            // a reset is being taken in, until it is).
            let m = (o.0 * o.0 + o.1 * o.1).sqrt();
            if m < RESET_TAKEN_IN_M {
                self.out_resetting = false;
            }
            let keep = if m > 0.0 && !self.out_resetting {
                a.max(1.0 - OUTPUT_SLEW_MPS * dt_s / m)
            } else {
                a
            };
            *o = (o.0 * keep, o.1 * keep, o.2 * a);
        } else {
            self.out_offset = (0.0, 0.0, 0.0);
        }
        self.push(Entry {
            time_s: now_s,
            input,
            x,
            p,
            odo_ne: self.odo_ne,
            odo_path_m: self.odo_path_m,
            sums: self.sums,
        });
        self.refresh_status();
    }

    /// The slip of the driven wheel against the rear axle this tick, less
    /// its usual value (which holds the wheel radii's errors and the
    /// ground's steady slip); 0 when it cannot be told (no Hall speed,
    /// too slow, steered across).
    fn slip_excess(&mut self, ds_m: f64, dt_s: f64, extra: &TickSensors) -> f64 {
        let Some(drive) = extra.drive_speed_mps.filter(|v| v.is_finite()) else {
            return 0.0;
        };
        let along = drive * extra.steer_rad.cos();
        if !(dt_s > 0.0 && along.abs() > drive_scale::MIN_SPEED_MPS) {
            return 0.0;
        }
        let slip = 1.0 - (ds_m / dt_s) / along;
        if !slip.is_finite() || slip.abs() > 1.0 {
            return 0.0;
        }
        let mean = *self.slip_mean.get_or_insert(slip);
        let b = (ds_m.abs() / SCALE_MEAN_M).min(1.0);
        self.slip_mean = Some(mean + b * (slip - mean));
        (slip - mean).abs()
    }

    /// The motion model and its covariance, one odometry increment; at a
    /// standstill with a gyro, the bias is measured too.
    fn propagate(&self, x: &VX, p: &MX, u: &Input) -> (VX, MX) {
        let ds = u.ds_m;
        let (psi, k, c, b, sg) = (x[IPSI], x[IK], x[IC], x[IB], x[IS]);
        // Standing still the rover does not turn, whatever the gyro reads:
        // the reading is the bias, measured below.
        let standstill = ds == 0.0 && u.dtheta_rad == 0.0;
        let turn_gyro = u.gyro_dtheta_rad.filter(|_| !standstill);
        // The heading change, counter-clockwise: the gyro's less its bias,
        // or the wheels'. Slipping rear wheels under-read the turn as much
        // as the distance, so the scale applies to both.
        let dth = match turn_gyro {
            Some(g) => (g - b * u.dt_s) * (1.0 - sg),
            None => k * u.dtheta_rad + c * ds,
        };
        let psi_m = psi - 0.5 * dth;
        let (s, co) = psi_m.sin_cos();
        let mut xn = *x;
        xn[IN] += k * ds * co;
        xn[IE] += k * ds * s;
        xn[IPSI] = wrap_pi(psi - dth);
        // F = I + G, with G non-zero only in rows N, E, ψ and columns ψ, k, c, b, g.
        let g: [[f64; 5]; 3] = match turn_gyro {
            Some(gyro) => {
                // ∂Δθ/∂b = −dt (1 − g), ∂Δθ/∂g = −(gyro − b dt); the
                // heading takes −Δθ, the mid-tick heading half of it.
                let d_b = u.dt_s * (1.0 - sg);
                let d_g = gyro - b * u.dt_s;
                [
                    [
                        -k * ds * s,
                        ds * co,
                        0.0,
                        -k * ds * s * 0.5 * d_b,
                        -k * ds * s * 0.5 * d_g,
                    ],
                    [
                        k * ds * co,
                        ds * s,
                        0.0,
                        k * ds * co * 0.5 * d_b,
                        k * ds * co * 0.5 * d_g,
                    ],
                    [0.0, 0.0, 0.0, d_b, d_g],
                ]
            }
            None => [
                [
                    -k * ds * s,
                    ds * co + 0.5 * k * ds * u.dtheta_rad * s,
                    0.5 * k * ds * ds * s,
                    0.0,
                    0.0,
                ],
                [
                    k * ds * co,
                    ds * s - 0.5 * k * ds * u.dtheta_rad * co,
                    -0.5 * k * ds * ds * co,
                    0.0,
                    0.0,
                ],
                [0.0, -u.dtheta_rad, -ds, 0.0, 0.0],
            ],
        };
        let d = ds.abs();
        let c = &self.cfg;
        // Noise in the reported distance (along the track), in the reported
        // heading change, sideways slip (across the track), and the random
        // walks of the scale and the curvature bias, all per metre rolled.
        // Independent from tick to tick, so each variance grows with the
        // distance (a random walk), whatever the loop rate.
        // The innovations' verdict on these noises scales them all (≥ 1).
        let d = d * self.status.noise_scale;
        // A stretch where the driven wheel slips more than usual is one
        // where the rear wheels' distance is doubtful too (the ground the
        // patches of lower grip are): that share of the distance rolled is
        // added to its noise (unless the Hall speed corrects the scale).
        let q_ds = c.odo_rw_m_per_sqrt_m.powi(2) * d + (u.slip_excess * ds).powi(2);
        let q_lat = c.lat_rw_m_per_sqrt_m.powi(2) * d;
        // F P Fᵀ, then the noise added where it is not zero: the along- and
        // across-track noises on N/E, the heading's (and its share of the
        // mid-tick position) on N/E/ψ, and the random walks on the
        // diagonal. (An 8 × 8 Q built whole and added cost as much as the
        // transition itself, on every tick and every replayed one.)
        let mut pn = transition_covariance(p, &g);
        let along = (k * co, k * s);
        let across = (-s, co);
        pn[(IN, IN)] += q_ds * along.0 * along.0 + q_lat * across.0 * across.0;
        pn[(IE, IE)] += q_ds * along.1 * along.1 + q_lat * across.1 * across.1;
        let q_ne = q_ds * along.0 * along.1 + q_lat * across.0 * across.1;
        pn[(IN, IE)] += q_ne;
        pn[(IE, IN)] += q_ne;
        pn[(IK, IK)] += c.scale_rw(u).powi(2) * d;
        if c.delay_est {
            pn[(ID, ID)] += DELAY_RW_S_PER_SQRT_S * DELAY_RW_S_PER_SQRT_S * u.dt_s;
        }
        // The heading noise's column: its effect on N, E (half of it, at
        // the mid-tick heading) and ψ.
        let (th, q_th) = match turn_gyro {
            Some(_) => {
                // The gyro's white noise over the tick; its bias walks with
                // time (temperature). The curvature bias is not used, so it
                // is left as it was.
                pn[(IB, IB)] += c.gyro_bias_rw_rps_per_sqrt_s.powi(2) * u.dt_s;
                (
                    [0.5 * k * ds * s, -0.5 * k * ds * co, -1.0],
                    c.gyro_arw_rad_per_sqrt_s.powi(2) * u.dt_s,
                )
            }
            None => {
                pn[(IC, IC)] += c.crv_rw_per_sqrt_m.powi(2) * d;
                // The bias of a gyro not in use still wanders.
                pn[(IB, IB)] += c.gyro_bias_rw_rps_per_sqrt_s.powi(2) * u.dt_s;
                (
                    [0.5 * k * k * ds * s, -0.5 * k * k * ds * co, -k],
                    c.yaw_rw_rad_per_sqrt_m.powi(2) * d,
                )
            }
        };
        const TH: [usize; 3] = [IN, IE, IPSI];
        for (a, &i) in TH.iter().enumerate() {
            for (b, &j) in TH.iter().enumerate() {
                pn[(i, j)] += th[a] * th[b] * q_th;
            }
        }
        symmetrise(&mut pn);
        if let Some(gyro) = u.gyro_dtheta_rad {
            if standstill && u.dt_s > 0.0 {
                standstill_bias_update(
                    &mut xn,
                    &mut pn,
                    gyro / u.dt_s,
                    c.gyro_arw_rad_per_sqrt_s,
                    u.dt_s,
                );
            }
        }
        (xn, pn)
    }

    /// Fuse the scale the Hall speed told this tick, gated at
    /// `drive_scale::GATE_SD`.
    fn fuse_drive_scale(x: &mut VX, p: &mut MX, u: &Input) {
        let Some((z, r)) = u.drive_scale else {
            return;
        };
        let s = p[(IK, IK)] + r;
        let y = z - x[IK];
        if s > 0.0 && y * y < drive_scale::GATE_SD * drive_scale::GATE_SD * s {
            // P ← P − P·ₖ P·ₖᵀ / s, each element's product taken in the
            // same order as its mirror's, so P stays exactly symmetric.
            let pk = p.column(IK).clone_owned();
            let inv_s = 1.0 / s;
            *x += pk * (y * inv_s);
            for j in 0..NX {
                for i in 0..NX {
                    p[(i, j)] -= pk[i] * pk[j] * inv_s;
                }
            }
        }
    }

    fn push(&mut self, e: Entry) {
        let n = self.history.len();
        let idx = (self.head + self.len) % n;
        if let Some(slot) = self.history.get_mut(idx) {
            *slot = e;
        }
        if self.len < n {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % n;
        }
    }

    fn at(&self, i: usize) -> Option<&Entry> {
        self.history.get((self.head + i) % self.history.len())
    }

    /// Check a fix before anything is done with it.
    fn check(&self, fix: &GnssFix) -> Result<(f64, f64), FixRejection> {
        if !fix.fix_type.has_position() {
            return Err(FixRejection::NoPosition);
        }
        let finite_pos = |v: Option<f64>| v.is_none_or(|a| a.is_finite() && a > 0.0 && a < 1000.0);
        if !fix.position.is_valid()
            || !fix.time_s.is_finite()
            || !finite_pos(fix.h_acc_m)
            || !finite_pos(fix.speed_acc_mps)
            || fix
                .vel_ne_mps
                .is_some_and(|(n, e)| !(n.hypot(e) < MAX_SPEED_MPS))
        {
            return Err(FixRejection::Invalid);
        }
        let (n, e) = self.frame.ne_to(&fix.position);
        if !(n.hypot(e) < MAX_RANGE_M) {
            return Err(FixRejection::TooFar);
        }
        if fix.time_s > self.now_s + MAX_FUTURE_S {
            return Err(FixRejection::OutOfTime);
        }
        Ok((n, e))
    }

    /// Fuse one receiver fix at its epoch `fix.time_s`: the state of that
    /// time is corrected and the ticks since are replayed on top of it.
    pub fn fuse_gnss(&mut self, fix: &GnssFix) -> Result<(), FixRejection> {
        let r = self.fuse_inner(fix);
        if r.is_err() {
            self.status.rejected = self.status.rejected.saturating_add(1);
        }
        self.refresh_status();
        r
    }

    fn fuse_inner(&mut self, fix: &GnssFix) -> Result<(), FixRejection> {
        let (n, e) = self.check(fix)?;
        // The epoch the fix describes: its stamp, corrected by the latency
        // measured so far.
        let epoch = if self.cfg.delay_est {
            fix.time_s - (self.x[ID] - self.cfg.gnss_delay_assumed_s)
        } else {
            fix.time_s
        };
        // The newest tick at or before the epoch.
        let j = match self.index_at(epoch) {
            Some(j) => j,
            // Nothing yet: fuse on the current state.
            None if self.len == 0 => return self.fuse_at_current(fix, n, e),
            None => return Err(FixRejection::OutOfTime),
        };
        let Some(entry) = self.at(j).copied() else {
            return Err(FixRejection::OutOfTime);
        };
        // Between ticks: the position moves on by the share of the next
        // tick's increment up to the epoch.
        let next = self
            .at(j + 1)
            .filter(|_| j + 1 < self.len)
            .map(|nx| (nx.time_s, nx.odo_ne, nx.input, nx.sums));
        let mut sums = entry.sums;
        let (offset, speed) = match next {
            Some((nx_time_s, nx_odo_ne, nx_input, nx_sums)) if nx_time_s > entry.time_s => {
                let f = ((epoch - entry.time_s) / (nx_time_s - entry.time_s)).clamp(0.0, 1.0);
                let off = (
                    f * (nx_odo_ne.0 - entry.odo_ne.0),
                    f * (nx_odo_ne.1 - entry.odo_ne.1),
                );
                sums = entry.sums.lerp(&nx_sums, f);
                let later = self.at(j + 2).filter(|_| j + 2 < self.len).map(|l| l.input);
                let motion = EpochMotion::between(&entry.input, &nx_input, later.as_ref(), f);
                (off, motion)
            }
            // At or past the newest tick: the speed at its end, the
            // heading its state has.
            _ => {
                let before = j.checked_sub(1).and_then(|i| self.at(i)).map(|b| b.input);
                let motion = EpochMotion {
                    heading_advance_rad: 0.0,
                    ..EpochMotion::between(&before.unwrap_or(entry.input), &entry.input, None, 1.0)
                };
                ((0.0, 0.0), motion)
            }
        };
        let var = self.fix_sd_m(fix).powi(2);
        let odo_here = odo_at(&self.history, self.head, self.len, epoch);
        let jumped = self.jumped(epoch, (n, e), var, odo_here);
        let before = self.x;
        let (mut x, mut p) = (entry.x, entry.p);
        if let Some(last) = self.last_fix {
            if epoch - last.epoch_s > GAP_S && var <= GAP_FIX_MAX_VAR {
                // The way rolled, not the displacement: an outage over a
                // lawnmower's legs drifts with every metre of them.
                let rolled = (entry.odo_path_m - last.odo_path_m).max(0.0);
                widen_position(&mut p, GAP_DRIFT_FRAC * rolled);
            }
        }
        let accepted = self.update(
            &mut x,
            &mut p,
            fix,
            n - offset.0,
            e - offset.1,
            speed,
            jumped,
        )?;
        x[ID] = x[ID].clamp(DELAY_MIN_S, DELAY_MAX_S);
        if accepted {
            self.last_fix = odo_here.map(|odo_ne| LastFix {
                epoch_s: epoch,
                ne: (n, e),
                var,
                odo_ne,
                odo_path_m: entry.odo_path_m,
            });
        } else {
            // The doubt was widened to test this fix, not because of it: a
            // refused fix leaves the filter as it was.
            p = entry.p;
        }
        if let Some(along) = self.fuse_velocity(&mut x, &mut p, fix, speed) {
            self.drive.on_velocity(VelocitySample {
                epoch_s: epoch,
                along_mps: along.0,
                sd_mps: along.1,
                sums,
            });
        }
        // Replay the ticks after the epoch on the corrected state.
        let idx = (self.head + j) % self.history.len();
        if let Some(slot) = self.history.get_mut(idx) {
            slot.x = x;
            slot.p = p;
        }
        for i in (j + 1)..self.len {
            // The tick's input only: its old state and covariance are what
            // is being replaced (copying them cost more than the replay).
            let Some(input) = self.at(i).map(|en| en.input) else {
                break;
            };
            let (xn, pn) = self.propagate(&x, &p, &input);
            x = xn;
            p = pn;
            Self::fuse_drive_scale(&mut x, &mut p, &input);
            let idx = (self.head + i) % self.history.len();
            if let Some(slot) = self.history.get_mut(idx) {
                slot.x = x;
                slot.p = p;
            }
        }
        self.commit(x, p, &before, accepted)
    }

    /// Logical index of the newest tick at or before `t`, by bisection.
    fn index_at(&self, t: f64) -> Option<usize> {
        let first = self.at(0).filter(|_| self.len > 0)?;
        if first.time_s > t + 1e-9 {
            return None;
        }
        let (mut lo, mut hi) = (0usize, self.len);
        // Invariant: time(lo) ≤ t, and every index ≥ hi is after t.
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            match self.at(mid) {
                Some(en) if en.time_s <= t + 1e-9 => lo = mid,
                _ => hi = mid,
            }
        }
        Some(lo)
    }

    fn fuse_at_current(&mut self, fix: &GnssFix, n: f64, e: f64) -> Result<(), FixRejection> {
        let before = self.x;
        let (mut x, mut p) = (self.x, self.p);
        let accepted = self.update(&mut x, &mut p, fix, n, e, EpochMotion::default(), false)?;
        self.fuse_velocity(&mut x, &mut p, fix, EpochMotion::default());
        self.commit(x, p, &before, accepted)
    }

    /// Take the corrected state, the output keeping its place (see
    /// `keep_output_in_place`); a gated fix is reported as refused.
    fn commit(&mut self, x: VX, p: MX, before: &VX, accepted: bool) -> Result<(), FixRejection> {
        self.x = x;
        self.p = p;
        keep_output_in_place(&mut self.out_offset, &self.x, before);
        if accepted {
            Ok(())
        } else {
            Err(FixRejection::Gated)
        }
    }

    /// A fix's horizontal 1σ (m): the receiver's own accuracy, else
    /// `EK3_POSNE_M_NSE`, never under 5 mm.
    fn fix_sd_m(&self, fix: &GnssFix) -> f64 {
        fix.h_acc_m.unwrap_or(self.cfg.pos_noise_m).max(0.005)
    }

    /// The variance a fix's position is fused at (m²). A code or float
    /// fix's error is mostly multipath and atmosphere, which wander over
    /// seconds: fused as white at 10 Hz, ten fixes a second were taken
    /// for ten independent ones, the filter followed the receiver's error
    /// and believed itself 2.6 times better than it was (NEES 7 where 2
    /// is exact). Each fix closer than `EK_FIX_DECORR` to the one before
    /// counts for its share of one independent fix (the variance of a
    /// mean of correlated samples, to first order). A fixed RTK
    /// solution's centimetres are taken as white: the odometry drifts
    /// more than they do between fixes, and inflating them made the
    /// estimate worse (clear-sky p95 0.117 → 0.138 m).
    ///
    /// The first fix after a gap (an outage) counts as any other of the
    /// receiver's, at its usual interval: it is independent of the fixes
    /// before the gap but not of the next ones, and an outage's end, where
    /// the filter's doubt is metres, is where a glitch is taken most (in
    /// full, a 10 m glitched first fix moved the estimate 1 m at once; the
    /// 3D class's worst pull 2.01 → 1.38 m). A fix stamped with the
    /// previous one's time (a receiver repeating itself, two protocols
    /// from one receiver) adds nothing: it counts as one 10 ms after it.
    fn fused_variance(&mut self, fix: &GnssFix, sd_m: f64) -> f64 {
        let interval_s = self.counted_interval_s(fix);
        let share = if fix.fix_type == FixType::RtkFixed {
            1.0
        } else {
            (self.cfg.fix_decorr_s / interval_s).max(1.0)
        };
        sd_m * sd_m * share
    }

    /// The interval a fix is counted at (s) since the last one seen, which
    /// it becomes: at least `MIN_FIX_INTERVAL_S`, after a gap the usual
    /// one, and infinite for the first fix of all.
    fn counted_interval_s(&mut self, fix: &GnssFix) -> f64 {
        let Some(last_s) = self.last_fix_seen_s.replace(fix.time_s) else {
            return f64::INFINITY;
        };
        let dt = (fix.time_s - last_s).max(MIN_FIX_INTERVAL_S);
        if dt > GAP_S {
            return self.usual_fix_interval_s.map_or(dt, |u| dt.min(u));
        }
        let u = self.usual_fix_interval_s.unwrap_or(dt);
        self.usual_fix_interval_s = Some(u + USUAL_INTERVAL_GAIN * (dt - u));
        dt
    }

    /// Whether the fix jumped away from the last one fused (within
    /// `JUMP_WINDOW_S`) by more than the odometry rolled between their
    /// epochs explains: a glitch, told by the receiver's own consistency
    /// rather than by the filter's doubt, which after an outage is wide
    /// enough to let a 20 m glitch through its gate.
    fn jumped(&self, epoch_s: f64, ne: (f64, f64), var: f64, odo: Option<(f64, f64)>) -> bool {
        let (Some(last), Some(odo)) = (self.last_fix, odo) else {
            return false;
        };
        let age_s = epoch_s - last.epoch_s;
        if !(age_s > 0.0 && age_s <= JUMP_WINDOW_S) {
            return false;
        }
        let d_odo = (odo.0 - last.odo_ne.0, odo.1 - last.odo_ne.1);
        let miss = (ne.0 - last.ne.0 - d_odo.0).hypot(ne.1 - last.ne.1 - d_odo.1);
        let odo_sd = (JUMP_ODO_REL * d_odo.0.hypot(d_odo.1)).max(JUMP_ODO_MIN_M);
        let sd = (var + last.var + odo_sd * odo_sd).sqrt();
        miss > JUMP_SIGMA * sd
    }

    /// Position then velocity update on `(x, p)`; `Ok(true)` when the
    /// position was accepted. A position rejected for longer than
    /// `EK_RESET_TIME` resets the position onto the fix. `jumped`: refused
    /// by [`Self::jumped`] whatever the gate says.
    #[allow(clippy::too_many_arguments)]
    fn update(
        &mut self,
        x: &mut VX,
        p: &mut MX,
        fix: &GnssFix,
        n: f64,
        e: f64,
        motion: EpochMotion,
        jumped: bool,
    ) -> Result<bool, FixRejection> {
        let odo_speed_mps = motion.speed_mps;
        let sd = self.fix_sd_m(fix);
        // Gated on the receiver's own accuracy (a glitch is a jump from
        // the error it has just had), fused at the variance its
        // correlation leaves it.
        let r_gate = Matrix2::identity() * (sd * sd);
        let r = Matrix2::identity() * self.fused_variance(fix, sd);
        let mut h = MatHx::zeros();
        h[(0, IN)] = 1.0;
        h[(1, IE)] = 1.0;
        if self.cfg.delay_est {
            // The fix was taken one latency before its arrival: a latency
            // longer than the one it is fused at puts it behind, by the
            // velocity times the difference.
            let (s, co) = (x[IPSI] + motion.heading_advance_rad).sin_cos();
            let v = x[IK] * odo_speed_mps;
            h[(0, ID)] = -v * co;
            h[(1, ID)] = -v * s;
        }
        let y = Vector2::new(n - x[IN], e - x[IE]);
        let (ok, ratio) = if jumped {
            // Refused as a gated fix, but teaching the noises nothing: the
            // jump is the receiver's, not the odometry's. Its test ratio
            // is still the filter's (on copies: nothing is fused).
            let (mut xc, mut pc) = (*x, *p);
            let (_, ratio) =
                kalman_gated(&mut xc, &mut pc, &h, &y, &r, &r_gate, self.cfg.pos_gate_sd);
            (false, ratio.max(1.0 + 1e-9))
        } else {
            let (ok, ratio) = kalman_gated(x, p, &h, &y, &r, &r_gate, self.cfg.pos_gate_sd);
            // A refused fix counts as at the gate: far enough to raise the
            // noises, bounded so that a glitch cannot loosen them without
            // limit.
            self.adapt_noise(ratio.min(1.0) * self.cfg.pos_gate_sd);
            (ok, ratio)
        };
        self.status.pos_test_ratio = ratio;
        if ok {
            self.first_reject_s = None;
            self.status.aligned = true;
            self.status.last_pos_fused_s = Some(fix.time_s);
            self.status.fused = self.status.fused.saturating_add(1);
        } else {
            let since = *self.first_reject_s.get_or_insert(fix.time_s);
            if fix.time_s - since >= self.cfg.reset_time_s {
                // Not a glitch: the estimate is wrong (or the receiver's
                // reference moved). Start again on the fix, and forget
                // the confidence that let the estimate drift away: the
                // heading and the scale may be as wrong as the position,
                // and the noises were too small.
                self.status.resets = self.status.resets.saturating_add(1);
                self.out_resetting = true;
                self.status.last_reset_m = y.norm();
                x[IN] = n;
                x[IE] = e;
                for i in 0..NX {
                    p[(IN, i)] = 0.0;
                    p[(i, IN)] = 0.0;
                    p[(IE, i)] = 0.0;
                    p[(i, IE)] = 0.0;
                }
                p[(IN, IN)] = sd * sd;
                p[(IE, IE)] = sd * sd;
                p[(IPSI, IPSI)] = p[(IPSI, IPSI)].max(RESET_YAW_RAD * RESET_YAW_RAD);
                p[(IK, IK)] = p[(IK, IK)].max(RESET_SCALE * RESET_SCALE);
                self.status.noise_scale =
                    RESET_NOISE_SCALE.clamp(1.0, self.cfg.noise_adapt_max.max(1.0));
                self.nis_avg = 1.0;
                self.first_reject_s = None;
                self.status.last_pos_fused_s = Some(fix.time_s);
                return Ok(true);
            }
            return Ok(false);
        }
        Ok(true)
    }

    /// The fix's velocity (the receiver's Doppler, independent of its
    /// position's multipath): fused behind its own gate whether the
    /// position was taken or not, as a glitch or a doubtful position says
    /// nothing about it. Without it the scale and heading were left to
    /// the odometry for a glitch's seconds, and a slip patch then drifted
    /// the estimate 0.5 m along the track in 3 s.
    /// Returns the velocity along the heading at the epoch and its 1σ
    /// (m/s) when it was taken.
    fn fuse_velocity(
        &mut self,
        x: &mut VX,
        p: &mut MX,
        fix: &GnssFix,
        motion: EpochMotion,
    ) -> Option<(f64, f64)> {
        let odo_speed_mps = motion.speed_mps;
        let (vn, ve) = fix.vel_ne_mps?;
        {
            let vsd = fix
                .speed_acc_mps
                .unwrap_or(self.cfg.vel_noise_mps)
                .max(0.01);
            let rv = Matrix2::identity() * (vsd * vsd);
            // At the epoch's heading (see `EpochMotion::between`).
            let (s, co) = (x[IPSI] + motion.heading_advance_rad).sin_cos();
            let k = x[IK];
            let v = odo_speed_mps;
            let mut hv = MatHx::zeros();
            hv[(0, IPSI)] = -k * v * s;
            hv[(0, IK)] = v * co;
            hv[(1, IPSI)] = k * v * co;
            hv[(1, IK)] = v * s;
            if self.cfg.delay_est {
                // A velocity taken one latency earlier differs by the
                // acceleration (along the track and round a turn) times
                // the latency's error.
                let (a, w) = (motion.accel_mps2, motion.yaw_rate_rps);
                hv[(0, ID)] = -k * (a * co - v * w * s);
                hv[(1, ID)] = -k * (a * s + v * w * co);
            }
            let yv = Vector2::new(vn - k * v * co, ve - k * v * s);
            let (taken, vratio) = kalman(x, p, &hv, &yv, &rv, self.cfg.vel_gate_sd);
            self.status.vel_test_ratio = vratio;
            taken.then_some((vn * co + ve * s, vsd))
        }
    }

    /// Covariance matching on the position innovations: their normalised
    /// square (`nis`, χ² with two degrees of freedom) averages 2 when the
    /// filter's noises are right. Above, the odometry noises are raised
    /// (quickly), below they are lowered again (slowly), never under the
    /// configured ones nor over `EK_NSE_ADAPT` times them. A refused fix
    /// counts as one at the gate, so a glitch raises them at most to what
    /// keeps it refused (`tests/estimation.rs` holds a 20 m glitch of 4 s).
    fn adapt_noise(&mut self, nis_sqrt: f64) {
        let max = self.cfg.noise_adapt_max;
        if !(max > 1.0) {
            self.status.noise_scale = 1.0;
            return;
        }
        let per_dof = 0.5 * nis_sqrt * nis_sqrt;
        if !per_dof.is_finite() {
            return;
        }
        self.nis_avg += NIS_SMOOTH * (per_dof - self.nis_avg);
        let step = (ADAPT_RATE * (self.nis_avg - 1.0)).clamp(-0.02, 0.3);
        self.status.noise_scale = (self.status.noise_scale * step.exp()).clamp(1.0, max);
    }

    fn refresh_status(&mut self) {
        let pos_sd = (self.p[(IN, IN)] + self.p[(IE, IE)]).max(0.0).sqrt();
        let s = &mut self.status;
        s.pos_sd_m = pos_sd;
        s.yaw_sd_rad = self.p[(IPSI, IPSI)].max(0.0).sqrt();
        s.scale = self.x[IK];
        s.curvature_bias_rad_per_m = self.x[IC];
        s.gnss_delay_s = if self.cfg.delay_est {
            self.x[ID]
        } else {
            self.cfg.gnss_delay_assumed_s
        };
        s.gnss_delay_sd_s = match self.p[(ID, ID)] {
            v if self.cfg.delay_est && v > 0.0 => v.sqrt(),
            _ => f64::INFINITY,
        };
        let recent = s
            .last_pos_fused_s
            .is_some_and(|t| self.now_s - t <= self.cfg.gnss_timeout_s);
        s.usable = s.aligned && recent && pos_sd <= self.cfg.usable_pos_sd_m && pos_sd.is_finite();
    }

    /// Good enough to navigate on: aligned to GNSS, a position fused within
    /// `EK_GPS_TIMEOUT`, and the position error below `EK_POS_MAX`.
    pub fn usable(&self) -> bool {
        self.status.usable
    }

    pub fn status(&self) -> &EkfStatus {
        &self.status
    }

    /// The filter's own state (N, E, ψ): where the last fix put it.
    pub fn filter_pose(&self) -> (f64, f64, f64) {
        (self.x[IN], self.x[IE], self.x[IPSI])
    }

    /// The pose for navigation and telemetry (N, E of the origin in m,
    /// heading clockwise from North): the filter's, less the part of the
    /// recent corrections not yet passed on.
    pub fn output(&self) -> (f64, f64, f64) {
        let o = self.out_offset;
        (
            self.x[IN] + o.0,
            self.x[IE] + o.1,
            wrap_pi(self.x[IPSI] + o.2),
        )
    }

    /// Speed over ground of the rear-axle midpoint (m/s): the odometry's
    /// times the learned scale.
    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    /// Variances (N, E, ψ, k, c, b, g, τ).
    pub fn variances(&self) -> [f64; NX] {
        std::array::from_fn(|i| self.p[(i, i)])
    }

    /// The gyro bias learned (rad/s, counter-clockwise).
    pub fn gyro_bias_rps(&self) -> f64 {
        self.x[IB]
    }

    /// The gyro scale-factor error learned (fraction).
    pub fn gyro_scale_err(&self) -> f64 {
        self.x[IS]
    }

    /// The filter's position covariance (N, E) (m²): what its position
    /// error is claimed to be, for consistency checks against a truth.
    pub fn position_covariance(&self) -> [[f64; 2]; 2] {
        [
            [self.p[(IN, IN)], self.p[(IN, IE)]],
            [self.p[(IE, IN)], self.p[(IE, IE)]],
        ]
    }

    /// The latency the fixes' stamps assume (s), which the estimate starts
    /// from: the driver's, once it knows the protocol.
    pub fn set_gnss_delay_assumed_s(&mut self, delay_s: f64) {
        if !delay_s.is_finite() || self.stamp_delay_s == Some(delay_s) {
            return;
        }
        self.stamp_delay_s = Some(delay_s);
        self.cfg.gnss_delay_assumed_s = delay_s;
        if !self.status.aligned {
            // No evidence yet: the latency starts from the driver's.
            self.x[ID] = delay_s;
        }
        self.refresh_status();
    }

    pub fn origin(&self) -> GeoPoint {
        self.frame.origin()
    }

    /// Whether a fix type is one the filter fuses.
    pub fn fuses(fix_type: FixType) -> bool {
        fix_type.has_position()
    }
}

/// The odometry's dead reckoning at time `t`, interpolated between the
/// ticks held in the ring `hist` (oldest at `head`, `len` of them); `None`
/// outside them.
fn odo_at(hist: &[Entry], head: usize, len: usize, t: f64) -> Option<(f64, f64)> {
    let n = hist.len();
    if n == 0 || len == 0 {
        return None;
    }
    let at = |i: usize| hist.get((head + i) % n);
    let first = at(0)?;
    let last = at(len - 1)?;
    if t < first.time_s - 1e-9 || t > last.time_s + MAX_EXTRAPOLATE_S {
        return None;
    }
    if t > last.time_s {
        // A fix read before this tick's prediction: on at the last tick's rate.
        let v = if last.input.dt_s > 0.0 {
            (t - last.time_s) / last.input.dt_s
        } else {
            0.0
        };
        let prev = if len >= 2 { at(len - 2)? } else { last };
        return Some((
            last.odo_ne.0 + v * (last.odo_ne.0 - prev.odo_ne.0),
            last.odo_ne.1 + v * (last.odo_ne.1 - prev.odo_ne.1),
        ));
    }
    let (mut lo, mut hi) = (0usize, len - 1);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if at(mid)?.time_s <= t {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (a, b) = (at(lo)?, at(hi)?);
    let span = b.time_s - a.time_s;
    let f = if span > 0.0 {
        ((t - a.time_s) / span).clamp(0.0, 1.0)
    } else {
        0.0
    };
    Some((
        a.odo_ne.0 + f * (b.odo_ne.0 - a.odo_ne.0),
        a.odo_ne.1 + f * (b.odo_ne.1 - a.odo_ne.1),
    ))
}

/// A correction moves the filter from `before` to `after`; the output
/// keeps its place (its offset takes the difference) and is pulled over
/// to it in `predict`.
fn keep_output_in_place(o: &mut (f64, f64, f64), after: &VX, before: &VX) {
    o.0 -= after[IN] - before[IN];
    o.1 -= after[IE] - before[IE];
    o.2 = wrap_pi(o.2 - wrap_pi(after[IPSI] - before[IPSI]));
}

/// `P ← (P + Pᵀ)/2` in place: the upper and lower triangles averaged,
/// without the two 8 × 8 temporaries of the expression.
fn symmetrise(p: &mut MX) {
    for i in 0..NX {
        for j in (i + 1)..NX {
            let m = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = m;
            p[(j, i)] = m;
        }
    }
}

/// `F P Fᵀ` for `F = I + G`, where `G` (3 × 5 here) holds the only
/// non-zero entries, rows N, E, ψ by columns ψ, k, c, b, g: the rows, then the
/// columns, of those three states are mixed; the rest is copied. A fraction
/// of the work of two dense 8 × 8 products, run for every tick.
fn transition_covariance(p: &MX, g: &[[f64; 5]; 3]) -> MX {
    const ROWS: [usize; 3] = [IN, IE, IPSI];
    const COLS: [usize; 5] = [IPSI, IK, IC, IB, IS];
    // A = F P: row r of A is row r of P plus Σ g[r][j] · row COLS[j] of P.
    let mut a = *p;
    for (ri, &r) in ROWS.iter().enumerate() {
        for col in 0..NX {
            let mut v = p[(r, col)];
            for (j, &c) in COLS.iter().enumerate() {
                v += g[ri][j] * p[(c, col)];
            }
            a[(r, col)] = v;
        }
    }
    // F P Fᵀ = A Fᵀ: column r is column r of A plus Σ g[r][j] · column COLS[j].
    let mut out = a;
    for (ri, &r) in ROWS.iter().enumerate() {
        for row in 0..NX {
            let mut v = a[(row, r)];
            for (j, &c) in COLS.iter().enumerate() {
                v += g[ri][j] * a[(row, c)];
            }
            out[(row, r)] = v;
        }
    }
    out
}

/// At a standstill the true yaw rate is zero (a front-steered rover cannot
/// turn in place): the gyro's reading is its bias, with the white noise of
/// one tick. A scalar Kalman update of the bias alone, gated so that a
/// rover lifted and turned by hand does not teach it a bias.
fn standstill_bias_update(x: &mut VX, p: &mut MX, rate_rps: f64, arw: f64, dt_s: f64) {
    let r = arw * arw / dt_s;
    let s = p[(IB, IB)] + r;
    if !(s > 0.0 && s.is_finite()) {
        return;
    }
    let y = rate_rps - x[IB];
    if y * y > STANDSTILL_GATE_SD * STANDSTILL_GATE_SD * s {
        return;
    }
    let k = p.column(IB) / s;
    *x += k * y;
    x[IPSI] = wrap_pi(x[IPSI]);
    let pk = k * p.row(IB);
    let pn = *p - pk;
    *p = 0.5 * (pn + pn.transpose());
}

/// Raise the position block of `p` so that its smaller axis is at least
/// `sd_m`, adding a multiple of the identity (so `p` stays positive).
fn widen_position(p: &mut MX, sd_m: f64) {
    let (a, b, c) = (p[(IN, IN)], p[(IN, IE)], p[(IE, IE)]);
    let least = 0.5 * (a + c) - (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let want = sd_m * sd_m;
    if want.is_finite() && least < want {
        let add = want - least;
        p[(IN, IN)] += add;
        p[(IE, IE)] += add;
    }
}

/// [`kalman_gated`] with the gate's test on the noise the update uses.
fn kalman(
    x: &mut VX,
    p: &mut MX,
    h: &MatHx,
    y: &Vector2<f64>,
    r: &Matrix2<f64>,
    gate_sd: f64,
) -> (bool, f64) {
    kalman_gated(x, p, h, y, r, r, gate_sd)
}

/// A gated Kalman update with a 2-D measurement, Joseph form. Returns
/// (accepted, test ratio √(yᵀS⁻¹y)/gate). The gate tests
/// `S = H P Hᵀ + r_gate`, the update uses `r`: a measurement fused with a
/// larger noise than it has (see `Ekf::fused_variance`) is still judged by
/// the one it has.
///
/// The Joseph form `(I − KH) P (I − KH)ᵀ + K R Kᵀ` is evaluated expanded,
/// `P − K Aᵀ − A Kᵀ + K S Kᵀ` with `A = P Hᵀ` and `S = H P Hᵀ + R`: the
/// same for any gain `K`, with 8 × 2 products in place of 8 × 8 ones.
fn kalman_gated(
    x: &mut VX,
    p: &mut MX,
    h: &MatHx,
    y: &Vector2<f64>,
    r: &Matrix2<f64>,
    r_gate: &Matrix2<f64>,
    gate_sd: f64,
) -> (bool, f64) {
    let a: MatXh = *p * h.transpose();
    let hph = h * a;
    let s = hph + r;
    let Some(si) = s.try_inverse() else {
        return (false, f64::INFINITY);
    };
    let nis = if r_gate == r {
        (y.transpose() * si * y)[(0, 0)]
    } else {
        let Some(gi) = (hph + r_gate).try_inverse() else {
            return (false, f64::INFINITY);
        };
        (y.transpose() * gi * y)[(0, 0)]
    };
    let ratio = if gate_sd > 0.0 {
        nis.max(0.0).sqrt() / gate_sd
    } else {
        f64::INFINITY
    };
    if !(ratio <= 1.0) {
        return (false, ratio);
    }
    let k: MatXh = a * si;
    let dx = k * y;
    *x += dx;
    x[IPSI] = wrap_pi(x[IPSI]);
    let ka = k * a.transpose();
    let pn = *p - ka - ka.transpose() + (k * s) * k.transpose();
    *p = 0.5 * (pn + pn.transpose());
    (true, ratio)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A covariance to test the algebra on: symmetric, positive definite,
    /// every entry different.
    fn spd() -> MX {
        let b = MX::from_fn(|i, j| {
            ((i * 7 + j * 3) as f64 * 0.37).sin() + if i == j { 2.0 } else { 0.0 }
        });
        b * b.transpose()
    }

    #[test]
    fn sparse_transition_matches_the_dense_product() {
        let p = spd();
        let g = [
            [0.3, -1.2, 0.05, 0.01, 0.2],
            [0.7, 0.4, -0.02, -0.03, -0.1],
            [0.0, -0.01, -0.05, 0.05, 0.3],
        ];
        let mut f = MX::identity();
        for (ri, r) in [IN, IE, IPSI].into_iter().enumerate() {
            for (j, c) in [IPSI, IK, IC, IB, IS].into_iter().enumerate() {
                f[(r, c)] += g[ri][j];
            }
        }
        let dense = f * p * f.transpose();
        let sparse = transition_covariance(&p, &g);
        assert!((dense - sparse).abs().max() < 1e-12, "{dense} vs {sparse}");
    }

    #[test]
    fn expanded_joseph_update_matches_the_textbook_form() {
        let p0 = spd();
        let mut h = MatHx::zeros();
        h[(0, IN)] = 1.0;
        h[(1, IE)] = 1.0;
        h[(1, IPSI)] = 0.4;
        let r = Matrix2::new(0.5, 0.1, 0.1, 0.3);
        let y = Vector2::new(0.2, -0.1);
        let (mut x, mut p) = (VX::zeros(), p0);
        let (ok, _) = kalman(&mut x, &mut p, &h, &y, &r, 100.0);
        assert!(ok);
        let s = h * p0 * h.transpose() + r;
        let k = p0 * h.transpose() * s.try_inverse().unwrap();
        let ikh = MX::identity() - k * h;
        let joseph = ikh * p0 * ikh.transpose() + k * r * k.transpose();
        assert!((joseph - p).abs().max() < 1e-12, "{joseph} vs {p}");
        assert!((k * y - x).abs().max() < 1e-12);
    }

    const ORIGIN: GeoPoint = GeoPoint {
        lat_deg: 45.0,
        lon_deg: 7.0,
        alt_m: 0.0,
    };

    fn fix_at(t: f64, n: f64, e: f64, sd: f64) -> GnssFix {
        GnssFix {
            time_s: t,
            fix_type: FixType::RtkFixed,
            position: ORIGIN.offset(n, e),
            h_acc_m: Some(sd),
            satellites: 20,
            ..GnssFix::default()
        }
    }

    /// Drive North at `speed` for `secs` with the encoders reading `read`
    /// of the true distance; fixes from `fix_from` (or never) every 0.1 s
    /// with no latency. Returns the filter and the true North.
    fn drive_north(read: f64, speed: f64, secs: f64, fixes: bool) -> (Ekf, f64) {
        let mut f = Ekf::new(EkfConfig::default(), ORIGIN, 0.7);
        f.predict(0.0, 0.0, 0.0);
        let dt = 0.05;
        let mut truth = 0.0;
        for k in 1..=(secs / dt).round() as usize {
            let t = k as f64 * dt;
            truth += speed * dt;
            f.predict(t, truth * read, truth * read);
            if fixes && k % 2 == 0 {
                f.fuse_gnss(&fix_at(t, truth, 0.0, 0.02)).unwrap();
            }
        }
        (f, truth)
    }

    #[test]
    fn learns_the_slip_scale() {
        // The encoders see 2 % less than the ground: k = 1/0.98 = 1.0204.
        let (f, truth) = drive_north(0.98, 2.0, 60.0, true);
        assert!(
            (f.status().scale - 1.0 / 0.98).abs() < 0.002,
            "{:?}",
            f.status()
        );
        assert!((f.output().0 - truth).abs() < 0.05);
        // Its uncertainty shrank from the initial 5 % (to what its random
        // walk, EK_SCALE_NSE, lets it keep).
        assert!(f.variances()[3].sqrt() < 0.01, "{:?}", f.variances());
    }

    #[test]
    fn scale_is_not_observable_standing_still() {
        let (f, _) = drive_north(0.98, 0.0, 30.0, true);
        assert_eq!(f.status().scale, 1.0);
        assert!((f.variances()[3].sqrt() - P0_SCALE).abs() < 1e-9);
    }

    #[test]
    fn covariance_grows_in_an_outage_and_dead_reckons_with_the_learned_scale() {
        let (mut f, mut truth) = drive_north(0.98, 2.0, 60.0, true);
        let sd0 = f.status().pos_sd_m;
        let mut t = 60.0;
        let mut last_sd = sd0;
        // 30 s without fixes: 60 m driven.
        for _ in 0..600 {
            t += 0.05;
            truth += 0.1;
            f.predict(t, truth * 0.98, truth * 0.98);
            let sd = f.status().pos_sd_m;
            assert!(sd >= last_sd - 1e-12);
            last_sd = sd;
        }
        assert!(last_sd > 5.0 * sd0, "{sd0} → {last_sd}");
        // Mostly the heading: its random walk (0.001 rad/√m) and what is
        // left of the curvature bias, seen sideways over 60 m.
        assert!(
            last_sd > 0.3 && last_sd < 1.5,
            "{last_sd} {:?} {:?}",
            f.variances(),
            f.status()
        );
        // With the scale learned the error is far below 2 % of 60 m (1.2 m).
        assert!(
            (f.output().0 - truth).abs() < 0.1,
            "{}",
            f.output().0 - truth
        );
    }

    #[test]
    fn a_ten_metre_glitch_is_gated() {
        let (mut f, mut truth) = drive_north(1.0, 1.0, 30.0, true);
        let mut t = 30.0;
        let mut worst: f64 = 0.0;
        for k in 1..=40 {
            t += 0.05;
            truth += 0.05;
            f.predict(t, truth, truth);
            if k % 2 == 0 {
                let r = f.fuse_gnss(&fix_at(t, truth + 10.0, 0.0, 0.02));
                assert_eq!(r, Err(FixRejection::Gated));
            }
            worst = worst.max((f.output().0 - truth).abs());
        }
        assert!(worst < 0.05, "{worst}");
        assert!(f.status().pos_test_ratio > 1.0);
        assert!(f.fuse_gnss(&fix_at(t, truth, 0.0, 0.02)).is_ok());
    }

    /// 20 s standing still under 10 Hz fixes of 2 m: 200 independent
    /// fixes would leave 2 / √200 = 0.14 m; correlated over 2.5 s they
    /// count as about ten (the first, which follows no other, in full),
    /// 0.56 m. A fixed RTK solution is still taken as white. The gate
    /// judges a fix by the receiver's 2 m, not by the variance it would be
    /// fused at; a fix repeated with the same stamp adds next to nothing.
    #[test]
    fn code_fixes_are_fused_as_correlated_and_gated_as_reported() {
        let stand = |fix_type: FixType| {
            let mut f = Ekf::new(EkfConfig::default(), ORIGIN, 0.3);
            let mut t = 0.0;
            for k in 0..400 {
                t += 0.05;
                f.predict(t, 0.0, 0.0);
                if k % 2 == 0 {
                    let mut fix = fix_at(t, 0.0, 0.0, 2.0);
                    fix.fix_type = fix_type;
                    assert!(f.fuse_gnss(&fix).is_ok());
                }
            }
            (f, t)
        };
        let (mut code, t) = stand(FixType::Fix3d);
        let sd = code.position_covariance()[0][0].sqrt();
        assert!((sd - 0.56).abs() < 0.03, "{sd}");
        // A float RTK solution's error wanders too.
        let (float, _) = stand(FixType::RtkFloat);
        let float_sd = float.position_covariance()[0][0].sqrt();
        assert!((float_sd - sd).abs() < 1e-9, "{float_sd}");
        let (rtk, _) = stand(FixType::RtkFixed);
        let sd = rtk.position_covariance()[0][0].sqrt();
        assert!((sd - 0.14).abs() < 0.01, "{sd}");
        // 11 m off: 5.3σ of √(0.56² + 2²), refused; judged at the fused
        // 2 m · √25 it would have been 1.1σ.
        let t = t + 0.05;
        code.predict(t, 0.0, 0.0);
        let mut glitch = fix_at(t, 11.0, 0.0, 2.0);
        glitch.fix_type = FixType::Fix3d;
        assert_eq!(code.fuse_gnss(&glitch), Err(FixRejection::Gated));
        // The same fix twice: the second counts as one 10 ms later (its
        // variance 250 times), not as the first after a gap (in full).
        let mut fix = fix_at(t, 3.0, 0.0, 2.0);
        fix.fix_type = FixType::Fix3d;
        assert!(code.fuse_gnss(&fix).is_ok());
        let after_one = code.filter_pose().0;
        assert!(code.fuse_gnss(&fix).is_ok());
        let moved = code.filter_pose().0 - after_one;
        assert!(
            moved.abs() < 0.01,
            "the repeat moved the estimate {moved} m"
        );
    }

    #[test]
    fn a_lasting_disagreement_resets_onto_gnss() {
        let (mut f, mut truth) = drive_north(1.0, 1.0, 10.0, true);
        let mut t = 10.0;
        for k in 1..=200 {
            t += 0.05;
            truth += 0.05;
            f.predict(t, truth, truth);
            if k % 2 == 0 {
                let _ = f.fuse_gnss(&fix_at(t, truth + 10.0, 0.0, 0.02));
            }
        }
        // EK_RESET_TIME 5 s: the filter now believes the receiver.
        assert!((f.filter_pose().0 - (truth + 10.0)).abs() < 0.1);
    }

    /// The widening lifts the narrow axis to the floor and no less; an
    /// already wide enough doubt is left alone; P stays symmetric.
    #[test]
    fn widen_position_lifts_the_narrow_axis() {
        let mut p = MX::zeros();
        p[(IN, IN)] = 4.0;
        p[(IE, IE)] = 0.01;
        widen_position(&mut p, 1.0);
        assert!((p[(IN, IN)] - 4.99).abs() < 1e-12 && (p[(IE, IE)] - 1.0).abs() < 1e-12);
        // A tilted ellipse: axes 4 and 0.01 at 45°.
        let mut q = MX::zeros();
        q[(IN, IN)] = 2.005;
        q[(IE, IE)] = 2.005;
        q[(IN, IE)] = 1.995;
        q[(IE, IN)] = 1.995;
        widen_position(&mut q, 0.5);
        let (a, b, c) = (q[(IN, IN)], q[(IN, IE)], q[(IE, IE)]);
        let least = 0.5 * (a + c) - (0.25 * (a - c) * (a - c) + b * b).sqrt();
        assert!((least - 0.25).abs() < 1e-12, "{least}");
        assert_eq!(q[(IN, IE)], q[(IE, IN)]);
        let before = q;
        widen_position(&mut q, 0.1);
        assert_eq!(q, before);
    }

    /// Round a circle at 2 m/s and 1 rad/s (counter-clockwise), with exact
    /// position and velocity fixes every 0.2 s whose epochs fall `early_s`
    /// before a tick. Returns the largest heading error over the last 10 s.
    fn circle_heading_error(early_s: f64) -> f64 {
        let cfg = EkfConfig {
            delay_est: false,
            ..EkfConfig::default()
        };
        let track = 0.7;
        let (v, w, dt) = (2.0, 1.0, 0.05);
        let mut f = Ekf::new(cfg, ORIGIN, track);
        f.predict(0.0, 0.0, 0.0);
        // Heading clockwise from North: ψ = −ω t.
        let pose = |t: f64| {
            (
                (v / w) * (w * t).sin(),
                (v / w) * ((w * t).cos() - 1.0),
                -w * t,
            )
        };
        let (mut left, mut right) = (0.0, 0.0);
        let mut worst = 0.0f64;
        for k in 1..=400 {
            let t = k as f64 * dt;
            left += (v - 0.5 * w * track) * dt;
            right += (v + 0.5 * w * track) * dt;
            f.predict(t, left, right);
            if k % 4 == 0 {
                let te = t - early_s;
                let (n, e, psi) = pose(te);
                let fix = GnssFix {
                    vel_ne_mps: Some((v * psi.cos(), v * psi.sin())),
                    speed_acc_mps: Some(0.01),
                    ..fix_at(te, n, e, 0.01)
                };
                f.fuse_gnss(&fix).unwrap();
            }
            if t > 10.0 {
                let err = wrap_pi(f.filter_pose().2 - pose(t).2);
                worst = worst.max(err.abs());
            }
        }
        worst
    }

    /// Speed up North from rest at 1.5 m/s² to 2 m/s and cruise, with exact
    /// position and velocity fixes every 0.2 s, each fused `late_s` after
    /// its epoch, which falls `early_s` before a tick; the encoders exact.
    /// Returns the scale's largest departure from 1 over the run.
    fn speeding_up_scale_error(early_s: f64, late_s: f64) -> f64 {
        let cfg = EkfConfig {
            delay_est: false,
            ..EkfConfig::default()
        };
        let mut f = Ekf::new(cfg, ORIGIN, 0.7);
        f.predict(0.0, 0.0, 0.0);
        let (accel, top, dt) = (1.5, 2.0, 0.05);
        let start = 1.0;
        // Distance and speed at time t.
        let motion = |t: f64| {
            let tm = (t - start).max(0.0);
            let t_top = top / accel;
            if tm < t_top {
                (0.5 * accel * tm * tm, accel * tm)
            } else {
                (0.5 * accel * t_top * t_top + top * (tm - t_top), top)
            }
        };
        let mut worst = 0.0f64;
        for k in 1..=160 {
            let t = k as f64 * dt;
            let (d, _) = motion(t);
            f.predict(t, d, d);
            if k % 4 == 0 {
                let te = t - late_s - early_s;
                let (n, v) = motion(te);
                let fix = GnssFix {
                    vel_ne_mps: Some((v, 0.0)),
                    speed_acc_mps: Some(0.01),
                    ..fix_at(te, n, 0.0, 0.01)
                };
                f.fuse_gnss(&fix).unwrap();
            }
            worst = worst.max((f.status().scale - 1.0).abs());
        }
        worst
    }

    #[test]
    fn a_fixs_velocity_is_compared_with_the_speed_at_its_epoch() {
        // Each tick's increment is its mean speed, the speed half a tick
        // from an epoch on a tick: compared with it, exact velocities
        // while speeding up are 4 cm/s off, and the scale learned a slip
        // the encoders do not have (9 % at most, measured).
        for late in [0.0, 0.1] {
            for early in [0.0, 0.001, 0.025] {
                let worst = speeding_up_scale_error(early, late);
                assert!(
                    worst < 0.005,
                    "epochs {early} s before a tick, fused {late} s late: the scale {worst} off"
                );
            }
        }
    }

    #[test]
    fn a_fixs_velocity_is_compared_at_its_epochs_heading() {
        // Epochs 1 ms before a tick are fused on the state of the tick
        // before, 49 ms earlier: 0.049 rad of turn at 1 rad/s. Compared
        // along that tick's heading, the exact velocities held the heading
        // 0.049 rad off (measured); along the epoch's, it is within 1e-6
        // rad, as with epochs on the ticks.
        let early = circle_heading_error(0.001);
        let on_tick = circle_heading_error(0.0);
        assert!(early < 0.005, "{early} rad (on the ticks: {on_tick} rad)");
        assert!(on_tick < 0.005, "{on_tick} rad");
    }

    #[test]
    fn delayed_fix_is_fused_at_its_epoch() {
        // Standing still at N = 0 until t = 1, then 2 m/s North. A fix of
        // N = 0 stamped t = 1 (true then) arrives at t = 1.5, when the rover
        // is 1 m on. Fused at its epoch it confirms the past; fused as if
        // current it would drag the estimate 1 m back.
        let mk = || {
            let mut f = Ekf::new(EkfConfig::default(), ORIGIN, 0.7);
            f.predict(0.0, 0.0, 0.0);
            let mut t = 0.0;
            let mut d = 0.0;
            for _ in 0..30 {
                t += 0.05;
                if t > 1.0 + 1e-9 {
                    d += 0.1;
                }
                f.predict(t, d, d);
            }
            (f, t, d)
        };
        let (mut f, t, d) = mk();
        assert!((t - 1.5).abs() < 1e-9 && (d - 1.0).abs() < 1e-9);
        f.fuse_gnss(&fix_at(1.0, 0.0, 0.0, 0.02)).unwrap();
        assert!(
            (f.filter_pose().0 - 1.0).abs() < 0.01,
            "{:?}",
            f.filter_pose()
        );
        let (mut g, ..) = mk();
        g.fuse_gnss(&fix_at(1.5, 0.0, 0.0, 0.02)).unwrap();
        assert!(g.filter_pose().0 < 0.05, "{:?}", g.filter_pose());
    }

    /// Stand 1 s, speed up to 2 m/s over 1 s, then weave (±0.3 rad/s every
    /// 5 s) for `secs`, with fixes every 0.1 s of a receiver `latency_s`
    /// late, stamped as if it were the assumed 120 ms. Returns the filter
    /// and the true (N, E) at the end.
    fn weave_with_late_fixes(latency_s: f64, estimate: bool, secs: f64) -> (Ekf, (f64, f64)) {
        let cfg = EkfConfig {
            delay_est: estimate,
            gnss_delay_assumed_s: 0.12,
            ..EkfConfig::default()
        };
        let track = 0.7;
        let mut f = Ekf::new(cfg, ORIGIN, track);
        let dt = 0.05;
        let (mut n, mut e, mut psi, mut left, mut right) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut in_flight: std::collections::VecDeque<(f64, GnssFix)> = Default::default();
        f.predict(0.0, 0.0, 0.0);
        for k in 1..=(secs / dt).round() as usize {
            let t = k as f64 * dt;
            let v = (t - 1.0).clamp(0.0, 1.0) * 2.0;
            let w = if t < 4.0 {
                0.0
            } else if ((t / 5.0) as i64) % 2 == 0 {
                0.3
            } else {
                -0.3
            };
            let ds = v * dt;
            let mid = psi - 0.5 * w * dt;
            n += ds * mid.cos();
            e += ds * mid.sin();
            psi -= w * dt;
            left += ds - 0.5 * w * dt * track;
            right += ds + 0.5 * w * dt * track;
            f.predict(t, left, right);
            if k % 2 == 0 {
                let mut fix = fix_at(t + latency_s - 0.12, n, e, 0.02);
                fix.vel_ne_mps = Some((v * psi.cos(), v * psi.sin()));
                fix.speed_acc_mps = Some(0.05);
                in_flight.push_back((t + latency_s, fix));
            }
            while in_flight
                .front()
                .is_some_and(|(arrive, _)| *arrive <= t + 1e-9)
            {
                if let Some((_, fix)) = in_flight.pop_front() {
                    let _ = f.fuse_gnss(&fix);
                }
            }
        }
        (f, (n, e))
    }

    #[test]
    fn learns_the_receivers_latency_from_speeding_up_and_turning() {
        // A 200 ms receiver taken for a 120 ms one: fused where the fixes
        // say, 80 ms at 2 m/s puts the estimate 0.16 m behind.
        let (f, truth) = weave_with_late_fixes(0.2, true, 30.0);
        let st = f.status();
        assert!((st.gnss_delay_s - 0.2).abs() < 0.005, "{st:?}");
        assert!(st.gnss_delay_sd_s < 0.005, "{st:?}");
        let (n, e, _) = f.filter_pose();
        let err = (n - truth.0).hypot(e - truth.1);
        assert!(err < 0.03, "{err}");
        // Told not to estimate it, the filter keeps the assumed latency and
        // its error.
        let (g, truth) = weave_with_late_fixes(0.2, false, 30.0);
        assert_eq!(g.status().gnss_delay_s, 0.12);
        let (n, e, _) = g.filter_pose();
        let err = (n - truth.0).hypot(e - truth.1);
        assert!(err > 0.1, "{err}");
        // Most of it is learned from the start alone, before the first turn.
        let (early, _) = weave_with_late_fixes(0.2, true, 4.0);
        assert!(
            (early.status().gnss_delay_s - 0.2).abs() < 0.02,
            "{:?}",
            early.status()
        );
        // A receiver as fast as assumed stays where it is.
        let (h, _) = weave_with_late_fixes(0.12, true, 30.0);
        assert!(
            (h.status().gnss_delay_s - 0.12).abs() < 0.005,
            "{:?}",
            h.status()
        );
    }

    #[test]
    fn absurd_fixes_are_refused() {
        let mut f = Ekf::new(EkfConfig::default(), ORIGIN, 0.7);
        f.predict(0.0, 0.0, 0.0);
        f.predict(0.05, 0.0, 0.0);
        let good = fix_at(0.05, 0.0, 0.0, 0.02);
        let mut nan = good;
        nan.position.lat_deg = f64::NAN;
        assert_eq!(f.fuse_gnss(&nan), Err(FixRejection::Invalid));
        let mut acc = good;
        acc.h_acc_m = Some(f64::INFINITY);
        assert_eq!(f.fuse_gnss(&acc), Err(FixRejection::Invalid));
        let mut fast = good;
        fast.vel_ne_mps = Some((f64::NAN, 0.0));
        assert_eq!(f.fuse_gnss(&fast), Err(FixRejection::Invalid));
        let far = fix_at(0.05, 500_000.0, 0.0, 0.02);
        assert_eq!(f.fuse_gnss(&far), Err(FixRejection::TooFar));
        let mut nofix = good;
        nofix.fix_type = FixType::NoFix;
        assert_eq!(f.fuse_gnss(&nofix), Err(FixRejection::NoPosition));
        let future = fix_at(10.0, 0.0, 0.0, 0.02);
        assert_eq!(f.fuse_gnss(&future), Err(FixRejection::OutOfTime));
        assert_eq!(f.status().rejected, 6);
        assert!(!f.usable());
        assert_eq!(f.filter_pose(), (0.0, 0.0, 0.0));
        assert!(f.fuse_gnss(&good).is_ok());
        assert!(f.usable());
    }

    #[test]
    fn output_takes_a_correction_in_smoothly() {
        // Start 0.5 m off: the filter jumps onto the fix, the output moves
        // by at most dt/τ of the remaining correction per tick.
        let mut f = Ekf::new(EkfConfig::default(), ORIGIN, 0.7);
        f.predict(0.0, 0.0, 0.0);
        f.fuse_gnss(&fix_at(0.0, 0.5, 0.0, 0.02)).unwrap();
        assert!((f.filter_pose().0 - 0.5).abs() < 0.01);
        assert!(f.output().0.abs() < 1e-9);
        let tc = EkfConfig::default().output_tc_s;
        let mut last = 0.0;
        for k in 1..=100 {
            f.predict(k as f64 * 0.05, 0.0, 0.0);
            let now = f.output().0;
            // dt/τ of what is left, and never more than the slew limit.
            let step = now - last;
            assert!(step <= (0.5 - last) * 0.05 / tc + 1e-9, "{k}: {step}");
            assert!(step <= OUTPUT_SLEW_MPS * 0.05 + 1e-9, "{k}: {step}");
            last = now;
        }
        assert!((last - f.filter_pose().0).abs() < 0.01);
    }

    #[test]
    fn learns_a_curvature_bias() {
        // Left wheel reads 0.5 % less: the odometry sees a slow left turn
        // while the rover drives straight North; GNSS says straight.
        let mut f = Ekf::new(EkfConfig::default(), ORIGIN, 0.7);
        f.predict(0.0, 0.0, 0.0);
        let mut truth = 0.0;
        for k in 1..=2400 {
            let t = k as f64 * 0.05;
            truth += 0.1;
            f.predict(t, truth * 0.995, truth);
            if k % 2 == 0 {
                f.fuse_gnss(&fix_at(t, truth, 0.0, 0.02)).unwrap();
            }
        }
        // Reported ccw turn per metre: (1 − 0.995)/0.7 ≈ 0.00716 rad/m, so
        // the bias is its opposite.
        let c = f.status().curvature_bias_rad_per_m;
        assert!((c + 0.005 / 0.7 / (1.0 - 0.0025)).abs() < 0.0005, "{c}");
        assert!(f.filter_pose().2.abs() < 0.01);
    }

    /// At a standstill the gyro's reading is its bias: learned to a few
    /// hundredths of a milliradian a second in ten seconds, with nothing
    /// else moved.
    #[test]
    fn standstill_teaches_the_gyro_bias() {
        let mut f = Ekf::new(EkfConfig::default(), ORIGIN, 0.7);
        let bias = 0.008;
        f.predict_with_gyro(0.0, 0.0, 0.0, Some(bias));
        for k in 1..=200 {
            f.predict_with_gyro(k as f64 * 0.05, 0.0, 0.0, Some(bias));
        }
        assert!(
            (f.gyro_bias_rps() - bias).abs() < 5e-5,
            "{}",
            f.gyro_bias_rps()
        );
        // EK_GYR_NSE 0.001 rad/√s over 10 s: 1σ 0.001/√10.
        assert!(
            (f.variances()[IB].sqrt() - 3.16e-4).abs() < 1e-5,
            "{:?}",
            f.variances()
        );
        let (_, _, yaw) = f.filter_pose();
        assert!(yaw.abs() < 1e-9, "standing still does not turn: {yaw}");
        // A standstill reading far off the bias (the rover turned by hand)
        // teaches nothing.
        let before = f.gyro_bias_rps();
        f.predict_with_gyro(10.05, 0.0, 0.0, Some(0.5));
        assert_eq!(f.gyro_bias_rps(), before);
    }

    /// A quarter circle on wheels that under-read the turn by 10 % (the
    /// slipping ground), without fixes: on the wheels the heading is off
    /// by a tenth of the turn (0.157 rad); on a gyro whose bias is known,
    /// by the gyro's noise only.
    #[test]
    fn in_a_turn_the_gyro_keeps_the_heading_the_wheels_lose() {
        let run = |gyro: bool| {
            let mut f = Ekf::new(EkfConfig::default(), ORIGIN, 0.7);
            let (dt, v, w) = (0.05, 1.0, 0.2);
            let (mut l, mut r) = (0.0, 0.0);
            let mut t = 0.0;
            f.predict_with_gyro(t, l, r, gyro.then_some(0.0));
            // Turn left by about π/2: ω = 0.2 rad/s for 157 ticks.
            let ticks = 157;
            for _ in 0..ticks {
                t += dt;
                let dtheta = 0.9 * w * dt;
                l += v * dt - 0.5 * 0.7 * dtheta;
                r += v * dt + 0.5 * 0.7 * dtheta;
                f.predict_with_gyro(t, l, r, gyro.then_some(w));
            }
            // Heading clockwise from North: a left turn is negative.
            let (_, _, yaw) = f.filter_pose();
            (yaw + ticks as f64 * w * dt).abs()
        };
        let wheels = run(false);
        let gyro = run(true);
        assert!((wheels - 0.157).abs() < 0.01, "{wheels}");
        assert!(gyro < 1e-6, "{gyro}");
    }
}
