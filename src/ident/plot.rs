//! SVG figures of the identification tools (plotters): stacked panels of
//! line series sharing one x axis label, optionally with a logarithmic y axis.

use super::IdentError;
use plotters::prelude::*;
use std::path::Path;

/// One line of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Index into the palette (0 red, 1 blue, 2 green, 3 black, 4 orange, 5 purple, …).
    pub color: usize,
    /// Drawn as points (stems for spectra) instead of a line.
    pub stems: bool,
}

impl Series {
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>, color: usize) -> Self {
        Series {
            label: label.into(),
            points,
            color,
            stems: false,
        }
    }
}

/// One chart.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub log_y: bool,
    /// Vertical marker lines (x positions) with a label, e.g. the held-out split.
    pub markers: Vec<(f64, String)>,
    /// Horizontal reference lines (y positions), e.g. a ±2 % band.
    pub hlines: Vec<f64>,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(220, 30, 30),
    RGBColor(30, 60, 220),
    RGBColor(20, 150, 40),
    RGBColor(0, 0, 0),
    RGBColor(240, 140, 0),
    RGBColor(140, 40, 170),
    RGBColor(0, 160, 170),
    RGBColor(120, 120, 120),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

fn err<E: std::fmt::Display>(e: E) -> IdentError {
    IdentError::Plot(e.to_string())
}

/// Draw `panels` stacked vertically into an SVG file.
pub fn panels_svg(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel],
) -> Result<(), IdentError> {
    if panels.is_empty() {
        return Err(IdentError::Plot("nothing to draw".into()));
    }
    let h = 60 + 300 * panels.len() as u32;
    let root = SVGBackend::new(path, (960, h)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 24)).map_err(err)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        draw_panel(area, panel, x_label)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
    x_label: &str,
) -> Result<(), IdentError>
where
    DB::ErrorType: 'static,
{
    let finite =
        |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite() && (!panel.log_y || p.1 > 0.0);
    let mut x_lo = f64::INFINITY;
    let mut x_hi = f64::NEG_INFINITY;
    let mut y_lo = f64::INFINITY;
    let mut y_hi = f64::NEG_INFINITY;
    for s in &panel.series {
        for p in s.points.iter().filter(finite) {
            x_lo = x_lo.min(p.0);
            x_hi = x_hi.max(p.0);
            y_lo = y_lo.min(p.1);
            y_hi = y_hi.max(p.1);
        }
    }
    for y in &panel.hlines {
        y_lo = y_lo.min(*y);
        y_hi = y_hi.max(*y);
    }
    if !(x_lo.is_finite() && y_lo.is_finite()) {
        x_lo = 0.0;
        x_hi = 1.0;
        y_lo = if panel.log_y { 1e-6 } else { 0.0 };
        y_hi = 1.0;
    }
    if x_hi <= x_lo {
        x_hi = x_lo + 1.0;
    }
    let mut chart = ChartBuilder::on(area);
    chart
        .caption(&panel.title, ("sans-serif", 17))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70);
    if panel.log_y {
        let lo = (y_lo * 0.5).max(y_hi * 1e-9).max(1e-300);
        let hi = y_hi * 2.0;
        let mut c = chart
            .build_cartesian_2d(x_lo..x_hi, (lo..hi).log_scale())
            .map_err(err)?;
        c.configure_mesh()
            .x_desc(x_label)
            .y_desc(&panel.y_label)
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(err)?;
        for s in &panel.series {
            let col = color(s.color);
            let pts: Vec<(f64, f64)> = s.points.iter().filter(finite).copied().collect();
            if s.stems {
                c.draw_series(
                    pts.iter().map(|&(x, y)| {
                        PathElement::new(vec![(x, lo), (x, y)], col.stroke_width(2))
                    }),
                )
                .map_err(err)?
                .label(&s.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
            } else {
                c.draw_series(LineSeries::new(pts, col.stroke_width(2)))
                    .map_err(err)?
                    .label(&s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
            }
        }
        c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    } else {
        let pad = ((y_hi - y_lo) * 0.08).max(1e-3);
        let (lo, hi) = (y_lo - pad, y_hi + pad);
        let mut c = chart.build_cartesian_2d(x_lo..x_hi, lo..hi).map_err(err)?;
        c.configure_mesh()
            .x_desc(x_label)
            .y_desc(&panel.y_label)
            .draw()
            .map_err(err)?;
        for y in &panel.hlines {
            c.draw_series(LineSeries::new(
                vec![(x_lo, *y), (x_hi, *y)],
                color(7).stroke_width(1),
            ))
            .map_err(err)?;
        }
        for (x, label) in &panel.markers {
            c.draw_series(LineSeries::new(
                vec![(*x, lo), (*x, hi)],
                color(7).stroke_width(1),
            ))
            .map_err(err)?;
            c.draw_series(std::iter::once(Text::new(
                label.clone(),
                (*x, hi - pad * 0.5),
                ("sans-serif", 13),
            )))
            .map_err(err)?;
        }
        for s in &panel.series {
            let col = color(s.color);
            let pts: Vec<(f64, f64)> = s.points.iter().filter(finite).copied().collect();
            c.draw_series(LineSeries::new(pts, col.stroke_width(2)))
                .map_err(err)?
                .label(&s.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col));
        }
        c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(err)?;
    }
    Ok(())
}
