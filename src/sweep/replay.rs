//! Replaying one run of a sweep from its row alone: the parameters that
//! differed from the defaults, the mission file and its time limit.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::rows::{self, Row};
use super::run::figures;
use super::SweepError;
use crate::app::scenario::{run_mission_fenced, MissionReport};
use crate::params::{table, ParamStore};

/// A replayed run: the row it came from, the report, and the figures that
/// came out different from the row's (none when the replay is exact).
pub struct Replay {
    pub row: Row,
    pub mission_file: PathBuf,
    pub report: MissionReport,
    pub differences: Vec<String>,
}

/// The parameters of a row: the defaults with the row's differences set.
pub fn params_of(row: &Row) -> Result<ParamStore, SweepError> {
    let mut p = ParamStore::new();
    for (name, v) in &row.params {
        let i = table::find(name).ok_or_else(|| SweepError::Params {
            path: row.run_id.clone(),
            message: format!("unknown parameter {name} (a row from another version?)"),
        })?;
        p.set_index(i, *v).map_err(|e| SweepError::Params {
            path: row.run_id.clone(),
            message: format!("{name} = {v}: {e}"),
        })?;
    }
    Ok(p)
}

/// Run `run_id` of the rows in `rows_file` again; `mission` replaces the
/// row's mission file (when the rows were made in another folder).
pub fn replay(
    rows_file: &Path,
    run_id: &str,
    mission: Option<&Path>,
) -> Result<Replay, SweepError> {
    let all = rows::read_rows(rows_file)?;
    let row = rows::find(&all, run_id)?.row.clone();
    let p = params_of(&row)?;
    let file = match mission {
        Some(m) => m.to_path_buf(),
        None => mission_file(&row, rows_file)?,
    };
    let text = std::fs::read_to_string(&file).map_err(|source| SweepError::Io {
        path: file.display().to_string(),
        source,
    })?;
    let items = crate::mission::wpl::parse(&text).map_err(|errors| {
        SweepError::Mission(format!("{}: {} error(s)", file.display(), errors.len()))
    })?;
    let fence = match &row.fence_file {
        None => Vec::new(),
        Some(stored) => {
            let ff = found(stored, rows_file)?;
            let text = std::fs::read_to_string(&ff).map_err(|source| SweepError::Io {
                path: ff.display().to_string(),
                source,
            })?;
            crate::mission::wpl::parse_list(&text).map_err(|errors| {
                SweepError::Mission(format!("{}: {} error(s)", ff.display(), errors.len()))
            })?
        }
    };
    let report = run_mission_fenced(&p, items, fence, row.max_time_s)
        .map_err(|e| SweepError::Mission(format!("{}: {e}", file.display())))?;
    let now = figures(&report);
    let differences = row
        .figures
        .iter()
        .filter(|(k, v)| now.get(*k) != Some(*v))
        .map(|(k, v)| {
            format!(
                "{k}: row {v}, replay {}",
                now.get(k).map_or("none".into(), |x| x.to_string())
            )
        })
        .collect();
    Ok(Replay {
        row,
        mission_file: file,
        report,
        differences,
    })
}

/// The row's mission file: as the sweep found it (relative to the folder
/// it ran in), else beside the rows file.
fn mission_file(row: &Row, rows_file: &Path) -> Result<PathBuf, SweepError> {
    found(&row.mission_file, rows_file)
}

/// A file a row names: as stored, else beside the rows file.
fn found(stored_name: &str, rows_file: &Path) -> Result<PathBuf, SweepError> {
    let stored = PathBuf::from(stored_name);
    if stored.exists() {
        return Ok(stored);
    }
    if let Some(beside) = rows_file.parent().map(|d| d.join(&stored)) {
        if beside.exists() {
            return Ok(beside);
        }
    }
    Err(SweepError::Mission(format!(
        "{stored_name}: not found here (the sweep ran in another folder?): run the replay from that folder or give --mission FILE"
    )))
}

/// The figures as `sim mission` prints them.
pub fn mission_text(label: &str, r: &MissionReport) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "mission {label}: {}",
        if r.completed {
            "completed"
        } else {
            "NOT completed"
        }
    );
    let _ = writeln!(
        out,
        "  simulated time       {:.1} s ({:.0}× real time)",
        r.sim_time_s, r.speedup
    );
    if let Some(why) = &r.stopped {
        let _ = writeln!(out, "  stopped              {why}");
    }
    if r.pauses > 0 {
        let _ = writeln!(
            out,
            "  paused               {} time(s), {:.1} s held until the estimate was usable again",
            r.pauses, r.paused_time_s
        );
    }
    let _ = writeln!(
        out,
        "  path deviation       max {:.3} m (true position against the planned path, whole run)",
        r.true_max_path_dev_m
    );
    let _ = writeln!(
        out,
        "  cross-track (straight parts) RMS {:.3} m, max {:.3} m",
        r.rms_xtrack_m, r.max_xtrack_m
    );
    let _ = writeln!(
        out,
        "  cross-track 20–80 % of each leg: worst leg RMS {:.3} m, max {:.3} m",
        r.true_leg_rms_xtrack_m, r.true_leg_max_xtrack_m
    );
    let _ = writeln!(
        out,
        "  worst waypoint miss  {:.3} m over {} waypoints",
        r.max_wp_miss_m, r.waypoints
    );
    for (seq, miss_m) in &r.passed {
        let _ = writeln!(
            out,
            "  passed waypoint #{seq} {miss_m:.2} m away (outside its acceptance radius)"
        );
    }
    let _ = writeln!(
        out,
        "  estimate vs truth    RMS {:.3} m, max {:.3} m ({} GNSS fixes, {} refused)",
        r.est_err_rms_m, r.est_err_max_m, r.gnss_fixes, r.gnss_rejected
    );
    if let (Some(room), Some(crossed), Some(breaches)) = (
        r.true_fence_room_min_m,
        r.true_fence_crossings,
        r.fence_breaches,
    ) {
        let _ = writeln!(
            out,
            "  fence                least true room {room:.2} m, {crossed} crossing(s), {breaches} breach(es) declared"
        );
    }
    out
}
