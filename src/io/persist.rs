//! Writes state files on a background thread so that a slow disk never
//! stalls the control loop. Writes to the same path are coalesced: only the
//! newest content is written, always with write–sync–rename.

use crate::params::store::atomic_write;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::mpsc;

enum Job {
    /// Write the bytes, or remove the file if None.
    Write(PathBuf, Option<Vec<u8>>),
    Flush(mpsc::Sender<()>),
}

/// Handle to the writer thread.
pub struct Persister {
    tx: mpsc::Sender<Job>,
}

fn apply(path: &std::path::Path, bytes: Option<&[u8]>) {
    let r = match bytes {
        Some(b) => atomic_write(path, b),
        None => match std::fs::remove_file(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            r => r,
        },
    };
    if let Err(e) = r {
        tracing::error!("cannot save {}: {e}", path.display());
    }
    // Key files are secrets: owner read/write only.
    #[cfg(unix)]
    if bytes.is_some() && path.extension().is_some_and(|x| x == "key") {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600));
    }
}

impl Persister {
    pub fn spawn() -> Self {
        let (tx, rx) = mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name("persist".into())
            .spawn(move || {
                while let Ok(first) = rx.recv() {
                    let mut pending: HashMap<PathBuf, Option<Vec<u8>>> = HashMap::new();
                    let mut flushes = Vec::new();
                    let mut job = Some(first);
                    while let Some(j) = job.take().or_else(|| rx.try_recv().ok()) {
                        match j {
                            Job::Write(p, b) => {
                                pending.insert(p, b);
                            }
                            Job::Flush(done) => flushes.push(done),
                        }
                    }
                    for (path, bytes) in pending {
                        apply(&path, bytes.as_deref());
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
        self.queue(path, Some(bytes));
    }

    /// Queue the removal of `path` (ordered with writes to it).
    pub fn remove(&self, path: PathBuf) {
        self.queue(path, None);
    }

    fn queue(&self, path: PathBuf, bytes: Option<Vec<u8>>) {
        if let Err(mpsc::SendError(Job::Write(path, bytes))) = self.tx.send(Job::Write(path, bytes))
        {
            // The thread is gone: write in place rather than lose data.
            apply(&path, bytes.as_deref());
        }
    }

    /// Block until everything queued so far is on disk.
    pub fn flush(&self) {
        let (tx, rx) = mpsc::channel();
        if self.tx.send(Job::Flush(tx)).is_ok() {
            let _ = rx.recv();
        }
    }
}
