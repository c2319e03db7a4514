//! Headless scenarios at the edge: the deterministic runs of
//! `sim::scenario`, the mission ones timed on the wall clock.

pub use crate::sim::scenario::*;

use crate::mission::MissionItem;
use crate::params::ParamStore;

/// [`crate::sim::scenario::run_mission`], with the wall time it took and
/// the speed-up over real time.
pub fn run_mission(
    params: &ParamStore,
    items: Vec<MissionItem>,
    max_sim_s: f64,
) -> Result<MissionReport, ScenarioError> {
    run_mission_fenced(params, items, Vec::new(), max_sim_s)
}

/// [`crate::sim::scenario::run_mission_fenced`], timed as [`run_mission`].
pub fn run_mission_fenced(
    params: &ParamStore,
    items: Vec<MissionItem>,
    fence: Vec<MissionItem>,
    max_sim_s: f64,
) -> Result<MissionReport, ScenarioError> {
    let started = std::time::Instant::now();
    let mut r = crate::sim::scenario::run_mission_fenced(params, items, fence, max_sim_s)?;
    r.wall_time_s = started.elapsed().as_secs_f64();
    r.speedup = if r.wall_time_s > 0.0 {
        r.sim_time_s / r.wall_time_s
    } else {
        f64::INFINITY
    };
    Ok(r)
}
