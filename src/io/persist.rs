//! Writes state files on a background thread so that a slow disk never
//! stalls the control loop. Writes to the same path are coalesced: only the
//! newest content is written, always with write–sync–rename. Each write
//! may carry a ticket; once the file is durable (or the write failed) the
//! ticket is reported back, so that the vehicle confirms a change to the
//! ground station only when it would survive a power cut.

use super::param_files::atomic_write;
use crate::endpoint::StateFile;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::mpsc;

/// Identifies a write to report: the vehicle's persist request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ticket {
    pub id: u64,
    pub file: StateFile,
}

/// The outcome of a ticketed write.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Report {
    pub ticket: Ticket,
    pub result: Result<(), String>,
}

type Reporter = Box<dyn Fn(Report) + Send + 'static>;

enum Job {
    /// Write the bytes, or remove the file if None.
    Write(PathBuf, Option<Vec<u8>>, Option<Ticket>),
    Flush(mpsc::Sender<()>),
}

/// Handle to the writer thread.
pub struct Persister {
    tx: mpsc::Sender<Job>,
}

fn apply(path: &std::path::Path, bytes: Option<&[u8]>) -> Result<(), String> {
    let r = match bytes {
        Some(b) => atomic_write(path, b),
        None => match std::fs::remove_file(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            r => r,
        },
    };
    if let Err(e) = &r {
        tracing::error!("cannot save {}: {e}", path.display());
    }
    // Key files are secrets: owner read/write only.
    #[cfg(unix)]
    if bytes.is_some() && path.extension().is_some_and(|x| x == "key") {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600));
    }
    r.map_err(|e| e.to_string())
}

impl Persister {
    pub fn spawn() -> Self {
        Self::spawn_reporting(Box::new(|_| {}))
    }

    /// A writer that reports every ticketed write to `report` (called on
    /// the writer's thread).
    pub fn spawn_reporting(report: Reporter) -> Self {
        let (tx, rx) = mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name("persist".into())
            .spawn(move || {
                while let Ok(first) = rx.recv() {
                    // Newest contents per path, and every ticket they answer.
                    let mut pending: HashMap<PathBuf, (Option<Vec<u8>>, Vec<Ticket>)> =
                        HashMap::new();
                    let mut flushes = Vec::new();
                    let mut job = Some(first);
                    while let Some(j) = job.take().or_else(|| rx.try_recv().ok()) {
                        match j {
                            Job::Write(p, b, t) => {
                                let e = pending.entry(p).or_default();
                                e.0 = b;
                                e.1.extend(t);
                            }
                            Job::Flush(done) => flushes.push(done),
                        }
                    }
                    for (path, (bytes, tickets)) in pending {
                        let result = apply(&path, bytes.as_deref());
                        for ticket in tickets {
                            report(Report {
                                ticket,
                                result: result.clone(),
                            });
                        }
                    }
                    for f in flushes {
                        let _ = f.send(());
                    }
                }
            })
            .map(|_| ())
            .unwrap_or_else(|e| tracing::error!("cannot start the persistence thread: {e}"));
        Persister { tx }
    }

    /// Queue a crash-safe write of `bytes` to `path`.
    pub fn write(&self, path: PathBuf, bytes: Vec<u8>) {
        self.queue(path, Some(bytes), None);
    }

    /// Queue the removal of `path` (ordered with writes to it).
    pub fn remove(&self, path: PathBuf) {
        self.queue(path, None, None);
    }

    /// Queue a write (`Some`) or removal (`None`) whose outcome is reported
    /// with `ticket`. Returns the outcome at once if the writer is gone
    /// and the write was done in place.
    pub fn queue(
        &self,
        path: PathBuf,
        bytes: Option<Vec<u8>>,
        ticket: Option<Ticket>,
    ) -> Option<Report> {
        if let Err(mpsc::SendError(Job::Write(path, bytes, ticket))) =
            self.tx.send(Job::Write(path, bytes, ticket))
        {
            // The thread is gone: write in place rather than lose data.
            let result = apply(&path, bytes.as_deref());
            return ticket.map(|ticket| Report { ticket, result });
        }
        None
    }

    /// Block until everything queued so far is on disk.
    pub fn flush(&self) {
        let (tx, rx) = mpsc::channel();
        if self.tx.send(Job::Flush(tx)).is_ok() {
            let _ = rx.recv();
        }
    }
}
