//! One row per run, as JSON Lines: what was drawn, what came of it, and
//! every parameter that differs from the defaults, so that the row alone
//! replays the run. Nothing of the wall clock is in a row, so the rows of
//! a sweep are the same bytes whatever the threads or shards.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

/// Largest rows file read (a million runs of about 2 kB).
const MAX_ROWS_BYTES: u64 = 4 * 1024 * 1024 * 1024;

/// One world × mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// `<class>-<world>-<mission>`, stable across runs of the same spec.
    pub run_id: String,
    /// Position in the sweep's run order (class, world, mission).
    pub run_index: u64,
    pub class: String,
    pub world: u64,
    pub mission: String,
    /// The world's seed, from (spec seed, class, world index).
    pub world_seed: u64,
    /// `completed`, or why not.
    pub outcome: String,
    /// Every randomized value, by parameter name.
    pub values: BTreeMap<String, f64>,
    /// Every number and yes/no of the mission report but the wall clock's,
    /// and the refused-fix fraction.
    pub figures: BTreeMap<String, serde_json::Value>,
    /// The mission as found when the sweep ran.
    pub mission_file: String,
    /// The fence list driven with it, as found (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fence_file: Option<String>,
    pub max_time_s: f64,
    /// Every parameter that differs from its default in this run.
    pub params: BTreeMap<String, f64>,
}

impl Row {
    pub fn completed(&self) -> bool {
        self.figures
            .get("completed")
            .and_then(|v| v.as_bool())
            .unwrap_or(false)
    }

    /// The row as one line of JSON (no newline).
    pub fn to_line(&self) -> String {
        // A row is strings, integers, finite numbers and maps of them:
        // serialising it cannot fail (NaN figures are null already).
        serde_json::to_string(self).unwrap_or_default()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RowsError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: larger than {MAX_ROWS_BYTES} bytes")]
    TooBig { path: String },
    #[error("{path}:{line}: not a sweep row: {why}")]
    Parse {
        path: String,
        line: usize,
        why: String,
    },
    #[error("run {run_index} ({run_id}) is in {first} and again in {second}")]
    Duplicate {
        run_index: u64,
        run_id: String,
        first: String,
        second: String,
    },
    #[error("no run {0} in the rows")]
    NoSuchRun(String),
}

/// A row with the exact line it was read from.
#[derive(Debug, Clone)]
pub struct ReadRow {
    pub row: Row,
    pub line: String,
    pub file: String,
}

/// Read every row of a JSON Lines file (blank lines skipped).
pub fn read_rows(path: &Path) -> Result<Vec<ReadRow>, RowsError> {
    let name = path.display().to_string();
    let io = |source| RowsError::Io {
        path: name.clone(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.len() > MAX_ROWS_BYTES {
        return Err(RowsError::TooBig { path: name });
    }
    let text = std::fs::read_to_string(path).map_err(io)?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let row: Row = serde_json::from_str(line).map_err(|e| RowsError::Parse {
            path: name.clone(),
            line: i + 1,
            why: e.to_string(),
        })?;
        out.push(ReadRow {
            row,
            line: line.to_string(),
            file: name.clone(),
        });
    }
    Ok(out)
}

/// The rows of several files (shards) in run order, each line exactly as
/// read; a run found twice is an error (a shard given twice, or shards of
/// different sweeps).
pub fn merge(files: &[impl AsRef<Path>]) -> Result<Vec<ReadRow>, RowsError> {
    let mut all = Vec::new();
    for f in files {
        all.extend(read_rows(f.as_ref())?);
    }
    all.sort_by_key(|r| r.row.run_index);
    for w in all.windows(2) {
        if w[0].row.run_index == w[1].row.run_index {
            return Err(RowsError::Duplicate {
                run_index: w[0].row.run_index,
                run_id: w[1].row.run_id.clone(),
                first: w[0].file.clone(),
                second: w[1].file.clone(),
            });
        }
    }
    Ok(all)
}

/// Run indices missing between 0 and the largest one (a shard not merged).
pub fn missing_runs(rows: &[Row]) -> Vec<u64> {
    let mut missing = Vec::new();
    let mut next = 0u64;
    for r in rows {
        while next < r.run_index && missing.len() < 1000 {
            missing.push(next);
            next += 1;
        }
        next = r.run_index + 1;
    }
    missing
}

/// The rows as JSON Lines text.
pub fn to_jsonl<'a>(lines: impl IntoIterator<Item = &'a str>) -> String {
    let mut out = String::new();
    for l in lines {
        out.push_str(l);
        out.push('\n');
    }
    out
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The rows as CSV for a spreadsheet: the run's names, then every
/// randomized value, then every figure (columns in name order; empty where
/// a run has none).
pub fn to_csv(rows: &[Row]) -> String {
    let mut values: Vec<&str> = rows
        .iter()
        .flat_map(|r| r.values.keys().map(String::as_str))
        .collect();
    values.sort_unstable();
    values.dedup();
    let mut figures: Vec<&str> = rows
        .iter()
        .flat_map(|r| r.figures.keys().map(String::as_str))
        .collect();
    figures.sort_unstable();
    figures.dedup();
    let mut out = String::from("run_id,run_index,class,world,mission,world_seed,outcome");
    for v in &values {
        out.push(',');
        out.push_str(&csv_field(v));
    }
    for f in &figures {
        out.push(',');
        out.push_str(&csv_field(f));
    }
    out.push('\n');
    for r in rows {
        let mut cells = vec![
            csv_field(&r.run_id),
            r.run_index.to_string(),
            csv_field(&r.class),
            r.world.to_string(),
            csv_field(&r.mission),
            r.world_seed.to_string(),
            csv_field(&r.outcome),
        ];
        for v in &values {
            cells.push(r.values.get(*v).map_or(String::new(), |x| x.to_string()));
        }
        for f in &figures {
            cells.push(match r.figures.get(*f) {
                Some(serde_json::Value::Null) | None => String::new(),
                Some(x) => x.to_string(),
            });
        }
        out.push_str(&cells.join(","));
        out.push('\n');
    }
    out
}

/// The row with this id.
pub fn find<'a>(rows: &'a [ReadRow], run_id: &str) -> Result<&'a ReadRow, RowsError> {
    rows.iter()
        .find(|r| r.row.run_id == run_id)
        .ok_or_else(|| RowsError::NoSuchRun(run_id.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: u64) -> Row {
        Row {
            run_id: format!("c-{i}-m"),
            run_index: i,
            class: "c".into(),
            world: i,
            mission: "m".into(),
            world_seed: 42,
            outcome: "completed".into(),
            values: [("SIM_SLIP".to_string(), 0.01)].into(),
            figures: [
                ("completed".to_string(), serde_json::Value::Bool(true)),
                ("x_m".to_string(), serde_json::json!(0.5)),
            ]
            .into(),
            mission_file: "m.waypoints".into(),
            fence_file: None,
            max_time_s: 10.0,
            params: BTreeMap::new(),
        }
    }

    #[test]
    fn rows_round_trip_and_merge_in_order() {
        let d = tempfile::tempdir().unwrap();
        let a = d.path().join("a.jsonl");
        let b = d.path().join("b.jsonl");
        std::fs::write(
            &a,
            to_jsonl([row(0).to_line().as_str(), row(2).to_line().as_str()]),
        )
        .unwrap();
        std::fs::write(&b, to_jsonl([row(1).to_line().as_str()])).unwrap();
        let m = merge(&[&a, &b]).unwrap();
        let ids: Vec<u64> = m.iter().map(|r| r.row.run_index).collect();
        assert_eq!(ids, [0, 1, 2]);
        assert_eq!(m[1].row, row(1));
        assert!(matches!(
            merge(&[&a, &a]),
            Err(RowsError::Duplicate { run_index: 0, .. })
        ));
        let rows: Vec<Row> = m.into_iter().map(|r| r.row).collect();
        assert_eq!(missing_runs(&rows[..1]), Vec::<u64>::new());
        assert_eq!(missing_runs(&[row(0), row(3)]), [1, 2]);
    }

    #[test]
    fn csv_has_a_column_per_value_and_figure() {
        let mut r = row(0);
        r.outcome = "not completed: a, b".into();
        let csv = to_csv(&[r]);
        let mut lines = csv.lines();
        assert_eq!(
            lines.next().unwrap(),
            "run_id,run_index,class,world,mission,world_seed,outcome,SIM_SLIP,completed,x_m"
        );
        assert_eq!(
            lines.next().unwrap(),
            "c-0-m,0,c,0,m,42,\"not completed: a, b\",0.01,true,0.5"
        );
    }
}
