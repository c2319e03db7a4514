//! The figures of `identify --plot` (model vs measured, like the paper's
//! model-validation figures) and `linearity --plot`.

use super::log::ExperimentLog;
use super::plot::{panels_svg, Panel, Series};
use super::srivc::{fit_percent, simulate_on_log, IdentReport};
use super::IdentError;
use std::path::Path;

fn speed_panel(
    title: String,
    log: &ExperimentLog,
    model: &[f64],
    markers: Vec<(f64, String)>,
) -> Panel {
    let t = log.times();
    Panel {
        title,
        y_label: "speed (m/s)".into(),
        series: vec![
            Series::line(
                "measured",
                t.iter().zip(log.speeds()).map(|(a, b)| (*a, b)).collect(),
                1,
            ),
            Series::line(
                "identified model",
                t.iter().zip(model).map(|(a, b)| (*a, *b)).collect(),
                0,
            ),
        ],
        markers,
        ..Default::default()
    }
}

fn describe(name: &str, log: &ExperimentLog) -> String {
    let exc = log
        .meta
        .get("excitation")
        .map(String::as_str)
        .unwrap_or("log");
    let amp = log.meta_f64("amplitude_v");
    let op = log.meta_f64("operating_point_v");
    let off = log.meta_f64("offset_v").unwrap_or(0.0);
    match (amp, op) {
        (Some(a), Some(o)) if off != 0.0 => {
            format!("{exc} ±{a} V around {} V ({name})", o + off)
        }
        (Some(a), Some(o)) => format!("{exc} {a} V above {o} V ({name})"),
        _ => name.to_string(),
    }
}

/// Model vs measured on the identification log (estimation part and
/// held-out part marked), then on each validation log.
pub fn identification_svg(
    path: &Path,
    name: &str,
    log: &ExperimentLog,
    report: &IdentReport,
    validation: &[(String, ExperimentLog)],
) -> Result<(), IdentError> {
    let tf = report.transfer_function();
    let mut panels = Vec::new();
    let yhat = simulate_on_log(&tf, log)?;
    let split_t = log.rows.get(report.estimation_samples).map(|r| r.time_s);
    let markers = split_t
        .map(|t| vec![(t, " held-out →".to_string())])
        .unwrap_or_default();
    panels.push(speed_panel(
        format!(
            "identification: {} — fit {} held-out",
            describe(name, log),
            report
                .fit_pct
                .map(|f| format!("{f:.1} %"))
                .unwrap_or_else(|| "n/a".into())
        ),
        log,
        &yhat,
        markers,
    ));
    for (vname, vlog) in validation {
        let yhat = simulate_on_log(&tf, vlog)?;
        let y = vlog.speeds();
        let k0 = super::srivc::deviations(vlog)?.first_change;
        let fit = fit_percent(&y[k0..], &yhat[k0..]);
        panels.push(speed_panel(
            format!("validation: {} — fit {fit:.1} %", describe(vname, vlog)),
            vlog,
            &yhat,
            Vec::new(),
        ));
    }
    let zeros: Vec<String> = report.zeros.iter().map(|z| format!("(s+{z:.3})")).collect();
    let poles: Vec<String> = report.poles.iter().map(|p| format!("(s+{p:.3})")).collect();
    let title = format!(
        "G(s) = {:.4}·{} / {} · e^(−{:.3}s), DC gain {:.4} (m/s)/V",
        report.gain_k,
        zeros.join(""),
        poles.join(""),
        report.delay_s,
        report.dc_gain
    );
    panels_svg(path, &title, "time (s)", &panels)
}
