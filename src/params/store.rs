//! The parameter store: current values and validated edits. Reading and
//! writing its files is `io::param_files`'s.

use super::file::{self, ValueError};
use super::table::{ParamDef, P, TABLE};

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
}
