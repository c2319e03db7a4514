//! The boundary of the deterministic core, enforced: the modules that
//! decide what the rover does may not reach for a clock, a socket, a
//! thread, a file or the async runtime. Only `io/` and `app/` (and
//! `main.rs`) may. A forbidden use in a core module fails this test with
//! the file and line.

use std::path::{Path, PathBuf};

/// Modules of the core: plain synchronous Rust stepped with explicit time.
const CORE: &[&str] = &[
    "board",
    "control",
    "endpoint",
    "estimation",
    "gcs",
    "gnss",
    "interfaces",
    "mission",
    "navigation",
    "params",
    "sim",
    "vehicle",
];

/// What the core may not use, and why.
const FORBIDDEN: &[(&str, &str)] = &[
    ("tokio", "the async runtime belongs to io/ and app/"),
    ("std::net", "sockets belong to io/"),
    ("std::thread", "threads belong to io/ and app/"),
    ("Instant", "the core takes the time as an argument"),
    ("SystemTime", "the core takes the time as an argument"),
    (
        "std::fs",
        "files belong to io/ (and the state loaders in app/)",
    ),
    ("File::open", "files belong to io/"),
    ("serialport", "serial ports belong to io/"),
];

/// Core files that still do file I/O, with the reason; to be moved to io/.
/// Keep this list short: it may only shrink.
const KNOWN_FILE_IO: &[&str] = &[];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// The code of a file without its line comments and its `#[cfg(test)]`
/// module (tests may use files and clocks).
fn code_lines(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("#[cfg(test)]") {
            break;
        }
        let code = match line.find("//") {
            Some(k) => &line[..k],
            None => line,
        };
        out.push((i + 1, code.to_string()));
    }
    out
}

/// The files of `module` under `src` (a folder, or a single `module.rs`),
/// each with its path relative to `src` and its text.
fn module_files(src: &Path, module: &str) -> Vec<(String, String)> {
    let mut files = Vec::new();
    rust_files(&src.join(module), &mut files);
    let single = src.join(format!("{module}.rs"));
    if single.exists() {
        files.push(single);
    }
    files
        .into_iter()
        .map(|f| {
            let rel = f
                .strip_prefix(src)
                .map(|p| p.to_string_lossy().replace('\\', "/"))
                .unwrap_or_default();
            (rel, std::fs::read_to_string(&f).unwrap_or_default())
        })
        .collect()
}

fn violations(src: &Path) -> Vec<String> {
    let mut found = Vec::new();
    for module in CORE {
        for (rel, text) in module_files(src, module) {
            for (line_no, code) in code_lines(&text) {
                for (pat, why) in FORBIDDEN {
                    let file_io = *pat == "std::fs" || *pat == "File::open";
                    if code.contains(pat) && !(file_io && KNOWN_FILE_IO.contains(&rel.as_str())) {
                        found.push(format!("src/{rel}:{line_no}: uses {pat}: {why}"));
                    }
                }
            }
        }
    }
    found
}

#[test]
fn the_core_uses_no_clock_socket_thread_or_file() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let found = violations(&src);
    assert!(found.is_empty(), "{}", found.join("\n"));
}

#[test]
fn the_check_catches_a_clock_in_a_core_module() {
    let dir = tempfile::tempdir().expect("tempdir");
    let control = dir.path().join("control");
    std::fs::create_dir_all(&control).expect("mkdir");
    std::fs::write(
        control.join("pid.rs"),
        "// Instant in a comment is fine\nuse std::time::Instant;\nfn f() { let _ = Instant::now(); }\n#[cfg(test)]\nmod t { use std::fs; }\n",
    )
    .expect("write");
    std::fs::create_dir_all(dir.path().join("io")).expect("mkdir");
    std::fs::write(
        dir.path().join("io").join("x.rs"),
        "use tokio::net::TcpStream;\n",
    )
    .expect("write");
    let found = violations(dir.path());
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(found[0].starts_with("src/control/pid.rs:2: uses Instant"));
}

/// Layers below `app/` that must not reach up into it (the runtime is
/// built on them, not the other way round).
const BELOW_APP: &[&str] = &[
    "board",
    "control",
    "endpoint",
    "estimation",
    "gcs",
    "gnss",
    // Identification reads and writes files, but it is a library the
    // command line uses, not part of the runtime: its step rig is in sim/.
    "ident",
    "interfaces",
    "io",
    "mission",
    "navigation",
    "params",
    "sim",
    "vehicle",
];

/// Files below `app/` that still import from it, with the reason; may only shrink.
const KNOWN_UPWARD: &[&str] = &[];

fn upward_imports(src: &Path) -> Vec<String> {
    let mut found = Vec::new();
    for module in BELOW_APP {
        for (rel, text) in module_files(src, module) {
            if KNOWN_UPWARD.contains(&rel.as_str()) {
                continue;
            }
            for (line_no, code) in code_lines(&text) {
                if code.contains("crate::app::") || code.contains("super::super::app") {
                    found.push(format!("src/{rel}:{line_no}: imports from app/"));
                }
            }
        }
    }
    found
}

#[test]
fn io_and_the_core_do_not_import_from_app() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let found = upward_imports(&src);
    assert!(found.is_empty(), "{}", found.join("\n"));
    // The check itself can fail.
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir_all(dir.path().join("io")).expect("mkdir");
    std::fs::write(
        dir.path().join("io").join("x.rs"),
        "fn f() { crate::app::pacing::go(); }\n",
    )
    .expect("write");
    assert_eq!(upward_imports(dir.path()).len(), 1);
}

/// Modules whose announcements are typed: they queue an `Announcement`
/// and the MAVLink layer writes its text (its `Display`) at the edge.
const TYPED_ANNOUNCEMENTS: &[&str] = &["vehicle", "control", "estimation", "navigation", "mission"];

/// Calls that queue a text for the operator.
const SPEAKING: &[&str] = &[".say(", ".announce(", "say("];

/// The arguments of the call whose `(` is at `open` in `code` (up to the
/// matching `)`, or the end).
fn call_arguments(code: &str, open: usize) -> &str {
    let mut depth = 0usize;
    for (i, c) in code[open..].char_indices() {
        match c {
            '(' => depth += 1,
            ')' => {
                depth -= 1;
                if depth == 0 {
                    return &code[open..open + i];
                }
            }
            _ => {}
        }
    }
    &code[open..]
}

fn formatted_announcements(src: &Path) -> Vec<String> {
    let mut found = Vec::new();
    for module in TYPED_ANNOUNCEMENTS {
        for (rel, text) in module_files(src, module) {
            let lines = code_lines(&text);
            // The code as one string, each line's start remembered, so a
            // call spread over several lines is read whole.
            let mut code = String::new();
            let mut starts = Vec::new();
            for (line_no, l) in &lines {
                starts.push((code.len(), *line_no));
                code.push_str(l);
                code.push('\n');
            }
            let mut calls: Vec<usize> = SPEAKING
                .iter()
                .flat_map(|pat| {
                    code.match_indices(pat)
                        .filter(|(at, pat)| {
                            // A bare `say(` only where it is not part of a longer name.
                            pat.starts_with('.')
                                || !code[..*at]
                                    .chars()
                                    .next_back()
                                    .is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '.')
                        })
                        .map(|(at, pat)| at + pat.len() - 1)
                        .collect::<Vec<_>>()
                })
                .collect();
            calls.sort_unstable();
            calls.dedup();
            for open in calls {
                if call_arguments(&code, open).contains("format!") {
                    let line_no = starts
                        .iter()
                        .rev()
                        .find(|(start, _)| *start <= open)
                        .map_or(0, |(_, n)| *n);
                    found.push(format!(
                        "src/{rel}:{line_no}: formats the operator's text; queue a typed Announcement"
                    ));
                }
            }
        }
    }
    found
}

#[test]
fn the_core_announces_typed_events_not_formatted_text() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let found = formatted_announcements(&src);
    assert!(found.is_empty(), "{}", found.join("\n"));
}

#[test]
fn the_check_catches_a_formatted_announcement() {
    let dir = tempfile::tempdir().expect("tempdir");
    let vehicle = dir.path().join("vehicle");
    std::fs::create_dir_all(&vehicle).expect("mkdir");
    std::fs::write(
        vehicle.join("autopilot.rs"),
        "fn f(&mut self) {\n    self.announce(Announcement::HomeSet);\n    self.say(\n        Severity::Info,\n        format!(\"Mode {}\", m.name()),\n    );\n    // self.say(Severity::Info, format!(\"in a comment\"));\n    let t = format!(\"not said\"); log(t);\n}\n#[cfg(test)]\nmod t { fn g() { ap.say(Severity::Info, format!(\"in a test\")); } }\n",
    )
    .expect("write");
    // Outside the typed modules the MAVLink layer writes its own texts.
    std::fs::create_dir_all(dir.path().join("gcs")).expect("mkdir");
    std::fs::write(
        dir.path().join("gcs").join("server.rs"),
        "fn f() { self.texts.say(ap, Severity::Warning, format!(\"Unknown mode {n}\")); }\n",
    )
    .expect("write");
    let found = formatted_announcements(dir.path());
    assert_eq!(found.len(), 1, "{found:?}");
    assert!(
        found[0].starts_with("src/vehicle/autopilot.rs:3: formats"),
        "{found:?}"
    );
}

/// The autopilot's methods that change it (`&mut self`), from the
/// `impl Autopilot` blocks under `vehicle/`.
fn autopilot_mutators(src: &Path) -> std::collections::BTreeSet<String> {
    let mut names = std::collections::BTreeSet::new();
    for (_, text) in module_files(src, "vehicle") {
        let mut inside = false;
        for (_, code) in code_lines(&text) {
            if code.starts_with("impl Autopilot") {
                inside = true;
            } else if code.starts_with('}') {
                inside = false;
            } else if inside {
                let t = code.trim_start();
                let Some(rest) = t
                    .strip_prefix("pub fn ")
                    .or_else(|| t.strip_prefix("pub(crate) fn "))
                else {
                    continue;
                };
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                let sig = &rest[name.len()..];
                if sig.contains("&mut self") {
                    names.insert(name);
                }
            }
        }
    }
    names
}

/// What the MAVLink layer may change the vehicle with: typed commands
/// (`apply`), and draining the vehicle's output events.
const GCS_MAY_CALL: &[&str] = &["apply", "drain_announcements", "drain_nav_events"];

/// Calls from `gcs/` (tests aside) to a changing autopilot method other
/// than the allowed ones.
fn gcs_mutations(src: &Path) -> Vec<String> {
    let mutators = autopilot_mutators(src);
    let mut found = Vec::new();
    for (rel, text) in module_files(src, "gcs") {
        for (line_no, code) in code_lines(&text) {
            let mut rest = code.as_str();
            while let Some(k) = rest.find("ap.") {
                let before = rest[..k].chars().last();
                let after = &rest[k + 3..];
                rest = after;
                // `map.` is not the autopilot; `ap.` and `c.ap.` are.
                if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                    continue;
                }
                let name: String = after
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if after[name.len()..].starts_with('(')
                    && mutators.contains(&name)
                    && !GCS_MAY_CALL.contains(&name.as_str())
                {
                    found.push(format!(
                        "src/{rel}:{line_no}: calls Autopilot::{name} directly"
                    ));
                }
            }
        }
    }
    found
}

#[test]
fn the_mavlink_layer_changes_the_vehicle_only_through_commands() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mutators = autopilot_mutators(&src);
    // The scan sees the autopilot: these change it.
    for name in ["apply", "set_param", "set_mission", "step"] {
        assert!(
            mutators.contains(name),
            "{name} not found among {mutators:?}"
        );
    }
    assert!(
        !mutators.contains("mission"),
        "a reader counted as a mutator"
    );
    let found = gcs_mutations(&src);
    assert!(found.is_empty(), "{}", found.join("\n"));
}

#[test]
fn the_check_catches_a_direct_mutation_from_the_mavlink_layer() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir_all(dir.path().join("vehicle")).expect("mkdir");
    std::fs::write(
        dir.path().join("vehicle").join("autopilot.rs"),
        "impl Autopilot {\n    pub fn apply(&mut self, c: VehicleCommand) {}\n    pub fn set_mission(&mut self, items: Vec<MissionItem>) {}\n    pub fn mission(&self) -> &[MissionItem] {}\n}\nimpl Other {\n    pub fn reset(&mut self) {}\n}\n",
    )
    .expect("write");
    std::fs::create_dir_all(dir.path().join("gcs")).expect("mkdir");
    std::fs::write(
        dir.path().join("gcs").join("mission.rs"),
        "fn f(ap: &mut Autopilot) {\n    ap.set_mission(Vec::new());\n    let _ = ap.apply(c);\n    let n = ap.mission().len();\n    map.reset();\n    // ap.set_mission(v);\n}\n#[cfg(test)]\nmod t { fn g() { ap.set_mission(v); } }\n",
    )
    .expect("write");
    let found = gcs_mutations(dir.path());
    assert_eq!(
        found,
        vec!["src/gcs/mission.rs:2: calls Autopilot::set_mission directly".to_string()]
    );
}

/// Lines of the autopilot that name one mode's own state or entry: a mode
/// starts (its checks, its navigation, what it keeps) in its file under
/// `vehicle/modes/`, so that a new mode touches that file and the mode
/// table, not the autopilot.
fn mode_specifics_in_the_autopilot(text: &str) -> Vec<String> {
    const SPECIFIC: &[&str] = &[
        "ModeState::Loiter",
        "ModeState::WayBack",
        "modes::Loiter",
        "modes::WayBack",
        "match mode {",
        "start_rtl(",
        "start_auto(self.time_s, &pose, from)",
        "way_back(",
    ];
    code_lines(text)
        .into_iter()
        .filter(|(_, code)| SPECIFIC.iter().any(|s| code.contains(s)))
        .map(|(n, code)| format!("autopilot.rs:{n}: {}", code.trim()))
        .collect()
}

#[test]
fn each_mode_starts_in_its_own_file() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let text = std::fs::read_to_string(src.join("vehicle/autopilot.rs")).expect("autopilot.rs");
    let found = mode_specifics_in_the_autopilot(&text);
    assert!(
        found.is_empty(),
        "mode entry in the autopilot:\n{}",
        found.join("\n")
    );
    // The mode table starts every mode.
    let table = std::fs::read_to_string(src.join("vehicle/modes/mod.rs")).expect("modes/mod.rs");
    assert!(
        table.contains("pub fn enter("),
        "the mode table has no entry"
    );
}

#[test]
fn the_check_catches_a_mode_started_by_the_autopilot() {
    let found = mode_specifics_in_the_autopilot(
        "fn set_mode(&mut self, mode: Mode) {\n    match mode {\n        Mode::Rtl => self.nav.start_rtl(&pose, None),\n        _ => {}\n    }\n    // ModeState::Loiter in a comment\n}\n",
    );
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(found[0].starts_with("autopilot.rs:2:"), "{found:?}");
}
