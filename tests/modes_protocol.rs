#![allow(deprecated)]
//! Modes over MAVLink on virtual time, on the simulated rover: LOITER
//! (ArduPilot Rover's mode 5) holds the point where the rover would have
//! stopped, stands still within LOIT_RADIUS, and drives back when it is
//! pushed out (here: the simulated rover carried 6 m sideways, as a slope
//! or a GNSS correction of the estimate would move it); SmartRTL (mode 12)
//! drives back along the path driven since arming with its loops cut out.

mod common;

use common::{Rig, GUIDED};
use trikepilot::gcs::mav::*;
use trikepilot::vehicle::Mode;
use MavCmd::*;
use MavResult::*;

const LOITER: f32 = 5.0;
const SMART_RTL: f32 = 12.0;

fn truth(r: &Rig) -> (f64, f64) {
    let t = r.board.board.sim().truth();
    (t.north_m, t.east_m)
}

#[test]
fn loiter_holds_its_point_and_drives_back_when_pushed_out() {
    let mut r = Rig::connected();
    r.disk_always_succeeds = true;
    let a = r
        .ack_within(MAV_CMD_COMPONENT_ARM_DISARM, &[1.0], 3.0)
        .expect("COMMAND_ACK");
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    let mode = |r: &mut Rig, m: f32| {
        r.ack_within(MAV_CMD_DO_SET_MODE, &[1.0, m], 3.0)
            .expect("COMMAND_ACK")
            .result
    };
    assert_eq!(mode(&mut r, GUIDED), MAV_RESULT_ACCEPTED);
    // 2 m/s north for 6 s, then LOITER while still moving.
    let end = r.t + 6.0;
    while r.t < end {
        r.send(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
            SET_POSITION_TARGET_LOCAL_NED_DATA {
                vx: 2.0,
                type_mask: PositionTargetTypemask::from_bits_truncate(0b1101_1100_0111),
                target_system: 1,
                target_component: 1,
                coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
                ..Default::default()
            },
        ));
        r.run(0.5);
    }
    assert!(
        r.true_speed_mps() > 1.5,
        "not driving: {}",
        r.true_speed_mps()
    );
    let m0 = r.mark();
    assert_eq!(mode(&mut r, LOITER), MAV_RESULT_ACCEPTED);
    assert!(r.heartbeat_since(m0, 2.0, |h| h.custom_mode == 5).is_some());
    r.run(10.0);
    let stopped = truth(&r);
    assert!(r.true_speed_mps() < 0.05, "{}", r.true_speed_mps());
    // Standing still within LOIT_RADIUS (2 m): no hunting for 10 s.
    r.run(10.0);
    let still = truth(&r);
    let moved = (still.0 - stopped.0).hypot(still.1 - stopped.1);
    println!("LOITER entered at 2 m/s: stood still, moved {moved:.3} m in 10 s");
    assert!(moved < 0.05, "moved {moved:.3} m while loitering");
    // Carried 6 m east: it drives back to within the acceptance radius.
    let yaw = r.board.board.sim().truth().yaw_rad;
    r.board
        .board
        .sim_mut()
        .set_pose(still.0, still.1 + 6.0, yaw);
    r.run(40.0);
    let back = truth(&r);
    let miss = (back.0 - still.0).hypot(back.1 - still.1);
    println!("LOITER pushed 6 m out: came back to {miss:.2} m of its point");
    assert!(
        miss < 2.0,
        "{miss:.2} m from the loiter point ({back:?} vs {still:?})"
    );
    assert!(r.true_speed_mps() < 0.05);
    assert_eq!(r.v.autopilot().mode(), Mode::Loiter);
}

/// GUIDED to a point and on until there (stopped), at most `limit_s`.
fn goto(r: &mut Rig, north_m: f64, east_m: f64, limit_s: f64) {
    let g = common::HOME.offset(north_m, east_m);
    r.send(MavMessage::SET_POSITION_TARGET_GLOBAL_INT(
        SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int: (g.lat_deg * 1e7).round() as i32,
            lon_int: (g.lon_deg * 1e7).round() as i32,
            type_mask: PositionTargetTypemask::from_bits_truncate(0b1101_1111_1000),
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_GLOBAL_INT,
            ..Default::default()
        },
    ));
    let end = r.t + limit_s;
    r.run(2.0);
    while r.t < end && r.true_speed_mps() > 0.02 {
        r.run(0.5);
    }
    let (n, e) = truth(r);
    assert!(
        (n - north_m).hypot(e - east_m) < 2.0,
        "did not reach ({north_m}, {east_m}): at ({n:.1}, {e:.1})"
    );
}

#[test]
fn smart_rtl_drives_back_along_the_path_with_its_loop_cut_out() {
    let mut r = Rig::connected();
    r.disk_always_succeeds = true;
    let mode = |r: &mut Rig, m: f32| {
        r.ack_within(MAV_CMD_DO_SET_MODE, &[1.0, m], 3.0)
            .expect("COMMAND_ACK")
            .result
    };
    // Not armed yet: no path, refused with the reason.
    let m0 = r.mark();
    assert_ne!(mode(&mut r, SMART_RTL), MAV_RESULT_ACCEPTED);
    assert!(r
        .text_since(m0, "Mode change to SMART_RTL refused", 1.0)
        .is_some());
    let a = r
        .ack_within(MAV_CMD_COMPONENT_ARM_DISARM, &[1.0], 3.0)
        .expect("COMMAND_ACK");
    assert_eq!(a.result, MAV_RESULT_ACCEPTED);
    assert_eq!(mode(&mut r, GUIDED), MAV_RESULT_ACCEPTED);
    // North 30 m, east 20 m, south 20 m, then west 35 m across the first
    // leg (at 10 m north): a loop of 70 m the way back need not drive.
    for (n, e) in [(30.0, 0.0), (30.0, 20.0), (10.0, 20.0), (10.0, -15.0)] {
        goto(&mut r, n, e, 60.0);
    }
    let m1 = r.mark();
    assert_eq!(mode(&mut r, SMART_RTL), MAV_RESULT_ACCEPTED);
    assert!(r
        .heartbeat_since(m1, 2.0, |h| h.custom_mode == 12)
        .is_some());
    let mut driven = 0.0;
    let mut last = truth(&r);
    let mut furthest_north = last.0;
    let end = r.t + 60.0;
    r.run(2.0);
    while r.t < end && !(r.true_speed_mps() < 0.02 && driven > 5.0) {
        r.tick();
        let now = truth(&r);
        driven += (now.0 - last.0).hypot(now.1 - last.1);
        furthest_north = furthest_north.max(now.0);
        last = now;
    }
    let home_miss = last.0.hypot(last.1);
    println!(
        "SmartRTL: drove {driven:.1} m back (the way out was 105 m), \
         stopped {home_miss:.2} m from where it armed, never north of {furthest_north:.1} m"
    );
    assert!(home_miss < 2.0, "{home_miss:.2} m from home at {last:?}");
    assert!(driven < 35.0, "drove {driven:.1} m: the loop was not cut");
    assert!(
        furthest_north < 14.0,
        "went back into the loop ({furthest_north:.1} m north)"
    );
    assert_eq!(r.v.autopilot().mode(), Mode::SmartRtl);
}
