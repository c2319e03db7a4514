//! `trikepilot sweep`: a tuning or a rover tried on many randomized worlds.
//!
//! A spec (`spec`) names missions, receiver classes and the distribution
//! of each randomized parameter; every world × mission is one lockstep
//! `run_mission` (deterministic, so one world is one task on any core);
//! each run is one JSON row (`rows`) that replays it alone (`replay`);
//! the rows add up to a summary with thresholds (`summary`) and a report
//! with plots (`report`). A world's values come from its own seed of
//! (spec seed, class, world index), so the rows are the same bytes
//! whatever the thread count or the shards (`shard`) the sweep is split in.

pub mod dist;
pub mod progress;
pub mod replay;
pub mod report;
pub mod rng;
pub mod rows;
pub mod run;
pub mod shard;
pub mod spec;
pub mod summary;

use std::path::{Path, PathBuf};

use serde::Serialize;

pub use run::{SweepOptions, SweepResult, Timing};
pub use shard::Shard;
pub use spec::{SpecError, SweepSpec};
pub use summary::Summary;

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error(transparent)]
    Rows(#[from] rows::RowsError),
    #[error(transparent)]
    Shard(#[from] shard::ShardError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Params { path: String, message: String },
    #[error("mission {0}")]
    Mission(String),
    #[error("{0}")]
    Options(String),
    #[error("thread pool: {0}")]
    Threads(String),
    #[error("report: {0}")]
    Report(String),
}

/// Where a sweep's results go.
#[derive(Debug, Clone, Default)]
pub struct Outputs {
    /// The rows (JSON Lines).
    pub rows: Option<PathBuf>,
    pub csv: Option<PathBuf>,
    /// A folder for `index.html`, `summary.json` and the plots.
    pub report: Option<PathBuf>,
}

/// What a sweep (or a merge) gives back to print.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    pub name: String,
    pub summary: Summary,
    /// Only for a sweep run here (a merge has no wall clock of its own).
    pub timing: Option<Timing>,
    /// Runs of the whole sweep when this was one shard.
    pub shard: Option<String>,
    #[serde(skip)]
    pub headline: Vec<String>,
}

impl Outcome {
    /// The summary for a terminal.
    pub fn to_text(&self) -> String {
        let mut out = summary::to_text(&self.summary, &self.headline);
        if let Some(s) = &self.shard {
            out.push_str(&format!(
                "shard {s}: the thresholds above are this slice's; they gate the merged rows (sweep merge --spec)\n"
            ));
        }
        if let Some(t) = &self.timing {
            out.push_str(&format!(
                "wall clock: {} runs in {:.2} s on {} thread(s): {:.1} world-missions/s, {:.0}× real time\n",
                t.runs, t.wall_time_s, t.threads, t.runs_per_s, t.speedup
            ));
        }
        out
    }
}

fn write(path: &Path, text: &str) -> Result<(), SweepError> {
    std::fs::write(path, text).map_err(|source| SweepError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// The class thresholds of a spec, by class name.
fn class_thresholds(spec: &SweepSpec) -> Vec<(String, Vec<summary::Threshold>)> {
    spec.classes
        .iter()
        .filter(|c| !c.thresholds.is_empty())
        .map(|c| (c.name.clone(), c.thresholds.clone()))
        .collect()
}

/// Write rows, CSV and report and make the outcome.
fn finish(
    name: &str,
    spec: Option<&SweepSpec>,
    lines: &[String],
    rows: &[rows::Row],
    timing: Option<Timing>,
    shard: Option<String>,
    out: &Outputs,
) -> Result<Outcome, SweepError> {
    let replay_file = out
        .rows
        .as_ref()
        .map_or_else(|| "runs.jsonl".to_string(), |p| p.display().to_string());
    let (thresholds, per_class, worst_by, headline) = match spec {
        Some(s) => (
            s.thresholds.clone(),
            class_thresholds(s),
            s.worst_by.clone(),
            s.report_figures.clone(),
        ),
        None => (
            Vec::new(),
            Vec::new(),
            spec::DEFAULT_WORST_BY.to_string(),
            Vec::new(),
        ),
    };
    let headline = if headline.is_empty() {
        vec![
            "true_max_xtrack_m".into(),
            "true_rms_xtrack_m".into(),
            "est_err_max_m".into(),
            "gnss_refused_fraction".into(),
        ]
    } else {
        headline
    };
    let summary = summary::summarize(rows, &thresholds, &per_class, &worst_by, &replay_file);
    if let Some(p) = &out.rows {
        write(p, &rows::to_jsonl(lines.iter().map(String::as_str)))?;
    }
    if let Some(p) = &out.csv {
        write(p, &rows::to_csv(rows))?;
    }
    let outcome = Outcome {
        name: name.to_string(),
        summary,
        timing,
        shard,
        headline,
    };
    if let Some(dir) = &out.report {
        report::write_report(dir, &outcome, rows)?;
    }
    Ok(outcome)
}

/// Run a sweep and write its outputs.
pub fn sweep(spec: &SweepSpec, opts: &SweepOptions, out: &Outputs) -> Result<Outcome, SweepError> {
    let result = run::run(spec, opts)?;
    let lines: Vec<String> = result.rows.iter().map(rows::Row::to_line).collect();
    let shard = (!opts.shard.is_whole())
        .then(|| format!("{} of {} runs in all", opts.shard, result.total_runs));
    finish(
        &spec.name,
        Some(spec),
        &lines,
        &result.rows,
        Some(result.timing),
        shard,
        out,
    )
}

/// Merge shards' rows into the rows and summary of the whole sweep; the
/// spec, when given, supplies the thresholds and checks that no run is missing.
pub fn merge(
    files: &[PathBuf],
    spec: Option<&SweepSpec>,
    opts: &SweepOptions,
    out: &Outputs,
) -> Result<(Outcome, Vec<String>), SweepError> {
    let merged = rows::merge(files)?;
    let rows: Vec<rows::Row> = merged.iter().map(|r| r.row.clone()).collect();
    let lines: Vec<String> = merged.into_iter().map(|r| r.line).collect();
    let mut warnings = Vec::new();
    let missing = rows::missing_runs(&rows);
    if !missing.is_empty() {
        warnings.push(format!(
            "{} run(s) missing between the merged ones (first: {}): a shard not given?",
            missing.len(),
            missing[0]
        ));
    }
    if let Some(s) = spec {
        run::check_options(opts)?;
        let expected = run::plan(s, opts).len();
        if expected != rows.len() {
            warnings.push(format!(
                "the spec has {expected} runs, the files {}",
                rows.len()
            ));
        }
    }
    let name = spec.map_or_else(|| "merged".to_string(), |s| s.name.clone());
    Ok((
        finish(&name, spec, &lines, &rows, None, None, out)?,
        warnings,
    ))
}
