#![allow(deprecated)]
//! The ground station's view of the vehicle, frame in and frames out, on
//! virtual time: commands and their COMMAND_ACKs, modes, arming, the
//! HEARTBEAT, standard modes, message intervals, TIMESYNC, home and
//! parameters. These tests replace the end-to-end tests that checked pure
//! protocol behaviour over a socket; the end-to-end suite keeps what only
//! a real process shows (wall-clock rates and latencies, transports,
//! restarts, tool interop).
//!
//! Each test and the end-to-end test(s) it replaces (every assertion kept;
//! "both" means over COMMAND_LONG and COMMAND_INT, as the e2e test was
//! parametrized):
//!
//! From `tests/e2e/test_commands.py` (now removed):
//! - `an_ack_is_addressed_to_each_sender` ← `test_ack_addressed_to_each_sender`
//! - `target_component_zero_means_any` ← `test_target_component_zero_means_any`
//! - `autopilot_version_on_request` ← `test_request_message_autopilot_version[long|int]`,
//!   `test_request_autopilot_capabilities`
//! - `prearm_checks_on_request` ← `test_run_prearm_checks[long|int]`
//! - `unknown_commands_are_unsupported` ← `test_unknown_commands_unsupported[*]`
//! - `a_refused_mode_is_explained_by_a_statustext` ← `test_refused_mode_explained_by_statustext`
//! - `a_sane_speed_is_accepted` ← `test_change_speed_sane_accepted[long|int]`
//! - `a_bad_speed_is_refused_and_explained` ← `test_change_speed_bad_refused[*]`
//! - `a_message_interval_is_set_and_read_back` ← `test_set_and_get_message_interval[long|int]`
//! - `navigation_commands_get_one_ack` ← `test_return_to_launch_one_ack`, `test_mission_start_one_ack`
//! - `timesync_is_answered` ← `test_timesync`
//! - `home_is_the_start_position` ← `test_home_is_start_position`, `test_request_message_home_position`
//! - `home_is_set_to_a_location_then_to_the_current_position` ←
//!   `test_set_home_to_location_then_to_current[long|int]`
//!
//! From `tests/e2e/test_identity.py`:
//! - `heartbeat_fields` ← `test_heartbeat_fields` (the instance → system id
//!   mapping is a unit test of `app::sitl`)
//! - `modes_are_set_by_number` ← `test_set_mode_by_name[HOLD|STEERING|MANUAL]`
//! - `set_mode_with_target_component_zero` ← `test_set_mode_target_component_zero`
//! - `the_set_mode_message_is_obeyed` ← `test_set_mode_message`
//! - `an_unknown_mode_is_refused` ← `test_unknown_mode_refused`
//! - `navigation_modes_get_one_ack` ← `test_navigation_modes_get_one_ack[*]`
//! - `forced_arm_and_disarm` ← `test_force_arm_and_disarm`
//! - `a_mode_change_with_the_armed_bit_is_not_an_arm_request` ←
//!   `test_mode_change_with_armed_bit_is_not_an_arm_request`
//! - `available_modes_all` ← `test_available_modes_all`
//! - `available_modes_one_by_index` ← `test_available_modes_one_by_index`
//! - `current_mode_on_request_and_on_change` ← `test_current_mode_on_request_and_on_change`
//! - `standard_mode_position_hold` ← `test_set_standard_mode_position_hold`
//! - `an_invalid_standard_mode_is_refused` ← `test_set_standard_mode_invalid_refused`
//!
//! From `tests/e2e/test_params.py` (the download over a real socket and the
//! persistence tests stay there):
//! - `parameters_have_their_types_and_defaults` ← `test_types_and_defaults`
//! - `a_parameter_is_read_by_name_and_by_index` ← `test_read_by_name_and_by_index`
//! - `an_unknown_name_reads_as_nothing` ← `test_read_unknown_name_gives_no_value`
//! - `a_real_is_set` ← `test_set_real`
//! - `an_integer_is_set` ← `test_set_int`
//! - `refused_sets_keep_the_value_and_say_why` ← `test_set_out_of_range_refused`,
//!   `test_set_nan_refused`, `test_set_read_only_refused`
//! - `setting_an_unknown_name_is_an_error` ← `test_set_unknown_name`

mod common;

use common::{heartbeats, param_name, whole_texts, Rig, GCS, HOME};
use trikepilot::gcs::mav::*;
use trikepilot::gcs::server::Dest;
use MavCmd::*;
use MavResult::*;

// Rover mode numbers (custom_mode).
const MANUAL: u32 = 0;
const STEERING: u32 = 3;
const HOLD: u32 = 4;
const LOITER: u32 = 5;
const SMART_RTL: u32 = 12;
const AUTO: u32 = 10;
const RTL: u32 = 11;
const GUIDED: u32 = 15;

const CUSTOM: f64 = 1.0; // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
const FORCE: f64 = 21196.0;

/// How a command is carried.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Via {
    Long,
    Int,
}

const BOTH: [Via; 2] = [Via::Long, Via::Int];

/// `cmd` with params 1..7 (COMMAND_INT carries 5 and 6 as ×1e7 integers).
fn command(via: Via, cmd: MavCmd, p: &[f64], target_component: u8) -> MavMessage {
    let mut q = [0.0f64; 7];
    q[..p.len()].copy_from_slice(p);
    match via {
        Via::Long => MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: q[0] as f32,
            param2: q[1] as f32,
            param3: q[2] as f32,
            param4: q[3] as f32,
            param5: q[4] as f32,
            param6: q[5] as f32,
            param7: q[6] as f32,
            command: cmd,
            target_system: 1,
            target_component,
            confirmation: 0,
        }),
        Via::Int => MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: q[0] as f32,
            param2: q[1] as f32,
            param3: q[2] as f32,
            param4: q[3] as f32,
            x: (q[4] * 1e7).round() as i32,
            y: (q[5] * 1e7).round() as i32,
            z: q[6] as f32,
            command: cmd,
            target_system: 1,
            target_component,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            current: 0,
            autocontinue: 0,
        }),
    }
}

/// What a command brought within `settle` seconds of vehicle time.
struct Answer {
    ack: COMMAND_ACK_DATA,
    texts: Vec<String>,
    msgs: Vec<MavMessage>,
}

/// The ACKs for `cmd` among `msgs`.
fn acks(msgs: &[MavMessage], cmd: MavCmd) -> Vec<COMMAND_ACK_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.clone()),
            _ => None,
        })
        .collect()
}

/// Exactly one ACK for `cmd`, addressed to `source`.
fn single_ack(msgs: &[MavMessage], cmd: MavCmd, source: (u8, u8)) -> COMMAND_ACK_DATA {
    let a = acks(msgs, cmd);
    assert_eq!(a.len(), 1, "{cmd:?}: exactly one COMMAND_ACK, got {a:?}");
    assert_eq!(
        (a[0].target_system, a[0].target_component),
        source,
        "{cmd:?}: ACK addressed to the sender"
    );
    a[0].clone()
}

/// Sends a command from the ground station, lets `settle` seconds pass
/// (every write completing) and returns its one ACK and what came with it.
fn ask_to(r: &mut Rig, via: Via, cmd: MavCmd, p: &[f64], tc: u8, settle: f64) -> Answer {
    r.take();
    r.send(command(via, cmd, p, tc));
    r.tick();
    r.complete(true);
    r.run(settle);
    let msgs = r.take();
    Answer {
        ack: single_ack(&msgs, cmd, GCS),
        texts: whole_texts(&msgs),
        msgs,
    }
}

fn ask(r: &mut Rig, via: Via, cmd: MavCmd, p: &[f64]) -> Answer {
    ask_to(r, via, cmd, p, 1, 0.6)
}

fn set_mode(r: &mut Rig, mode: u32) -> Answer {
    ask(
        r,
        Via::Long,
        MAV_CMD_DO_SET_MODE,
        &[CUSTOM, f64::from(mode)],
    )
}

fn is_armed(h: &HEARTBEAT_DATA) -> bool {
    h.base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
}

/// Whether a HEARTBEAT within 3 s shows `cond`, and the heartbeats seen.
fn heartbeat_where(
    r: &mut Rig,
    msgs: &[MavMessage],
    cond: impl Fn(&HEARTBEAT_DATA) -> bool,
) -> Option<HEARTBEAT_DATA> {
    if let Some(h) = heartbeats(msgs).into_iter().find(|h| cond(h)) {
        return Some(h);
    }
    let end = r.t + 3.0;
    while r.t < end {
        r.tick();
        let got = r.take();
        if let Some(h) = heartbeats(&got).into_iter().find(|h| cond(h)) {
            return Some(h);
        }
    }
    None
}

fn wait_mode(r: &mut Rig, msgs: &[MavMessage], mode: u32) -> Option<HEARTBEAT_DATA> {
    heartbeat_where(r, msgs, |h| h.custom_mode == mode)
}

/// The heartbeats of the next 1.2 s, with those already in `msgs`.
fn heartbeats_for_a_while(r: &mut Rig, msgs: &[MavMessage]) -> Vec<HEARTBEAT_DATA> {
    let mut hbs = heartbeats(msgs);
    r.run(1.2);
    hbs.extend(heartbeats(&r.take()));
    hbs
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

// --- addressing ------------------------------------------------------------

#[test]
fn an_ack_is_addressed_to_each_sender() {
    let mut r = Rig::connected();
    let a = ask(&mut r, Via::Long, MAV_CMD_RUN_PREARM_CHECKS, &[]);
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    // A second ground station, 254/191, on its own link.
    r.v.link_up(1, false);
    r.take();
    r.send_from(
        1,
        254,
        191,
        command(Via::Long, MAV_CMD_RUN_PREARM_CHECKS, &[], 1),
    );
    r.run(0.6);
    let sent = r.take_sent();
    let msgs: Vec<MavMessage> = sent.iter().map(|s| s.msg.clone()).collect();
    let a = single_ack(&msgs, MAV_CMD_RUN_PREARM_CHECKS, (254, 191));
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    let dest = sent
        .iter()
        .find(|s| matches!(s.msg, MavMessage::COMMAND_ACK(_)))
        .map(|s| s.dest);
    assert_eq!(
        dest,
        Some(Dest::Link(1)),
        "the ACK goes back on the asker's link"
    );
}

#[test]
fn target_component_zero_means_any() {
    let mut r = Rig::connected();
    let a = ask_to(&mut r, Via::Long, MAV_CMD_RUN_PREARM_CHECKS, &[], 0, 0.6);
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
}

// --- capabilities ------------------------------------------------------------

fn check_version(msgs: &[MavMessage]) {
    let v = msgs
        .iter()
        .find_map(|m| match m {
            MavMessage::AUTOPILOT_VERSION(v) => Some(v.clone()),
            _ => None,
        })
        .expect("AUTOPILOT_VERSION");
    let required = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT;
    assert!(
        v.capabilities.contains(required),
        "capabilities {:?} lack MISSION_INT|MAVLINK2|COMMAND_INT",
        v.capabilities
    );
    // Fence and rally lists are served: ground stations may use them.
    let lists = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY;
    assert!(v.capabilities.contains(lists), "{:?}", v.capabilities);
}

#[test]
fn autopilot_version_on_request() {
    for via in BOTH {
        let mut r = Rig::connected();
        let a = ask(&mut r, via, MAV_CMD_REQUEST_MESSAGE, &[148.0]);
        assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "{via:?}");
        check_version(&a.msgs);
    }
    let mut r = Rig::connected();
    let a = ask(
        &mut r,
        Via::Long,
        MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        &[1.0],
    );
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    check_version(&a.msgs);
}

#[test]
fn prearm_checks_on_request() {
    for via in BOTH {
        let mut r = Rig::connected();
        let a = ask(&mut r, via, MAV_CMD_RUN_PREARM_CHECKS, &[]);
        assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "{via:?}");
    }
}

// --- unsupported and refused --------------------------------------------------

#[test]
fn unknown_commands_are_unsupported() {
    let mut r = Rig::connected();
    for via in BOTH {
        // 31000 is MAV_CMD_WAYPOINT_USER_1.
        for cmd in [MAV_CMD_DO_DIGICAM_CONTROL, MAV_CMD_WAYPOINT_USER_1] {
            let a = ask(&mut r, via, cmd, &[]);
            assert_eq!(a.ack.result, MAV_RESULT_UNSUPPORTED, "{via:?} {cmd:?}");
        }
    }
}

#[test]
fn a_refused_mode_is_explained_by_a_statustext() {
    let mut r = Rig::connected();
    let a = set_mode(&mut r, 99);
    assert_ne!(a.ack.result, MAV_RESULT_ACCEPTED, "mode 99 accepted");
    assert!(
        !a.texts.is_empty(),
        "no STATUSTEXT explaining why mode 99 was refused"
    );
    assert!(
        a.texts.iter().all(|t| !t.trim().is_empty()),
        "empty STATUSTEXT"
    );
}

// --- speed --------------------------------------------------------------------

#[test]
fn a_sane_speed_is_accepted() {
    for via in BOTH {
        let mut r = Rig::connected();
        let a = ask(&mut r, via, MAV_CMD_DO_CHANGE_SPEED, &[1.0, 1.5, -1.0]);
        assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "{via:?}");
    }
}

#[test]
fn a_bad_speed_is_refused_and_explained() {
    // (−1 itself is MAVLink's "no change", so the negative speed is −2.5.)
    for via in BOTH {
        for speed in [-2.5, f64::NAN] {
            let mut r = Rig::connected();
            let a = ask(&mut r, via, MAV_CMD_DO_CHANGE_SPEED, &[1.0, speed, -1.0]);
            assert_ne!(
                a.ack.result, MAV_RESULT_ACCEPTED,
                "{via:?} {speed} accepted"
            );
            assert_ne!(
                a.ack.result, MAV_RESULT_UNSUPPORTED,
                "DO_CHANGE_SPEED is a supported command"
            );
            assert!(
                !a.texts.is_empty(),
                "{via:?}: no STATUSTEXT explaining {speed}"
            );
        }
    }
}

// --- message intervals ------------------------------------------------------------

#[test]
fn a_message_interval_is_set_and_read_back() {
    const VFR_HUD: f64 = 74.0;
    for via in BOTH {
        let mut r = Rig::connected();
        let a = ask(
            &mut r,
            via,
            MAV_CMD_SET_MESSAGE_INTERVAL,
            &[VFR_HUD, 250_000.0],
        );
        assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "{via:?}");
        let a = ask(&mut r, via, MAV_CMD_GET_MESSAGE_INTERVAL, &[VFR_HUD]);
        assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "{via:?}");
        let mi = a
            .msgs
            .iter()
            .find_map(|m| match m {
                MavMessage::MESSAGE_INTERVAL(i) if i.message_id == 74 => Some(i.clone()),
                _ => None,
            })
            .expect("MESSAGE_INTERVAL answering GET_MESSAGE_INTERVAL");
        assert_eq!(mi.interval_us, 250_000, "{via:?}");
        let a = ask(&mut r, via, MAV_CMD_SET_MESSAGE_INTERVAL, &[VFR_HUD, 0.0]);
        assert_eq!(
            a.ack.result, MAV_RESULT_ACCEPTED,
            "{via:?}: back to default"
        );
    }
}

// --- navigation-related commands: one ACK ---------------------------------------

#[test]
fn navigation_commands_get_one_ack() {
    let mut r = Rig::connected();
    let a = ask(&mut r, Via::Long, MAV_CMD_NAV_RETURN_TO_LAUNCH, &[]);
    assert_ne!(
        a.ack.result, MAV_RESULT_UNSUPPORTED,
        "NAV_RETURN_TO_LAUNCH is supported"
    );
    let mut r = Rig::connected();
    ask(&mut r, Via::Long, MAV_CMD_MISSION_START, &[0.0, 0.0]);
}

// --- TIMESYNC -----------------------------------------------------------------------

#[test]
fn timesync_is_answered() {
    let mut r = Rig::connected();
    r.take();
    let ts1 = 1_234_567_890_123;
    r.send(MavMessage::TIMESYNC(TIMESYNC_DATA {
        tc1: 0,
        ts1,
        ..Default::default()
    }));
    r.run(0.5);
    let t = r
        .take()
        .into_iter()
        .find_map(|m| match m {
            MavMessage::TIMESYNC(t) if t.tc1 != 0 => Some(t),
            _ => None,
        })
        .expect("a TIMESYNC answer (tc1 ≠ 0)");
    assert_eq!(t.ts1, ts1);
}

// --- home ---------------------------------------------------------------------------

fn home_in(msgs: &[MavMessage]) -> Option<HOME_POSITION_DATA> {
    msgs.iter().find_map(|m| match m {
        MavMessage::HOME_POSITION(h) => Some(h.clone()),
        _ => None,
    })
}

fn get_home(r: &mut Rig, via: Via) -> HOME_POSITION_DATA {
    let a = ask_to(r, via, MAV_CMD_GET_HOME_POSITION, &[], 1, 0.3);
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "GET_HOME_POSITION");
    home_in(&a.msgs).expect("HOME_POSITION after GET_HOME_POSITION")
}

#[test]
fn home_is_the_start_position() {
    let mut r = Rig::connected();
    let h = get_home(&mut r, Via::Long);
    assert!(
        close(f64::from(h.latitude), HOME.lat_deg * 1e7, 100.0)
            && close(f64::from(h.longitude), HOME.lon_deg * 1e7, 100.0),
        "home {} {}",
        h.latitude,
        h.longitude
    );
    let a = ask_to(&mut r, Via::Long, MAV_CMD_REQUEST_MESSAGE, &[242.0], 1, 0.3);
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    assert!(
        home_in(&a.msgs).is_some(),
        "no HOME_POSITION after REQUEST_MESSAGE"
    );
}

#[test]
fn home_is_set_to_a_location_then_to_the_current_position() {
    let (lat, lon, alt) = (22.321234, 87.311234, 50.0);
    for via in BOTH {
        let mut r = Rig::connected();
        let a = ask(
            &mut r,
            via,
            MAV_CMD_DO_SET_HOME,
            &[0.0, 0.0, 0.0, 0.0, lat, lon, alt],
        );
        assert_eq!(
            a.ack.result, MAV_RESULT_ACCEPTED,
            "{via:?}: DO_SET_HOME location"
        );
        let h = get_home(&mut r, via);
        // float32 degrees vs. exact ×1e7 integers
        let tol = if via == Via::Long { 100.0 } else { 2.0 };
        assert!(
            close(f64::from(h.latitude), lat * 1e7, tol)
                && close(f64::from(h.longitude), lon * 1e7, tol),
            "{via:?}: home {} {}; set {lat} {lon}",
            h.latitude,
            h.longitude
        );
        // param1 = 1: the current position (the disarmed vehicle is where it started).
        r.run(1.0);
        let pos = r
            .take()
            .into_iter()
            .rev()
            .find_map(|m| match m {
                MavMessage::GLOBAL_POSITION_INT(p) => Some(p),
                _ => None,
            })
            .expect("GLOBAL_POSITION_INT");
        let a = ask(&mut r, via, MAV_CMD_DO_SET_HOME, &[1.0]);
        assert_eq!(
            a.ack.result, MAV_RESULT_ACCEPTED,
            "{via:?}: DO_SET_HOME current"
        );
        let h = get_home(&mut r, via);
        assert!(
            close(f64::from(h.latitude), f64::from(pos.lat), 100.0)
                && close(f64::from(h.longitude), f64::from(pos.lon), 100.0),
            "{via:?}: home {} {}; vehicle at {} {}",
            h.latitude,
            h.longitude,
            pos.lat,
            pos.lon
        );
    }
}

// --- HEARTBEAT ------------------------------------------------------------------------

#[test]
fn heartbeat_fields() {
    let mut p = trikepilot::params::ParamStore::new();
    p.set(trikepilot::params::P::SYSID_THISMAV, 3.0)
        .expect("SYSID_THISMAV 3");
    let mut r = Rig::connected_with(p);
    r.take();
    r.run(1.2);
    let hb = r
        .take_sent()
        .into_iter()
        .find(|s| matches!(s.msg, MavMessage::HEARTBEAT(_)))
        .expect("HEARTBEAT");
    assert_eq!(hb.sysid, 3, "system id");
    assert_eq!(hb.compid, 1, "MAV_COMP_ID_AUTOPILOT1");
    assert!(hb.v2, "HEARTBEAT framed as MAVLink 2");
    let MavMessage::HEARTBEAT(h) = hb.msg else {
        unreachable!()
    };
    assert_eq!(h.mavtype, MavType::MAV_TYPE_GROUND_ROVER);
    assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA);
    assert!(h
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
    assert!(!is_armed(&h), "armed at start");
    assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
    assert_eq!(h.custom_mode, MANUAL, "initial mode MANUAL");
}

// --- modes ------------------------------------------------------------------------------

#[test]
fn modes_are_set_by_number() {
    for number in [HOLD, STEERING, MANUAL] {
        let mut r = Rig::connected();
        if number == MANUAL {
            let a = set_mode(&mut r, HOLD);
            assert!(wait_mode(&mut r, &a.msgs, HOLD).is_some());
        }
        let a = set_mode(&mut r, number);
        assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "{number}");
        assert!(
            wait_mode(&mut r, &a.msgs, number).is_some(),
            "HEARTBEAT never showed custom_mode {number}"
        );
    }
}

#[test]
fn set_mode_with_target_component_zero() {
    let mut r = Rig::connected();
    let a = ask_to(
        &mut r,
        Via::Long,
        MAV_CMD_DO_SET_MODE,
        &[CUSTOM, f64::from(HOLD)],
        0,
        0.6,
    );
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    assert!(wait_mode(&mut r, &a.msgs, HOLD).is_some());
}

#[test]
fn the_set_mode_message_is_obeyed() {
    let mut r = Rig::connected();
    for mode in [HOLD, STEERING] {
        r.take();
        r.send(MavMessage::SET_MODE(SET_MODE_DATA {
            custom_mode: mode,
            target_system: 1,
            base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
        }));
        assert!(
            wait_mode(&mut r, &[], mode).is_some(),
            "SET_MODE (message 11) to {mode} not obeyed"
        );
    }
}

#[test]
fn an_unknown_mode_is_refused() {
    let mut r = Rig::connected();
    let a = set_mode(&mut r, 99);
    assert_ne!(a.ack.result, MAV_RESULT_ACCEPTED, "mode 99 accepted");
    let hbs = heartbeats_for_a_while(&mut r, &a.msgs);
    assert!(
        !hbs.is_empty() && hbs.iter().all(|h| h.custom_mode == MANUAL),
        "mode changed"
    );
}

#[test]
fn navigation_modes_get_one_ack() {
    for mode in [AUTO, RTL, GUIDED] {
        let mut r = Rig::connected();
        set_mode(&mut r, mode);
    }
}

// --- arming ---------------------------------------------------------------------------------

#[test]
fn forced_arm_and_disarm() {
    let mut r = Rig::connected();
    let a = ask(
        &mut r,
        Via::Long,
        MAV_CMD_COMPONENT_ARM_DISARM,
        &[1.0, FORCE],
    );
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "force arm");
    assert!(heartbeat_where(&mut r, &a.msgs, is_armed).is_some());
    let a = ask(
        &mut r,
        Via::Long,
        MAV_CMD_COMPONENT_ARM_DISARM,
        &[0.0, FORCE],
    );
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "force disarm");
    assert!(heartbeat_where(&mut r, &a.msgs, |h| !is_armed(h)).is_some());
}

/// MAVSDK sets SAFETY_ARMED in DO_SET_MODE's param1 while armed; it must
/// neither arm nor disarm.
#[test]
fn a_mode_change_with_the_armed_bit_is_not_an_arm_request() {
    let flags = CUSTOM + 128.0; // | MAV_MODE_FLAG_SAFETY_ARMED
    let mut r = Rig::connected();
    // Disarmed: the bit must not arm.
    let a = ask(
        &mut r,
        Via::Long,
        MAV_CMD_DO_SET_MODE,
        &[flags, f64::from(HOLD)],
    );
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    let hbs = heartbeats_for_a_while(&mut r, &a.msgs);
    assert!(
        hbs.iter().any(|h| h.custom_mode == HOLD),
        "mode not changed to HOLD"
    );
    assert!(
        !hbs.iter().any(is_armed),
        "the SAFETY_ARMED bit armed the vehicle"
    );
    // Armed: the bit (MAVSDK's usual case) keeps it armed.
    assert_eq!(set_mode(&mut r, MANUAL).ack.result, MAV_RESULT_ACCEPTED);
    let a = ask(&mut r, Via::Long, MAV_CMD_COMPONENT_ARM_DISARM, &[1.0]);
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    assert!(heartbeat_where(&mut r, &a.msgs, is_armed).is_some());
    let a = ask(
        &mut r,
        Via::Long,
        MAV_CMD_DO_SET_MODE,
        &[flags, f64::from(HOLD)],
    );
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "armed HOLD");
    let hb = wait_mode(&mut r, &a.msgs, HOLD).expect("HOLD shown");
    assert!(
        is_armed(&hb),
        "changing mode while armed disarmed the vehicle"
    );
    let a = ask(
        &mut r,
        Via::Long,
        MAV_CMD_DO_SET_MODE,
        &[CUSTOM, f64::from(HOLD)],
    );
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    let hbs = heartbeats_for_a_while(&mut r, &a.msgs);
    assert!(
        !hbs.is_empty() && hbs.iter().all(is_armed),
        "DO_SET_MODE without the SAFETY_ARMED bit disarmed the vehicle"
    );
}

// --- standard modes ----------------------------------------------------------------------------

fn request_message(r: &mut Rig, id: f64, p2: f64) -> Answer {
    let a = ask_to(r, Via::Long, MAV_CMD_REQUEST_MESSAGE, &[id, p2], 1, 1.0);
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED, "REQUEST_MESSAGE {id}");
    a
}

fn available_modes(msgs: &[MavMessage]) -> Vec<AVAILABLE_MODES_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::AVAILABLE_MODES(a) => Some(a.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn available_modes_all() {
    let mut r = Rig::connected();
    let msgs = available_modes(&request_message(&mut r, 435.0, 0.0).msgs);
    assert!(!msgs.is_empty(), "no AVAILABLE_MODES");
    let n = msgs[0].number_modes;
    assert!(
        msgs.iter().all(|m| m.number_modes == n),
        "number_modes varies"
    );
    let mut idx: Vec<u8> = msgs.iter().map(|m| m.mode_index).collect();
    idx.sort_unstable();
    assert_eq!(
        idx,
        (1..=n).collect::<Vec<u8>>(),
        "mode_index 1..n once each"
    );
    let customs: std::collections::BTreeMap<u32, MavStandardMode> = msgs
        .iter()
        .map(|m| (m.custom_mode, m.standard_mode))
        .collect();
    assert_eq!(customs.len(), usize::from(n), "duplicate custom modes");
    for m in [MANUAL, STEERING, HOLD] {
        assert!(
            customs.contains_key(&m),
            "custom modes {customs:?} lack {m}"
        );
    }
    assert!(
        customs
            .keys()
            .all(|m| [MANUAL, STEERING, HOLD, LOITER, AUTO, RTL, SMART_RTL, GUIDED].contains(m)),
        "unexpected custom modes {customs:?}"
    );
    assert_eq!(
        customs[&HOLD],
        MavStandardMode::MAV_STANDARD_MODE_POSITION_HOLD
    );
    let std: Vec<MavStandardMode> = customs
        .values()
        .copied()
        .filter(|s| *s != MavStandardMode::MAV_STANDARD_MODE_NON_STANDARD)
        .collect();
    let unique: std::collections::BTreeSet<u32> = std.iter().map(|s| *s as u32).collect();
    assert_eq!(
        std.len(),
        unique.len(),
        "two modes claim the same standard mode: {customs:?}"
    );
}

#[test]
fn available_modes_one_by_index() {
    let mut r = Rig::connected();
    let msgs = available_modes(&request_message(&mut r, 435.0, 2.0).msgs);
    let idx: Vec<u8> = msgs.iter().map(|m| m.mode_index).collect();
    assert_eq!(idx, vec![2], "asked for mode index 2");
}

fn current_modes(msgs: &[MavMessage]) -> Vec<CURRENT_MODE_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::CURRENT_MODE(c) => Some(c.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn current_mode_on_request_and_on_change() {
    let mut r = Rig::connected();
    let a = request_message(&mut r, 436.0, 0.0);
    let cm = current_modes(&a.msgs);
    assert!(!cm.is_empty(), "no CURRENT_MODE after REQUEST_MESSAGE");
    assert_eq!(cm[0].custom_mode, MANUAL);
    let a = set_mode(&mut r, HOLD);
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    // Within 1 s of the change (set_mode waits 0.6 s).
    r.run(0.4);
    let mut msgs = a.msgs;
    msgs.extend(r.take());
    let cm = current_modes(&msgs)
        .into_iter()
        .find(|c| c.custom_mode == HOLD)
        .expect("a CURRENT_MODE showing HOLD within 1 s of the change");
    assert_eq!(
        cm.standard_mode,
        MavStandardMode::MAV_STANDARD_MODE_POSITION_HOLD
    );
}

#[test]
fn standard_mode_position_hold() {
    let mut r = Rig::connected();
    let hold = MavStandardMode::MAV_STANDARD_MODE_POSITION_HOLD as u32;
    let a = ask(
        &mut r,
        Via::Long,
        MAV_CMD_DO_SET_STANDARD_MODE,
        &[f64::from(hold)],
    );
    assert_eq!(a.ack.result, MAV_RESULT_ACCEPTED);
    assert!(
        wait_mode(&mut r, &a.msgs, HOLD).is_some(),
        "standard POSITION_HOLD did not give custom_mode 4"
    );
}

#[test]
fn an_invalid_standard_mode_is_refused() {
    let mut r = Rig::connected();
    let a = ask(&mut r, Via::Long, MAV_CMD_DO_SET_STANDARD_MODE, &[200.0]);
    assert_ne!(
        a.ack.result, MAV_RESULT_ACCEPTED,
        "standard mode 200 accepted"
    );
    let hbs = heartbeats_for_a_while(&mut r, &a.msgs);
    assert!(!hbs.is_empty() && hbs.iter().all(|h| h.custom_mode == MANUAL));
}

// --- parameters ----------------------------------------------------------------------------------

/// Parameters the ground station relies on, with their kinds.
const KNOWN: [(&str, bool); 12] = [
    ("SYSID_THISMAV", false),
    ("CRUISE_SPEED", true),
    ("WP_RADIUS", true),
    ("VEL_KP", true),
    ("VEL_KI", true),
    ("VEL_KD", true),
    ("STR_KP", true),
    ("CRV_KP", true),
    ("FS_GCS_ENABLE", false),
    ("FS_GCS_TIMEOUT", true),
    ("FS_ACTION", false),
    ("FORMAT_VERSION", false),
];

fn param_values(msgs: &[MavMessage]) -> Vec<PARAM_VALUE_DATA> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(p) => Some(p.clone()),
            _ => None,
        })
        .collect()
}

fn is_int_type(t: MavParamType) -> bool {
    use MavParamType::*;
    matches!(
        t,
        MAV_PARAM_TYPE_UINT8
            | MAV_PARAM_TYPE_INT8
            | MAV_PARAM_TYPE_UINT16
            | MAV_PARAM_TYPE_INT16
            | MAV_PARAM_TYPE_UINT32
            | MAV_PARAM_TYPE_INT32
    )
}

/// PARAM_REQUEST_READ by name (index −1) or by index; the matching
/// PARAM_VALUE, if one comes within a second.
fn param_read(r: &mut Rig, name: &str, index: i16) -> Option<PARAM_VALUE_DATA> {
    r.take();
    r.send(MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index: index,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
    }));
    r.run(1.0);
    param_values(&r.take()).into_iter().find(|p| {
        if index >= 0 && name.is_empty() {
            p.param_index == index as u16
        } else {
            param_name(p) == name
        }
    })
}

fn param_value(r: &mut Rig, name: &str) -> f32 {
    param_read(r, name, -1)
        .unwrap_or_else(|| panic!("no PARAM_VALUE for {name}"))
        .param_value
}

/// PARAM_SET; what came back within a second (every write completed).
fn param_set_msgs(r: &mut Rig, name: &str, value: f32, t: MavParamType) -> Vec<MavMessage> {
    r.take();
    r.send(MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: value,
        target_system: 1,
        target_component: 1,
        param_id: name.into(),
        param_type: t,
    }));
    r.tick();
    r.complete(true);
    r.run(1.0);
    r.complete(true);
    r.take()
}

/// PARAM_SET; the PARAM_VALUE answering it.
fn param_set(r: &mut Rig, name: &str, value: f32, t: MavParamType) -> Option<PARAM_VALUE_DATA> {
    param_values(&param_set_msgs(r, name, value, t))
        .into_iter()
        .find(|p| param_name(p) == name)
}

const REAL32: MavParamType = MavParamType::MAV_PARAM_TYPE_REAL32;
const INT32: MavParamType = MavParamType::MAV_PARAM_TYPE_INT32;

/// The whole table, by index, after PARAM_REQUEST_LIST.
fn download(r: &mut Rig) -> std::collections::BTreeMap<u16, PARAM_VALUE_DATA> {
    r.take();
    r.send(MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
    }));
    let mut got = std::collections::BTreeMap::new();
    let end = r.t + 30.0;
    while r.t < end {
        r.tick();
        for p in param_values(&r.take()) {
            got.insert(p.param_index, p);
        }
        if got
            .values()
            .next()
            .is_some_and(|p| got.len() >= usize::from(p.param_count))
        {
            break;
        }
    }
    assert!(!got.is_empty(), "no PARAM_VALUE after PARAM_REQUEST_LIST");
    got
}

#[test]
fn parameters_have_their_types_and_defaults() {
    let mut r = Rig::connected();
    let got = download(&mut r);
    let by_name: std::collections::BTreeMap<String, PARAM_VALUE_DATA> =
        got.values().map(|p| (param_name(p), p.clone())).collect();
    for (name, real) in KNOWN {
        let t = by_name[name].param_type;
        if real {
            assert_eq!(t, REAL32, "{name}");
        } else {
            assert!(
                is_int_type(t),
                "{name} type {t:?}, expected an integer type"
            );
        }
    }
    assert_eq!(
        by_name["CRUISE_SPEED"].param_value, 2.0,
        "CRUISE_SPEED default"
    );
    // ArduPilot encoding: an integer's value is the number itself, cast to float.
    r.run(1.2);
    let sysid = r
        .take_sent()
        .into_iter()
        .find(|s| matches!(s.msg, MavMessage::HEARTBEAT(_)))
        .map(|s| s.sysid)
        .expect("HEARTBEAT");
    assert_eq!(by_name["SYSID_THISMAV"].param_value, f32::from(sysid));
}

#[test]
fn a_parameter_is_read_by_name_and_by_index() {
    let mut r = Rig::connected();
    let got = download(&mut r);
    let count = got.len() as u16;
    let index = got
        .values()
        .find(|p| param_name(p) == "CRUISE_SPEED")
        .map(|p| p.param_index)
        .expect("CRUISE_SPEED listed");
    let pv = param_read(&mut r, "CRUISE_SPEED", -1).expect("an answer by name");
    assert_eq!((pv.param_index, pv.param_count), (index, count));
    assert_eq!(pv.param_type, REAL32);
    assert_eq!(pv.param_value, 2.0);
    let pv = param_read(&mut r, "", index as i16).expect("an answer by index");
    assert_eq!(param_name(&pv), "CRUISE_SPEED");
    let last = param_read(&mut r, "", (count - 1) as i16).expect("the last index");
    assert_eq!(param_name(&last), param_name(&got[&(count - 1)]));
}

#[test]
fn an_unknown_name_reads_as_nothing() {
    let mut r = Rig::connected();
    assert!(param_read(&mut r, "NO_SUCH_PARAM", -1).is_none());
}

#[test]
fn a_real_is_set() {
    let mut r = Rig::connected();
    let pv = param_set(&mut r, "WP_RADIUS", 2.5, REAL32).expect("PARAM_VALUE answering PARAM_SET");
    assert_eq!(pv.param_type, REAL32, "a REAL32 stays REAL32");
    assert_eq!(pv.param_value, 2.5);
    assert_eq!(param_value(&mut r, "WP_RADIUS"), 2.5);
    let pv = param_set(&mut r, "WP_RADIUS", 1.0, REAL32).expect("PARAM_VALUE");
    assert_eq!(pv.param_value, 1.0);
}

#[test]
fn an_integer_is_set() {
    let mut r = Rig::connected();
    let pv = param_set(&mut r, "FS_ACTION", 1.0, INT32).expect("PARAM_VALUE answering PARAM_SET");
    assert!(is_int_type(pv.param_type) && pv.param_value == 1.0);
    assert_eq!(param_value(&mut r, "FS_ACTION"), 1.0);
    let pv = param_set(&mut r, "FS_ACTION", 2.0, INT32).expect("PARAM_VALUE");
    assert_eq!(pv.param_value, 2.0);
}

fn expect_refused(r: &mut Rig, name: &str, value: f32, t: MavParamType) {
    let before = param_value(r, name);
    let msgs = param_set_msgs(r, name, value, t);
    let pv = param_values(&msgs)
        .into_iter()
        .find(|p| param_name(p) == name)
        .unwrap_or_else(|| panic!("no PARAM_VALUE answering the refused {name}={value}"));
    assert_eq!(
        pv.param_value, before,
        "{name} answered after refused {value}"
    );
    assert!(
        !whole_texts(&msgs).is_empty(),
        "no STATUSTEXT explaining why {name}={value} was refused"
    );
    assert!(
        msgs.iter().any(|m| matches!(m, MavMessage::PARAM_ERROR(_))),
        "no PARAM_ERROR for {name}={value}"
    );
    assert_eq!(param_value(r, name), before, "{name} changed");
}

#[test]
fn refused_sets_keep_the_value_and_say_why() {
    let mut r = Rig::connected();
    expect_refused(&mut r, "CRUISE_SPEED", 1000.0, REAL32);
    expect_refused(&mut r, "CRUISE_SPEED", -1.0, REAL32);
    expect_refused(&mut r, "CRUISE_SPEED", f32::NAN, REAL32);
    expect_refused(&mut r, "FORMAT_VERSION", 2.0, INT32);
}

#[test]
fn setting_an_unknown_name_is_an_error() {
    let mut r = Rig::connected();
    let count = param_read(&mut r, "CRUISE_SPEED", -1)
        .expect("CRUISE_SPEED")
        .param_count;
    let msgs = param_set_msgs(&mut r, "NO_SUCH_PARAM", 1.0, REAL32);
    assert!(
        msgs.iter().any(|m| matches!(m, MavMessage::PARAM_ERROR(_))),
        "no PARAM_ERROR for an unknown name"
    );
    assert!(
        !param_values(&msgs)
            .iter()
            .any(|p| param_name(p) == "NO_SUCH_PARAM"),
        "PARAM_VALUE for an unknown name"
    );
    let pv = param_read(&mut r, "CRUISE_SPEED", -1).expect("CRUISE_SPEED");
    assert_eq!(pv.param_count, count, "param_count changed");
    assert!(param_read(&mut r, "NO_SUCH_PARAM", -1).is_none());
}
