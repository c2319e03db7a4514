//! The `--speedup` option of `sitl`: any finite factor from 0.1 up, or
//! MAX (as fast as the machine goes). A tiny factor would stretch every
//! wait between ticks without bound (and with it the reaction to SIGTERM);
//! a factor the machine cannot reach runs as fast as it can, and the log
//! says so.

use thiserror::Error;

/// Slowest pacing accepted: ten times slower than real time.
pub const MIN_SPEEDUP: f64 = 0.1;
#[derive(Debug, Clone, PartialEq, Error)]
#[error("--speedup {0:?}: expected a finite number from 0.1 up, or MAX")]
pub struct SpeedupError(pub String);

/// `None` for MAX (no pacing), else the factor.
pub fn parse_speedup(text: &str) -> Result<Option<f64>, SpeedupError> {
    let t = text.trim();
    if t.eq_ignore_ascii_case("MAX") {
        return Ok(None);
    }
    match t.parse::<f64>() {
        Ok(x) if x.is_finite() && x >= MIN_SPEEDUP => Ok(Some(x)),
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
        // ArduPilot's SITL takes any factor: so do we.
        assert_eq!(parse_speedup("3000"), Ok(Some(3000.0)));
        assert_eq!(parse_speedup("1e6"), Ok(Some(1e6)));
        for bad in [
            "0.001", "1e-9", "0", "-1", "nan", "inf", "1e999", "", "fast",
        ] {
            assert!(parse_speedup(bad).is_err(), "{bad}");
        }
    }
}
