//! The command-line tools of the identification pipeline (`sim experiment`,
//! `identify`, `linearity`, `tune`, `design --structure smith-pi`): argument
//! definitions and their runs. Results go to stdout; progress of long runs
//! goes to stderr: redrawn on a terminal, otherwise a line every few
//! seconds.

use super::experiment::{run_experiment, Excitation, ExperimentOptions, SpeedSource};
use super::linearity::{self, LinearityOptions};
use super::log::ExperimentLog;
use super::model::ModelFile;
use super::srivc::{identify as run_identify, validate, IdentOptions, IdentReport};
use super::{figures, plot, schedule, smith, IdentError};
use crate::control::design::{design as pid_design, DesignOptions};
use crate::control::lti::TransferFunction;
use crate::params::ParamStore;
use clap::Args;
use serde::Serialize;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};

/// `sim experiment`.
#[derive(Debug, Args)]
pub struct ExperimentArgs {
    /// Excitation: step, ramp, sine or prbs.
    pub excitation: Excitation,
    /// Amplitude (V): step height, ramp rise, sine or PRBS half-swing.
    #[arg(long, allow_hyphen_values = true)]
    pub amplitude: f64,
    /// Sine frequency (Hz).
    #[arg(long, default_value_t = 0.125)]
    pub frequency: f64,
    /// Centre of a sine or PRBS above the operating point (V).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub offset: f64,
    /// PRBS clock period (s).
    #[arg(long, default_value_t = 0.2)]
    pub prbs_clock: f64,
    /// Ramp duration (s); default half of the excitation time.
    #[arg(long)]
    pub ramp_time: Option<f64>,
    /// Standard deviation of white measurement noise on the speed (m/s).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Record length (s).
    #[arg(long, default_value_t = 30.0)]
    pub duration: f64,
    /// Time at the operating point before the excitation (s).
    #[arg(long, default_value_t = 2.0)]
    pub start: f64,
    /// Operating-point voltage (V).
    #[arg(long, default_value_t = 11.0)]
    pub operating_point: f64,
    /// Log the rear-encoder odometry speed (as the autopilot measures it) instead of the true speed.
    #[arg(long)]
    pub odometry: bool,
    /// Noise seed (also the PRBS phase).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Parameter file applied over the rig's ideal world (params/sim-ideal.parm; SIM_* shape the plant).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Model file whose parameters replace the simulator's plant.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Output log (CSV).
    #[arg(long)]
    pub out: PathBuf,
}

/// Identification options shared by `identify` and `tune`.
#[derive(Debug, Args)]
pub struct IdentOpts {
    /// Model order POLES/ZEROS, e.g. 2/1 (the paper's) or 1/0.
    #[arg(long, default_value = "2/1")]
    pub order: String,
    /// Largest dead time searched (s).
    #[arg(long, default_value_t = 1.0)]
    pub delay_max: f64,
    /// Use this dead time instead of searching (s).
    #[arg(long)]
    pub delay: Option<f64>,
    /// Share of the log, at its end, held out for the fit percentage.
    #[arg(long, default_value_t = 0.3)]
    pub holdout: f64,
}

/// `identify`.
#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// Experiment log (CSV with time_s, voltage_v, speed_mps).
    #[arg(value_name = "LOG")]
    pub log_file: PathBuf,
    #[command(flatten)]
    pub ident: IdentOpts,
    /// Print one JSON object (dc_gain, zeros, poles, delay_s, fit_pct, …).
    #[arg(long)]
    pub json: bool,
    /// Draw model vs measured (SVG), with the --validate logs below.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Further logs to validate the model on (fit % reported, drawn with --plot).
    #[arg(long = "validate")]
    pub validate: Vec<PathBuf>,
    /// Write the model file (JSON) for `design --model` and `sim … --model`.
    #[arg(long)]
    pub model_out: Option<PathBuf>,
}

/// `linearity`.
#[derive(Debug, Args)]
pub struct LinearityArgs {
    /// Sine-response logs, one per amplitude.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// Harmonic-distortion threshold of the linearity criterion (%).
    #[arg(long, default_value_t = 0.01)]
    pub threshold: f64,
    /// Transient skipped before the analysis window (s); default two periods.
    #[arg(long)]
    pub settle: Option<f64>,
    /// Draw the spectra (SVG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// `tune`.
#[derive(Debug, Args)]
pub struct TuneArgs {
    /// Experiment log to identify the plant from (with --schedule: one log per operating point).
    #[arg(value_name = "LOG", required = true)]
    pub logs: Vec<PathBuf>,
    /// Gain schedule: identify each log, design a PID per operating point and
    /// print the VEL_SCH* lines the velocity loop interpolates by speed.
    #[arg(long)]
    pub schedule: bool,
    /// With --schedule: simulate 0.5 m/s steps up to each scheduled speed
    /// with the fixed gains and with the schedule, and draw them (SVG).
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// With --plot: parameter file for that simulation (SIM_* plant, fixed VEL_KP/KI/KD).
    #[arg(long)]
    pub params: Option<PathBuf>,
    #[command(flatten)]
    pub ident: IdentOpts,
    /// Controller structure: `pid` or `smith-pi`.
    #[arg(long, default_value = "pid")]
    pub structure: String,
    /// Desired 10–90 % rise time of the PID design (s).
    #[arg(long, default_value_t = 0.5)]
    pub rise_time: f64,
    /// Also write the parameter lines to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the identified model file too.
    #[arg(long)]
    pub model_out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// How often a long run reports on stderr when stderr is not a terminal
/// (a script, a service's journal): without it a 200,000-row `identify`
/// ran for half a minute without a word.
const PROGRESS_EVERY_S: f64 = 3.0;

/// The lines a long stage prints when stderr is not a terminal, decided
/// from the time it has run (so that the rule is tested without a clock):
/// one at most every [`PROGRESS_EVERY_S`], and one at the end if it ran
/// that long. A short run prints nothing.
#[derive(Debug, Clone)]
struct ProgressLines {
    label: &'static str,
    last_s: f64,
}

impl ProgressLines {
    fn new(label: &'static str) -> Self {
        ProgressLines { label, last_s: 0.0 }
    }

    fn update(&mut self, elapsed_s: f64, done: usize, total: usize) -> Option<String> {
        let label = self.label;
        if done >= total {
            (elapsed_s >= PROGRESS_EVERY_S)
                .then(|| format!("{label} {done}/{total} done in {elapsed_s:.1} s"))
        } else if elapsed_s - self.last_s >= PROGRESS_EVERY_S {
            self.last_s = elapsed_s;
            Some(format!("{label} {done}/{total} ({elapsed_s:.0} s)"))
        } else {
            None
        }
    }
}

/// A progress callback on stderr: on a terminal one line redrawn at every
/// step; otherwise a line every few seconds of a long stage.
pub fn progress(label: &'static str) -> impl FnMut(usize, usize) {
    let tty = std::io::stderr().is_terminal();
    let start = std::time::Instant::now();
    let mut lines = ProgressLines::new(label);
    move |done, total| {
        let mut e = std::io::stderr();
        if tty {
            let _ = write!(e, "\r{label} {done}/{total}");
            if done >= total {
                let _ = writeln!(e);
            }
            let _ = e.flush();
        } else if let Some(line) = lines.update(start.elapsed().as_secs_f64(), done, total) {
            let _ = writeln!(e, "{line}");
        }
    }
}

fn parse_order(s: &str) -> Result<(usize, usize), IdentError> {
    let bad = || IdentError::Invalid(format!("--order {s:?}: expected POLES/ZEROS, e.g. 2/1"));
    let (a, b) = s.split_once('/').ok_or_else(bad)?;
    Ok((
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    ))
}

impl IdentOpts {
    pub fn options(&self) -> Result<IdentOptions, IdentError> {
        let (na, nb) = parse_order(&self.order)?;
        Ok(IdentOptions {
            na,
            nb,
            delay_max_s: self.delay_max,
            fixed_delay_s: self.delay,
            holdout: self.holdout,
            ..Default::default()
        })
    }
}

fn read_log(path: &Path) -> Result<ExperimentLog, IdentError> {
    ExperimentLog::read(path).map_err(|e| match e {
        IdentError::Parse { line, msg } => {
            IdentError::Log(format!("{}:{line}: {msg}", path.display()))
        }
        IdentError::Log(m) => IdentError::Log(format!("{}: {m}", path.display())),
        other => other,
    })
}

fn name_of(p: &Path) -> String {
    p.file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}

/// `sim experiment`: run and write the log.
pub fn experiment(a: &ExperimentArgs, mut params: ParamStore) -> Result<(), IdentError> {
    if let Some(m) = &a.model {
        ModelFile::read(m)?.apply_to_sim(&mut params)?;
    }
    let opts = ExperimentOptions {
        excitation: a.excitation,
        amplitude_v: a.amplitude,
        offset_v: a.offset,
        frequency_hz: a.frequency,
        prbs_clock_s: a.prbs_clock,
        ramp_s: a.ramp_time,
        duration_s: a.duration,
        start_s: a.start,
        operating_point_v: a.operating_point,
        noise_mps: a.noise,
        seed: a.seed,
        speed_source: if a.odometry {
            SpeedSource::Odometry
        } else {
            SpeedSource::Truth
        },
        params,
    };
    let log = run_experiment(&opts)?;
    log.write(&a.out)?;
    let v = log.voltages();
    let y = log.speeds();
    let (vmin, vmax) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
            (l.min(*x), h.max(*x))
        });
    let (ymin, ymax) = y
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
            (l.min(*x), h.max(*x))
        });
    println!(
        "{} experiment: {} samples at {} s → {} (voltage {vmin:.2}…{vmax:.2} V, speed {ymin:.3}…{ymax:.3} m/s)",
        a.excitation.name(),
        log.rows.len(),
        opts.params.get(crate::params::P::LOOP_PERIOD),
        a.out.display()
    );
    Ok(())
}

#[derive(Serialize)]
struct Validation {
    log: String,
    fit_pct: f64,
}

#[derive(Serialize)]
struct IdentifyJson<'a> {
    #[serde(flatten)]
    report: &'a IdentReport,
    validation: Vec<Validation>,
}

fn identify_log(path: &Path, opts: &IdentOpts) -> Result<(ExperimentLog, IdentReport), IdentError> {
    let start = std::time::Instant::now();
    let log = read_log(path)?;
    let read_s = start.elapsed().as_secs_f64();
    let mut prog = progress("delay search");
    // When the grid ended, to tell the search from the refinement after it.
    let mut searched_s = read_s;
    let mut on_step = |done: usize, total: usize| {
        prog(done, total);
        searched_s = start.elapsed().as_secs_f64();
    };
    let options = opts.options()?;
    let mut report = run_identify(&log, &options, &mut on_step)?;
    // Is the answer the plant's? Outside the linear range it is the motor's
    // dead zone or saturation; a lower order that fits as well says the
    // extra pole and zero are artefacts.
    let range = super::checks::LinearRange::from_params(&ParamStore::new());
    if let Some(c) = super::checks::check_range(&log, range) {
        report.warnings.push(c.warning());
    }
    if let Some(w) =
        super::checks::compare_lower_order(&log, &report, &options).and_then(|c| c.warning(&report))
    {
        report.warnings.push(w);
    }
    let total_s = start.elapsed().as_secs_f64();
    if total_s >= PROGRESS_EVERY_S {
        // Where a long run's time went, for the operator and for tuning
        // the search.
        eprintln!(
            "identify: {} rows; read {read_s:.1} s, delay search {:.1} s, refinement and report {:.1} s; {total_s:.1} s in all",
            log.rows.len(),
            searched_s - read_s,
            total_s - searched_s
        );
    }
    Ok((log, report))
}

/// `identify`.
pub fn identify(a: &IdentifyArgs) -> Result<(), IdentError> {
    let (log, report) = identify_log(&a.log_file, &a.ident)?;
    let tf = report.transfer_function();
    let mut vlogs = Vec::new();
    let mut validation = Vec::new();
    for p in &a.validate {
        let l = read_log(p)?;
        validation.push(Validation {
            log: p.display().to_string(),
            fit_pct: validate(&tf, &l)?,
        });
        vlogs.push((name_of(p), l));
    }
    if let Some(out) = &a.model_out {
        report.model_file().write(out)?;
    }
    if let Some(svg) = &a.plot {
        figures::identification_svg(svg, &name_of(&a.log_file), &log, &report, &vlogs)?;
    }
    if a.json {
        let j = IdentifyJson {
            report: &report,
            validation,
        };
        println!(
            "{}",
            serde_json::to_string(&j).map_err(|e| IdentError::Failed(e.to_string()))?
        );
    } else {
        print!("{}", report.to_text());
        for v in &validation {
            println!("validation   {:.2} % on {}", v.fit_pct, v.log);
        }
        if let Some(out) = &a.model_out {
            println!("model file   {}", out.display());
        }
    }
    Ok(())
}

/// `linearity`.
pub fn linearity(a: &LinearityArgs) -> Result<(), IdentError> {
    let mut logs = Vec::new();
    for p in &a.logs {
        logs.push((name_of(p), read_log(p)?));
    }
    let opts = LinearityOptions {
        threshold_pct: a.threshold,
        settle_s: a.settle,
        ..Default::default()
    };
    let mut prog = progress("spectra");
    let report = linearity::analyse(&logs, &opts, &mut prog)?;
    if let Some(svg) = &a.plot {
        let panels = linearity::spectrum_panels(&report, opts.harmonics);
        plot::panels_svg(
            svg,
            "Linearity validation: speed spectrum per sine amplitude",
            "frequency (Hz)",
            &panels,
        )?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string(&report).map_err(|e| IdentError::Failed(e.to_string()))?
        );
    } else {
        print!("{}", report.to_text());
    }
    Ok(())
}

/// `design --structure …` for structures other than the paper's PID.
pub fn design_structure(
    structure: &str,
    plant: &TransferFunction,
    sample_s: f64,
    json: bool,
) -> Result<String, IdentError> {
    match structure {
        "smith-pi" | "smith" => {
            let d = smith::design(plant, sample_s, smith::SmithSpec::default())?;
            if json {
                Ok(
                    serde_json::to_string(&d).map_err(|e| IdentError::Failed(e.to_string()))?
                        + "\n",
                )
            } else {
                let mut s = d.to_text();
                s.push_str("parameter lines\n");
                for l in d.param_lines()?.lines() {
                    s.push_str(&format!("  {l}\n"));
                }
                Ok(s)
            }
        }
        other => Err(IdentError::Invalid(format!(
            "--structure {other:?}: expected pid or smith-pi"
        ))),
    }
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3} s"))
        .unwrap_or_else(|| "none".into())
}

#[derive(Serialize)]
struct TuneJson<'a> {
    model: &'a IdentReport,
    structure: &'a str,
    params: String,
    rise_time_s: Option<f64>,
    overshoot_pct: f64,
    settling_time_s: Option<f64>,
    robust_stable: bool,
    robust_worst_overshoot_pct: f64,
    robust_worst_settling_time_s: Option<f64>,
    warnings: Vec<String>,
}

/// The parameter lines that load the operating point and static gain of an
/// identified model into the velocity loop's feed-forward.
fn map_lines(r: &IdentReport) -> String {
    format!(
        "VEL_OP_V {:.4}\nVEL_OP_SPEED {:.4}\nVEL_GAIN {:.6}\n",
        r.operating_point_v, r.operating_speed_mps, r.dc_gain
    )
}

fn write_lines(out: &Option<PathBuf>, lines: &str) -> Result<(), IdentError> {
    if let Some(out) = out {
        std::fs::write(out, lines).map_err(|e| IdentError::Io {
            path: out.display().to_string(),
            source: e,
        })?;
    }
    Ok(())
}

/// `tune --schedule`: one identification and PID design per operating point.
fn tune_schedule(a: &TuneArgs) -> Result<(), IdentError> {
    if a.structure != "pid" {
        return Err(IdentError::Invalid(
            "--schedule designs PID gains: use --structure pid".into(),
        ));
    }
    let mut identified = Vec::new();
    for p in &a.logs {
        let (log, report) = identify_log(p, &a.ident)?;
        identified.push((name_of(p), log, report));
    }
    let pts: Vec<_> = identified
        .iter()
        .map(|(n, l, r)| (n.clone(), l, r))
        .collect();
    let designs = schedule::design_schedule(&pts, a.rise_time)?;
    let lines = schedule::param_lines(&designs);
    write_lines(&a.out, &lines)?;
    if a.json {
        #[derive(Serialize)]
        struct J<'a> {
            points: &'a [schedule::ScheduledDesign],
            params: &'a str,
        }
        println!(
            "{}",
            serde_json::to_string(&J {
                points: &designs,
                params: &lines
            })
            .map_err(|e| IdentError::Failed(e.to_string()))?
        );
        return Ok(());
    }
    println!(
        "gain schedule: one PID per operating point (predicted 1 m/s step on each local model)"
    );
    print!("{}", schedule::to_text(&designs));
    if let Some(svg) = &a.plot {
        let mut params = ParamStore::new();
        if let Some(f) = &a.params {
            let text = crate::io::state_file::read_state_file(
                f,
                crate::io::state_file::MAX_INPUT_FILE_BYTES,
            )
            .map_err(|e| IdentError::Io {
                path: f.display().to_string(),
                source: e,
            })?;
            if let Some(e) = params.apply_text(&text).first() {
                return Err(IdentError::Invalid(format!("{}: {e}", f.display())));
            }
        }
        let targets: Vec<f64> = designs
            .iter()
            .map(|d| (d.speed_mps * 10.0).round() / 10.0)
            .collect();
        let c = schedule::compare_steps(&params, &designs, &targets, 0.5, 15.0)?;
        schedule::comparison_svg(svg, &c)?;
        println!(
            "full simulator, 0.5 m/s steps (drawn in {}):",
            svg.display()
        );
        print!("{}", schedule::comparison_text(&c));
    }
    println!("# parameter lines to load (VEL_KP/KI/KD stay in use while VEL_SCH_ENABLE is 0):");
    print!("{lines}");
    Ok(())
}

/// `tune`: identify → design → parameter lines.
pub fn tune(a: &TuneArgs) -> Result<(), IdentError> {
    if a.schedule {
        return tune_schedule(a);
    }
    let [log_file] = a.logs.as_slice() else {
        return Err(IdentError::Invalid(format!(
            "tune takes one log ({} given); several only with --schedule",
            a.logs.len()
        )));
    };
    let (_log, report) = identify_log(log_file, &a.ident)?;
    if let Some(out) = &a.model_out {
        report.model_file().write(out)?;
    }
    let plant = report.transfer_function();
    let t = report.sample_s;
    let mut warnings = report.warnings.clone();
    let (lines, tr, os, ts, rs, rw_os, rw_ts, summary) = match a.structure.as_str() {
        "pid" => {
            let opts = DesignOptions {
                plant: plant.clone(),
                rise_time_s: a.rise_time,
                sample_s: t,
                ..Default::default()
            };
            let d = pid_design(&opts)?;
            warnings.extend(d.warnings.iter().cloned());
            let lines = format!(
                "VEL_SMITH 0\nVEL_KP {:.6}\nVEL_KI {:.6}\nVEL_KD {:.6}\n{}",
                d.kp,
                d.ki,
                d.kd,
                map_lines(&report)
            );
            let summary = format!(
                "  margins        gain {:.2} dB, phase {:.1}°, delay {:.3} s\n",
                d.gain_margin_db, d.phase_margin_deg, d.delay_margin_s
            );
            (
                lines,
                d.rise_time_s,
                d.overshoot_pct,
                d.settling_time_s,
                d.robust_stable,
                d.robust_worst_overshoot_pct,
                d.robust_worst_settling_time_s,
                summary,
            )
        }
        "smith-pi" | "smith" => {
            let d = smith::design(&plant, t, smith::SmithSpec::default())?;
            if !d.feasible {
                warnings
                    .push("no Smith-PI met every requirement; the best compromise is shown".into());
            }
            let lines = format!("{}{}", d.param_lines()?, map_lines(&report));
            let e = &d.evaluation;
            (
                lines,
                e.rise_time_s,
                e.overshoot_pct,
                e.settling_time_s,
                e.robust_stable,
                e.robust_worst_overshoot_pct,
                e.robust_worst_settling_time_s,
                format!(
                    "  peak output    {:.2} V for a 1 m/s step\n",
                    e.peak_output_v
                ),
            )
        }
        other => {
            return Err(IdentError::Invalid(format!(
                "--structure {other:?}: expected pid or smith-pi"
            )))
        }
    };
    write_lines(&a.out, &lines)?;
    if a.json {
        let j = TuneJson {
            model: &report,
            structure: &a.structure,
            params: lines,
            rise_time_s: tr,
            overshoot_pct: os,
            settling_time_s: ts,
            robust_stable: rs,
            robust_worst_overshoot_pct: rw_os,
            robust_worst_settling_time_s: rw_ts,
            warnings,
        };
        println!(
            "{}",
            serde_json::to_string(&j).map_err(|e| IdentError::Failed(e.to_string()))?
        );
        return Ok(());
    }
    println!(
        "identified   DC gain {:.4} (m/s)/V, zeros {:?}, poles {:?}, delay {:.3} s, fit {}",
        report.dc_gain,
        report
            .zeros
            .iter()
            .map(|z| (z * 1e3).round() / 1e3)
            .collect::<Vec<_>>(),
        report
            .poles
            .iter()
            .map(|p| (p * 1e3).round() / 1e3)
            .collect::<Vec<_>>(),
        report.delay_s,
        report
            .fit_pct
            .map(|f| format!("{f:.1} % (held out)"))
            .unwrap_or_else(|| "n/a".into())
    );
    println!(
        "predicted    1 m/s step on the identified plant ({})",
        a.structure
    );
    println!("  rise 10–90 %   {}", fmt_opt(tr));
    println!("  overshoot      {os:.2} %");
    println!("  settling 2 %   {}", fmt_opt(ts));
    print!("{summary}");
    println!(
        "robustness   K ×0.7…×1.3, delay 0.2…0.4 s: {}, worst overshoot {rw_os:.1} %, worst settling {}",
        if rs { "all stable" } else { "NOT all stable" },
        fmt_opt(rw_ts)
    );
    for w in &warnings {
        println!("  ! {w}");
    }
    println!(
        "# parameter lines to load (trikepilot params check FILE; then load into the vehicle):"
    );
    print!("{lines}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_stage_reports_every_few_seconds_and_a_short_one_stays_quiet() {
        // 41 delay candidates, one every 1.5 s: 60 s in all.
        let mut p = ProgressLines::new("delay search");
        let lines: Vec<(f64, String)> = (1..=41)
            .filter_map(|k| {
                let t = 1.5 * k as f64;
                p.update(t, k, 41).map(|l| (t, l))
            })
            .collect();
        // One every 3 s while it runs, and the end.
        assert_eq!(lines.len(), 21, "{lines:?}");
        for w in lines[..20].windows(2) {
            assert!(w[1].0 - w[0].0 >= PROGRESS_EVERY_S - 1e-9, "{lines:?}");
        }
        assert_eq!(lines[0].1, "delay search 2/41 (3 s)");
        assert_eq!(
            lines.last().map(|l| l.1.as_str()),
            Some("delay search 41/41 done in 61.5 s")
        );
        // The same stage done in under PROGRESS_EVERY_S: nothing.
        let mut q = ProgressLines::new("delay search");
        assert!((1..=41).all(|k| q.update(0.05 * k as f64, k, 41).is_none()));
    }
}
