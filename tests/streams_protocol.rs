#![allow(deprecated)]
//! Telemetry streams on virtual time: what flows without asking, what it
//! says about a vehicle at rest at its `--home`, and rate control
//! (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM), rates measured in vehicle
//! time. The end-to-end suite keeps the default telemetry over TCP and UDP
//! (one smoke test per transport) and `--speedup`, which need a real
//! process.
//!
//! The vehicle stands at the end-to-end test's `--home -35.363262,
//! 149.165237,584,90` (heading East).
//!
//! Each test and the end-to-end test(s) it replaces (every assertion kept),
//! from `tests/e2e/test_streams.py`:
//! - `the_default_streams_flow_without_asking` ← the stream set of
//!   `test_default_telemetry_on_tcp` (which stays, as the TCP smoke test)
//! - `pid_tuning_is_not_sent_by_default` ← `test_pid_tuning_not_sent_by_default`
//! - `sys_status_reports_sensors` ← `test_sys_status_sensors`
//! - `wheel_distance_has_wheels` ← `test_wheel_distance`
//! - `the_position_is_home_while_disarmed` ← `test_position_is_home_while_disarmed`
//! - `the_heading_comes_from_the_home_argument` ← `test_heading_from_home_argument`
//! - `a_message_interval_sets_the_attitude_rate` ← `test_message_interval_attitude`
//! - `pid_tuning_on_request` ← `test_pid_tuning_on_request`
//! - `request_data_stream_sets_the_position_rate` ← `test_request_data_stream_position`

mod common;

use common::{Rig, GCS};
use trikepilot::gcs::mav::*;
use trikepilot::navigation::geo::GeoPoint;
use trikepilot::params::ParamStore;
use MavCmd::*;
use MavResult::*;

const HOME: GeoPoint = GeoPoint {
    lat_deg: -35.363262,
    lon_deg: 149.165237,
    alt_m: 584.0,
};
const HEADING_DEG: f64 = 90.0;

const DEFAULT_TYPES: [&str; 11] = [
    "HEARTBEAT",
    "SYS_STATUS",
    "GLOBAL_POSITION_INT",
    "LOCAL_POSITION_NED",
    "ATTITUDE",
    "VFR_HUD",
    "SERVO_OUTPUT_RAW",
    "WHEEL_DISTANCE",
    "SYSTEM_TIME",
    "BATTERY_STATUS",
    "HOME_POSITION",
];

const ATTITUDE: f32 = 30.0;
const PID_TUNING: f32 = 194.0;

fn vehicle() -> Rig {
    let mut r = Rig::at(ParamStore::new(), HOME, HEADING_DEG.to_radians());
    r.run(2.0);
    assert!(r.v.autopilot().board_healthy(), "board connects in 2 s");
    r.complete(true);
    r.disk_always_succeeds = true;
    r
}

fn name(m: &MavMessage) -> &'static str {
    use mavlink::Message;
    m.message_name()
}

/// What flows in `window` s, plus HOME_POSITION within `home_wait` s more
/// if it did not come.
fn default_types_seen(r: &mut Rig) -> (std::collections::BTreeSet<&'static str>, Vec<MavMessage>) {
    let m0 = r.mark();
    r.run(3.0);
    let msgs = r.since(m0);
    let mut seen: std::collections::BTreeSet<&'static str> = msgs.iter().map(name).collect();
    if !seen.contains("HOME_POSITION")
        && r.recv(6.0, |m| matches!(m, MavMessage::HOME_POSITION(_)))
            .is_some()
    {
        seen.insert("HOME_POSITION");
    }
    (seen, msgs)
}

/// Messages per second of vehicle time, from their time_boot_ms stamps.
fn sim_rate(stamps_ms: &[u32]) -> f64 {
    if stamps_ms.len() < 2 {
        return 0.0;
    }
    let span = f64::from(stamps_ms[stamps_ms.len() - 1] - stamps_ms[0]) / 1000.0;
    assert!(span > 0.0, "time_boot_ms not advancing: {stamps_ms:?}");
    (stamps_ms.len() - 1) as f64 / span
}

fn attitude_stamps(msgs: &[MavMessage]) -> Vec<u32> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
            _ => None,
        })
        .collect()
}

/// The messages of the next `s` seconds.
fn collect(r: &mut Rig, s: f64) -> Vec<MavMessage> {
    let m0 = r.mark();
    r.run(s);
    r.since(m0)
}

/// Exactly one ACK for `cmd` since `m0` (within 3 s, then 0.2 s more),
/// addressed to the ground station.
fn single_ack(r: &mut Rig, m0: usize, cmd: MavCmd) -> COMMAND_ACK_DATA {
    let is = |m: &MavMessage| matches!(m, MavMessage::COMMAND_ACK(a) if a.command == cmd);
    assert!(
        r.recv_since(m0, 3.0, is).is_some(),
        "no COMMAND_ACK for {cmd:?}"
    );
    r.run(0.2);
    let acks: Vec<COMMAND_ACK_DATA> = r
        .since(m0)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a),
            _ => None,
        })
        .collect();
    assert_eq!(
        acks.len(),
        1,
        "{cmd:?}: exactly one COMMAND_ACK, got {acks:?}"
    );
    assert_eq!((acks[0].target_system, acks[0].target_component), GCS);
    acks[0].clone()
}

fn set_interval(r: &mut Rig, id: f32, interval_us: f32) {
    let m0 = r.mark();
    r.command_with(MAV_CMD_SET_MESSAGE_INTERVAL, &[id, interval_us]);
    let a = single_ack(r, m0, MAV_CMD_SET_MESSAGE_INTERVAL);
    assert_eq!(
        a.result, MAV_RESULT_ACCEPTED,
        "SET_MESSAGE_INTERVAL {id} {interval_us}: {:?}",
        a.result
    );
}

fn get_interval(r: &mut Rig, id: f32) -> i32 {
    let m0 = r.mark();
    r.command_with(MAV_CMD_GET_MESSAGE_INTERVAL, &[id]);
    let a = single_ack(r, m0, MAV_CMD_GET_MESSAGE_INTERVAL);
    assert_eq!(a.result, MAV_RESULT_ACCEPTED, "GET_MESSAGE_INTERVAL {id}");
    match r.recv_since(
        m0,
        2.0,
        |m| matches!(m, MavMessage::MESSAGE_INTERVAL(i) if f32::from(i.message_id) == id),
    ) {
        Some(MavMessage::MESSAGE_INTERVAL(i)) => i.interval_us,
        _ => panic!("no MESSAGE_INTERVAL for {id}"),
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn the_default_streams_flow_without_asking() {
    let mut r = vehicle();
    let (seen, _) = default_types_seen(&mut r);
    let missing: Vec<&str> = DEFAULT_TYPES
        .iter()
        .copied()
        .filter(|t| !seen.contains(t))
        .collect();
    assert!(
        missing.is_empty(),
        "not flowing by default: {missing:?} (seen {seen:?})"
    );
}

#[test]
fn pid_tuning_is_not_sent_by_default() {
    let mut r = vehicle();
    let (seen, _) = default_types_seen(&mut r);
    assert!(
        !seen.contains("PID_TUNING"),
        "PID_TUNING sent without being enabled"
    );
}

#[test]
fn sys_status_reports_sensors() {
    let mut r = vehicle();
    let (_, msgs) = default_types_seen(&mut r);
    let s = msgs
        .iter()
        .find_map(|m| match m {
            MavMessage::SYS_STATUS(s) => Some(s.clone()),
            _ => None,
        })
        .expect("SYS_STATUS");
    assert!(
        !s.onboard_control_sensors_present.is_empty(),
        "no sensors present"
    );
    assert!(
        !s.onboard_control_sensors_enabled.is_empty(),
        "no sensors enabled"
    );
    assert!(
        !s.onboard_control_sensors_health.is_empty(),
        "no sensors healthy"
    );
}

#[test]
fn wheel_distance_has_wheels() {
    let mut r = vehicle();
    let (_, msgs) = default_types_seen(&mut r);
    let w = msgs
        .iter()
        .find_map(|m| match m {
            MavMessage::WHEEL_DISTANCE(w) => Some(w.clone()),
            _ => None,
        })
        .expect("WHEEL_DISTANCE");
    assert!(w.count >= 1, "WHEEL_DISTANCE count {}", w.count);
}

#[test]
fn the_position_is_home_while_disarmed() {
    let mut r = vehicle();
    let pos: Vec<GLOBAL_POSITION_INT_DATA> = collect(&mut r, 1.5)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::GLOBAL_POSITION_INT(p) => Some(p),
            _ => None,
        })
        .collect();
    assert!(!pos.is_empty(), "no GLOBAL_POSITION_INT");
    for p in &pos {
        assert!(
            close(f64::from(p.lat), HOME.lat_deg * 1e7, 100.0)
                && close(f64::from(p.lon), HOME.lon_deg * 1e7, 100.0),
            "position {}, {}; --home {}, {}",
            f64::from(p.lat) / 1e7,
            f64::from(p.lon) / 1e7,
            HOME.lat_deg,
            HOME.lon_deg
        );
    }
    let h = match r.recv(8.0, |m| matches!(m, MavMessage::HOME_POSITION(_))) {
        Some(MavMessage::HOME_POSITION(h)) => h,
        _ => panic!("no HOME_POSITION"),
    };
    assert!(
        close(f64::from(h.latitude), HOME.lat_deg * 1e7, 100.0)
            && close(f64::from(h.longitude), HOME.lon_deg * 1e7, 100.0),
        "HOME_POSITION {}, {}; --home {}, {}",
        f64::from(h.latitude) / 1e7,
        f64::from(h.longitude) / 1e7,
        HOME.lat_deg,
        HOME.lon_deg
    );
}

/// `--home`'s fourth number is the initial heading (90°: East).
#[test]
fn the_heading_comes_from_the_home_argument() {
    let mut r = vehicle();
    let hud = match r.recv(3.0, |m| matches!(m, MavMessage::VFR_HUD(_))) {
        Some(MavMessage::VFR_HUD(h)) => h,
        _ => panic!("no VFR_HUD"),
    };
    let att = match r.recv(3.0, |m| matches!(m, MavMessage::ATTITUDE(_))) {
        Some(MavMessage::ATTITUDE(a)) => a,
        _ => panic!("no ATTITUDE"),
    };
    assert!(
        (hud.heading - 90).abs() <= 2,
        "VFR_HUD heading {}, --home heading 90",
        hud.heading
    );
    assert!(
        (f64::from(att.yaw) - std::f64::consts::FRAC_PI_2).abs() < 0.05,
        "ATTITUDE yaw {:.3} rad, expected {:.3}",
        att.yaw,
        std::f64::consts::FRAC_PI_2
    );
}

#[test]
fn a_message_interval_sets_the_attitude_rate() {
    let mut r = vehicle();
    set_interval(&mut r, ATTITUDE, 100_000.0);
    r.run(0.4);
    let rate = sim_rate(&attitude_stamps(&collect(&mut r, 3.0)));
    assert!(
        (7.0..=13.0).contains(&rate),
        "ATTITUDE at {rate:.2} Hz after asking for 10 Hz"
    );
    assert_eq!(get_interval(&mut r, ATTITUDE), 100_000);

    set_interval(&mut r, ATTITUDE, 500_000.0);
    r.run(0.6);
    let rate = sim_rate(&attitude_stamps(&collect(&mut r, 3.0)));
    assert!(
        (1.4..=2.6).contains(&rate),
        "ATTITUDE at {rate:.2} Hz after asking for 2 Hz"
    );
    assert_eq!(get_interval(&mut r, ATTITUDE), 500_000);

    set_interval(&mut r, ATTITUDE, -1.0);
    r.run(0.6);
    let n = attitude_stamps(&collect(&mut r, 3.0)).len();
    assert_eq!(n, 0, "{n} ATTITUDE messages in 3 s after disabling it");
    assert_eq!(get_interval(&mut r, ATTITUDE), -1);

    set_interval(&mut r, ATTITUDE, 0.0);
    assert!(
        r.recv(3.0, |m| matches!(m, MavMessage::ATTITUDE(_)))
            .is_some(),
        "ATTITUDE not back after SET_MESSAGE_INTERVAL 0 (default)"
    );
    assert!(
        get_interval(&mut r, ATTITUDE) > 0,
        "default ATTITUDE interval should be reported as > 0 µs"
    );
}

#[test]
fn pid_tuning_on_request() {
    let mut r = vehicle();
    set_interval(&mut r, PID_TUNING, 100_000.0);
    assert!(
        r.recv(2.0, |m| matches!(m, MavMessage::PID_TUNING(_)))
            .is_some(),
        "no PID_TUNING within 2 s of enabling it at 10 Hz"
    );
    set_interval(&mut r, PID_TUNING, -1.0);
    r.run(0.4);
    let n = collect(&mut r, 1.5)
        .iter()
        .filter(|m| matches!(m, MavMessage::PID_TUNING(_)))
        .count();
    assert_eq!(n, 0, "{n} PID_TUNING after disabling it again");
}

#[test]
fn request_data_stream_sets_the_position_rate() {
    let mut r = vehicle();
    let rate = |r: &mut Rig| {
        let stamps: Vec<u32> = collect(r, 2.5)
            .iter()
            .filter_map(|m| match m {
                MavMessage::GLOBAL_POSITION_INT(p) => Some(p.time_boot_ms),
                _ => None,
            })
            .collect();
        sim_rate(&stamps)
    };
    let ask = |r: &mut Rig, hz: u16| {
        r.send(MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: hz,
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_POSITION,
            start_stop: 1,
        }));
        r.run(0.6);
    };
    ask(&mut r, 2);
    let low = rate(&mut r);
    ask(&mut r, 10);
    let high = rate(&mut r);
    assert!(
        high >= 7.0 && high > 1.5 * low,
        "GLOBAL_POSITION_INT at {low:.2} Hz after REQUEST_DATA_STREAM POSITION 2 Hz, {high:.2} Hz after 10 Hz"
    );
}
