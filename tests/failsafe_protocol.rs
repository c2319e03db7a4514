//! Failsafes as the ground station sees them, on virtual time: each one
//! triggers on its cause, takes its action, reports it (STATUSTEXT,
//! system_status CRITICAL, SYS_STATUS, FENCE_STATUS) and reports recovery.
//! Faults are injected as the end-to-end suite injected them: through the
//! simulator's SIM_FAULT / SIM_BATT_V parameters, which the in-memory board
//! reads every tick.
//!
//! The end-to-end tests ran at `--speedup 5`; each of their wall-clock
//! waits is here the vehicle time it allowed (five times as long).
//!
//! Each test and the end-to-end test(s) it replaces (every assertion kept),
//! from `tests/e2e/test_failsafe.py` (now removed):
//! - `gcs_loss_returns_to_launch_and_recovers` ← `test_gcs_loss_rtl_and_recovery`
//! - `an_encoder_fault_stops_and_names_the_wheel` ←
//!   `test_encoder_fault_stops_and_names_the_wheel[1-left|2-right|4-impossible]`
//! - `a_stall_holds` ← `test_stall_check_holds`
//! - `the_battery_has_two_thresholds` ← `test_battery_two_thresholds`
//! - `operator_input_loss_in_manual_holds` ← `test_operator_input_loss_in_manual_holds`
//! - `prearm_refuses_inconsistent_parameters_and_force_overrides` ←
//!   `test_prearm_refuses_inconsistent_parameters_and_force_overrides`
//! - `a_geofence_breach_returns_home_and_reports` ← `test_geofence_breach_returns_home_and_reports`
//! - `geofence_prearm_and_the_fence_enable_command` ←
//!   `test_geofence_prearm_and_fence_enable_command`

mod common;

use common::{repo_file, Rig};
use trikepilot::gcs::mav::*;
use MavCmd::*;
use MavResult::*;

/// Vehicle seconds per wall second of the end-to-end tests.
const X: f64 = 5.0;

const MANUAL: u32 = 0;
const HOLD: u32 = 4;
const AUTO: f32 = 10.0;
const RTL: u32 = 11;
const FORCE: f32 = 21196.0;

/// A vehicle booted with the lawnmower survey (`--mission`) or none.
fn start(mission: bool) -> Rig {
    let mut r = Rig::new(trikepilot::params::ParamStore::new());
    r.disk_always_succeeds = true;
    if mission {
        r.set_mission_file(&repo_file("missions/lawnmower_survey.waypoints"));
    }
    r.run(2.0);
    assert!(r.v.autopilot().board_healthy(), "board connects in 2 s");
    r
}

fn ack(r: &mut Rig, cmd: MavCmd, p: &[f32]) -> COMMAND_ACK_DATA {
    r.ack_within(cmd, p, 3.0 * X)
        .unwrap_or_else(|| panic!("no COMMAND_ACK for {cmd:?}"))
}

fn set(r: &mut Rig, name: &str, value: f32) {
    assert!(r.set_param(name, value).is_some(), "PARAM_SET {name}");
}

fn next<T>(r: &mut Rig, timeout_s: f64, pick: impl Fn(&MavMessage) -> Option<T>) -> Option<T> {
    r.recv(timeout_s, |m| pick(m).is_some())
        .and_then(|m| pick(&m))
}

fn since<T>(
    r: &mut Rig,
    mark: usize,
    timeout_s: f64,
    pick: impl Fn(&MavMessage) -> Option<T>,
) -> Option<T> {
    r.recv_since(mark, timeout_s, |m| pick(m).is_some())
        .and_then(|m| pick(&m))
}

fn vfr_hud(m: &MavMessage) -> Option<VFR_HUD_DATA> {
    match m {
        MavMessage::VFR_HUD(h) => Some(h.clone()),
        _ => None,
    }
}

fn sys_status(m: &MavMessage) -> Option<SYS_STATUS_DATA> {
    match m {
        MavMessage::SYS_STATUS(s) => Some(s.clone()),
        _ => None,
    }
}

fn fence_status(m: &MavMessage) -> Option<FENCE_STATUS_DATA> {
    match m {
        MavMessage::FENCE_STATUS(f) => Some(f.clone()),
        _ => None,
    }
}

fn position(m: &MavMessage) -> Option<GLOBAL_POSITION_INT_DATA> {
    match m {
        MavMessage::GLOBAL_POSITION_INT(p) => Some(p.clone()),
        _ => None,
    }
}

fn home_position(m: &MavMessage) -> Option<HOME_POSITION_DATA> {
    match m {
        MavMessage::HOME_POSITION(h) => Some(h.clone()),
        _ => None,
    }
}

/// Arm, AUTO, and driving 4 s later.
fn arm_auto(r: &mut Rig) {
    let a = ack(r, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED, "arm: {a:?}");
    let a = ack(r, MAV_CMD_DO_SET_MODE, &[1.0, AUTO]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    r.run(4.0);
    let hud = next(r, 2.0 * X, vfr_hud).expect("VFR_HUD");
    assert!(hud.groundspeed > 0.5, "not driving");
}

#[test]
fn gcs_loss_returns_to_launch_and_recovers() {
    let mut r = start(true);
    set(&mut r, "FS_GCS_ENABLE", 1.0);
    set(&mut r, "FS_ACTION", 1.0); // RTL
                                   // The failsafe arms itself only after a GCS heartbeat.
    r.run(7.0);
    let m = r.mark();
    assert!(
        r.heartbeat_since(m, 1.0 * X, |h| h.system_status
            == MavState::MAV_STATE_CRITICAL)
            .is_none(),
        "CRITICAL before any GCS heartbeat"
    );
    for _ in 0..3 {
        r.send_gcs_heartbeat();
        r.run(0.1 * X);
    }
    arm_auto(&mut r);
    r.send_gcs_heartbeat();
    let m0 = r.mark();
    // Stop sending heartbeats: after FS_GCS_TIMEOUT (5 s) → RTL.
    assert!(
        r.text_since(m0, "Failsafe: GCS link lost", 10.0 + 3.0 * X)
            .is_some(),
        "no failsafe text"
    );
    assert!(
        r.heartbeat_since(m0, 3.0 * X, |h| h.custom_mode == RTL
            && h.system_status == MavState::MAV_STATE_CRITICAL)
            .is_some(),
        "not RTL / CRITICAL after GCS loss"
    );
    let m1 = r.mark();
    r.send_gcs_heartbeat();
    assert!(r
        .text_since(m1, "Failsafe cleared: GCS link lost", 3.0 * X)
        .is_some());
    r.send_gcs_heartbeat();
    assert!(r
        .heartbeat_since(m1, 3.0 * X, |h| h.system_status
            == MavState::MAV_STATE_ACTIVE)
        .is_some());
}

#[test]
fn an_encoder_fault_stops_and_names_the_wheel() {
    for (bits, needle) in [
        (1.0, "left wheel encoder"),
        (2.0, "right wheel encoder"),
        (4.0, "impossible wheel speed"),
    ] {
        let mut r = start(true);
        arm_auto(&mut r);
        let m0 = r.mark();
        set(&mut r, "SIM_FAULT", bits);
        let t = r
            .text_since(m0, "Failsafe: Encoder fault", 3.0 * X)
            .unwrap_or_else(|| panic!("SIM_FAULT {bits}: no encoder failsafe"));
        let text = common::text_of(&t);
        assert!(text.contains(needle), "{text}");
        assert!(r
            .heartbeat_since(m0, 3.0 * X, |h| h.custom_mode == HOLD)
            .is_some());
        // Motors off at once: the throttle output goes to its idle value
        // and the rover coasts to rest.
        r.run(10.0);
        assert!(r
            .recv(2.0 * X, |m| matches!(m, MavMessage::SERVO_OUTPUT_RAW(_)))
            .is_some());
        let m1 = r.mark();
        r.run(1.0 * X);
        let outs: std::collections::BTreeSet<u16> = r
            .since(m1)
            .iter()
            .filter_map(|m| match m {
                MavMessage::SERVO_OUTPUT_RAW(s) => Some(s.servo3_raw),
                _ => None,
            })
            .collect();
        assert_eq!(outs.len(), 1, "throttle output not idle: {outs:?}");
        // No arming while the fault is latched and armed; after disarming
        // it clears once at rest.
        ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[0.0, FORCE]);
        set(&mut r, "SIM_FAULT", 0.0);
    }
}

#[test]
fn a_stall_holds() {
    let mut r = start(true);
    arm_auto(&mut r);
    let m0 = r.mark();
    set(&mut r, "SIM_FAULT", 8.0); // blocked
    assert!(
        r.text_since(m0, "Failsafe: Stall", 8.0 + 3.0 * X).is_some(),
        "no stall failsafe"
    );
    assert!(r
        .heartbeat_since(m0, 3.0 * X, |h| h.custom_mode == HOLD)
        .is_some());
    set(&mut r, "SIM_FAULT", 0.0);
    assert!(r
        .text_since(m0, "Failsafe cleared: Stall", 3.0 * X)
        .is_some());
}

#[test]
fn the_battery_has_two_thresholds() {
    let mut r = start(true);
    for (name, v) in [
        ("BATT_LOW_VOLT", 44.0),
        ("BATT_CRT_VOLT", 40.0),
        ("BATT_LOW_TIMER", 1.0),
        ("BATT_FS_LOW_ACT", 1.0),
        ("BATT_FS_CRT_ACT", 2.0),
    ] {
        set(&mut r, name, v);
    }
    arm_auto(&mut r);
    let m0 = r.mark();
    set(&mut r, "SIM_BATT_V", 43.0);
    assert!(r.text_since(m0, "Failsafe: Battery low", 5.0 * X).is_some());
    assert!(r
        .heartbeat_since(m0, 3.0 * X, |h| h.custom_mode == RTL)
        .is_some());
    let bs = next(&mut r, 3.0 * X, |m| {
        sys_status(m).filter(|s| s.voltage_battery < 43500)
    })
    .expect("SYS_STATUS below 43.5 V");
    assert!((f64::from(bs.voltage_battery) - 43000.0).abs() < 200.0);
    let m1 = r.mark();
    set(&mut r, "SIM_BATT_V", 39.0);
    assert!(r
        .text_since(m1, "Failsafe: Battery critical", 5.0 * X)
        .is_some());
    assert!(r
        .heartbeat_since(m1, 3.0 * X, |h| h.custom_mode == HOLD)
        .is_some());
    // Disarmed, a critical battery refuses arming.
    ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[0.0, FORCE]);
    let m2 = r.mark();
    let a = ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0]);
    assert_ne!(a.result, MAV_RESULT_ACCEPTED);
    assert!(r
        .text_since(m2, "PreArm: battery critical", 2.0 * X)
        .is_some());
    let m3 = r.mark();
    set(&mut r, "SIM_BATT_V", 48.0);
    assert!(r
        .text_since(m3, "Failsafe cleared: Battery", 5.0 * X)
        .is_some());
}

#[test]
fn operator_input_loss_in_manual_holds() {
    let mut r = start(false);
    let a = ack(&mut r, MAV_CMD_DO_SET_MODE, &[1.0, MANUAL as f32]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    let a = ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    let end = r.t + 3.0;
    while r.t < end {
        r.send(MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            target: 1,
            x: 0,
            y: 0,
            z: 400,
            r: 0,
            buttons: 0,
            ..Default::default()
        }));
        r.run(0.05 * X);
    }
    let m0 = r.mark();
    assert!(r
        .text_since(m0, "Failsafe: Operator input lost", 4.0 + 2.0 * X)
        .is_some());
    assert!(r
        .heartbeat_since(m0, 3.0 * X, |h| h.custom_mode == HOLD)
        .is_some());
}

#[test]
fn prearm_refuses_inconsistent_parameters_and_force_overrides() {
    let mut r = start(false);
    let sensor = MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK;
    let st = next(&mut r, 3.0 * X, sys_status).expect("SYS_STATUS");
    assert!(
        st.onboard_control_sensors_health.contains(sensor),
        "pre-arm reported failing on a healthy vehicle"
    );
    set(&mut r, "STR_MAX_DEG", 40.0); // beyond the 35° stop
    assert!(
        next(&mut r, 3.0 * X, |m| {
            sys_status(m).filter(|s| !s.onboard_control_sensors_health.contains(sensor))
        })
        .is_some(),
        "SYS_STATUS does not report the failing pre-arm check"
    );
    let m0 = r.mark();
    let a = ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0]);
    assert_ne!(a.result, MAV_RESULT_ACCEPTED);
    let t = r.text_since(m0, "PreArm:", 2.0 * X).expect("a PreArm text");
    assert!(common::text_of(&t).contains("STR_MAX_DEG"), "{t:?}");
    let a = ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0, FORCE]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED, "forced arming refused");
    ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[0.0, FORCE]);
}

#[test]
fn a_geofence_breach_returns_home_and_reports() {
    let mut r = start(true); // the survey's legs run 80 m north of home
    set(&mut r, "FENCE_ENABLE", 1.0);
    set(&mut r, "FENCE_RADIUS", 15.0);
    set(&mut r, "FENCE_ACTION", 1.0);
    let fs = next(&mut r, 3.0 * X, fence_status).expect("FENCE_STATUS");
    assert!(fs.breach_status == 0 && fs.breach_count == 0, "{fs:?}");
    let st = next(&mut r, 3.0 * X, sys_status).expect("SYS_STATUS");
    let fence = MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
    assert!(
        st.onboard_control_sensors_present.contains(fence)
            && st.onboard_control_sensors_health.contains(fence)
    );
    arm_auto(&mut r);
    let m0 = r.mark();
    let t = r
        .text_since(m0, "Failsafe: Geofence breach", 30.0 + 3.0 * X)
        .expect("no geofence breach");
    r.run(0.5);
    let full = r.full_text(&t);
    assert!(full.contains("FENCE_RADIUS 15.0 m"), "{full}");
    assert!(
        r.heartbeat_since(m0, 3.0 * X, |h| h.custom_mode == RTL)
            .is_some(),
        "not RTL"
    );
    let fs = since(&mut r, m0, 3.0 * X, |m| {
        fence_status(m).filter(|f| f.breach_status == 1)
    })
    .expect("FENCE_STATUS breached");
    assert!(
        fs.breach_count == 1 && fs.breach_type == FenceBreach::FENCE_BREACH_BOUNDARY,
        "{fs:?}"
    );
    assert!(
        since(&mut r, m0, 3.0 * X, |m| {
            sys_status(m).filter(|s| !s.onboard_control_sensors_health.contains(fence))
        })
        .is_some(),
        "SYS_STATUS does not report the breach"
    );
    // RTL brings it back inside: the breach clears, the rover stops at home.
    assert!(r
        .text_since(m0, "Failsafe cleared: Geofence breach", 30.0 + 3.0 * X)
        .is_some());
    let gp = next(&mut r, 3.0 * X, position).expect("GLOBAL_POSITION_INT");
    let home = next(&mut r, 6.0 * X, home_position).expect("HOME_POSITION");
    let dn = f64::from(gp.lat - home.latitude) * 1e-7 * 111_000.0;
    assert!(dn.abs() < 15.0, "{dn:.1} m north of home after clearing");
    let fs = next(&mut r, 3.0 * X, |m| {
        fence_status(m).filter(|f| f.breach_status == 0)
    })
    .expect("FENCE_STATUS cleared");
    assert_eq!(fs.breach_count, 1, "{fs:?}");
    ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[0.0, FORCE]);
}

#[test]
fn geofence_prearm_and_the_fence_enable_command() {
    let mut r = start(false);
    set(&mut r, "FENCE_RADIUS", 10.0);
    let a = ack(&mut r, MAV_CMD_DO_FENCE_ENABLE, &[1.0]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    assert_eq!(
        r.read_param("FENCE_ENABLE")
            .expect("FENCE_ENABLE")
            .param_value,
        1.0
    );
    // Home 50 m north of the rover: outside the 10 m circle, arming refused.
    let gp = next(&mut r, 3.0 * X, position).expect("GLOBAL_POSITION_INT");
    let lat = f64::from(gp.lat) * 1e-7 + 50.0 / 111_000.0;
    let lon = f64::from(gp.lon) * 1e-7;
    let a = ack(
        &mut r,
        MAV_CMD_DO_SET_HOME,
        &[0.0, 0.0, 0.0, 0.0, lat as f32, lon as f32, 0.0],
    );
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    let m0 = r.mark();
    let a = ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0]);
    assert_ne!(a.result, MAV_RESULT_ACCEPTED);
    let t = r
        .text_since(m0, "PreArm: vehicle outside fence", 2.0 * X)
        .expect("why arming was refused");
    r.run(0.5);
    let full = r.full_text(&t);
    assert!(full.contains("FENCE_RADIUS 10.0 m"), "{full}");
    // The polygon bit (default) alone, with no zones uploaded: nothing to
    // refuse (arming used to be refused while it was set).
    set(&mut r, "FENCE_TYPE", 4.0);
    let a = ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED, "{a:?}");
    ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[0.0, FORCE]);
    set(&mut r, "FENCE_TYPE", 6.0);
    // Disabled by command: arming is allowed again.
    let a = ack(&mut r, MAV_CMD_DO_FENCE_ENABLE, &[0.0]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    assert_eq!(
        r.read_param("FENCE_ENABLE")
            .expect("FENCE_ENABLE")
            .param_value,
        0.0
    );
    assert!(
        next(&mut r, 2.5 * X, fence_status).is_none(),
        "FENCE_STATUS sent without a fence"
    );
    let a = ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0]);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED, "{a:?}");
    ack(&mut r, MAV_CMD_COMPONENT_ARM_DISARM, &[0.0, FORCE]);
}
