//! Bad command lines through the binary: each is refused at once with an
//! error that names what is wrong, instead of starting with a surprise (a
//! system id shared with the ground station, a baud taken as a path). And
//! the log is plain text when stderr is not a terminal.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Run trikepilot with `args`; it must exit within `limit` (a process still
/// running then is killed and the test fails: it took the bad input).
fn run_briefly(args: &[&str], limit: Duration) -> (Option<i32>, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_trikepilot"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start trikepilot");
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break Some(s);
        }
        if start.elapsed() > limit {
            stop(&mut child);
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    (status.and_then(|s| s.code()), err)
}

fn stop(child: &mut Child) {
    let _ = child.kill();
    let _ = child.wait();
}

fn refused(args: &[&str], needle: &str) {
    let (code, err) = run_briefly(args, Duration::from_secs(5));
    assert!(
        code.is_some_and(|c| c != 0),
        "trikepilot {args:?} was not refused (exit {code:?}): {err}"
    );
    assert!(err.contains(needle), "trikepilot {args:?}: {err}");
}

#[test]
fn instances_whose_system_id_is_the_ground_stations_are_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let state = dir.path().to_str().expect("utf-8 path");
    for instance in ["254", "255"] {
        refused(
            &[
                "sitl",
                "--instance",
                instance,
                "--state-dir",
                state,
                "--speedup",
                "MAX",
            ],
            &format!("--instance {instance}: the system id would be"),
        );
    }
}

#[test]
fn a_bad_baud_after_the_board_port_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let state = dir.path().to_str().expect("utf-8 path");
    refused(
        &["run", "--board", "/dev/null:abc", "--state-dir", state],
        "bad baud rate \"abc\"",
    );
}

#[test]
fn trusted_twice_names_the_option_not_the_link() {
    let dir = tempfile::tempdir().expect("temp dir");
    let state = dir.path().to_str().expect("utf-8 path");
    let (code, err) = run_briefly(
        &[
            "sitl",
            "--instance",
            "61",
            "--state-dir",
            state,
            "--link",
            "tcpin:127.0.0.1:6400,trusted,trusted",
        ],
        Duration::from_secs(5),
    );
    assert!(code.is_some_and(|c| c != 0), "{code:?} {err}");
    assert!(err.contains("given more than once"), "{err}");
    assert!(!err.contains("KIND:HOST:PORT"), "{err}");
}

#[test]
fn the_log_has_no_colour_codes_when_stderr_is_not_a_terminal() {
    let dir = tempfile::tempdir().expect("temp dir");
    let state = dir.path().to_str().expect("utf-8 path");
    let mut child = Command::new(env!("CARGO_BIN_EXE_trikepilot"))
        .args([
            "sitl",
            "--instance",
            "62",
            "--state-dir",
            state,
            "--speedup",
            "MAX",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start trikepilot");
    let Some(stderr) = child.stderr.take() else {
        stop(&mut child);
        panic!("no stderr");
    };
    // The start-up line, within a few seconds (read on a thread, so that a
    // silent process cannot hang the test).
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut lines = Vec::new();
    while Instant::now() < deadline {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(l) => {
                let done = l.contains("trikepilot sitl: system id");
                lines.push(l);
                if done {
                    break;
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            Err(_) => break,
        }
    }
    stop(&mut child);
    assert!(
        lines
            .iter()
            .any(|l| l.contains("trikepilot sitl: system id")),
        "{lines:?}"
    );
    for l in &lines {
        assert!(!l.contains('\u{1b}'), "colour codes in {l:?}");
    }
}

/// A report piped into a reader that goes away (`| head`) ends quietly, as
/// other Unix tools do, instead of panicking on the failed write.
#[test]
fn a_report_whose_reader_goes_away_ends_without_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    // The reader is gone before the process starts, so its first write
    // meets a closed pipe whatever the scheduling.
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let mut child = Command::new(env!("CARGO_BIN_EXE_trikepilot"))
        .args(["params", "doc"])
        .stdin(Stdio::null())
        .stdout(writer)
        .stderr(Stdio::piped())
        .spawn()
        .expect("start trikepilot");
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = std::io::Read::read_to_string(&mut e, &mut err);
    }
    let status = child.wait().expect("wait");
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(status.signal(), Some(libc::SIGPIPE), "{status:?}: {err}");
}

/// `mission check` refuses a mission that passes a pole, naming the leg,
/// as AUTO would; a mission that stays clear passes.
#[test]
fn mission_check_refuses_a_leg_across_a_pole() {
    let dir = tempfile::tempdir().expect("temp dir");
    let polar = dir.path().join("polar.waypoints");
    std::fs::write(
        &polar,
        "QGC WPL 110\n\
         0\t1\t0\t16\t0\t0\t0\t0\t89.800000\t0.000000\t0\t1\n\
         1\t0\t3\t16\t0\t0\t0\t0\t89.800000\t180.000000\t0\t1\n",
    )
    .expect("write mission");
    let path = polar.to_string_lossy().into_owned();
    let (code, err) = run_briefly(&["mission", "check", &path], Duration::from_secs(10));
    assert_ne!(code, Some(0), "{err}");
    assert!(
        err.contains("the leg to item 1 passes 0.0 km from the North pole"),
        "{err}"
    );
    let (code, err) = run_briefly(
        &[
            "mission",
            "check",
            concat!(env!("CARGO_MANIFEST_DIR"), "/missions/square_20m.waypoints"),
        ],
        Duration::from_secs(10),
    );
    assert_eq!(code, Some(0), "{err}");
}

/// Input files that are not regular files (a FIFO nobody writes, a device
/// that never ends) are refused at once with the reason, not read forever.
#[cfg(unix)]
#[test]
fn commands_refuse_inputs_that_are_not_regular_files() {
    let dir = tempfile::tempdir().expect("temp dir");
    let fifo = dir.path().join("fifo");
    let c = std::ffi::CString::new(fifo.to_str().expect("utf-8 path")).expect("path");
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let fifo = fifo.to_str().expect("utf-8 path");
    let cases: Vec<Vec<&str>> = vec![
        vec!["mission", "check", fifo],
        vec!["mission", "check", "/dev/zero"],
        vec!["mission", "check", "/dev/urandom"],
        vec!["mission", "import", "/dev/zero"],
        vec!["identify", fifo],
        vec!["identify", "/dev/zero"],
        vec!["linearity", "/dev/zero"],
        vec!["tune", fifo],
    ];
    for args in cases {
        let (code, err) = run_briefly(&args, Duration::from_secs(10));
        assert!(code.is_some_and(|c| c != 0), "{args:?}: {code:?} {err}");
        assert!(err.contains("not a regular file"), "{args:?}: {err}");
    }
}

/// The field with a pond, as QGroundControl saves it: `mission import`
/// writes the mission, the fence and the rally points, `mission check`
/// checks the legs against the fence, `mission export` writes them back
/// into a plan that imports to the same files.
#[test]
fn a_plans_fence_and_rally_points_import_check_and_export() {
    let dir = tempfile::tempdir().expect("temp dir");
    let p = |name: &str| dir.path().join(name).to_str().expect("utf-8").to_string();
    let plan = concat!(env!("CARGO_MANIFEST_DIR"), "/missions/field_with_pond.plan");
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_trikepilot"))
            .args(args)
            .output()
            .expect("run trikepilot");
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).to_string()
                + &String::from_utf8_lossy(&out.stderr),
        )
    };
    let (m, f, r) = (p("m.waypoints"), p("f.waypoints"), p("r.waypoints"));
    let (code, text) = run(&[
        "mission", "import", plan, "-o", &m, "--fence", &f, "--rally", &r,
    ]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("10 geofence item(s) written"), "{text}");
    assert!(text.contains("2 rally point(s) written"), "{text}");
    let (code, text) = run(&["mission", "check", &m, "--fence", &f]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("3 zone(s), every leg keeps 2.0 m"), "{text}");
    // Without --fence the plan's fence is reported, not silently dropped.
    let (code, text) = run(&["mission", "import", plan, "-o", &p("alone.waypoints")]);
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("10 geofence item(s) not written (give --fence FILE)"),
        "{text}"
    );
    // Export and import again: the same three files.
    let back = p("back.plan");
    let (code, text) = run(&[
        "mission", "export", &m, "--fence", &f, "--rally", &r, "-o", &back,
    ]);
    assert_eq!(code, Some(0), "{text}");
    let (m2, f2, r2) = (p("m2.waypoints"), p("f2.waypoints"), p("r2.waypoints"));
    let (code, text) = run(&[
        "mission", "import", &back, "-o", &m2, "--fence", &f2, "--rally", &r2,
    ]);
    assert_eq!(code, Some(0), "{text}");
    for (a, b) in [(&m, &m2), (&f, &f2), (&r, &r2)] {
        assert_eq!(
            std::fs::read_to_string(a).expect("read"),
            std::fs::read_to_string(b).expect("read"),
            "{a} and {b} differ"
        );
    }
    // A mission straight through the pond: routed round it (OA_TYPE 2),
    // refused without routes.
    let text = std::fs::read_to_string(&m).expect("read");
    let through = text.replace("87.308850", "87.309100");
    assert_ne!(text, through);
    let bad = p("through.waypoints");
    std::fs::write(&bad, through).expect("write");
    let (code, text) = run(&["mission", "check", &bad, "--fence", &f]);
    assert_eq!(code, Some(0), "{text}");
    assert!(
        text.contains("leg to item 2: routed round the zones"),
        "{text}"
    );
    let (code, text) = run(&["mission", "check", &bad, "--fence", &f, "--no-route"]);
    assert_ne!(code, Some(0), "{text}");
    assert!(
        text.contains("the leg to item 2 crosses the exclusion polygon (fence item 4)"),
        "{text}"
    );
}
