//! The files shipped in the repository are what the code says they are:
//! generated parameter files match the table, every mission parses and
//! drives to completion in the simulator, and example parameters load.

use std::path::{Path, PathBuf};
use trikepilot::app::scenario::run_mission;
use trikepilot::mission::wpl;
use trikepilot::params::{file, ParamStore, P};

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn read(p: &str) -> String {
    std::fs::read_to_string(repo(p)).unwrap_or_else(|e| panic!("{p}: {e}"))
}

fn missions() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo("missions"))
        .expect("missions/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "waypoints"))
        .collect();
    v.sort();
    v
}

#[test]
fn parameter_metadata_files_match_the_table() {
    assert_eq!(
        read("params/metadata.json"),
        trikepilot::params::metadata::render_json(),
        "params/metadata.json is stale: regenerate with `trikepilot params metadata > params/metadata.json`"
    );
    assert_eq!(
        read("params/metadata.xml"),
        trikepilot::params::metadata::render_xml(),
        "params/metadata.xml is stale: regenerate with `trikepilot params metadata --format xml > params/metadata.xml`"
    );
}

/// The shipped missions are written exactly as MAVProxy's `wp save` writes
/// them, so reading one and writing it back gives the same bytes.
#[test]
fn missions_are_in_mavproxy_format() {
    for path in missions() {
        let text = std::fs::read_to_string(&path).expect("readable");
        let items = wpl::parse(&text).unwrap_or_else(|e| panic!("{}: {e:?}", path.display()));
        assert_eq!(
            wpl::render_mavproxy(&items, 0),
            text,
            "{} is not byte-for-byte what MAVProxy writes",
            path.display()
        );
    }
}

#[test]
fn defaults_file_and_parameter_doc_match_the_table() {
    assert_eq!(
        read("params/defaults.parm"),
        file::render_documented(),
        "params/defaults.parm is stale: regenerate with `trikepilot params defaults > params/defaults.parm`"
    );
    assert_eq!(
        read("docs/parameters.md"),
        file::render_markdown(),
        "docs/parameters.md is stale: regenerate with `trikepilot params doc > docs/parameters.md`"
    );
    let mut store = ParamStore::new();
    assert!(store.apply_text(&read("params/defaults.parm")).is_empty());
    assert_eq!(store.values(), ParamStore::new().values());
}

#[test]
fn example_rover_parameters_load() {
    let mut store = ParamStore::new();
    let errors = store.apply_text(&read("params/example-rover.parm"));
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(store.get(P::VEH_WHEELBASE), 1.2);
}

#[test]
fn there_are_at_least_five_missions_and_all_parse() {
    let all = missions();
    assert!(all.len() >= 5, "{all:?}");
    for m in all {
        let text = std::fs::read_to_string(&m).expect("readable");
        let items = wpl::parse(&text).unwrap_or_else(|e| panic!("{}: {e:?}", m.display()));
        assert!(items.len() >= 3, "{}", m.display());
        // Rendering and parsing again gives the same items.
        assert_eq!(
            wpl::parse(&wpl::render(&items, 0)).expect("re-parse"),
            items
        );
    }
}

#[test]
fn every_mission_completes_in_the_simulator_reaching_every_waypoint() {
    let p = ParamStore::new();
    for m in missions() {
        let items = wpl::parse(&std::fs::read_to_string(&m).expect("readable")).expect("parses");
        // The endurance mission (the `sim mission` benchmark) drives for over an hour.
        let r = run_mission(&p, items, 4000.0).expect("runs");
        assert!(r.completed, "{}: not completed: {r:?}", m.display());
        assert!(
            r.max_wp_miss_m < p.get(P::WP_RADIUS),
            "{}: a waypoint missed by {:.2} m",
            m.display(),
            r.max_wp_miss_m
        );
        assert!(r.max_xtrack_m < 2.0, "{}: {r:?}", m.display());
    }
}

/// The target: on the 20 m square at 2 m/s, RMS cross-track error on
/// the straight parts under 0.05 m and every waypoint within WP_RADIUS.
#[test]
fn square_meets_the_tracking_target_and_is_deterministic() {
    let p = ParamStore::new();
    assert_eq!(p.get(P::CRUISE_SPEED), 2.0);
    let items = wpl::parse(&read("missions/square_20m.waypoints")).expect("parses");
    let a = run_mission(&p, items.clone(), 600.0).expect("runs");
    assert!(a.completed);
    assert!(
        a.rms_xtrack_m < 0.05,
        "RMS cross-track {:.4} m",
        a.rms_xtrack_m
    );
    assert!(a.max_wp_miss_m < 1.0, "worst miss {:.3} m", a.max_wp_miss_m);
    assert_eq!(a.reached, vec![1, 2, 3, 4]);
    let b = run_mission(&p, items, 600.0).expect("runs");
    assert_eq!(
        (
            a.sim_time_s,
            a.rms_xtrack_m,
            a.max_xtrack_m,
            a.wp_miss_m.clone()
        ),
        (b.sim_time_s, b.rms_xtrack_m, b.max_xtrack_m, b.wp_miss_m)
    );
}

/// The corner missions are what their names say: 20 m legs turning by the
/// named angle, alternately left and right (their goal is tested in
/// tests/sharp_corners.rs).
#[test]
fn corner_missions_turn_by_their_named_angle() {
    use trikepilot::navigation::geo::GeoPoint;
    for angle in [90.0, 120.0, 135.0, 150.0, 170.0f64] {
        let f = format!("missions/corners_{angle:03}.waypoints");
        let items = wpl::parse(&read(&f)).expect("parses");
        let home = GeoPoint::new(items[0].lat_deg(), items[0].lon_deg(), 0.0);
        let pts: Vec<(f64, f64)> = items
            .iter()
            .map(|i| home.ne_to(&GeoPoint::new(i.lat_deg(), i.lon_deg(), 0.0)))
            .collect();
        assert_eq!(pts.len(), 6, "{f}");
        let mut sign = 0.0;
        for w in pts.windows(3) {
            let d1 = (w[1].0 - w[0].0, w[1].1 - w[0].1);
            let d2 = (w[2].0 - w[1].0, w[2].1 - w[1].1);
            // 6-decimal degrees: legs within 0.15 m, angles within 0.5°.
            assert!((d1.0.hypot(d1.1) - 20.0).abs() < 0.15, "{f}");
            let turn = (d1.0 * d2.1 - d1.1 * d2.0).atan2(d1.0 * d2.0 + d1.1 * d2.1);
            assert!((turn.abs().to_degrees() - angle).abs() < 0.5, "{f}: {turn}");
            assert!(turn.signum() != sign, "{f}: turns alternate");
            sign = turn.signum();
        }
    }
}

#[test]
fn jumps_repeat_as_counted() {
    let p = ParamStore::new();
    let items = wpl::parse(&read("missions/jumps_and_speeds.waypoints")).expect("parses");
    let r = run_mission(&p, items, 2000.0).expect("runs");
    assert!(r.completed);
    // The file jumps back to item 2 twice: the loop's waypoints are reached three times.
    assert_eq!(r.reached, vec![2, 3, 5, 6, 2, 3, 5, 6, 2, 3, 5, 6, 9]);
}

/// The shipped simulator worlds load cleanly and are the worlds their
/// comments describe.
#[test]
fn simulator_world_files_load() {
    let load = |f: &str| {
        let mut store = ParamStore::new();
        let errors = store.apply_text(&read(f));
        assert!(errors.is_empty(), "{f}: {errors:?}");
        store
    };
    let ideal = load("params/sim-ideal.parm");
    for p in [
        P::SIM_SLIP,
        P::SIM_SLIP_PATCH,
        P::SIM_SLIP_LAT,
        P::SIM_WHL_R_ERR,
        P::SIM_UNDUL_V,
        P::SIM_SPEED_NOISE,
        P::SIM_GPS_TYPE,
        P::EK3_ENABLE,
    ] {
        assert_eq!(ideal.get(p), 0.0, "{p:?}");
    }
    let rtk = load("params/sim-rtk.parm");
    assert_eq!(rtk.get(P::SIM_GPS_TYPE), 6.0);
    assert_eq!(rtk.get(P::SIM_GPS_NOISE), 0.02);
    assert_eq!(rtk.get(P::SIM_SLIP), 0.02);
    assert_eq!(rtk.get(P::EK3_ENABLE), 1.0);
    let gnss = load("params/sim-gnss.parm");
    assert_eq!(gnss.get(P::SIM_GPS_TYPE), 3.0);
    assert_eq!(gnss.get(P::SIM_GPS_NOISE), 1.5);
    assert_eq!(gnss.get(P::SIM_GPS_BIAS), 0.5);
    // Same ground in both outdoor worlds.
    for p in [
        P::SIM_SLIP,
        P::SIM_SLIP_PATCH,
        P::SIM_SLIP_LAT,
        P::SIM_WHL_R_ERR,
        P::SIM_UNDUL_V,
    ] {
        assert_eq!(rtk.get(p), gnss.get(p), "{p:?}");
    }
}

#[test]
fn the_safety_documents_known_limits_agree_with_the_parameters() {
    // The known limits must not deny a feature the vehicle has: with the
    // FENCE_* parameters in the table there is a geofence to describe.
    let doc = read("docs/safety.md");
    let limits = doc
        .split("## Known limits")
        .nth(1)
        .expect("a Known limits section");
    let limits = limits.split("\n## ").next().unwrap_or(limits);
    let has_fence = ["FENCE_ENABLE", "FENCE_TYPE", "FENCE_RADIUS", "FENCE_ACTION"]
        .iter()
        .all(|n| trikepilot::params::table::find(n).is_some());
    assert!(has_fence);
    assert!(
        !limits.to_lowercase().contains("no geofence"),
        "docs/safety.md says there is no geofence:\n{limits}"
    );
    assert!(limits.contains("FENCE_TYPE"), "{limits}");
}
