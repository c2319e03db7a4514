//! The parameter store: current values, validated edits, and crash-safe
//! persistence (write a temporary file, sync it, rename it over the old
//! one, sync the directory), so a power cut mid-save leaves either the old
//! or the new file, never a torn one.

use super::file::{self, ValueError};
use super::table::{ParamDef, P, TABLE};
use std::path::{Path, PathBuf};
use thiserror::Error;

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

/// Current parameter values, indexed like [`TABLE`].
#[derive(Debug, Clone, PartialEq)]
pub struct ParamStore {
    values: Vec<f64>,
    /// Bumped on every change, so consumers rebuild their configuration only when needed.
    generation: u64,
}

impl Default for ParamStore {
    fn default() -> Self {
        Self::new()
    }
}

impl ParamStore {
    /// All parameters at their defaults.
    pub fn new() -> Self {
        ParamStore {
            values: TABLE.iter().map(|d| d.default).collect(),
            generation: 0,
        }
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    pub fn generation(&self) -> u64 {
        self.generation
    }

    pub fn get(&self, p: P) -> f64 {
        self.values[p as usize]
    }

    pub fn get_index(&self, index: usize) -> Option<f64> {
        self.values.get(index).copied()
    }

    pub fn values(&self) -> &[f64] {
        &self.values
    }

    pub fn def(index: usize) -> Option<&'static ParamDef> {
        TABLE.get(index)
    }

    /// Set a value from outside (MAVLink, a file): range-checked, and
    /// refused for read-only parameters. Returns the stored value.
    pub fn set_index(&mut self, index: usize, value: f64) -> Result<f64, ValueError> {
        let def = TABLE.get(index).ok_or(ValueError::Unknown)?;
        if def.read_only {
            return Err(ValueError::ReadOnly);
        }
        let v = file::validate(index, value)?;
        if self.values[index] != v {
            self.values[index] = v;
            self.generation += 1;
        }
        Ok(v)
    }

    pub fn set(&mut self, p: P, value: f64) -> Result<f64, ValueError> {
        self.set_index(p as usize, value)
    }

    /// Apply a `.parm` text; returns line-numbered problems (valid lines still apply).
    pub fn apply_text(&mut self, text: &str) -> Vec<file::ParmLineError> {
        let (entries, errors) = file::parse(text, false);
        for e in entries {
            let _ = self.set_index(e.index, e.value);
        }
        errors
    }

    /// Load the persisted state file if it exists. Unknown or invalid lines
    /// are skipped (a newer or older file must not prevent start-up) and
    /// returned as warnings. Returns `Ok(None)` when there is no file.
    pub fn load(path: &Path) -> Result<Option<(Self, Vec<file::ParmLineError>)>, ParamError> {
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
        let mut store = Self::new();
        let (entries, errors) = file::parse(&text, true);
        for e in entries {
            if !TABLE[e.index].read_only {
                store.values[e.index] = e.value;
            }
        }
        Ok(Some((store, errors)))
    }

    /// Values from the vehicle's state file text (checked complete by
    /// `file::check_state`); unknown or invalid lines are skipped and
    /// returned as warnings.
    pub fn from_state_text(text: &str) -> (Self, Vec<file::ParmLineError>) {
        let mut store = Self::new();
        let (entries, errors) = file::parse(text, true);
        for e in entries {
            if !TABLE[e.index].read_only {
                store.values[e.index] = e.value;
            }
        }
        (store, errors)
    }

    /// Persist all values crash-safely as the vehicle's state file (with
    /// its end marker).
    pub fn save_state(&self, path: &Path) -> Result<(), ParamError> {
        atomic_write(path, file::render_state(&self.values).as_bytes()).map_err(|e| {
            ParamError::Write {
                path: path.to_path_buf(),
                source: e,
            }
        })
    }

    /// Persist all values crash-safely.
    pub fn save(&self, path: &Path) -> Result<(), ParamError> {
        atomic_write(path, file::render(&self.values).as_bytes()).map_err(|e| ParamError::Write {
            path: path.to_path_buf(),
            source: e,
        })
    }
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

    #[test]
    fn set_validates() {
        let mut s = ParamStore::new();
        let g0 = s.generation();
        assert_eq!(s.set(P::VEL_KP, 10.0), Ok(10.0));
        assert_eq!(s.get(P::VEL_KP), 10.0);
        assert!(s.generation() > g0);
        assert!(matches!(
            s.set(P::VEL_KP, -1.0),
            Err(ValueError::OutOfRange { .. })
        ));
        assert_eq!(s.set(P::VEL_KP, f64::NAN), Err(ValueError::NotFinite));
        assert_eq!(s.set(P::FORMAT_VERSION, 1.0), Err(ValueError::ReadOnly));
        assert_eq!(s.set(P::SYSID_THISMAV, 2.5), Err(ValueError::NotInteger));
        assert_eq!(s.set_index(100_000, 1.0), Err(ValueError::Unknown));
        assert_eq!(s.get(P::VEL_KP), 10.0);
    }

    #[test]
    fn save_and_load() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("params.parm");
        assert!(ParamStore::load(&path).unwrap().is_none());
        let mut s = ParamStore::new();
        s.set(P::CRUISE_SPEED, 1.25).unwrap();
        s.set(P::SYSID_THISMAV, 7.0).unwrap();
        s.save(&path).unwrap();
        let (loaded, warnings) = ParamStore::load(&path).unwrap().unwrap();
        assert!(warnings.is_empty());
        assert_eq!(loaded.get(P::CRUISE_SPEED), 1.25);
        assert_eq!(loaded.get(P::SYSID_THISMAV), 7.0);
        // A file with junk still loads the good lines.
        std::fs::write(&path, "CRUISE_SPEED 3\ngarbage\nVEL_KP 1e12\n").unwrap();
        let (loaded, warnings) = ParamStore::load(&path).unwrap().unwrap();
        assert_eq!(loaded.get(P::CRUISE_SPEED), 3.0);
        assert_eq!(warnings.len(), 2);
    }
}
