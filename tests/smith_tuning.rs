//! The Smith-predictor pipeline end to end through the binary: an
//! experiment in the simulator measured by odometry, `tune --structure
//! smith-pi` on it, and the resulting parameter file driving the full
//! nonlinear simulator, against the PID tuned from the same log.

use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn run(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_trikepilot"))
        .args(args)
        .output()
        .expect("run trikepilot");
    assert!(
        out.status.success(),
        "trikepilot {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn json(text: &str) -> Value {
    serde_json::from_str(text.trim()).expect("one JSON object")
}

fn step(params: &Path, from: &str, to: &str) -> Value {
    json(&run(&[
        "sim",
        "step",
        "--params",
        params.to_str().expect("utf-8 path"),
        "--from",
        from,
        "--to",
        to,
        "--json",
    ]))
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} missing or null in {v}"))
}

#[test]
fn smith_pi_tuned_from_an_odometry_log_meets_the_target() {
    let dir = tempfile::tempdir().expect("temp dir");
    let log = dir.path().join("prbs.csv");
    let log_s = log.to_str().expect("utf-8 path");
    run(&[
        "sim",
        "experiment",
        "prbs",
        "--amplitude",
        "4",
        "--offset",
        "4",
        "--duration",
        "120",
        "--odometry",
        "--out",
        log_s,
    ]);
    let smith_parm = dir.path().join("smith.parm");
    let t = json(&run(&[
        "tune",
        log_s,
        "--structure",
        "smith-pi",
        "--json",
        "--out",
        smith_parm.to_str().expect("utf-8 path"),
    ]));
    // On the identified plant: the target.
    assert!(f(&t, "settling_time_s") <= 1.6 + 1e-9, "{t}");
    assert!(f(&t, "overshoot_pct") <= 5.0, "{t}");
    assert_eq!(t["robust_stable"], Value::Bool(true), "{t}");
    assert!(f(&t, "robust_worst_overshoot_pct") <= 20.0, "{t}");
    let lines = std::fs::read_to_string(&smith_parm).expect("parameter file");
    assert!(
        lines.contains("VEL_SMITH 1") && lines.contains("VEL_SM_B "),
        "{lines}"
    );

    let pid_parm = dir.path().join("pid.parm");
    run(&[
        "tune",
        log_s,
        "--out",
        pid_parm.to_str().expect("utf-8 path"),
    ]);
    // In the full simulator (saturating motor, encoder quantisation), a
    // 1 → 2 m/s step: the rover's true speed settles faster with the
    // Smith-PI than with the PID, and within the target.
    let s = step(&smith_parm, "1", "2");
    let p = step(&pid_parm, "1", "2");
    assert!(f(&s, "true_settling_time_s") <= 1.6 + 1e-9, "smith {s}");
    assert!(f(&s, "true_overshoot_pct") <= 5.0, "smith {s}");
    assert!(
        f(&s, "true_settling_time_s") < f(&p, "true_settling_time_s"),
        "smith {s} vs pid {p}"
    );
}
