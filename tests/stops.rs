//! Where the rover comes to rest: a mission's last waypoint, driven
//! headless in worlds away from the identified plant, the rest measured
//! against the simulator's truth.

use std::path::{Path, PathBuf};
use trikepilot::app::scenario::run_mission;
use trikepilot::mission::wpl;
use trikepilot::params::ParamStore;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn square() -> Vec<trikepilot::mission::MissionItem> {
    let text = std::fs::read_to_string(repo("missions/square_20m.waypoints")).expect("mission");
    wpl::parse(&text).expect("parses")
}

/// The square driven in `p`'s world: the report, and how far from the
/// last waypoint (home) the rover came to rest (m).
fn square_in(p: &ParamStore) -> (trikepilot::app::scenario::MissionReport, f64) {
    let r = run_mission(p, square(), 300.0).expect("runs");
    assert!(r.completed, "{:?}", r.stopped);
    let rest = r.track.last().expect("a track").true_ne_m;
    let from_home = rest.0.hypot(rest.1);
    eprintln!(
        "rest {from_home:.3} m from the last waypoint, path deviation max {:.3} m, {:.1} s",
        r.true_max_path_dev_m, r.sim_time_s
    );
    (r, from_home)
}

/// The stop is planned with the lag of the slowest plant the rover may be
/// (0.8 s, not the identified plant's 0.45 s) and never asks for more than
/// the speed from which the rover stops on the point: with a motor 22 %
/// weaker than identified the rover came to rest 0.82 m past the last
/// waypoint (home); now it rests on it, and the true path never leaves
/// 0.3 m of the planned one.
#[test]
fn a_weaker_motor_stops_on_the_last_waypoint() {
    let mut p = ParamStore::new();
    let text =
        std::fs::read_to_string(repo("tests/worlds/weak_motor_stop.parm")).expect("world file");
    let errors = p.apply_text(&text);
    assert!(errors.is_empty(), "{errors:?}");
    let (r, from_home) = square_in(&p);
    assert!(from_home <= 0.25, "came to rest {from_home:.3} m from it");
    assert!(
        r.true_max_path_dev_m <= 0.3,
        "{:.3} m",
        r.true_max_path_dev_m
    );
}

/// The same square in the default world: the earlier stop costs no time
/// (44.3 s of simulated time with the stop planned for 0.45 s of lag, which
/// came to rest 0.29 m past the point) and the rover rests on the point.
#[test]
fn the_default_rover_stops_on_the_last_waypoint_as_soon_as_before() {
    let (r, from_home) = square_in(&ParamStore::new());
    assert!(from_home <= 0.15, "came to rest {from_home:.3} m from it");
    assert!(r.sim_time_s <= 44.5, "{:.1} s", r.sim_time_s);
}
