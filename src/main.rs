//! The `trikepilot` binary: command-line parsing and the process edge.

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use trikepilot::app::plot::{plot_svg, PlotKind};
use trikepilot::app::scenario;
use trikepilot::params::{self, ParamStore};

#[derive(Parser)]
#[command(
    name = "trikepilot",
    version,
    about = "Autopilot for a front-steered, front-driven tricycle rover"
)]
struct Cli {
    /// Log level (error, warn, info, debug, trace); RUST_LOG overrides.
    #[arg(long, global = true, default_value = "info")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Closed-loop scenarios against the simulator, without MAVLink.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Parameter files.
    #[command(subcommand)]
    Params(ParamsCommand),
}

#[derive(Subcommand)]
enum SimCommand {
    /// A velocity step through the full velocity loop.
    Step(StepArgs),
    /// A curvature step through the curvature and steering loops.
    Curvature(CurvatureArgs),
}

#[derive(Args)]
struct Common {
    /// Parameter file applied over the defaults.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Write the time series as CSV.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Draw the time series (SVG).
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Length of the run after the step (s).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
}

#[derive(Args)]
struct StepArgs {
    #[arg(long, default_value_t = 1.0)]
    from: f64,
    #[arg(long, default_value_t = 2.0)]
    to: f64,
    /// Reference acceleration limit (m/s²); off by default so the figures are the loop's own.
    #[arg(long)]
    accel_limit: Option<f64>,
    #[command(flatten)]
    common: Common,
}

#[derive(Args)]
struct CurvatureArgs {
    #[arg(long, default_value_t = 2.0)]
    speed: f64,
    #[arg(long, default_value_t = 0.2)]
    curvature: f64,
    #[command(flatten)]
    common: Common,
}

#[derive(Subcommand)]
enum ParamsCommand {
    /// Validate a `NAME VALUE` parameter file.
    Check { file: PathBuf },
}

fn load_params(path: Option<&PathBuf>) -> Result<ParamStore> {
    let mut store = ParamStore::new();
    if let Some(p) = path {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let errors = store.apply_text(&text);
        if !errors.is_empty() {
            for e in &errors {
                eprintln!("{}: {e}", p.display());
            }
            bail!("{} has {} invalid line(s)", p.display(), errors.len());
        }
    }
    Ok(store)
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3} s"))
        .unwrap_or_else(|| "not reached".into())
}

fn write_outputs(
    common: &Common,
    samples: &[scenario::Sample],
    kind: PlotKind,
    title: &str,
) -> Result<()> {
    if let Some(csv) = &common.csv {
        std::fs::write(csv, scenario::to_csv(samples))
            .with_context(|| format!("writing {}", csv.display()))?;
    }
    if let Some(plot) = &common.plot {
        plot_svg(plot, samples, kind, title)
            .map_err(|e| anyhow::anyhow!("plotting {}: {e}", plot.display()))?;
    }
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(&cli.log));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();
    match cli.command {
        Command::Sim(SimCommand::Step(a)) => {
            let p = load_params(a.common.params.as_ref())?;
            let r = scenario::velocity_step(&p, a.from, a.to, a.common.duration, a.accel_limit)?;
            write_outputs(
                &a.common,
                &r.samples,
                PlotKind::Speed,
                &format!("Velocity step {} → {} m/s", a.from, a.to),
            )?;
            if a.common.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "velocity step {} → {} m/s (loop period {} s)",
                    a.from,
                    a.to,
                    p.get(params::P::LOOP_PERIOD)
                );
                println!("  rise time (10–90 %)  {}", opt(r.rise_time_s));
                println!("  overshoot            {:.2} %", r.overshoot_pct);
                println!("  settling time (2 %)  {}", opt(r.settling_time_s));
                println!("  steady-state error   {:.4} m/s", r.steady_state_error);
            }
        }
        Command::Sim(SimCommand::Curvature(a)) => {
            let p = load_params(a.common.params.as_ref())?;
            let r = scenario::curvature_step(&p, a.speed, a.curvature, a.common.duration)?;
            write_outputs(
                &a.common,
                &r.samples,
                PlotKind::Curvature,
                &format!("Curvature step to {} 1/m at {} m/s", a.curvature, a.speed),
            )?;
            if a.common.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!("curvature step to {} 1/m at {} m/s", a.curvature, a.speed);
                println!("  reference after limits  {:.4} 1/m", r.curvature_ref_1pm);
                println!("  tracking error (mean)   {:.5} 1/m", r.tracking_error_1pm);
                println!("  tracking error (RMS)    {:.5} 1/m", r.rms_error_1pm);
                println!("  settling time (5 %)     {}", opt(r.settling_time_s));
            }
        }
        Command::Params(ParamsCommand::Check { file }) => {
            let text = std::fs::read_to_string(&file)
                .with_context(|| format!("reading {}", file.display()))?;
            let (entries, errors) = params::file::parse(&text, false);
            for e in &errors {
                println!("{}: {e}", file.display());
            }
            if !errors.is_empty() {
                bail!("{}: {} error(s)", file.display(), errors.len());
            }
            println!(
                "{}: {} parameter(s), all valid",
                file.display(),
                entries.len()
            );
        }
    }
    Ok(())
}
