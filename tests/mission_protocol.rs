#![allow(deprecated)]
//! Missions over MAVLink on virtual time: upload and download by hand (so
//! that items can be dropped, duplicated, abandoned and sent bad on
//! purpose), their errors, MISSION_CURRENT, and driving them in AUTO, RTL
//! and GUIDED on the simulated rover. The end-to-end suite keeps what only
//! a real process shows: the mission surviving a restart and SIGKILL, and
//! an upload at `--speedup MAX` timed by the ground station's clock.
//!
//! The protocol tests of the end-to-end suite ran in real time and the
//! driving tests at `--speedup 5`; every wall-clock wait is here the
//! vehicle time it allowed.
//!
//! Each test and the end-to-end test(s) it replaces (every assertion kept),
//! from `tests/e2e/test_mission.py`:
//! - `every_mission_file_round_trips` ← `test_round_trip_of_every_mission_file[*]`
//! - `mission_current_reports_total_and_state` ← `test_mission_current_reports_total_and_state`
//! - `five_thousand_items` ← `test_five_thousand_items`
//! - `dropped_items_are_re_requested` ← `test_dropped_items_are_re_requested`
//! - `duplicate_items_are_ignored` ← `test_duplicate_items_are_ignored`
//! - `an_abandoned_upload_times_out_and_changes_nothing` ←
//!   `test_abandoned_upload_times_out_and_changes_nothing`
//! - `a_bad_item_gets_the_right_result` ← `test_bad_item_gets_the_right_result[*]`
//! - `no_space` ← `test_no_space`
//! - `an_upload_of_every_type_at_once_is_unsupported` ← `test_fence_and_rally_uploads_unsupported`
//!   (fence and rally uploads are supported now: `tests/fence_protocol.rs`)
//! - `a_second_ground_station_is_denied_mid_upload` ← `test_second_ground_station_is_denied_mid_upload`
//! - `clear_all_and_set_current` ← `test_clear_all_and_set_current`
//! - `an_item_out_of_sequence_without_an_upload` ← `test_item_out_of_sequence_without_upload`
//! - `auto_reaches_every_waypoint_in_order` ←
//!   `test_auto_reaches_every_waypoint_in_order[square_20m|figure_eight]`
//! - `rtl_returns_within_a_metre_of_home` ← `test_rtl_returns_within_a_metre_of_home`
//! - `a_guided_target_is_reached` ←
//!   `test_guided_target_is_reached[position_target|reposition|mission_item_current_2|local_ned]`
//! - `do_change_speed_is_tracked` ← `test_do_change_speed_is_tracked`
//! - `a_guided_velocity_lapses_and_nav_controller_output` ←
//!   `test_guided_velocity_lapses_and_nav_controller_output`

mod common;

use common::{repo_file, text_of, Rig, GCS};
use std::collections::HashMap;
use trikepilot::gcs::mav::*;
use trikepilot::gcs::signing::Signing;
use MavCmd::*;
use MavMissionResult::*;
use MavResult::*;

const HOME: (f64, f64) = (22.3190, 87.3091);

const AUTO: f32 = 10.0;
const RTL: f32 = 11.0;
const GUIDED: u32 = 15;

/// Vehicle seconds per wall second of the end-to-end driving tests.
const X: f64 = 5.0;

const NAV_WAYPOINT: u16 = 16;
const FRAME_GLOBAL_RELATIVE_ALT: u8 = 3;

/// A mission item as numbers (item 0 is home).
#[derive(Debug, Clone, PartialEq)]
struct Item {
    seq: u16,
    frame: u8,
    command: u16,
    params: [f32; 4],
    x: i32,
    y: i32,
    z: f32,
    autocontinue: u8,
    current: u8,
}

/// Items of a QGC WPL 110 file (item 0 = home).
fn read_wpl(path: &std::path::Path) -> Vec<Item> {
    let text = std::fs::read_to_string(path).expect("mission file");
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    assert!(lines.next().expect("a header").starts_with("QGC WPL 110"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let num = |i: usize| f[i].parse::<f64>().expect("a number");
            Item {
                seq: f[0].parse().expect("seq"),
                frame: f[2].parse().expect("frame"),
                command: f[3].parse().expect("command"),
                params: [num(4) as f32, num(5) as f32, num(6) as f32, num(7) as f32],
                x: (num(8) * 1e7).round() as i32,
                y: (num(9) * 1e7).round() as i32,
                z: num(10) as f32,
                autocontinue: num(11) as u8,
                current: 0,
            }
        })
        .collect()
}

fn waypoint(seq: u16, lat: f64, lon: f64) -> Item {
    Item {
        seq,
        frame: FRAME_GLOBAL_RELATIVE_ALT,
        command: NAV_WAYPOINT,
        params: [0.0; 4],
        x: (lat * 1e7).round() as i32,
        y: (lon * 1e7).round() as i32,
        z: 0.0,
        autocontinue: 1,
        current: 0,
    }
}

fn square() -> Vec<Item> {
    let d = 0.00018;
    let pts = [
        (HOME.0 + d, HOME.1),
        (HOME.0 + d, HOME.1 + d),
        (HOME.0, HOME.1 + d),
        HOME,
    ];
    let mut items = vec![waypoint(0, HOME.0, HOME.1)];
    for (i, (la, lo)) in pts.iter().enumerate() {
        items.push(waypoint(i as u16 + 1, *la, *lo));
    }
    items
}

/// MISSION_ITEM_INT (or the float MISSION_ITEM) carrying `it` as `seq`,
/// with its command and frame numbers as they are (even ones the dialect
/// has no name for).
fn send_item(r: &mut Rig, it: &Item, seq: u16, as_int: bool, current: u8) {
    let p = it.params;
    let msg = if as_int {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            x: it.x,
            y: it.y,
            z: it.z,
            seq,
            command: MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            current,
            autocontinue: it.autocontinue,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    } else {
        MavMessage::MISSION_ITEM(MISSION_ITEM_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            x: (f64::from(it.x) * 1e-7) as f32,
            y: (f64::from(it.y) * 1e-7) as f32,
            z: it.z,
            seq,
            command: MAV_CMD_NAV_WAYPOINT,
            target_system: 1,
            target_component: 1,
            frame: MavFrame::MAV_FRAME_GLOBAL,
            current,
            autocontinue: it.autocontinue,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        })
    };
    // Both layouts: command (u16) at 30, the targets, the frame at 34.
    let c = it.command.to_le_bytes();
    let patch = [c[0], c[1], 1, 1, it.frame];
    let h = mavlink::MavHeader {
        system_id: u32::from(GCS.0),
        component_id: GCS.1,
        sequence: r.next_seq(),
    };
    let bytes = Signing::new(None).encode_patched(h, &msg, 30, &patch);
    r.send_raw(0, &bytes);
}

fn send_count(r: &mut Rig, count: u16, mission_type: MavMissionType) {
    r.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count,
        target_system: 1,
        target_component: 1,
        mission_type,
        opaque_id: 0,
    }));
}

fn is_mission_ack(m: &MavMessage) -> Option<MISSION_ACK_DATA> {
    match m {
        MavMessage::MISSION_ACK(a)
            if a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
        {
            Some(a.clone())
        }
        _ => None,
    }
}

fn mission_ack(r: &mut Rig, since: usize, timeout_s: f64) -> Option<MISSION_ACK_DATA> {
    r.recv_since(since, timeout_s, |m| is_mission_ack(m).is_some())
        .and_then(|m| is_mission_ack(&m))
}

/// Upload `items`, answering each MISSION_REQUEST(_INT) unless
/// `drop(seq, nth request for seq)`: the MISSION_ACK (or None) and the
/// number of requests per seq.
fn upload_with(
    r: &mut Rig,
    items: &[Item],
    drop: impl Fn(u16, u32) -> bool,
    timeout_s: f64,
    as_int: bool,
) -> (Option<MISSION_ACK_DATA>, HashMap<u16, u32>) {
    let m0 = r.mark();
    send_count(
        r,
        items.len() as u16,
        MavMissionType::MAV_MISSION_TYPE_MISSION,
    );
    let mut asked: HashMap<u16, u32> = HashMap::new();
    let mut seen = m0;
    let end = r.t + timeout_s;
    loop {
        let new = r.since(seen);
        seen = r.mark();
        for m in new {
            let (seq, tgt) = match &m {
                MavMessage::MISSION_REQUEST_INT(q) => {
                    (q.seq, (q.target_system, q.target_component))
                }
                MavMessage::MISSION_REQUEST(q) => (q.seq, (q.target_system, q.target_component)),
                _ => {
                    if let Some(a) = is_mission_ack(&m) {
                        return (Some(a), asked);
                    }
                    continue;
                }
            };
            let n = asked.entry(seq).or_insert(0);
            let nth = *n;
            *n += 1;
            assert_eq!(tgt, GCS, "request addressed to {tgt:?}");
            if usize::from(seq) < items.len() && !drop(seq, nth) {
                send_item(r, &items[usize::from(seq)], seq, as_int, 0);
            }
        }
        if r.mark() > seen {
            // Answers to what was just sent: read them before time moves on.
            continue;
        }
        if r.t >= end {
            return (None, asked);
        }
        r.tick();
    }
}

fn upload(r: &mut Rig, items: &[Item]) -> Option<MISSION_ACK_DATA> {
    upload_with(r, items, |_, _| false, 30.0, true).0
}

fn accepted(r: &mut Rig, items: &[Item]) {
    let ack = upload(r, items).expect("no MISSION_ACK");
    assert_eq!(ack.mavtype, MAV_MISSION_ACCEPTED);
}

/// Download the mission (item 0 = home).
fn download_with(r: &mut Rig, as_int: bool) -> Vec<Item> {
    let m0 = r.mark();
    r.send(MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    let cnt = match r.recv_since(m0, 3.0, |m| matches!(m, MavMessage::MISSION_COUNT(_))) {
        Some(MavMessage::MISSION_COUNT(c)) => c,
        _ => panic!("no MISSION_COUNT after MISSION_REQUEST_LIST"),
    };
    assert_eq!((cnt.target_system, cnt.target_component), GCS);
    let mut out = Vec::new();
    for seq in 0..cnt.count {
        let mut got = None;
        for _attempt in 0..3 {
            let m1 = r.mark();
            let q = MISSION_REQUEST_INT_DATA {
                seq,
                target_system: 1,
                target_component: 1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            };
            if as_int {
                r.send(MavMessage::MISSION_REQUEST_INT(q));
            } else {
                r.send(MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                    seq,
                    target_system: 1,
                    target_component: 1,
                    mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
                }));
            }
            got = r.recv_since(m1, 2.0, |m| match m {
                MavMessage::MISSION_ITEM_INT(i) => as_int && i.seq == seq,
                MavMessage::MISSION_ITEM(i) => !as_int && i.seq == seq,
                _ => false,
            });
            if got.is_some() {
                break;
            }
        }
        out.push(match got {
            Some(MavMessage::MISSION_ITEM_INT(i)) => Item {
                seq: i.seq,
                frame: i.frame as u8,
                command: i.command as u16,
                params: [i.param1, i.param2, i.param3, i.param4],
                x: i.x,
                y: i.y,
                z: i.z,
                autocontinue: i.autocontinue,
                current: i.current,
            },
            Some(MavMessage::MISSION_ITEM(i)) => Item {
                seq: i.seq,
                frame: i.frame as u8,
                command: i.command as u16,
                params: [i.param1, i.param2, i.param3, i.param4],
                x: (f64::from(i.x) * 1e7).round() as i32,
                y: (f64::from(i.y) * 1e7).round() as i32,
                z: i.z,
                autocontinue: i.autocontinue,
                current: i.current,
            },
            _ => panic!("no item {seq}"),
        });
    }
    r.send(MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: MAV_MISSION_ACCEPTED,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    }));
    out
}

fn download(r: &mut Rig) -> Vec<Item> {
    download_with(r, true)
}

/// Items 1.. compared (item 0 is home, replaced by the vehicle's home).
fn same_items(got: &[Item], want: &[Item]) {
    assert_eq!(
        got.len(),
        want.len(),
        "{} items, expected {}",
        got.len(),
        want.len()
    );
    for (g, w) in got.iter().zip(want).skip(1) {
        assert_eq!(
            (g.seq, g.frame, g.command, g.x, g.y, g.autocontinue),
            (w.seq, w.frame, w.command, w.x, w.y, w.autocontinue),
            "item {}",
            w.seq
        );
        for (a, b) in g.params.iter().zip(&w.params) {
            assert!(
                (a - b).abs() <= 1e-5 || (a.is_nan() && b.is_nan()),
                "item {}: params {:?} vs {:?}",
                w.seq,
                g.params,
                w.params
            );
        }
        assert!((g.z - w.z).abs() <= 1e-3, "item {}: z", w.seq);
    }
}

fn mission_current(
    r: &mut Rig,
    since: usize,
    timeout_s: f64,
    cond: impl Fn(&MISSION_CURRENT_DATA) -> bool,
) -> Option<MISSION_CURRENT_DATA> {
    match r.recv_since(
        since,
        timeout_s,
        |m| matches!(m, MavMessage::MISSION_CURRENT(c) if cond(c)),
    ) {
        Some(MavMessage::MISSION_CURRENT(c)) => Some(c),
        _ => None,
    }
}

// --- protocol -------------------------------------------------------------

/// A connected vehicle whose disk writes all succeed at once (as the
/// end-to-end suite's real disk did).
fn vehicle() -> Rig {
    let mut r = Rig::connected();
    r.disk_always_succeeds = true;
    r
}

#[test]
fn every_mission_file_round_trips() {
    let mut files: Vec<_> = std::fs::read_dir(repo_file("missions"))
        .expect("missions/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "waypoints"))
        .collect();
    files.sort();
    assert!(!files.is_empty());
    for path in files {
        let mut r = vehicle();
        let items = read_wpl(&path);
        let ack = upload(&mut r, &items).expect("no MISSION_ACK");
        assert_eq!(
            ack.mavtype,
            MAV_MISSION_ACCEPTED,
            "upload of {}",
            path.display()
        );
        let got = download(&mut r);
        same_items(&got, &items);
        // Item 0 carries the vehicle's home.
        assert_eq!(
            (got[0].x, got[0].y),
            ((HOME.0 * 1e7).round() as i32, (HOME.1 * 1e7).round() as i32)
        );
        // Legacy MISSION_REQUEST is answered with MISSION_ITEM (float degrees).
        let legacy = download_with(&mut r, false);
        assert_eq!(legacy.len(), items.len());
        for (g, w) in legacy.iter().zip(&items).skip(1) {
            // one float32 ulp at 90°
            assert!(
                (g.x - w.x).abs() <= 80 && (g.y - w.y).abs() <= 80,
                "{}",
                path.display()
            );
        }
    }
}

#[test]
fn mission_current_reports_total_and_state() {
    let mut r = vehicle();
    let items = square();
    accepted(&mut r, &items);
    let m = r.mark();
    let mc = mission_current(&mut r, m, 3.0, |c| usize::from(c.total) == items.len() - 1)
        .expect("MISSION_CURRENT never showed the new total");
    assert_eq!(mc.mission_state, MissionState::MISSION_STATE_NOT_STARTED);
}

#[test]
fn five_thousand_items() {
    let mut r = vehicle();
    let mut items = vec![waypoint(0, HOME.0, HOME.1)];
    for i in 1..=5000u16 {
        items.push(waypoint(
            i,
            HOME.0 + f64::from(i / 100) * 1e-5,
            HOME.1 + f64::from(i % 100) * 1e-5,
        ));
    }
    let t0 = r.t;
    let ack = upload_with(&mut r, &items, |_, _| false, 120.0, true).0;
    println!("5001 items uploaded in {:.1} s", r.t - t0);
    assert!(
        ack.as_ref()
            .is_some_and(|a| a.mavtype == MAV_MISSION_ACCEPTED),
        "5000-item upload: {ack:?}"
    );
    let m = r.mark();
    r.send(MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        },
    ));
    match r.recv_since(m, 3.0, |m| matches!(m, MavMessage::MISSION_COUNT(_))) {
        Some(MavMessage::MISSION_COUNT(c)) => assert_eq!(c.count, 5001),
        _ => panic!("no MISSION_COUNT"),
    }
    for seq in [1u16, 2500, 5000] {
        let m1 = r.mark();
        r.send(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        }));
        match r.recv_since(
            m1,
            2.0,
            |m| matches!(m, MavMessage::MISSION_ITEM_INT(i) if i.seq == seq),
        ) {
            Some(MavMessage::MISSION_ITEM_INT(i)) => {
                let w = &items[usize::from(seq)];
                assert_eq!((i.x, i.y), (w.x, w.y), "item {seq}");
            }
            _ => panic!("no item {seq}"),
        }
    }
}

#[test]
fn dropped_items_are_re_requested() {
    let mut r = vehicle();
    let items = read_wpl(&repo_file("missions/lawnmower_survey.waypoints"));
    // Ignore the first request for every third item.
    let (ack, asked) = upload_with(
        &mut r,
        &items,
        |seq, nth| seq % 3 == 1 && nth == 0,
        30.0,
        true,
    );
    assert!(
        ack.as_ref()
            .is_some_and(|a| a.mavtype == MAV_MISSION_ACCEPTED),
        "{ack:?}"
    );
    assert!(
        (1..items.len() as u16)
            .step_by(3)
            .all(|s| asked.get(&s).copied().unwrap_or(0) >= 2),
        "re-requests: {asked:?}"
    );
    let got = download(&mut r);
    same_items(&got, &items);
}

#[test]
fn duplicate_items_are_ignored() {
    let mut r = vehicle();
    let items = square();
    let m0 = r.mark();
    send_count(
        &mut r,
        items.len() as u16,
        MavMissionType::MAV_MISSION_TYPE_MISSION,
    );
    for it in &items {
        let s = it.seq;
        assert!(r
            .recv_since(
                m0,
                3.0,
                |m| matches!(m, MavMessage::MISSION_REQUEST_INT(q) if q.seq == s)
            )
            .is_some());
        send_item(&mut r, it, it.seq, true, 0);
        send_item(&mut r, it, it.seq, true, 0); // a retry crossing the next request
    }
    let ack = mission_ack(&mut r, m0, 5.0).expect("MISSION_ACK");
    assert_eq!(ack.mavtype, MAV_MISSION_ACCEPTED, "{ack:?}");
    r.run(0.5);
    let errors: Vec<_> = r
        .since(m0)
        .into_iter()
        .filter(|m| matches!(m, MavMessage::MISSION_ACK(a) if a.mavtype != MAV_MISSION_ACCEPTED))
        .collect();
    assert!(
        errors.is_empty(),
        "duplicates answered with errors: {errors:?}"
    );
}

#[test]
fn an_abandoned_upload_times_out_and_changes_nothing() {
    let mut r = vehicle();
    let old = square();
    accepted(&mut r, &old);
    let m0 = r.mark();
    send_count(&mut r, 10, MavMissionType::MAV_MISSION_TYPE_MISSION);
    r.recv_since(m0, 3.0, |m| matches!(m, MavMessage::MISSION_REQUEST_INT(_)));
    send_item(&mut r, &waypoint(0, HOME.0, HOME.1), 0, true, 0);
    send_item(&mut r, &waypoint(1, HOME.0 + 0.001, HOME.1), 1, true, 0);
    // ... and then the ground station goes away.
    let ack = mission_ack(&mut r, m0, 15.0).expect("abandoned upload never answered");
    assert_eq!(ack.mavtype, MAV_MISSION_OPERATION_CANCELLED);
    let got = download(&mut r);
    same_items(&got, &old);
}

#[test]
fn a_bad_item_gets_the_right_result() {
    type Change = fn(&mut Item);
    let bad: [(&str, Change, MavMissionResult); 8] = [
        (
            "nan param1",
            |i| i.params = [f32::NAN, 0.0, 0.0, 0.0],
            MAV_MISSION_INVALID_PARAM1,
        ),
        (
            "negative acceptance radius",
            |i| i.params = [0.0, -1.0, 0.0, 0.0],
            MAV_MISSION_INVALID_PARAM2,
        ),
        (
            "latitude out of range",
            |i| i.x = 950_000_000,
            MAV_MISSION_INVALID_PARAM5_X,
        ),
        (
            "longitude out of range",
            |i| i.y = -1_850_000_000,
            MAV_MISSION_INVALID_PARAM6_Y,
        ),
        (
            "takeoff",
            |i| i.command = MAV_CMD_NAV_TAKEOFF as u16,
            MAV_MISSION_UNSUPPORTED,
        ),
        (
            "unknown command number",
            |i| i.command = 31999,
            MAV_MISSION_UNSUPPORTED,
        ),
        (
            "local frame",
            |i| i.frame = MavFrame::MAV_FRAME_LOCAL_NED as u8,
            MAV_MISSION_UNSUPPORTED_FRAME,
        ),
        (
            "jump past the end",
            |i| {
                i.command = MAV_CMD_DO_JUMP as u16;
                i.frame = 2;
                i.params = [9.0, 1.0, 0.0, 0.0];
                i.x = 0;
                i.y = 0;
            },
            MAV_MISSION_INVALID_PARAM1,
        ),
    ];
    for (name, change, result) in bad {
        let mut r = vehicle();
        let old = square();
        accepted(&mut r, &old);
        let mut items = square();
        change(&mut items[2]);
        let ack = upload(&mut r, &items).expect("no MISSION_ACK");
        assert_eq!(ack.mavtype, result, "{name}");
        let got = download(&mut r);
        same_items(&got, &old);
    }
}

#[test]
fn no_space() {
    let mut r = vehicle();
    let m0 = r.mark();
    send_count(&mut r, 60000, MavMissionType::MAV_MISSION_TYPE_MISSION);
    let ack = mission_ack(&mut r, m0, 5.0).expect("MISSION_ACK");
    assert_eq!(ack.mavtype, MAV_MISSION_NO_SPACE);
}

/// Fence and rally lists have their own tests (`tests/fence_protocol.rs`);
/// an upload of "all types" at once is not a list the vehicle keeps.
#[test]
fn an_upload_of_every_type_at_once_is_unsupported() {
    let mut r = vehicle();
    let t = MavMissionType::MAV_MISSION_TYPE_ALL;
    let m0 = r.mark();
    send_count(&mut r, 3, t);
    match r.recv_since(
        m0,
        3.0,
        |m| matches!(m, MavMessage::MISSION_ACK(a) if a.mission_type == t),
    ) {
        Some(MavMessage::MISSION_ACK(a)) => {
            assert_eq!(a.mavtype, MAV_MISSION_UNSUPPORTED, "{t:?}")
        }
        _ => panic!("no MISSION_ACK for {t:?}"),
    }
}

#[test]
fn a_second_ground_station_is_denied_mid_upload() {
    let mut r = vehicle();
    r.v.link_up(1, false);
    let m0 = r.mark();
    send_count(&mut r, 5, MavMissionType::MAV_MISSION_TYPE_MISSION);
    assert!(r
        .recv_since(m0, 3.0, |m| matches!(m, MavMessage::MISSION_REQUEST_INT(_)))
        .is_some());
    let m1 = r.mark();
    r.send_from(
        1,
        254,
        190,
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: 3,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }),
    );
    let ack = r
        .recv_since(m1, 3.0, |m| {
            matches!(m, MavMessage::MISSION_ACK(a) if (a.target_system, a.target_component) == (254, 190))
        })
        .and_then(|m| is_mission_ack(&m))
        .expect("a MISSION_ACK to the second ground station");
    assert_eq!(ack.mavtype, MAV_MISSION_DENIED, "{ack:?}");
    // The first upload carries on.
    accepted(&mut r, &square());
}

#[test]
fn clear_all_and_set_current() {
    let mut r = vehicle();
    accepted(&mut r, &square());
    let m0 = r.mark();
    r.send(MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
        seq: 3,
        target_system: 1,
        target_component: 1,
    }));
    assert!(mission_current(&mut r, m0, 3.0, |c| c.seq == 3).is_some());
    let a = r
        .ack_within(MAV_CMD_DO_SET_MISSION_CURRENT, &[2.0, 0.0], 3.0)
        .expect("COMMAND_ACK");
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    let a = r
        .ack_within(MAV_CMD_DO_SET_MISSION_CURRENT, &[99.0, 0.0], 3.0)
        .expect("COMMAND_ACK");
    assert_eq!(a.result, MAV_RESULT_DENIED);
    let m0 = r.mark();
    r.send(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
    }));
    let ack = mission_ack(&mut r, m0, 5.0).expect("MISSION_ACK");
    assert_eq!(ack.mavtype, MAV_MISSION_ACCEPTED);
    assert_eq!(download(&mut r).len(), 1); // only home
    let m = r.mark();
    assert!(mission_current(&mut r, m, 3.0, |c| c.mission_state
        == MissionState::MISSION_STATE_NO_MISSION)
    .is_some());
    let a = r
        .ack_within(MAV_CMD_DO_SET_MODE, &[1.0, AUTO], 3.0)
        .expect("COMMAND_ACK");
    assert_ne!(
        a.result, MAV_RESULT_ACCEPTED,
        "AUTO accepted without a mission"
    );
}

#[test]
fn an_item_out_of_sequence_without_an_upload() {
    let mut r = vehicle();
    accepted(&mut r, &square());
    let m0 = r.mark();
    send_item(&mut r, &waypoint(2, HOME.0 + 0.0001, HOME.1), 2, true, 0); // no MISSION_COUNT first
    let ack = mission_ack(&mut r, m0, 5.0).expect("MISSION_ACK");
    assert_eq!(ack.mavtype, MAV_MISSION_INVALID_SEQUENCE, "{ack:?}");
    let got = download(&mut r);
    same_items(&got, &square());
}

// --- driving ------------------------------------------------------------------

/// A vehicle for driving, every disk write succeeding; `--mission` or none.
fn drive(mission: Option<&str>) -> Rig {
    let mut r = Rig::new(trikepilot::params::ParamStore::new());
    r.disk_always_succeeds = true;
    if let Some(m) = mission {
        r.set_mission_file(&repo_file(m));
    }
    r.run(2.0);
    assert!(r.v.autopilot().board_healthy(), "board connects in 2 s");
    r
}

fn arm(r: &mut Rig) {
    let a = r
        .ack_within(MAV_CMD_COMPONENT_ARM_DISARM, &[1.0], 3.0 * X)
        .expect("arm: no COMMAND_ACK");
    assert_eq!(a.result, MAV_RESULT_ACCEPTED, "arm: {a:?}");
}

fn set_mode(r: &mut Rig, mode: f32) -> MavResult {
    r.ack_within(MAV_CMD_DO_SET_MODE, &[1.0, mode], 3.0 * X)
        .expect("DO_SET_MODE: no COMMAND_ACK")
        .result
}

/// The next GLOBAL_POSITION_INT (lat, lon in degrees).
fn position(r: &mut Rig) -> (f64, f64) {
    match r.recv(3.0 * X, |m| matches!(m, MavMessage::GLOBAL_POSITION_INT(_))) {
        Some(MavMessage::GLOBAL_POSITION_INT(p)) => {
            (f64::from(p.lat) * 1e-7, f64::from(p.lon) * 1e-7)
        }
        _ => panic!("no GLOBAL_POSITION_INT"),
    }
}

fn groundspeed(r: &mut Rig) -> f32 {
    match r.recv(2.0 * X, |m| matches!(m, MavMessage::VFR_HUD(_))) {
        Some(MavMessage::VFR_HUD(h)) => h.groundspeed,
        _ => panic!("no VFR_HUD"),
    }
}

fn dist_m(a: (f64, f64), b: (f64, f64)) -> f64 {
    let dn = (a.0 - b.0) * 111_320.0;
    let de = (a.1 - b.1) * 111_320.0 * a.0.to_radians().cos();
    dn.hypot(de)
}

const POSITION_MASK: u16 = 0b110111111000;
const VELOCITY_MASK: u16 = 0b110111000111;

fn global_target(r: &mut Rig, frame: MavFrame, lat: i32, lon: i32) {
    r.send(MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
        SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int: lat,
            lon_int: lon,
            type_mask: PositionTargetTypemask::from_bits_truncate(POSITION_MASK),
            target_system: 1,
            target_component: 1,
            coordinate_frame: frame,
            ..Default::default()
        },
    ));
}

fn local_target(r: &mut Rig, mask: u16, north: f32, east: f32, vx: f32) {
    r.send(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            x: north,
            y: east,
            vx,
            type_mask: PositionTargetTypemask::from_bits_truncate(mask),
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        },
    ));
}

fn vfr_speeds(msgs: &[MavMessage]) -> Vec<f32> {
    msgs.iter()
        .filter_map(|m| match m {
            MavMessage::VFR_HUD(h) => Some(h.groundspeed),
            _ => None,
        })
        .collect()
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len() as f32
}

#[test]
fn auto_reaches_every_waypoint_in_order() {
    for name in ["square_20m", "figure_eight"] {
        let file = format!("missions/{name}.waypoints");
        let items = read_wpl(&repo_file(&file));
        let mut r = drive(Some(&file));
        arm(&mut r);
        let m0 = r.mark();
        assert_eq!(set_mode(&mut r, AUTO), MAV_RESULT_ACCEPTED);
        assert!(
            r.text_since(m0, "Mission complete", 150.0).is_some(),
            "{name}: no 'Mission complete'"
        );
        r.run(1.5 * X);
        let sent = r.since(m0);
        let reached: Vec<u16> = sent
            .iter()
            .filter_map(|m| match m {
                MavMessage::MISSION_ITEM_REACHED(x) => Some(x.seq),
                _ => None,
            })
            .collect();
        let nav: Vec<u16> = items[1..]
            .iter()
            .filter(|i| i.command == NAV_WAYPOINT)
            .map(|i| i.seq)
            .collect();
        assert_eq!(reached, nav, "{name}");
        let texts: Vec<String> = sent
            .iter()
            .filter_map(|m| match m {
                MavMessage::STATUSTEXT(s) => Some(text_of(s)),
                _ => None,
            })
            .filter(|t| t.starts_with("Reached waypoint"))
            .collect();
        let want: Vec<String> = nav
            .iter()
            .map(|n| format!("Reached waypoint #{n}"))
            .collect();
        assert_eq!(texts, want, "{name}");
        let m = r.mark();
        assert!(
            mission_current(&mut r, m, 3.0 * X, |c| c.mission_state
                == MissionState::MISSION_STATE_COMPLETE)
            .is_some(),
            "{name}: MISSION_CURRENT never said COMPLETE"
        );
        // It holds at the end: speed settles to zero.
        r.run(2.0 * X);
        assert!(groundspeed(&mut r) < 0.1, "{name}");
        // Every waypoint passed within WP_RADIUS (closest approach from the
        // position stream).
        let track: Vec<(f64, f64)> = r
            .since(m0)
            .iter()
            .filter_map(|m| match m {
                MavMessage::GLOBAL_POSITION_INT(p) => {
                    Some((f64::from(p.lat) * 1e-7, f64::from(p.lon) * 1e-7))
                }
                _ => None,
            })
            .collect();
        for it in &items[1..] {
            let wp = (f64::from(it.x) * 1e-7, f64::from(it.y) * 1e-7);
            let closest = track
                .iter()
                .map(|p| dist_m(*p, wp))
                .fold(f64::INFINITY, f64::min);
            // + stream spacing
            assert!(
                closest < 1.0 + 0.5,
                "{name}: waypoint {}: closest approach {closest:.2} m",
                it.seq
            );
        }
    }
}

#[test]
fn rtl_returns_within_a_metre_of_home() {
    let mut r = drive(None);
    let home = position(&mut r);
    arm(&mut r);
    assert_eq!(set_mode(&mut r, GUIDED as f32), MAV_RESULT_ACCEPTED);
    let target = (home.0 + 0.00015, home.1 + 0.0001); // ~20 m away
    global_target(
        &mut r,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        (target.0 * 1e7) as i32,
        (target.1 * 1e7) as i32,
    );
    let end = r.t + 60.0;
    while r.t < end && dist_m(position(&mut r), target) > 1.5 {}
    assert!(
        dist_m(position(&mut r), target) <= 1.5,
        "GUIDED target not reached"
    );
    assert_eq!(set_mode(&mut r, RTL), MAV_RESULT_ACCEPTED);
    let end = r.t + 60.0;
    while r.t < end {
        let gs = groundspeed(&mut r);
        if dist_m(position(&mut r), home) < 1.0 && gs < 0.05 {
            break;
        }
    }
    r.run(1.0 * X);
    let d = dist_m(position(&mut r), home);
    assert!(d < 1.0, "RTL ended {d:.2} m from home");
}

#[test]
fn a_guided_target_is_reached() {
    for how in [
        "position_target",
        "reposition",
        "mission_item_current_2",
        "local_ned",
    ] {
        let mut r = drive(None);
        let home = position(&mut r);
        arm(&mut r);
        if how != "reposition" {
            assert_eq!(
                set_mode(&mut r, GUIDED as f32),
                MAV_RESULT_ACCEPTED,
                "{how}"
            );
        }
        let (north, east) = (15.0, -10.0);
        let target = (
            home.0 + north / 111_320.0,
            home.1 + east / (111_320.0 * home.0.to_radians().cos()),
        );
        let (lat, lon) = (
            (target.0 * 1e7).round() as i32,
            (target.1 * 1e7).round() as i32,
        );
        match how {
            "position_target" => global_target(&mut r, MavFrame::MAV_FRAME_GLOBAL_INT, lat, lon),
            "local_ned" => local_target(&mut r, POSITION_MASK, north as f32, east as f32, 0.0),
            "reposition" => {
                let m0 = r.mark();
                r.send(MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                    param1: -1.0,
                    param2: 1.0, // MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
                    x: lat,
                    y: lon,
                    command: MAV_CMD_DO_REPOSITION,
                    target_system: 1,
                    target_component: 1,
                    frame: MavFrame::MAV_FRAME_GLOBAL,
                    ..Default::default()
                }));
                match r.recv_since(m0, 3.0 * X, |m| {
                    matches!(m, MavMessage::COMMAND_ACK(a) if a.command == MAV_CMD_DO_REPOSITION)
                }) {
                    Some(MavMessage::COMMAND_ACK(a)) => assert_eq!(a.result, MAV_RESULT_ACCEPTED, "{a:?}"),
                    _ => panic!("no COMMAND_ACK for DO_REPOSITION"),
                }
                assert!(r
                    .heartbeat_since(m0, 3.0 * X, |h| h.custom_mode == GUIDED)
                    .is_some());
            }
            _ => {
                let m0 = r.mark();
                let it = Item {
                    frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT as u8,
                    x: lat,
                    y: lon,
                    ..waypoint(0, 0.0, 0.0)
                };
                send_item(&mut r, &it, 0, true, 2);
                let ack = mission_ack(&mut r, m0, 5.0 * X).expect("MISSION_ACK");
                assert_eq!(ack.mavtype, MAV_MISSION_ACCEPTED, "{ack:?}");
            }
        }
        let end = r.t + 60.0;
        let mut d = f64::INFINITY;
        while r.t < end {
            d = dist_m(position(&mut r), target);
            let gs = groundspeed(&mut r);
            if d < 1.0 && gs < 0.05 {
                break;
            }
        }
        assert!(d < 1.0, "{how}: stopped {d:.2} m from the target");
    }
}

#[test]
fn do_change_speed_is_tracked() {
    // A long straight leg, then change the speed mid-leg.
    let items = [
        waypoint(0, HOME.0, HOME.1),
        waypoint(1, HOME.0 + 0.0012, HOME.1), // ~133 m North
    ];
    let mut r = drive(None);
    accepted(&mut r, &items);
    arm(&mut r);
    assert_eq!(set_mode(&mut r, AUTO), MAV_RESULT_ACCEPTED);
    for speed in [1.5f32, 3.0] {
        let a = r
            .ack_within(MAV_CMD_DO_CHANGE_SPEED, &[1.0, speed, -1.0, 0.0], 3.0 * X)
            .expect("COMMAND_ACK");
        assert_eq!(a.result, MAV_RESULT_ACCEPTED);
        r.run(5.0); // settle
        let m0 = r.mark();
        r.run(6.0);
        let speeds = vfr_speeds(&r.since(m0));
        assert!(!speeds.is_empty(), "no VFR_HUD");
        let mean = mean(&speeds);
        assert!(
            (mean - speed).abs() <= 0.1,
            "DO_CHANGE_SPEED {speed}: mean speed {mean:.3} m/s ({speeds:?})"
        );
    }
}

#[test]
fn a_guided_velocity_lapses_and_nav_controller_output() {
    let mut r = drive(None);
    arm(&mut r);
    assert_eq!(set_mode(&mut r, GUIDED as f32), MAV_RESULT_ACCEPTED);
    let end = r.t + 4.0;
    while r.t < end {
        // refreshed for 4 s: 1 m/s North
        local_target(&mut r, VELOCITY_MASK, 0.0, 0.0, 1.0);
        r.run(0.5);
    }
    let gs = groundspeed(&mut r);
    assert!(gs > 0.7, "velocity target not followed: {gs}");
    let m0 = r.mark();
    // No refresh: the target lapses after 3 s, then the rover (no brakes,
    // no reverse by default) coasts down with the plant's slow pole.
    r.run(3.5);
    let modes: std::collections::BTreeSet<u32> = r
        .since(m0)
        .iter()
        .filter_map(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.custom_mode),
            _ => None,
        })
        .collect();
    assert_eq!(modes, [GUIDED].into_iter().collect());
    r.run(8.0);
    let gs = groundspeed(&mut r);
    assert!(gs < 0.1, "velocity target did not lapse: {gs}");
    // A position target far away, then NAV_CONTROLLER_OUTPUT reports it.
    let home = position(&mut r);
    let target = (home.0 + 30.0 / 111_320.0, home.1);
    global_target(
        &mut r,
        MavFrame::MAV_FRAME_GLOBAL_INT,
        (target.0 * 1e7) as i32,
        (target.1 * 1e7) as i32,
    );
    r.run(1.0 * X);
    let nco = match r.recv(2.0 * X, |m| {
        matches!(m, MavMessage::NAV_CONTROLLER_OUTPUT(_))
    }) {
        Some(MavMessage::NAV_CONTROLLER_OUTPUT(n)) => n,
        _ => panic!("no NAV_CONTROLLER_OUTPUT"),
    };
    let d = dist_m(position(&mut r), target);
    assert!((f64::from(nco.wp_dist) - d).abs() < 3.0, "{nco:?}");
    let bearing = ((i32::from(nco.target_bearing) + 180).rem_euclid(360)) - 180;
    assert!(
        bearing.abs() < 15,
        "bearing to a point North: {}",
        nco.target_bearing
    );
    // DO_CHANGE_SPEED works in GUIDED too.
    let a = r
        .ack_within(MAV_CMD_DO_CHANGE_SPEED, &[1.0, 1.2, -1.0, 0.0], 3.0 * X)
        .expect("COMMAND_ACK");
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    r.run(4.0);
    let m1 = r.mark();
    r.run(3.0);
    let speeds = vfr_speeds(&r.since(m1));
    assert!(
        !speeds.is_empty() && (mean(&speeds) - 1.2).abs() <= 0.1,
        "{speeds:?}"
    );
}
