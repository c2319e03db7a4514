//! `trikepilot sweep` end to end, small: a few worlds on the 20 m square.
//! The rows are byte-identical whatever the thread count and however the
//! sweep is split; a failed threshold fails the command; a bad spec is
//! reported with its line and column; a row replays to its own figures.

use std::path::{Path, PathBuf};
use std::process::Command;

use trikepilot::sweep::{self, Shard, SweepOptions};

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_trikepilot"))
}

/// Two classes, events likely, on the square: 3 + 2 worlds.
fn spec_text(thresholds: &str) -> String {
    format!(
        r#"
name = "tiny"
seed = 7
worlds = 3
thresholds = [{thresholds}]
[[mission]]
file = "{square}"
max_time_s = 200
[random]
SIM_DC_GAIN = {{ dist = "uniform", min = 0.21, max = 0.39 }}
SIM_DELAY = {{ dist = "uniform", min = 0.2, max = 0.4 }}
SIM_SLIP = {{ dist = "uniform", min = 0.0, max = 0.06 }}
SIM_WHL_R_ERR = {{ dist = "normal", mean = 0.0, sd = 0.01, min = -0.02, max = 0.02 }}
[outage]
probability = 0.5
start_s = {{ dist = "uniform", min = 5, max = 30 }}
length_s = {{ dist = "uniform", min = 5, max = 20 }}
[glitch]
probability = 0.5
start_s = {{ dist = "uniform", min = 5, max = 30 }}
length_s = {{ dist = "uniform", min = 1, max = 4 }}
size_m = {{ dist = "uniform", min = 5, max = 20 }}
[[class]]
name = "rtk"
[class.random]
SIM_GPS_NOISE = {{ dist = "log-uniform", min = 0.01, max = 0.04 }}
SIM_GPS_HZ = {{ dist = "choice", values = [5, 10] }}
[[class]]
name = "gnss"
worlds = 2
[class.fixed]
SIM_GPS_TYPE = 3
GPS_DELAY_MS = 200
[class.random]
SIM_GPS_NOISE = {{ dist = "uniform", min = 0.8, max = 2.5 }}
"#,
        square = repo("missions/square_20m.waypoints").display()
    )
}

fn write_spec(dir: &Path, thresholds: &str) -> PathBuf {
    let p = dir.join("tiny.toml");
    std::fs::write(&p, spec_text(thresholds)).unwrap();
    p
}

fn lines(spec: &sweep::SweepSpec, opts: &SweepOptions) -> Vec<String> {
    sweep::run::run(spec, opts)
        .unwrap()
        .rows
        .iter()
        .map(|r| r.to_line())
        .collect()
}

#[test]
fn rows_are_the_same_bytes_on_one_thread_and_on_two() {
    let d = tempfile::tempdir().unwrap();
    let spec = sweep::spec::load(&write_spec(d.path(), "")).unwrap();
    let one = lines(
        &spec,
        &SweepOptions {
            threads: Some(1),
            ..Default::default()
        },
    );
    let two = lines(
        &spec,
        &SweepOptions {
            threads: Some(2),
            ..Default::default()
        },
    );
    assert_eq!(one.len(), 5);
    assert_eq!(one, two);
    // Worlds differ from one another (the draws are not all alike)…
    assert_ne!(one[0], one[1]);
    // … and a world's values depend on its index only, not on how many
    // worlds the sweep has.
    let fewer = lines(
        &spec,
        &SweepOptions {
            worlds: Some(1),
            threads: Some(2),
            ..Default::default()
        },
    );
    let row = |l: &str| serde_json::from_str::<sweep::rows::Row>(l).unwrap();
    assert_eq!(row(&fewer[0]).values, row(&one[0]).values);
    assert_eq!(row(&fewer[0]).figures, row(&one[0]).figures);
    assert_eq!(row(&fewer[1]).values, row(&one[3]).values, "gnss world 0");
}

#[test]
fn shards_merge_into_exactly_the_unsplit_rows_and_summary() {
    let d = tempfile::tempdir().unwrap();
    let spec = write_spec(d.path(), "\"completed.rate >= 0.0\"");
    let out = |name: &str| d.path().join(name);
    let run = |args: &[&str], envs: &[(&str, &str)]| {
        let o = bin()
            .arg("sweep")
            .arg(&spec)
            .args(args)
            .arg("--quiet")
            .envs(envs.iter().copied())
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let whole = run(
        &[
            "--json",
            "--threads",
            "2",
            "--out",
            out("whole.jsonl").to_str().unwrap(),
        ],
        &[],
    );
    run(
        &["--shard", "0/2", "--out", out("s0.jsonl").to_str().unwrap()],
        &[],
    );
    // The second shard as a Kubernetes Indexed Job would run it.
    run(
        &[
            "--shard",
            "auto",
            "--threads",
            "1",
            "--out",
            out("s1.jsonl").to_str().unwrap(),
        ],
        &[
            ("JOB_COMPLETION_INDEX", "1"),
            ("TRIKEPILOT_SHARD_COUNT", "2"),
        ],
    );
    let s0 = std::fs::read_to_string(out("s0.jsonl")).unwrap();
    let s1 = std::fs::read_to_string(out("s1.jsonl")).unwrap();
    assert_eq!((s0.lines().count(), s1.lines().count()), (3, 2));
    let o = bin()
        .args(["sweep", "merge", "--json", "--spec"])
        .arg(&spec)
        .arg("--out")
        .arg(out("merged.jsonl"))
        .arg(out("s1.jsonl"))
        .arg(out("s0.jsonl"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        o.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let whole_rows = std::fs::read(out("whole.jsonl")).unwrap();
    assert_eq!(std::fs::read(out("merged.jsonl")).unwrap(), whole_rows);
    // The summaries are equal but for the rows' file named in the replay commands.
    let summary = |text: &str| {
        let v: serde_json::Value = serde_json::from_str(text).unwrap();
        let mut s = v["summary"].clone();
        for w in s["worst"].as_array_mut().unwrap() {
            let replay = w["replay"].as_str().unwrap().to_string();
            assert!(replay.starts_with("trikepilot sweep replay "), "{replay}");
            w["replay"] = serde_json::Value::Null;
        }
        s
    };
    let merged = String::from_utf8(o.stdout).unwrap();
    assert_eq!(summary(&merged), summary(&whole));
    assert_eq!(summary(&whole)["runs"], 5);
    // A shard given twice is refused, not counted twice.
    let o = bin()
        .args(["sweep", "merge", "--out"])
        .arg(out("twice.jsonl"))
        .arg(out("s0.jsonl"))
        .arg(out("s0.jsonl"))
        .output()
        .unwrap();
    assert!(!o.status.success());
}

#[test]
fn a_failed_threshold_fails_the_command() {
    let d = tempfile::tempdir().unwrap();
    let run = |thresholds: &str| {
        let spec = write_spec(d.path(), thresholds);
        bin()
            .arg("sweep")
            .arg(&spec)
            .args(["--worlds", "1", "--quiet", "--out"])
            .arg(d.path().join("t.jsonl"))
            .output()
            .unwrap()
    };
    let pass = run("\"completed.rate >= 0.0\", \"true_max_xtrack_m.max <= 1000\"");
    assert!(
        pass.status.success(),
        "{}",
        String::from_utf8_lossy(&pass.stderr)
    );
    assert!(String::from_utf8_lossy(&pass.stdout).contains("PASS completed.rate >= 0"));
    let fail = run("\"true_max_xtrack_m.p95 <= 0.0\"");
    assert!(!fail.status.success());
    let out = String::from_utf8_lossy(&fail.stdout);
    assert!(
        out.contains("FAIL true_max_xtrack_m.p95 <= 0 (all)"),
        "{out}"
    );
    // A threshold on a figure no run has fails too, rather than passing unseen.
    let unknown = run("\"no_such_figure_m.max <= 1\"");
    assert!(!unknown.status.success());
    // The library says the same.
    let spec = sweep::spec::load(&d.path().join("tiny.toml")).unwrap();
    let o = sweep::sweep(
        &spec,
        &SweepOptions {
            worlds: Some(1),
            shard: Shard::default(),
            ..Default::default()
        },
        &sweep::Outputs::default(),
    )
    .unwrap();
    assert_eq!(o.summary.failed_thresholds(), 1);
}

#[test]
fn spec_errors_are_reported_with_line_and_column() {
    let d = tempfile::tempdir().unwrap();
    let bad = d.path().join("bad.toml");
    std::fs::write(
        &bad,
        format!(
            "seed = 1\n[[mission]]\nfile = \"{}\"\n[random]\nSIM_SLIP = {{ dist = \"uniform\", min = 0.3, max = 0.9 }}\nSIM_NOPE = {{ dist = \"uniform\", min = 0, max = 1 }}\n",
            repo("missions/square_20m.waypoints").display()
        ),
    )
    .unwrap();
    let o = bin().args(["sweep", "check"]).arg(&bad).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(
            "bad.toml:5:12: SIM_SLIP: draws from 0.3 to 0.9 leave the allowed range [0, 0.5]"
        ),
        "{err}"
    );
    assert!(
        err.contains("bad.toml:6:1: unknown parameter SIM_NOPE"),
        "{err}"
    );
    // The run refuses it the same way, before running anything.
    let o = bin().arg("sweep").arg(&bad).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.toml:6:1:"));
    // A syntax error.
    std::fs::write(&bad, "seed = 1\nworlds = = 3\n").unwrap();
    let o = bin().args(["sweep", "check"]).arg(&bad).output().unwrap();
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("bad.toml:2:10:"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn a_row_replays_to_its_own_figures() {
    let d = tempfile::tempdir().unwrap();
    let spec = write_spec(d.path(), "");
    let rows = d.path().join("r.jsonl");
    let o = bin()
        .arg("sweep")
        .arg(&spec)
        .args(["--quiet", "--out"])
        .arg(&rows)
        .arg("--report")
        .arg(d.path().join("report"))
        .arg("--csv")
        .arg(d.path().join("r.csv"))
        .output()
        .unwrap();
    assert!(o.status.success());
    let csv = std::fs::read_to_string(d.path().join("r.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("run_id,run_index,class,world,mission,world_seed,outcome,"));
    for col in [
        "SIM_DC_GAIN",
        "SIM_GPS_OUT_LEN",
        "SIM_SEED",
        "true_max_xtrack_m",
        "gnss_refused_fraction",
    ] {
        assert!(header.split(',').any(|c| c == col), "{col} in {header}");
    }
    assert!(!header.contains("wall_time_s") && !header.contains("speedup"));
    assert_eq!(csv.lines().count(), 6);
    let html = std::fs::read_to_string(d.path().join("report/index.html")).unwrap();
    assert!(html.contains("trikepilot sweep replay"));
    assert!(html.contains("plots/cdf_true_max_xtrack_m.svg"));
    assert!(d
        .path()
        .join("report/plots/scatter_true_max_xtrack_m__SIM_DELAY.svg")
        .exists());
    let o = bin()
        .args(["sweep", "replay", "--json"])
        .arg(&rows)
        .arg("gnss-1-square_20m")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("every figure as in the row"));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let all = sweep::rows::read_rows(&rows).unwrap();
    let row = &sweep::rows::find(&all, "gnss-1-square_20m").unwrap().row;
    for key in ["true_max_xtrack_m", "gnss_fixes", "completed", "sim_time_s"] {
        assert_eq!(report[key], row.figures[key], "{key}");
    }
    // As `sim mission --json`: the wall clock is there too.
    assert!(report["wall_time_s"].is_number());
    let o = bin()
        .args(["sweep", "replay"])
        .arg(&rows)
        .arg("rtk-9-square_20m")
        .output()
        .unwrap();
    assert!(!o.status.success());
}

/// The shipped envelopes load, draw at least the issue's ranges, and the
/// single-mission specs draw exactly what field-rtk.toml draws.
#[test]
fn shipped_sweeps_hold_the_promised_envelope() {
    let load = |f: &str| sweep::spec::load(&repo(f)).unwrap();
    let rtk = load("sweeps/field-rtk.toml");
    let gnss = load("sweeps/field-gnss.toml");
    let support = |s: &sweep::SweepSpec, name: &str| {
        s.classes[0]
            .random
            .iter()
            .find(|r| r.name == name)
            .unwrap_or_else(|| panic!("{name} is not randomized in {}", s.name))
            .dist
            .support()
    };
    for s in [&rtk, &gnss] {
        let names: Vec<&str> = s.missions.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["square_20m", "slalom", "lawnmower_survey"]);
        assert_eq!(s.classes[0].worlds, 1000);
        let (lo, hi) = support(s, "SIM_DC_GAIN");
        assert!(lo <= 0.3 * 0.7 + 1e-12 && hi >= 0.3 * 1.3 - 1e-12);
        assert_eq!(support(s, "SIM_DELAY"), (0.2, 0.4));
        let (lo, hi) = support(s, "SIM_POLE1");
        assert!(lo <= 0.44 * 0.8 + 1e-12 && hi >= 0.44 * 1.2 - 1e-12);
        assert_eq!(support(s, "SIM_SLIP"), (0.0, 0.06));
        assert_eq!(support(s, "SIM_SLIP_PATCH"), (0.0, 0.08));
        assert_eq!(support(s, "SIM_PATCH_LEN"), (2.0, 10.0));
        assert_eq!(support(s, "SIM_SLIP_LAT"), (0.0, 0.015));
        assert_eq!(support(s, "SIM_WHL_R_ERR"), (-0.02, 0.02));
        assert_eq!(support(s, "SIM_UNDUL_V"), (0.0, 2.0));
        let ev = &s.classes[0].events;
        assert_eq!(ev.len(), 2);
        let glitch = &ev[0];
        assert_eq!((glitch.kind.name(), glitch.probability), ("glitch", 0.3));
        assert_eq!(glitch.length_s.support(), (1.0, 4.0));
        assert_eq!(glitch.size_m.as_ref().unwrap().support(), (5.0, 20.0));
        let outage = &ev[1];
        assert_eq!((outage.kind.name(), outage.probability), ("outage", 0.4));
        assert_eq!(outage.length_s.support(), (5.0, 30.0));
    }
    assert_eq!(support(&rtk, "SIM_GPS_NOISE"), (0.01, 0.04));
    assert_eq!(support(&rtk, "SIM_GPS_BIAS"), (0.0, 0.03));
    assert_eq!(support(&rtk, "SIM_GPS_LAG"), (0.06, 0.22));
    assert_eq!(support(&rtk, "SIM_GPS_HZ"), (5.0, 10.0));
    let gps_delay = trikepilot::params::table::find("GPS_DELAY_MS").unwrap();
    assert!(!rtk.classes[0].fixed.iter().any(|(i, _)| *i == gps_delay));
    assert_eq!(support(&gnss, "SIM_GPS_NOISE"), (0.8, 2.5));
    assert_eq!(support(&gnss, "SIM_GPS_BIAS"), (0.2, 1.2));
    assert_eq!(support(&gnss, "SIM_GPS_LAG"), (0.1, 0.3));
    assert_eq!(support(&gnss, "SIM_GPS_HZ"), (1.0, 10.0));
    for f in ["sweeps/square-rtk.toml", "sweeps/endurance-rtk.toml"] {
        let s = load(f);
        let (a, b) = (&s.classes[0], &rtk.classes[0]);
        assert_eq!(format!("{:?}", a.random), format!("{:?}", b.random), "{f}");
        assert_eq!(a.fixed, b.fixed, "{f}");
        assert_eq!(a.events, b.events, "{f}");
    }
}

#[test]
fn absurd_options_are_refused_before_anything_runs() {
    let d = tempfile::tempdir().unwrap();
    let spec = sweep::spec::load(&write_spec(d.path(), "")).unwrap();
    for opts in [
        SweepOptions {
            worlds: Some(0),
            ..Default::default()
        },
        SweepOptions {
            worlds: Some(u64::MAX),
            ..Default::default()
        },
        SweepOptions {
            threads: Some(0),
            ..Default::default()
        },
    ] {
        let e = sweep::run::run(&spec, &opts).unwrap_err();
        assert!(matches!(e, sweep::SweepError::Options(_)), "{e}");
    }
}

/// A mission with its fence (`fence = "…"` beside `file`): the shipped
/// fence sweep draws field-rtk.toml's worlds, each run carries the fence's
/// truth figures and names the fence file, and a row replays with it to
/// its own figures. A fence that does not check is the spec's problem.
#[test]
fn a_fenced_mission_sweeps_and_replays_with_its_fence() {
    let spec = sweep::spec::load(&repo("sweeps/fence-rtk.toml")).unwrap();
    let rtk = sweep::spec::load(&repo("sweeps/field-rtk.toml")).unwrap();
    let m = &spec.missions[0];
    assert_eq!(m.name, "pond_field");
    assert_eq!(m.fence.len(), 10);
    // The world ranges of field-rtk.toml, its receiver class's included.
    let names = |s: &sweep::SweepSpec| {
        let mut v: Vec<String> = s.classes[0]
            .random
            .iter()
            .map(|r| format!("{} {:?}", r.name, r.dist))
            .collect();
        v.sort();
        v
    };
    assert_eq!(names(&spec), names(&rtk));
    let events = |s: &sweep::SweepSpec| {
        let mut v: Vec<String> = s.classes[0]
            .events
            .iter()
            .map(|e| format!("{e:?}"))
            .collect();
        v.sort();
        v
    };
    assert_eq!(events(&spec), events(&rtk));
    let res = sweep::run::run(
        &spec,
        &SweepOptions {
            worlds: Some(3),
            threads: Some(1),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(res.rows.len(), 3);
    let d = tempfile::tempdir().unwrap();
    let rows = d.path().join("runs.jsonl");
    let text: String = res.rows.iter().map(|r| r.to_line() + "\n").collect();
    std::fs::write(&rows, text).unwrap();
    for r in &res.rows {
        assert!(r
            .fence_file
            .as_deref()
            .is_some_and(|f| f.ends_with("pond_field.fence")));
        assert_eq!(
            r.figures["true_fence_crossings"],
            serde_json::json!(0),
            "{}",
            r.run_id
        );
        let room = r.figures["true_fence_room_min_m"].as_f64().unwrap();
        assert!(room > 1.0, "{}: {room}", r.run_id);
    }
    let again = sweep::replay::replay(&rows, &res.rows[1].run_id, None).unwrap();
    assert!(again.differences.is_empty(), "{:?}", again.differences);
    // A broken fence: named with its line.
    std::fs::write(
        d.path().join("m.waypoints"),
        std::fs::read_to_string(repo("missions/pond_field.waypoints")).unwrap(),
    )
    .unwrap();
    let fence = std::fs::read_to_string(repo("missions/pond_field.fence")).unwrap();
    let two_vertices: String = fence
        .lines()
        .enumerate()
        .filter(|(i, _)| *i != 3 && *i != 4)
        .map(|(_, l)| format!("{l}\n"))
        .collect();
    std::fs::write(d.path().join("bad.fence"), two_vertices).unwrap();
    let s = d.path().join("s.toml");
    std::fs::write(
        &s,
        "[[mission]]\nfile = \"m.waypoints\"\nfence = \"bad.fence\"\n",
    )
    .unwrap();
    let e = sweep::spec::load(&s).unwrap_err().to_string();
    assert!(e.contains("s.toml:3:") && e.contains("fence"), "{e}");
}
