//! The parameter files on disk: the vehicle's state file and `.parm`
//! files, written crash-safely (a temporary file, synced, renamed over the
//! old one, the directory synced) so a power cut mid-save leaves either the
//! old or the new file, never a torn one.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::params::file::{self, ParmLineError};
use crate::params::ParamStore;

/// Errors loading or saving parameters.
#[derive(Debug, Error)]
pub enum ParamError {
    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot read {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Load a state or `.parm` file if it exists. Unknown or invalid lines are
/// skipped (a newer or older file must not prevent start-up) and returned
/// as warnings. `Ok(None)` when there is no file.
pub fn load(path: &Path) -> Result<Option<(ParamStore, Vec<ParmLineError>)>, ParamError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(ParamError::Read {
                path: path.to_path_buf(),
                source: e,
            })
        }
    };
    Ok(Some(ParamStore::from_state_text(&text)))
}

/// Persist all values crash-safely as the vehicle's state file (with its
/// end marker).
pub fn save_state(store: &ParamStore, path: &Path) -> Result<(), ParamError> {
    atomic_write(path, file::render_state(store.values()).as_bytes()).map_err(|e| {
        ParamError::Write {
            path: path.to_path_buf(),
            source: e,
        }
    })
}

/// Persist all values crash-safely as a plain `.parm` file.
pub fn save(store: &ParamStore, path: &Path) -> Result<(), ParamError> {
    atomic_write(path, file::render(store.values()).as_bytes()).map_err(|e| ParamError::Write {
        path: path.to_path_buf(),
        source: e,
    })
}

/// Write `bytes` to `path` so that a crash leaves the old or the new content.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{file_name}.tmp"));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    // Make the rename itself durable.
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::P;

    #[test]
    fn save_and_load() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.parm");
        assert!(load(&path).unwrap().is_none());
        let mut s = ParamStore::new();
        s.set(P::CRUISE_SPEED, 1.25).unwrap();
        s.set(P::SYSID_THISMAV, 7.0).unwrap();
        save(&s, &path).unwrap();
        let (loaded, warnings) = load(&path).unwrap().unwrap();
        assert!(warnings.is_empty());
        assert_eq!(loaded.get(P::CRUISE_SPEED), 1.25);
        assert_eq!(loaded.get(P::SYSID_THISMAV), 7.0);
        // A file with junk still loads the good lines.
        std::fs::write(&path, "CRUISE_SPEED 3\ngarbage\nVEL_KP 1e12\n").unwrap();
        let (loaded, warnings) = load(&path).unwrap().unwrap();
        assert_eq!(loaded.get(P::CRUISE_SPEED), 3.0);
        assert_eq!(warnings.len(), 2);
    }
}
