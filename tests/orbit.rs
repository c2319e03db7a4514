#![allow(deprecated)]
//! Issue 15 item 1, the field failure, on the whole vehicle endpoint on
//! virtual time (the simulated board and GNSS receiver in memory, MAVLink
//! frames from a ground station): GUIDED, `MAV_CMD_DO_CHANGE_SPEED` 3 m/s,
//! HOLD, then a mission whose first waypoint is 8 m north (home, wp1 8 m N,
//! wp2 8 m N + 8 m E, DO_JUMP back to 1 once, wp3 8 m E) in AUTO. The rover
//! used to circle wp1 for minutes; every waypoint must now be reached or
//! passed within a bounded time, and the mission complete.

mod common;

use common::{Rig, AUTO, GUIDED, HOLD};
use trikepilot::gcs::mav::*;
use trikepilot::params::ParamStore;

/// Move the status texts the vehicle sent into `texts`, with their time;
/// the rest of what it sent is dropped.
fn keep_texts(r: &mut Rig, texts: &mut Vec<(f64, String)>) {
    for sent in r.take_sent() {
        if let MavMessage::STATUSTEXT(s) = sent.msg {
            let text = String::from_utf8_lossy(&s.text[..])
                .trim_end_matches('\0')
                .to_string();
            texts.push((sent.time_s, text));
        }
    }
}

/// The waypoint numbers reached or passed, in order, with the time.
fn waypoint_reports(texts: &[(f64, String)]) -> Vec<(f64, usize)> {
    texts
        .iter()
        .filter_map(|(t, s)| {
            let rest = s
                .strip_prefix("Reached waypoint #")
                .or_else(|| s.strip_prefix("Passed waypoint #"))?;
            let n = rest.split(' ').next()?.parse().ok()?;
            Some((*t, n))
        })
        .collect()
}

/// From every starting heading (the field rover's was not recorded).
/// Without the earlier fixes (a mode change dropping DO_CHANGE_SPEED, the
/// slow-down for a point inside the turning circle, a waypoint passed
/// counted as reached), facing East the rover drove 308 m in 120 s around
/// wp1 without reaching it; facing North it passed by luck.
#[test]
fn the_field_orbit_completes() {
    for heading_deg in [0.0, 90.0, 180.0, 270.0] {
        orbit_from(heading_deg);
    }
}

fn orbit_from(heading_deg: f64) {
    eprintln!("facing {heading_deg}°");
    let mut r = Rig::facing(ParamStore::new(), f64::to_radians(heading_deg));
    r.disk_always_succeeds = true;
    let mut texts = Vec::new();
    // The board connects and the GNSS estimate aligns before GUIDED is allowed.
    let mut guided = false;
    while r.t < 60.0 && !guided {
        r.run(1.0);
        r.set_mode(GUIDED);
        guided = r.v.autopilot().snapshot().mode == trikepilot::vehicle::Mode::Guided;
    }
    keep_texts(&mut r, &mut texts);
    assert!(guided, "GUIDED accepted: {texts:?}");
    r.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0]);
    keep_texts(&mut r, &mut texts);
    assert!(r.v.autopilot().armed(), "armed: {texts:?}");
    r.command(MavCmd::MAV_CMD_DO_CHANGE_SPEED, [1.0, 3.0, -1.0]);
    r.run(1.0);
    r.set_mode(HOLD);
    r.run(2.0);
    use MavCmd::*;
    r.upload_local(&[
        (MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, [0.0; 2]),
        (MAV_CMD_NAV_WAYPOINT, 8.0, 0.0, [0.0; 2]),
        (MAV_CMD_NAV_WAYPOINT, 8.0, 8.0, [0.0; 2]),
        (MAV_CMD_DO_JUMP, 0.0, 0.0, [1.0, 1.0]),
        (MAV_CMD_NAV_WAYPOINT, 0.0, 8.0, [0.0; 2]),
    ]);
    r.run(0.5);
    let start = r.t;
    r.set_mode(AUTO);
    keep_texts(&mut r, &mut texts);
    assert_eq!(
        r.v.autopilot().snapshot().mode,
        trikepilot::vehicle::Mode::Auto,
        "{texts:?}"
    );
    let mut complete = None;
    let mut driven_m = 0.0;
    while r.t - start < 120.0 && complete.is_none() {
        r.tick();
        keep_texts(&mut r, &mut texts);
        driven_m += r.true_speed_mps().abs() * r.v.period_s();
        complete = texts
            .iter()
            .find(|(_, s)| s == "Mission complete")
            .map(|(t, _)| t - start);
    }
    for (t, s) in texts.iter().filter(|(t, _)| *t >= start) {
        eprintln!("{:7.2} s {s}", t - start);
    }
    eprintln!("driven {driven_m:.1} m");
    let reports = waypoint_reports(&texts);
    let order: Vec<usize> = reports.iter().map(|(_, n)| *n).collect();
    // wp1, wp2, the jump back, wp1, wp2, then wp3 (item 4).
    assert_eq!(order, vec![1, 2, 1, 2, 4], "{texts:?}");
    // Each within 20 s of the one before: the legs are 8 m, and the two
    // after the jump begin with a U-turn, planned as a Dubins path at
    // NAV_TURN_SPEED (1 m/s), which takes about 17 s; an orbit never ends.
    let mut prev = start;
    for (t, n) in &reports {
        assert!(t - prev < 20.0, "waypoint {n} after {:.1} s", t - prev);
        prev = *t;
    }
    let done = complete.expect("mission complete within 120 s");
    assert!(done < 60.0, "mission took {done:.1} s");
    // 4 legs of 8 m and 3 of 8–11 m, with the turns: not circling.
    assert!(driven_m < 90.0, "drove {driven_m:.1} m");
}
