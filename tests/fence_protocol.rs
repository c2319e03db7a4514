#![allow(deprecated)]
//! Fences and rally points over MAVLink on virtual time: uploads and
//! downloads of MAV_MISSION_TYPE_FENCE and MAV_MISSION_TYPE_RALLY (atomic,
//! answered with the right MAV_MISSION_RESULT only once the list is on
//! disk, count 0 and MISSION_CLEAR_ALL clearing), invalid shapes refused
//! with the item named, the lists surviving a restart, and the fence
//! enforced on the simulated rover: pre-arm, missions and GUIDED targets
//! refused, a breach stopped before the line (true position), RTL to the
//! nearest rally point.

mod common;

use common::{whole_texts, Rig, GCS, GUIDED, HOME};
use trikepilot::gcs::mav::*;
use trikepilot::mission::MissionItem;
use trikepilot::params::ParamStore;
use trikepilot::vehicle::Mode;
use MavCmd::*;
use MavMissionResult::*;
use MavResult::*;

const FENCE: MavMissionType = MavMissionType::MAV_MISSION_TYPE_FENCE;
const RALLY: MavMissionType = MavMissionType::MAV_MISSION_TYPE_RALLY;
const MISSION: MavMissionType = MavMissionType::MAV_MISSION_TYPE_MISSION;

const RTL: f32 = 11.0;
const HOLD: f32 = 4.0;

/// One list item: command, param1, position (m north, east of home).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Item {
    command: MavCmd,
    p1: f32,
    north_m: f64,
    east_m: f64,
}

fn item(command: MavCmd, p1: f32, north_m: f64, east_m: f64) -> Item {
    Item {
        command,
        p1,
        north_m,
        east_m,
    }
}

/// A square zone, its south-west corner `n0`, `e0` (m from home).
fn square(command: MavCmd, n0: f64, e0: f64, side: f64) -> Vec<Item> {
    [(0.0, 0.0), (0.0, side), (side, side), (side, 0.0)]
        .iter()
        .map(|(dn, de)| item(command, 4.0, n0 + dn, e0 + de))
        .collect()
}

/// A 100 m field around home with a 20 m pond 30 m north of it, a
/// 5 m-radius tree 30 m east, and a return point (as QGroundControl draws).
fn field() -> Vec<Item> {
    let mut items = square(
        MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        -50.0,
        -50.0,
        100.0,
    );
    items.extend(square(
        MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        20.0,
        -10.0,
        20.0,
    ));
    items.push(item(MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 5.0, 0.0, 30.0));
    items.push(item(MAV_CMD_NAV_FENCE_RETURN_POINT, 0.0, -5.0, 0.0));
    items
}

fn e7(north_m: f64, east_m: f64) -> (i32, i32) {
    let g = HOME.offset(north_m, east_m);
    (
        (g.lat_deg * 1e7).round() as i32,
        (g.lon_deg * 1e7).round() as i32,
    )
}

fn send_item(r: &mut Rig, t: MavMissionType, seq: u16, it: &Item) {
    let (x, y) = e7(it.north_m, it.east_m);
    r.send(MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
        param1: it.p1,
        x,
        y,
        z: 0.0,
        seq,
        command: it.command,
        target_system: 1,
        target_component: 1,
        frame: MavFrame::MAV_FRAME_GLOBAL_INT,
        current: 0,
        autocontinue: 1,
        mission_type: t,
        ..Default::default()
    }));
}

fn ack_of(t: MavMissionType) -> impl Fn(&MavMessage) -> Option<MISSION_ACK_DATA> {
    move |m| match m {
        MavMessage::MISSION_ACK(a) if a.mission_type == t => Some(a.clone()),
        _ => None,
    }
}

/// Upload `items` as list `t`, answering every request; the MISSION_ACK
/// within `timeout_s`, and the requests' types.
fn upload_for(
    r: &mut Rig,
    t: MavMissionType,
    items: &[Item],
    timeout_s: f64,
) -> (Option<MISSION_ACK_DATA>, Vec<MavMissionType>) {
    let mut seen = r.mark();
    r.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: items.len() as u16,
        target_system: 1,
        target_component: 1,
        mission_type: t,
        opaque_id: 0,
    }));
    let mut types = Vec::new();
    let end = r.t + timeout_s;
    loop {
        let new = r.since(seen);
        seen = r.mark();
        for m in new {
            match &m {
                MavMessage::MISSION_REQUEST_INT(q) => {
                    assert_eq!((q.target_system, q.target_component), GCS);
                    types.push(q.mission_type);
                    if let Some(it) = items.get(usize::from(q.seq)) {
                        send_item(r, t, q.seq, it);
                    }
                }
                _ => {
                    if let Some(a) = ack_of(t)(&m) {
                        return (Some(a), types);
                    }
                }
            }
        }
        if r.mark() > seen {
            continue;
        }
        if r.t >= end {
            return (None, types);
        }
        r.tick();
    }
}

fn upload(r: &mut Rig, t: MavMissionType, items: &[Item]) -> MavMissionResult {
    upload_for(r, t, items, 10.0)
        .0
        .expect("no MISSION_ACK")
        .mavtype
}

/// Download list `t`: the MISSION_COUNT's opaque id and the items.
fn download(r: &mut Rig, t: MavMissionType) -> (u32, Vec<MISSION_ITEM_INT_DATA>) {
    let m0 = r.mark();
    r.send(MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type: t,
        },
    ));
    let c = match r.recv_since(
        m0,
        3.0,
        |m| matches!(m, MavMessage::MISSION_COUNT(c) if c.mission_type == t),
    ) {
        Some(MavMessage::MISSION_COUNT(c)) => c,
        _ => panic!("no MISSION_COUNT for {t:?}"),
    };
    let mut out = Vec::new();
    for seq in 0..c.count {
        let m1 = r.mark();
        r.send(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: t,
        }));
        match r.recv_since(
            m1,
            2.0,
            |m| matches!(m, MavMessage::MISSION_ITEM_INT(i) if i.seq == seq),
        ) {
            Some(MavMessage::MISSION_ITEM_INT(i)) => {
                assert_eq!(i.mission_type, t);
                out.push(i);
            }
            _ => panic!("no item {seq} of {t:?}"),
        }
    }
    (c.opaque_id, out)
}

fn same(got: &[MISSION_ITEM_INT_DATA], want: &[Item]) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        let (x, y) = e7(w.north_m, w.east_m);
        assert_eq!(
            (g.command, g.param1, g.x, g.y, g.frame),
            (w.command, w.p1, x, y, MavFrame::MAV_FRAME_GLOBAL_INT),
            "item {}",
            g.seq
        );
    }
}

/// Whether the vehicle said `needle` (in one STATUSTEXT, chunks joined)
/// since `mark`, waiting up to 1 s.
fn said(r: &mut Rig, mark: usize, needle: &str) -> bool {
    let end = r.t + 1.0;
    loop {
        if whole_texts(&r.since(mark))
            .iter()
            .any(|t| t.contains(needle))
        {
            return true;
        }
        if r.t >= end {
            eprintln!("not said: {needle:?} in {:?}", whole_texts(&r.since(mark)));
            return false;
        }
        r.tick();
    }
}

fn vehicle() -> Rig {
    let mut r = Rig::connected();
    r.disk_always_succeeds = true;
    r
}

fn rally() -> Vec<Item> {
    vec![
        item(MAV_CMD_NAV_RALLY_POINT, 0.0, 0.0, -40.0),
        item(MAV_CMD_NAV_RALLY_POINT, 0.0, 45.0, 20.0),
    ]
}

#[test]
fn fence_and_rally_lists_round_trip() {
    let mut r = vehicle();
    let (ack, types) = upload_for(&mut r, FENCE, &field(), 10.0);
    let ack = ack.expect("MISSION_ACK");
    assert_eq!(ack.mavtype, MAV_MISSION_ACCEPTED);
    assert!(types.iter().all(|t| *t == FENCE), "{types:?}");
    assert_ne!(ack.opaque_id, 0);
    assert_eq!(upload(&mut r, RALLY, &rally()), MAV_MISSION_ACCEPTED);
    let ap = r.v.autopilot();
    assert_eq!(ap.fence().zones.len(), 3);
    assert!(ap.fence().return_point.is_some());
    let (id, got) = download(&mut r, FENCE);
    same(&got, &field());
    assert_eq!(id, ack.opaque_id);
    let (rid, got) = download(&mut r, RALLY);
    same(&got, &rally());
    assert_ne!(rid, 0);
    // The mission is untouched (only home), and MISSION_CURRENT carries the
    // lists' ids.
    assert_eq!(download(&mut r, MISSION).1.len(), 1);
    let m0 = r.mark();
    let c = match r.recv_since(m0, 3.0, |m| matches!(m, MavMessage::MISSION_CURRENT(_))) {
        Some(MavMessage::MISSION_CURRENT(c)) => c,
        _ => panic!("no MISSION_CURRENT"),
    };
    assert_eq!((c.fence_id, c.rally_points_id), (id, rid));
    // Past the end: out of sequence.
    let m1 = r.mark();
    r.send(MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq: 99,
        target_system: 1,
        target_component: 1,
        mission_type: FENCE,
    }));
    let a = r
        .recv_since(m1, 2.0, |m| ack_of(FENCE)(m).is_some())
        .and_then(|m| ack_of(FENCE)(&m))
        .expect("MISSION_ACK");
    assert_eq!(a.mavtype, MAV_MISSION_INVALID_SEQUENCE);
}

#[test]
fn the_ack_waits_for_the_disk_and_the_lists_survive_a_restart() {
    let mut r = Rig::connected();
    // The disk holds writes back: no ACK until the fence is stored.
    let (ack, _) = upload_for(&mut r, FENCE, &field(), 2.0);
    assert!(ack.is_none(), "ACK before the fence was on disk: {ack:?}");
    let m0 = r.mark();
    r.complete(true);
    let a = r
        .recv_since(m0, 1.0, |m| ack_of(FENCE)(m).is_some())
        .and_then(|m| ack_of(FENCE)(&m))
        .expect("ACK once stored");
    assert_eq!(a.mavtype, MAV_MISSION_ACCEPTED);
    // A failed save is answered with an error (the fence is in use).
    let (ack, _) = upload_for(&mut r, RALLY, &rally(), 2.0);
    assert!(ack.is_none());
    let m1 = r.mark();
    r.complete(false);
    let a = r
        .recv_since(m1, 1.0, |m| ack_of(RALLY)(m).is_some())
        .and_then(|m| ack_of(RALLY)(&m))
        .expect("ACK after the failed save");
    assert_eq!(a.mavtype, MAV_MISSION_ERROR);
    assert!(said(&mut r, m1, "Cannot save rally.waypoints"));
    r.run(6.0); // saved again on the retry
    r.complete(true);
    // What is on disk boots a new vehicle with the same lists.
    let file = |r: &Rig, f| -> Vec<MissionItem> {
        let bytes = r.disk.get(&f).cloned().flatten().expect("stored");
        trikepilot::mission::wpl::parse_list(&String::from_utf8(bytes).expect("text"))
            .expect("a list")
    };
    let fence = file(&r, trikepilot::endpoint::StateFile::Fence);
    let rally_items = file(&r, trikepilot::endpoint::StateFile::Rally);
    assert_eq!(fence, r.v.autopilot().fence_items());
    assert_eq!(rally_items.len(), 2);
    let mut again = Rig::connected();
    again.v.load_fence_and_rally(Some(fence), Some(rally_items));
    again.disk_always_succeeds = true;
    same(&download(&mut again, FENCE).1, &field());
    same(&download(&mut again, RALLY).1, &rally());
    assert_eq!(again.v.autopilot().fence().zones.len(), 3);
    // Count 0 clears the fence alone; CLEAR_ALL of every type the rest.
    assert_eq!(upload(&mut again, FENCE, &[]), MAV_MISSION_ACCEPTED);
    assert_eq!(download(&mut again, FENCE).1.len(), 0);
    assert_eq!(download(&mut again, RALLY).1.len(), 2);
    again.send(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
    }));
    again.run(0.5);
    assert_eq!(download(&mut again, RALLY).1.len(), 0);
    assert_eq!(
        again.disk.get(&trikepilot::endpoint::StateFile::Rally),
        Some(&None)
    );
}

#[test]
fn invalid_shapes_are_refused_with_the_item_and_change_nothing() {
    let mut r = vehicle();
    assert_eq!(upload(&mut r, FENCE, &field()), MAV_MISSION_ACCEPTED);
    let before = r.v.autopilot().fence_items().to_vec();
    let incl = MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION;
    let excl = MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION;
    // Param1 says 4, three vertices follow before a circle.
    let mut short = square(incl, 0.0, 0.0, 10.0);
    short.pop();
    short.push(item(MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 50.0, 0.0, 0.0));
    // A bow tie after a valid zone: item 4 starts it.
    let mut bow = square(incl, -50.0, -50.0, 100.0);
    let mut tie = square(excl, 0.0, 0.0, 10.0);
    tie.swap(2, 3);
    bow.extend(tie);
    let two = vec![item(excl, 2.0, 0.0, 0.0), item(excl, 2.0, 5.0, 5.0)];
    let wp = vec![item(MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0)];
    let zero_radius = vec![item(MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 0.0, 5.0, 5.0)];
    let cases: [(&[Item], MavMissionResult, &str); 5] = [
        (
            &short,
            MAV_MISSION_INVALID_PARAM1,
            "Fence item 0 refused: polygon of 4 vertices, but 3 follow",
        ),
        (
            &bow,
            MAV_MISSION_INVALID,
            "Fence item 4 refused: edges 1 and 3 cross (the polygon is self-intersecting)",
        ),
        (
            &two,
            MAV_MISSION_INVALID_PARAM1,
            "Fence item 0 refused: a polygon needs at least 3 vertices, it has 2",
        ),
        (
            &wp,
            MAV_MISSION_UNSUPPORTED,
            "Fence item 0 refused: command 16 is not supported",
        ),
        (
            &zero_radius,
            MAV_MISSION_INVALID_PARAM1,
            "Fence item 0 refused: a circle's radius must be positive",
        ),
    ];
    for (items, result, text) in cases {
        let m0 = r.mark();
        assert_eq!(upload(&mut r, FENCE, items), result, "{text}");
        assert!(said(&mut r, m0, text), "{text}");
        assert_eq!(r.v.autopilot().fence_items(), &before[..], "{text}");
    }
    // A rally list with a fence item in it.
    let m0 = r.mark();
    let bad = [item(MAV_CMD_NAV_FENCE_RETURN_POINT, 0.0, 1.0, 1.0)];
    assert_eq!(upload(&mut r, RALLY, &bad), MAV_MISSION_UNSUPPORTED);
    assert!(said(&mut r, m0, "Rally item 0 refused"));
    // Too many.
    let m1 = r.mark();
    r.send(MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 10_000,
        target_system: 1,
        target_component: 1,
        mission_type: FENCE,
        opaque_id: 0,
    }));
    let a = r
        .recv_since(m1, 2.0, |m| ack_of(FENCE)(m).is_some())
        .and_then(|m| ack_of(FENCE)(&m))
        .expect("MISSION_ACK");
    assert_eq!(a.mavtype, MAV_MISSION_NO_SPACE);
}

// --- enforcement on the simulated rover ---------------------------------------

fn set(r: &mut Rig, name: &str, v: f32) {
    let pv = r.set_param(name, v).expect("PARAM_VALUE");
    assert_eq!(pv.param_value, v, "{name}");
}

fn fenced(items: &[Item]) -> Rig {
    let mut r = vehicle();
    set(&mut r, "FENCE_ENABLE", 1.0);
    assert_eq!(upload(&mut r, FENCE, items), MAV_MISSION_ACCEPTED);
    r
}

fn arm(r: &mut Rig) -> COMMAND_ACK_DATA {
    r.ack_within(MAV_CMD_COMPONENT_ARM_DISARM, &[1.0], 3.0)
        .expect("COMMAND_ACK")
}

fn mode(r: &mut Rig, m: f32) -> MavResult {
    r.ack_within(MAV_CMD_DO_SET_MODE, &[1.0, m], 3.0)
        .expect("COMMAND_ACK")
        .result
}

/// The simulated rover's true position (m north, east of where it booted, home).
fn truth_ne(r: &Rig) -> (f64, f64) {
    let t = r.board.board.sim().truth();
    (t.north_m, t.east_m)
}

#[test]
fn arming_is_refused_outside_the_fence_or_too_near_it() {
    // Home inside the pond (an exclusion zone around it).
    let mut r = fenced(&square(
        MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        -10.0,
        -10.0,
        20.0,
    ));
    let m0 = r.mark();
    assert_ne!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    let t = r
        .text_since(m0, "PreArm: vehicle outside fence", 1.0)
        .expect("why");
    r.run(0.2);
    let full = r.full_text(&t);
    assert!(
        full.contains("10.0 m inside the exclusion polygon (fence item 0)"),
        "{full}"
    );
    // Fence off: armed.
    set(&mut r, "FENCE_ENABLE", 0.0);
    assert_eq!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    // 1 m from an inclusion zone's edge: within FENCE_MARGIN (2 m).
    let mut r = fenced(&square(
        MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        -1.0,
        -50.0,
        100.0,
    ));
    let m0 = r.mark();
    assert_ne!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    assert!(said(
        &mut r,
        m0,
        "PreArm: vehicle within 1.0 m of the inclusion polygon"
    ));
    set(&mut r, "FENCE_MARGIN", 0.5);
    assert_eq!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
}

#[test]
fn missions_and_guided_targets_across_a_zone_are_refused() {
    let mut r = fenced(&field());
    // Without routes (OA_TYPE 0): refused rather than routed.
    set(&mut r, "OA_TYPE", 0.0);
    // A mission driving straight through the pond (30 m north).
    let m0 = r.mark();
    r.upload_local(&[
        (MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 45.0, 0.0, [0.0, 0.0]),
    ]);
    let a = r
        .recv_since(m0, 2.0, |m| ack_of(MISSION)(m).is_some())
        .and_then(|m| ack_of(MISSION)(&m))
        .expect("MISSION_ACK");
    assert_eq!(a.mavtype, MAV_MISSION_INVALID);
    assert!(said(
        &mut r,
        m0,
        "Mission refused: the leg to item 2 crosses the exclusion polygon (fence item 4)"
    ));
    assert!(r.v.autopilot().mission().len() <= 1);
    // Around it, 5 m clear of its west edge: accepted.
    let m1 = r.mark();
    r.upload_local(&[
        (MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 10.0, -15.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 45.0, -15.0, [0.0, 0.0]),
    ]);
    let a = r
        .recv_since(m1, 2.0, |m| ack_of(MISSION)(m).is_some())
        .and_then(|m| ack_of(MISSION)(&m))
        .expect("MISSION_ACK");
    assert_eq!(a.mavtype, MAV_MISSION_ACCEPTED);
    // GUIDED: a target beyond the pond is refused, one beside it taken.
    assert_eq!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    assert_eq!(mode(&mut r, GUIDED), MAV_RESULT_ACCEPTED);
    let goto = |r: &mut Rig, n: f64, e: f64| {
        let (x, y) = e7(n, e);
        r.ack_within(
            MAV_CMD_DO_REPOSITION,
            &[-1.0, 0.0, 0.0, 0.0, x as f32 * 1e-7, y as f32 * 1e-7, 0.0],
            3.0,
        )
        .expect("COMMAND_ACK")
        .result
    };
    let m2 = r.mark();
    assert_ne!(goto(&mut r, 45.0, 0.0), MAV_RESULT_ACCEPTED);
    assert!(said(
        &mut r,
        m2,
        "Guided target refused: the way there crosses the exclusion polygon (fence item 4)"
    ));
    assert_ne!(
        goto(&mut r, 0.0, 80.0),
        MAV_RESULT_ACCEPTED,
        "out of the field"
    );
    assert_eq!(goto(&mut r, 0.0, -20.0), MAV_RESULT_ACCEPTED);
}

/// Drive GUIDED at `speed_mps` due north from home towards the pond
/// (20 m north), FENCE_ACTION HOLD: the least true distance to the pond's
/// edge, the breach count, and the text.
fn drive_at_the_pond(speed_mps: f32) -> (f64, u16, String) {
    let (closest, count, text, mode, _) = drive_at_the_pond_with(speed_mps, 2.0, ParamStore::new());
    assert_eq!(mode, trikepilot::vehicle::Mode::Hold);
    (closest, count, text)
}

/// As [`drive_at_the_pond`] with FENCE_ACTION `action` and `params`: also
/// the mode at the end and where the rover ended (m north, east).
fn drive_at_the_pond_with(
    speed_mps: f32,
    action: f32,
    params: ParamStore,
) -> (f64, u16, String, trikepilot::vehicle::Mode, (f64, f64)) {
    let mut r = Rig::connected_with(params);
    r.disk_always_succeeds = true;
    set(&mut r, "FENCE_ENABLE", 1.0);
    assert_eq!(upload(&mut r, FENCE, &field()), MAV_MISSION_ACCEPTED);
    set(&mut r, "FENCE_ACTION", action);
    assert_eq!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    assert_eq!(mode(&mut r, GUIDED), MAV_RESULT_ACCEPTED);
    let m0 = r.mark();
    let mut closest = f64::INFINITY;
    let end = r.t + 40.0;
    let mut next_refresh = r.t;
    while r.t < end {
        if r.t >= next_refresh && r.v.autopilot().mode() == trikepilot::vehicle::Mode::Guided {
            // SET_POSITION_TARGET_LOCAL_NED, velocity only, north.
            r.send(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
                SET_POSITION_TARGET_LOCAL_NED_DATA {
                    target_system: 1,
                    target_component: 1,
                    coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                    type_mask: PositionTargetTypemask::from_bits_truncate(0b1101_1100_0111),
                    vx: speed_mps,
                    ..Default::default()
                },
            ));
            next_refresh = r.t + 0.5;
        }
        r.tick();
        let (n, e) = truth_ne(&r);
        // The pond spans 20…40 m north, −10…10 m east.
        let dn = (20.0 - n).max(n - 40.0).max(0.0);
        let de = (-10.0 - e).max(e - 10.0).max(0.0);
        let inside = dn == 0.0 && de == 0.0;
        let d = if inside {
            -(n - 20.0).min(40.0 - n).min(e + 10.0).min(10.0 - e)
        } else {
            dn.hypot(de)
        };
        closest = closest.min(d);
    }
    let mode = r.v.autopilot().mode();
    let t = r
        .text_since(m0, "Failsafe: Geofence breach", 0.1)
        .expect("no breach");
    let text = r.full_text(&t);
    let fs = r
        .recv_since(
            m0,
            2.0,
            |m| matches!(m, MavMessage::FENCE_STATUS(f) if f.breach_count > 0),
        )
        .map(|m| match m {
            MavMessage::FENCE_STATUS(f) => f,
            _ => unreachable!(),
        })
        .expect("FENCE_STATUS");
    assert_eq!(fs.breach_type, FenceBreach::FENCE_BREACH_BOUNDARY);
    assert!(fs.breach_time > 0);
    (closest, fs.breach_count, text, mode, truth_ne(&r))
}

#[test]
fn a_breach_returns_by_smart_rtl_or_falls_back_to_rtl() {
    use trikepilot::vehicle::Mode;
    // FENCE_ACTION 3: back along the way it came, to where it armed.
    let (closest, _, _, mode, end) = drive_at_the_pond_with(2.0, 3.0, ParamStore::new());
    println!(
        "FENCE_ACTION 3 at 2 m/s: closest {closest:.2} m, ended {:.2} m from home",
        end.0.hypot(end.1)
    );
    assert_eq!(mode, Mode::SmartRtl);
    assert!(
        closest > 0.0 && end.0.hypot(end.1) < 2.0,
        "{closest} {end:?}"
    );
    // SmartRTL off (SRTL_POINTS 0): RTL instead.
    let mut p = ParamStore::new();
    p.set(trikepilot::params::P::SRTL_POINTS, 0.0)
        .expect("SRTL_POINTS");
    let (closest, _, _, mode, end) = drive_at_the_pond_with(2.0, 3.0, p);
    assert_eq!(mode, Mode::Rtl);
    assert!(
        closest > 0.0 && end.0.hypot(end.1) < 2.0,
        "{closest} {end:?}"
    );
}

#[test]
fn a_breach_is_stopped_before_the_line() {
    for speed in [1.0, 2.0, 3.0] {
        let (closest, count, text) = drive_at_the_pond(speed);
        println!("{speed} m/s: closest true approach {closest:.2} m; {text}");
        assert_eq!(count, 1, "{text}");
        assert!(
            closest > 0.0,
            "{speed} m/s: the rover entered the pond ({closest:.2} m)"
        );
        assert!(
            text.contains("from the edge of the exclusion polygon (fence item 4)"),
            "{text}"
        );
    }
}

/// The least true distance to the pond (20…40 m north, −10…10 m east),
/// negative inside.
fn pond_distance(n: f64, e: f64) -> f64 {
    let dn = (20.0 - n).max(n - 40.0).max(0.0);
    let de = (-10.0 - e).max(e - 10.0).max(0.0);
    if dn == 0.0 && de == 0.0 {
        -(n - 20.0).min(40.0 - n).min(e + 10.0).min(10.0 - e)
    } else {
        dn.hypot(de)
    }
}

#[test]
fn auto_and_guided_route_around_the_pond() {
    let mut r = fenced(&field());
    // A mission straight through the pond: accepted, routed round it;
    // then west along the field's north edge, 5 m from it.
    let m0 = r.mark();
    r.upload_local(&[
        (MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 10.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 45.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 45.0, -25.0, [0.0, 0.0]),
    ]);
    let a = r
        .recv_since(m0, 2.0, |m| ack_of(MISSION)(m).is_some())
        .and_then(|m| ack_of(MISSION)(&m))
        .expect("MISSION_ACK");
    assert_eq!(a.mavtype, MAV_MISSION_ACCEPTED);
    assert_eq!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    assert_eq!(mode(&mut r, 10.0), MAV_RESULT_ACCEPTED);
    let m1 = r.mark();
    let mut closest = f64::INFINITY;
    let mut driven = 0.0;
    let mut last = truth_ne(&r);
    let end = r.t + 90.0;
    while r.t < end && !r.v.autopilot().mission_complete() {
        beat(&mut r);
        r.tick();
        let now = truth_ne(&r);
        driven += (now.0 - last.0).hypot(now.1 - last.1);
        last = now;
        closest = closest.min(pond_distance(now.0, now.1));
    }
    assert!(r.v.autopilot().mission_complete(), "mission not complete");
    let miss = (last.0 - 45.0).hypot(last.1 + 25.0);
    println!(
        "AUTO across the pond: routed, drove {driven:.1} m (70 m straight), \
         closest true approach {closest:.2} m, last waypoint missed by {miss:.2} m"
    );
    assert!(closest > 1.0, "came within {closest:.2} m of the pond");
    assert!(miss < 2.0, "{miss:.2} m from the last waypoint");
    // NAV_CONTROLLER_OUTPUT pointed at the route's corners on the way: a
    // distance shorter than to the waypoint, to a point beside the pond.
    let ncos: Vec<NAV_CONTROLLER_OUTPUT_DATA> = r
        .since(m1)
        .into_iter()
        .filter_map(|m| match m {
            MavMessage::NAV_CONTROLLER_OUTPUT(n) => Some(n),
            _ => None,
        })
        .collect();
    assert!(
        ncos.iter().any(|n| n.wp_dist > 0 && (n.target_bearing.abs() > 20 && n.target_bearing.abs() < 160)),
        "no NAV_CONTROLLER_OUTPUT towards a corner"
    );
    // GUIDED back to the start, through the pond: accepted, routed round.
    assert_eq!(mode(&mut r, GUIDED), MAV_RESULT_ACCEPTED);
    let (x, y) = e7(5.0, 0.0);
    let a = r
        .ack_within(
            MAV_CMD_DO_REPOSITION,
            &[-1.0, 0.0, 0.0, 0.0, x as f32 * 1e-7, y as f32 * 1e-7, 0.0],
            3.0,
        )
        .expect("COMMAND_ACK");
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    let mut closest = f64::INFINITY;
    let end = r.t + 90.0;
    r.run(2.0);
    while r.t < end && !(r.true_speed_mps() < 0.02 && truth_ne(&r).0 < 10.0) {
        beat(&mut r);
        r.tick();
        let now = truth_ne(&r);
        closest = closest.min(pond_distance(now.0, now.1));
    }
    let at = truth_ne(&r);
    let said = whole_texts(&r.since(m1));
    assert!(!said.iter().any(|t| t.contains("Failsafe")), "{said:?}");
    println!(
        "GUIDED back across the pond: closest {closest:.2} m, ended at ({:.1}, {:.1})",
        at.0, at.1
    );
    assert!(closest > 1.0, "came within {closest:.2} m of the pond");
    assert!((at.0 - 5.0).hypot(at.1) < 2.0, "{at:?}");
    assert_eq!(r.v.autopilot().mode(), trikepilot::vehicle::Mode::Guided);
}

/// A ground station heartbeat each second, so that the GCS failsafe stays quiet.
fn beat(r: &mut Rig) {
    if (r.t % 1.0) < r.v.period_s() {
        r.send_gcs_heartbeat();
    }
}

/// A mission along the field's north and east edges, 5 m inside them (the
/// margin is 2 m, stopping from 2 m/s takes 2.3 m): the true position never
/// leaves the field, and no breach is declared on the way. (At 3 m inside,
/// the turn onto the edge came within 2.8 m of it, the stop predicted 0.8 m
/// further: a breach, and RTL.)
/// The mission corridor watches a routed leg too: crawling round the pond
/// at 8 cm/s, the rover gains less than 0.5 m on the route's corner in
/// NAV_CORR_STALL (5 s) and AUTO stops in HOLD with the reason, as on any
/// other leg (before, a routed leg was not watched at all).
#[test]
fn the_corridor_watches_a_routed_leg() {
    let mut r = fenced(&field());
    set(&mut r, "NAV_CORR_STALL", 5.0);
    set(&mut r, "CRUISE_SPEED", 0.08);
    set(&mut r, "WP_SPEED", 0.08);
    // Straight through the pond from the start: the first leg is routed.
    let m0 = r.mark();
    r.upload_local(&[
        (MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 45.0, 0.0, [0.0, 0.0]),
    ]);
    let a = r
        .recv_since(m0, 2.0, |m| ack_of(MISSION)(m).is_some())
        .and_then(|m| ack_of(MISSION)(&m))
        .expect("MISSION_ACK");
    assert_eq!(a.mavtype, MAV_MISSION_ACCEPTED);
    assert_eq!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    assert_eq!(mode(&mut r, 10.0), MAV_RESULT_ACCEPTED);
    let m1 = r.mark();
    r.run(1.0);
    assert!(
        r.v.autopilot().nav_route_next().is_some(),
        "the leg is routed round the pond"
    );
    let end = r.t + 30.0;
    while r.t < end && r.v.autopilot().mode() == Mode::Auto {
        beat(&mut r);
        r.tick();
    }
    assert_eq!(r.v.autopilot().mode(), Mode::Hold, "AUTO was not stopped");
    assert!(said(&mut r, m1, "no progress for 5.0 s"));
}

#[test]
fn a_mission_along_the_fence_line_stays_inside() {
    let mut r = fenced(&field());
    let m0 = r.mark();
    r.upload_local(&[
        (MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 45.0, -30.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 45.0, 45.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, -30.0, 45.0, [0.0, 0.0]),
    ]);
    let a = r
        .recv_since(m0, 2.0, |m| ack_of(MISSION)(m).is_some())
        .and_then(|m| ack_of(MISSION)(&m))
        .expect("MISSION_ACK");
    assert_eq!(a.mavtype, MAV_MISSION_ACCEPTED);
    assert_eq!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    assert_eq!(mode(&mut r, 10.0), MAV_RESULT_ACCEPTED);
    let m1 = r.mark();
    // The field spans ±50 m: the least true distance inside its edges.
    let mut least_room = f64::INFINITY;
    let end = r.t + 150.0;
    while r.t < end && !r.v.autopilot().mission_complete() {
        beat(&mut r);
        r.tick();
        let (n, e) = truth_ne(&r);
        least_room = least_room.min((50.0 - n.abs()).min(50.0 - e.abs()));
    }
    assert!(
        r.v.autopilot().mission_complete(),
        "mission not complete at {:?} in {:?}: {:?}",
        truth_ne(&r),
        r.v.autopilot().mode(),
        whole_texts(&r.since(m1))
    );
    println!("along the fence line 5 m inside: the true position kept {least_room:.2} m inside the field");
    assert!(
        least_room > 1.0,
        "came within {least_room:.2} m of the field's edge"
    );
    let said = whole_texts(&r.since(m1));
    assert!(
        !said.iter().any(|t| t.contains("Geofence breach")),
        "{said:?}"
    );
}

#[test]
fn rtl_drives_to_the_nearest_rally_point() {
    let mut r = vehicle();
    assert_eq!(upload(&mut r, RALLY, &rally()), MAV_MISSION_ACCEPTED);
    assert_eq!(arm(&mut r).result, MAV_RESULT_ACCEPTED);
    // At home, home is the nearest "rally point" (RALLY_INCL_HOME 1).
    let m0 = r.mark();
    assert_eq!(mode(&mut r, RTL), MAV_RESULT_ACCEPTED);
    assert!(said(&mut r, m0, "RTL to home, 0 m away"));
    assert_eq!(mode(&mut r, HOLD), MAV_RESULT_ACCEPTED);
    // Without home among them: the one 40 m west, not the one 49 m away.
    set(&mut r, "RALLY_INCL_HOME", 0.0);
    let m1 = r.mark();
    assert_eq!(mode(&mut r, RTL), MAV_RESULT_ACCEPTED);
    assert!(said(&mut r, m1, "RTL to rally point 0, 40 m away"));
    r.run(45.0);
    let (n, e) = truth_ne(&r);
    let miss = n.hypot(e + 40.0);
    println!("RTL to the rally point 40 m west: stopped {miss:.2} m from it");
    assert!(
        miss < 1.5,
        "{miss:.2} m from the rally point ({n:.1}, {e:.1})"
    );
    // Only the far rally point left, beyond RALLY_LIMIT_KM (10 m): home.
    assert_eq!(mode(&mut r, HOLD), MAV_RESULT_ACCEPTED);
    assert_eq!(upload(&mut r, RALLY, &rally()[1..]), MAV_MISSION_ACCEPTED);
    set(&mut r, "RALLY_LIMIT_KM", 0.01);
    let m2 = r.mark();
    assert_eq!(mode(&mut r, RTL), MAV_RESULT_ACCEPTED);
    assert!(said(&mut r, m2, "RTL to home, 40 m away"));
}

/// MISSION_CLEAR_ALL of every list changes three files: its ACK waits for
/// all three to be durable, not only the last written.
#[test]
fn clearing_every_list_is_acknowledged_once_all_three_are_stored() {
    let mut r = vehicle();
    assert_eq!(upload(&mut r, FENCE, &field()), MAV_MISSION_ACCEPTED);
    assert_eq!(upload(&mut r, RALLY, &rally()), MAV_MISSION_ACCEPTED);
    r.upload_local(&[
        (MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0, 0.0]),
        (MAV_CMD_NAV_WAYPOINT, 10.0, -15.0, [0.0, 0.0]),
    ]);
    r.run(0.5);
    assert_eq!(r.v.autopilot().mission().len(), 2);
    // From now on the disk holds the writes back.
    r.disk_always_succeeds = false;
    let m0 = r.mark();
    r.send(MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_ALL,
    }));
    r.run(0.2);
    let all = MavMissionType::MAV_MISSION_TYPE_ALL;
    let files: Vec<_> = r.pending.iter().map(|p| p.file).collect();
    assert_eq!(files.len(), 3, "{files:?}");
    // The last two stored, the first (the mission) not yet: no ACK.
    let mut pending = std::mem::take(&mut r.pending);
    let last = pending.remove(0);
    for p in pending {
        r.v.persist_done(p.id, p.file, Ok(()));
    }
    r.run(0.2);
    assert!(
        r.since(m0).iter().all(|m| ack_of(all)(m).is_none()),
        "ACK before every list was stored"
    );
    r.v.persist_done(last.id, last.file, Ok(()));
    let a = r
        .recv_since(m0, 1.0, |m| ack_of(all)(m).is_some())
        .and_then(|m| ack_of(all)(&m))
        .expect("ACK once all are stored");
    assert_eq!(a.mavtype, MAV_MISSION_ACCEPTED);
}

/// The shipped field with a pond (`missions/pond_field.*`), driven headless
/// in AUTO: the first leg runs straight through the pond, one through the
/// round zone, one 3 m from the field's edge. With the fence enforced the
/// true path keeps out of every zone, in the default world and in
/// randomized ones; with the fence off the same mission drives through
/// the pond (so the figure can fail).
#[test]
fn auto_drives_the_pond_field_round_its_zones_in_the_true_path() {
    use trikepilot::sim::scenario::run_mission_fenced;
    let read = |f: &str| {
        std::fs::read_to_string(format!("{}/missions/{f}", env!("CARGO_MANIFEST_DIR")))
            .expect("read")
    };
    let items = trikepilot::mission::wpl::parse(&read("pond_field.waypoints")).expect("mission");
    let fence = trikepilot::mission::wpl::parse_list(&read("pond_field.fence")).expect("fence");
    let run =
        |p: &ParamStore| run_mission_fenced(p, items.clone(), fence.clone(), 1000.0).expect("runs");
    let mut p = ParamStore::new();
    p.set(trikepilot::params::P::FENCE_ENABLE, 1.0).unwrap();
    let r = run(&p);
    assert!(r.completed, "{:?}", r.stopped);
    let room = r.true_fence_room_min_m.expect("a fence figure");
    assert_eq!(r.true_fence_crossings, Some(0));
    assert_eq!(r.fence_breaches, Some(0));
    // Routed with FENCE_MARGIN (2 m) and 1 m more of clearance; the leg
    // along the edge plans 3 m from it.
    assert!(room > 2.5, "least true room {room:.2} m");
    // Ordinary worlds: heavier ground, a slow receiver, an outage.
    for (slip, patch, lag, out_t) in [(0.04, 0.06, 0.20, 20.0), (0.06, 0.08, 0.08, 60.0)] {
        let mut q = p.clone();
        q.set(trikepilot::params::P::SIM_SLIP, slip).unwrap();
        q.set(trikepilot::params::P::SIM_SLIP_PATCH, patch).unwrap();
        q.set(trikepilot::params::P::SIM_GPS_LAG, lag).unwrap();
        q.set(trikepilot::params::P::SIM_GPS_OUT_T, out_t).unwrap();
        q.set(trikepilot::params::P::SIM_GPS_OUT_LEN, 20.0).unwrap();
        let r = run(&q);
        assert!(r.completed, "{:?}", r.stopped);
        assert_eq!(r.true_fence_crossings, Some(0));
        let room = r.true_fence_room_min_m.expect("a fence figure");
        assert!(room > 1.0, "slip {slip}: least true room {room:.2} m");
    }
    // Fence off: straight through the pond and the round zone.
    let r = run(&ParamStore::new());
    assert!(r.completed);
    assert!(r.true_fence_crossings.is_some_and(|n| n >= 2), "{r:?}");
    assert!(r.true_fence_room_min_m.is_some_and(|m| m < -5.0));
}
