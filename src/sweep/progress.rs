//! Progress on stderr: a bar on a terminal, a plain line every few seconds
//! otherwise (a batch job's log, a pipe).

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How often a plain progress line is written.
const LINE_EVERY: Duration = Duration::from_secs(5);

pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    plain: bool,
    total: u64,
    done: AtomicU64,
    started: Instant,
    last_line: Mutex<Instant>,
}

impl Progress {
    /// `show` false: nothing is written.
    pub fn new(total: u64, show: bool) -> Self {
        let terminal = show && std::io::stderr().is_terminal();
        let bar = terminal.then(|| {
            let b = indicatif::ProgressBar::new(total);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:40}] {pos}/{len} runs ({per_sec}, eta {eta})",
            ) {
                b.set_style(style.progress_chars("=> "));
            }
            b
        });
        let now = Instant::now();
        Progress {
            bar,
            plain: show && !terminal,
            total,
            done: AtomicU64::new(0),
            started: now,
            last_line: Mutex::new(now),
        }
    }

    /// One run done (from any thread).
    pub fn tick(&self) {
        let n = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(b) = &self.bar {
            b.inc(1);
        } else if self.plain {
            if let Ok(mut last) = self.last_line.lock() {
                if last.elapsed() >= LINE_EVERY {
                    *last = Instant::now();
                    let t = self.started.elapsed().as_secs_f64();
                    eprintln!(
                        "sweep: {n}/{} runs, {:.0} s, {:.1} runs/s",
                        self.total,
                        t,
                        n as f64 / t.max(1e-9)
                    );
                }
            }
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        if self.plain || self.bar.is_some() {
            let t = self.started.elapsed().as_secs_f64();
            eprintln!(
                "sweep: {}/{} runs in {:.1} s",
                self.done.load(Ordering::Relaxed),
                self.total,
                t
            );
        }
    }
}
