//! The sweep spec: a TOML file naming the missions, the worlds, the seed,
//! the parameters held fixed and the distribution of each randomized one,
//! in one or more receiver classes. Read like the rover file: every
//! problem found is reported with its line and column.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;

use super::dist::{Distribution, Event, EventKind};
use super::summary::Threshold;
use crate::mission::MissionItem;
use crate::params::{file, table, ParamKind, TABLE};

/// Largest spec read (a spec is a few kilobytes).
const MAX_SPEC_BYTES: u64 = 1024 * 1024;
/// Largest mission file read.
const MAX_MISSION_BYTES: u64 = 16 * 1024 * 1024;
/// More worlds per class than this is a typo, not a sweep.
pub const MAX_WORLDS: u64 = 100_000_000;
/// Default limit of simulated time per mission (s), as `sim mission`'s.
pub const DEFAULT_MAX_TIME_S: f64 = 7200.0;
/// The figure the worst runs are ranked by unless the spec names another.
pub const DEFAULT_WORST_BY: &str = "true_max_xtrack_m";

/// One problem, at a line and column of the spec (1-based).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecProblem {
    pub line: usize,
    pub column: usize,
    pub message: String,
}

#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a regular file of at most {MAX_SPEC_BYTES} bytes")]
    NotAFile { path: String },
    #[error("{}", render(.path, .problems))]
    Invalid {
        path: String,
        problems: Vec<SpecProblem>,
    },
}

impl SpecError {
    /// The problems with their places (empty for a file that could not be read).
    pub fn problems(&self) -> &[SpecProblem] {
        match self {
            SpecError::Invalid { problems, .. } => problems,
            _ => &[],
        }
    }
}

fn render(path: &str, problems: &[SpecProblem]) -> String {
    problems
        .iter()
        .map(|p| format!("{path}:{}:{}: {}", p.line, p.column, p.message))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A mission of the sweep, read and checked.
#[derive(Debug, Clone)]
pub struct MissionSpec {
    /// The file's stem: part of each run's id.
    pub name: String,
    /// The file as found (relative to the spec's folder or the current one).
    pub file: PathBuf,
    pub items: Vec<MissionItem>,
    /// The fence list driven with it (`fence = "…"`), and its file.
    pub fence: Vec<MissionItem>,
    pub fence_file: Option<PathBuf>,
    pub max_time_s: f64,
}

/// A randomized parameter: its table index, name and distribution.
#[derive(Debug, Clone)]
pub struct RandomParam {
    pub index: usize,
    pub name: &'static str,
    pub dist: Distribution,
    /// An integer parameter: draws are rounded.
    pub integer: bool,
}

/// One receiver class: its own fixed values, distributions and world count.
#[derive(Debug, Clone)]
pub struct ClassSpec {
    pub name: String,
    pub worlds: u64,
    /// Values set in every world of the class (over the spec's `params` file).
    pub fixed: Vec<(usize, f64)>,
    /// In name order, each drawn from its own stream.
    pub random: Vec<RandomParam>,
    pub events: Vec<Event>,
    pub thresholds: Vec<Threshold>,
}

/// A whole sweep, checked.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    pub name: String,
    pub seed: u64,
    pub missions: Vec<MissionSpec>,
    /// The spec's `params` file, applied over the defaults first.
    pub params_file: Option<PathBuf>,
    pub classes: Vec<ClassSpec>,
    /// Checked over all runs.
    pub thresholds: Vec<Threshold>,
    pub worst_by: String,
    /// Figures drawn against each randomized parameter in the report.
    pub report_figures: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    name: Option<Spanned<String>>,
    seed: Option<Spanned<i64>>,
    worlds: Option<Spanned<i64>>,
    max_time_s: Option<Spanned<f64>>,
    params: Option<Spanned<String>>,
    worst_by: Option<Spanned<String>>,
    report_figures: Option<Vec<Spanned<String>>>,
    #[serde(default)]
    thresholds: Vec<Spanned<String>>,
    #[serde(default)]
    mission: Vec<Spanned<RawMission>>,
    #[serde(default)]
    fixed: BTreeMap<Spanned<String>, Spanned<f64>>,
    #[serde(default)]
    random: BTreeMap<Spanned<String>, Spanned<RawDist>>,
    outage: Option<Spanned<RawEvent>>,
    glitch: Option<Spanned<RawEvent>>,
    #[serde(default)]
    class: Vec<Spanned<RawClass>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMission {
    file: Spanned<String>,
    /// A fence list (QGC WPL 110 layout) loaded for this mission.
    fence: Option<Spanned<String>>,
    max_time_s: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawClass {
    name: Spanned<String>,
    worlds: Option<Spanned<i64>>,
    #[serde(default)]
    thresholds: Vec<Spanned<String>>,
    #[serde(default)]
    fixed: BTreeMap<Spanned<String>, Spanned<f64>>,
    #[serde(default)]
    random: BTreeMap<Spanned<String>, Spanned<RawDist>>,
    outage: Option<Spanned<RawEvent>>,
    glitch: Option<Spanned<RawEvent>>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct RawDist {
    dist: Spanned<String>,
    min: Option<f64>,
    max: Option<f64>,
    mean: Option<f64>,
    sd: Option<f64>,
    values: Option<Vec<f64>>,
    weights: Option<Vec<f64>>,
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct RawEvent {
    probability: Spanned<f64>,
    start_s: Spanned<RawDist>,
    length_s: Spanned<RawDist>,
    size_m: Option<Spanned<RawDist>>,
}

/// Line and column (1-based) of a byte offset.
fn position(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Read and check the spec at `path`; mission and parameter files are
/// found relative to the spec's folder first, then the current one.
pub fn load(path: &Path) -> Result<SweepSpec, SpecError> {
    let name = path.display().to_string();
    let text = read_bounded(path, MAX_SPEC_BYTES).map_err(|e| match e {
        ReadError::Io(source) => SpecError::Io {
            path: name.clone(),
            source,
        },
        ReadError::TooBig => SpecError::NotAFile { path: name.clone() },
    })?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "sweep".into());
    parse(&text, &dir, &stem).map_err(|problems| SpecError::Invalid {
        path: name,
        problems,
    })
}

enum ReadError {
    Io(std::io::Error),
    TooBig,
}

fn read_bounded(path: &Path, max: u64) -> Result<String, ReadError> {
    let meta = std::fs::metadata(path).map_err(ReadError::Io)?;
    if !meta.is_file() || meta.len() > max {
        return Err(ReadError::TooBig);
    }
    std::fs::read_to_string(path).map_err(ReadError::Io)
}

/// A file named in the spec: relative to the spec's folder if it is there,
/// else as given (relative to the current folder).
pub fn resolve(dir: &Path, given: &str) -> PathBuf {
    let p = Path::new(given);
    if p.is_absolute() {
        return p.to_path_buf();
    }
    let beside = dir.join(p);
    if beside.exists() {
        normalize(&beside)
    } else {
        p.to_path_buf()
    }
}

/// `a/b/../c` → `a/c`, lexically (the replay commands print these paths).
fn normalize(p: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            _ => out.push(c),
        }
    }
    if out.is_empty() {
        PathBuf::from(".")
    } else {
        out.iter().collect()
    }
}

struct Problems<'a> {
    text: &'a str,
    list: Vec<SpecProblem>,
}

impl Problems<'_> {
    fn at(&mut self, span: &Range<usize>, message: impl Into<String>) {
        let (line, column) = position(self.text, span.start);
        self.list.push(SpecProblem {
            line,
            column,
            message: message.into(),
        });
    }
}

/// Check a spec's text; `dir` is where its relative paths start, `stem`
/// its default name. Every problem found, each with its place.
pub fn parse(text: &str, dir: &Path, stem: &str) -> Result<SweepSpec, Vec<SpecProblem>> {
    let raw: RawSpec = match toml::from_str(text) {
        Ok(r) => r,
        Err(e) => {
            let (line, column) = e.span().map_or((1, 1), |s| position(text, s.start));
            return Err(vec![SpecProblem {
                line,
                column,
                message: e.message().trim_end().to_string(),
            }]);
        }
    };
    let mut pr = Problems {
        text,
        list: Vec::new(),
    };
    let name = match &raw.name {
        Some(n) => {
            check_name(&mut pr, n, "name");
            n.get_ref().clone()
        }
        None => stem.to_string(),
    };
    let seed = match &raw.seed {
        Some(s) if *s.get_ref() < 0 => {
            pr.at(&s.span(), "seed: must be >= 0");
            0
        }
        Some(s) => *s.get_ref() as u64,
        None => 0,
    };
    let default_worlds = worlds(&mut pr, raw.worlds.as_ref()).unwrap_or(100);
    let default_max_time = match &raw.max_time_s {
        Some(t) => max_time(&mut pr, t),
        None => DEFAULT_MAX_TIME_S,
    };
    let params_file = raw.params.as_ref().and_then(|p| {
        let f = resolve(dir, p.get_ref());
        match read_bounded(&f, MAX_SPEC_BYTES) {
            Ok(t) => {
                for e in file::parse(&t, false).1 {
                    pr.at(&p.span(), format!("params {}: {e}", f.display()));
                }
                Some(f)
            }
            Err(_) => {
                pr.at(&p.span(), format!("params: cannot read {}", f.display()));
                None
            }
        }
    });
    if raw.mission.is_empty() {
        pr.at(
            &(0..0),
            "no [[mission]]: give at least one, e.g. file = \"../missions/square_20m.waypoints\"",
        );
    }
    let mut missions: Vec<MissionSpec> = Vec::new();
    for m in &raw.mission {
        let m = m.get_ref();
        let f = resolve(dir, m.file.get_ref());
        let max_time_s = m
            .max_time_s
            .as_ref()
            .map_or(default_max_time, |t| max_time(&mut pr, t));
        let name = f
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if missions.iter().any(|x| x.name == name) {
            pr.at(
                &m.file.span(),
                format!("mission {name} is listed twice (run ids are named after the file)"),
            );
            continue;
        }
        let items = match read_bounded(&f, MAX_MISSION_BYTES) {
            Err(_) => {
                pr.at(
                    &m.file.span(),
                    format!("mission: cannot read {}", f.display()),
                );
                continue;
            }
            Ok(t) => match crate::mission::wpl::parse(&t) {
                Ok(items) if items.len() >= 2 => items,
                Ok(_) => {
                    pr.at(
                        &m.file.span(),
                        format!("mission {}: no items after home", f.display()),
                    );
                    continue;
                }
                Err(errors) => {
                    for e in errors {
                        pr.at(&m.file.span(), format!("mission {}: {e}", f.display()));
                    }
                    continue;
                }
            },
        };
        let (fence, fence_file) = match &m.fence {
            None => (Vec::new(), None),
            Some(path) => {
                let ff = resolve(dir, path.get_ref());
                let list = match read_bounded(&ff, MAX_MISSION_BYTES) {
                    Err(_) => {
                        pr.at(&path.span(), format!("fence: cannot read {}", ff.display()));
                        continue;
                    }
                    Ok(t) => match crate::mission::wpl::parse_list(&t) {
                        Ok(list) => list,
                        Err(errors) => {
                            for e in errors {
                                pr.at(&path.span(), format!("fence {}: {e}", ff.display()));
                            }
                            continue;
                        }
                    },
                };
                // Checked now, in the mission's frame, as the vehicle checks
                // an upload: a broken fence is the spec's problem, not a
                // thousand failed runs.
                let home = crate::navigation::geo::GeoPoint::new(
                    items[0].lat_deg(),
                    items[0].lon_deg(),
                    0.0,
                );
                let frame = crate::navigation::geo::LocalFrame::new(home);
                if let Err(e) = crate::mission::fence::Fence::from_items(list.clone(), &frame) {
                    pr.at(&path.span(), format!("fence {}: {e}", ff.display()));
                    continue;
                }
                (list, Some(ff))
            }
        };
        missions.push(MissionSpec {
            name,
            file: f,
            items,
            fence,
            fence_file,
            max_time_s,
        });
    }
    let top_fixed = fixed_values(&mut pr, &raw.fixed);
    let top_random = random_params(&mut pr, &raw.random);
    let top_events = events(&mut pr, raw.outage.as_ref(), raw.glitch.as_ref());
    let thresholds = thresholds(&mut pr, &raw.thresholds);
    let mut classes: Vec<ClassSpec> = Vec::new();
    if raw.class.is_empty() {
        classes.push(ClassSpec {
            name: "all".into(),
            worlds: default_worlds,
            fixed: top_fixed.clone(),
            random: top_random.clone(),
            events: top_events.clone(),
            thresholds: Vec::new(),
        });
    }
    for c in &raw.class {
        let c = c.get_ref();
        check_name(&mut pr, &c.name, "class name");
        if classes.iter().any(|x| &x.name == c.name.get_ref()) {
            pr.at(
                &c.name.span(),
                format!("class {} is defined twice", c.name.get_ref()),
            );
        }
        let worlds = worlds(&mut pr, c.worlds.as_ref()).unwrap_or(default_worlds);
        // The class's blocks over the top level's.
        let mut fixed = top_fixed.clone();
        for (i, v) in fixed_values(&mut pr, &c.fixed) {
            fixed.retain(|(j, _)| *j != i);
            fixed.push((i, v));
        }
        let own_random = random_params(&mut pr, &c.random);
        let mut random: Vec<RandomParam> = top_random
            .iter()
            .filter(|r| {
                !own_random.iter().any(|o| o.index == r.index)
                    && !fixed
                        .iter()
                        .any(|(i, _)| *i == r.index && c_fixed_has(c, r.name))
            })
            .cloned()
            .collect();
        random.extend(own_random);
        random.sort_by(|a, b| a.name.cmp(b.name));
        let mut evs = top_events.clone();
        for e in events(&mut pr, c.outage.as_ref(), c.glitch.as_ref()) {
            evs.retain(|x| x.kind != e.kind);
            evs.push(e);
        }
        evs.sort_by_key(|e| e.kind.name());
        // A parameter an event sets is not also drawn or fixed by hand.
        for e in &evs {
            let (a, b, s) = e.kind.params();
            for p in [Some(a), Some(b), s].into_iter().flatten() {
                if random.iter().any(|r| r.name == p) {
                    pr.at(
                        &c.name.span(),
                        format!(
                            "class {}: {p} is set by the {} block and also randomized",
                            c.name.get_ref(),
                            e.kind.name()
                        ),
                    );
                }
            }
        }
        classes.push(ClassSpec {
            name: c.name.get_ref().clone(),
            worlds,
            fixed,
            random,
            events: evs,
            thresholds: thresholds_of(&mut pr, &c.thresholds),
        });
    }
    let worst_by = raw
        .worst_by
        .as_ref()
        .map_or_else(|| DEFAULT_WORST_BY.to_string(), |w| w.get_ref().clone());
    let report_figures = raw.report_figures.as_ref().map_or_else(
        || {
            [
                "true_max_xtrack_m",
                "true_rms_xtrack_m",
                "true_max_wp_miss_m",
                "est_err_max_m",
                "gnss_refused_fraction",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect()
        },
        |v| v.iter().map(|s| s.get_ref().clone()).collect(),
    );
    // In the order of the file (the tables are read in name order).
    pr.list.sort_by_key(|p| (p.line, p.column));
    if pr.list.is_empty() {
        Ok(SweepSpec {
            name,
            seed,
            missions,
            params_file,
            classes,
            thresholds,
            worst_by,
            report_figures,
        })
    } else {
        Err(pr.list)
    }
}

fn c_fixed_has(c: &RawClass, name: &str) -> bool {
    c.fixed.keys().any(|k| k.get_ref() == name)
}

fn check_name(pr: &mut Problems, n: &Spanned<String>, what: &str) {
    let s = n.get_ref();
    if s.is_empty()
        || !s
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.')
    {
        pr.at(
            &n.span(),
            format!("{what}: letters, digits, '_', '-' and '.' only (it names runs and files)"),
        );
    }
}

fn worlds(pr: &mut Problems, w: Option<&Spanned<i64>>) -> Option<u64> {
    let w = w?;
    let n = *w.get_ref();
    if n < 1 || n as u64 > MAX_WORLDS {
        pr.at(&w.span(), format!("worlds: must be 1 … {MAX_WORLDS}"));
        None
    } else {
        Some(n as u64)
    }
}

fn max_time(pr: &mut Problems, t: &Spanned<f64>) -> f64 {
    let v = *t.get_ref();
    if !(v > 0.0 && v <= 1.0e6) {
        pr.at(&t.span(), "max_time_s: must be in (0, 1e6] s");
        DEFAULT_MAX_TIME_S
    } else {
        v
    }
}

/// A parameter named in the spec: its index, refused when unknown or read-only.
fn param(pr: &mut Problems, key: &Spanned<String>) -> Option<usize> {
    match table::find(key.get_ref()) {
        None => {
            pr.at(&key.span(), format!("unknown parameter {}", key.get_ref()));
            None
        }
        Some(i) if TABLE[i].read_only => {
            pr.at(&key.span(), format!("{} is read-only", key.get_ref()));
            None
        }
        Some(i) => Some(i),
    }
}

fn fixed_values(
    pr: &mut Problems,
    m: &BTreeMap<Spanned<String>, Spanned<f64>>,
) -> Vec<(usize, f64)> {
    let mut out = Vec::new();
    for (k, v) in m {
        let Some(i) = param(pr, k) else { continue };
        match file::validate(i, *v.get_ref()) {
            Ok(x) => out.push((i, x)),
            Err(e) => pr.at(&v.span(), format!("{}: {e}", k.get_ref())),
        }
    }
    out
}

/// A distribution from its table; `range` is what its draws must stay in.
fn distribution(
    pr: &mut Problems,
    d: &Spanned<RawDist>,
    what: &str,
    range: (f64, f64),
    integer: bool,
) -> Option<Distribution> {
    let r = d.get_ref();
    let span = d.span();
    let need = |pr: &mut Problems, x: Option<f64>, field: &str| {
        if x.is_none() {
            pr.at(
                &span,
                format!("{what}: {} needs `{field}`", r.dist.get_ref()),
            );
        }
        x
    };
    let unused = |pr: &mut Problems, fields: &[(&str, bool)]| {
        for (f, present) in fields {
            if *present {
                pr.at(
                    &span,
                    format!("{what}: {} takes no `{f}`", r.dist.get_ref()),
                );
            }
        }
    };
    let dist = match r.dist.get_ref().as_str() {
        "uniform" | "log-uniform" => {
            unused(
                pr,
                &[
                    ("mean", r.mean.is_some()),
                    ("sd", r.sd.is_some()),
                    ("values", r.values.is_some()),
                    ("weights", r.weights.is_some()),
                ],
            );
            let (min, max) = (need(pr, r.min, "min")?, need(pr, r.max, "max")?);
            if r.dist.get_ref() == "uniform" {
                Distribution::Uniform { min, max }
            } else {
                Distribution::LogUniform { min, max }
            }
        }
        "normal" => {
            unused(
                pr,
                &[
                    ("values", r.values.is_some()),
                    ("weights", r.weights.is_some()),
                ],
            );
            let mean = need(pr, r.mean, "mean")?;
            let sd = need(pr, r.sd, "sd")?;
            // Bounds default to the parameter's range: a draw never leaves it.
            Distribution::Normal {
                mean,
                sd,
                min: r.min.unwrap_or(range.0),
                max: r.max.unwrap_or(range.1),
            }
        }
        "choice" => {
            unused(
                pr,
                &[
                    ("min", r.min.is_some()),
                    ("max", r.max.is_some()),
                    ("mean", r.mean.is_some()),
                    ("sd", r.sd.is_some()),
                ],
            );
            let Some(values) = r.values.clone() else {
                pr.at(&span, format!("{what}: choice needs `values`"));
                return None;
            };
            let weights = r.weights.clone().unwrap_or_else(|| vec![1.0; values.len()]);
            if integer && values.iter().any(|v| v.fract() != 0.0) {
                pr.at(
                    &span,
                    format!("{what}: an integer parameter takes whole values"),
                );
                return None;
            }
            Distribution::Choice { values, weights }
        }
        other => {
            pr.at(
                &r.dist.span(),
                format!(
                    "{what}: unknown distribution {other:?} (uniform, normal, log-uniform, choice)"
                ),
            );
            return None;
        }
    };
    if let Err(e) = dist.check() {
        pr.at(&span, format!("{what}: {e}"));
        return None;
    }
    let (lo, hi) = dist.support();
    if lo < range.0 || hi > range.1 {
        pr.at(
            &span,
            format!(
                "{what}: draws from {lo} to {hi} leave the allowed range [{}, {}]",
                range.0, range.1
            ),
        );
        return None;
    }
    Some(dist)
}

fn random_params(
    pr: &mut Problems,
    m: &BTreeMap<Spanned<String>, Spanned<RawDist>>,
) -> Vec<RandomParam> {
    let mut out = Vec::new();
    for (k, d) in m {
        let Some(i) = param(pr, k) else { continue };
        let def = &TABLE[i];
        let integer = def.kind == ParamKind::Int;
        if let Some(dist) = distribution(pr, d, def.name, (def.min, def.max), integer) {
            out.push(RandomParam {
                index: i,
                name: def.name,
                dist,
                integer,
            });
        }
    }
    out
}

fn events(
    pr: &mut Problems,
    outage: Option<&Spanned<RawEvent>>,
    glitch: Option<&Spanned<RawEvent>>,
) -> Vec<Event> {
    let mut out = Vec::new();
    for (kind, raw) in [(EventKind::Outage, outage), (EventKind::Glitch, glitch)] {
        let Some(raw) = raw else { continue };
        let r = raw.get_ref();
        let (p_start, p_len, p_size) = kind.params();
        let range = |name: &str| {
            let d = &TABLE[table::find(name).unwrap_or(0)];
            (d.min, d.max)
        };
        let p = *r.probability.get_ref();
        if !(0.0..=1.0).contains(&p) {
            pr.at(
                &r.probability.span(),
                format!("{}: probability must be in [0, 1]", kind.name()),
            );
        }
        let start = distribution(
            pr,
            &r.start_s,
            &format!("{}.start_s", kind.name()),
            range(p_start),
            false,
        );
        if let Some(s) = &start {
            if !(s.support().0 > 0.0) {
                pr.at(
                    &r.start_s.span(),
                    format!(
                        "{}.start_s: must start after 0 s ({p_start} = 0 means none)",
                        kind.name()
                    ),
                );
            }
        }
        let length = distribution(
            pr,
            &r.length_s,
            &format!("{}.length_s", kind.name()),
            range(p_len),
            false,
        );
        let size = match (p_size, &r.size_m) {
            (Some(ps), Some(d)) => {
                distribution(pr, d, &format!("{}.size_m", kind.name()), range(ps), false)
            }
            (Some(_), None) => {
                pr.at(&raw.span(), "glitch: needs size_m");
                None
            }
            (None, Some(d)) => {
                pr.at(&d.span(), "outage: takes no size_m");
                None
            }
            (None, None) => None,
        };
        if let (Some(start_s), Some(length_s)) = (start, length) {
            if p_size.is_none() || size.is_some() {
                out.push(Event {
                    kind,
                    probability: p,
                    start_s,
                    length_s,
                    size_m: size,
                });
            }
        }
    }
    out
}

fn thresholds(pr: &mut Problems, list: &[Spanned<String>]) -> Vec<Threshold> {
    thresholds_of(pr, list)
}

fn thresholds_of(pr: &mut Problems, list: &[Spanned<String>]) -> Vec<Threshold> {
    let mut out = Vec::new();
    for t in list {
        match t.get_ref().parse::<Threshold>() {
            Ok(x) => out.push(x),
            Err(e) => pr.at(&t.span(), format!("threshold {:?}: {e}", t.get_ref())),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const MISSION: &str = "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.363261\t149.165230\t584.000000\t1\n1\t0\t3\t16\t0\t0\t0\t0\t-35.363081\t149.165230\t0.000000\t1\n";

    fn dir_with_mission() -> tempfile::TempDir {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("m.waypoints"), MISSION).unwrap();
        d
    }

    fn problems(text: &str) -> Vec<SpecProblem> {
        let d = dir_with_mission();
        parse(text, d.path(), "t").err().unwrap_or_default()
    }

    #[test]
    fn a_full_spec_reads() {
        let d = dir_with_mission();
        let s = parse(
            r#"
seed = 5
worlds = 3
thresholds = ["completed.rate >= 1.0"]
[[mission]]
file = "m.waypoints"
max_time_s = 100
[fixed]
EK3_ENABLE = 1
[random]
SIM_DC_GAIN = { dist = "uniform", min = 0.21, max = 0.39 }
SIM_GPS_HZ = { dist = "choice", values = [5, 10], weights = [1, 3] }
[outage]
probability = 0.4
start_s = { dist = "uniform", min = 5, max = 30 }
length_s = { dist = "uniform", min = 5, max = 30 }
[[class]]
name = "rtk"
[class.random]
SIM_GPS_NOISE = { dist = "log-uniform", min = 0.01, max = 0.04 }
[[class]]
name = "gnss"
worlds = 7
[class.fixed]
SIM_GPS_TYPE = 3
SIM_GPS_HZ = 1
"#,
            d.path(),
            "t",
        )
        .unwrap();
        assert_eq!(s.seed, 5);
        assert_eq!(s.missions[0].name, "m");
        assert_eq!(s.missions[0].max_time_s, 100.0);
        assert_eq!(s.classes.len(), 2);
        let rtk = &s.classes[0];
        assert_eq!(rtk.worlds, 3);
        let names: Vec<&str> = rtk.random.iter().map(|r| r.name).collect();
        assert_eq!(names, ["SIM_DC_GAIN", "SIM_GPS_HZ", "SIM_GPS_NOISE"]);
        assert_eq!(rtk.events.len(), 1);
        let gnss = &s.classes[1];
        assert_eq!(gnss.worlds, 7);
        // Fixed in the class wins over the top level's distribution.
        let names: Vec<&str> = gnss.random.iter().map(|r| r.name).collect();
        assert_eq!(names, ["SIM_DC_GAIN"]);
        assert_eq!(s.thresholds.len(), 1);
    }

    #[test]
    fn errors_have_line_and_column() {
        // A syntax error.
        let p = problems("seed = 1\n[[mission]\n");
        assert_eq!((p[0].line, p[0].column), (2, 10), "{p:?}");
        // An unknown key.
        let p = problems("[[mission]]\nfile = \"m.waypoints\"\nwordls = 3\n");
        assert_eq!(p[0].line, 3, "{p:?}");
        // Semantic problems, all of them, each at its place.
        let p = problems(
            "[[mission]]\nfile = \"m.waypoints\"\n[random]\nSIM_NOPE = { dist = \"uniform\", min = 0, max = 1 }\nSIM_SLIP = { dist = \"uniform\", min = 0.1, max = 0.9 }\nSIM_DELAY = { dist = \"gauss\", min = 0, max = 1 }\n",
        );
        // In the order of the file.
        assert_eq!(p.len(), 3, "{p:?}");
        assert_eq!((p[0].line, p[0].column), (4, 1), "{p:?}");
        assert!(p[0].message.contains("unknown parameter SIM_NOPE"));
        assert_eq!((p[1].line, p[1].column), (5, 12), "{p:?}");
        assert!(p[1].message.contains("leave the allowed range"), "{p:?}");
        assert_eq!((p[2].line, p[2].column), (6, 22), "{p:?}");
        assert!(p[2].message.contains("unknown distribution \"gauss\""));
    }

    #[test]
    fn missing_and_bad_pieces_are_named() {
        let p = problems("seed = 1\n");
        assert!(p[0].message.contains("no [[mission]]"));
        let p = problems("[[mission]]\nfile = \"nowhere.waypoints\"\n");
        assert_eq!((p[0].line, p[0].column), (2, 8));
        let p = problems(
            "thresholds = [\"completed.mean >> 1\"]\n[[mission]]\nfile = \"m.waypoints\"\n",
        );
        assert_eq!((p[0].line, p[0].column), (1, 15), "{p:?}");
        let p = problems(
            "[[mission]]\nfile = \"m.waypoints\"\n[glitch]\nprobability = 0.3\nstart_s = { dist = \"uniform\", min = 0, max = 9 }\nlength_s = { dist = \"uniform\", min = 1, max = 4 }\n",
        );
        let msgs: Vec<&str> = p.iter().map(|x| x.message.as_str()).collect();
        assert!(msgs.iter().any(|m| m.contains("needs size_m")), "{msgs:?}");
        assert!(
            msgs.iter().any(|m| m.contains("must start after 0 s")),
            "{msgs:?}"
        );
    }
}
