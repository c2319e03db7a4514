//! MAVLink telemetry log (`.tlog`, as MAVProxy, MAVExplorer and pymavlink's
//! `mavlogdump.py` read it): every frame the vehicle sends or accepts, each
//! preceded by its time as a big-endian u64 of microseconds since the Unix
//! epoch. Written by a background thread through a bounded channel, so a
//! slow disk drops log records (counted) instead of stalling the loop.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};

/// Records queued before new ones are dropped.
const QUEUE: usize = 8192;

pub struct TlogWriter {
    tx: Option<mpsc::SyncSender<(u64, Vec<u8>)>>,
    dropped: Arc<AtomicU64>,
    thread: Option<std::thread::JoinHandle<()>>,
    pub path: PathBuf,
}

impl TlogWriter {
    /// Create (truncate) the log file and start its writer.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let file = std::fs::File::create(path)?;
        let (tx, rx) = mpsc::sync_channel::<(u64, Vec<u8>)>(QUEUE);
        let shown = path.display().to_string();
        let thread = std::thread::Builder::new()
            .name("tlog".into())
            .spawn(move || {
                let mut w = std::io::BufWriter::with_capacity(1 << 16, file);
                let mut failed = false;
                // Write what is queued, then flush: the file is current whenever the vehicle is idle.
                while let Ok(first) = rx.recv() {
                    let mut r = Ok(());
                    for (t_us, frame) in std::iter::once(first).chain(rx.try_iter()) {
                        if !failed && r.is_ok() {
                            r = w
                                .write_all(&t_us.to_be_bytes())
                                .and_then(|_| w.write_all(&frame));
                        }
                    }
                    if let Err(e) = r.and_then(|_| w.flush()) {
                        if !failed {
                            tracing::error!("tlog {shown}: {e}; logging stopped");
                        }
                        failed = true;
                    }
                }
                let _ = w.flush();
            })?;
        Ok(TlogWriter {
            tx: Some(tx),
            dropped: Arc::new(AtomicU64::new(0)),
            thread: Some(thread),
            path: path.to_path_buf(),
        })
    }

    /// Log one frame at `unix_us`.
    pub fn log(&self, unix_us: u64, frame: &[u8]) {
        if let Some(tx) = &self.tx {
            if tx.try_send((unix_us, frame.to_vec())).is_err() {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

impl Drop for TlogWriter {
    /// Close the channel and wait for everything queued to be written.
    fn drop(&mut self) {
        self.tx.take();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_timestamp_then_frame() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("t.tlog");
        {
            let w = TlogWriter::create(&path).expect("create");
            w.log(0x0102_0304_0506_0708, &[0xFD, 9, 0]);
            w.log(5, &[0xFE, 1]);
        }
        let bytes = std::fs::read(&path).expect("read");
        assert_eq!(&bytes[..8], &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(&bytes[8..11], &[0xFD, 9, 0]);
        assert_eq!(&bytes[11..19], &5u64.to_be_bytes());
        assert_eq!(&bytes[19..], &[0xFE, 1]);
    }
}
