//! The `--speedup` option of `sitl`: a factor within a bounded range, or
//! MAX (as fast as the machine goes). A tiny factor would stretch every
//! wait between ticks without bound (and with it the reaction to SIGTERM);
//! a huge one is MAX in all but name.

use thiserror::Error;

/// Slowest pacing accepted: ten times slower than real time.
pub const MIN_SPEEDUP: f64 = 0.1;
/// Fastest finite pacing accepted; beyond it, use MAX.
pub const MAX_SPEEDUP: f64 = 1000.0;

#[derive(Debug, Clone, PartialEq, Error)]
#[error("--speedup {0:?}: expected a number from 0.1 to 1000, or MAX")]
pub struct SpeedupError(pub String);

/// `None` for MAX (no pacing), else the factor.
pub fn parse_speedup(text: &str) -> Result<Option<f64>, SpeedupError> {
    let t = text.trim();
    if t.eq_ignore_ascii_case("MAX") {
        return Ok(None);
    }
    match t.parse::<f64>() {
        Ok(x) if (MIN_SPEEDUP..=MAX_SPEEDUP).contains(&x) => Ok(Some(x)),
        _ => Err(SpeedupError(text.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_speedup_is_bounded() {
        assert_eq!(parse_speedup("max"), Ok(None));
        assert_eq!(parse_speedup("5"), Ok(Some(5.0)));
        assert_eq!(parse_speedup("0.1"), Ok(Some(0.1)));
        for bad in ["0.001", "1e-9", "0", "-1", "nan", "inf", "1e6", "", "fast"] {
            assert!(parse_speedup(bad).is_err(), "{bad}");
        }
    }
}
