//! One core drives the same way under both runtimes: the 20 m square
//! started diagonally from home, driven by `sim mission`'s lockstep and by
//! the vehicle endpoint behind the simulated motor board (as SITL runs it),
//! each measured against the simulator's truth.

mod common;

use common::{Rig, AUTO, HOME};
use trikepilot::gcs::mav::MavCmd::*;
use trikepilot::mission::MissionItem;
use trikepilot::params::ParamStore;
use trikepilot::sim::scenario::run_mission;

/// home → (10, 10) → (−10, 10) → (−10, −10) → (10, −10) m (north, east).
const SQUARE: [(f64, f64); 5] = [
    (0.0, 0.0),
    (10.0, 10.0),
    (-10.0, 10.0),
    (-10.0, -10.0),
    (10.0, -10.0),
];

struct Drive {
    /// Closest true approach to each waypoint after home (m).
    closest_m: Vec<f64>,
    /// Where the rover came to rest (m north, east).
    rest: (f64, f64),
}

fn lockstep() -> Drive {
    let items: Vec<MissionItem> = SQUARE
        .iter()
        .map(|(n, e)| {
            let g = HOME.offset(*n, *e);
            MissionItem::waypoint(g.lat_deg, g.lon_deg)
        })
        .collect();
    let r = run_mission(&ParamStore::new(), items, 200.0).expect("runs");
    assert!(r.completed);
    let last = r.track.last().expect("track");
    Drive {
        closest_m: r.wp_miss_m.clone(),
        rest: last.true_ne_m,
    }
}

fn endpoint() -> Drive {
    // Facing the first waypoint, as `sim mission` places the rover.
    let mut r = Rig::at(ParamStore::new(), HOME, 45f64.to_radians());
    r.disk_always_succeeds = true;
    r.run(2.0);
    r.complete(true);
    let items: Vec<_> = SQUARE
        .iter()
        .map(|(n, e)| (MAV_CMD_NAV_WAYPOINT, *n, *e, [0.0f32; 2]))
        .collect();
    r.upload_local(&items);
    // Arm and start once the estimate is usable, as `sim mission` does.
    while r.t < 40.0 && !r.v.autopilot().ekf().usable() {
        r.tick();
    }
    r.set_mode(AUTO);
    r.command(MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 0.0, 0.0]);
    assert!(r.v.autopilot().armed());
    let mut closest = vec![f64::INFINITY; SQUARE.len() - 1];
    let start = r.t;
    let mut settled_for = 0.0;
    while r.t - start < 200.0 {
        r.tick();
        let t = r.board.board.sim().truth();
        for (k, (n, e)) in SQUARE[1..].iter().enumerate() {
            closest[k] = closest[k].min((t.north_m - n).hypot(t.east_m - e));
        }
        if r.v.autopilot().mission_complete() && t.speed_mps.abs() < 0.02 {
            settled_for += r.v.period_s();
            if settled_for > 1.0 {
                break;
            }
        }
    }
    assert!(r.v.autopilot().mission_complete(), "completed in 200 s");
    let t = r.board.board.sim().truth();
    Drive {
        closest_m: closest,
        rest: (t.north_m, t.east_m),
    }
}

#[test]
fn sim_mission_and_the_endpoint_drive_the_same_square() {
    let a = lockstep();
    let b = endpoint();
    eprintln!("lockstep closest {:?} rest {:?}", a.closest_m, a.rest);
    eprintln!("endpoint closest {:?} rest {:?}", b.closest_m, b.rest);
    for (k, (x, y)) in a.closest_m.iter().zip(&b.closest_m).enumerate() {
        assert!(
            (x - y).abs() < 0.05,
            "waypoint {}: {x:.3} m in lockstep, {y:.3} m through the endpoint",
            k + 1
        );
    }
    let gap = (a.rest.0 - b.rest.0).hypot(a.rest.1 - b.rest.1);
    assert!(
        gap < 0.1,
        "came to rest {gap:.3} m apart: {:?} {:?}",
        a.rest,
        b.rest
    );
}
