//! AUTO never runs away: the two randomized worlds in which the rover left
//! the lawnmower survey for hundreds of metres (`tests/worlds/`), the
//! mission corridor tripping and staying silent, and missions generated at
//! random driven in the ideal, RTK and 3D-fix worlds, each held against the
//! simulator's truth with `true_max_path_dev_m` (the largest distance at any
//! time between the true position and the planned path).
//!
//! `TRIKEPILOT_PROPERTY_CASES=N` runs N generated missions per world
//! instead of the test command's number (a longer run).

mod common;

use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use trikepilot::mission::{wpl, MissionItem};
use trikepilot::navigation::geo::GeoPoint;
use trikepilot::params::worlds::World;
use trikepilot::params::{ParamStore, P};
use trikepilot::sim::scenario::{run_mission, MissionReport};

fn world_file(name: &str) -> ParamStore {
    let mut p = ParamStore::new();
    let text = std::fs::read_to_string(common::repo_file(&format!("tests/worlds/{name}")))
        .expect("world file");
    let errors = p.apply_text(&text);
    assert!(errors.is_empty(), "{name}: {errors:?}");
    p
}

fn mission(name: &str) -> Vec<MissionItem> {
    let text = std::fs::read_to_string(common::repo_file(&format!("missions/{name}")))
        .expect("mission file");
    wpl::parse(&text).expect("mission parses")
}

fn survey_in(world: &str) -> MissionReport {
    run_mission(
        &world_file(world),
        mission("lawnmower_survey.waypoints"),
        1500.0,
    )
    .expect("runs")
}

/// Reproduction 1 of the runaway issue: an RTK receiver with a 27 s outage
/// at 147.7 s. On the tree before the fix the rover left the survey after
/// waypoint 8 and was 380 m away at the end.
#[test]
fn the_rtk_world_with_an_outage_completes_the_survey() {
    let r = survey_in("runaway_rtk_outage.parm");
    assert!(r.completed, "not completed: {:?}", r.stopped);
    assert!(r.stopped.is_none(), "{:?}", r.stopped);
    assert!(
        r.true_max_path_dev_m <= 2.0,
        "true path deviation {:.2} m (outage included)",
        r.true_max_path_dev_m
    );
}

/// Reproduction 2: a plain 1 Hz receiver, σ 2.2 m. Before the fix the rover
/// drove 2.3 km south-east in a straight line after a few legs.
#[test]
fn the_1hz_receiver_world_completes_the_survey() {
    let r = survey_in("runaway_gnss_1hz.parm");
    assert!(r.completed, "not completed: {:?}", r.stopped);
    assert!(
        r.true_max_path_dev_m <= 5.0,
        "true path deviation {:.2} m",
        r.true_max_path_dev_m
    );
}

const SHIPPED_MISSIONS: [&str; 11] = [
    "square_20m.waypoints",
    "figure_eight.waypoints",
    "slalom.waypoints",
    "lawnmower_survey.waypoints",
    "jumps_and_speeds.waypoints",
    "endurance_loop.waypoints",
    "corners_090.waypoints",
    "corners_120.waypoints",
    "corners_135.waypoints",
    "corners_150.waypoints",
    "corners_170.waypoints",
];

/// The corridor never fires on the shipped missions in the shipped worlds,
/// and every one of them completes.
#[test]
fn the_corridor_is_silent_on_every_shipped_mission_in_every_shipped_world() {
    for world in [World::Ideal, World::Rtk, World::Gnss] {
        for m in SHIPPED_MISSIONS {
            let r = run_mission(&world.params(), mission(m), 7200.0).expect("runs");
            assert!(r.stopped.is_none(), "{world:?} {m}: {:?}", r.stopped);
            assert!(r.completed, "{world:?} {m}: not completed");
        }
    }
}

/// A corridor narrower than the rover's tracking stops the mission: HOLD,
/// a CRITICAL text saying why and where, the report's `stopped`.
#[test]
fn leaving_the_corridor_stops_the_mission_in_hold() {
    let mut p = World::Gnss.params();
    // The estimate's 1.5 m-class wander moves the rover tens of cm off
    // the path it plans: a 5 cm corridor for 0.5 s is left at once.
    p.set(P::NAV_CORR_DIST, 0.05).expect("in range");
    p.set(P::NAV_CORR_TIME, 0.5).expect("in range");
    let r = run_mission(&p, mission("square_20m.waypoints"), 120.0).expect("runs");
    assert!(!r.completed);
    let why = r.stopped.expect("stopped");
    assert!(why.starts_with("Mission corridor: "), "{why}");
    assert!(
        why.contains(" m off the leg for 0.5 s to #1 at 22.3"),
        "{why}"
    );
    assert!(why.ends_with(": HOLD"), "{why}");
    // Stopped at once, on the first leg, well before the square's 48 s.
    assert!(r.sim_time_s < 20.0, "{}", r.sim_time_s);
    // Report only: the mission goes on and completes.
    p.set(P::NAV_CORR_ACT, 0.0).expect("in range");
    let r = run_mission(&p, mission("square_20m.waypoints"), 120.0).expect("runs");
    assert!(r.completed && r.stopped.is_none(), "{:?}", r.stopped);
}

/// No progress towards the waypoint for NAV_CORR_STALL stops the mission:
/// crawling at 5 cm/s, the rover gains less than 0.5 m in 5 s.
#[test]
fn no_progress_stops_the_mission() {
    let mut p = World::Ideal.params();
    p.set(P::NAV_CORR_STALL, 5.0).expect("in range");
    p.set(P::CRUISE_SPEED, 0.05).expect("in range");
    let r = run_mission(&p, mission("square_20m.waypoints"), 120.0).expect("runs");
    let why = r.stopped.expect("stopped");
    assert!(why.contains("no progress for 5.0 s"), "{why}");
    assert!(why.ends_with(": HOLD"), "{why}");
}

/// A random mission: 2–12 waypoints, legs of 2–60 m at any turn, some
/// waypoints closer together than the turning radius.
fn random_mission(rng: &mut SmallRng) -> Vec<MissionItem> {
    let home = GeoPoint::new(22.319, 87.3091, 40.0);
    let mut items = vec![MissionItem::waypoint(home.lat_deg, home.lon_deg)];
    let n = rng.gen_range(2..=12);
    let (mut north, mut east) = (0.0f64, 0.0f64);
    let mut heading = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    for _ in 0..n {
        let len = if rng.gen_bool(0.15) {
            rng.gen_range(0.5..2.0)
        } else {
            rng.gen_range(2.0..60.0)
        };
        heading += rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
        north += len * heading.cos();
        east += len * heading.sin();
        let g = home.offset(north, east);
        items.push(MissionItem::waypoint(g.lat_deg, g.lon_deg));
    }
    items
}

fn cases() -> usize {
    std::env::var("TRIKEPILOT_PROPERTY_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100)
}

/// Generated missions complete in `world` with their true path within
/// `bound_m` of the plan, at any seed of the world. The bounds: twice the
/// turning radius (3.5 m) and a margin where the odometry or an RTK fix
/// holds the estimate (waypoints closer together than the turning radius
/// make the rover swing that wide), and the 3D-fix receiver's σ 1.5 m on
/// top of it.
fn generated_missions_hold(world: World, seed: u64, bound_m: f64) {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut worst = (0.0f64, String::new());
    let mut devs = Vec::with_capacity(cases());
    for case in 0..cases() {
        let items = random_mission(&mut rng);
        let mut p = world.params();
        p.set(P::SIM_SEED, rng.gen_range(1.0..1e6f64).round())
            .expect("in range");
        let legs_m: f64 = {
            let home = GeoPoint::new(items[0].lat_deg(), items[0].lon_deg(), 0.0);
            let pts: Vec<(f64, f64)> = items
                .iter()
                .map(|i| home.ne_to(&GeoPoint::new(i.lat_deg(), i.lon_deg(), 0.0)))
                .collect();
            pts.windows(2)
                .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
                .sum()
        };
        let r = run_mission(&p, items.clone(), 120.0 + 3.0 * legs_m).expect("runs");
        let text = wpl::render_mavproxy(&items, 0);
        assert!(
            r.completed,
            "{world:?} case {case}: not completed ({:?}), dev {:.2} m:\n{text}",
            r.stopped, r.true_max_path_dev_m
        );
        devs.push(r.true_max_path_dev_m);
        if r.true_max_path_dev_m > worst.0 {
            worst = (r.true_max_path_dev_m, text);
        }
    }
    devs.sort_by(f64::total_cmp);
    let at = |q: f64| devs[((devs.len() - 1) as f64 * q).round() as usize];
    eprintln!(
        "{world:?}: {} missions, true path deviation p50 {:.3} m, p95 {:.3} m, max {:.3} m",
        devs.len(),
        at(0.5),
        at(0.95),
        worst.0
    );
    assert!(
        worst.0 <= bound_m,
        "{world:?}: true path deviation {:.2} m above {bound_m} m on\n{}",
        worst.0,
        worst.1
    );
}

#[test]
fn generated_missions_complete_in_the_ideal_world() {
    generated_missions_hold(World::Ideal, 1, 4.0);
}

#[test]
fn generated_missions_complete_in_the_rtk_world() {
    generated_missions_hold(World::Rtk, 2, 4.0);
}

#[test]
fn generated_missions_complete_in_the_3d_fix_world() {
    generated_missions_hold(World::Gnss, 3, 6.0);
}

/// A rover without a gyro loses its estimate in a 29 s outage 6 s into the
/// slalom (a world of field-rtk.toml's rtk-wheels class). With
/// FS_EKF_ACTION 1 (HOLD, ArduPilot's) the mission stops there for good;
/// with 3 it holds, standing still, until the estimate is usable again
/// and then AUTO goes on to the end, saying so.
#[test]
fn a_lost_estimate_holds_then_the_mission_goes_on_with_fs_ekf_action_3() {
    let world = world_file("wheels_lost_in_outage.parm");
    let run = |action: f64| {
        let mut p = world.clone();
        p.set(P::FS_EKF_ACTION, action).expect("in range");
        run_mission(&p, mission("slalom.waypoints"), 500.0).expect("runs")
    };
    let held = run(1.0);
    assert!(!held.completed);
    assert!(
        held.stopped
            .as_deref()
            .is_some_and(|s| s.contains("Position estimate lost")),
        "{:?}",
        held.stopped
    );
    let r = run(3.0);
    assert!(r.completed, "{:?}", r.stopped);
    assert_eq!(r.pauses, 1);
    // Lost about 31 s in, the fixes back at 35.1 s: held till then.
    assert!(r.paused_time_s > 2.0, "held {:.1} s", r.paused_time_s);
    let said = |what: &str| r.texts.iter().any(|(_, t)| t.contains(what));
    assert!(said("Failsafe: Position estimate lost"), "{:?}", r.texts);
    assert!(said("Resuming AUTO"), "{:?}", r.texts);
    // Held means standing: the rover rolled less than 0.5 m from 2 s after
    // the failsafe (its stop) to the resume.
    let at = |what: &str| {
        r.texts
            .iter()
            .find(|(_, t)| t.contains(what))
            .map(|(t, _)| *t)
            .expect("said")
    };
    let (lost_s, back_s) = (at("Position estimate lost"), at("Resuming AUTO"));
    let rolled = |t: f64| {
        r.track
            .iter()
            .find(|p| p.time_s >= t)
            .map(|p| p.path_m)
            .expect("in the track")
    };
    let moved = rolled(back_s) - rolled(lost_s + 2.0);
    assert!(moved < 0.5, "rolled {moved:.2} m while held");
}
