//! Running a sweep: every world × mission of the spec (or of one shard of
//! it) on a pool of threads, one row per run in run order.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;
use serde::Serialize;

use super::dist::Distribution;
use super::rng::{stream, world_seed};
use super::rows::Row;
use super::shard::Shard;
use super::spec::{ClassSpec, SweepSpec};
use super::SweepError;
use crate::params::{ParamStore, TABLE};
use crate::sim::scenario::MissionReport;

/// Mission-report fields that are wall-clock figures: they depend on the
/// machine, so they stay out of the rows (the summary has the sweep's).
pub const WALL_CLOCK_FIELDS: &[&str] = &["wall_time_s", "speedup"];

/// What the command line changes of a spec.
#[derive(Debug, Clone, Default)]
pub struct SweepOptions {
    /// Worlds per class, instead of the spec's.
    pub worlds: Option<u64>,
    /// The spec's seed, replaced.
    pub seed: Option<u64>,
    /// A parameter file applied after the spec's own (the tuning under test).
    pub params_file: Option<PathBuf>,
    /// Threads; none: one per core.
    pub threads: Option<usize>,
    pub shard: Shard,
    /// Show progress on stderr.
    pub progress: bool,
}

/// One planned run.
#[derive(Debug, Clone, Copy)]
pub struct RunRef {
    pub index: u64,
    pub class: usize,
    pub world: u64,
    pub mission: usize,
}

/// The wall clock of a sweep: only in the summary.
#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub threads: usize,
    pub runs: usize,
    pub wall_time_s: f64,
    pub runs_per_s: f64,
    /// Simulated time of all runs over the wall time.
    pub speedup: f64,
}

/// The rows of a sweep (or shard), in run order.
#[derive(Debug, Clone)]
pub struct SweepResult {
    pub rows: Vec<Row>,
    pub timing: Timing,
    /// Runs in the whole sweep (all shards).
    pub total_runs: u64,
}

/// What the command line asks is within reason (the spec's own values are
/// checked when it is read).
pub fn check_options(opts: &SweepOptions) -> Result<(), SweepError> {
    if let Some(w) = opts.worlds {
        if !(1..=super::spec::MAX_WORLDS).contains(&w) {
            return Err(SweepError::Options(format!(
                "--worlds {w}: must be 1 … {}",
                super::spec::MAX_WORLDS
            )));
        }
    }
    if opts.threads == Some(0) {
        return Err(SweepError::Options("--threads 0: give at least 1".into()));
    }
    Ok(())
}

/// The runs of the whole sweep in run order: class by class, world by
/// world, each world on every mission.
pub fn plan(spec: &SweepSpec, opts: &SweepOptions) -> Vec<RunRef> {
    let mut out = Vec::new();
    let mut index = 0u64;
    for (c, class) in spec.classes.iter().enumerate() {
        let worlds = opts.worlds.unwrap_or(class.worlds);
        for world in 0..worlds {
            for mission in 0..spec.missions.len() {
                out.push(RunRef {
                    index,
                    class: c,
                    world,
                    mission,
                });
                index += 1;
            }
        }
    }
    out
}

/// A drawn value fit for its parameter: whole for an integer one.
fn fit(v: f64, integer: bool) -> f64 {
    if integer {
        v.round()
    } else {
        v
    }
}

/// The randomized values of one world, by parameter name, and its seed.
/// Each parameter and event draws from its own stream of the world's seed,
/// so adding a parameter to a spec leaves the others' values as they were.
pub fn world_values(seed: u64, class: &ClassSpec, world: u64) -> (u64, BTreeMap<String, f64>) {
    let ws = world_seed(seed, &class.name, world);
    let mut values = BTreeMap::new();
    for r in &class.random {
        let mut rng = stream(ws, r.name);
        values.insert(r.name.to_string(), fit(r.dist.sample(&mut rng), r.integer));
    }
    for e in &class.events {
        let mut rng = stream(ws, e.kind.name());
        for (name, v) in e.sample(&mut rng) {
            values.insert(name.to_string(), v);
        }
    }
    // The simulator's own noise (slip patches, undulation phase, receiver
    // noise) from the world's seed too, unless the spec draws it itself.
    if !values.contains_key("SIM_SEED") {
        values.insert("SIM_SEED".into(), (ws >> 33) as f64);
    }
    (ws, values)
}

/// The parameters every world of a class starts from: the defaults, the
/// spec's `params` file, the command line's `--params`, the class's fixed values.
fn class_base(
    spec: &SweepSpec,
    class: &ClassSpec,
    extra: Option<&PathBuf>,
) -> Result<ParamStore, SweepError> {
    let mut p = ParamStore::new();
    for f in spec.params_file.iter().chain(extra) {
        let text = std::fs::read_to_string(f).map_err(|source| SweepError::Io {
            path: f.display().to_string(),
            source,
        })?;
        let errors = p.apply_text(&text);
        if !errors.is_empty() {
            return Err(SweepError::Params {
                path: f.display().to_string(),
                message: errors
                    .iter()
                    .map(|e| e.to_string())
                    .collect::<Vec<_>>()
                    .join("; "),
            });
        }
    }
    for (i, v) in &class.fixed {
        p.set_index(*i, *v).map_err(|e| SweepError::Params {
            path: format!("class {}", class.name),
            message: format!("{}: {e}", TABLE[*i].name),
        })?;
    }
    Ok(p)
}

/// Every parameter of `p` that differs from its default, by name.
pub fn non_defaults(p: &ParamStore) -> BTreeMap<String, f64> {
    TABLE
        .iter()
        .zip(p.values())
        .filter(|(d, v)| d.default != **v)
        .map(|(d, v)| (d.name.to_string(), *v))
        .collect()
}

/// The figures of a report that go in a row: every number and yes/no but
/// the wall clock's, the refused-fix fraction and the waypoints reached.
pub fn figures(r: &MissionReport) -> BTreeMap<String, serde_json::Value> {
    let mut out = BTreeMap::new();
    if let Ok(serde_json::Value::Object(m)) = serde_json::to_value(r) {
        for (k, v) in m {
            if WALL_CLOCK_FIELDS.contains(&k.as_str()) {
                continue;
            }
            if v.is_number() || v.is_boolean() || v.is_null() {
                out.insert(k, v);
            }
        }
    }
    let refused = if r.gnss_fixes > 0 {
        serde_json::json!(f64::from(r.gnss_rejected) / f64::from(r.gnss_fixes))
    } else {
        serde_json::Value::Null
    };
    out.insert("gnss_refused_fraction".into(), refused);
    out.insert(
        "waypoints_reached".into(),
        serde_json::json!(r.reached.len()),
    );
    out
}

/// `completed`, or why not.
pub fn outcome(r: &MissionReport, max_time_s: f64) -> String {
    if r.completed {
        return "completed".into();
    }
    if let Some(why) = &r.stopped {
        return format!(
            "stopped: {why} ({} of {} waypoints reached in {:.0} s)",
            r.reached.len(),
            r.waypoints,
            r.sim_time_s
        );
    }
    let limit = if r.sim_time_s >= max_time_s - 1.0 {
        " (the time limit)"
    } else {
        ""
    };
    format!(
        "not completed: {} of {} waypoints reached in {:.0} s{limit}",
        r.reached.len(),
        r.waypoints,
        r.sim_time_s
    )
}

/// Run one world on one mission.
fn run_one(spec: &SweepSpec, seed: u64, bases: &[ParamStore], r: RunRef) -> (Row, f64) {
    let class = &spec.classes[r.class];
    let mission = &spec.missions[r.mission];
    let (ws, values) = world_values(seed, class, r.world);
    let mut p = bases[r.class].clone();
    let mut problem = None;
    for (name, v) in &values {
        if let Some(i) = crate::params::table::find(name) {
            if let Err(e) = p.set_index(i, *v) {
                problem.get_or_insert(format!("{name} = {v}: {e}"));
            }
        }
    }
    let mut row = Row {
        run_id: format!("{}-{}-{}", class.name, r.world, mission.name),
        run_index: r.index,
        class: class.name.clone(),
        world: r.world,
        mission: mission.name.clone(),
        world_seed: ws,
        outcome: String::new(),
        values,
        figures: BTreeMap::new(),
        mission_file: mission.file.display().to_string(),
        fence_file: mission.fence_file.as_ref().map(|f| f.display().to_string()),
        max_time_s: mission.max_time_s,
        params: non_defaults(&p),
    };
    let mut sim_s = 0.0;
    match problem {
        Some(e) => row.outcome = format!("error: {e}"),
        None => {
            match crate::sim::scenario::run_mission_fenced(
                &p,
                mission.items.clone(),
                mission.fence.clone(),
                mission.max_time_s,
            ) {
                Ok(rep) => {
                    row.figures = figures(&rep);
                    row.outcome = outcome(&rep, mission.max_time_s);
                    sim_s = rep.sim_time_s;
                }
                Err(e) => row.outcome = format!("error: {e}"),
            }
        }
    }
    if !row.figures.contains_key("completed") {
        row.figures
            .insert("completed".into(), serde_json::Value::Bool(false));
    }
    (row, sim_s)
}

/// Run the sweep (or the shard of it `opts.shard` names).
pub fn run(spec: &SweepSpec, opts: &SweepOptions) -> Result<SweepResult, SweepError> {
    check_options(opts)?;
    let seed = opts.seed.unwrap_or(spec.seed);
    let bases = spec
        .classes
        .iter()
        .map(|c| class_base(spec, c, opts.params_file.as_ref()))
        .collect::<Result<Vec<_>, _>>()?;
    let all = plan(spec, opts);
    let total_runs = all.len() as u64;
    let mine: Vec<RunRef> = all
        .into_iter()
        .filter(|r| opts.shard.contains(r.index))
        .collect();
    let threads = opts
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| SweepError::Threads(e.to_string()))?;
    let progress = super::progress::Progress::new(mine.len() as u64, opts.progress);
    let started = Instant::now();
    // `collect` keeps the runs' order whatever thread ran each.
    let done: Vec<(Row, f64)> = pool.install(|| {
        mine.par_iter()
            .map(|r| {
                let out = run_one(spec, seed, &bases, *r);
                progress.tick();
                out
            })
            .collect()
    });
    progress.finish();
    let wall = started.elapsed().as_secs_f64();
    let sim_total: f64 = done.iter().map(|(_, s)| s).sum();
    let rows: Vec<Row> = done.into_iter().map(|(r, _)| r).collect();
    Ok(SweepResult {
        timing: Timing {
            threads,
            runs: rows.len(),
            wall_time_s: wall,
            runs_per_s: if wall > 0.0 {
                rows.len() as f64 / wall
            } else {
                0.0
            },
            speedup: if wall > 0.0 { sim_total / wall } else { 0.0 },
        },
        rows,
        total_runs,
    })
}

/// The distribution a randomized parameter of a class has, for the report.
pub fn distribution_of<'a>(class: &'a ClassSpec, name: &str) -> Option<&'a Distribution> {
    class
        .random
        .iter()
        .find(|r| r.name == name)
        .map(|r| &r.dist)
}
