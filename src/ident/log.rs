//! The experiment log: CSV with a header line and optional `# key=value`
//! metadata comments.
//!
//! ```text
//! # trikepilot experiment log
//! # excitation=step amplitude_v=5 operating_point_v=11 sample_s=0.05
//! time_s,voltage_v,speed_mps,true_speed_mps
//! 0.0000,11.00000,1.00312,1.00000
//! ```
//!
//! Row k holds the time `t_k`, the voltage applied from `t_k` to `t_k+1`
//! (zero-order hold) and the speed measured at `t_k`. Only `time_s`,
//! `voltage_v` and `speed_mps` are required (in any order); other columns are
//! kept but not used. Metadata is optional, so a log written by other means
//! (e.g. the rover's own log exported to CSV) reads as well.

use super::IdentError;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// One sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRow {
    pub time_s: f64,
    pub voltage_v: f64,
    pub speed_mps: f64,
    /// The simulator's true speed, when the log comes from SITL.
    pub true_speed_mps: Option<f64>,
}

/// A whole experiment.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ExperimentLog {
    /// `key=value` metadata from `#` comment lines (e.g. `excitation`, `amplitude_v`).
    pub meta: BTreeMap<String, String>,
    pub rows: Vec<LogRow>,
}

/// Largest log accepted (rows).
pub const MAX_ROWS: usize = 5_000_000;

impl ExperimentLog {
    /// Metadata value parsed as a number.
    pub fn meta_f64(&self, key: &str) -> Option<f64> {
        self.meta
            .get(key)
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|v| v.is_finite())
    }

    pub fn times(&self) -> Vec<f64> {
        self.rows.iter().map(|r| r.time_s).collect()
    }

    pub fn voltages(&self) -> Vec<f64> {
        self.rows.iter().map(|r| r.voltage_v).collect()
    }

    pub fn speeds(&self) -> Vec<f64> {
        self.rows.iter().map(|r| r.speed_mps).collect()
    }

    /// Sample period: the median time step (checked to be uniform within 1 %).
    pub fn sample_s(&self) -> Result<f64, IdentError> {
        if self.rows.len() < 2 {
            return Err(IdentError::Log(format!(
                "{} sample(s): at least 2 are needed",
                self.rows.len()
            )));
        }
        let mut dts: Vec<f64> = self
            .rows
            .windows(2)
            .map(|w| w[1].time_s - w[0].time_s)
            .collect();
        dts.sort_by(f64::total_cmp);
        // Times are written with a few decimals: snap to a microsecond.
        let t = (dts[dts.len() / 2] * 1e6).round() / 1e6;
        if !(t > 0.0 && t.is_finite()) {
            return Err(IdentError::Log("the sample period is not positive".into()));
        }
        for (k, w) in self.rows.windows(2).enumerate() {
            let dt = w[1].time_s - w[0].time_s;
            if (dt - t).abs() > 0.01 * t {
                return Err(IdentError::Log(format!(
                    "non-uniform sampling: step {dt:.6} s between samples {} and {} (period {t:.6} s); resample the log first",
                    k + 1,
                    k + 2
                )));
            }
        }
        Ok(t)
    }

    /// Render as CSV (metadata first, then the header and the rows).
    pub fn to_csv(&self) -> String {
        let mut out = String::with_capacity(self.rows.len() * 40 + 256);
        out.push_str("# trikepilot experiment log\n");
        if !self.meta.is_empty() {
            out.push('#');
            for (k, v) in &self.meta {
                let _ = write!(out, " {k}={v}");
            }
            out.push('\n');
        }
        let with_truth =
            self.rows.iter().all(|r| r.true_speed_mps.is_some()) && !self.rows.is_empty();
        out.push_str("time_s,voltage_v,speed_mps");
        if with_truth {
            out.push_str(",true_speed_mps");
        }
        out.push('\n');
        for r in &self.rows {
            let _ = write!(out, "{:.4},{:.5},{:.5}", r.time_s, r.voltage_v, r.speed_mps);
            if let (true, Some(t)) = (with_truth, r.true_speed_mps) {
                let _ = write!(out, ",{t:.5}");
            }
            out.push('\n');
        }
        out
    }

    /// Parse CSV text. Errors carry the 1-based line number.
    pub fn parse(text: &str) -> Result<Self, IdentError> {
        let mut meta = BTreeMap::new();
        let mut header: Option<(usize, usize, usize, Option<usize>, usize)> = None;
        let mut rows = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line_no = i + 1;
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            if let Some(c) = line.strip_prefix('#') {
                for tok in c.split_whitespace() {
                    if let Some((k, v)) = tok.split_once('=') {
                        meta.insert(k.to_string(), v.to_string());
                    }
                }
                continue;
            }
            let fields: Vec<&str> = line.split(',').map(|f| f.trim()).collect();
            let Some((ti, vi, si, tri, ncols)) = header else {
                let find = |name: &str| fields.iter().position(|f| *f == name);
                let missing: Vec<&str> = ["time_s", "voltage_v", "speed_mps"]
                    .into_iter()
                    .filter(|n| find(n).is_none())
                    .collect();
                if !missing.is_empty() {
                    return Err(IdentError::Parse {
                        line: line_no,
                        msg: format!(
                            "expected a header line with time_s,voltage_v,speed_mps; missing {}",
                            missing.join(", ")
                        ),
                    });
                }
                header = Some((
                    find("time_s").unwrap_or(0),
                    find("voltage_v").unwrap_or(1),
                    find("speed_mps").unwrap_or(2),
                    find("true_speed_mps"),
                    fields.len(),
                ));
                continue;
            };
            if fields.len() != ncols {
                return Err(IdentError::Parse {
                    line: line_no,
                    msg: format!("expected {ncols} fields, found {}", fields.len()),
                });
            }
            let num = |idx: usize, name: &str| -> Result<f64, IdentError> {
                let f = fields[idx];
                match f.parse::<f64>() {
                    Ok(v) if v.is_finite() => Ok(v),
                    Ok(_) => Err(IdentError::Parse {
                        line: line_no,
                        msg: format!("{name} is not finite: {f:?}"),
                    }),
                    Err(_) => Err(IdentError::Parse {
                        line: line_no,
                        msg: format!("{name} is not a number: {f:?}"),
                    }),
                }
            };
            let row = LogRow {
                time_s: num(ti, "time_s")?,
                voltage_v: num(vi, "voltage_v")?,
                speed_mps: num(si, "speed_mps")?,
                true_speed_mps: match tri {
                    Some(t) => Some(num(t, "true_speed_mps")?),
                    None => None,
                },
            };
            if let Some(prev) = rows.last() {
                let prev: &LogRow = prev;
                if row.time_s <= prev.time_s {
                    return Err(IdentError::Parse {
                        line: line_no,
                        msg: format!(
                            "time_s {} does not increase (previous {})",
                            row.time_s, prev.time_s
                        ),
                    });
                }
            }
            if rows.len() >= MAX_ROWS {
                return Err(IdentError::Parse {
                    line: line_no,
                    msg: format!("more than {MAX_ROWS} rows"),
                });
            }
            rows.push(row);
        }
        if header.is_none() {
            return Err(IdentError::Log(
                "no header line (time_s,voltage_v,speed_mps) found".into(),
            ));
        }
        if rows.is_empty() {
            return Err(IdentError::Log(
                "the log has a header but no samples".into(),
            ));
        }
        Ok(ExperimentLog { meta, rows })
    }

    /// Read and parse a file.
    pub fn read(path: &std::path::Path) -> Result<Self, IdentError> {
        // Only a regular file of bounded size: a FIFO or /dev/zero is an
        // error at once, not a hang.
        let text =
            crate::io::state_file::read_state_file(path, crate::io::state_file::MAX_LOG_FILE_BYTES)
                .map_err(|e| IdentError::Io {
                    path: path.display().to_string(),
                    source: e,
                })?;
        Self::parse(&text)
    }

    /// Write to a file.
    pub fn write(&self, path: &std::path::Path) -> Result<(), IdentError> {
        std::fs::write(path, self.to_csv()).map_err(|e| IdentError::Io {
            path: path.display().to_string(),
            source: e,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ExperimentLog {
        let mut meta = BTreeMap::new();
        meta.insert("excitation".to_string(), "step".to_string());
        meta.insert("amplitude_v".to_string(), "5".to_string());
        ExperimentLog {
            meta,
            rows: (0..5)
                .map(|k| LogRow {
                    time_s: k as f64 * 0.05,
                    voltage_v: 11.0 + k as f64,
                    speed_mps: 1.0 + 0.1 * k as f64,
                    true_speed_mps: Some(1.0),
                })
                .collect(),
        }
    }

    #[test]
    fn round_trip() {
        let log = sample();
        let back = ExperimentLog::parse(&log.to_csv()).unwrap();
        assert_eq!(back.meta, log.meta);
        assert_eq!(back.rows.len(), 5);
        assert!((back.rows[3].voltage_v - 14.0).abs() < 1e-9);
        assert_eq!(back.meta_f64("amplitude_v"), Some(5.0));
        assert!((back.sample_s().unwrap() - 0.05).abs() < 1e-9);
    }

    #[test]
    fn columns_in_any_order_and_extra_columns() {
        let text = "speed_mps,mode,time_s,voltage_v\n1.0,3,0.0,11\n1.1,3,0.05,12\n";
        let log = ExperimentLog::parse(text).unwrap();
        assert_eq!(log.rows[1].voltage_v, 12.0);
        assert_eq!(log.rows[1].speed_mps, 1.1);
        assert_eq!(log.rows[1].true_speed_mps, None);
    }

    fn err_line(text: &str) -> (usize, String) {
        match ExperimentLog::parse(text) {
            Err(IdentError::Parse { line, msg }) => (line, msg),
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    #[test]
    fn bad_files_give_line_numbers() {
        let h = "# c\ntime_s,voltage_v,speed_mps\n";
        assert_eq!(err_line(&format!("{h}0,11,1\n0.05,x,1\n")).0, 4);
        assert_eq!(err_line(&format!("{h}0,11,1\n0.05,11\n")).0, 4);
        assert_eq!(err_line(&format!("{h}0,11,1\n0.0,11,1\n")).0, 4);
        assert_eq!(err_line(&format!("{h}0,11,NaN\n")).0, 3);
        assert_eq!(err_line(&format!("{h}0,11,inf\n")).0, 3);
        assert_eq!(err_line("time,volts\n0,1\n").0, 1);
        assert!(matches!(ExperimentLog::parse(""), Err(IdentError::Log(_))));
        assert!(matches!(ExperimentLog::parse(h), Err(IdentError::Log(_))));
    }

    #[test]
    fn non_uniform_sampling_is_reported() {
        let log = ExperimentLog::parse(
            "time_s,voltage_v,speed_mps\n0,1,1\n0.05,1,1\n0.2,1,1\n0.25,1,1\n",
        )
        .unwrap();
        assert!(log.sample_s().is_err());
    }
}
