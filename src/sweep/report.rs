//! `--report DIR`: one `index.html` (the summary, the thresholds, the worst
//! runs with their replay commands) beside `summary.json` and the SVG plots
//! it shows (a CDF per figure, each headline figure against each randomized
//! parameter), all in DIR and nothing fetched from anywhere else.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;

use super::rows::Row;
use super::summary::figure_value;
use super::{Outcome, SweepError};

/// Most points a scatter draws; beyond it every k-th run (in run order).
const MAX_SCATTER_POINTS: usize = 5000;

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A name safe in a file name.
fn file_part(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// An axis: linear, or logarithmic for a heavy tail (a figure whose largest
/// value is more than 100 times its smallest positive one), where the
/// plot is of log10 of the value (zeros at the smallest positive value)
/// and the labels show the value itself.
#[derive(Debug, Clone, Copy)]
struct Axis {
    log_floor: Option<f64>,
}

impl Axis {
    fn for_values(xs: impl Iterator<Item = f64> + Clone) -> Axis {
        let finite = xs.filter(|x| x.is_finite());
        let min_pos = finite
            .clone()
            .filter(|x| *x > 0.0)
            .fold(f64::INFINITY, f64::min);
        let max = finite.clone().fold(f64::NEG_INFINITY, f64::max);
        let non_negative = finite.clone().all(|x| x >= 0.0);
        let log = non_negative && min_pos.is_finite() && max / min_pos > 100.0;
        Axis {
            log_floor: log.then_some(min_pos),
        }
    }

    fn map(self, x: f64) -> f64 {
        match self.log_floor {
            Some(f) => x.max(f).log10(),
            None => x,
        }
    }

    fn label(self, v: f64) -> String {
        let x = match self.log_floor {
            Some(_) => 10f64.powf(v),
            None => v,
        };
        let s = format!("{x:.3}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s.is_empty() || s == "-" {
            format!("{x:.1e}")
        } else {
            s.to_string()
        }
    }

    fn note(self) -> &'static str {
        if self.log_floor.is_some() {
            " (log scale)"
        } else {
            ""
        }
    }
}

fn range(xs: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in xs.filter(|x| x.is_finite()) {
        lo = lo.min(x);
        hi = hi.max(x);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9 + lo.abs() * 1e-6);
    (lo - pad, hi + pad)
}

/// The empirical CDF of one figure, one line per class.
fn cdf_svg(path: &Path, figure: &str, series: &[(String, Vec<f64>)]) -> Result<(), String> {
    let root = SVGBackend::new(path, (520, 340)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let axis = Axis::for_values(series.iter().flat_map(|(_, xs)| xs.iter().copied()));
    let (lo, hi) = range(
        series
            .iter()
            .flat_map(|(_, xs)| xs.iter().map(|x| axis.map(*x))),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{figure}{}", axis.note()), ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(lo..hi, 0.0..1.0)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_label_formatter(&|v| axis.label(*v))
        .y_desc("share of runs ≤ x")
        .draw()
        .map_err(|e| e.to_string())?;
    for (k, (name, xs)) in series.iter().enumerate() {
        let mut s: Vec<f64> = xs
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .map(|x| axis.map(x))
            .collect();
        s.sort_by(f64::total_cmp);
        let n = s.len().max(1) as f64;
        let mut pts = Vec::with_capacity(2 * s.len() + 1);
        pts.push((lo, 0.0));
        for (i, x) in s.iter().enumerate() {
            pts.push((*x, i as f64 / n));
            pts.push((*x, (i + 1) as f64 / n));
        }
        let colour = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(pts, colour.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// One figure against one randomized parameter, a dot per run, a colour per class.
fn scatter_svg(
    path: &Path,
    figure: &str,
    param: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Result<(), String> {
    let root = SVGBackend::new(path, (420, 300)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (xlo, xhi) = range(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)));
    let axis = Axis::for_values(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)));
    let (ylo, yhi) = range(
        series
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| axis.map(q.1))),
    );
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{figure}{} vs {param}", axis.note()),
            ("sans-serif", 14),
        )
        .margin(8)
        .x_label_area_size(28)
        .y_label_area_size(44)
        .build_cartesian_2d(xlo..xhi, ylo..yhi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .y_label_formatter(&|v| axis.label(*v))
        .draw()
        .map_err(|e| e.to_string())?;
    for (k, (name, pts)) in series.iter().enumerate() {
        let step = (pts.len() / MAX_SCATTER_POINTS).max(1);
        let colour = Palette99::pick(k).to_rgba();
        chart
            .draw_series(
                pts.iter()
                    .step_by(step)
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .map(|(x, y)| Circle::new((*x, axis.map(*y)), 2, colour.mix(0.6).filled())),
            )
            .map_err(|e| e.to_string())?
            .label(name.clone())
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, colour.filled()));
    }
    if series.len() > 1 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

fn classes(rows: &[Row]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows {
        if !out.contains(&r.class) {
            out.push(r.class.clone());
        }
    }
    out
}

/// Write `index.html`, `summary.json` and `plots/*.svg` in `dir`.
pub fn write_report(dir: &Path, outcome: &Outcome, rows: &[Row]) -> Result<(), SweepError> {
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |source| SweepError::Io { path, source }
    };
    let plots = dir.join("plots");
    std::fs::create_dir_all(&plots).map_err(io(&plots))?;
    let json =
        serde_json::to_string_pretty(outcome).map_err(|e| SweepError::Report(e.to_string()))?;
    std::fs::write(dir.join("summary.json"), json + "\n").map_err(io(&dir.join("summary.json")))?;
    let cls = classes(rows);
    // Numeric figures (yes/no ones have a rate, not a distribution).
    let figures: BTreeSet<&str> = rows
        .iter()
        .flat_map(|r| r.figures.iter())
        .filter(|(_, v)| v.is_number())
        .map(|(k, _)| k.as_str())
        .collect();
    let params: BTreeSet<&str> = rows
        .iter()
        .flat_map(|r| r.values.keys().map(String::as_str))
        .collect();
    let mut cdfs = Vec::new();
    for f in &figures {
        let series: Vec<(String, Vec<f64>)> = cls
            .iter()
            .map(|c| {
                (
                    c.clone(),
                    rows.iter()
                        .filter(|r| &r.class == c)
                        .filter_map(|r| r.figures.get(*f).and_then(figure_value))
                        .collect(),
                )
            })
            .collect();
        let name = format!("cdf_{}.svg", file_part(f));
        cdf_svg(&plots.join(&name), f, &series).map_err(SweepError::Report)?;
        cdfs.push((f.to_string(), name));
    }
    let mut scatters: Vec<(String, Vec<(String, String)>)> = Vec::new();
    for f in outcome
        .headline
        .iter()
        .filter(|f| figures.contains(f.as_str()))
    {
        let mut these = Vec::new();
        for p in &params {
            let series: Vec<(String, Vec<(f64, f64)>)> = cls
                .iter()
                .map(|c| {
                    (
                        c.clone(),
                        rows.iter()
                            .filter(|r| &r.class == c)
                            .filter_map(|r| {
                                Some((*r.values.get(*p)?, r.figures.get(f).and_then(figure_value)?))
                            })
                            .collect(),
                    )
                })
                .collect();
            let name = format!("scatter_{}__{}.svg", file_part(f), file_part(p));
            scatter_svg(&plots.join(&name), f, p, &series).map_err(SweepError::Report)?;
            these.push((p.to_string(), name));
        }
        scatters.push((f.clone(), these));
    }
    let html = index_html(outcome, &cdfs, &scatters);
    std::fs::write(dir.join("index.html"), html).map_err(io(&dir.join("index.html")))?;
    Ok(())
}

fn index_html(
    o: &Outcome,
    cdfs: &[(String, String)],
    scatters: &[(String, Vec<(String, String)>)],
) -> String {
    let s = &o.summary;
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>sweep {name}</title>\n<style>\
body{{font-family:sans-serif;margin:1.5em;max-width:1400px}}table{{border-collapse:collapse;margin-bottom:1em}}\
td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}}td:first-child,th:first-child{{text-align:left}}\
.fail{{color:#b00;font-weight:bold}}.pass{{color:#070}}code{{background:#f4f4f4}}img{{margin:2px}}</style></head><body>\n\
<h1>Sweep {name}</h1>\n<p>{runs} runs.",
        name = html_escape(&o.name),
        runs = s.runs
    );
    if let Some(t) = &o.timing {
        let _ = write!(
            h,
            " Wall clock: {:.2} s on {} thread(s), {:.1} world-missions/s, {:.0}× real time.",
            t.wall_time_s, t.threads, t.runs_per_s, t.speedup
        );
    }
    if let Some(sh) = &o.shard {
        let _ = write!(h, " Shard {}.", html_escape(sh));
    }
    h.push_str("</p>\n");
    if !s.thresholds.is_empty() {
        h.push_str("<h2>Thresholds</h2>\n<table><tr><th>threshold</th><th>scope</th><th>value</th><th>result</th></tr>\n");
        for t in &s.thresholds {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"{}\">{}</td></tr>",
                html_escape(&t.threshold),
                html_escape(&t.scope),
                t.value
                    .map_or("no run has it".into(), |v| format!("{v:.4}")),
                if t.passed { "pass" } else { "fail" },
                if t.passed { "PASS" } else { "FAIL" }
            );
        }
        h.push_str("</table>\n");
    }
    let _ = writeln!(
        h,
        "<h2>Worst runs</h2>\n<p>Runs that did not complete first, then by <code>{}</code>.</p>\n<table><tr><th>run</th><th>{}</th><th>outcome</th><th>replay</th></tr>",
        html_escape(&s.worst_by),
        html_escape(&s.worst_by)
    );
    for w in &s.worst {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td style=\"text-align:left\">{}</td><td style=\"text-align:left\"><code>{}</code></td></tr>",
            html_escape(&w.run_id),
            w.value.map_or("-".into(), |v| format!("{v:.4}")),
            html_escape(&w.outcome),
            html_escape(&w.replay)
        );
    }
    h.push_str("</table>\n<h2>Summary</h2>\n");
    for g in &s.groups {
        let _ = writeln!(
            h,
            "<h3>{} ({} runs)</h3>\n<table><tr><th>figure</th><th>runs</th><th>mean</th><th>p50</th><th>p95</th><th>p99</th><th>max</th><th>rate</th></tr>",
            html_escape(&if g.scope == "all" {
                "All runs".to_string()
            } else {
                format!("{} {}", g.scope, g.name)
            }),
            g.runs
        );
        for (k, f) in &g.figures {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.4}</td><td>{:.3}</td></tr>",
                html_escape(k),
                f.n,
                f.mean,
                f.p50,
                f.p95,
                f.p99,
                f.max,
                f.rate
            );
        }
        h.push_str("</table>\n");
    }
    h.push_str("<h2>Distributions (CDF, one line per class)</h2>\n<div>\n");
    for (f, file) in cdfs {
        let _ = writeln!(
            h,
            "<img src=\"plots/{}\" alt=\"CDF of {}\">",
            html_escape(file),
            html_escape(f)
        );
    }
    h.push_str("</div>\n");
    for (f, list) in scatters {
        let _ = writeln!(
            h,
            "<h2>{} against each randomized parameter</h2>\n<div>",
            html_escape(f)
        );
        for (p, file) in list {
            let _ = writeln!(
                h,
                "<img src=\"plots/{}\" alt=\"{} vs {}\">",
                html_escape(file),
                html_escape(f),
                html_escape(p)
            );
        }
        h.push_str("</div>\n");
    }
    h.push_str("<p>Figures: see <code>docs/robustness.md</code>; every number here is also in <code>summary.json</code>.</p>\n</body></html>\n");
    h
}
