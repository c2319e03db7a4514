#![allow(deprecated)]
//! The whole vehicle endpoint on virtual time, with the simulated board in
//! memory and a ground station that speaks MAVLink frames: what a
//! confirmation promises, that every live parameter reaches its consumer,
//! and what each command is answered with. No socket, no thread, no clock.

mod common;

use common::{whole_texts, Rig, HOME};
use trikepilot::endpoint::StateFile;
use trikepilot::gcs::mav::*;
use trikepilot::gcs::server::Dest;
use trikepilot::params::{ParamKind, TABLE};

/// What these tests ask of the shared rig besides its own methods.
trait EndpointRig {
    fn send_as(&mut self, link: usize, sysid: u8, msg: MavMessage);
    fn routed(&self) -> Vec<(Dest, MavMessage)>;
    fn param_set(&mut self, name: &str, value: f64, kind: ParamKind);
    fn try_arm(&mut self) -> Option<MavResult>;
    fn arm(&mut self) -> MavResult;
}

impl EndpointRig for Rig {
    /// A message from system `sysid` (component 190) on `link`.
    fn send_as(&mut self, link: usize, sysid: u8, msg: MavMessage) {
        self.send_from(link, sysid, 190, msg);
    }

    /// What was sent since the last `take`, with where each went.
    fn routed(&self) -> Vec<(Dest, MavMessage)> {
        self.got.iter().map(|s| (s.dest, s.msg.clone())).collect()
    }

    fn param_set(&mut self, name: &str, value: f64, kind: ParamKind) {
        self.send(MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value as f32,
            target_system: 1,
            target_component: 1,
            param_id: name.into(),
            param_type: match kind {
                ParamKind::Float => MavParamType::MAV_PARAM_TYPE_REAL32,
                ParamKind::Int => MavParamType::MAV_PARAM_TYPE_INT32,
            },
        }));
    }

    /// The answer to an ARM command (`None`: ignored, as commands from a
    /// system other than SYSID_MYGCS are with SYSID_ENFORCE 1).
    fn try_arm(&mut self) -> Option<MavResult> {
        self.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }));
        self.take().into_iter().find_map(|m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                Some(a.result)
            }
            _ => None,
        })
    }

    fn arm(&mut self) -> MavResult {
        self.try_arm().expect("an answer to ARM")
    }
}

fn param_values(msgs: &[MavMessage], name: &str) -> Vec<f32> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::PARAM_VALUE(p)
                if p.param_id.to_str().unwrap_or("").trim_end_matches('\0') == name =>
            {
                Some(p.param_value)
            }
            _ => None,
        })
        .collect()
}

fn texts(msgs: &[MavMessage]) -> Vec<String> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(s) => Some(
                String::from_utf8_lossy(&s.text[..])
                    .trim_end_matches('\0')
                    .to_string(),
            ),
            _ => None,
        })
        .collect()
}

#[test]
fn the_param_echo_waits_until_the_value_is_on_disk() {
    let mut r = Rig::connected();
    r.take();
    r.param_set("VEL_KP", 3.0, ParamKind::Float);
    r.tick();
    let before = r.take();
    assert!(
        param_values(&before, "VEL_KP").is_empty(),
        "no echo before the disk confirms"
    );
    assert_eq!(r.pending.len(), 1);
    assert_eq!(r.pending[0].file, StateFile::Params);
    let stored = String::from_utf8(r.pending[0].contents.clone().unwrap_or_default()).unwrap();
    assert!(stored
        .lines()
        .any(|l| l.starts_with("VEL_KP") && l.contains('3')));
    // The value is already in use by the loop.
    assert_eq!(r.v.autopilot().config().cascade.velocity.kp, 3.0);
    r.complete(true);
    assert_eq!(param_values(&r.take(), "VEL_KP"), vec![3.0]);
    assert_eq!(r.v.replies_held(), 0);
}

#[test]
fn a_failed_save_is_reported_and_refuses_arming_until_a_save_succeeds() {
    let mut r = Rig::connected();
    assert_eq!(r.arm(), MavResult::MAV_RESULT_ACCEPTED);
    r.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: 0.0,
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    r.param_set("VEL_KP", 4.0, ParamKind::Float);
    r.complete(false);
    r.tick();
    let msgs = r.take();
    assert_eq!(param_values(&msgs, "VEL_KP"), vec![4.0]);
    assert!(
        texts(&msgs)
            .iter()
            .any(|t| t.contains("Cannot save params.parm") && t.contains("No space")),
        "{:?}",
        texts(&msgs)
    );
    assert_ne!(r.arm(), MavResult::MAV_RESULT_ACCEPTED);
    // SYS_STATUS shows the state store unhealthy.
    r.run(1.5);
    let logging = MavSysStatusSensor::MAV_SYS_STATUS_LOGGING;
    let st = r
        .take()
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::SYS_STATUS(s) => Some(s),
            _ => None,
        })
        .next_back()
        .expect("SYS_STATUS");
    assert!(st.onboard_control_sensors_present.contains(logging));
    assert!(!st.onboard_control_sensors_health.contains(logging));
    r.param_set("VEL_KP", 5.0, ParamKind::Float);
    r.complete(true);
    r.tick();
    assert_eq!(r.arm(), MavResult::MAV_RESULT_ACCEPTED);
}

fn upload(r: &mut Rig, items: &[(f64, f64)]) -> Vec<MavMessage> {
    let count = items.len() as u16 + 1;
    r.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }));
    let mut all = Vec::new();
    for seq in 0..count {
        let (lat, lon) = if seq == 0 {
            (HOME.lat_deg, HOME.lon_deg)
        } else {
            items[seq as usize - 1]
        };
        r.send(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            current: u8::from(seq == 1),
            autocontinue: 1,
            x: (lat * 1e7) as i32,
            y: (lon * 1e7) as i32,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }));
        all.extend(r.take());
    }
    all
}

fn mission_acks(msgs: &[MavMessage]) -> Vec<MavMissionResult> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::MISSION_ACK(a) => Some(a.mavtype),
            _ => None,
        })
        .collect()
}

#[test]
fn the_mission_ack_waits_for_the_disk_and_a_failed_save_answers_an_error() {
    let mut r = Rig::connected();
    r.take();
    let msgs = upload(&mut r, &[(22.3192, 87.3091)]);
    assert!(
        mission_acks(&msgs).is_empty(),
        "no ACK before the disk confirms"
    );
    assert!(r.pending.iter().any(|p| p.file == StateFile::Mission));
    r.complete(true);
    assert_eq!(
        mission_acks(&r.take()),
        vec![MavMissionResult::MAV_MISSION_ACCEPTED]
    );

    let msgs = upload(&mut r, &[(22.3193, 87.3092)]);
    assert!(mission_acks(&msgs).is_empty());
    r.complete(false);
    assert_eq!(
        mission_acks(&r.take()),
        vec![MavMissionResult::MAV_MISSION_ERROR]
    );
}

/// A value other than the default, inside the range, of the parameter's kind.
fn other_value(i: usize) -> f64 {
    let d = &TABLE[i];
    let mut v = if d.max > d.default {
        d.default + 0.37 * (d.max - d.default).min(1000.0)
    } else {
        d.default - 0.37 * (d.default - d.min).min(1000.0)
    };
    if d.kind == ParamKind::Int {
        v = v.round();
        if v == d.default {
            v = if d.max > d.default {
                d.default + 1.0
            } else {
                d.default - 1.0
            };
        }
    }
    v
}

/// What must be set first for a parameter to be in use.
fn preconditions(name: &str) -> Vec<(&'static str, f64)> {
    if name.starts_with("VEL_SM_") && name != "VEL_SM_B" || name == "VEL_LIN_MAX_V" {
        return vec![("VEL_SMITH", 1.0)];
    }
    if name == "VEL_SCH_ENABLE" {
        return vec![("VEL_SCH1_SPD", 1.0)];
    }
    for (k, spd) in [
        ("VEL_SCH1_", "VEL_SCH1_SPD"),
        ("VEL_SCH2_", "VEL_SCH2_SPD"),
        ("VEL_SCH3_", "VEL_SCH3_SPD"),
        ("VEL_SCH4_", "VEL_SCH4_SPD"),
    ] {
        if name.starts_with(k) {
            return if name == spd {
                vec![("VEL_SCH_ENABLE", 1.0)]
            } else {
                vec![("VEL_SCH_ENABLE", 1.0), (spd, 1.0)]
            };
        }
    }
    Vec::new()
}

/// Parameters that no stage configuration holds because they are read from
/// the store where they are used, each with the behaviour that shows it.
fn read_where_used(name: &str, r: &mut Rig, value: f64) -> Option<bool> {
    Some(match name {
        // The heartbeat's system id.
        "SYSID_THISMAV" => {
            r.run(1.2);
            r.got
                .iter()
                .any(|s| s.sysid as f64 == value && matches!(s.msg, MavMessage::HEARTBEAT(_)))
        }
        // With enforcement, only SYSID_MYGCS may arm: we are 255.
        "SYSID_ENFORCE" => {
            r.param_set("SYSID_MYGCS", 200.0, ParamKind::Int);
            r.complete(true);
            r.try_arm() != Some(MavResult::MAV_RESULT_ACCEPTED)
        }
        "SYSID_MYGCS" => {
            r.param_set("SYSID_ENFORCE", 1.0, ParamKind::Int);
            r.complete(true);
            r.try_arm() != Some(MavResult::MAV_RESULT_ACCEPTED)
        }
        // The simulated board's bus voltage (the SITL backend reads it every tick).
        "SIM_BATT_V" => {
            r.run(0.5);
            let seen = r.v.autopilot().snapshot().board.bus_voltage_v;
            seen.is_some_and(|v| (v - value).abs() < 0.5)
        }
        // Speeds and experiment limits are read when a mode or an
        // experiment starts; fault injection by the SITL backend each tick.
        "CRUISE_SPEED" | "WP_SPEED" | "RTL_SPEED" | "EXP_SPEED_MAX" | "EXP_SETTLE"
        | "SIM_FAULT" => return None,
        _ => return Some(false),
    })
}

/// What every stage runs with, as the stages hold it: the autopilot's and
/// the GNSS driver's, which lives in the endpoint.
fn stages(r: &Rig) -> String {
    let mut c = r.v.autopilot().stage_configs();
    c.gnss = *r.v.gnss_driver().config();
    format!("{c:?}")
}

#[test]
fn every_live_parameter_reaches_its_consumer() {
    let mut missed = Vec::new();
    let mut not_checked = Vec::new();
    for (i, d) in TABLE.iter().enumerate() {
        if d.read_only || d.reboot_required {
            continue;
        }
        let mut r = Rig::connected();
        // Some parameters only matter once another one switches them in.
        for (name, v) in preconditions(d.name) {
            let kind = TABLE
                .iter()
                .find(|x| x.name == name)
                .map(|x| x.kind)
                .unwrap_or(ParamKind::Float);
            r.param_set(name, v, kind);
        }
        r.complete(true);
        r.tick();
        let before = stages(&r);
        let value = match d.name {
            // Only a stop inside STR_MAX_DEG limits the steering.
            "STR_STOP_DEG" => 20.0,
            // The board protocol carries at most 65.535 V.
            "SIM_BATT_V" => 40.0,
            _ => other_value(i),
        };
        r.param_set(d.name, value, d.kind);
        r.complete(true);
        r.tick();
        let echo = param_values(
            &r.got.iter().map(|s| s.msg.clone()).collect::<Vec<_>>(),
            d.name,
        );
        assert!(
            echo.iter()
                .any(|e| (*e as f64 - value).abs() < 1e-3 * value.abs().max(1.0)),
            "{}: no echo of {value} ({echo:?})",
            d.name
        );
        let after = stages(&r);
        if before != after {
            continue;
        }
        match read_where_used(d.name, &mut r, value) {
            Some(true) => {}
            Some(false) => missed.push(d.name),
            None => not_checked.push(d.name),
        }
    }
    assert!(
        missed.is_empty(),
        "live parameters whose change no stage saw: {missed:?}"
    );
    // Keep the unchecked list short and deliberate.
    assert!(not_checked.len() <= 6, "{not_checked:?}");
}

#[test]
fn nav_algo_changes_the_path_without_a_reboot() {
    let mut r = Rig::connected();
    assert!(!r.v.autopilot().config().follower.pure_pursuit);
    r.param_set("NAV_ALGO", 1.0, ParamKind::Int);
    r.complete(true);
    r.tick();
    assert!(r.v.autopilot().config().follower.pure_pursuit);
    assert!(
        r.v.autopilot().nav_config().pure_pursuit,
        "the navigator runs with it"
    );
}

#[test]
fn unreadable_stored_parameters_refuse_arming_until_a_set_is_saved() {
    let mut r = Rig::connected();
    r.v.boot_problem(Some("Stored parameters unreadable".into()), true);
    r.tick();
    assert!(texts(&r.take())
        .iter()
        .any(|t| t.contains("Stored parameters unreadable")));
    assert_ne!(r.arm(), MavResult::MAV_RESULT_ACCEPTED);
    r.param_set("CRUISE_SPEED", 1.5, ParamKind::Float);
    r.complete(true);
    r.tick();
    assert_eq!(r.arm(), MavResult::MAV_RESULT_ACCEPTED);
}

fn reaches(dest: Dest, link: usize) -> bool {
    match dest {
        Dest::All => true,
        Dest::Link(l) => l == link,
        Dest::AllExcept(l) => l != link,
    }
}

/// GLOBAL_POSITION_INT frames that reached `link` in what was routed.
fn positions_on(routed: &[(Dest, MavMessage)], link: usize) -> usize {
    routed
        .iter()
        .filter(|(d, m)| reaches(*d, link) && matches!(m, MavMessage::GLOBAL_POSITION_INT(_)))
        .count()
}

#[test]
fn stream_rates_belong_to_the_link_that_asked() {
    let mut r = Rig::connected();
    r.v.link_up(1, false);
    r.run(2.0);
    r.got.clear();
    // A stranger on link 1 switches every stream off.
    r.send_as(
        1,
        77,
        MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
            req_message_rate: 0,
            target_system: 1,
            target_component: 1,
            req_stream_id: MavDataStream::MAV_DATA_STREAM_ALL,
            start_stop: 0,
        }),
    );
    r.got.clear();
    r.run(4.0);
    assert!(
        positions_on(&r.routed(), 0) >= 12,
        "the operator's link keeps its telemetry"
    );
    assert_eq!(
        positions_on(&r.routed(), 1),
        0,
        "the stranger's own link is quiet"
    );
}

#[test]
fn a_strangers_message_interval_is_denied_with_sysid_enforce() {
    let mut r = Rig::connected();
    r.v.link_up(1, false);
    r.param_set("SYSID_ENFORCE", 1.0, ParamKind::Int);
    r.complete(true);
    r.got.clear();
    r.send_as(
        1,
        77,
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 33.0,
            param2: -1.0,
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }),
    );
    let acks: Vec<_> = r
        .routed()
        .iter()
        .filter_map(|(d, m)| match m {
            MavMessage::COMMAND_ACK(a) => Some((*d, a.result)),
            _ => None,
        })
        .collect();
    assert_eq!(acks, vec![(Dest::Link(1), MavResult::MAV_RESULT_DENIED)]);
    r.got.clear();
    r.run(2.0);
    assert!(positions_on(&r.routed(), 0) >= 6);
    assert!(positions_on(&r.routed(), 1) >= 6, "nothing changed");
}

#[test]
fn at_a_high_speed_up_telemetry_stays_within_the_links_budget() {
    let mut r = Rig::connected();
    r.got.clear();
    // 20,000 ticks (1,000 s of vehicle time) in 2 s of the ground
    // station's time: 500× real time, about 19,000 periodic messages asked
    // per wall second against a budget of 6,000.
    for k in 0..20_000 {
        r.v.set_link_clock(k as f64 * 1e-4);
        r.tick();
    }
    let routed = r.routed();
    let heartbeats = routed
        .iter()
        .filter(|(_, m)| matches!(m, MavMessage::HEARTBEAT(_)))
        .count();
    let positions = positions_on(&routed, 0);
    // The heartbeat is thinned last: every one of the 1,000 goes out.
    assert!(
        (999..=1001).contains(&heartbeats),
        "{heartbeats} heartbeats in 1,000 s of vehicle time"
    );
    // Uncapped 4,000 positions; thinned to about a quarter, all streams alike.
    assert!(
        (700..=1500).contains(&positions),
        "{positions} GLOBAL_POSITION_INT in 1,000 s of vehicle time"
    );
    // The first window (until its allowance is spent) is whole; the rest
    // within the budget.
    assert!(
        routed.len() <= 6000 * 2 + 1500 + 100,
        "{} messages in 2 s of wall time",
        routed.len()
    );
    // A command is still answered at once.
    assert_eq!(r.arm(), MavResult::MAV_RESULT_ACCEPTED);
}

/// The simulated receiver speaks UBX to the endpoint's GNSS driver: the
/// ground station sees the receiver's fix in GPS_RAW_INT, and the
/// EKF_STATUS_REPORT says the position is absolute once fixes are fused;
/// without a receiver (odometry only) it is relative.
#[test]
fn the_simulated_receiver_reaches_the_estimate_through_the_driver() {
    let mut r = Rig::connected();
    r.run(2.0);
    let d = r.v.gnss_driver();
    assert_eq!(
        d.detected().map(|(p, _)| p),
        Some(trikepilot::gnss::Protocol::Ubx),
        "{:?}",
        d.stats()
    );
    assert!(d.stats().fixes >= 15, "{:?}", d.stats());
    assert!(r.v.autopilot().ekf().usable());
    let got = r.take();
    // Just plugged in, the receiver had time to be found and to report: no
    // alarm at start (there was a CRITICAL "GNSS: no 3D fix" every boot).
    let alarms: Vec<String> = got
        .iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .filter(|t| t.starts_with("GNSS: no"))
        .collect();
    assert!(alarms.is_empty(), "{alarms:?}");
    let gps = got.iter().rev().find_map(|m| match m {
        MavMessage::GPS_RAW_INT(g) => Some(g.clone()),
        _ => None,
    });
    let gps = gps.expect("GPS_RAW_INT");
    assert_eq!(gps.fix_type, GpsFixType::GPS_FIX_TYPE_RTK_FIXED);
    let ekf = got.iter().rev().find_map(|m| match m {
        MavMessage::EKF_STATUS_REPORT(e) => Some(e.clone()),
        _ => None,
    });
    let ekf = ekf.expect("EKF_STATUS_REPORT streamed");
    assert!(
        ekf.flags.contains(EkfStatusFlags::EKF_POS_HORIZ_ABS),
        "{:?}",
        ekf.flags
    );
    let sys = got.iter().rev().find_map(|m| match m {
        MavMessage::SYS_STATUS(s) => Some(s.clone()),
        _ => None,
    });
    let sys = sys.expect("SYS_STATUS");
    assert!(sys.onboard_control_sensors_health.contains(
        MavSysStatusSensor::MAV_SYS_STATUS_AHRS | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
    ));

    // The ideal world has no receiver: odometry only, a relative position.
    let mut r = Rig::new(trikepilot::params::World::Ideal.params());
    r.run(3.0);
    assert_eq!(r.v.gnss_driver().stats().fixes, 0);
    let ekf = r.take().into_iter().rev().find_map(|m| match m {
        MavMessage::EKF_STATUS_REPORT(e) => Some(e),
        _ => None,
    });
    let ekf = ekf.expect("EKF_STATUS_REPORT streamed");
    assert!(ekf.flags.contains(EkfStatusFlags::EKF_POS_HORIZ_REL));
    assert!(!ekf.flags.contains(EkfStatusFlags::EKF_POS_HORIZ_ABS));
}

/// RTK corrections from the ground station (GPS_RTCM_DATA, fragmented as
/// MAVProxy sends them) reach the receiver's driver whole, and a correction
/// cut short by a lost fragment does not.
#[test]
fn corrections_reach_the_receiver_whole() {
    let mut r = Rig::connected();
    r.run(2.0);
    assert_eq!(r.v.gnss_driver().stats().rtcm_messages, 0);
    let send = |r: &mut Rig, msg: &[u8], seq: u8, skip: Option<usize>| {
        let parts = trikepilot::gnss::rtcm::fragment(msg, seq).expect("fragments");
        for (i, (flags, data)) in parts.into_iter().enumerate() {
            if Some(i) == skip {
                continue;
            }
            let mut buf = [0u8; 180];
            buf[..data.len()].copy_from_slice(&data);
            r.send(MavMessage::GPS_RTCM_DATA(GPS_RTCM_DATA_DATA {
                flags,
                len: data.len() as u8,
                data: buf,
            }));
        }
        r.run(0.1);
    };
    let msg: Vec<u8> = (0..300u32).map(|i| (i * 7) as u8).collect();
    send(&mut r, &msg, 1, None);
    let st = r.v.gnss_driver().stats();
    assert_eq!((st.rtcm_messages, st.rtcm_bytes), (1, 300), "{st:?}");
    // The second fragment lost: nothing goes to the receiver.
    send(&mut r, &msg, 2, Some(1));
    let st = r.v.gnss_driver().stats();
    assert_eq!((st.rtcm_messages, st.rtcm_bytes), (1, 300), "{st:?}");
}

/// GPS_TYPE 14: fixes from a companion computer's GPS_INPUT go through the
/// driver to the estimate; a malformed one is refused with one text.
#[test]
fn gps_input_from_a_companion_feeds_the_estimate() {
    let mut p = trikepilot::params::World::Ideal.params();
    p.set(trikepilot::params::P::EK3_ENABLE, 1.0).unwrap();
    p.set(trikepilot::params::P::GPS_TYPE, 14.0).unwrap();
    let mut r = Rig::new(p);
    r.run(2.0);
    assert!(!r.v.autopilot().ekf().usable(), "no fix yet");
    let input = |lat: i32| {
        MavMessage::GPS_INPUT(GPS_INPUT_DATA {
            time_usec: 0,
            time_week_ms: 0,
            lat,
            lon: (HOME.lon_deg * 1e7) as i32,
            alt: 40.0,
            hdop: 0.8,
            vdop: 1.0,
            vn: 0.0,
            ve: 0.0,
            vd: 0.0,
            speed_accuracy: 0.1,
            horiz_accuracy: 0.05,
            vert_accuracy: 0.1,
            ignore_flags: GpsInputIgnoreFlags::empty(),
            time_week: 0,
            gps_id: 0,
            fix_type: GpsFixType::GPS_FIX_TYPE_RTK_FIXED,
            satellites_visible: 14,
            ..Default::default()
        })
    };
    for _ in 0..20 {
        r.send(input((HOME.lat_deg * 1e7) as i32));
        r.run(0.1);
    }
    assert!(
        r.v.autopilot().ekf().usable(),
        "{:?}",
        r.v.autopilot().ekf().status()
    );
    assert_eq!(r.v.autopilot().gnss().map(|f| f.satellites), Some(14));
    r.take();
    r.send(input(i32::MAX));
    r.run(0.1);
    let texts: Vec<String> = r
        .take()
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::STATUSTEXT(t) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        })
        .collect();
    assert!(
        texts.iter().any(|t| t.starts_with("GPS_INPUT")),
        "{texts:?}"
    );
}

fn system_statuses(msgs: &[MavMessage]) -> Vec<MavState> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.system_status),
            _ => None,
        })
        .collect()
}

#[test]
fn a_lost_board_is_a_failsafe_critical_in_the_heartbeat_and_cleared_when_back() {
    let mut r = Rig::connected();
    assert_eq!(r.arm(), MavResult::MAV_RESULT_ACCEPTED);
    r.run(1.0);
    r.take();
    let mut f = r.board.board.faults_injected();
    f.stall_telemetry = true;
    r.board.board.set_faults(f);
    r.run(2.0);
    let got = r.take();
    let said = texts(&got);
    assert!(
        said.iter()
            .any(|t| t == "Failsafe: Motor board lost: telemetry stale"),
        "{said:?}"
    );
    let status = system_statuses(&got);
    assert!(status.contains(&MavState::MAV_STATE_CRITICAL), "{status:?}");
    assert!(!r.v.autopilot().armed());
    // The board comes back: the failsafe clears, the vehicle stays disarmed.
    r.board.board.set_faults(Default::default());
    r.run(4.0);
    let got = r.take();
    let said = texts(&got);
    assert!(
        said.iter()
            .any(|t| t == "Failsafe cleared: Motor board lost"),
        "{said:?}"
    );
    assert!(said.iter().any(|t| t.starts_with("Motor board connected")));
    let status = system_statuses(&got);
    assert_eq!(
        status.last(),
        Some(&MavState::MAV_STATE_STANDBY),
        "{status:?}"
    );
    assert!(!r.v.autopilot().armed());
}

#[test]
fn a_board_lost_and_back_between_two_ticks_is_still_reported_critical() {
    // A Nack NotConfigured: the link re-handshakes within one period, but
    // the failsafe stays raised for a second, so that heartbeats show it.
    use trikepilot::board::{encode as board_encode, FromBoard, Nack, NackReason};
    let mut r = Rig::connected();
    assert_eq!(r.arm(), MavResult::MAV_RESULT_ACCEPTED);
    r.run(1.0);
    r.take();
    let nack = FromBoard::Nack(Nack {
        rejected_seq: 0,
        rejected_type: 0x02,
        reason: NackReason::NotConfigured,
    });
    r.v.handle_board_bytes(r.t, &board_encode(&nack, 40_000));
    r.run(3.0);
    let got = r.take();
    let said = texts(&got);
    assert!(
        said.iter()
            .any(|t| t == "Failsafe: Motor board lost: board restarted"),
        "{said:?}"
    );
    assert!(
        said.iter()
            .any(|t| t == "Failsafe cleared: Motor board lost"),
        "{said:?}"
    );
    let status = system_statuses(&got);
    assert!(status.contains(&MavState::MAV_STATE_CRITICAL), "{status:?}");
    assert!(!r.v.autopilot().armed());
    assert_eq!(r.v.autopilot().mode(), trikepilot::vehicle::Mode::Hold);
}

#[test]
fn a_nan_message_interval_is_denied_as_an_invalid_parameter() {
    let mut r = Rig::connected();
    for (id, interval) in [
        (33.0, f32::NAN),
        (f32::NAN, 100_000.0),
        (33.0, f32::INFINITY),
    ] {
        r.take();
        r.got.clear();
        r.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: id,
            param2: interval,
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        }));
        // Status texts go out with the next tick.
        r.tick();
        let got = r.take();
        let acks: Vec<MavResult> = got
            .iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_ACK(a) => Some(a.result),
                _ => None,
            })
            .collect();
        assert_eq!(acks, vec![MavResult::MAV_RESULT_DENIED], "{id} {interval}");
        let said = texts(&got);
        assert!(
            said.iter().any(|t| t.contains("invalid parameter")),
            "{id} {interval}: {said:?}"
        );
        assert!(
            !said.iter().any(|t| t.contains("cannot be streamed")),
            "{id} {interval}: {said:?}"
        );
        // The stream is unchanged.
        r.got.clear();
        r.run(2.0);
        assert!(positions_on(&r.routed(), 0) >= 6);
    }
}

/// A COMMAND_LONG from the ground station; the ACK's result, and the
/// STATUSTEXTs and other messages the next tick brings (every write
/// completed).
fn command(r: &mut Rig, cmd: MavCmd, p: [f32; 7]) -> (MavResult, Vec<String>, Vec<MavMessage>) {
    r.take();
    r.send(MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: cmd,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    }));
    r.tick();
    // Replies that wait for a change to be on disk (FENCE_ENABLE) go out.
    r.complete(true);
    let msgs = r.take();
    let acks: Vec<MavResult> = msgs
        .iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == cmd => Some(a.result),
            _ => None,
        })
        .collect();
    assert_eq!(acks.len(), 1, "{cmd:?}: one ACK, got {acks:?}");
    (acks[0], whole_texts(&msgs), msgs)
}

/// Each command through the endpoint: the result of the translation or
/// of the vehicle's decision, and the text that explains a refusal.
#[test]
fn commands_are_answered_with_the_vehicles_decision_and_its_reason() {
    use MavCmd::*;
    use MavResult::*;
    let nan = f32::NAN;
    let mut r = Rig::connected();
    let cases: Vec<(MavCmd, [f32; 7], MavResult, Option<&str>)> = vec![
        (
            MAV_CMD_COMPONENT_ARM_DISARM,
            [nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            Some("Arm/disarm refused: param1 NaN is neither 0 nor 1"),
        ),
        (
            MAV_CMD_DO_SET_MODE,
            [1.0, 99.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            Some("Mode change refused: unknown mode 99"),
        ),
        (
            MAV_CMD_DO_SET_MODE,
            [1.0, nan, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            Some("Mode change refused: invalid mode number"),
        ),
        (
            MAV_CMD_DO_SET_STANDARD_MODE,
            [2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_UNSUPPORTED,
            Some("Standard mode 2 is not supported"),
        ),
        (
            MAV_CMD_DO_CHANGE_SPEED,
            [1.0, nan, -1.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            Some("Change speed refused: NaN is not a valid speed"),
        ),
        (
            MAV_CMD_DO_CHANGE_SPEED,
            [1.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_ACCEPTED,
            None,
        ),
        (
            MAV_CMD_DO_CHANGE_SPEED,
            [1.0, 1.5, -1.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_ACCEPTED,
            Some("Speed set to 1.50 m/s"),
        ),
        (
            MAV_CMD_DO_SET_HOME,
            [0.0; 7],
            MAV_RESULT_DENIED,
            Some("Set home refused: no position given"),
        ),
        (
            MAV_CMD_DO_SET_HOME,
            [0.0, 0.0, 0.0, 0.0, nan, 87.3, 40.0],
            MAV_RESULT_DENIED,
            Some("Set home refused: invalid position"),
        ),
        (
            MAV_CMD_DO_FENCE_ENABLE,
            [nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            None,
        ),
        (
            MAV_CMD_DO_FENCE_ENABLE,
            [7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            None,
        ),
        (
            MAV_CMD_DO_REPOSITION,
            [-1.0, 0.0, 0.0, 0.0, 22.3192, 87.3091, 40.0],
            MAV_RESULT_DENIED,
            Some("Reposition refused: not in GUIDED"),
        ),
        (
            MAV_CMD_SET_MESSAGE_INTERVAL,
            [nan, 250_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            Some("Message interval refused: invalid parameter (message NaN, interval 250000 us)"),
        ),
        (
            MAV_CMD_SET_MESSAGE_INTERVAL,
            [31.0, 250_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            Some("Message 31 cannot be streamed"),
        ),
        (
            MAV_CMD_REQUEST_MESSAGE,
            [nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            None,
        ),
        (
            MAV_CMD_REQUEST_MESSAGE,
            [31.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_UNSUPPORTED,
            None,
        ),
        (
            MAV_CMD_DO_SET_MISSION_CURRENT,
            [nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            None,
        ),
        (
            MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
            [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MAV_RESULT_UNSUPPORTED,
            Some("Only an autopilot reboot (param1 = 1) is supported"),
        ),
        (
            MAV_CMD_USER_1,
            [9.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            Some("Experiment refused: kind 9 is not 1 step, 2 ramp, 3 sine or 4 PRBS"),
        ),
        (
            MAV_CMD_USER_1,
            [1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            MAV_RESULT_DENIED,
            Some("Experiment refused: not armed"),
        ),
        (
            MAV_CMD_DO_DIGICAM_CONTROL,
            [0.0; 7],
            MAV_RESULT_UNSUPPORTED,
            Some("Command MAV_CMD_DO_DIGICAM_CONTROL is not supported"),
        ),
    ];
    for (cmd, p, want, text) in cases {
        let (got, said, _) = command(&mut r, cmd, p);
        assert_eq!(got, want, "{cmd:?} {p:?}");
        match text {
            Some(t) => assert_eq!(said, vec![t.to_string()], "{cmd:?} {p:?}"),
            None => assert!(said.is_empty(), "{cmd:?} {p:?}: {said:?}"),
        }
    }
    // A NaN does not switch the fence off.
    let fence = trikepilot::params::P::FENCE_ENABLE;
    assert_eq!(r.v.autopilot().params().get(fence), 0.0);
    let (got, said, msgs) = command(
        &mut r,
        MAV_CMD_DO_FENCE_ENABLE,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(got, MAV_RESULT_ACCEPTED);
    assert_eq!(said, vec!["Fence enabled".to_string()]);
    assert_eq!(param_values(&msgs, "FENCE_ENABLE"), vec![1.0]);
    command(&mut r, MAV_CMD_DO_FENCE_ENABLE, [0.0; 7]);
    // Home at a given position: accepted, and HOME_POSITION goes out.
    let (got, said, msgs) = command(
        &mut r,
        MAV_CMD_DO_SET_HOME,
        [0.0, 0.0, 0.0, 0.0, 22.3195, 87.3091, 41.0],
    );
    assert_eq!(got, MAV_RESULT_ACCEPTED);
    assert_eq!(said, vec!["Home position set".to_string()]);
    assert!(msgs.iter().any(|m| matches!(
        m,
        MavMessage::HOME_POSITION(h) if (h.latitude - 223_195_000).abs() <= 1
    )));
    // Armed: a reboot is refused.
    assert_eq!(r.arm(), MAV_RESULT_ACCEPTED);
    let (got, said, _) = command(
        &mut r,
        MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(got, MAV_RESULT_DENIED);
    assert!(
        said.contains(&"Reboot refused: vehicle is armed".to_string()),
        "{said:?}"
    );
    assert!(r.v.poll_request().is_none());
}

/// The pre-arm texts ground stations match on, from the typed failures:
/// on a refused ARM (FAILED) and on RUN_PREARM_CHECKS.
#[test]
fn prearm_failures_read_as_before() {
    use MavCmd::*;
    let mut r = Rig::connected();
    let (got, said, _) = command(&mut r, MAV_CMD_RUN_PREARM_CHECKS, [0.0; 7]);
    assert_eq!(got, MavResult::MAV_RESULT_ACCEPTED);
    assert_eq!(said, vec!["PreArm: all checks passed".to_string()]);
    r.param_set("STR_KP", 0.0, ParamKind::Float);
    r.param_set("STR_KI", 0.0, ParamKind::Float);
    r.complete(true);
    assert_eq!(r.arm(), MavResult::MAV_RESULT_FAILED);
    r.tick();
    assert_eq!(
        texts(&r.take()),
        vec!["PreArm: steering loop has no gain".to_string()]
    );
    let (_, said, msgs) = command(&mut r, MAV_CMD_RUN_PREARM_CHECKS, [0.0; 7]);
    assert_eq!(said, vec!["PreArm: steering loop has no gain".to_string()]);
    assert!(msgs.iter().any(|m| matches!(
        m,
        MavMessage::STATUSTEXT(s) if s.severity == MavSeverity::MAV_SEVERITY_CRITICAL
    )));
    // Forced arming skips the checks (param2 21196).
    let (got, _, _) = command(
        &mut r,
        MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(got, MavResult::MAV_RESULT_ACCEPTED);
    assert!(r.v.autopilot().armed());
}
