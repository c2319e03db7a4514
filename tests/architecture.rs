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
