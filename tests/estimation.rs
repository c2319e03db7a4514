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

/// A world of the field sweeps kept as a regression
/// (`tests/worlds/NAME.parm`).
fn regression_world(name: &str) -> ParamStore {
    let mut p = ParamStore::new();
    let text =
        std::fs::read_to_string(repo(&format!("tests/worlds/{name}.parm"))).expect("world file");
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

// Issue 27: the estimator outside the worlds it was tuned in. Each row of
// the issue's table is a test with its bound, on the full hour (the hour
// runs in well under a second in release).

/// The RTK world with some parameters changed.
fn rtk_with(changes: &[(P, f64)]) -> ParamStore {
    let mut p = world("rtk");
    for &(k, v) in changes {
        p.set(k, v).unwrap();
    }
    p
}

/// Refused fixes as a share of those delivered.
fn refused_share(r: &MissionReport) -> f64 {
    f64::from(r.gnss_rejected) / f64::from(r.gnss_fixes.max(1))
}

/// The largest estimate error after `t0` (s).
fn max_err_after(r: &MissionReport, t0: f64) -> f64 {
    r.track
        .iter()
        .filter(|tp| tp.time_s >= t0)
        .map(err)
        .fold(0.0, f64::max)
}

fn summary(r: &MissionReport) -> String {
    format!(
        "refused {}/{}, error RMS {:.3} max {:.3} m, true max xtrack {:.3} m, delay {:?} ms, NEES {:?} / {:?}, resets {}",
        r.gnss_rejected,
        r.gnss_fixes,
        r.est_err_rms_m,
        r.est_err_max_m,
        r.true_max_xtrack_m,
        r.gnss_delay_est_ms,
        r.nees_mean,
        r.nees_p95,
        r.ekf_resets
    )
}

/// Row "none": the defaults. The filter is consistent (NEES mean near 2,
/// its χ²₂ value; 95 % below 6 when exact) and measures the receiver's
/// latency (0.12 s in this world) without being told.
#[test]
fn issue27_defaults_consistent_and_latency_measured() {
    let r = run(&world("rtk"), "endurance_loop", 4000.0);
    eprintln!("defaults: {}", summary(&r));
    assert!(r.completed, "{}", summary(&r));
    assert_eq!(r.gnss_rejected, 0, "{}", summary(&r));
    assert!(
        r.est_err_rms_m <= 0.04 && r.est_err_max_m <= 0.12,
        "{}",
        summary(&r)
    );
    let nees = r.nees_mean.expect("fusion on");
    assert!((1.0..=4.0).contains(&nees), "{}", summary(&r));
    assert!(r.nees_p95.expect("fusion on") <= 12.0, "{}", summary(&r));
    let d = r.gnss_delay_est_ms.expect("fusion on");
    assert!((d - 120.0).abs() <= 15.0, "{}", summary(&r));
}

/// Rows `SIM_GPS_LAG` 0.08, 0.16, 0.25 (`GPS_DELAY_MS` left at its
/// default, 120 ms for UBX): on the old filter the estimate error was
/// 0.102, 0.105 and 0.364 m RMS, and at 0.25 s 7,410 of 37,324 fixes were
/// refused (max 1.47 m, true cross-track 1.54 m).
///
/// Both with the board's gyro (the simulated rover's default) and without.
/// With it, the true cross-track while the 0.25 s latency is being learned
/// (the first minutes) is larger: 0.62 m measured against 0.28 m, the
/// gyro's stiffer heading leaving the wrong epoch's error in the position.
#[test]
fn issue27_unknown_receiver_latency_is_measured() {
    for (lag, gyro) in [0.08, 0.16, 0.25]
        .into_iter()
        .flat_map(|l| [(l, 0.0), (l, 1.0)])
    {
        let r = run(
            &rtk_with(&[(P::SIM_GPS_LAG, lag), (P::SIM_GYRO, gyro)]),
            "endurance_loop",
            4000.0,
        );
        eprintln!("SIM_GPS_LAG {lag}, SIM_GYRO {gyro}: {}", summary(&r));
        let xtrack_max = if gyro != 0.0 && lag > 0.2 { 0.7 } else { 0.3 };
        assert!(r.completed, "{lag}: {}", summary(&r));
        assert!(refused_share(&r) <= 0.01, "{lag}: {}", summary(&r));
        assert!(r.est_err_rms_m <= 0.05, "{lag}: {}", summary(&r));
        // The first minutes, while the latency is being learned, may be off
        // by a few decimetres; after them, centimetres.
        assert!(r.est_err_max_m <= 0.6, "{lag}: {}", summary(&r));
        let late = max_err_after(&r, 600.0);
        assert!(
            late <= 0.15,
            "{lag}: after 600 s {late:.3} m; {}",
            summary(&r)
        );
        assert!(r.true_max_xtrack_m <= xtrack_max, "{lag}: {}", summary(&r));
        let d = r.gnss_delay_est_ms.expect("fusion on");
        assert!((d - 1000.0 * lag).abs() <= 15.0, "{lag}: {}", summary(&r));
    }
}

/// Row `SIM_SLIP_PATCH 0.10`: patches of up to 10 % more slip. The old
/// filter refused 611 fixes, 1.54 m estimate error at worst, 1.64 m true
/// cross-track.
#[test]
fn issue27_slip_patches_do_not_lose_the_receiver() {
    let r = run(
        &rtk_with(&[(P::SIM_SLIP_PATCH, 0.10)]),
        "endurance_loop",
        4000.0,
    );
    eprintln!("SIM_SLIP_PATCH 0.10: {}", summary(&r));
    assert!(r.completed, "{}", summary(&r));
    assert!(refused_share(&r) <= 0.01, "{}", summary(&r));
    assert!(r.est_err_max_m <= 0.3, "{}", summary(&r));
    assert!(r.true_max_xtrack_m <= 0.3, "{}", summary(&r));
    assert!(r.nees_mean.expect("fusion on") <= 6.0, "{}", summary(&r));
}

/// Row "heavier ground" (8 % slip, 10 % patches every 3 m, 2 % lateral
/// slip, 3 % wheel mismatch, stronger undulation, a 5 Hz receiver 0.25 s
/// late with 3 cm noise and 2 cm bias): the old filter refused 25,056 of
/// 35,999 fixes and ended 6.2 m off at worst. Whether the mission
/// completes also depends on the navigator's runaway fix (another issue),
/// so the bounds are the estimator's.
#[test]
fn issue27_heavy_ground_keeps_the_receiver() {
    let p = rtk_with(&[
        (P::SIM_SLIP, 0.08),
        (P::SIM_SLIP_PATCH, 0.10),
        (P::SIM_PATCH_LEN, 3.0),
        (P::SIM_SLIP_LAT, 0.02),
        (P::SIM_WHL_R_ERR, 0.03),
        (P::SIM_UNDUL_V, 2.0),
        (P::SIM_UNDUL_LEN, 5.0),
        (P::SIM_GPS_HZ, 5.0),
        (P::SIM_GPS_LAG, 0.25),
        (P::SIM_GPS_NOISE, 0.03),
        (P::SIM_GPS_BIAS, 0.02),
    ]);
    let r = run(&p, "endurance_loop", 7200.0);
    eprintln!("heavy ground: {}", summary(&r));
    assert!(refused_share(&r) <= 0.01, "{}", summary(&r));
    assert!(r.est_err_rms_m <= 0.2, "{}", summary(&r));
    assert!(r.est_err_max_m <= 3.0, "{}", summary(&r));
    let d = r.gnss_delay_est_ms.expect("fusion on");
    assert!((d - 250.0).abs() <= 25.0, "{}", summary(&r));
}

/// Row "lawnmower, 27 s outage at 100 s" on the heavy ground: the old
/// filter was 6.5 m off at worst in this world (18 % of the 35 m driven
/// in the outage). Without a gyro the
/// heading error of the slipping wheels remains; the bound is on the
/// estimate at the outage's end, against the distance driven in it.
#[test]
fn issue27_outage_on_heavy_ground_lawnmower() {
    // With the board's gyro the heading no longer follows the slipping
    // wheels: the issue's 3 % of the distance driven in the outage. Without
    // it, the wheels' heading error remains.
    for (gyro, share, err_max_m) in [(1.0, 0.03, 1.0), (0.0, 0.07, 4.0)] {
        lawnmower_outage(gyro, share, err_max_m);
    }
}

fn lawnmower_outage(gyro: f64, share: f64, err_max_m: f64) {
    let (t0, len) = (100.0, 27.0);
    let p = rtk_with(&[
        (P::SIM_GYRO, gyro),
        (P::SIM_SLIP, 0.08),
        (P::SIM_SLIP_PATCH, 0.10),
        (P::SIM_PATCH_LEN, 3.0),
        (P::SIM_SLIP_LAT, 0.02),
        (P::SIM_WHL_R_ERR, 0.03),
        (P::SIM_UNDUL_V, 2.0),
        (P::SIM_UNDUL_LEN, 5.0),
        (P::SIM_GPS_HZ, 5.0),
        (P::SIM_GPS_LAG, 0.25),
        (P::SIM_GPS_NOISE, 0.03),
        (P::SIM_GPS_BIAS, 0.02),
        (P::SIM_GPS_OUT_T, t0),
        (P::SIM_GPS_OUT_LEN, len),
    ]);
    let r = run(&p, "lawnmower_survey", t0 + len + 60.0);
    let at = |t: f64| {
        r.track
            .iter()
            .find(|tp| tp.time_s >= t)
            .copied()
            .expect("in the run")
    };
    let driven = at(t0 + len).path_m - at(t0).path_m;
    let worst = r
        .track
        .iter()
        .filter(|tp| tp.time_s >= t0 && tp.time_s <= t0 + len + 1.0)
        .map(err)
        .fold(0.0, f64::max);
    eprintln!(
        "lawnmower outage, SIM_GYRO {gyro}: worst {worst:.2} m in {driven:.1} m driven ({:.1} %); {}",
        100.0 * worst / driven,
        summary(&r)
    );
    assert!(driven > 30.0, "{driven}");
    assert!(
        worst <= share * driven,
        "SIM_GYRO {gyro}: {worst:.2} m in {driven:.1} m"
    );
    assert!(r.est_err_max_m <= err_max_m, "{}", summary(&r));
}

/// Item 3: jumps of 5–20 m for up to 4 s (under EK_RESET_TIME) are never
/// taken: the estimate stays where it was and no reset happens.
#[test]
fn issue27_glitches_up_to_four_seconds_are_never_taken() {
    let t0 = 300.0;
    for (m, secs) in [(5.0, 4.0), (20.0, 4.0), (10.0, 1.0)] {
        let p = rtk_with(&[
            (P::SIM_GPS_GLT_T, t0),
            (P::SIM_GPS_GLT_LEN, secs),
            (P::SIM_GPS_GLT_M, m),
        ]);
        let r = run(&p, "endurance_loop", t0 + 60.0);
        let worst = max_err_after(&r, t0);
        eprintln!(
            "glitch {m} m for {secs} s: worst {worst:.3} m; {}",
            summary(&r)
        );
        assert_eq!(r.ekf_resets, 0, "{m} m {secs} s: {}", summary(&r));
        assert!(worst <= 0.15, "{m} m {secs} s: {worst:.3}");
        assert!(!r.texts.iter().any(|(_, t)| t.contains("reset")));
    }
}

/// Item 3: a permanent shift (a base station moved 3 m) is taken after
/// EK_RESET_TIME, once, with a STATUSTEXT saying how far, and the filter
/// is consistent after it: it does not refuse the shifted fixes again.
#[test]
fn issue27_a_permanent_shift_is_taken_once_and_announced() {
    let t0 = 300.0;
    let p = rtk_with(&[
        (P::SIM_GPS_GLT_T, t0),
        (P::SIM_GPS_GLT_LEN, 1000.0),
        (P::SIM_GPS_GLT_M, 3.0),
    ]);
    let r = run(&p, "endurance_loop", t0 + 120.0);
    eprintln!(
        "shift: {}; {:?}",
        summary(&r),
        r.texts
            .iter()
            .filter(|(_, t)| t.contains("EKF"))
            .collect::<Vec<_>>()
    );
    assert_eq!(r.ekf_resets, 1, "{}", summary(&r));
    let reset = r
        .texts
        .iter()
        .find(|(_, t)| t.contains("position reset onto GNSS, moved"))
        .expect("announced");
    assert!(reset.0 >= t0 + 5.0 && reset.0 <= t0 + 6.5, "{reset:?}");
    let moved: f64 = reset
        .1
        .rsplit("moved ")
        .next()
        .and_then(|s| s.trim_end_matches(" m").parse().ok())
        .expect("a distance");
    assert!((moved - 3.0).abs() < 0.3, "{reset:?}");
    // Only the fixes of EK_RESET_TIME were refused (5 s at 10 Hz).
    assert!(r.gnss_rejected <= 55, "{}", summary(&r));
    // Navigation has the new position within 1.5 s (EK_OUT_TC, not the
    // slew limit of ordinary corrections: 3 m at 0.8 m/s takes 3.75 s).
    let after = r
        .track
        .iter()
        .find(|tp| tp.time_s >= reset.0 + 1.5)
        .expect("a track after the reset");
    let off_after =
        (after.est_ne_m.0 - after.true_ne_m.0 - 3.0).hypot(after.est_ne_m.1 - after.true_ne_m.1);
    assert!(
        off_after < 0.3,
        "{off_after:.2} m off 1.5 s after the reset"
    );
    // The estimate follows the receiver's new reference: 3 m North of the truth.
    let last = r.track.last().expect("a track");
    let off = (last.est_ne_m.0 - last.true_ne_m.0 - 3.0).hypot(last.est_ne_m.1 - last.true_ne_m.1);
    assert!(off < 0.1, "{off}");
}

/// Drive a mission through a world's glitch: the report (the mission
/// completed) and how far the glitch pulled the estimate (m).
fn run_through_glitch(p: &ParamStore, m: &str, max_s: f64) -> (MissionReport, f64) {
    let r = run(p, m, max_s);
    assert!(r.completed, "{m}: {:?}", r.stopped);
    let pull = r.glitch_pull_m.expect("drove through the glitch");
    (r, pull)
}

/// A glitch right after an outage (`tests/worlds/glitch_after_outage.parm`,
/// a world of the field sweep): when the fixes come back the filter is
/// still unsure, and its gate alone let the 18.5 m glitch pull the estimate
/// 1.7–1.9 m north, after refusing the good fixes before it as too far
/// (the filter sure of the wrong side) until a reset. Now the first fixes
/// after a gap are tested with a doubt of at least 3 % of the way rolled,
/// and a fix that jumps from the last one fused by more than the odometry
/// explains is refused whatever the filter's doubt.
#[test]
fn a_glitch_after_an_outage_is_not_taken() {
    let p = regression_world("glitch_after_outage");
    for (m, max_s) in [("slalom", 500.0), ("lawnmower_survey", 1500.0)] {
        let (r, pull) = run_through_glitch(&p, m, max_s);
        assert!(
            pull <= 0.3,
            "{m}: the glitch pulled the estimate {pull:.2} m"
        );
        let err = r.glitch_err_max_m.expect("drove through the glitch");
        assert!(err <= 0.5, "{m}: {err:.2} m off around the glitch");
        // The good fixes after the outage were taken without a reset.
        assert_eq!(r.ekf_resets, 0, "{m}");
        assert!(r.gnss_rejected <= 10, "{m}: {} refused", r.gnss_rejected);
    }
}

/// A glitch that outlasts an outage: the first fixes after 27 s without
/// GNSS are 9 m off for 0.4 s. With the doubt after a gap at 3 % of the
/// way rolled (1.6 m here) the first of them was inside the gate and the
/// mission ended 8.7 m from where the estimate put it; at 1 % of it, with
/// the latency in the filter's state and its covariance consistent, the
/// glitch is refused and the good fixes after it taken.
#[test]
fn a_glitch_at_an_outages_end_is_not_taken() {
    let p = regression_world("glitch_at_outage_end");
    let (r, pull) = run_through_glitch(&p, "square_20m", 300.0);
    assert!(pull <= 0.3, "the glitch pulled the estimate {pull:.2} m");
    // What is left is the outage's own drift (2–3 % of the 55 m driven
    // in it), and at the last waypoint the estimate is back on the truth.
    assert!(r.est_err_max_m <= 2.0, "{}", summary(&r));
    let last = r.track.last().expect("a track");
    assert!(
        err(last) <= 0.5,
        "{:.2} m off at the end; {}",
        err(last),
        summary(&r)
    );
}

/// A glitch's positions are refused, its velocities (the receiver's
/// Doppler, which multipath does not move) are not: an 11.7 m glitch of
/// 2.9 s on slipping ground. Refusing both, the filter dead-reckoned on the
/// rear wheels through a slip patch and drifted 0.50 m along the leg
/// towards the glitch; with the velocities 0.17 m.
#[test]
fn a_glitch_leaves_the_receivers_velocity_in_use() {
    let p = regression_world("glitch_on_slipping_ground");
    let (r, pull) = run_through_glitch(&p, "lawnmower_survey", 1500.0);
    let err = r.glitch_err_max_m.expect("drove through the glitch");
    eprintln!("pull {pull:.3} m, error {err:.3} m");
    assert!(pull <= 0.25, "the glitch pulled the estimate {pull:.2} m");
    assert!(err <= 0.25, "{err:.2} m off around the glitch");
}

/// The same world with every fix fused as white noise (as before
/// `EK_FIX_DECORR`).
fn fixes_as_white(p: &ParamStore) -> ParamStore {
    let mut white = p.clone();
    white.set(P::EK_FIX_DECORR, 0.0).unwrap();
    white
}

/// A glitch inside a 3D receiver's own noise (a world of the 3D-fix
/// sweep): fused as independent fixes, its 39 fixes at 10 Hz pulled the
/// estimate 2.7 m; fused as the correlated fixes they are, each moves the
/// estimate a tenth as much and the glitch is over before it adds up.
#[test]
fn a_glitch_in_a_3d_receivers_noise_is_not_taken() {
    let p = regression_world("glitch_in_3d_fix_noise");
    let (r, pull) = run_through_glitch(&p, "slalom", 500.0);
    eprintln!("pull {pull:.3} m, error max {:.3} m", r.est_err_max_m);
    assert!(pull <= 1.2, "the glitch pulled the estimate {pull:.2} m");
    let w = run(&fixes_as_white(&p), "slalom", 500.0);
    let w_pull = w.glitch_pull_m.expect("drove through the glitch");
    assert!(
        w_pull > 2.0 * pull,
        "fixes fused as white: pull {w_pull:.2} m"
    );
}

/// A 3D receiver whose error is mostly a bias wandering over a minute
/// (a world of the 3D-fix sweep): the filter must know it is metres off,
/// not believe itself ten times better than it is.
#[test]
fn a_wandering_3d_fix_keeps_the_filter_honest() {
    let p = regression_world("wandering_3d_fix_bias");
    let r = run(&p, "lawnmower_survey", 1500.0);
    assert!(r.completed, "{:?}", r.stopped);
    let nees = r.nees_mean.expect("aligned");
    eprintln!("NEES mean {nees:.1}, error max {:.2} m", r.est_err_max_m);
    // χ² with two degrees of freedom has mean 2; the bias's minute-long
    // excursions keep it above that, not at the hundreds of white fixes.
    assert!(nees <= 40.0, "NEES mean {nees:.1}");
    assert!(r.est_err_max_m <= 3.2, "{:.2} m", r.est_err_max_m);
    let w = run(&fixes_as_white(&p), "lawnmower_survey", 1500.0);
    let w_nees = w.nees_mean.expect("aligned");
    assert!(
        w_nees > 100.0,
        "fixes fused as white: NEES mean {w_nees:.1}"
    );
    assert!(
        w.est_err_max_m > r.est_err_max_m,
        "{:.2} m",
        w.est_err_max_m
    );
}

/// A glitch that begins as an outage ends, with a 3D receiver (a world of
/// the 3D-fix sweep): the filter's doubt is metres and every glitched fix
/// is inside the gate, so what is left is how much each may move it. The
/// first fix after the gap counts as any other of the receiver's.
#[test]
fn a_glitch_at_a_3d_outages_end_is_taken_as_one_fix_of_many() {
    let p = regression_world("glitch_at_3d_outage_end");
    let (r, pull) = run_through_glitch(&p, "slalom", 500.0);
    eprintln!("pull {pull:.3} m, error max {:.3} m", r.est_err_max_m);
    assert!(pull <= 1.2, "the glitch pulled the estimate {pull:.2} m");
}

/// The Hall speed corrects the scale (`EK_HALL_USE`): on patchy ground
/// (up to 10 % more slip over 4 m stretches), with the front wheel
/// spinning 0.5–2 times the rear wheels' slip (a share the filter is not
/// told) and a driven wheel 1.5 % larger than `WHL_DRV_RADIUS`, twelve
/// worlds of the slalom, each with a 20 s outage: dead-reckoned on the
/// slip the Hall speed measures, not on the ground's average.
#[test]
fn the_hall_speed_keeps_the_scale_on_patchy_ground() {
    let worlds = |hall_use: f64| -> (Vec<f64>, Vec<f64>) {
        (0..12)
            .map(|i| {
                let p = rtk_with(&[
                    (P::EK_HALL_USE, hall_use),
                    (P::SIM_SEED, f64::from(100 + i)),
                    (P::SIM_SLIP, 0.02),
                    (P::SIM_SLIP_PATCH, 0.10),
                    (P::SIM_PATCH_LEN, 4.0),
                    (P::SIM_SPIN_RATIO, 0.5 + 1.5 * f64::from(i) / 11.0),
                    (P::SIM_DRV_R_ERR, 0.015),
                    (P::SIM_HALL_NSE, 0.03),
                    (P::SIM_GPS_OUT_T, 30.0),
                    (P::SIM_GPS_OUT_LEN, 20.0),
                ]);
                let r = run(&p, "slalom", 600.0);
                assert!(r.completed, "{}", summary(&r));
                (r.outage_end_err_m.expect("an outage"), r.est_err_rms_m)
            })
            .unzip()
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (end_with, rms_with) = worlds(1.0);
    let (end_without, rms_without) = worlds(0.0);
    eprintln!(
        "outage end mean {:.3} / {:.3} m, worst {:.3} / {:.3} m; RMS {:.3} / {:.3} m (with / without)",
        mean(&end_with),
        mean(&end_without),
        end_with.iter().fold(0.0f64, |a, &b| a.max(b)),
        end_without.iter().fold(0.0f64, |a, &b| a.max(b)),
        mean(&rms_with),
        mean(&rms_without)
    );
    assert!(mean(&end_with) <= 0.10, "with the Hall speed: {end_with:?}");
    assert!(mean(&rms_with) <= 0.06, "with the Hall speed: {rms_with:?}");
    assert!(
        mean(&end_without) >= 2.0 * mean(&end_with),
        "without: {end_without:?}"
    );
}
