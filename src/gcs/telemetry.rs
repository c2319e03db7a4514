//! Builders for the telemetry messages, converting the vehicle's SI state
//! into MAVLink's units (1e7 degrees, millimetres, centidegrees, PWM µs).

use super::mav::*;
use crate::vehicle::{Mode, Snapshot};

fn time_boot_ms(s: &Snapshot) -> u32 {
    (s.time_s * 1000.0).max(0.0) as u32
}

fn deg_e7(deg: f64) -> i32 {
    (deg * 1e7).round().clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

fn heading_deg(yaw_rad: f64) -> f64 {
    yaw_rad.to_degrees().rem_euclid(360.0)
}

pub fn base_mode(mode: Mode, armed: bool) -> MavModeFlag {
    let mut f = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    match mode {
        Mode::Manual => f |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
        Mode::Steering => {
            f |= MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
        }
        Mode::Hold => f |= MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED,
        Mode::Auto => {
            f |= MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
        }
        Mode::Rtl | Mode::Guided | Mode::Loiter | Mode::SmartRtl => {
            f |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
        }
    }
    if armed {
        f |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    f
}

pub fn heartbeat(s: &Snapshot, status: MavState) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: s.mode.custom_mode(),
        mavtype: MavType::MAV_TYPE_GROUND_ROVER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        base_mode: base_mode(s.mode, s.armed),
        system_status: status,
        mavlink_version: 3,
    })
}

pub fn global_position_int(s: &Snapshot) -> MavMessage {
    let (vn, ve) = (s.speed_mps * s.yaw_rad.cos(), s.speed_mps * s.yaw_rad.sin());
    let rel = 0.0;
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: time_boot_ms(s),
        lat: deg_e7(s.position.lat_deg),
        lon: deg_e7(s.position.lon_deg),
        alt: (s.position.alt_m * 1000.0) as i32,
        relative_alt: rel as i32,
        vx: (vn * 100.0).round().clamp(-32767.0, 32767.0) as i16,
        vy: (ve * 100.0).round().clamp(-32767.0, 32767.0) as i16,
        vz: 0,
        hdg: ((heading_deg(s.yaw_rad) * 100.0).round() as u32 % 36000) as u16,
    })
}

pub fn local_position_ned(s: &Snapshot) -> MavMessage {
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: time_boot_ms(s),
        x: s.north_m as f32,
        y: s.east_m as f32,
        z: 0.0,
        vx: (s.speed_mps * s.yaw_rad.cos()) as f32,
        vy: (s.speed_mps * s.yaw_rad.sin()) as f32,
        vz: 0.0,
    })
}

pub fn attitude(s: &Snapshot) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: time_boot_ms(s),
        roll: 0.0,
        pitch: 0.0,
        yaw: s.yaw_rad as f32,
        rollspeed: 0.0,
        pitchspeed: 0.0,
        // NED z points down: a counter-clockwise turn is a negative yaw rate.
        yawspeed: (-s.yaw_rate_ccw_rps) as f32,
    })
}

pub fn vfr_hud(s: &Snapshot) -> MavMessage {
    MavMessage::VFR_HUD(VFR_HUD_DATA {
        airspeed: s.speed_mps as f32,
        groundspeed: s.speed_mps.abs() as f32,
        alt: s.position.alt_m as f32,
        climb: 0.0,
        heading: heading_deg(s.yaw_rad).round() as i16 % 360,
        throttle: (s.output.actuation.duty.abs() * 100.0).round().min(100.0) as u16,
    })
}

/// Steering on servo 1 (PWM above 1500 steers right, as ArduPilot Rover),
/// throttle on servo 3 (1500 stopped, 2000 full forward).
pub fn servo_output_raw(s: &Snapshot) -> MavMessage {
    let a = s.output.actuation;
    let pwm = |v: f64| (1500.0 + 500.0 * v.clamp(-1.0, 1.0)).round() as u16;
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec: ((s.time_s * 1e6) as u64 & 0xFFFF_FFFF) as u32,
        servo1_raw: pwm(-a.steer_cmd),
        servo3_raw: pwm(a.duty),
        ..Default::default()
    })
}

pub fn wheel_distance(s: &Snapshot) -> MavMessage {
    let mut distance = [0.0f64; 16];
    distance[0] = s.left_distance_m;
    distance[1] = s.right_distance_m;
    MavMessage::WHEEL_DISTANCE(WHEEL_DISTANCE_DATA {
        time_usec: (s.time_s * 1e6) as u64,
        distance,
        count: 2,
    })
}

pub fn home_position(s: &Snapshot) -> Option<MavMessage> {
    let h = s.home?;
    let (n, e) = s.origin.ne_to(&h);
    Some(MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: deg_e7(h.lat_deg),
        longitude: deg_e7(h.lon_deg),
        altitude: (h.alt_m * 1000.0) as i32,
        x: n as f32,
        y: e as f32,
        z: 0.0,
        q: [1.0, 0.0, 0.0, 0.0],
        time_usec: (s.time_s * 1e6) as u64,
        ..Default::default()
    }))
}

pub fn system_time(s: &Snapshot, unix_epoch_us: u64) -> MavMessage {
    MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: unix_epoch_us + (s.time_s * 1e6) as u64,
        time_boot_ms: time_boot_ms(s),
    })
}

pub fn battery_status(s: &Snapshot) -> MavMessage {
    let mut voltages = [u16::MAX; 10];
    if let Some(v) = s.board.bus_voltage_v {
        voltages[0] = (v * 1000.0).round().clamp(0.0, 65534.0) as u16;
    }
    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        current_consumed: -1,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: -1,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LION,
        battery_remaining: -1,
        ..Default::default()
    })
}

/// GPS_RAW_INT with the odometry position: ground stations wait for a fix
/// before they offer missions, and the position here is as good as a fix.
pub fn gps_raw_int(s: &Snapshot) -> MavMessage {
    if let Some(f) = &s.gnss {
        return gps_raw_from_fix(f);
    }
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: (s.time_s * 1e6) as u64,
        lat: deg_e7(s.position.lat_deg),
        lon: deg_e7(s.position.lon_deg),
        alt: (s.position.alt_m * 1000.0) as i32,
        eph: 100,
        epv: 100,
        vel: (s.speed_mps.abs() * 100.0) as u16,
        cog: ((heading_deg(s.yaw_rad) * 100.0).round() as u32 % 36000) as u16,
        fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
        satellites_visible: 10,
        ..Default::default()
    })
}

/// GPS_RAW_INT from the receiver's own solution (fix type, satellites,
/// accuracy), as ArduPilot sends it.
fn gps_raw_from_fix(f: &crate::interfaces::GnssFix) -> MavMessage {
    use crate::interfaces::FixType;
    let fix_type = match f.fix_type {
        FixType::NoGps => GpsFixType::GPS_FIX_TYPE_NO_GPS,
        FixType::NoFix => GpsFixType::GPS_FIX_TYPE_NO_FIX,
        FixType::Fix2d => GpsFixType::GPS_FIX_TYPE_2D_FIX,
        FixType::Fix3d => GpsFixType::GPS_FIX_TYPE_3D_FIX,
        FixType::Dgps => GpsFixType::GPS_FIX_TYPE_DGPS,
        FixType::RtkFloat => GpsFixType::GPS_FIX_TYPE_RTK_FLOAT,
        FixType::RtkFixed => GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
    };
    let valid = f.fix_type.has_position() && f.position.is_valid();
    // Dilutions in hundredths, UINT16_MAX when unknown.
    let dop = |v: Option<f64>| {
        v.filter(|x| x.is_finite() && *x >= 0.0)
            .map(|x| (x * 100.0).round().min(65534.0) as u16)
            .unwrap_or(u16::MAX)
    };
    let (vel, cog) = match f.vel_ne_mps.filter(|(n, e)| n.is_finite() && e.is_finite()) {
        Some((n, e)) => (
            (n.hypot(e) * 100.0).round().min(65534.0) as u16,
            ((e.atan2(n).to_degrees().rem_euclid(360.0) * 100.0).round() as u32 % 36000) as u16,
        ),
        None => (u16::MAX, u16::MAX),
    };
    let mm = |v: Option<f64>| {
        v.filter(|x| x.is_finite() && *x >= 0.0)
            .map(|x| (x * 1000.0).round().min(4.0e9) as u32)
            .unwrap_or(0)
    };
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: (f.time_s.max(0.0) * 1e6) as u64,
        lat: if valid { deg_e7(f.position.lat_deg) } else { 0 },
        lon: if valid { deg_e7(f.position.lon_deg) } else { 0 },
        alt: if valid {
            (f.position.alt_m * 1000.0) as i32
        } else {
            0
        },
        eph: dop(f.hdop),
        epv: u16::MAX,
        vel,
        cog,
        fix_type,
        satellites_visible: f.satellites,
        h_acc: mm(f.h_acc_m),
        v_acc: mm(f.v_acc_m),
        vel_acc: mm(f.speed_acc_mps),
        ..Default::default()
    })
}

/// GPS_RTK (#127) while the receiver reports a correction age: GPS_RAW_INT
/// has no field for it, so the age of the RTK/DGPS corrections travels
/// here, as `time_usec` of GPS_RAW_INT (the fix) less
/// `time_last_baseline_ms` (when the corrections it used were current),
/// both on the vehicle's boot clock. No baseline is reported (the rover has
/// no moving base), so the baseline fields are zero and `accuracy` is the
/// fix's horizontal accuracy (mm). Without a correction age, nothing is
/// sent.
pub fn gps_rtk(s: &Snapshot) -> Option<MavMessage> {
    let f = s.gnss.as_ref()?;
    let age_s = f.correction_age_s.filter(|a| a.is_finite() && *a >= 0.0)?;
    if !f.time_s.is_finite() {
        return None;
    }
    let corrections_ms = ((f.time_s - age_s).max(0.0) * 1000.0)
        .round()
        .min(u32::MAX as f64);
    Some(MavMessage::GPS_RTK(GPS_RTK_DATA {
        time_last_baseline_ms: corrections_ms as u32,
        nsats: f.satellites,
        accuracy: f
            .h_acc_m
            .filter(|a| a.is_finite() && *a >= 0.0)
            .map_or(0, |a| (a * 1000.0).round().min(4.0e9) as u32),
        baseline_coords_type: RtkBaselineCoordinateSystem::RTK_BASELINE_COORDINATE_SYSTEM_NED,
        ..Default::default()
    }))
}

/// EKF_STATUS_REPORT as ArduPilot sends it: flags for what the estimate can
/// be used for, and the innovation test ratios (0.5 is a warning, 1 the
/// gate) in the variance fields, which ground stations draw as bars.
pub fn ekf_status_report(h: &crate::estimation::EstimateHealth) -> MavMessage {
    use crate::estimation::PositionSource;
    use EkfStatusFlags as F;
    // The rover is on the ground: attitude is level, vertical speed zero,
    // and heading comes from the same estimate as the position.
    let mut flags = F::EKF_ATTITUDE | F::EKF_VELOCITY_VERT | F::EKF_POS_VERT_ABS;
    match h.source {
        PositionSource::Odometry => {
            // Dead reckoning from home: relative position, never absolute.
            flags |= F::EKF_VELOCITY_HORIZ | F::EKF_POS_HORIZ_REL | F::EKF_PRED_POS_HORIZ_REL;
        }
        PositionSource::Fused if !h.aligned => {
            flags = F::EKF_UNINITIALIZED | F::EKF_ATTITUDE;
        }
        PositionSource::Fused => {
            flags |= F::EKF_VELOCITY_HORIZ | F::EKF_POS_HORIZ_REL | F::EKF_PRED_POS_HORIZ_REL;
            if h.usable {
                flags |= F::EKF_POS_HORIZ_ABS | F::EKF_PRED_POS_HORIZ_ABS;
            } else {
                flags |= F::EKF_CONST_POS_MODE;
            }
            if h.glitching {
                flags |= F::EKF_GPS_GLITCHING;
            }
        }
    }
    let ratio = |r: f64| {
        if r.is_finite() {
            r.clamp(0.0, 100.0) as f32
        } else {
            0.0
        }
    };
    MavMessage::EKF_STATUS_REPORT(EKF_STATUS_REPORT_DATA {
        velocity_variance: ratio(h.vel_test_ratio),
        pos_horiz_variance: ratio(h.pos_test_ratio),
        pos_vert_variance: 0.0,
        compass_variance: 0.0,
        terrain_alt_variance: 0.0,
        flags,
        airspeed_variance: 0.0,
    })
}

/// PID_TUNING for the three loops. Axis ids: velocity → ACCZ (ArduPilot
/// Rover reports its speed controller there), steering angle → STEER,
/// curvature → YAW.
pub fn pid_tuning(s: &Snapshot) -> [MavMessage; 3] {
    let o = &s.output;
    let mk = |axis, desired: f64, achieved: f64, t: &crate::control::pid::PidTerms| {
        MavMessage::PID_TUNING(PID_TUNING_DATA {
            desired: desired as f32,
            achieved: achieved as f32,
            FF: t.ff as f32,
            P: t.p as f32,
            I: t.i as f32,
            D: t.d as f32,
            axis,
            ..Default::default()
        })
    };
    [
        mk(
            PidTuningAxis::PID_TUNING_ACCZ,
            o.velocity.speed_ref_mps,
            s.speed_mps,
            &o.velocity.terms,
        ),
        mk(
            PidTuningAxis::PID_TUNING_STEER,
            o.steering.steer_ref_rad,
            s.steer_rad,
            &o.steering.terms,
        ),
        mk(
            PidTuningAxis::PID_TUNING_YAW,
            o.curvature.curvature_ref_1pm,
            o.curvature.curvature_model_1pm - o.curvature.terms.error,
            &o.curvature.terms,
        ),
    ]
}

/// NAV_CONTROLLER_OUTPUT from the path follower (bearings in degrees clockwise from North).
pub fn nav_controller_output(n: &crate::navigation::follower::NavOutput) -> MavMessage {
    let deg = |b: f64| {
        let b = b.rem_euclid(360.0);
        (if b > 180.0 { b - 360.0 } else { b }).round() as i16
    };
    MavMessage::NAV_CONTROLLER_OUTPUT(NAV_CONTROLLER_OUTPUT_DATA {
        nav_roll: 0.0,
        nav_pitch: 0.0,
        alt_error: 0.0,
        aspd_error: 0.0,
        xtrack_error: if n.xtrack_m.is_finite() {
            n.xtrack_m as f32
        } else {
            0.0
        },
        nav_bearing: if n.nav_bearing_deg.is_finite() {
            deg(n.nav_bearing_deg)
        } else {
            0
        },
        target_bearing: if n.target_bearing_deg.is_finite() {
            deg(n.target_bearing_deg)
        } else {
            0
        },
        wp_dist: if n.dist_to_wp_m.is_finite() {
            n.dist_to_wp_m.clamp(0.0, 65535.0) as u16
        } else {
            0
        },
    })
}

/// SIMSTATE (ardupilotmega #164): the simulator's truth, as ArduPilot's SITL
/// sends it.
pub fn simstate(t: &crate::interfaces::GroundTruth) -> MavMessage {
    MavMessage::SIMSTATE(SIMSTATE_DATA {
        yaw: t.yaw_rad as f32,
        zgyro: t.yaw_rate_cw_rps as f32,
        lat: deg_e7(t.position.lat_deg),
        lng: deg_e7(t.position.lon_deg),
        ..Default::default()
    })
}

/// SIM_STATE (#108): the simulator's truth in the common dialect.
pub fn sim_state(t: &crate::interfaces::GroundTruth) -> MavMessage {
    let (s, c) = (0.5 * t.yaw_rad).sin_cos();
    let (vn, ve) = (t.speed_mps * t.yaw_rad.cos(), t.speed_mps * t.yaw_rad.sin());
    MavMessage::SIM_STATE(SIM_STATE_DATA {
        q1: c as f32,
        q4: s as f32,
        yaw: t.yaw_rad as f32,
        zgyro: t.yaw_rate_cw_rps as f32,
        lat: t.position.lat_deg as f32,
        lon: t.position.lon_deg as f32,
        alt: t.position.alt_m as f32,
        vn: vn as f32,
        ve: ve as f32,
        lat_int: deg_e7(t.position.lat_deg),
        lon_int: deg_e7(t.position.lon_deg),
        ..Default::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::interfaces::{FixType, GnssFix};
    use crate::navigation::geo::GeoPoint;

    #[test]
    fn ekf_status_report_flags_follow_the_estimate() {
        use crate::estimation::{EstimateHealth, PositionSource};
        use EkfStatusFlags as F;
        let flags = |h: &EstimateHealth| match ekf_status_report(h) {
            MavMessage::EKF_STATUS_REPORT(m) => m,
            _ => panic!("not EKF_STATUS_REPORT"),
        };
        let odo = flags(&EstimateHealth::odometry());
        assert!(odo.flags.contains(F::EKF_POS_HORIZ_REL));
        assert!(!odo.flags.contains(F::EKF_POS_HORIZ_ABS));
        let good = EstimateHealth {
            source: PositionSource::Fused,
            aligned: true,
            usable: true,
            glitching: false,
            pos_test_ratio: 0.3,
            vel_test_ratio: 0.2,
            pos_sd_m: 0.02,
        };
        let m = flags(&good);
        assert!(m
            .flags
            .contains(F::EKF_POS_HORIZ_ABS | F::EKF_PRED_POS_HORIZ_ABS));
        assert!(!m.flags.contains(F::EKF_GPS_GLITCHING));
        assert!((m.pos_horiz_variance - 0.3).abs() < 1e-6);
        let glitch = flags(&EstimateHealth {
            glitching: true,
            pos_test_ratio: 4.0,
            ..good
        });
        assert!(glitch.flags.contains(F::EKF_GPS_GLITCHING));
        assert!((glitch.pos_horiz_variance - 4.0).abs() < 1e-6);
        let lost = flags(&EstimateHealth {
            usable: false,
            ..good
        });
        assert!(!lost.flags.contains(F::EKF_POS_HORIZ_ABS));
        assert!(lost.flags.contains(F::EKF_CONST_POS_MODE));
        let unaligned = flags(&EstimateHealth {
            aligned: false,
            usable: false,
            ..good
        });
        assert!(unaligned.flags.contains(F::EKF_UNINITIALIZED));
        assert!(!unaligned.flags.contains(F::EKF_POS_HORIZ_REL));
    }

    /// Issue 17: the correction age reaches the ground station (fix time
    /// less the time of the corrections), and only while there is one.
    #[test]
    fn gps_rtk_carries_the_correction_age() {
        let fix = GnssFix {
            time_s: 12.5,
            fix_type: FixType::RtkFixed,
            position: GeoPoint::new(45.5, 7.25, 300.0),
            h_acc_m: Some(0.014),
            satellites: 18,
            correction_age_s: Some(1.2),
            ..GnssFix::default()
        };
        let mut s = crate::vehicle::Autopilot::new(
            crate::params::ParamStore::new(),
            GeoPoint::new(45.5, 7.25, 300.0),
            0.0,
        )
        .snapshot();
        s.gnss = Some(fix);
        let Some(MavMessage::GPS_RTK(m)) = gps_rtk(&s) else {
            panic!("no GPS_RTK with a correction age");
        };
        assert_eq!(m.time_last_baseline_ms, 11_300);
        assert_eq!((m.nsats, m.accuracy), (18, 14));
        let MavMessage::GPS_RAW_INT(raw) = gps_raw_from_fix(&fix) else {
            panic!("not GPS_RAW_INT");
        };
        let age_ms = raw.time_usec / 1000 - m.time_last_baseline_ms as u64;
        assert_eq!(age_ms, 1_200);
        // A 3D fix without corrections sends nothing.
        s.gnss = Some(GnssFix {
            correction_age_s: None,
            fix_type: FixType::Fix3d,
            ..fix
        });
        assert!(gps_rtk(&s).is_none());
        s.gnss = None;
        assert!(gps_rtk(&s).is_none());
    }

    #[test]
    fn gps_raw_int_reports_the_receiver_not_the_odometry() {
        let fix = GnssFix {
            time_s: 12.5,
            fix_type: FixType::RtkFixed,
            position: GeoPoint::new(45.5, 7.25, 300.0),
            vel_ne_mps: Some((0.0, 2.0)),
            h_acc_m: Some(0.02),
            hdop: Some(0.8),
            satellites: 18,
            ..GnssFix::default()
        };
        let MavMessage::GPS_RAW_INT(m) = gps_raw_from_fix(&fix) else {
            panic!("not GPS_RAW_INT");
        };
        assert_eq!(m.fix_type, GpsFixType::GPS_FIX_TYPE_RTK_FIXED);
        assert_eq!((m.lat, m.lon, m.alt), (455_000_000, 72_500_000, 300_000));
        assert_eq!((m.satellites_visible, m.eph, m.h_acc), (18, 80, 20));
        // 2 m/s due East.
        assert_eq!((m.vel, m.cog), (200, 9000));
        assert_eq!(m.time_usec, 12_500_000);
        let mut none = fix;
        none.fix_type = FixType::NoFix;
        none.position.lat_deg = f64::NAN;
        let MavMessage::GPS_RAW_INT(m) = gps_raw_from_fix(&none) else {
            panic!("not GPS_RAW_INT");
        };
        assert_eq!(
            (m.fix_type, m.lat, m.lon),
            (GpsFixType::GPS_FIX_TYPE_NO_FIX, 0, 0)
        );
    }
}
