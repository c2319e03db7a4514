//! Loop-rate log: one record per control tick (references, measurements,
//! outputs, actuator commands, encoder speeds, curvature, mode), written by a
//! background thread so that no file I/O happens on the control path.
//!
//! The control side builds a [`LoopRecord`] from the autopilot's state
//! (a pure function) and hands it to [`LoopLogger::log`], which never blocks:
//! records go through a bounded channel, and when the writer falls behind
//! they are dropped and counted. The writer appends to
//! `<dir>/loop-NNNNNN.tplog`, starts a new file when one exceeds the size
//! limit and deletes the oldest beyond [`KEEP_FILES`].
//!
//! # File format
//! A text header line `TPLOOP1 <n> <name>,<name>,…\n` (the column names,
//! see [`COLUMNS`]), then records of `n` little-endian `f64` each.
//! `trikepilot log export FILE --csv` turns it into CSV whose `time_s`,
//! `voltage_v` (duty × bus voltage) and `speed_mps` columns `identify` reads.

use crate::vehicle::Autopilot;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Column names, in record order (SI units in the names).
pub const COLUMNS: [&str; 17] = [
    "time_s",
    "mode",
    "armed",
    "speed_ref_mps",
    "speed_mps",
    "voltage_v",
    "duty",
    "bus_v",
    "pid_p_v",
    "pid_i_v",
    "pid_d_v",
    "steer_cmd",
    "steer_ref_rad",
    "steer_rad",
    "curvature_ref_1pm",
    "curvature_1pm",
    "left_mps",
    // the right wheel follows
];

/// Magic of the header line.
pub const MAGIC: &str = "TPLOOP1";

/// Rotated files kept.
pub const KEEP_FILES: usize = 8;

/// Records buffered between the control loop and the writer (100 s at the
/// default rate; the channel preallocates its slots, so this is resident).
const QUEUE: usize = 2048;

/// When records arrive slowly (the loop at speed-up 1 gives 20 a second),
/// the writer naps after each batch, so that it wakes a few times a second
/// instead of once per record. The nap is sized to the arrival rate so that
/// it fills at most `NAP_MAX_RECORDS` slots of the queue, grows at most
/// geometrically (a single slow sample does not make it long) and is at
/// most `MAX_NAP`; at `sitl --speedup MAX` it is a millisecond or so.
const MAX_NAP: Duration = Duration::from_millis(250);
const NAP_MAX_RECORDS: f64 = (QUEUE / 16) as f64;
/// Naps shorter than this are not worth a sleep.
const MIN_NAP: Duration = Duration::from_micros(200);
/// Written records reach the file at least this often (s of wall time).
const FLUSH_EVERY: Duration = Duration::from_secs(1);
/// Dropped records are reported at most this often.
const DROP_REPORT_EVERY: Duration = Duration::from_secs(10);

/// One control tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoopRecord {
    pub time_s: f64,
    /// MAVLink custom mode number.
    pub mode: u32,
    pub armed: bool,
    pub speed_ref_mps: f64,
    pub speed_mps: f64,
    /// Voltage applied to the motor: duty × bus voltage (V).
    pub voltage_v: f64,
    pub duty: f64,
    pub bus_v: f64,
    pub pid_p_v: f64,
    pub pid_i_v: f64,
    pub pid_d_v: f64,
    pub steer_cmd: f64,
    pub steer_ref_rad: f64,
    pub steer_rad: f64,
    pub curvature_ref_1pm: f64,
    /// NaN when too slow to measure.
    pub curvature_1pm: f64,
    pub left_mps: f64,
    pub right_mps: f64,
    /// Open-loop experiment: 0 none, 1 settling at the operating point, 2 excitation.
    pub experiment: u8,
}

/// All column names, the right wheel included.
pub fn column_names() -> Vec<&'static str> {
    let mut v = COLUMNS.to_vec();
    v.push("right_mps");
    v.push("experiment");
    v
}

impl LoopRecord {
    /// The record of the autopilot's last tick.
    pub fn from_autopilot(ap: &Autopilot) -> Self {
        let s = ap.snapshot();
        let odo = ap.cascade().state();
        let o = &s.output;
        let bus = s
            .board
            .bus_voltage_v
            .filter(|v| v.is_finite() && *v > 1.0)
            .unwrap_or(ap.cascade().config().nominal_bus_v);
        LoopRecord {
            time_s: s.time_s,
            mode: s.mode.custom_mode(),
            armed: s.armed,
            speed_ref_mps: o.velocity.speed_ref_mps,
            speed_mps: odo.speed_mps,
            voltage_v: o.actuation.duty * bus,
            duty: o.actuation.duty,
            bus_v: bus,
            pid_p_v: o.velocity.terms.p,
            pid_i_v: o.velocity.terms.i,
            pid_d_v: o.velocity.terms.d,
            steer_cmd: o.actuation.steer_cmd,
            steer_ref_rad: o.steering.steer_ref_rad,
            steer_rad: s.steer_rad,
            curvature_ref_1pm: o.curvature.curvature_ref_1pm,
            curvature_1pm: odo.curvature_1pm.unwrap_or(f64::NAN),
            left_mps: odo.left_mps,
            right_mps: odo.right_mps,
            experiment: ap.experiment_phase().map(|p| p as u8).unwrap_or(0),
        }
    }

    fn values(&self) -> [f64; 19] {
        [
            self.time_s,
            self.mode as f64,
            if self.armed { 1.0 } else { 0.0 },
            self.speed_ref_mps,
            self.speed_mps,
            self.voltage_v,
            self.duty,
            self.bus_v,
            self.pid_p_v,
            self.pid_i_v,
            self.pid_d_v,
            self.steer_cmd,
            self.steer_ref_rad,
            self.steer_rad,
            self.curvature_ref_1pm,
            self.curvature_1pm,
            self.left_mps,
            self.right_mps,
            f64::from(self.experiment),
        ]
    }

    /// Serialised record bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.values().iter().flat_map(|v| v.to_le_bytes()).collect()
    }
}

/// The header line of a log file.
pub fn header() -> String {
    let names = column_names();
    format!("{MAGIC} {} {}\n", names.len(), names.join(","))
}

#[derive(Debug, Error)]
pub enum LoopLogError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {msg}")]
    Format { path: String, msg: String },
}

/// Handle of the background writer; dropping it stops the writer after it
/// has written what is queued.
pub struct LoopLogger {
    tx: Option<SyncSender<LoopRecord>>,
    dropped: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl LoopLogger {
    /// Start writing into `dir` (created if needed), rotating at `max_bytes`.
    pub fn start(dir: &Path, max_bytes: u64) -> Result<Self, LoopLogError> {
        std::fs::create_dir_all(dir).map_err(|e| LoopLogError::Io {
            path: dir.display().to_string(),
            source: e,
        })?;
        let (tx, rx) = sync_channel(QUEUE);
        let dir = dir.to_path_buf();
        let max = max_bytes.max(4096);
        let dropped = Arc::new(AtomicU64::new(0));
        let d2 = dropped.clone();
        let thread = std::thread::Builder::new()
            .name("loop-log".into())
            .spawn(move || writer(dir, max, rx, &d2))
            .map_err(|e| LoopLogError::Io {
                path: "loop-log thread".into(),
                source: e,
            })?;
        Ok(LoopLogger {
            tx: Some(tx),
            dropped,
            thread: Some(thread),
        })
    }

    /// Queue a record; never blocks (a full queue drops and counts it).
    pub fn log(&self, rec: LoopRecord) {
        if let Some(tx) = &self.tx {
            match tx.try_send(rec) {
                Ok(()) => {}
                Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Records dropped because the writer fell behind (or failed).
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for LoopLogger {
    fn drop(&mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn file_index(p: &Path) -> Option<u64> {
    let name = p.file_name()?.to_str()?;
    name.strip_prefix("loop-")?
        .strip_suffix(".tplog")?
        .parse()
        .ok()
}

fn existing(dir: &Path) -> Vec<(u64, PathBuf)> {
    let mut v: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter_map(|p| file_index(&p).map(|i| (i, p)))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn open_next(dir: &Path) -> Option<(BufWriter<std::fs::File>, u64)> {
    let files = existing(dir);
    let next = files.last().map(|(i, _)| i + 1).unwrap_or(1);
    // Rotation: keep at most KEEP_FILES including the new one.
    let excess = (files.len() + 1).saturating_sub(KEEP_FILES);
    for (_, p) in files.iter().take(excess) {
        let _ = std::fs::remove_file(p);
    }
    let path = dir.join(format!("loop-{next:06}.tplog"));
    match std::fs::File::create(&path) {
        Ok(f) => {
            let mut w = BufWriter::new(f);
            let h = header();
            if w.write_all(h.as_bytes()).is_err() {
                return None;
            }
            Some((w, h.len() as u64))
        }
        Err(e) => {
            tracing::warn!("loop log: cannot create {}: {e}", path.display());
            None
        }
    }
}

/// The file being written and its size so far.
struct Output {
    dir: PathBuf,
    max_bytes: u64,
    current: Option<(BufWriter<std::fs::File>, u64)>,
    written: u64,
}

impl Output {
    fn write(&mut self, rec: &LoopRecord) {
        if self
            .current
            .as_ref()
            .map(|c| c.1 >= self.max_bytes)
            .unwrap_or(true)
        {
            self.flush();
            self.current = open_next(&self.dir);
        }
        if let Some((w, n)) = &mut self.current {
            let mut b = [0u8; 8 * 19];
            for (chunk, v) in b.chunks_exact_mut(8).zip(rec.values()) {
                chunk.copy_from_slice(&v.to_le_bytes());
            }
            if w.write_all(&b).is_ok() {
                *n += b.len() as u64;
                self.written += 1;
            }
        }
    }

    fn flush(&mut self) {
        if let Some((w, _)) = &mut self.current {
            let _ = w.flush();
        }
    }
}

fn writer(dir: PathBuf, max_bytes: u64, rx: Receiver<LoopRecord>, dropped: &AtomicU64) {
    let mut out = Output {
        dir,
        max_bytes,
        current: None,
        written: 0,
    };
    let mut last_wake = Instant::now();
    let mut last_flush = Instant::now();
    let mut drops_reported = 0;
    let mut next_drop_report = Instant::now();
    let mut nap = Duration::ZERO;
    loop {
        let first = match rx.recv_timeout(FLUSH_EVERY) {
            Ok(rec) => rec,
            Err(RecvTimeoutError::Timeout) => {
                out.flush();
                last_flush = Instant::now();
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => break,
        };
        let woke = Instant::now();
        // Everything queued, in one go.
        out.write(&first);
        let mut batch = 1u64;
        while let Ok(rec) = rx.try_recv() {
            out.write(&rec);
            batch += 1;
        }
        let now = Instant::now();
        if now.duration_since(last_flush) >= FLUSH_EVERY {
            out.flush();
            last_flush = now;
        }
        let d = dropped.load(Ordering::Relaxed);
        if d > drops_reported && now >= next_drop_report {
            tracing::warn!("loop log: {d} record(s) dropped so far (the writer fell behind)");
            drops_reported = d;
            next_drop_report = now + DROP_REPORT_EVERY;
        }
        // Records per second since the last wake-up, and the nap that fills
        // a small part of the queue at that rate.
        let rate = batch as f64 / woke.duration_since(last_wake).as_secs_f64().max(1e-6);
        last_wake = woke;
        let fits = Duration::from_secs_f64((NAP_MAX_RECORDS / rate).min(MAX_NAP.as_secs_f64()));
        nap = fits.min(nap * 2 + Duration::from_millis(1));
        if nap >= MIN_NAP {
            std::thread::sleep(nap);
        }
    }
    out.flush();
    let d = dropped.load(Ordering::Relaxed);
    if d > 0 {
        tracing::warn!(
            "loop log: {} record(s) written, {d} dropped (the writer fell behind)",
            out.written
        );
    } else {
        tracing::info!("loop log: {} record(s) written, none dropped", out.written);
    }
}

/// Read a log file: column names and rows.
pub fn read(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), LoopLogError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| LoopLogError::Io {
        path: p.clone(),
        source: e,
    })?;
    let fmt = |msg: String| LoopLogError::Format {
        path: p.clone(),
        msg,
    };
    let nl = bytes
        .iter()
        .position(|b| *b == b'\n')
        .ok_or_else(|| fmt("no header line: not a trikepilot loop log".into()))?;
    let head = std::str::from_utf8(&bytes[..nl]).map_err(|_| fmt("header is not text".into()))?;
    let mut parts = head.splitn(3, ' ');
    if parts.next() != Some(MAGIC) {
        return Err(fmt(format!(
            "header does not start with {MAGIC}: not a trikepilot loop log"
        )));
    }
    let n: usize = parts
        .next()
        .and_then(|s| s.parse().ok())
        .filter(|n| *n > 0 && *n < 1000)
        .ok_or_else(|| fmt("bad column count in the header".into()))?;
    let names: Vec<String> = parts
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_string)
        .collect();
    if names.len() != n {
        return Err(fmt(format!(
            "header lists {} names for {n} columns",
            names.len()
        )));
    }
    let body = &bytes[nl + 1..];
    let rec = 8 * n;
    if body.len() % rec != 0 {
        // A crash can cut the last record: keep the whole ones.
        tracing::warn!("{p}: ignoring a truncated last record");
    }
    let rows = body
        .chunks_exact(rec)
        .map(|c| {
            c.chunks_exact(8)
                .map(|b| {
                    let mut a = [0u8; 8];
                    a.copy_from_slice(b);
                    f64::from_le_bytes(a)
                })
                .collect()
        })
        .collect();
    Ok((names, rows))
}

/// CSV text of a log file (header line, then one row per tick).
pub fn export_csv(path: &Path) -> Result<String, LoopLogError> {
    let (names, rows) = read(path)?;
    let mut out = String::with_capacity(rows.len() * names.len() * 10 + 256);
    out.push_str(&names.join(","));
    out.push('\n');
    for r in rows {
        let line: Vec<String> = r
            .iter()
            .map(|v| {
                if v.is_finite() {
                    format!("{v:.6}")
                } else {
                    "nan".into()
                }
            })
            .collect();
        out.push_str(&line.join(","));
        out.push('\n');
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(t: f64) -> LoopRecord {
        LoopRecord {
            time_s: t,
            mode: 10,
            armed: true,
            speed_ref_mps: 2.0,
            speed_mps: 1.9,
            voltage_v: 14.4,
            duty: 0.3,
            bus_v: 48.0,
            curvature_1pm: f64::NAN,
            left_mps: 1.8,
            right_mps: 2.0,
            ..Default::default()
        }
    }

    #[test]
    fn writes_rotates_and_exports() {
        let dir = tempfile::tempdir().unwrap();
        let rec_bytes = 8 * column_names().len() as u64;
        {
            // Rotate after about 100 records.
            let log = LoopLogger::start(dir.path(), 100 * rec_bytes).unwrap();
            for k in 0..1000 {
                log.log(rec(k as f64 * 0.05));
            }
            assert_eq!(log.dropped(), 0);
        }
        let files = existing(dir.path());
        assert_eq!(files.len(), KEEP_FILES, "{files:?}");
        // The oldest were deleted: the newest file holds the last records.
        let (names, rows) = read(&files.last().unwrap().1).unwrap();
        assert_eq!(names.len(), 19);
        assert_eq!(rows.last().unwrap()[0], 999.0 * 0.05);
        let csv = export_csv(&files[0].1).unwrap();
        let mut lines = csv.lines();
        let head = lines.next().unwrap();
        assert!(head.starts_with("time_s,mode,armed,speed_ref_mps,speed_mps,voltage_v"));
        let first: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(first[1], "10.000000");
        assert_eq!(first[15], "nan");
        // The exported CSV is an identification log.
        let total: usize = files.iter().map(|(_, p)| read(p).unwrap().1.len()).sum();
        assert!((700..1000).contains(&total));
        let exp = crate::ident::ExperimentLog::parse(&csv).unwrap();
        assert!((exp.rows[0].voltage_v - 14.4).abs() < 1e-9);
    }

    #[test]
    fn bad_files_are_reported() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.tplog");
        std::fs::write(&p, b"hello\n").unwrap();
        assert!(read(&p).is_err());
        std::fs::write(&p, b"no newline").unwrap();
        assert!(read(&p).is_err());
        std::fs::write(&p, b"TPLOOP1 2 a\n").unwrap();
        assert!(read(&p).is_err());
        assert!(read(&dir.path().join("missing")).is_err());
    }
}
