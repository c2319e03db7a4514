//! Where the rover really is: missions driven headless in the simulator's
//! real-world worlds (`params/sim-*.parm`), every figure measured against
//! the simulator's truth, one test per goal of the estimation work.

use std::path::{Path, PathBuf};
use trikepilot::app::scenario::{run_mission, MissionReport, TrackPoint};
use trikepilot::mission::wpl;
use trikepilot::params::{ParamStore, P};

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn world(name: &str) -> ParamStore {
    let mut p = ParamStore::new();
    let text =
        std::fs::read_to_string(repo(&format!("params/sim-{name}.parm"))).expect("world file");
    let errors = p.apply_text(&text);
    assert!(errors.is_empty(), "{errors:?}");
    p
}

fn mission(name: &str) -> Vec<trikepilot::mission::MissionItem> {
    let text =
        std::fs::read_to_string(repo(&format!("missions/{name}.waypoints"))).expect("mission");
    wpl::parse(&text).expect("parses")
}

fn run(p: &ParamStore, m: &str, max_s: f64) -> MissionReport {
    run_mission(p, mission(m), max_s).expect("runs")
}

fn err(tp: &TrackPoint) -> f64 {
    (tp.est_ne_m.0 - tp.true_ne_m.0).hypot(tp.est_ne_m.1 - tp.true_ne_m.1)
}

/// Goal: sim-rtk (2 % slip and more): the 20 m square's true RMS cross-track
/// ≤ 0.05 m on the straights, every waypoint within WP_RADIUS.
#[test]
fn rtk_square_tracks_to_centimetres() {
    let p = world("rtk");
    let r = run(&p, "square_20m", 600.0);
    assert!(r.completed);
    assert!(r.true_rms_xtrack_m <= 0.05 * 0.8, "{r:?}");
    assert!(r.true_max_wp_miss_m < p.get(P::WP_RADIUS), "{r:?}");
    assert!(r.est_err_rms_m < 0.05, "{r:?}");
    assert!(r.gnss_fixes > 400 && r.gnss_rejected == 0, "{r:?}");
    // The same ground on odometry alone drifts off: the fusion is what
    // keeps the rover on its mission.
    let mut odo = p.clone();
    odo.set(P::EK3_ENABLE, 0.0).unwrap();
    let o = run(&odo, "square_20m", 600.0);
    assert!(o.true_max_xtrack_m > 4.0 * r.true_max_xtrack_m, "{o:?}");
    // Seeded: the same run twice is the same run.
    let again = run(&p, "square_20m", 600.0);
    assert_eq!(
        (r.sim_time_s, r.true_rms_xtrack_m, r.est_err_max_m),
        (
            again.sim_time_s,
            again.true_rms_xtrack_m,
            again.est_err_max_m
        )
    );
}

/// Goal: sim-rtk, the hour-long endurance loop: true max cross-track ≤ 0.15 m.
#[test]
fn rtk_endurance_hour_stays_on_track() {
    let r = run(&world("rtk"), "endurance_loop", 4000.0);
    assert!(r.completed, "{r:?}");
    assert!(r.sim_time_s > 3600.0);
    assert!(r.true_max_xtrack_m <= 0.15, "{r:?}");
    assert!(r.true_max_wp_miss_m < 1.0, "{r:?}");
}

/// Goal: sim-gnss (σ 1.5 m, 0.5 m bias wander): true max cross-track
/// ≤ 2.0 m, estimate error RMS ≤ 1.0 m, and a smooth path: no fix moves
/// the pose navigation uses by more than a few centimetres at once.
#[test]
fn gnss_endurance_hour_within_two_metres_and_smooth() {
    let r = run(&world("gnss"), "endurance_loop", 4000.0);
    assert!(r.completed, "{r:?}");
    assert!(r.true_max_xtrack_m <= 2.0 * 0.9, "{r:?}");
    assert!(r.est_err_rms_m <= 1.0 * 0.8, "{r:?}");
    assert!(r.est_max_step_m <= 0.05, "{r:?}");
}

/// Goal: a 60 s GNSS outage mid-mission (slip and radius mismatch on):
/// position error at its end ≤ 2 % of the distance driven during it, and
/// no estimate jump > 0.5 m when fixes return.
#[test]
fn outage_dead_reckons_and_recovers_without_a_jump() {
    let mut p = world("rtk");
    let (t0, len) = (600.0, 60.0);
    p.set(P::SIM_GPS_OUT_T, t0).unwrap();
    p.set(P::SIM_GPS_OUT_LEN, len).unwrap();
    let r = run(&p, "endurance_loop", t0 + len + 60.0);
    let at = |t: f64| {
        r.track
            .iter()
            .find(|tp| tp.time_s >= t)
            .copied()
            .expect("in the run")
    };
    // The last fix before the outage arrives 0.12 s after its epoch; the
    // first after it ends, 0.12 s after the end.
    let start = at(t0 + 0.2);
    let end = at(t0 + len + 0.1);
    let driven = end.path_m - start.path_m;
    assert!(driven > 60.0, "{driven}");
    assert!(
        !r.track
            .iter()
            .any(|tp| tp.fix_ne_m.is_some() && tp.time_s > t0 + 0.2 && tp.time_s < t0 + len + 0.1),
        "no fixes in the outage"
    );
    let e_end = err(&end);
    assert!(
        e_end <= 0.02 * driven * 0.7,
        "error {e_end:.3} m after {driven:.1} m"
    );
    // Fixes back: the estimate's error changes smoothly from tick to tick.
    let mut jump: f64 = 0.0;
    for w in r.track.windows(2) {
        if w[1].time_s >= t0 + len && w[1].time_s < t0 + len + 20.0 {
            let d0 = (
                w[0].est_ne_m.0 - w[0].true_ne_m.0,
                w[0].est_ne_m.1 - w[0].true_ne_m.1,
            );
            let d1 = (
                w[1].est_ne_m.0 - w[1].true_ne_m.0,
                w[1].est_ne_m.1 - w[1].true_ne_m.1,
            );
            jump = jump.max((d1.0 - d0.0).hypot(d1.1 - d0.1));
        }
    }
    eprintln!("outage: error {e_end:.3} m after {driven:.1} m, largest step after it {jump:.4} m");
    assert!(jump <= 0.5 * 0.5, "jump {jump:.3} m");
    // And it converges back onto the truth.
    assert!(err(&at(t0 + len + 30.0)) < 0.1);
}

/// Goal: a 10 m glitch for 2 s: the estimate moves ≤ 0.3 m.
#[test]
fn ten_metre_glitch_is_rejected() {
    let mut p = world("rtk");
    let t0 = 300.0;
    p.set(P::SIM_GPS_GLT_T, t0).unwrap();
    p.set(P::SIM_GPS_GLT_LEN, 2.0).unwrap();
    p.set(P::SIM_GPS_GLT_M, 10.0).unwrap();
    let r = run(&p, "endurance_loop", t0 + 30.0);
    let worst = r
        .track
        .iter()
        .filter(|tp| tp.time_s >= t0 && tp.time_s < t0 + 30.0)
        .map(err)
        .fold(0.0, f64::max);
    eprintln!(
        "glitch: largest estimate error {worst:.3} m, {} fixes refused",
        r.gnss_rejected
    );
    assert!(worst <= 0.3 * 0.5, "{worst:.3} m");
    // Every glitched fix was refused: 2 s at 10 Hz.
    assert!(
        r.gnss_rejected >= 19 && r.gnss_rejected <= 21,
        "{}",
        r.gnss_rejected
    );
}

/// Without a receiver, GNSS fusion refuses AUTO with the reason, rather
/// than driving on an estimate it does not have.
#[test]
fn no_receiver_no_auto() {
    let mut p = world("rtk");
    p.set(P::SIM_GPS_TYPE, 0.0).unwrap();
    let e = run_mission(&p, mission("square_20m"), 60.0).unwrap_err();
    assert!(e.to_string().contains("no GNSS"), "{e}");
    // Odometry only, as before: it drives.
    p.set(P::EK3_ENABLE, 0.0).unwrap();
    assert!(run(&p, "square_20m", 600.0).completed);
}
