//! What a sweep's rows add up to: percentiles of every figure overall, per
//! mission and per class, the worst runs with the command that replays
//! each, and the spec's thresholds, checked.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use super::rows::Row;

/// A statistic a threshold can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stat {
    P50,
    P95,
    P99,
    Max,
    Min,
    Mean,
    /// The share of runs where a yes/no figure is yes (or a number non-zero).
    Rate,
}

impl Stat {
    fn parse(s: &str) -> Option<Stat> {
        Some(match s {
            "p50" => Stat::P50,
            "p95" => Stat::P95,
            "p99" => Stat::P99,
            "max" => Stat::Max,
            "min" => Stat::Min,
            "mean" => Stat::Mean,
            "rate" => Stat::Rate,
            _ => return None,
        })
    }

    fn name(self) -> &'static str {
        match self {
            Stat::P50 => "p50",
            Stat::P95 => "p95",
            Stat::P99 => "p99",
            Stat::Max => "max",
            Stat::Min => "min",
            Stat::Mean => "mean",
            Stat::Rate => "rate",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Cmp {
    #[serde(rename = "<=")]
    Le,
    #[serde(rename = "<")]
    Lt,
    #[serde(rename = ">=")]
    Ge,
    #[serde(rename = ">")]
    Gt,
}

impl Cmp {
    fn holds(self, a: f64, b: f64) -> bool {
        match self {
            Cmp::Le => a <= b,
            Cmp::Lt => a < b,
            Cmp::Ge => a >= b,
            Cmp::Gt => a > b,
        }
    }

    fn symbol(self) -> &'static str {
        match self {
            Cmp::Le => "<=",
            Cmp::Lt => "<",
            Cmp::Ge => ">=",
            Cmp::Gt => ">",
        }
    }
}

/// `figure.stat OP value`, e.g. `true_max_xtrack_m.p95 <= 0.25`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Threshold {
    pub figure: String,
    pub stat: Stat,
    pub cmp: Cmp,
    pub value: f64,
}

impl std::fmt::Display for Threshold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}.{} {} {}",
            self.figure,
            self.stat.name(),
            self.cmp.symbol(),
            self.value
        )
    }
}

impl std::str::FromStr for Threshold {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split_whitespace().collect();
        let [lhs, op, rhs] = parts[..] else {
            return Err(
                "write it as `figure.stat OP value`, e.g. `true_max_xtrack_m.p95 <= 0.25`".into(),
            );
        };
        let (figure, stat) = lhs
            .rsplit_once('.')
            .ok_or("the left side is `figure.stat`")?;
        let stat = Stat::parse(stat).ok_or_else(|| {
            format!("unknown statistic {stat:?} (p50, p95, p99, max, min, mean, rate)")
        })?;
        if figure.is_empty() {
            return Err("no figure named".into());
        }
        let cmp = match op {
            "<=" => Cmp::Le,
            "<" => Cmp::Lt,
            ">=" => Cmp::Ge,
            ">" => Cmp::Gt,
            _ => return Err(format!("unknown comparison {op:?} (<=, <, >=, >)")),
        };
        let value: f64 = rhs
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("{rhs:?} is not a number"))?;
        Ok(Threshold {
            figure: figure.to_string(),
            stat,
            cmp,
            value,
        })
    }
}

/// One figure's statistics over a group of runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FigureStats {
    /// Runs that have the figure (a failed run has none).
    pub n: usize,
    pub mean: f64,
    pub min: f64,
    pub p50: f64,
    pub p95: f64,
    pub p99: f64,
    pub max: f64,
    /// Share of runs where it is yes / non-zero.
    pub rate: f64,
}

impl FigureStats {
    fn of(mut xs: Vec<f64>) -> Option<FigureStats> {
        if xs.is_empty() {
            return None;
        }
        xs.sort_by(f64::total_cmp);
        let n = xs.len();
        // Nearest rank: the smallest value with at least p % of the runs at or below it.
        let q = |p: f64| xs[((p / 100.0 * n as f64).ceil() as usize).clamp(1, n) - 1];
        Some(FigureStats {
            n,
            mean: xs.iter().sum::<f64>() / n as f64,
            min: xs[0],
            p50: q(50.0),
            p95: q(95.0),
            p99: q(99.0),
            max: xs[n - 1],
            rate: xs.iter().filter(|x| **x != 0.0).count() as f64 / n as f64,
        })
    }

    pub fn get(&self, s: Stat) -> f64 {
        match s {
            Stat::P50 => self.p50,
            Stat::P95 => self.p95,
            Stat::P99 => self.p99,
            Stat::Max => self.max,
            Stat::Min => self.min,
            Stat::Mean => self.mean,
            Stat::Rate => self.rate,
        }
    }
}

/// The statistics of every figure over one group of runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Group {
    /// `all`, `mission` or `class`.
    pub scope: String,
    pub name: String,
    pub runs: usize,
    pub figures: BTreeMap<String, FigureStats>,
}

/// A worst run and how to see it again.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorstRun {
    pub run_id: String,
    pub outcome: String,
    /// The ranking figure's value (none for a run that failed to start).
    pub value: Option<f64>,
    pub replay: String,
}

/// A threshold checked on a group.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThresholdResult {
    pub threshold: String,
    /// `all` or `class NAME`.
    pub scope: String,
    /// The statistic's value; none when no run has the figure.
    pub value: Option<f64>,
    pub passed: bool,
}

/// Everything but the wall clock: equal for a sweep run whole or in shards.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub runs: usize,
    pub groups: Vec<Group>,
    pub worst_by: String,
    pub worst: Vec<WorstRun>,
    pub thresholds: Vec<ThresholdResult>,
}

impl Summary {
    pub fn failed_thresholds(&self) -> usize {
        self.thresholds.iter().filter(|t| !t.passed).count()
    }
}

/// How many worst runs the summary lists.
pub const WORST_RUNS: usize = 10;

fn group(scope: &str, name: &str, rows: &[&Row]) -> Group {
    let mut values: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for r in rows {
        for (k, v) in &r.figures {
            if let Some(x) = figure_value(v) {
                values.entry(k.clone()).or_default().push(x);
            }
        }
    }
    Group {
        scope: scope.into(),
        name: name.into(),
        runs: rows.len(),
        figures: values
            .into_iter()
            .filter_map(|(k, xs)| FigureStats::of(xs).map(|s| (k, s)))
            .collect(),
    }
}

/// A figure as a number: yes/no as 1/0; null (a NaN) as none.
pub fn figure_value(v: &serde_json::Value) -> Option<f64> {
    match v {
        serde_json::Value::Bool(b) => Some(if *b { 1.0 } else { 0.0 }),
        serde_json::Value::Number(n) => n.as_f64(),
        _ => None,
    }
}

/// The summary of `rows` (in run order). `class_thresholds` are each
/// class's own; `replay_file` is the rows' file named in the commands.
pub fn summarize(
    rows: &[Row],
    thresholds: &[super::summary::Threshold],
    class_thresholds: &[(String, Vec<Threshold>)],
    worst_by: &str,
    replay_file: &str,
) -> Summary {
    let all: Vec<&Row> = rows.iter().collect();
    let mut groups = vec![group("all", "all", &all)];
    let mut missions: Vec<&str> = Vec::new();
    let mut classes: Vec<&str> = Vec::new();
    for r in rows {
        if !missions.contains(&r.mission.as_str()) {
            missions.push(&r.mission);
        }
        if !classes.contains(&r.class.as_str()) {
            classes.push(&r.class);
        }
    }
    for m in &missions {
        let rs: Vec<&Row> = rows.iter().filter(|r| r.mission == *m).collect();
        groups.push(group("mission", m, &rs));
    }
    for c in &classes {
        let rs: Vec<&Row> = rows.iter().filter(|r| r.class == *c).collect();
        groups.push(group("class", c, &rs));
    }
    // Worst first: runs that did not complete, then by the figure, larger
    // worse (smaller with a leading `-`, as for a room kept); ties in run
    // order.
    let (figure, sign) = match worst_by.strip_prefix('-') {
        Some(name) => (name, -1.0),
        None => (worst_by, 1.0),
    };
    let mut ranked: Vec<&Row> = rows.iter().collect();
    let key = |r: &Row| {
        (
            !r.completed(),
            r.figures
                .get(figure)
                .and_then(figure_value)
                .map_or(f64::INFINITY, |v| sign * v),
        )
    };
    ranked.sort_by(|a, b| {
        let (ca, va) = key(a);
        let (cb, vb) = key(b);
        cb.cmp(&ca)
            .then(vb.total_cmp(&va))
            .then(a.run_index.cmp(&b.run_index))
    });
    let worst = ranked
        .iter()
        .take(WORST_RUNS)
        .map(|r| WorstRun {
            run_id: r.run_id.clone(),
            outcome: r.outcome.clone(),
            value: r.figures.get(figure).and_then(figure_value),
            replay: format!("trikepilot sweep replay {replay_file} {}", r.run_id),
        })
        .collect();
    let mut checked = Vec::new();
    let check = |g: &Group, t: &Threshold, scope: String| {
        let value = g.figures.get(&t.figure).map(|s| s.get(t.stat));
        ThresholdResult {
            threshold: t.to_string(),
            scope,
            value,
            passed: value.is_some_and(|v| t.cmp.holds(v, t.value)),
        }
    };
    for t in thresholds {
        checked.push(check(&groups[0], t, "all".into()));
    }
    for (c, ts) in class_thresholds {
        let g = groups
            .iter()
            .find(|g| g.scope == "class" && &g.name == c)
            .cloned()
            .unwrap_or_else(|| group("class", c, &[]));
        for t in ts {
            checked.push(check(&g, t, format!("class {c}")));
        }
    }
    Summary {
        runs: rows.len(),
        groups,
        worst_by: worst_by.to_string(),
        worst,
        thresholds: checked,
    }
}

/// The figures a terminal table shows for each mission and class (all of
/// them are in the JSON and the report).
fn headline(figures: &[String], g: &Group) -> Vec<String> {
    let mut out: Vec<String> = vec!["completed".into()];
    out.extend(
        figures
            .iter()
            .filter(|f| g.figures.contains_key(*f))
            .cloned(),
    );
    out.dedup();
    out
}

fn table_rows(out: &mut String, g: &Group, names: &[String]) {
    let _ = writeln!(
        out,
        "  {:<28} {:>6} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "figure", "runs", "p50", "p95", "p99", "max", "rate"
    );
    for name in names {
        if let Some(s) = g.figures.get(name) {
            let _ = writeln!(
                out,
                "  {:<28} {:>6} {:>10.4} {:>10.4} {:>10.4} {:>10.4} {:>10.3}",
                name, s.n, s.p50, s.p95, s.p99, s.max, s.rate
            );
        }
    }
}

/// The summary as text for a terminal.
pub fn to_text(s: &Summary, headline_figures: &[String]) -> String {
    let mut out = String::new();
    for g in &s.groups {
        let _ = writeln!(
            out,
            "{} ({} runs):",
            if g.scope == "all" {
                "all runs".to_string()
            } else {
                format!("{} {}", g.scope, g.name)
            },
            g.runs
        );
        let names: Vec<String> = if g.scope == "all" {
            g.figures.keys().cloned().collect()
        } else {
            headline(headline_figures, g)
        };
        table_rows(&mut out, g, &names);
    }
    let _ = writeln!(
        out,
        "worst runs (by {}, runs that did not complete first):",
        s.worst_by
    );
    for w in &s.worst {
        let _ = writeln!(
            out,
            "  {}  {} = {}  {}\n      {}",
            w.run_id,
            s.worst_by,
            w.value.map_or("-".into(), |v| format!("{v:.4}")),
            w.outcome,
            w.replay
        );
    }
    if !s.thresholds.is_empty() {
        let _ = writeln!(out, "thresholds:");
        for t in &s.thresholds {
            let _ = writeln!(
                out,
                "  {} {} ({}): {}",
                if t.passed { "PASS" } else { "FAIL" },
                t.threshold,
                t.scope,
                t.value
                    .map_or("no run has this figure".into(), |v| format!("{v:.4}"))
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_by_nearest_rank() {
        let s = FigureStats::of((1..=100).map(f64::from).collect()).unwrap();
        assert_eq!(
            (s.p50, s.p95, s.p99, s.max, s.min),
            (50.0, 95.0, 99.0, 100.0, 1.0)
        );
        assert_eq!(s.mean, 50.5);
        let s = FigureStats::of(vec![3.0, 1.0, 2.0]).unwrap();
        assert_eq!((s.p50, s.p95, s.p99), (2.0, 3.0, 3.0));
        let s = FigureStats::of(vec![0.0, 1.0, 1.0, 0.0]).unwrap();
        assert_eq!(s.rate, 0.5);
        assert!(FigureStats::of(vec![]).is_none());
    }

    #[test]
    fn thresholds_parse_and_print() {
        let t: Threshold = "true_max_xtrack_m.p95 <= 0.25".parse().unwrap();
        assert_eq!(t.figure, "true_max_xtrack_m");
        assert_eq!(t.stat, Stat::P95);
        assert_eq!(t.cmp, Cmp::Le);
        assert_eq!(t.value, 0.25);
        assert_eq!(t.to_string(), "true_max_xtrack_m.p95 <= 0.25");
        assert!("completed.rate >= 1.0".parse::<Threshold>().is_ok());
        assert!("completed.rate => 1.0".parse::<Threshold>().is_err());
        assert!("completed.p42 >= 1.0".parse::<Threshold>().is_err());
        assert!("completed.rate >= x".parse::<Threshold>().is_err());
        assert!("completed >= 1".parse::<Threshold>().is_err());
    }

    #[test]
    fn worst_runs_rank_a_leading_minus_smaller_first() {
        let row = |i: u64, room: f64| crate::sweep::rows::Row {
            run_id: format!("c-{i}-m"),
            run_index: i,
            class: "c".into(),
            world: i,
            mission: "m".into(),
            world_seed: i,
            outcome: "completed".into(),
            values: Default::default(),
            figures: [
                ("completed".to_string(), serde_json::json!(true)),
                ("room_m".to_string(), serde_json::json!(room)),
            ]
            .into_iter()
            .collect(),
            mission_file: "m.waypoints".into(),
            fence_file: None,
            max_time_s: 10.0,
            params: Default::default(),
        };
        let rows = vec![row(0, 3.0), row(1, 1.5), row(2, 2.0)];
        let ids = |by: &str| {
            summarize(&rows, &[], &[], by, "r.jsonl")
                .worst
                .iter()
                .map(|w| w.run_id.clone())
                .collect::<Vec<_>>()
        };
        assert_eq!(ids("-room_m"), ["c-1-m", "c-2-m", "c-0-m"]);
        assert_eq!(ids("room_m"), ["c-0-m", "c-2-m", "c-1-m"]);
        assert_eq!(
            summarize(&rows, &[], &[], "-room_m", "r").worst[0].value,
            Some(1.5)
        );
    }
}
