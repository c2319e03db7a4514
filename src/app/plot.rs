//! Time-series figures like the paper's closed-loop plot, drawn with plotters.

use super::scenario::Sample;
use plotters::prelude::*;
use std::path::Path;

/// Which signals to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlotKind {
    Speed,
    Curvature,
}

/// Draw reference vs measurement (top) and actuator command (bottom) as SVG.
pub fn plot_svg(
    path: &Path,
    samples: &[Sample],
    kind: PlotKind,
    title: &str,
) -> Result<(), String> {
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (top, bottom) = root.split_vertically(400);
    let t_max = samples.last().map(|s| s.time_s).unwrap_or(1.0).max(1e-3);
    type Series = Vec<(f64, f64)>;
    let (refs, meas, truth, act, y_label, act_label): (Series, Series, Series, Series, &str, &str) =
        match kind {
            PlotKind::Speed => (
                samples
                    .iter()
                    .map(|s| (s.time_s, s.speed_ref_mps))
                    .collect(),
                samples.iter().map(|s| (s.time_s, s.speed_mps)).collect(),
                samples
                    .iter()
                    .map(|s| (s.time_s, s.true_speed_mps))
                    .collect(),
                samples.iter().map(|s| (s.time_s, s.duty)).collect(),
                "speed (m/s)",
                "duty",
            ),
            PlotKind::Curvature => (
                samples
                    .iter()
                    .map(|s| (s.time_s, s.curvature_ref_1pm))
                    .collect(),
                samples
                    .iter()
                    .filter(|s| s.curvature_1pm.is_finite())
                    .map(|s| (s.time_s, s.curvature_1pm))
                    .collect(),
                samples
                    .iter()
                    .map(|s| (s.time_s, s.true_curvature_1pm))
                    .collect(),
                samples.iter().map(|s| (s.time_s, s.steer_rad)).collect(),
                "curvature (1/m)",
                "steering angle (rad)",
            ),
        };
    let range = |pts: &[&[(f64, f64)]]| {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for set in pts {
            for (_, y) in set.iter() {
                if y.is_finite() {
                    lo = lo.min(*y);
                    hi = hi.max(*y);
                }
            }
        }
        if !lo.is_finite() {
            (0.0, 1.0)
        } else {
            let pad = ((hi - lo) * 0.1).max(1e-3);
            (lo - pad, hi + pad)
        }
    };
    let (lo, hi) = range(&[&refs, &meas, &truth]);
    let mut chart = ChartBuilder::on(&top)
        .caption(title, ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, lo..hi)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .y_desc(y_label)
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(LineSeries::new(refs, &RED))
        .map_err(|e| e.to_string())?
        .label("reference")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
    chart
        .draw_series(LineSeries::new(meas, &BLUE))
        .map_err(|e| e.to_string())?
        .label("measured (odometry)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart
        .draw_series(LineSeries::new(truth, &GREEN))
        .map_err(|e| e.to_string())?
        .label("true")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
    chart
        .configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    let (alo, ahi) = range(&[&act]);
    let mut chart2 = ChartBuilder::on(&bottom)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_max, alo..ahi)
        .map_err(|e| e.to_string())?;
    chart2
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(act_label)
        .draw()
        .map_err(|e| e.to_string())?;
    chart2
        .draw_series(LineSeries::new(act, &BLACK))
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}

/// A mission run seen from above: the true path, the estimate navigation
/// used, and the GNSS fixes (East right, North up, equal scales).
pub fn plot_track_svg(
    path: &Path,
    track: &[super::scenario::TrackPoint],
    title: &str,
) -> Result<(), String> {
    let root = SVGBackend::new(path, (800, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let truth: Vec<(f64, f64)> = track
        .iter()
        .map(|p| (p.true_ne_m.1, p.true_ne_m.0))
        .collect();
    let est: Vec<(f64, f64)> = track.iter().map(|p| (p.est_ne_m.1, p.est_ne_m.0)).collect();
    let fixes: Vec<(f64, f64)> = track
        .iter()
        .filter_map(|p| p.fix_ne_m.map(|(n, e)| (e, n)))
        .collect();
    let (mut lo_e, mut hi_e, mut lo_n, mut hi_n) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (e, n) in truth.iter().chain(est.iter()).chain(fixes.iter()) {
        if e.is_finite() && n.is_finite() {
            lo_e = lo_e.min(*e);
            hi_e = hi_e.max(*e);
            lo_n = lo_n.min(*n);
            hi_n = hi_n.max(*n);
        }
    }
    if !lo_e.is_finite() {
        (lo_e, hi_e, lo_n, hi_n) = (0.0, 1.0, 0.0, 1.0);
    }
    // Equal scales: a square window around the middle.
    let half = 0.55 * (hi_e - lo_e).max(hi_n - lo_n).max(1.0);
    let (ce, cn) = (0.5 * (lo_e + hi_e), 0.5 * (lo_n + hi_n));
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d((ce - half)..(ce + half), (cn - half)..(cn + half))
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("East (m)")
        .y_desc("North (m)")
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(
            fixes
                .iter()
                .map(|p| Circle::new(*p, 2, RED.mix(0.5).filled())),
        )
        .map_err(|e| e.to_string())?
        .label("GNSS fixes")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, RED.filled()));
    chart
        .draw_series(LineSeries::new(truth, GREEN.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label("true path")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
    chart
        .draw_series(LineSeries::new(est, &BLUE))
        .map_err(|e| e.to_string())?
        .label("estimate (what navigation used)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart
        .configure_series_labels()
        .background_style(WHITE)
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}
