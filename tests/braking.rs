#![allow(deprecated)]
//! Stopping on the whole vehicle endpoint, on virtual time, with the
//! simulated board in memory and MAVLink frames from a ground station: the
//! board's `CAN_REVERSE` flag decides between braking and coasting.

mod common;

use common::{Rig, AUTO, GUIDED, HOLD};
use trikepilot::gcs::mav::*;
use trikepilot::params::{ParamStore, World, P};
use trikepilot::vehicle::VehicleCommand;

/// The shared rig, its board reporting `CAN_REVERSE` or not, connected;
/// every disk write succeeds.
fn with(mut params: ParamStore, board_reverses: bool) -> Rig {
    params
        .set(P::SIM_BRD_REVERSE, if board_reverses { 1.0 } else { 0.0 })
        .unwrap();
    let mut r = Rig::new(params);
    r.disk_always_succeeds = true;
    r.run(2.0);
    assert!(r.v.autopilot().board_healthy(), "board connects in 2 s");
    r
}

/// The perfect world (no slip, odometry alone), the board connected.
fn rig(board_reverses: bool) -> Rig {
    with(World::Ideal.params(), board_reverses)
}

fn arm(r: &mut Rig) {
    r.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0]);
}

/// A GUIDED velocity target, forward in the body frame.
fn forward(r: &mut Rig, speed_mps: f32) {
    r.send(MavMessage::SET_POSITION_TARGET_LOCAL_NED(
        SET_POSITION_TARGET_LOCAL_NED_DATA {
            vx: speed_mps,
            target_system: 1,
            target_component: 1,
            coordinate_frame: MavFrame::MAV_FRAME_BODY_NED,
            // Position, acceleration and yaw ignored: velocity only.
            type_mask: PositionTargetTypemask::from_bits_truncate(0b0000_1101_1100_0111),
            ..Default::default()
        },
    ));
}

/// Armed in GUIDED at 2 m/s for 8 s (a target every 0.5 s).
fn cruising(board_reverses: bool) -> Rig {
    cruising_with(World::Ideal.params(), board_reverses)
}

fn cruising_with(params: ParamStore, board_reverses: bool) -> Rig {
    let mut r = with(params, board_reverses);
    r.set_mode(GUIDED);
    arm(&mut r);
    assert!(r.v.autopilot().armed(), "armed");
    for _ in 0..16 {
        forward(&mut r, 2.0);
        r.run(0.5);
    }
    let v = r.true_speed_mps();
    assert!((v - 2.0).abs() < 0.1, "cruising at {v} m/s");
    r
}

/// Time (s) and distance (m) until the true speed first falls below 0.1 m/s.
fn stop(r: &mut Rig, limit_s: f64) -> (f64, f64) {
    let (t0, mut d) = (r.t, 0.0);
    while r.t - t0 < limit_s {
        if r.true_speed_mps() < 0.1 {
            eprintln!("stopped in {:.2} s and {d:.2} m", r.t - t0);
            return (r.t - t0, d);
        }
        r.tick();
        r.got.clear();
        d += r.true_speed_mps() * r.v.period_s();
    }
    (f64::INFINITY, d)
}

/// Issue 15 item 3: HOLD from 2 m/s on a board that reports `CAN_REVERSE`
/// stops within 3 s and 2.5 m; on one that does not, the rover coasts
/// (7 s). Before the flag was read, the default `VEL_DUTY_MIN` 0 made the
/// reversing board coast too.
#[test]
fn hold_brakes_when_the_board_can_reverse() {
    let mut r = cruising(true);
    assert_eq!(
        r.v.autopilot().stage_configs().cascade.velocity.duty_min,
        -1.0
    );
    r.set_mode(HOLD);
    let (t, d) = stop(&mut r, 10.0);
    assert!(t <= 3.0 && d <= 2.5, "braking: {t:.2} s, {d:.2} m");
    // Stopped, not reversing away.
    r.run(2.0);
    assert!(r.true_speed_mps().abs() < 0.05, "{}", r.true_speed_mps());

    let mut r = cruising(false);
    assert_eq!(
        r.v.autopilot().stage_configs().cascade.velocity.duty_min,
        0.0
    );
    r.set_mode(HOLD);
    let (t, _) = stop(&mut r, 12.0);
    assert!(t > 5.0, "coasting: {t:.2} s");
}

/// A GUIDED velocity target lapses 3 s after the last one; the rover then
/// brakes to a stop on a board that can reverse.
#[test]
fn a_lapsed_velocity_target_brakes() {
    let mut r = cruising(true);
    // The last target came at most 0.5 s ago; it lapses 3 s after it.
    r.run(2.5);
    assert!(
        r.true_speed_mps() > 1.9,
        "still driving: {}",
        r.true_speed_mps()
    );
    let (t, d) = stop(&mut r, 10.0);
    assert!(t <= 3.5 && d <= 3.5, "{t:.2} s, {d:.2} m");
    let mut r = cruising(false);
    r.run(2.5);
    let (t, _) = stop(&mut r, 12.0);
    assert!(t > 5.0, "coasting: {t:.2} s");
}

/// A failsafe that holds (here the critical battery, `BATT_FS_CRT_ACT` 2)
/// switches to HOLD and brakes the same way.
#[test]
fn a_holding_failsafe_brakes() {
    let drive = |reverses: bool| {
        let mut p = World::Ideal.params();
        p.set(P::BATT_CRT_VOLT, 44.0).unwrap();
        p.set(P::BATT_LOW_TIMER, 0.5).unwrap();
        let mut r = cruising_with(p, reverses);
        r.v.apply(VehicleCommand::SetParam {
            index: P::SIM_BATT_V as usize,
            value: 43.0,
        })
        .expect("SIM_BATT_V is settable");
        while r.v.autopilot().snapshot().mode != trikepilot::vehicle::Mode::Hold {
            assert!(r.t < 40.0, "no failsafe");
            forward(&mut r, 2.0);
            r.run(0.05);
        }
        stop(&mut r, 12.0)
    };
    let (t, d) = drive(true);
    assert!(t <= 3.0 && d <= 2.5, "braking: {t:.2} s, {d:.2} m");
    let (t, _) = drive(false);
    assert!(t > 5.0, "coasting: {t:.2} s");
}

/// The end of a mission: from cruising at 2 m/s the rover slows onto the
/// last waypoint and stops there; time and distance from when it left
/// 1.9 m/s until below 0.1 m/s.
#[test]
fn the_end_of_a_mission_brakes() {
    let drive = |reverses: bool| {
        let mut r = rig(reverses);
        r.upload_local(&[
            (MavCmd::MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0; 2]),
            (MavCmd::MAV_CMD_NAV_WAYPOINT, 30.0, 0.0, [0.0; 2]),
        ]);
        r.set_mode(AUTO);
        arm(&mut r);
        assert!(r.v.autopilot().armed(), "armed");
        let (mut slowing_s, mut d) = (None, 0.0);
        while !r.v.autopilot().mission_complete() || r.true_speed_mps() >= 0.1 {
            assert!(r.t < 60.0, "mission did not end");
            r.tick();
            let v = r.true_speed_mps();
            if v >= 1.9 {
                (slowing_s, d) = (Some(r.t), 0.0);
            } else {
                d += v * r.v.period_s();
            }
        }
        let t = r.t - slowing_s.expect("cruised at 2 m/s");
        // On the waypoint, inside WP_RADIUS (1 m).
        let at = r.board.board.sim().truth();
        let off_m = (at.north_m - 30.0).hypot(at.east_m);
        eprintln!("from 1.9 m/s to a stop: {t:.2} s, {d:.2} m, {off_m:.2} m from the waypoint");
        assert!(off_m < 1.0, "{off_m:.2} m from the waypoint");
        (t, d)
    };
    let (t, d) = drive(true);
    assert!(t <= 3.0 && d <= 2.5, "braking: {t:.2} s, {d:.2} m");
    let (t, d) = drive(false);
    eprintln!("coasting: {t:.2} s, {d:.2} m");
}
